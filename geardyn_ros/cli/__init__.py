"""``geardyn``: the command-line interface, one module per command.

Each module defines ``COMMAND`` (a :class:`~geardyn_ros.cli.base.Command`: its name, help, its
arguments, what it runs and how its result prints); ``COMMANDS`` lists them in the order of
``geardyn --help``. Commands with a result print it as text, or with ``--json`` as one JSON object
on stdout. Errors go to stderr as ``geardyn: error: ...`` with exit status 2.
"""

from __future__ import annotations

import argparse
import json
import sys

from .. import __version__
from ..core import ConfigError, DivergenceError
from . import bag, echo, friction, info, node, replay, simulate, sweep, topics, validate, view
from .base import CliError, Command

__all__ = ["COMMANDS", "build_parser", "main"]

COMMANDS: tuple[Command, ...] = tuple(m.COMMAND for m in (node, topics, echo, info, friction, simulate, view,
                                                          validate, sweep, bag, replay))  # fmt: skip


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="geardyn", description="geardyn: the virtual spur-gear test rig")
    p.add_argument("--version", action="version", version=f"geardyn_ros {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    for c in COMMANDS:
        q = sub.add_parser(c.name, help=c.help, description=c.description or c.help)
        c.arguments(q)
        if c.human is not None and c.json_option:
            q.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    return p


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    by_name = {c.name: c for c in COMMANDS}
    command = by_name.get(argv[0]) if argv else None
    ros_args: list[str] = []
    if command is not None and command.ros_args and "--ros-args" in argv:  # the rest is for ROS
        cut = argv.index("--ros-args")
        argv, ros_args = argv[:cut], argv[cut:]
    args = build_parser().parse_args(argv)
    args.argv, args.ros_args = argv, ros_args
    command = by_name[args.command]
    try:
        res = command.run(args)
    except (ConfigError, CliError, DivergenceError, ValueError, RuntimeError) as err:  # e.g. no viewer
        print(f"geardyn: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("geardyn: interrupted", file=sys.stderr)
        return 130
    if command.human is None:
        return int(res)
    if args.json:
        json.dump(res, sys.stdout)
        sys.stdout.write("\n")
    else:
        command.human(res)
    return 0
