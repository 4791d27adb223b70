#!/usr/bin/env python3
"""Real-time headroom of the node (issue 15): its cost beside the physics-only cost, in one run.

Every figure is measured in this one run, on this host, so the ratios hold whatever the host's
speed (hosts of one kind differ 2-3x):

* physics only: the stepper alone on the node's defaults (Example II-B, 51.2 kHz, 10 ms blocks), in
  this process: CPU per simulated second, as a fraction of one core in real time, and its
  real-time factor; and the same paced at one block per block duration, as the node runs it;
* the node in real time with no subscriber on its topics (this client reads /diagnostics only):
  the node process's CPU (/proc) over the steady part, and its ratio to the physics (target <= 5);
* a bare publisher: another process that publishes the node's own messages (one block's, already
  serialised) at the node's rates, paced per block: the floor of the transport itself;
* the same two with one subscriber process on every topic (raw, nothing deserialised); target: node
  <= 1.5 x (physics + bare publisher), also given against the physics paced as the node runs it;
* the node with recording and Rerun to a file both on: deadline misses and lateness p99
  (target 0, < 2 ms);
* the node in simulated time, as fast as it goes (3 x ``--seconds`` of it, at least 60 s): its
  real-time factor against the physics' (target >= 1/2), and ``geardyn simulate --out run.mcap``
  the same (target >= 1/3), with its start-up and at the margin (runs of 1 s and 1 s +
  ``--seconds``).

    python scripts/bench_headroom.py [--seconds 10] [--param cpu_affinity:=1] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from proc_stats import children, cpu_seconds

_PUBLISHER = """
import sys, time, rclpy
from rclpy.qos import QoSProfile
from geardyn_ros.core import GearSystem, load_example
from geardyn_ros.engine import Engine, RunSettings
from geardyn_ros.ros.outputs import RosEncoder, block_topics, message_class
seconds = float(sys.argv[1])
system = GearSystem.from_config(load_example("example_ii_b"))
settings = RunSettings()
engine = Engine(system, settings)
encoder = RosEncoder(system, settings)
blocks = [encoder.messages(engine.step()) for _ in range(3)]  # the node's messages, serialised once
rclpy.init()
node = rclpy.create_node("headroom_bare_publisher", namespace="/gearbox")
qos = QoSProfile(depth=10)
pubs = {rel: node.create_publisher(message_class(t), rel, qos) for rel, t in block_topics().items()}
print("ready", flush=True)
t0 = time.monotonic()
k = 0
while time.monotonic() - t0 < seconds:
    for rel, data in blocks[k % 3]:
        pubs[rel].publish(data)
    k += 1
    left = t0 + k * settings.block_seconds - time.monotonic()
    if left > 0:
        time.sleep(left)
"""


def _children_cpu_seconds(pid: int) -> float:
    """CPU of the live child processes of ``pid`` (the node's bag writer, Rerun and builder processes) [s]."""
    total = 0.0
    for child in children(pid):
        try:
            total += cpu_seconds(child)
        except (OSError, IndexError):  # gone meanwhile
            continue
    return total


def _steady_cpu(proc: subprocess.Popen, start: float, stop: float) -> float:
    """The process's CPU (fraction of one core) between ``start`` and ``stop`` s after now."""
    t_end = time.monotonic() + stop
    time.sleep(start)
    t1, c1 = time.monotonic(), cpu_seconds(proc.pid)
    time.sleep(max(t_end - time.monotonic(), 0.1))
    t2, c2 = time.monotonic(), cpu_seconds(proc.pid)
    return (c2 - c1) / (t2 - t1)


SUBSCRIBER = Path(__file__).with_name("subscribe_all.py")  # a raw subscriber on every topic


def _spawn(*args: str) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, *args], stdout=subprocess.PIPE, text=True)
    proc.stdout.readline()  # "ready"
    return proc


def physics_only(seconds: float, *, paced: bool = False) -> dict:
    """The stepper alone on the node's defaults: CPU per simulated second and real-time factor.
    ``paced``: one block per block duration, sleeping in between as the node does (on these
    machines the same work then costs 2-3x: caches and the core's state go cold between blocks)."""
    from geardyn_ros.core import GearSystem, OperatingCondition, Stepper, load_example
    from geardyn_ros.engine import RunSettings

    cfg = load_example("example_ii_b")
    settings = RunSettings()
    system = GearSystem.from_config(cfg)
    st = Stepper(system, OperatingCondition.from_config(cfg), sample_rate=settings.sample_rate)
    st.advance(settings.block_samples)  # compiled kernels loaded
    blocks = round(seconds / settings.block_seconds)
    c0, w0 = time.thread_time(), time.monotonic()
    for k in range(blocks):
        st.advance(settings.block_samples)
        if paced:
            time.sleep(max(w0 + (k + 1) * settings.block_seconds - time.monotonic(), 0.0))
    cpu = time.thread_time() - c0
    return {"cpu_fraction": cpu / seconds, "rtf": seconds / cpu}


