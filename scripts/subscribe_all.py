#!/usr/bin/env python3
"""A consumer for the benchmarks: one raw subscription (nothing deserialised) on every topic the
node publishes under ``/gearbox``, spun by one executor until the process is ended or the process
that started it ends. Prints ``ready`` once its subscriptions exist.

    python scripts/subscribe_all.py
"""

import os

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

from geardyn_ros.ros.outputs import block_topics, message_class


def main() -> None:
    rclpy.init()
    node = rclpy.create_node("subscribe_all")
    subs = [node.create_subscription(message_class(t), f"/gearbox/{rel}", lambda m: None, 10, raw=True)
            for rel, t in block_topics().items()]  # fmt: skip
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    print(f"ready: {len(subs)} subscriptions", flush=True)
    parent = os.getppid()
    try:
        while os.getppid() == parent:  # a benchmark that fails leaves no subscriber behind
            ex.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):  # ended by its benchmark (SIGTERM/SIGINT)
        pass


if __name__ == "__main__":
    main()
