"""``geardyn replay BAG...``: republish a recorded bag's topics with their original timing."""

from __future__ import annotations

from .base import Command


def arguments(p) -> None:
    from ..ros.replay import add_arguments

    add_arguments(p)


def run(args) -> int:
    from ..ros.replay import run as replay

    return replay(args, args.ros_args)


COMMAND = Command(
    "replay",
    "republish a recorded bag's topics with their original timing",
    arguments,
    run,
    ros_args=True,
    description="Republish a recorded bag's topics with their original timing.",
)