def node_run(seconds: float, *params: str, options: tuple[str, ...] = (), sim: bool = False) -> dict:
    """The node as its own process for ``seconds`` of simulated time: its steady CPU, and its last
    /diagnostics (lateness, misses; in simulated time, the real-time factor from its stamps)."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor

    diags: list[tuple[float, dict]] = []
    node = rclpy.create_node("headroom_client")
    node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: diags.append(
        (time.monotonic(), {kv.key: kv.value for kv in m.status[0].values})), 100)  # fmt: skip
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    args = [sys.executable, "-m", "geardyn_ros", "node", *options, "--ros-args",
            "-p", f"max_duration:={seconds}"]  # fmt: skip
    if sim:
        args += ["-p", "time_mode:=sim"]
    for p in params:
        args += ["-p", p]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    cpu = {}
    while proc.poll() is None:
        ex.spin_once(timeout_sec=0.05)
        if not sim and diags and "t1" not in cpu and time.monotonic() - diags[0][0] > 1.0:
            cpu["t1"], cpu["c1"] = time.monotonic(), cpu_seconds(proc.pid)
            cpu["k1"] = _children_cpu_seconds(proc.pid)
        if "t1" in cpu and time.monotonic() - cpu["t1"] < seconds - 2.5:
            cpu["t2"], cpu["c2"] = time.monotonic(), cpu_seconds(proc.pid)
            cpu["k2"] = _children_cpu_seconds(proc.pid)
    err = proc.stderr.read()
    for _ in range(20):
        ex.spin_once(timeout_sec=0.02)
    node.destroy_node()
    if not diags:
        raise RuntimeError(f"the node published no diagnostics: {err[-2000:]}")
    last = diags[-1][1]
    out = {
        "deadline_misses": int(last["deadline_misses"]),
        "lateness_p99_ms": float(last["block_latency_p99_ms"]),
        "lateness_max_ms": float(last["block_latency_max_ms"]),
        "rtf": float(last["real_time_factor"]),
    }
    if "t2" in cpu:
        out["cpu_fraction"] = (cpu["c2"] - cpu["c1"]) / (cpu["t2"] - cpu["t1"])
        out["children_cpu_fraction"] = (cpu["k2"] - cpu["k1"]) / (cpu["t2"] - cpu["t1"])
    return out


def simulate_rtf(seconds: float) -> dict:
    """``geardyn simulate --out run.mcap``: the real-time factor of a ``seconds`` run, start-up
    included, and at the margin (from the same run 1 s and 1 s + ``seconds`` long)."""
    wall = {}
    with tempfile.TemporaryDirectory() as tmp:
        for d in (1.0, 1.0 + seconds, seconds):
            t0 = time.monotonic()
            subprocess.run([sys.executable, "-m", "geardyn_ros", "simulate", "--duration", str(d), "--out",
                            str(Path(tmp) / "run.mcap")], check=True, stdout=subprocess.DEVNULL)  # fmt: skip
            wall[d] = time.monotonic() - t0
    return {"rtf": seconds / wall[seconds], "marginal_rtf": seconds / (wall[1.0 + seconds] - wall[1.0]),
            "startup_s": wall[1.0] - (wall[1.0 + seconds] - wall[1.0]) / seconds}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per node run (default 10)")
    ap.add_argument("--param", action="append", default=[], metavar="NAME:=VALUE",
                    help="a node parameter for every node run, e.g. cpu_affinity:=1 (repeatable)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    s = args.seconds
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", str(30 + os.getpid() % 60))
    import rclpy

    rclpy.init()
    res: dict = {"physics": physics_only(min(s, 10.0))}
    res["physics_paced"] = physics_only(min(s, 10.0), paced=True)
    params = tuple(args.param)
    res["node"] = node_run(s, *params)
    bare = _spawn("-c", _PUBLISHER, str(s))
    res["bare_publisher"] = {"cpu_fraction": _steady_cpu(bare, 1.0, s - 1.0)}
    bare.wait()
    sub = _spawn(str(SUBSCRIBER))
    try:
        res["node_subscribed"] = node_run(s, *params)
        bare = _spawn("-c", _PUBLISHER, str(s))
        res["bare_publisher_subscribed"] = {"cpu_fraction": _steady_cpu(bare, 1.0, s - 1.0)}
        bare.wait()
    finally:
        sub.kill()
        sub.wait()
    with tempfile.TemporaryDirectory() as tmp:
        res["node_record_rerun"] = node_run(s, *params, options=("--record", str(Path(tmp) / "r.mcap"),
                                                        "--rerun", str(Path(tmp) / "r.rrd")))  # fmt: skip
    # (longer: it runs some 20x real time, and a run of a second or two can end before this
    # process has discovered it)
    res["node_sim_time"] = node_run(max(3 * s, 60.0), *params, sim=True)
    res["simulate_out"] = simulate_rtf(s)
    rclpy.shutdown()
    phys = res["physics"]["cpu_fraction"]
    res["ratios"] = {
        "node_over_physics": res["node"]["cpu_fraction"] / phys,
        "node_over_paced_physics": res["node"]["cpu_fraction"] / res["physics_paced"]["cpu_fraction"],
        "node_subscribed_over_physics_plus_bare": res["node_subscribed"]["cpu_fraction"]
        / (phys + res["bare_publisher_subscribed"]["cpu_fraction"]),
        "node_subscribed_over_paced_physics_plus_bare": res["node_subscribed"]["cpu_fraction"]
        / (res["physics_paced"]["cpu_fraction"] + res["bare_publisher_subscribed"]["cpu_fraction"]),
        "sim_rtf_over_physics_rtf": res["node_sim_time"]["rtf"] / res["physics"]["rtf"],
        "simulate_out_rtf_over_physics_rtf": res["simulate_out"]["rtf"] / res["physics"]["rtf"],
        "simulate_out_marginal_over_physics_rtf": res["simulate_out"]["marginal_rtf"] / res["physics"]["rtf"],
    }
    if args.json:
        print(json.dumps(res))
        return
    r = res["ratios"]
    pct = lambda x: f"{100 * x:.1f} %"  # noqa: E731
    print(f"node at defaults (Example II-B, 51.2 kHz, 10 ms blocks), {s:g} s per run, one host, one run")
    print(f"  physics only: {pct(phys)} of a core, real-time factor {res['physics']['rtf']:.1f}; paced as "
          f"the node is: {pct(res['physics_paced']['cpu_fraction'])}")
    print(f"  node, no subscriber: {pct(res['node']['cpu_fraction'])}; "
          f"{r['node_over_physics']:.1f} x physics (target <= 5), "
          f"{r['node_over_paced_physics']:.1f} x paced physics")
    print(f"  bare publisher of the node's messages: {pct(res['bare_publisher']['cpu_fraction'])}; "
          f"with a subscriber {pct(res['bare_publisher_subscribed']['cpu_fraction'])}")
    print(f"  node, one subscriber on every topic: {pct(res['node_subscribed']['cpu_fraction'])}; "
          f"{r['node_subscribed_over_physics_plus_bare']:.2f} x (physics + bare publisher) (target <= 1.5), "
          f"{r['node_subscribed_over_paced_physics_plus_bare']:.2f} x (paced physics + bare publisher)")
    rr = res["node_record_rerun"]
    print(f"  node, recording + Rerun to a file: {rr['deadline_misses']} deadline misses, lateness p99 "
          f"{rr['lateness_p99_ms']:.2f} ms, max {rr['lateness_max_ms']:.2f} ms (targets 0, < 2 ms); CPU "
          f"{pct(rr.get('cpu_fraction', float('nan')))}, its bag writer, Rerun and builder processes "
          f"{pct(rr.get('children_cpu_fraction', float('nan')))}")
    print(f"  node in simulated time: real-time factor {res['node_sim_time']['rtf']:.1f}, "
          f"{r['sim_rtf_over_physics_rtf']:.2f} of the physics' (target >= 0.5)")
    so = res["simulate_out"]
    print(f"  geardyn simulate --out run.mcap, {s:g} s: real-time factor {so['rtf']:.1f} with its start-up "
          f"({so['startup_s']:.1f} s), {r['simulate_out_rtf_over_physics_rtf']:.2f} of the physics'; "
          f"at the margin {so['marginal_rtf']:.1f}, {r['simulate_out_marginal_over_physics_rtf']:.2f} "
          "(target >= 0.33)")


if __name__ == "__main__":
    main()
