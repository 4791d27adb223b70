"""The paper's Fig. 18 trend from a sweep: y_p mesh harmonics against torque (II-A and II-B).

    .venv/bin/python scripts/sweep_fig18.py [--out /tmp/fig18] [--serial | --workers N | --scheduler ADDR]

Runs scripts/sweeps/fig18.yaml with `geardyn sweep`'s machinery (a local Dask cluster unless told
otherwise; a rerun reuses the finished runs), reads the Parquet index and plots the harmonics of
pinion_y, normalised as the paper does by II-B's first harmonic at 500 lb in, to
docs/sweep_fig18.png.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from geardyn_ros.sweep import load_sweep
from geardyn_ros.sweep.driver import read_index, run_sweep

ROOT = Path(__file__).resolve().parent.parent
LBF_IN = 0.1129848290276167  # N m per lb in (exact)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("/tmp/geardyn_fig18"))
    ap.add_argument("--png", type=Path, default=ROOT / "docs" / "sweep_fig18.png")
    ap.add_argument("--serial", action="store_true")
    ap.add_argument("--workers", type=int)
    ap.add_argument("--scheduler")
    args = ap.parse_args()
    res = run_sweep(load_sweep(ROOT / "scripts" / "sweeps" / "fig18.yaml"), args.out, serial=args.serial,
                    workers=args.workers, scheduler=args.scheduler)  # fmt: skip
    print(f"{res.total} runs ({res.skipped} reused, {res.ran} run in {res.wall_s:.1f} s on {res.executor})")
    df = read_index(args.out)
    df = df[df["status"] == "ok"]
    df["torque_lbin"] = df["param.operating_point.pinion_torque_n_m"] / LBF_IN
    b = df[df["param.base"] == "example_ii_b"].sort_values("torque_lbin")
    ref = float(b.loc[np.isclose(b["torque_lbin"], 500.0), "pinion_y_h1"].iloc[0])
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for base, style in (("example_ii_b", "-"), ("example_ii_a", "--")):
        d = df[df["param.base"] == base].sort_values("torque_lbin")
        for k in range(1, 4 if base == "example_ii_b" else 3):
            ax.plot(d["torque_lbin"], d[f"pinion_y_h{k}"] / ref, style, marker="o", ms=3,
                    label=f"{base[-4:].upper().replace('_', '-')} n = {k}")  # fmt: skip
    ax.set(xlabel="input torque [lb in]", ylabel="y_p harmonic / (II-B H1 at 500 lb in)",
           title="Fig. 18 from `geardyn sweep`: y_p mesh harmonics against torque")  # fmt: skip
    ax.legend(fontsize=7)
    fig.tight_layout()
    args.png.parent.mkdir(exist_ok=True)
    fig.savefig(args.png, dpi=80)
    h1 = b["pinion_y_h1"].to_numpy()
    print("II-B y_p H1 / ref at", ", ".join(f"{t:.0f}" for t in b["torque_lbin"]), "lb in:")
    print("  ", " ".join(f"{v:.3f}" for v in h1 / ref))
    print(f"II-B y_p H1 grows monotonically with torque: {bool(np.all(np.diff(h1) > 0))}")
    print(f"wrote {args.png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
