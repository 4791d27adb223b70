#!/usr/bin/env python3
"""The host's own wake-up latency, as cyclictest measures it: what any real-time program on this
machine can expect, whatever its work.

One probe process per CPU, pinned to it, under SCHED_FIFO at ``--priority`` (above the node's
stepping thread, 50, as cyclictest runs above what it watches) where the OS permits it, else the
normal scheduler (said in the output). Each sleeps to an absolute deadline every ``--period-ms``
and notes how late it woke. Every second it writes one JSON line to stdout: the monotonic time,
its CPU, the wake-ups and their largest lateness [ms]. Standalone it prints the distribution over
the run. ``scripts/soak_node.py`` runs it beside the node and sets each deadline miss of the node
beside what the probes saw in that second: a stall of the host (the hypervisor taking the vCPU,
an interrupt storm) delays a probe that does nothing as much as it delays the node.

    python scripts/host_latency.py [--seconds 60] [--period-ms 1] [--priority 90] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from typing import IO

import numpy as np


def probe(cpu: int, seconds: float, period: float, priority: int) -> None:
    """One CPU's probe (this process): a JSON line a second on stdout."""
    os.sched_setaffinity(0, {cpu})
    policy = "SCHED_FIFO"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError):
        policy = "SCHED_OTHER"
    print(json.dumps({"cpu": cpu, "policy": policy, "priority": priority if policy == "SCHED_FIFO" else 0}),
          flush=True)  # fmt: skip
    t_end = time.monotonic() + seconds
    due = time.monotonic() + period
    report = due + 1.0
    worst, n = 0.0, 0
    while due < t_end:
        left = due - time.monotonic()
        if left > 0:
            time.sleep(left)
        late = time.monotonic() - due
        worst, n = max(worst, late), n + 1
        due += period
        if late > period:  # a stall: the deadlines it slept through are not counted as wake-ups
            due += (late // period) * period
        if due >= report:
            print(json.dumps({"t": round(time.monotonic(), 4), "cpu": cpu, "wakeups": n,
                              "max_ms": round(worst * 1e3, 4)}), flush=True)  # fmt: skip
            worst, n, report = 0.0, 0, report + 1.0


def start(seconds: float, *, period: float = 1e-3, priority: int = 90) -> list[tuple[subprocess.Popen, IO]]:
    """A probe process on each CPU this process may use, each writing to a file of its own (a pipe
    nobody reads for an hour would fill and stop it): [(process, file)], for :func:`read`."""
    args = [sys.executable, os.path.abspath(__file__), "--probe", "--seconds", f"{seconds:g}",
            "--period-ms", f"{period * 1e3:g}", "--priority", str(priority)]  # fmt: skip
    probes = []
    for cpu in sorted(os.sched_getaffinity(0)):
        out = tempfile.TemporaryFile("w+")  # noqa: SIM115 (closed by read)
        probes.append((subprocess.Popen([*args, "--cpu", str(cpu)], stdout=out, text=True), out))
    return probes


def stop(probes: list[tuple[subprocess.Popen, IO]]) -> None:
    """End the probes before their time."""
    for proc, _ in probes:
        proc.terminate()


def read(probes: list[tuple[subprocess.Popen, IO]]) -> tuple[list[dict], list[dict]]:
    """(each probe's header: CPU and policy, every per-second line of all probes), once they end."""
    heads, lines = [], []
    for proc, out in probes:
        proc.wait()
        out.seek(0)
        rows = [json.loads(line) for line in out.read().splitlines() if line.strip()]
        out.close()
        heads += rows[:1]
        lines += rows[1:]
    return heads, sorted(lines, key=lambda r: r["t"])


def summary(lines: list[dict], *, stall_ms: float = 5.0) -> dict:
    """Over the run: the per-second maxima's median, p99 and max [ms], and the seconds with a wake-up
    at least ``stall_ms`` late (a stall of the host), with their times."""
    worst = np.array([r["max_ms"] for r in lines]) if lines else np.zeros(1)
    stalls = [r for r in lines if r["max_ms"] >= stall_ms]
    return {"seconds_probed": len(lines), "per_second_max_ms_median": float(np.median(worst)),
            "per_second_max_ms_p99": float(np.percentile(worst, 99)), "max_ms": float(worst.max()),
            "stall_ms": stall_ms, "stall_seconds": len(stalls),
            "stalls": [(r["t"], r["cpu"], r["max_ms"]) for r in stalls]}  # fmt: skip


def miss_arrivals(statuses: list[tuple[float, int]]) -> list[float]:
    """For each deadline miss, the arrival (monotonic s) of the first status that counts it, from
    (arrival, misses so far) of a node's statuses (/diagnostics, one a second)."""
    out, before = [], 0
    for arrival, misses in statuses:
        out += [arrival] * (misses - before)
        before = misses
    return out


def worst_near(lines: list[dict], arrival: float) -> float:
    """The worst probe lateness [ms] in the status period before a status that arrived at
    ``arrival`` (each probe line covers the second before its time; a little margin either side)."""
    return max((r["max_ms"] for r in lines if arrival - 1.5 < r["t"] < arrival + 1.2), default=float("nan"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--period-ms", type=float, default=1.0)
    ap.add_argument("--priority", type=int, default=90, help="SCHED_FIFO priority of the probes (1-99)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--probe", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--cpu", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if not 1 <= args.priority <= 99:
        ap.error(f"--priority {args.priority} is not allowed; allowed: 1 to 99")
    if not args.period_ms > 0:
        ap.error(f"--period-ms {args.period_ms:g} is not allowed; allowed: > 0")
    if args.probe:
        probe(args.cpu, args.seconds, args.period_ms * 1e-3, args.priority)
        return
    heads, lines = read(start(args.seconds, period=args.period_ms * 1e-3, priority=args.priority))
    res = {"probes": heads, **summary(lines)}
    if args.json:
        print(json.dumps(res))
        return
    policies = ", ".join(f"CPU {h['cpu']} {h['policy']} {h['priority']}" for h in heads)
    print(f"host wake-up latency, {args.seconds:g} s, a wake-up every {args.period_ms:g} ms ({policies}):")
    print(f"  the largest lateness of each second: median {res['per_second_max_ms_median']:.3f} ms, "
          f"p99 {res['per_second_max_ms_p99']:.3f} ms, max {res['max_ms']:.3f} ms")
    print(f"  seconds with a wake-up {res['stall_ms']:g} ms late or more: {res['stall_seconds']}")


if __name__ == "__main__":
    main()
