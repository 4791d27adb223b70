"""A condition-monitoring example: record healthy and faulty runs, then look at them as a CM
algorithm would: the time-synchronous average (TSA) of the transmission error over pinion
revolutions, resampled at the recorded tachometer edges; for a tooth fault its residual (the
regular meshing components removed) and the FM4 / NA4 metrics. Plots to docs/cm_example.png.

    .venv/bin/python scripts/cm_example.py [--seconds 1.0]

Runs (Example II-B at the paper's operating point, one tach pulse per pinion revolution, `gear_errors:`
in each run's YAML): healthy; a 10 um pinion eccentricity; root cracks of 0.5, 1 and 2 mm on pinion
tooth 3. The signal is the DTE of the `mesh` topic, i.e. what shaft encoders measure as
transmission error, with 20 nm rms of seeded encoder noise added here.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import yaml
from rclpy.serialization import deserialize_message

from geardyn_ros import cm
from geardyn_ros.bag import Bag
from geardyn_ros.core import load_example

ROOT = Path(__file__).resolve().parent.parent


def record(cfg: dict, out: Path, seconds: float, *extra: str) -> None:
    path = out.with_suffix(".yaml")
    path.write_text(yaml.safe_dump(cfg))
    cmd = [sys.executable, "-m", "geardyn_ros", "simulate", "--config", str(path), "--duration", str(seconds),
           "--out", str(out), "--json", *extra]  # fmt: skip
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)


def signals(bag: Path, topic: str = "/gearbox/mesh", channel: str = "dte"):
    """(time [s], the channel's samples, pinion tach edge times [s]) from a bag."""
    from geardyn_msgs.msg import SignalBlock, TachPulses

    t, v, edges = [], [], []
    for m in Bag(bag).messages([topic, "/gearbox/tach/pinion_pulses"]):
        if m.topic == topic:
            msg = deserialize_message(m.data, SignalBlock)
            t0 = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            data = np.asarray(msg.samples).reshape(len(msg.channel_names), msg.n_samples)
            t.append(t0 + np.arange(msg.n_samples) / msg.sample_rate)
            v.append(data[list(msg.channel_names).index(channel)])
        else:
            msg = deserialize_message(m.data, TachPulses)
            edges += [p.sec + p.nanosec * 1e-9 for p in msg.pulse_times]
    return np.concatenate(t), np.concatenate(v), np.array(edges)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=1.0)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "cm_example.png")
    args = ap.parse_args()
    base = load_example("example_ii_b").model_dump(mode="json")
    z = base["pinion"]["teeth"]
    cases = {"healthy": {}, "10 um pinion eccentricity": {"pinion_eccentricity_m": 10e-6}}
    for depth in (0.5e-3, 1e-3, 2e-3):
        fault = {"kind": "root_crack", "gear": "pinion", "tooth": 3, "crack_depth_m": depth}
        cases[f"{depth * 1e3:g} mm root crack, pinion tooth 3"] = {"tooth_faults": [fault]}
    runs = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, errors in cases.items():
            bag = Path(tmp) / f"{len(runs)}.mcap"
            record(dict(base, gear_errors=errors), bag, args.seconds)
            runs[name] = signals(bag)
    rng = np.random.default_rng(0)
    fig, axes = plt.subplots(1, 3, figsize=(15, 3.8))
    baseline = None
    for name, (t, v, edges) in runs.items():
        avg = cm.tsa(t, v + rng.normal(0.0, 20e-9, v.size), edges)
        angle = np.linspace(0, 360, avg.size, endpoint=False)
        res = cm.difference(avg, z)
        if baseline is None:
            baseline = float(np.var(res))
        f = np.fft.rfft(avg - avg.mean()) / avg.size * 2
        if "crack" not in name:
            axes[0].plot(angle, (avg - avg.mean()) * 1e6, label=name)
            axes[1].semilogy(np.arange(f.size)[:100], np.abs(f[:100]) * 1e6 + 1e-6, label=name)
        if "eccentricity" not in name:
            axes[2].plot(angle, res * 1e9, label=name, lw=1)
        print(f"{name}: {edges.size} tach edges, TSA order 1: {abs(f[1]) * 1e6:.3f} um, order {z} (mesh): "
              f"{abs(f[z]) * 1e6:.3f} um, residual rms {np.std(res) * 1e9:.2f} nm, FM4 {cm.fm4(res):.2f}, "
              f"NA4 {cm.na4(res, baseline):.3g}")  # fmt: skip
    axes[0].set(xlabel="pinion angle from the tach edge [deg]", ylabel="DTE TSA - mean [um]",
                title="time-synchronous average (recorded tach)")  # fmt: skip
    axes[1].set(xlabel="order (per pinion revolution)", ylabel="amplitude [um]", title="orders of the TSA")
    axes[2].set(xlabel="pinion angle from the tach edge [deg]", ylabel="residual [nm]",
                title="TSA residual (regular meshing removed)")  # fmt: skip
    for k in (3, 4):
        axes[2].axvline(k * 360 / z, color="0.7", lw=0.8, ls=":")
    for ax in axes:
        ax.legend(fontsize=7)
    fig.tight_layout()
    args.out.parent.mkdir(exist_ok=True)
    fig.savefig(args.out, dpi=80)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
