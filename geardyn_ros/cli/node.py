"""``geardyn node [--record PATH ...] [--ros-args ...]``: the ROS 2 node until Ctrl-C / SIGTERM."""

from __future__ import annotations

from .base import Command


def arguments(p) -> None:
    p.add_argument("--record", metavar="PATH", help="record every published topic to PATH (.mcap)")
    p.add_argument("--compression", choices=["zstd", "lz4", "none"], help="chunk compression (default zstd)")
    p.add_argument("--split-size", type=float, metavar="MB", help="start a new bag file every MB megabytes")
    p.add_argument("--split-duration", type=float, metavar="S", help="start a new bag file every S seconds")
    p.add_argument(
        "--rerun", metavar="TARGET", help="Rerun: spawn, connect[:URL], serve[:HOST:PORT] or FILE.rrd"
    )


def run(args) -> int:
    from ..ros.node import main

    params = {
        "record": args.record,
        "record_compression": args.compression,
        "record_split_size": args.split_size,
        "record_split_duration": args.split_duration,
        "rerun": args.rerun,
    }
    extra = [x for k, v in params.items() if v is not None for x in ("-p", f"{k}:={v}")]
    ros = args.ros_args[1:] if args.ros_args else []
    return main(["geardyn", *(["--ros-args", *extra, *ros] if extra or args.ros_args else [])])


COMMAND = Command(
    "node",
    "run the ROS 2 node (node parameters: --ros-args -p name:=value ...)",
    arguments,
    run,
    ros_args=True,
    description="Run the virtual gearbox node until Ctrl-C / SIGTERM. Node parameters: "
    "--ros-args -p name:=value (see docs/node.md).",
)
