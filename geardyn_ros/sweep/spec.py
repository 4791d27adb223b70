"""The sweep description (YAML) and the run points it expands to (no ROS, no Dask).

    name: fig18
    base: example_ii_b            # a built-in example or a gearbox YAML (relative to this file)
    set:                          # optional: config values set on every run (dotted paths)
      sensors.probes.noise_rms_v: 0.002
    axes:                         # the grid: every combination, in this order
      operating_point.pinion_torque_n_m: [56.49, 79.09, 101.69]
      operating_point.oil_temperature_c: {range: [40.0, 80.0], num: 3}
      gear_errors.tooth_faults.0.crack_depth_m: {uniform: [0.2e-3, 2.0e-3], count: 4}
      seed: [0, 1]
    combine: grid                 # grid: every combination; zip: the i-th value of every axis together
    random_seed: 0                # seeds the random draws (each axis its own stream)
    run: {duration_s: 0.2, sample_rate_hz: 51200, block_duration_s: 0.01, discard_s: 0.0, model: mdof,
          profile: {run_up: {from_rpm: 1000, to_rpm: 5000, seconds: 3.5}}}   # optional trajectory
    outputs: {bag: false, npz: true, features: true}

An axis is a dotted path into the gearbox configuration (integers index lists), ``base`` (the
configuration itself), ``seed`` (of the sensors' noise), ``model`` (mdof / sdof) or a path into
the run section, ``run.*`` (e.g. ``run.profile.run_up.seconds``: the run-up rate). Values: a
list, ``{range: [lo, hi], num: n}`` (inclusive, linear) or ``{range: [lo, hi], step: s}``,
``{uniform|log_uniform: [lo, hi], count: n}``, ``{integers: [lo, hi], count: n}`` (hi
inclusive) or ``{choice: [...], count: n}``. A point whose configuration is invalid is not an
error of the sweep: it is run (and recorded) as an invalid point.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from ..core import OperatingCondition
from ..core.config import EXAMPLES
from ..core.loading import load_example
from ..engine.settings import DECIMATED_RATE_HZ
from ..engine.settings import RunSettings as EngineSettings

__all__ = ["RunPoint", "SweepError", "SweepSpec", "load_sweep", "parse_sweep"]


class SweepError(ValueError):
    """The sweep description is malformed (a run point that is invalid is not a SweepError)."""


class _Strict(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class SweepRun(_Strict):
    """The ``run:`` section: how long each run is, what is left out of its features, and the
    engine's run settings (their bounds are the engine's, ``geardyn_ros.engine.RunSettings``)."""

    duration_s: float = Field(0.2, gt=0.0, le=3600.0)
    sample_rate_hz: float = 51200.0
    block_duration_s: float = 0.01
    discard_s: float = Field(0.0, ge=0.0, description="start-up time left out of the features")
    model: Literal["mdof", "sdof"] = "mdof"
    initial: Literal["steady", "static", "rest"] = "steady"
    # an operating trajectory: {run_up: {from_rpm, to_rpm, seconds}}, {coast_down: {...}} (at the
    # point's torque), {points: [{time_s, speed_rpm | speed_rad_per_s, torque_n_m, ...}]} or a
    # CSV/YAML file (read when the spec is expanded, so workers need no shared files)
    profile: dict[str, Any] | str | None = None

    @model_validator(mode="after")
    def _checks(self) -> SweepRun:
        if self.discard_s >= self.duration_s:
            raise ValueError(
                f"discard_s = {self.discard_s!r} must be shorter than duration_s = {self.duration_s!r}"
            )
        self.settings(seed=0)
        if isinstance(self.profile, dict):
            kinds = set(self.profile) & {"run_up", "coast_down", "points"}
            if len(kinds) != 1 or set(self.profile) != kinds:
                raise ValueError(f"profile = {self.profile!r}: give one of run_up, coast_down, points, "
                                 "or a file")
        return self

    def trajectory(self, base: OperatingCondition):
        """The profile of one run at its configured operating point ``base`` (or None)."""
        from ..engine.profile import Profile

        p = self.profile
        if p is None:
            return None
        if isinstance(p, str):
            raise ValueError(f"run.profile = {p!r}: a file is read when the spec is expanded")
        if "points" in p:
            return Profile.from_rows(p["points"], source="run.profile.points")
        kind = "run_up" if "run_up" in p else "coast_down"
        ramp = p[kind]
        if not isinstance(ramp, dict) or set(ramp) != {"from_rpm", "to_rpm", "seconds"}:
            raise ValueError(f"run.profile.{kind} = {ramp!r}: give from_rpm, to_rpm and seconds")
        rpm = math.pi / 30
        return Profile.ramp(ramp["from_rpm"] * rpm, ramp["to_rpm"] * rpm, ramp["seconds"], base.torque,
                            kind=kind.replace("_", "-"))  # fmt: skip

    def settings(self, *, seed: int, model: str | None = None) -> EngineSettings:
        """The engine's run settings of one run (ValueError naming the bad field)."""
        return EngineSettings.make(origin="run", sample_rate=self.sample_rate_hz,
                                   block_duration=self.block_duration_s, model=model or self.model,
                                   initial=self.initial, seed=seed,
                                   decimated_rate=min(DECIMATED_RATE_HZ, self.sample_rate_hz))  # fmt: skip


