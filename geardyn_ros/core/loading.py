"""Loading configurations: YAML or a mapping in, a validated GearboxConfig out.

Validation has two stages: the schema (``core.config``: every field, its type and range) and
the geometry (``core.geometry``: contact ratio, interference, relief length ...), so this
module sits above both and neither imports the other's dependants.
"""

from __future__ import annotations

from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from .config import EXAMPLES, ConfigError, GearboxConfig, format_errors
from .geometry import GearPairGeometry

__all__ = ["load_config", "load_example", "parse_config"]


def parse_config(data: Mapping[str, Any], *, origin: str = "<dict>", base_dir: str = "") -> GearboxConfig:
    """Validate a configuration mapping; raise ConfigError naming every bad field."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"invalid gearbox configuration ({origin}): the top level must be a mapping")
    try:
        cfg = GearboxConfig.model_validate({**data, "base_dir": base_dir})
    except ValidationError as err:
        raise ConfigError(format_errors(err, origin)) from None
    # geometric consistency: contact ratio, interference, relief length ...
    GearPairGeometry.from_config(cfg)
    return cfg


def load_config(path: str | Path) -> GearboxConfig:
    """Load and validate a YAML configuration file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(f"cannot read configuration {p}: {err.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ConfigError(f"{p} is not valid YAML: {err}") from None
    return parse_config(data, origin=str(p), base_dir=str(p.parent.resolve()))


def load_example(name: str) -> GearboxConfig:
    """One of the paper's built-in examples: ``example_i``, ``example_ii_a``, ``example_ii_b``."""
    if name not in EXAMPLES:
        raise ConfigError(f"unknown example {name!r}; the built-in examples are {', '.join(EXAMPLES)}")
    text = resources.files(__package__).joinpath("examples", f"{name}.yaml").read_text("utf-8")
    return parse_config(yaml.safe_load(text), origin=f"built-in {name}")
