#!/usr/bin/env python3
"""Soak test of the node: a long real-time run with recording split by duration and Rerun to a
file, then every bag part checked.

Runs the node at its defaults for ``--seconds`` (default one hour) with ``record_split_duration``
``--split-seconds`` (default 600) and ``--rerun FILE.rrd``, and reports:

* resident memory of the node process (VmRSS, sampled every second): the first minute's and the
  last value, and the largest growth over the first-minute value (target: within 5 %); the same
  for the node's helper processes together (the bag writer, the Rerun process, the builders);
* deadline misses and lateness p99 / max from its last /diagnostics (target: 0 misses), and when the
  misses came (to the status period, 1 s);
* the bag: every part opens through its index with rosbags (an independent reader), every block
  topic's sequence numbers are gap-free across the parts, and the parts' message counts;
* the host's own wake-up latency over the run (``host_latency.py``: a probe process per CPU under
  SCHED_FIFO 90 where permitted, waking every millisecond), and for each deadline miss the worst
  lateness a probe saw in its status period: a miss the probes saw too is a stall of the host, which
  delays a process that does nothing as much as it delays the node (``--no-probe``: without them).

Exit status 1 if a check fails (memory, misses, an incomplete bag or a gap).

    python scripts/soak_node.py [--seconds 3600] [--split-seconds 600] [--no-probe] [--json]
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import host_latency
from proc_stats import children, rss_mb

SEQUENCED = ("probes", "bearing_forces", "mesh", "tach", "state", "truth")  # topics with a sequence field


def _children_rss_mb(pid: int) -> tuple[float, int]:
    """(resident memory of the live children of ``pid`` together [MB], how many they are)."""
    total, n = 0.0, 0
    for child in children(pid):
        try:
            mb = rss_mb(child)
        except (FileNotFoundError, ProcessLookupError):
            continue
        if mb == mb:  # (a child that has ended has none)
            total, n = total + mb, n + 1
    return total, n


def soak(seconds: float, split_seconds: float, out: Path, *, probe: bool = True) -> dict:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor

    bag, rrd = out / "soak.mcap", out / "soak.rrd"
    rclpy.init()
    node = rclpy.create_node("soak_client")
    diags: list[tuple[float, dict]] = []  # (arrival, values)
    node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: diags.append(
        (time.monotonic(), {kv.key: kv.value for kv in m.status[0].values})), 10)  # fmt: skip
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    args = [sys.executable, "-m", "geardyn_ros", "node", "--record", str(bag), "--rerun", str(rrd),
            "--ros-args", "-p", f"max_duration:={seconds}",
            "-p", f"record_split_duration:={split_seconds}"]  # fmt: skip
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    probes = host_latency.start(seconds + 30.0) if probe else []  # (the node's start-up: a few seconds)
    rss: list[tuple[float, float]] = []
    helpers: list[tuple[float, float]] = []
    count = 0  # the helper processes of the first sample
    t0 = time.monotonic()
    next_sample = t0
    while proc.poll() is None:
        ex.spin_once(timeout_sec=0.1)
        if time.monotonic() >= next_sample and diags:
            try:
                t, mb = time.monotonic() - t0, rss_mb(proc.pid)
                helpers_mb, n = _children_rss_mb(proc.pid)
                if mb != mb:  # the node has ended (no resident memory left to read)
                    break
                rss.append((t, mb))
                count = count or n
                if n == count:  # (not while the helpers start or end)
                    helpers.append((t, helpers_mb))
            except (FileNotFoundError, ProcessLookupError):
                break
            next_sample += 1.0
    err = proc.stderr.read()
    proc.wait()
    host_latency.stop(probes)
    heads, lines = host_latency.read(probes)
    for _ in range(20):
        ex.spin_once(timeout_sec=0.02)
    node.destroy_node()
    rclpy.shutdown()
    if not diags:
        raise RuntimeError(f"the node published no diagnostics: {err[-2000:]}")
    res = {"seconds": seconds, "split_seconds": split_seconds, "exit_status": proc.returncode}
    res |= _memory(rss, settle=min(60.0, seconds / 3))
    res |= {f"helpers_{k}": v for k, v in _memory(helpers, settle=min(60.0, seconds / 3)).items()}
    last = diags[-1][1]
    misses = host_latency.miss_arrivals([(a, int(v["deadline_misses"])) for a, v in diags])
    res |= {"deadline_misses": int(last["deadline_misses"]),
            "lateness_p99_ms": float(last["block_latency_p99_ms"]),
            "lateness_max_ms": float(last["block_latency_max_ms"]),
            # when the misses came, after the first status (to the status period, 1 s)
            "miss_times_s": [round(a - diags[0][0], 1) for a in misses]}  # fmt: skip
    if probe:
        res["host"] = {"probes": heads, **host_latency.summary(lines)}
        res["miss_host_ms"] = [host_latency.worst_near(lines, a) for a in misses]
    res |= _check_bag(sorted(out.glob("soak_*.mcap"), key=lambda p: int(p.stem.rsplit("_", 1)[1])))
    res["rrd_mb"] = rrd.stat().st_size / 1e6 if rrd.exists() else 0.0
    res["ok"] = bool(res["exit_status"] == 0 and res["memory_growth"] <= 0.05 and res["deadline_misses"] == 0
                     and res["bag_complete"] and not res["sequence_gaps"])  # fmt: skip
    return res


def _memory(rss: list[tuple[float, float]], settle: float) -> dict:
    """RSS after the first ``settle`` seconds (the start-up's allocations) and its largest growth."""
    after = [m for t, m in rss if t >= settle]
    if not after:
        return {"rss_settled_mb": float("nan"), "rss_last_mb": float("nan"), "memory_growth": float("inf")}
    base = after[0]
    step = max(len(rss) // 30, 1)
    return {"rss_settled_mb": base, "rss_last_mb": after[-1], "rss_max_mb": max(after),
            "memory_growth": (max(after) - base) / base, "rss_samples": len(rss),
            "rss_trace_mb": [(round(t), round(m, 1)) for t, m in rss[::step]]}  # fmt: skip


def _check_bag(parts: list[Path]) -> dict:
    """Every part opens with rosbags (through its summary); sequence numbers gap-free across parts."""
    from rosbags.highlevel import AnyReader

    counts, complete = [], bool(parts)
    seqs: dict[str, list[int]] = {}
    for part in parts:
        try:
            with AnyReader([part]) as reader:
                conns = [c for c in reader.connections if c.topic.rsplit("/", 1)[-1] in SEQUENCED
                         and c.topic.startswith("/gearbox/")]  # fmt: skip
                n = 0
                for conn, _, raw in reader.messages(connections=conns):
                    seqs.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype).sequence)
                    n += 1
                counts.append(n)
        except Exception as exc:  # any reader error means an incomplete part
            complete = False
            counts.append(f"unreadable: {exc}")
    gaps = {t: [a for a, b in itertools.pairwise(s) if b != a + 1][:5] for t, s in seqs.items()}
    gaps = {t: g for t, g in gaps.items() if g or seqs[t][0] != 0}
    return {"bag_parts": len(parts), "bag_complete": complete, "part_sequenced_messages": counts,
            "blocks_recorded": len(seqs.get("/gearbox/probes", [])), "sequence_gaps": gaps}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3600.0)
    ap.add_argument("--split-seconds", type=float, default=600.0)
    ap.add_argument("--no-probe", action="store_true", help="without the host latency probes")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", str(30 + os.getpid() % 60))
    with tempfile.TemporaryDirectory(prefix="geardyn-soak-") as tmp:
        res = soak(args.seconds, args.split_seconds, Path(tmp), probe=not args.no_probe)
    if args.json:
        print(json.dumps(res))
    else:
        print(f"soak: {args.seconds:g} s in real time, recording split every {args.split_seconds:g} s, "
              "Rerun to a file")
        print(f"  resident memory: {res['rss_settled_mb']:.1f} MB after start-up, last "
              f"{res['rss_last_mb']:.1f} MB, largest growth {100 * res['memory_growth']:.1f} % (target 5 %)")
        print(f"  its helper processes together: {res['helpers_rss_settled_mb']:.1f} MB after start-up, "
              f"last {res['helpers_rss_last_mb']:.1f} MB, largest growth "
              f"{100 * res['helpers_memory_growth']:.1f} %")
        print(f"  deadline misses {res['deadline_misses']}, lateness p99 {res['lateness_p99_ms']:.2f} ms, "
              f"max {res['lateness_max_ms']:.2f} ms")
        if res["miss_times_s"]:
            times = ", ".join(f"{t:g}" for t in res["miss_times_s"])
            print(f"  the misses came at {times} s after the first /diagnostics (the recording splits "
                  f"every {args.split_seconds:g} s)")
        host = res.get("host")
        if host:
            policies = ", ".join(f"CPU {h['cpu']} {h['policy']}" for h in host["probes"])
            print(f"  the host's wake-up latency ({policies}, every 1 ms): the largest of each second median "
                  f"{host['per_second_max_ms_median']:.2f} ms, p99 {host['per_second_max_ms_p99']:.2f} ms, "
                  f"max {host['max_ms']:.2f} ms; {host['stall_seconds']} seconds with a stall of "
                  f"{host['stall_ms']:g} ms or more")
            if res["miss_host_ms"]:
                worst = ", ".join(f"{m:.1f}" for m in res["miss_host_ms"])
                print(f"  the worst probe lateness in each miss's status period: {worst} ms")
        print(f"  bag: {res['bag_parts']} parts, complete: {res['bag_complete']}, "
              f"{res['blocks_recorded']} blocks, sequence gaps: {res['sequence_gaps'] or 'none'}")
        print(f"  {'OK' if res['ok'] else 'FAILED'}")
    sys.exit(0 if res["ok"] else 1)


if __name__ == "__main__":
    main()