class Outputs(_Strict):
    bag: bool = False
    npz: bool = True
    features: bool = True
    harmonics: int = Field(5, ge=1, le=20, description="mesh orders in the features")

    @model_validator(mode="after")
    def _something(self) -> Outputs:
        if not (self.bag or self.npz or self.features):
            raise ValueError("outputs: at least one of bag, npz, features must be true")
        return self


class SweepSpec(_Strict):
    name: str = "sweep"
    base: str = "example_ii_b"
    set: dict[str, Any] = {}
    axes: dict[str, Any] = Field(min_length=1)
    combine: Literal["grid", "zip"] = "grid"
    random_seed: int = 0
    run: SweepRun = SweepRun()
    outputs: Outputs = Outputs()
    source_dir: str = Field("", exclude=True)

    def axis_values(self) -> dict[str, list]:
        """Every axis expanded to its list of values (random draws seeded per axis)."""
        return {name: _expand(name, v, self.random_seed) for name, v in self.axes.items()}

    def points(self) -> list[RunPoint]:
        """The grid, in axis order (the last axis varies fastest); with ``combine: zip`` the
        axes' values taken together, the i-th of each (a Monte Carlo sample when they are draws)."""
        axes = self.axis_values()
        if self.combine == "zip":
            sizes = {name: len(v) for name, v in axes.items()}
            if len(set(sizes.values())) > 1:
                raise SweepError(f"combine: zip needs axes of one length; they have {sizes}")
            combos = zip(*axes.values(), strict=True)
        else:
            combos = itertools.product(*axes.values())
        base_cache: dict[str, dict] = {}
        out = []
        for index, combo in enumerate(combos):
            params = dict(zip(axes, combo, strict=True))
            out.append(self._point(index, params, base_cache))
        return out

    def _point(self, index: int, params: dict, base_cache: dict) -> RunPoint:
        base = params.get("base", self.base)
        if base not in base_cache:
            base_cache[base] = _load_base(base, self.source_dir)
        cfg = copy.deepcopy(base_cache[base])
        settings = {"seed": 0, "model": self.run.model}
        run = self.run.model_dump(exclude_none=True)
        errors = []
        for path, value in [*self.set.items(), *params.items()]:
            if path in ("seed", "model"):
                settings[path] = value
            elif path.startswith("run."):
                try:
                    _assign(run, path[4:], value)
                except (KeyError, IndexError, TypeError) as err:
                    errors.append(f"{path}: {err}")
            elif path != "base":
                try:
                    _assign(cfg, path, value)
                except (KeyError, IndexError, TypeError) as err:
                    errors.append(f"{path}: {err}")
        if isinstance(run.get("profile"), str):  # a file: its points travel with the point
            run["profile"] = {"points": _profile_points(run["profile"], self.source_dir)}
        key = json.dumps({"config": cfg, "settings": settings, "run": run,
                          "outputs": self.outputs.model_dump()}, sort_keys=True, default=str)  # fmt: skip
        run_id = hashlib.sha1(key.encode()).hexdigest()[:12]
        return RunPoint(index=index, run_id=run_id, params=params, config=cfg, seed=int(settings["seed"]),
                        model=settings["model"], error="; ".join(errors), run=run)  # fmt: skip


