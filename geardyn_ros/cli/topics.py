"""``geardyn topics``: the topics of the ROS graph (for machines without the ros2 CLI)."""

from __future__ import annotations

from .base import Command, positive


def arguments(p) -> None:
    p.add_argument("--wait", type=positive(float), default=1.5, help="discovery time [s]")


def run(args) -> int:
    from ..ros import tools

    return tools.topics(args.wait)


COMMAND = Command("topics", "list the topics of the ROS graph", arguments, run)
