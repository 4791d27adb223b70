"""A condition-monitoring example: record a healthy and a faulty run, then look at them as a CM
algorithm would (time-synchronous average of the transmission error over pinion revolutions,
resampled from the recorded tachometer edges), and plot the difference to docs/cm_example.png.

    .venv/bin/python scripts/cm_example.py [--seconds 1.0]

The faulty gearbox has a 10 um pinion eccentricity (`gear_errors:` in its YAML). Both runs are
Example II-B at the paper's operating point, one tach pulse per pinion revolution. The signal is
the DTE of the `mesh` topic, i.e. what shaft encoders measure as transmission error; shaft
proximity probes face collars concentric with the shafts and do not see a gear's eccentricity.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import itertools

import matplotlib.pyplot as plt
import numpy as np
import yaml
from rclpy.serialization import deserialize_message

from geardyn_ros.bag import Bag
from geardyn_ros.core import load_example

ROOT = Path(__file__).resolve().parent.parent


def record(cfg: dict, out: Path, seconds: float) -> None:
    path = out.with_suffix(".yaml")
    path.write_text(yaml.safe_dump(cfg))
    cmd = [sys.executable, "-m", "geardyn_ros", "simulate", "--config", str(path), "--duration", str(seconds),
           "--out", str(out), "--json"]  # fmt: skip
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)


def signals(bag: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time [s], DTE [m], tach edge times [s]) from a bag."""
    from geardyn_msgs.msg import SignalBlock, TachPulses

    t, v, edges = [], [], []
    for m in Bag(bag).messages(["/gearbox/mesh", "/gearbox/tach/pinion_pulses"]):
        if m.topic.endswith("mesh"):
            msg = deserialize_message(m.data, SignalBlock)
            t0 = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            data = np.asarray(msg.samples).reshape(len(msg.channel_names), msg.n_samples)
            t.append(t0 + np.arange(msg.n_samples) / msg.sample_rate)
            v.append(data[list(msg.channel_names).index("dte")])
        else:
            msg = deserialize_message(m.data, TachPulses)
            edges += [p.sec + p.nanosec * 1e-9 for p in msg.pulse_times]
    return np.concatenate(t), np.concatenate(v), np.array(edges)


def tsa(t: np.ndarray, x: np.ndarray, edges: np.ndarray, points: int = 512) -> np.ndarray:
    """Time-synchronous average over the revolutions between tach edges (angle-resampled)."""
    revs = [np.interp(np.linspace(a, b, points, endpoint=False), t, x) for a, b in itertools.pairwise(edges)
            if a >= t[0] and b <= t[-1]]  # fmt: skip
    return np.mean(revs, axis=0)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=1.0)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "cm_example.png")
    args = ap.parse_args()
    base = load_example("example_ii_b").model_dump(mode="json")
    runs = {}
    with tempfile.TemporaryDirectory() as tmp:
        cases = (("healthy", {}), ("10 um pinion eccentricity", {"pinion_eccentricity_m": 10e-6}))
        for name, errors in cases:
            cfg = dict(base, gear_errors=errors)
            bag = Path(tmp) / f"{len(runs)}.mcap"
            record(cfg, bag, args.seconds)
            runs[name] = signals(bag)
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for name, (t, v, edges) in runs.items():
        avg = tsa(t, v, edges)
        angle = np.linspace(0, 360, avg.size, endpoint=False)
        axes[0].plot(angle, (avg - avg.mean()) * 1e6, label=name)
        f = np.fft.rfft(avg - avg.mean()) / avg.size * 2
        axes[1].semilogy(np.arange(f.size)[:100], np.abs(f[:100]) * 1e6 + 1e-6, label=name)
        print(f"{name}: {edges.size} tach edges, TSA order 1: {abs(f[1]) * 1e6:.3f} um, "
              f"order 28 (mesh): {abs(f[28]) * 1e6:.3f} um")  # fmt: skip
    axes[0].set(xlabel="pinion angle from the tach edge [deg]", ylabel="DTE TSA - mean [um]",
                title="time-synchronous average (recorded tach)")  # fmt: skip
    axes[1].set(xlabel="order (per pinion revolution)", ylabel="amplitude [um]", title="orders of the TSA")
    for ax in axes:
        ax.legend(fontsize=8)
    fig.tight_layout()
    args.out.parent.mkdir(exist_ok=True)
    fig.savefig(args.out, dpi=80)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
