#!/usr/bin/env python3
"""Benchmark of moving operating points (issue 14), each figure a ratio or a count of one run.

* offline: a run-up of Example II-B from 1000 to 5000 rpm over ``--runup-seconds`` (engine only,
  in this process), against the same run at a constant 3000 rpm: the wall-time ratio, without
  and with a 1 mm root crack on pinion tooth 3 (target <= 1.25), with the default build threads and
  without, and what each new operating point (every block of the run-up) costs beyond a block at a
  standing one; and the same as whole ``geardyn simulate`` commands (start-up included, as a user
  waits for them); each the median of ``--pairs`` runs of every case in turn, with the speed
  families' members kept on disk by a first run-up, whose own figures are given as *cold* (an
  empty store of the benchmark's own);
* torque steps in one process with the node's builder (10 ms blocks, no messaging): how many
  blocks after the one that asks a new torque is in force (0: in that block, as an interim point
  until its own build is in), how many until the new point's own build is, and what the block
  that asks costs, without and with the tooth fault;
* hardware in the loop: the node in real time with recording on, for ``--seconds``, while an
  independent rclpy client (this process) sends ``cmd/torque`` as a 1 Hz sine (56.5 +- 20 N m) and
  ``cmd/speed`` as a 0.5 Hz sine (510 +- 50 rad/s) at 100 Hz: the node's deadline misses and block
  lateness p99 (its /diagnostics), then ten torque steps and the wall time from each to the first
  /gearbox/state that reports it, median and max, the max of the steps to a point built before
  and to a new one (target: one block + 5 ms), and each step's delay in two (to the due instant of
  the block that carries it; from there to the state's arrival); without and with the tooth fault;
  the same again with the stepping thread under the normal scheduler (``realtime_priority:=0``;
  the default puts it under SCHED_FIFO where this machine permits it); and the same node at a
  standing operating point (no set-points; the steps at the end only), what messaging alone costs;
  beside each HIL case, the host's own wake-up latency (``host_latency.py``, a probe process per
  CPU), and how many of the misses came in a second in which a probe woke 5 ms late or more.

    python scripts/bench_trajectory.py [--json] [--seconds 10] [--runup-seconds 1] [--pairs 3]
                                       [--hil-only | --offline-only] [--param lookahead:=0 ...]
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import host_latency
import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geardyn_msgs.msg import GearboxState
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Float64

from geardyn_ros.core import GearSystem, OperatingCondition, Stepper, load_example
from geardyn_ros.core.config import ToothFault
from geardyn_ros.engine import (
    Collector,
    Constant,
    Engine,
    Profile,
    ProfileSource,
    RunSettings,
    SetPoints,
    default_build_threads,
)

CRACK = {"kind": "root_crack", "gear": "pinion", "tooth": 3, "crack_depth_m": 0.001}
CRACK_PARAMETER = '"[{kind: root_crack, gear: pinion, tooth: 3, crack_depth_m: 0.001}]"'  # a YAML string


def offline(seconds: float, faults: tuple, pairs: int = 3) -> dict:
    """The engine in this process and whole commands (``commands``), each with a store of its own
    (``GEARDYN_CACHE_DIR``, see ``core/disk_cache``): the first run-up of a configuration builds its
    speed families' members and stores them (*cold*), every later one takes them from the store
    (*warm*: the ratios)."""
    system = GearSystem.from_config(load_example("example_ii_b"))
    base = OperatingCondition.from_config(system.config, tooth_faults=faults)
    settings = RunSettings()
    samples = round(seconds * settings.sample_rate)
    rpm = math.pi / 30
    runup = Profile.ramp(1000 * rpm, 5000 * rpm, seconds, base.torque)
    constant = Constant(OperatingCondition.from_config(system.config, speed=3000 * rpm, tooth_faults=faults))
    threads = default_build_threads()
    profile = ProfileSource(runup, base, block_seconds=settings.block_seconds)
    runs = {"constant": (constant, 0), "run_up_serial": (profile, 0), "run_up": (profile, threads)}

    def wall(source, n: int) -> float:
        engine = Engine(system, settings, source, build_threads=n)
        t0 = time.perf_counter()
        engine.run([Collector(keep=1)], samples=samples, report_rtf=False)
        return time.perf_counter() - t0

    with _store() as store:
        wall(constant, 0)  # (a warm-up: compiled kernels loaded)
        cold = wall(profile, threads)
        walls: dict[str, list] = {name: [] for name in runs}
        for _ in range(pairs):  # in turn: the host's speed drifts
            for name, (source, n) in runs.items():
                walls[name].append(wall(source, n))
        stored_mb = sum(f.stat().st_size for f in Path(store).rglob("*")) / 1e6
    med = {name: statistics.median(w) for name, w in walls.items()}
    blocks = samples // settings.block_samples  # each block of the run-up is a new operating point
    return {"constant_wall_s": med["constant"], "run_up_wall_s": med["run_up"],
            "run_up_serial_wall_s": med["run_up_serial"], "run_up_cold_wall_s": cold,
            "build_threads": threads,
            "ratio": med["run_up"] / med["constant"], "ratio_cold": cold / med["constant"],
            "ratio_serial": med["run_up_serial"] / med["constant"],
            "new_point_ms": (med["run_up"] - med["constant"]) / blocks * 1e3, "stored_mb": stored_mb,
            "pairs": pairs, "commands": commands(seconds, faults, pairs)}  # fmt: skip


@contextlib.contextmanager
def _store():
    """A store of the speed families' members of its own, empty, for the runs of this process and
    the commands it starts (``GEARDYN_CACHE_DIR``)."""
    before = os.environ.get("GEARDYN_CACHE_DIR")
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["GEARDYN_CACHE_DIR"] = tmp
        try:
            yield tmp
        finally:
            if before is None:
                os.environ.pop("GEARDYN_CACHE_DIR")
            else:
                os.environ["GEARDYN_CACHE_DIR"] = before


def commands(seconds: float, faults: tuple, pairs: int = 3) -> dict:
    """The user's view: wall times of whole ``geardyn simulate`` commands (start-up, the model, the
    run, the summary) of the run-up (build threads as by default, and none) and of the constant run,
    each the median of ``pairs`` runs in turn, with the members stored by a first run-up (its wall
    time: ``run_up_cold_wall_s``); the ratios are the medians of the ratios pair by pair."""
    with tempfile.TemporaryDirectory() as tmp, _store():
        cfg = load_example("example_ii_b")
        errors = cfg.gear_errors.model_copy(update={"tooth_faults": faults})
        path = Path(tmp) / "gearbox.yaml"
        path.write_text(json.dumps(cfg.model_copy(update={"gear_errors": errors}).model_dump(mode="json")))
        geardyn = [sys.executable, "-m", "geardyn_ros", "simulate", "--config", str(path), "--duration",
                   f"{seconds:g}"]  # fmt: skip
        runs = {"constant": ["--speed-rpm", "3000"], "run_up": ["--run-up", f"1000:5000:{seconds:g}"],
                "run_up_serial": ["--run-up", f"1000:5000:{seconds:g}", "--build-threads", "0"]}  # fmt: skip

        def wall(extra: list[str]) -> float:
            t0 = time.perf_counter()
            subprocess.run([*geardyn, *extra], check=True, stdout=subprocess.DEVNULL)
            return time.perf_counter() - t0

        wall(runs["constant"])  # (a warm-up: the files read once)
        cold = wall(runs["run_up"])
        walls: dict[str, list] = {name: [] for name in runs}
        for _ in range(pairs):
            for name, extra in runs.items():
                walls[name].append(wall(extra))
    ratio = [a / b for a, b in zip(walls["run_up"], walls["constant"], strict=True)]
    serial = [a / b for a, b in zip(walls["run_up_serial"], walls["constant"], strict=True)]
    return {**{f"{k}_wall_s": statistics.median(v) for k, v in walls.items()}, "run_up_cold_wall_s": cold,
            "ratio": statistics.median(ratio), "ratio_serial": statistics.median(serial),
            "ratio_cold": cold / statistics.median(walls["constant"]),
            "ratio_range": [min(ratio), max(ratio)]}  # fmt: skip


STEP_TORQUES = (100.0, 60.0, 80.0, 45.0, 100.0, 70.0)  # [N m] from 56.5 N m, each to a point not built yet


def steps_in_process(faults: tuple) -> dict:
    """Torque steps with the builder the node uses (see the module docstring)."""
    from geardyn_ros.engine.prebuild import ProcessBuilder

    system = GearSystem.from_config(load_example("example_ii_b"))
    base = OperatingCondition.from_config(system.config, tooth_faults=faults)
    settings = RunSettings()
    setpoints = SetPoints(base, block_seconds=settings.block_seconds)
    builder = ProcessBuilder(system.config)
    late, built, ask_ms = [], [], []
    warm = Stepper(system, base)  # the kernels of a contact change loaded first, as the node does
    warm.advance(settings.block_samples)
    warm.warm()
    try:
        engine = Engine(system, settings, setpoints, builder=builder)
        for _ in range(30):
            engine.step()
        for torque in STEP_TORQUES:
            setpoints.set(dataclasses.replace(base, torque=torque))
            t = time.perf_counter()
            rb = engine.step()
            ask_ms.append((time.perf_counter() - t) * 1e3)
            n, first = 0, None
            while True:
                if first is None and rb.op.torque == torque:
                    first = n
                if rb.op == dataclasses.replace(base, torque=torque):
                    break
                time.sleep(settings.block_seconds)  # (the builder works meanwhile, as in real time)
                rb, n = engine.step(), n + 1
            late.append(first)
            built.append(n)
            time.sleep(0.2)
            for _ in range(5):
                engine.step()
    finally:
        builder.close()
    return {"torque_late_blocks": late, "built_late_blocks": built, "asking_block_ms": ask_ms}


STEPS = 10  # torque steps at the end of a HIL run, 0.25 s apart (at random phases of the blocks)


def hil(node, executor, seconds: float, faults: str, moving: bool = True, params: tuple = ()) -> dict:
    diags: list[tuple[float, DiagnosticArray]] = []  # (arrival, message)
    states: list[tuple[float, float, float]] = []  # (arrival, pinion torque, the block's due instant)
    block_s = RunSettings().block_seconds
    subs = [node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: diags.append(
                (time.monotonic(), m)), 100),
            node.create_subscription(GearboxState, "/gearbox/state", lambda m: states.append(
                (time.monotonic(), m.pinion_torque, _due(m, block_s))), 1000)]  # fmt: skip
    torque = node.create_publisher(Float64, "/gearbox/cmd/torque", 10)
    speed = node.create_publisher(Float64, "/gearbox/cmd/speed", 10)
    steps: list[tuple[float, float, float]] = []  # (sent, torque, sent on the system clock)
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "hil.mcap"
        args = [sys.executable, "-m", "geardyn_ros", "node", "--record", str(bag), "--ros-args",
                "-p", f"max_duration:={seconds + 0.5 + 0.25 * STEPS + 1.0}", "-p", "wait_for_subscribers:=1",
                "-p", f"tooth_faults:={faults}"] + [a for p in params for a in ("-p", p)]  # fmt: skip
        proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        probes = host_latency.start(seconds + 0.25 * STEPS + 30.0)
        t0 = None
        next_send = 0.0
        # the steps' instants: 0.25 s apart, each at a random phase of the node's 10 ms blocks (this
        # loop otherwise wakes in step with the states it receives, and so would the steps)
        step_at = seconds + 0.5 + 0.25 * np.arange(STEPS) + np.random.default_rng(7).uniform(0.0, 0.01, STEPS)
        while proc.poll() is None:
            wake = 0.005
            if t0 is not None and len(steps) < STEPS:
                wake = min(wake, max(step_at[len(steps)] - (time.monotonic() - t0), 0.0))
            executor.spin_once(timeout_sec=wake)  # arrivals are stamped in the callback: exact anyway
            if not states:
                continue
            now = time.monotonic()
            t0 = t0 or now
            t = now - t0
            if moving and t < seconds and now >= next_send:
                next_send = now + 0.01  # 100 Hz
                torque.publish(Float64(data=56.5 + 20.0 * math.sin(2 * math.pi * 1.0 * t)))
                speed.publish(Float64(data=510.0 + 50.0 * math.sin(2 * math.pi * 0.5 * t)))
            elif len(steps) < STEPS and t >= step_at[len(steps)]:
                value = 100.0 if len(steps) % 2 == 0 else 60.0
                torque.publish(Float64(data=value))
                steps.append((time.monotonic(), value, time.time()))
        err = proc.stderr.read()
        for _ in range(50):
            executor.spin_once(timeout_sec=0.01)
        host_latency.stop(probes)
        _, lines = host_latency.read(probes)
    for s in subs:
        node.destroy_subscription(s)
    if not diags:
        raise RuntimeError(f"the node published no diagnostics: {err[-2000:]}")
    values = _values(diags[-1][1])
    # misses by the last status before the steps began (the status comes once a second)
    first_step = steps[0][0] if steps else math.inf
    before = [m for a, m in diags if a < first_step]
    misses_before = int(_values(before[-1])["deadline_misses"]) if before else 0
    misses = host_latency.miss_arrivals([(a, int(_values(m)["deadline_misses"])) for a, m in diags])
    worst = [host_latency.worst_near(lines, a) for a in misses]
    host = host_latency.summary(lines)
    delays, to_due, after_due = [], [], []
    for sent, value, sent_wall in steps:  # the first state after the command that reports it
        seen = [(a, due) for a, m, due in states if a >= sent and abs(m - value) < 1e-9]
        delays.append((seen[0][0] - sent) * 1e3 if seen else math.inf)
        # the delay in two: from the command to the due instant of the block that carries it (the
        # design's part: up to a block and the pacer's lead), and from there to its arrival here
        # (the block's lateness and the delivery)
        to_due.append((seen[0][1] - sent_wall) * 1e3 if seen else math.inf)
        after_due.append(delays[-1] - to_due[-1])
    return {
        "deadline_misses": int(values["deadline_misses"]),
        "deadline_misses_before_steps": misses_before,
        "lateness_p99_ms": float(values["block_latency_p99_ms"]),
        "lateness_max_ms": float(values["block_latency_max_ms"]),
        # the host's own wake-up latency (host_latency.py): each miss's worst probe lateness in its
        # status period, the misses the probes saw a stall in, and the seconds with a stall
        "miss_host_ms": worst,
        "misses_in_host_stalls": sum(w >= host["stall_ms"] for w in worst),
        "host_stall_seconds": host["stall_seconds"],
        "host_max_ms": host["max_ms"],
        "step_to_state_ms_median": float(np.median(delays)) if delays else None,
        "step_to_state_ms_max": max(delays) if delays else None,
        # the steps alternate between two torques: the first two go to points not built yet
        "step_to_new_point_ms_max": max(delays[:2]) if delays else None,
        "step_to_built_point_ms_max": max(delays[2:]) if len(delays) > 2 else None,
        "step_to_state_ms": delays,
        "step_to_due_ms": to_due,
        "step_due_to_state_ms": after_due,
        "states_received": len(states),
        "exit_status": proc.returncode,
    }


def _due(msg: GearboxState, block_s: float) -> float:
    """The due instant of the block a state is of, on the system clock [s]: its stamp (the block's
    first sample, in the node's real-time ROS time) plus a block."""
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9 + block_s


def _print_offline(res: dict, args) -> None:
    if res["offline"]:
        print(f"offline run-up 1000 -> 5000 rpm in {args.runup_seconds:g} s vs 3000 rpm constant, medians of "
              f"{args.pairs} runs in turn, the speed families' members stored by a first run-up (its own "
              f"figure: cold); target <= 1.25:")  # fmt: skip
    for name, r in res["offline"].items():
        c = r["commands"]
        print(f"  {name}, engine: {r['run_up_wall_s']:.2f} s with {r['build_threads']} build threads "
              f"({r['run_up_serial_wall_s']:.2f} s without; cold {r['run_up_cold_wall_s']:.2f} s) vs "
              f"{r['constant_wall_s']:.2f} s, ratio {r['ratio']:.2f} ({r['ratio_serial']:.2f}; cold "
              f"{r['ratio_cold']:.2f}); a new operating point costs {r['new_point_ms']:.1f} ms, its "
              f"discretisation included; {r['stored_mb']:.0f} MB stored")  # fmt: skip
        lo, hi = c["ratio_range"]
        print(f"  {name}, whole `geardyn simulate` commands: {c['run_up_wall_s']:.2f} s "
              f"({c['run_up_serial_wall_s']:.2f} s without build threads; cold "
              f"{c['run_up_cold_wall_s']:.2f} s) "
              f"vs {c['constant_wall_s']:.2f} s, ratio {c['ratio']:.2f} ({lo:.2f} to {hi:.2f}; "
              f"{c['ratio_serial']:.2f} without; cold {c['ratio_cold']:.2f})")  # fmt: skip


def _values(msg: DiagnosticArray) -> dict[str, str]:
    return {kv.key: kv.value for kv in msg.status[0].values}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--seconds", type=float, default=10.0, help="HIL duration [s]")
    ap.add_argument("--runup-seconds", type=float, default=1.0, help="offline run-up duration [s]")
    ap.add_argument("--param", action="append", default=[], metavar="NAME:=VALUE",
                    help="a node parameter for every HIL run (repeatable), e.g. lookahead:=0")
    ap.add_argument("--hil-only", action="store_true", help="skip the offline run-up")
    ap.add_argument("--offline-only", action="store_true", help="only the offline run-up")
    ap.add_argument("--pairs", type=int, default=3, help="offline runs of each case, in turn (medians)")
    args = ap.parse_args()
    crack = (ToothFault.model_validate(CRACK),)
    cases = {} if args.hil_only else {"healthy": (), "cracked": crack}
    res = {"offline": {name: offline(args.runup_seconds, f, args.pairs) for name, f in cases.items()}}
    if args.offline_only:
        if args.json:
            print(json.dumps(res))
        else:
            _print_offline(res, args)
        return
    res["steps"] = {"healthy": steps_in_process(()), "cracked": steps_in_process(crack)}
    extra = tuple(args.param)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", str(30 + os.getpid() % 60))
    rclpy.init()
    node = rclpy.create_node("bench_trajectory_client")
    executor = SingleThreadedExecutor()  # one for the run: rclpy.spin_once(node) rebuilds one per call
    executor.add_node(node)
    res["hil"] = {"healthy": hil(node, executor, args.seconds, "configured", params=extra),
                  "cracked": hil(node, executor, args.seconds, CRACK_PARAMETER, params=extra)}  # fmt: skip
    # the node's default puts its stepping thread under SCHED_FIFO where permitted: the same under the
    # normal scheduler, as where it is not
    normal = ("realtime_priority:=0", *extra)
    for name, faults in (("healthy", "configured"), ("cracked", CRACK_PARAMETER)):
        res["hil"][f"{name}, normal scheduler"] = hil(node, executor, args.seconds, faults, params=normal)
    # the same node, recording, at a standing operating point: what messaging alone costs
    res["standing"] = {
        "healthy": hil(node, executor, args.seconds, "configured", moving=False, params=extra),
        "cracked": hil(node, executor, args.seconds, CRACK_PARAMETER, moving=False, params=extra),
    }
    node.destroy_node()
    rclpy.shutdown()
    if args.json:
        print(json.dumps(res))
        return
    _print_offline(res, args)
    to = ", ".join(map(str, STEP_TORQUES))
    print(f"torque steps in one process with the builder, 10 ms blocks, to {to} N m:")
    for name, r in res["steps"].items():
        print(f"  {name}: the torque in force {r['torque_late_blocks']} blocks after the block that asks, "
              f"the new point's own build {r['built_late_blocks']}; the block that asks "
              f"{', '.join(f'{x:.1f}' for x in r['asking_block_ms'])} ms")  # fmt: skip
    print(f"HIL, {args.seconds:g} s of sine set-points at 100 Hz, recording (targets: 0 misses, p99 < 2 ms, "
          "step < 15 ms):")  # fmt: skip
    rows = [(name, r) for name, r in res["hil"].items()]
    rows += [(f"{name}, standing (no set-points)", r) for name, r in res["standing"].items()]
    for name, r in rows:
        print(
            f"  {name}: {r['deadline_misses']} deadline misses "
            f"({r['deadline_misses_before_steps']} before the steps), "
            f"lateness p99 {r['lateness_p99_ms']:.1f} ms "
            f"(max {r['lateness_max_ms']:.1f}), {STEPS} torque steps -> state median "
            f"{r['step_to_state_ms_median']:.1f} ms, max {r['step_to_state_ms_max']:.1f} ms "
            f"(to a point built before: max {r['step_to_built_point_ms_max']:.1f} ms; "
            f"to a new one: max {r['step_to_new_point_ms_max']:.1f} ms); of the steps, to the due instant "
            f"of the block that carries them: median {np.median(r['step_to_due_ms']):.1f}, max "
            f"{max(r['step_to_due_ms']):.1f} ms; from there to the state's arrival: median "
            f"{np.median(r['step_due_to_state_ms']):.1f}, max {max(r['step_due_to_state_ms']):.1f} ms; "
            f"the host (a probe per CPU): {r['misses_in_host_stalls']} of the misses in a stall of 5 ms or "
            f"more, {r['host_stall_seconds']} seconds with one, worst {r['host_max_ms']:.1f} ms"
        )


if __name__ == "__main__":
    main()
