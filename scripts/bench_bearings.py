#!/usr/bin/env python3
"""What a rolling-element bearing defect costs at the defaults (example_ii_b, 51.2 kHz, 10 ms blocks).

Two measurements, each inside one run so that the ratios hold on a shared host:

* in-process, the engine's work per block (physics, the bearings' stage, the sensors) for a
  healthy gearbox, one outer-race defect, and one outer-race defect with a 1 mm root crack on
  pinion tooth 3, in alternating turns of ``--blocks`` blocks (median of the turns);
* the node in real time for ``--seconds`` with the same bearing defect and tooth crack set as
  parameters, beside the healthy node in the same run: its CPU use, deadline misses and block
  lateness (from /diagnostics).

    python scripts/bench_bearings.py [--json] [--seconds 10] [--turns 7]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

BEARING = "[{kind: outer_race, bearing: pinion, width_m: 0.0005, depth_m: 0.0001}]"
CRACK = "[{kind: root_crack, gear: pinion, tooth: 3, crack_depth_m: 0.001}]"


def engine_costs(blocks: int, turns: int) -> dict:
    from geardyn_ros.core import GearSystem, OperatingCondition
    from geardyn_ros.core.config import parse_bearing_faults, parse_tooth_faults
    from geardyn_ros.core.loading import load_example
    from geardyn_ros.engine.engine import Engine
    from geardyn_ros.engine.settings import RunSettings
    from geardyn_ros.engine.sources import Constant

    system = GearSystem.from_config(load_example("example_ii_b"))
    cfg = system.config
    crack = OperatingCondition.from_config(cfg, tooth_faults=parse_tooth_faults(CRACK, cfg))
    engines = {
        "healthy": Engine(system, RunSettings()),
        "bearing": Engine(system, RunSettings()),
        "bearing_and_crack": Engine(system, RunSettings(), Constant(crack)),
    }
    for name in ("bearing", "bearing_and_crack"):
        engines[name].set_bearing_faults(parse_bearing_faults(BEARING, cfg))
    for e in engines.values():  # build, compile, fill the caches
        for _ in range(50):
            e.step()
    times: dict[str, list[float]] = {k: [] for k in engines}
    for _ in range(turns):
        for name, e in engines.items():
            t0 = time.perf_counter()
            for _ in range(blocks):
                e.step()
            times[name].append((time.perf_counter() - t0) / blocks)
    out = {k: statistics.median(v) * 1e6 for k, v in times.items()}  # us per block
    return {
        "us_per_block": out,
        "rtf": {k: 0.01 / (v * 1e-6) for k, v in out.items()},
        "bearing_over_healthy": out["bearing"] / out["healthy"],
        "bearing_and_crack_over_healthy": out["bearing_and_crack"] / out["healthy"],
    }


def node_runs(seconds: float) -> dict:
    import rclpy
    from bench_node import measure_realtime
    from diagnostic_msgs.msg import DiagnosticArray
    from geardyn_msgs.msg import SignalBlock

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", str(30 + os.getpid() % 60))
    rclpy.init()
    node = rclpy.create_node("bench_bearings")
    blocks: list[float] = []
    diags: list[DiagnosticArray] = []
    node.create_subscription(SignalBlock, "/gearbox/mesh", lambda m: blocks.append(m), 1000)
    node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 100)

    def realtime(params: list[str]) -> dict:
        return measure_realtime(node, blocks, diags, seconds, params)

    try:
        healthy = realtime([])
        # quoted: a bare [..] would be read as a YAML list, not the string the parameters take
        faulty = realtime([f"bearing_faults:='{BEARING}'", f"tooth_faults:='{CRACK}'"])
    finally:
        node.destroy_node()
        rclpy.shutdown()
    return {"healthy": healthy, "bearing_and_crack": faulty,
            "cpu_ratio": faulty["cpu_fraction"] / healthy["cpu_fraction"]}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated time of each node run")
    ap.add_argument("--blocks", type=int, default=100, help="blocks per in-process turn")
    ap.add_argument("--turns", type=int, default=7)
    ap.add_argument("--no-node", action="store_true", help="in-process costs only")
    args = ap.parse_args()
    res = {"engine": engine_costs(args.blocks, args.turns)}
    if not args.no_node:
        res["node"] = node_runs(args.seconds)
    if args.json:
        print(json.dumps(res))
        return
    e = res["engine"]
    print("engine work per 10 ms block (physics + bearings + sensors), median of the turns:")
    for k, v in e["us_per_block"].items():
        print(f"  {k:18s} {v:7.0f} us  (real-time factor {e['rtf'][k]:.1f})")
    print(f"  ratio to healthy: bearing defect {e['bearing_over_healthy']:.2f}, "
          f"bearing defect + root crack {e['bearing_and_crack_over_healthy']:.2f}")  # fmt: skip
    if "node" in res:
        n = res["node"]
        for k in ("healthy", "bearing_and_crack"):
            r = n[k]
            print(f"node in real time, {k}: CPU {100 * r['cpu_fraction']:.1f} % of a core, "
                  f"{r['deadline_misses']} deadline misses, lateness p99 {r['lateness_p99_ms']:.2f} ms, "
                  f"max {r['lateness_max_ms']:.2f} ms, {r['blocks_received']} blocks")  # fmt: skip
        print(f"  CPU ratio (bearing defect + crack / healthy): {n['cpu_ratio']:.2f}")


if __name__ == "__main__":
    main()
