"""Benchmark of `geardyn sweep`: runs per minute in a plain loop and on local Dask clusters of 1
and 2 workers, the speed-up from 1 to 2 workers, and the Dask path's overhead per run.

    .venv/bin/python scripts/bench_sweep.py [--runs 24] [--duration 0.25] [--npz]

Every configuration runs the same sweep (Example II-B, torques x seeds, features; with --npz
also the per-run sample files) into a fresh directory through `run_sweep`, i.e. the real path:
runs, files, sidecars and the Parquet index. Cluster start-up is reported apart and left out of
the per-run figures (it is paid once per sweep). The machine is shared: run it twice.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile

from geardyn_ros.sweep.driver import read_index, run_sweep
from geardyn_ros.sweep.spec import parse_sweep


def spec(runs: int, duration: float, npz: bool):
    torques = max(runs // 2, 1)
    return parse_sweep({
        "name": "bench",
        "axes": {"operating_point.pinion_torque_n_m": {"range": [30.0, 100.0], "num": torques},
                 "seed": [0, 1]},
        "run": {"duration_s": duration},
        "outputs": {"npz": npz, "features": True},
    })  # fmt: skip


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=24)
    ap.add_argument("--duration", type=float, default=0.25, help="simulated seconds per run")
    ap.add_argument("--npz", action="store_true", help="also write the per-run sample files")
    ap.add_argument("--short-runs", type=int, default=120, help="runs in the short-run sweep")
    args = ap.parse_args()
    s = spec(args.runs, args.duration, args.npz)
    n = len(s.points())
    outputs = "features, npz" if args.npz else "features"
    print(f"{n} runs of {args.duration:g} s simulated each (Example II-B, {outputs}); {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as tmp:
        run_sweep(spec(2, 0.02, False), os.path.join(tmp, "warm"), serial=True, progress=False)  # JIT, caches
        results, outside = {}, {}
        for name, kw in (("plain loop", {"serial": True}), ("dask, 1 worker", {"workers": 1}),
                         ("dask, 2 workers", {"workers": 2})):  # fmt: skip
            out = os.path.join(tmp, name.replace(" ", "_").replace(",", ""))
            r = run_sweep(s, out, progress=False, **kw)
            assert r.ok == n, r.errors
            work = r.wall_s - r.startup_s
            inside = float(read_index(out)["elapsed_s"].sum())  # time spent inside the runs
            results[name] = work
            outside[name] = (work * int(kw.get("workers", 1)) - inside) / n
            print(f"  {name:<16} {work:7.2f} s for the runs ({60 * n / work:6.1f} runs/min, "
                  f"{args.duration * n / work:5.2f} simulated s per s)"
                  + (f", cluster start-up {r.startup_s:.2f} s, {r.batch} run(s) per task"
                     if r.startup_s else ""))  # fmt: skip
        short = spec(args.short_runs, 0.03, False)
        m = len(short.points())
        print(f"{m} short runs of 0.03 s simulated (the scheduling cost per task matters):")
        cases = (("plain loop", {"serial": True}), ("2 workers, 1 run per task", {"workers": 2, "batch": 1}),
                 ("2 workers, batched", {"workers": 2}))  # fmt: skip
        for i, (name, kw) in enumerate(cases):
            r = run_sweep(short, os.path.join(tmp, f"short_{i}"), progress=False, **kw)
            assert r.ok == m, r.errors
            work = r.wall_s - r.startup_s
            batch = f" ({r.batch} runs per task)" if "batched" in name else ""
            print(f"  {name:<26} {60 * m / work:7.0f} runs/min{batch}")
    loop, one, two = results["plain loop"], results["dask, 1 worker"], results["dask, 2 workers"]
    print(f"speed-up 1 -> 2 workers: {one / two:.2f}x (ideal 2.00 on 2 cores)")
    print(f"Dask overhead per run (1 worker against the plain loop): {(one - loop) / n * 1e3:+.1f} ms "
          f"({(one / loop - 1) * 100:+.1f} %; workers are warmed up during the start-up)")  # fmt: skip
    print("time per run outside the run itself (scheduling, transfer, files, index): "
          + ", ".join(f"{k} {v * 1e3:.1f} ms" for k, v in outside.items()))  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