@dataclass(frozen=True)
class RunPoint:
    """One run of a sweep: its parameters, its full configuration and a stable id (a hash of
    everything that determines its data)."""

    index: int
    run_id: str
    params: dict
    config: dict
    seed: int
    model: str
    error: str = ""  # the axis path could not be applied to the configuration
    run: dict | None = None  # the point's run section (the spec's, with its run.* axes applied)

    def run_settings(self, default: SweepRun) -> SweepRun:
        """The point's run section, validated (ValueError naming the bad field)."""
        if self.run is None:
            return default
        try:
            return SweepRun.model_validate(self.run)
        except ValidationError as err:
            raise ValueError(_format(err, f"run {self.index}: run")) from None

    @property
    def stem(self) -> str:
        return f"run_{self.index:05d}_{self.run_id}"


def _format(err: ValidationError, origin: str) -> str:
    lines = [f"invalid sweep ({origin}):"]
    for e in err.errors():
        loc = ".".join(str(x) for x in e["loc"]) or "(top level)"
        msg = "unknown key" if e["type"] == "extra_forbidden" else e["msg"].removeprefix("Value error, ")
        hidden = isinstance(e.get("input"), dict) or e["type"] == "missing"
        shown = "" if hidden else f" = {e.get('input')!r}"
        lines.append(f"  {loc}{shown}: {msg}")
    return "\n".join(lines)


def _profile_points(path: str, source_dir: str) -> list[dict]:
    """A profile file's points as mappings in SI (checked for form; the model checks it per run)."""
    from ..engine.profile import Profile, ProfileError

    full = Path(path) if Path(path).is_absolute() else Path(source_dir or ".") / path
    try:
        p = Profile.from_file(full)
    except ProfileError as err:
        raise SweepError(f"run.profile: {err}") from None
    table = p.as_dict()
    table.pop("source")
    return [dict(zip(table, row, strict=True)) for row in zip(*table.values(), strict=True)]


def _load_base(base: str, source_dir: str) -> dict:
    if base in EXAMPLES:
        return load_example(base).model_dump(mode="json")
    path = Path(base) if Path(base).is_absolute() else Path(source_dir or ".") / base
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise SweepError(f"base = {base!r}: not a built-in example ({', '.join(EXAMPLES)}) and cannot read "
                         f"{path}: {err.strerror}") from None  # fmt: skip
    except yaml.YAMLError as err:
        raise SweepError(f"base = {base!r}: {path} is not valid YAML: {err}") from None
    if not isinstance(data, dict):
        raise SweepError(f"base = {base!r}: {path} does not hold a configuration mapping")
    return data


def _assign(cfg: dict, path: str, value) -> None:
    """Set cfg[a][b][0][c] = value for the path ``a.b.0.c`` (creating mappings on the way)."""
    parts = path.split(".")
    value = copy.deepcopy(value)  # points never share a mutable value
    node: Any = cfg
    for i, part in enumerate(parts[:-1]):
        nxt = parts[i + 1]
        if isinstance(node, list):
            node = node[int(part)]
            continue
        if node.get(part) is None:
            node[part] = [] if nxt.isdigit() else {}
        node = node[part]
    last = parts[-1]
    if isinstance(node, list):
        idx = int(last)
        if idx == len(node):
            node.append(value)
        else:
            node[idx] = value
    else:
        node[last] = value


