"""A bearing-diagnosis example: record Example II-B with a defect in the pinion's SKF 6205 bearing
(outer race, inner race, a rolling element; and one with a cracked pinion tooth as well), then
look at the pinion-bearing accelerometer as a vibration analyst would: the band of highest
spectral kurtosis (a short-time-Fourier kurtogram), the envelope spectrum of the signal
band-passed there, with the bearing's characteristic frequencies marked; and, beside it, the
gear metrics of the time-synchronous average of the housing accelerometer, which separate the
tooth crack from the bearing defect. Plots to docs/bearing_example.png and prints a table.

    .venv/bin/python scripts/bearing_example.py [--seconds 2.0]

Defects 0.2 mm wide and 0.1 mm deep at the centre of the load zone (`simulate --bearing-faults`),
slip 1.5 %; the accelerometers carry 2 m/s^2 rms of noise (`sensors:` in each run's YAML).
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cm_example import record, signals

from geardyn_ros import cm
from geardyn_ros.core import load_example
from geardyn_ros.core.bearings import characteristic_orders
from geardyn_ros.core.config import BearingSpec

ROOT = Path(__file__).resolve().parent.parent
FS = 51200.0
ACCEL = "/gearbox/sensors/accelerometer/pinion_bearing"
DEFECT = "width_m: 0.0002, depth_m: 0.0001"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "bearing_example.png")
    args = ap.parse_args()
    base = load_example("example_ii_b").model_dump(mode="json")
    noisy = {"noise_rms_m_per_s2": 2.0}
    base["sensors"] = {"accelerometer": noisy, "pinion_bearing_accelerometer": noisy}
    crack = {"kind": "root_crack", "gear": "pinion", "tooth": 3, "crack_depth_m": 2e-3}
    cases = {
        "healthy": ("[]", {}),
        "outer race": (f"[{{kind: outer_race, bearing: pinion, {DEFECT}}}]", {}),
        "inner race": (f"[{{kind: inner_race, bearing: pinion, {DEFECT}}}]", {}),
        "rolling element": (f"[{{kind: rolling_element, bearing: pinion, {DEFECT}}}]", {}),
        "outer race + 2 mm root crack": (f"[{{kind: outer_race, bearing: pinion, {DEFECT}}}]",
                                         {"tooth_faults": [crack]}),
    }  # fmt: skip
    f_shaft = base["operating_point"]["pinion_speed_rad_per_s"] / (2 * math.pi)
    orders = characteristic_orders(BearingSpec.model_validate(base["bearings"]["pinion"]))
    freqs = {k: v * f_shaft for k, v in orders.items()}
    z = base["pinion"]["teeth"]
    rows, spectra = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for i, (name, (faults, errors)) in enumerate(cases.items()):
            bag = Path(tmp) / f"{i}.mcap"
            record(dict(base, gear_errors=errors), bag, args.seconds, "--bearing-faults", faults)
            t, acc, edges = signals(bag, ACCEL, "pinion_bearing_acceleration")
            _, housing, _ = signals(bag, "/gearbox/sensors/accelerometer", "housing_acceleration")
            lo, hi, sk = cm.kurtogram_band(acc, FS, min_frequency=2000.0)
            f, amp = cm.envelope_spectrum(acc, FS, (lo, hi))
            spectra[name] = (f, amp, lo, hi)

            def level(freq, f=f, amp=amp):
                return amp[np.abs(f - freq) <= 1.5].max()

            avg = cm.tsa(t, housing, edges)
            d = cm.difference(avg, z)
            peaks = [level(freqs["bpfo"]), level(freqs["bpfi"]), level(2 * freqs["bsf"])]
            rows.append((name, lo, hi, sk, *peaks, cm.fm4(d), cm.m6a(d), cm.energy_ratio(avg, z)))
    print(f"shaft {f_shaft:.2f} Hz; FTF {freqs['ftf']:.2f}, BPFO {freqs['bpfo']:.2f}, "
          f"BPFI {freqs['bpfi']:.2f}, BSF {freqs['bsf']:.2f} Hz")  # fmt: skip
    print("| run | kurtogram band [kHz] | SK | envelope at BPFO / BPFI / 2 x BSF [m/s²] | FM4 | M6A | ER |")
    print("|---|---|---|---|---|---|---|")
    for name, lo, hi, sk, o, i_, b, fm4, m6a, er in rows:
        print(f"| {name} | {lo / 1e3:.1f}-{hi / 1e3:.1f} | {sk:.1f} | {o:.2f} / {i_:.2f} / {b:.2f} | "
              f"{fm4:.2f} | {m6a:.1f} | {er:.3f} |")  # fmt: skip

    fig, axes = plt.subplots(len(spectra) - 1, 1, figsize=(9, 10), sharex=True)
    marks = {"outer race": ("bpfo", 1.0), "inner race": ("bpfi", 1.0), "rolling element": ("bsf", 2.0),
             "outer race + 2 mm root crack": ("bpfo", 1.0)}  # fmt: skip
    healthy = spectra["healthy"]
    for ax, name in zip(axes, [n for n in spectra if n != "healthy"], strict=True):
        f, amp, lo, hi = spectra[name]
        ax.plot(healthy[0], healthy[1], color="0.7", lw=0.8, label="healthy")
        ax.plot(f, amp, lw=0.8, label=f"{name} (band {lo / 1e3:.1f}-{hi / 1e3:.1f} kHz)")
        key, mult = marks[name]
        for k in range(1, 6):
            ax.axvline(k * mult * freqs[key], color="C3", ls=":", lw=0.8)
        ax.set_ylabel("envelope [m/s²]")
        ax.legend(loc="upper right", fontsize=8)
        ax.set_title(f"{name}: {key.upper()}{' x 2' if mult == 2 else ''} harmonics dotted", fontsize=9)
    axes[-1].set_xlim(0, 1600)
    axes[-1].set_xlabel("frequency [Hz]")
    fig.suptitle("Envelope spectra of the pinion-bearing accelerometer, Example II-B at 4875 rpm")
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
