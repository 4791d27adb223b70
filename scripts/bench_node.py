#!/usr/bin/env python3
"""Benchmark of the ROS 2 node at its defaults (example_ii_b, 51.2 kHz, 10 ms blocks).

Runs the node as its own process, four times:

* real-time mode for ``--seconds`` of simulated time: its CPU use over the steady part of
  the run (fraction of one core, from /proc), and the p50 / p99 / max lateness of block
  publication that the node measures against its absolute schedule (from /diagnostics);
* the same while recording every topic to an MCAP bag (``--record``, zstd): the overhead
  of recording, and the bag's size and write rate;
* the same while logging to Rerun (``--rerun FILE.rrd``, default decimation): the overhead of
  the Rerun sink (its own thread), and the .rrd size per simulated second;
* simulated-time mode, as fast as it can: the achieved real-time factor, from the stamps
  and arrival times of the blocks received here.

    python scripts/bench_node.py [--json] [--seconds 10]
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

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geardyn_msgs.msg import SignalBlock
from proc_stats import cpu_seconds


def _run(node, params: list[str], on_block, timeout: float, options: tuple[str, ...] = ()):
    args = [sys.executable, "-m", "geardyn_ros", "node", *options, "--ros-args"]
    for p in params:
        args += ["-p", p]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    while proc.poll() is None and time.monotonic() - t0 < timeout:
        rclpy.spin_once(node, timeout_sec=0.01)
        on_block(proc)
    for _ in range(50):
        rclpy.spin_once(node, timeout_sec=0.01)
    if proc.poll() is None:
        proc.terminate()
    proc.wait()
    return proc


def measure_realtime(node, blocks: list, diags: list, seconds: float, params: list[str],
                     options: tuple[str, ...] = ()) -> dict:  # fmt: skip
    """Run the node in real time for ``seconds`` with ``params``: its CPU over the steady part (from
    /proc, once 100 blocks are in until 20 before the end) and the lateness and misses it reports
    (/diagnostics). ``blocks`` and ``diags`` are the lists the caller's subscriptions append to."""
    cpu: dict[str, float] = {}
    blocks.clear()
    diags.clear()

    def sample_cpu(proc):
        n = len(blocks)
        if "t1" not in cpu and n >= 100:  # 1 s in: the start-up is over
            cpu["t1"], cpu["c1"] = time.monotonic(), cpu_seconds(proc.pid)
        if "t1" in cpu and n <= int(seconds * 100) - 20 and proc.poll() is None:
            with contextlib.suppress(FileNotFoundError, ProcessLookupError):  # the steady part
                cpu["t2"], cpu["c2"] = time.monotonic(), cpu_seconds(proc.pid)

    _run(node, [f"max_duration:={seconds}", *params], sample_cpu, seconds + 30, options)
    values = {kv.key: kv.value for kv in diags[-1].status[0].values}
    return {
        "cpu_fraction": (cpu["c2"] - cpu["c1"]) / (cpu["t2"] - cpu["t1"]),
        "lateness_p50_ms": float(values["block_latency_p50_ms"]),
        "lateness_p99_ms": float(values["block_latency_p99_ms"]),
        "lateness_max_ms": float(values["block_latency_max_ms"]),
        "deadline_misses": int(values["deadline_misses"]),
        "blocks_received": len(blocks),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--seconds", type=float, default=10.0)
    args = ap.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", str(30 + os.getpid() % 60))
    rclpy.init()
    node = rclpy.create_node("bench_node")
    blocks: list[tuple[float, float]] = []  # (stamp, arrival)
    diags: list[DiagnosticArray] = []

    def on_mesh(msg):
        blocks.append((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, time.monotonic()))

    node.create_subscription(SignalBlock, "/gearbox/mesh", on_mesh, 1000)
    node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 100)

    # ---- real time, without and with recording ---------------------------------------------
    total = args.seconds

    def realtime(options: tuple[str, ...] = ()) -> dict:
        return measure_realtime(node, blocks, diags, total, [], options)

    plain = realtime()
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "bench.mcap"
        recording = realtime(("--record", str(bag)))
        recording["bag_bytes"] = bag.stat().st_size
    recording["bag_mb_per_s"] = recording["bag_bytes"] / 1e6 / total
    with tempfile.TemporaryDirectory() as tmp:
        rrd = Path(tmp) / "bench.rrd"
        rerun = realtime(("--rerun", str(rrd)))
        rerun["rrd_mb_per_s"] = rrd.stat().st_size / 1e6 / total

    # ---- simulated time, as fast as possible -----------------------------------------------
    blocks.clear()
    _run(node, [f"max_duration:={total}", "time_mode:=sim"], lambda proc: None, total + 60)
    (s0, a0), (s1, a1) = blocks[min(10, len(blocks) - 1)], blocks[-1]
    sim_rtf = (s1 - s0) / (a1 - a0)
    node.destroy_node()
    rclpy.shutdown()

    res = {
        "example": "example_ii_b", "sample_rate_hz": 51200.0, "block_duration_s": 0.01,
        "simulated_s": total, "realtime": plain, "realtime_recording": recording, "realtime_rerun": rerun,
        "sim_time_rtf": sim_rtf, "sim_blocks_received": len(blocks),
    }  # fmt: skip
    if args.json:
        print(json.dumps(res))
        return
    print(f"node at defaults, {total:g} s simulated")
    runs = (("real time", plain), ("real time + --record", recording), ("real time + --rerun", rerun))
    for name, r in runs:
        print(f"  {name}: CPU {100 * r['cpu_fraction']:.1f} % of one core (target < 25 %), "
              f"{r['blocks_received']} blocks received, {r['deadline_misses']} deadline misses")  # fmt: skip
        print(f"    lateness p50 / p99 / max: {r['lateness_p50_ms']:.2f} / {r['lateness_p99_ms']:.2f} / "
              f"{r['lateness_max_ms']:.2f} ms (target p99 < 2 ms)")  # fmt: skip
    print(f"  recording overhead: CPU x{recording['cpu_fraction'] / plain['cpu_fraction']:.2f}, "
          f"bag {recording['bag_mb_per_s']:.2f} MB per simulated s (zstd)")  # fmt: skip
    print(f"  Rerun overhead: CPU x{rerun['cpu_fraction'] / plain['cpu_fraction']:.2f}, "
          f".rrd {rerun['rrd_mb_per_s']:.2f} MB per simulated s")  # fmt: skip
    print(f"  simulated time, as fast as possible: real-time factor {sim_rtf:.1f} (target >= 10)")


if __name__ == "__main__":
    main()
