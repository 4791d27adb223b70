#!/usr/bin/env python3
"""Benchmark of `geardyn replay`: timing fidelity and cost.

Writes a bag with ``geardyn simulate`` (Example II-B at its defaults, ``--seconds`` long), replays
it at ``--rate`` in its own process while this process subscribes to every topic, and prints:

* the inter-message timing error: for consecutive messages of a topic, the interval between
  their publication (the publisher's DDS source timestamps) minus the interval between their
  recorded log times; p50 / p95 / p99 / max over all topics;
* messages delivered, and the replay process's CPU use (fraction of one core).

    python scripts/bench_replay.py [--json] [--seconds 5] [--rate 1]

BENCH_VERBOSE=1 also prints the ten worst intervals (error, log time, topic).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import rclpy
from proc_stats import cpu_seconds

from geardyn_ros.bag import Bag
from geardyn_ros.ros.outputs import message_class


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--rate", type=float, default=1.0)
    args = ap.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", str(30 + os.getpid() % 60))
    geardyn = [sys.executable, "-m", "geardyn_ros"]
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "bench.mcap"
        subprocess.run([*geardyn, "simulate", "--duration", str(args.seconds), "--out", str(bag), "--json"],
                       check=True, stdout=subprocess.DEVNULL)  # fmt: skip
        info = Bag(bag).info()
        log = {t: np.array([m.log_time_ns for m in Bag(bag).messages([t])]) for t in info.topics}
        rclpy.init()
        node = rclpy.create_node("bench_replay")
        got: dict[str, list[int]] = {t: [] for t in info.topics}
        for t in info.topics.values():
            node.create_subscription(message_class(t.type_name), t.name,
                                     lambda _d, i, n=t.name: got[n].append(i["source_timestamp"]), 5000,
                                     raw=True)  # fmt: skip
        proc = subprocess.Popen([*geardyn, "replay", str(bag), "--rate", str(args.rate),
                                 "--wait-for-subscribers", str(len(info.topics))],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)  # fmt: skip
        cpu0 = t0 = None
        cpu1 = t1 = None
        while proc.poll() is None:
            rclpy.spin_once(node, timeout_sec=0.01)
            n = sum(map(len, got.values()))
            if cpu0 is None and n > 0:
                cpu0, t0 = cpu_seconds(proc.pid), time.monotonic()
            elif cpu0 is not None and n < info.message_count:
                with contextlib.suppress(FileNotFoundError, ProcessLookupError):
                    cpu1, t1 = cpu_seconds(proc.pid), time.monotonic()
        end = time.monotonic()
        while time.monotonic() - end < 0.5:
            rclpy.spin_once(node, timeout_sec=0.01)
        err = proc.stderr.read()
        node.destroy_node()
        rclpy.shutdown()
    errors = []
    worst = []
    for t, sent in got.items():
        if len(sent) == len(log[t]) and len(sent) > 1:
            expected = np.diff(log[t]) / args.rate
            e = np.abs(np.diff(np.array(sent)) - expected) * 1e-6
            errors.append(e)
            worst += [(float(e[k]), float(log[t][k + 1] * 1e-9), t) for k in np.argsort(e)[-3:]]
    if os.environ.get("BENCH_VERBOSE"):
        print(sorted(worst)[-10:])
    e = np.concatenate(errors) if errors else np.zeros(1)
    res = {
        "seconds": args.seconds, "rate": args.rate, "messages_in_bag": info.message_count,
        "messages_received": int(sum(map(len, got.values()))),
        "interval_error_ms": dict(zip(("p50", "p95", "p99", "max"),
                                      np.percentile(e, [50, 95, 99, 100]).tolist(), strict=True)),
        "replay_cpu_fraction": (cpu1 - cpu0) / (t1 - t0) if cpu1 is not None and t1 > t0 else None,
        "replay_summary": err.strip().splitlines()[-1] if err.strip() else "",
    }  # fmt: skip
    if args.json:
        print(json.dumps(res))
        return
    ie = res["interval_error_ms"]
    print(f"replay of {args.seconds:g} s (Example II-B defaults) at rate {args.rate:g}: "
          f"{res['messages_received']} of {res['messages_in_bag']} messages received")  # fmt: skip
    print(f"  inter-message timing error p50 / p95 / p99 / max: {ie['p50']:.3f} / {ie['p95']:.3f} / "
          f"{ie['p99']:.3f} / {ie['max']:.3f} ms (target 1 ms)")  # fmt: skip
    if res["replay_cpu_fraction"] is not None:
        print(f"  replay CPU {100 * res['replay_cpu_fraction']:.1f} % of one core")
    print(f"  {res['replay_summary']}")


if __name__ == "__main__":
    main()