def _expand(name: str, v, random_seed: int) -> list:
    """An axis' values: a list, a range or random draws (seeded by the sweep and the axis name)."""
    if isinstance(v, list):
        if not v:
            raise SweepError(f"axes.{name}: the list of values is empty")
        return v
    if not isinstance(v, dict):
        return [v]
    rng = np.random.default_rng([random_seed, zlib.crc32(name.encode())])
    kinds = set(v) & {"range", "uniform", "log_uniform", "integers", "choice"}
    if len(kinds) != 1:
        raise SweepError(
            f"axes.{name} = {v!r}: give a list, or one of range, uniform, log_uniform, integers, choice"
        )
    kind = kinds.pop()
    allowed = {"range": {"range", "num", "step"}}.get(kind, {kind, "count"})
    if set(v) - allowed:
        raise SweepError(f"axes.{name}: unknown keys {sorted(set(v) - allowed)} for {kind}")
    arg = v[kind]
    if kind == "choice":
        if not isinstance(arg, list) or not arg:
            raise SweepError(f"axes.{name}.choice must be a non-empty list")
        return [arg[i] for i in rng.integers(0, len(arg), _count(name, v))]
    if not (isinstance(arg, list) and len(arg) == 2 and all(isinstance(a, int | float) for a in arg)):
        raise SweepError(f"axes.{name}.{kind} = {arg!r} must be [low, high]")
    lo, hi = arg
    if kind == "range":
        if "num" in v:
            n = v["num"]
            if not (isinstance(n, int) and n >= 1):
                raise SweepError(f"axes.{name}.num = {n!r} must be a positive integer")
            return [float(x) for x in np.linspace(lo, hi, n)]
        step = v.get("step")
        if not (isinstance(step, int | float) and step > 0):
            raise SweepError(f"axes.{name}: range needs num (a count) or step > 0")
        n = math.floor((hi - lo) / step + 1e-9) + 1
        return [float(lo + i * step) for i in range(max(n, 0))]
    n = _count(name, v)
    if kind == "uniform":
        return [float(x) for x in rng.uniform(lo, hi, n)]
    if kind == "log_uniform":
        if lo <= 0 or hi <= 0:
            raise SweepError(f"axes.{name}.log_uniform = {arg!r}: both bounds must be positive")
        return [float(x) for x in np.exp(rng.uniform(math.log(lo), math.log(hi), n))]
    return [int(x) for x in rng.integers(int(lo), int(hi) + 1, n)]


def _count(name: str, v: dict) -> int:
    n = v.get("count")
    if not (isinstance(n, int) and n >= 1):
        raise SweepError(f"axes.{name}.count = {n!r} must be a positive integer (how many draws)")
    return n


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and validate a sweep YAML; SweepError names what is wrong."""
    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8"))
    except OSError as err:
        raise SweepError(f"cannot read the sweep {p}: {err.strerror}") from None
    except yaml.YAMLError as err:
        raise SweepError(f"{p} is not valid YAML: {err}") from None
    return parse_sweep(data, origin=str(p), source_dir=str(p.parent.resolve()))


def parse_sweep(data, *, origin: str = "<dict>", source_dir: str = "") -> SweepSpec:
    if not isinstance(data, dict):
        raise SweepError(f"invalid sweep ({origin}): the top level must be a mapping")
    try:
        spec = SweepSpec.model_validate({**data, "source_dir": source_dir})
    except ValidationError as err:
        raise SweepError(_format(err, origin)) from None
    if spec.combine == "zip":
        spec.points()  # unequal axes fail here, before anything runs
    spec.axis_values()  # malformed axes fail here, before anything runs
    if spec.base not in EXAMPLES:
        _load_base(spec.base, source_dir)
    return spec
