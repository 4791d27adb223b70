"""What a CM engineer does with a run-up: record Example II-B from 1000 to 5000 rpm, healthy and
with a 1 mm root crack on pinion tooth 3, then resample at the recorded tachometer edges
(computed order tracking, geardyn_ros.cm), and look at the housing acceleration as a spectrogram
(mesh harmonics rise with the speed, structural resonances stay at their frequency), as an
order-vs-speed map (the mesh orders are straight vertical lines, the resonance crossings bands at
fixed speeds) and as an order spectrum, and find the crack by the time-synchronous average of the
run-up's transmission error. Plots to docs/runup_example.png.

    .venv/bin/python scripts/runup_example.py [--seconds 2.0]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from cm_example import ROOT, record, signals  # the same recording and bag reading
from scipy import signal

from geardyn_ros import cm
from geardyn_ros.core import load_example

CRACK = {"kind": "root_crack", "gear": "pinion", "tooth": 3, "crack_depth_m": 1e-3}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="run-up time [s]")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "runup_example.png")
    args = ap.parse_args()
    base = load_example("example_ii_b").model_dump(mode="json")
    z = base["pinion"]["teeth"]
    runup = ("--run-up", f"1000:5000:{args.seconds:g}")
    runs = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, errors in (("healthy", {}), ("1 mm root crack, pinion tooth 3", {"tooth_faults": [CRACK]})):
            bag = Path(tmp) / f"{len(runs)}.mcap"
            record(dict(base, gear_errors=errors), bag, args.seconds, *runup)
            runs[name] = {"acc": signals(bag, "/gearbox/sensors/accelerometer", "housing_acceleration"),
                          "dte": signals(bag)}  # fmt: skip
    t, acc, edges = runs["1 mm root crack, pinion tooth 3"]["acc"]
    fs = 1 / (t[1] - t[0])
    fig, axes = plt.subplots(2, 2, figsize=(13, 8.5))
    f, tt, sxx = signal.spectrogram(acc, fs, nperseg=2048, noverlap=1536)
    ax = axes[0, 0]
    ax.pcolormesh(tt, f / 1e3, 10 * np.log10(sxx + 1e-30), shading="auto", vmin=10 * np.log10(sxx.max()) - 60)
    ax.set(xlabel="time [s]", ylabel="frequency [kHz]", ylim=(0, 12),
           title="housing acceleration: spectrogram (mesh harmonics rise, resonances stay)")  # fmt: skip
    orders, speeds, spectra = cm.order_map(t, acc, edges, revs_per_frame=4)
    ax = axes[0, 1]
    level = 20 * np.log10(spectra + 1e-30)
    ax.pcolormesh(orders, speeds * 60, level, shading="auto", vmin=level.max() - 60)
    ax.set(xlabel="order (per pinion revolution)", ylabel="pinion speed [rpm]", xlim=(0, 4.5 * z),
           title="order map: mesh orders 28 k are straight lines, resonance crossings bands")  # fmt: skip
    o, amp = cm.order_spectrum(cm.order_track(t, acc, edges))
    ax = axes[1, 0]
    ax.semilogy(o, amp + 1e-12, lw=0.7)
    for k in range(1, 5):
        ax.axvline(k * z, color="0.7", lw=0.8, ls=":")
    ax.set(xlabel="order", ylabel="amplitude [m/s^2]", xlim=(0, 4.5 * z),
           title="order spectrum of the whole run-up (order tracked)")  # fmt: skip
    ax = axes[1, 1]
    baseline = None
    for name, sig in runs.items():
        t_d, dte, e = sig["dte"]
        res = cm.difference(cm.tsa(t_d, dte, e), z)
        baseline = baseline if baseline is not None else float(np.var(res))
        angle = np.linspace(0, 360, res.size, endpoint=False)
        fm4, na4 = cm.fm4(res), cm.na4(res, baseline)
        ax.plot(angle, res * 1e9, lw=1, label=f"{name}: FM4 {fm4:.1f}, NA4 {na4:.3g}")
        print(f"{name}: {e.size} tach edges over the run-up, DTE TSA residual rms {np.std(res) * 1e9:.2f} "
              f"nm, FM4 {fm4:.2f}, NA4 {na4:.3g}, peak at "
              f"{angle[np.argmax(np.abs(res))] / (360 / z):.2f} tooth pitches")  # fmt: skip
    for k in (3, 4):
        ax.axvline(k * 360 / z, color="0.7", lw=0.8, ls=":")
    ax.set(xlabel="pinion angle from the tach edge [deg]", ylabel="DTE TSA residual [nm]",
           title="the crack found by the TSA of the run-up")  # fmt: skip
    ax.legend(fontsize=8)
    peak = np.argmax(spectra[:, np.argmin(np.abs(orders - z))])
    print(f"order map: {speeds.size} frames from {speeds[0] * 60:.0f} to {speeds[-1] * 60:.0f} rpm; the "
          f"mesh order's largest level at {speeds[peak] * 60:.0f} rpm "
          f"({speeds[peak] * z / 1e3:.2f} kHz)")
    fig.tight_layout()
    fig.savefig(args.out, dpi=80)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
