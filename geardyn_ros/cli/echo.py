"""``geardyn echo TOPIC``: messages of a topic as JSON lines (for machines without the ros2 CLI)."""

from __future__ import annotations

from .base import Command, positive


def arguments(p) -> None:
    p.add_argument("topic")
    p.add_argument("--count", type=positive(int), default=1)
    p.add_argument("--timeout", type=positive(float), default=10.0)
    p.add_argument("--full", action="store_true", help="print long arrays in full")


def run(args) -> int:
    from ..ros import tools

    return tools.echo(args.topic, count=args.count, timeout=args.timeout, full=args.full)


COMMAND = Command("echo", "print messages of a topic as JSON lines", arguments, run)
