"""What the commands share: the command record, argument types and groups, and the gear system
and operating point from the command line."""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..core import EXAMPLES, GearSystem, OperatingCondition, load_config, load_example
from ..core.units import rad_per_s_from_rpm

__all__ = ["DEFAULT_EXAMPLE", "CliError", "Command", "finite", "positive"]

DEFAULT_EXAMPLE = "example_ii_b"


class CliError(Exception):
    """A command-line value that cannot be used (printed as ``geardyn: error: ...``, exit 2)."""


@dataclass(frozen=True)
class Command:
    """One ``geardyn`` command. ``run(args)`` returns a result mapping, printed as one JSON object
    with ``--json`` or by ``human(result)`` otherwise; a command without ``human`` prints as it goes
    and returns its exit status. ``ros_args``: the command takes ``--ros-args ...`` (in
    ``args.ros_args``). ``json_option``: ``--json`` is added to the command's parser (a command with
    subcommands adds it to each of them instead)."""

    name: str
    help: str
    arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], dict | int]
    human: Callable[[dict], None] | None = None
    ros_args: bool = False
    description: str | None = None
    json_option: bool = True


def positive(kind):
    def parse(text: str):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not (math.isfinite(v) and v > 0):
            raise argparse.ArgumentTypeError(f"{text!r} must be a positive finite number")
        return v

    return parse


def finite(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{text!r} must be finite")
    return v


def add_source(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--example", choices=EXAMPLES, help=f"built-in example (default {DEFAULT_EXAMPLE})")
    g.add_argument("--config", type=Path, help="gearbox configuration YAML file")


def add_op(p: argparse.ArgumentParser) -> None:
    p.add_argument("--speed-rpm", type=positive(float), help="pinion speed [rpm]")
    p.add_argument("--torque-nm", type=finite, help="pinion input torque [N m]")
    p.add_argument("--oil-temp-c", type=finite, help="oil temperature [degC]")


def add_rerun(p: argparse.ArgumentParser, default: str | None = None) -> None:
    g = p.add_argument_group("Rerun")
    g.add_argument(
        "--rerun",
        metavar="TARGET",
        default=default,
        help="spawn | connect[:URL] | serve[:HOST:PORT] (web viewer, localhost by default) | FILE.rrd",
    )
    g.add_argument(
        "--rerun-rate",
        type=positive(float),
        default=1000.0,
        metavar="HZ",
        help="decimation buckets per second (default 1000)",
    )
    g.add_argument(
        "--rerun-decimation",
        choices=["minmax", "stride", "none"],
        default="minmax",
        help="minmax: min and max of each bucket (default); stride: every N-th; none",
    )


def system_from(args) -> GearSystem:
    cfg = load_config(args.config) if args.config else load_example(args.example or DEFAULT_EXAMPLE)
    return GearSystem.from_config(cfg)


def op_from(args, system: GearSystem, **extra) -> OperatingCondition:
    """The configuration's operating point with the command line's speed, torque and oil temperature."""
    given = {
        "speed": rad_per_s_from_rpm(args.speed_rpm) if args.speed_rpm else None,
        "torque": args.torque_nm,
        "oil_temp_c": args.oil_temp_c,
    }
    try:
        return OperatingCondition.from_config(
            system.config, **{k: v for k, v in given.items() if v is not None}, **extra
        )
    except ValueError as err:
        raise CliError(str(err)) from None


def rerun_settings(args):
    from ..viz.rerun_sink import RerunSettings

    try:
        return RerunSettings(rate=args.rerun_rate, decimation=args.rerun_decimation)
    except ValueError as err:
        raise CliError(str(err)) from None


def rerun_sink(args, system: GearSystem):
    """The Rerun sink asked for with --rerun, or None."""
    if not args.rerun:
        return None
    from ..viz.rerun_sink import RerunSink, open_recording

    settings = rerun_settings(args)
    try:
        rec, _ = open_recording(args.rerun, system, recording_id=f"geardyn-{system.config.name}")
    except ValueError as err:
        raise CliError(str(err)) from None
    return RerunSink(system, rec, settings)


@contextlib.contextmanager
def progress_bar(total_seconds: float, mesh_frequency: float):
    """A tqdm bar on a terminal for long runs; yields the engine's progress callback."""
    bar = None
    if sys.stderr.isatty() and total_seconds * mesh_frequency > 2e4:
        from tqdm import tqdm

        bar = tqdm(unit="sample", unit_scale=True, file=sys.stderr)

    def progress(done: int, total: int) -> None:
        if bar is not None:
            bar.total = total
            bar.update(done - bar.n)

    try:
        yield progress
    finally:
        if bar is not None:
            bar.close()
