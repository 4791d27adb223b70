"""Beyond the paper: the nonlinear contact (teeth that separate, backlash) against the known
behaviour of a spur pair at light load near its primary resonance (Kahraman & Singh, J. Sound Vib.
142, 1990; Blankenship & Kahraman, J. Sound Vib. 185, 1995): a softening response, jumps, and a
band of speeds where a slow up-sweep and a slow down-sweep differ."""

from __future__ import annotations

import dataclasses
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from ..core.units import LBF_IN, MICROINCH
from ..engine import speed_sweep
from .common import Context, _op, _second
from .report import Check, Section

JUMP = 1.8  # a jump: the RMS DTE changes by more than this factor between neighbouring speeds


def _jump(freq: np.ndarray, rms: np.ndarray, rising: bool) -> float:
    """The mesh frequency [Hz] midway between the two points of the sweep (in its order) where its
    RMS DTE jumps up (``rising``) or down by more than ``JUMP``; NaN if it does not."""
    ratio = rms[1:] / rms[:-1]
    hit = np.flatnonzero(ratio > JUMP if rising else ratio < 1.0 / JUMP)
    return float(0.5 * (freq[hit[0]] + freq[hit[0] + 1])) if hit.size else math.nan


def contact_hysteresis(ctx: Context) -> Section:
    sec = Section(
        "Nonlinear contact: softening, jumps and hysteresis at light load",
        text=(
            "Example II-A at 100 lb in (11.3 N m), its 0.255 mm backlash from the tooth thicknesses, Benedict-Kelley "
            "friction: stepped speed sweeps up and down through the primary resonance with the state carried from "
            "each speed to the next (hold, then the RMS of the DTE about its mean over the end of the hold), beside "
            "the linear (LTV) model at the same speeds. A spur pair with backlash at light load is expected to "
            "soften (the resonance bends to lower frequencies once the teeth separate), to jump up on the up-sweep "
            "and down on the down-sweep at different speeds, and to agree with the linear model where the teeth stay "
            "in contact (Kahraman & Singh 1990; Blankenship & Kahraman 1995)."
        ),
    )
    system = ctx.system("example_ii_a")
    op = _op(system, torque=100 * LBF_IN, contact="nonlinear")
    rpm = np.arange(3000.0, 13000.0 + 1.0, 500.0 if ctx.quick else 250.0)
    hold, measure = (0.03, 0.015) if ctx.quick else (0.06, 0.03)
    speeds = rpm * math.pi / 30.0
    up = speed_sweep(system, op, speeds, hold=hold, measure=measure)
    down = {k: v[::-1] for k, v in speed_sweep(system, op, speeds[::-1], hold=hold, measure=measure).items()}
    lin = speed_sweep(system, dataclasses.replace(op, contact="linear"), speeds, hold=hold, measure=measure)
    f = up["mesh_frequency"]
    f_up = _jump(f, up["dte_rms"], rising=True)
    f_down = _jump(f[::-1], down["dte_rms"][::-1], rising=False)
    f_linear_peak = float(f[np.argmax(lin["dte_rms"])])
    f_nonlinear_peak = float(f[np.argmax(np.maximum(up["dte_rms"], down["dte_rms"]))])
    # in contact at a speed and at the one before it in the sweep (the transient of a jump has died out)
    ratios = []
    for sweep, order in ((up, np.arange(f.size)), (down, np.arange(f.size)[::-1])):
        touching = ((sweep["separation_fraction"] == 0) & (sweep["back_contact_fraction"] == 0))[order]
        sel = order[touching & np.concatenate([[True], touching[:-1]])]
        ratios.append(sweep["dte_rms"][sel] / lin["dte_rms"][sel] - 1.0)
    kept = sum(r.size for r in ratios)
    agree = float(np.max(np.abs(np.concatenate(ratios))))
    sec.checks += [
        Check("contact_hysteresis_band", "hysteresis band: up-sweep jump minus down-sweep jump", f_up - f_down,
              "> 0 (jump up above jump down)", "> 0 Hz", bool(f_up - f_down > 0), unit="Hz",
              note=f"jump up at {f_up:.0f} Hz ({f_up / 28 * 60:.0f} rpm), down at {f_down:.0f} Hz "
                   f"({f_down / 28 * 60:.0f} rpm)"),
        Check("contact_softening", "peak of the nonlinear response below the linear resonance",
              f_nonlinear_peak, f"< {f_linear_peak:.0f} Hz (softening)", "below the linear peak",
              f_nonlinear_peak < f_linear_peak, unit="Hz"),
        Check("contact_separates_on_the_upper_branch", "fraction of time separated on the upper branch",
              float(down["separation_fraction"].max()), "> 0", "> 0.2", bool(down["separation_fraction"].max() > 0.2)),
        Check("contact_kept_equals_linear", "where the teeth stay in contact: RMS DTE against the linear model",
              agree, 0.0, "< 1e-5 relative", agree < 1e-5,
              note=f"{kept} of {2 * f.size} sweep points in contact there and at the speed before"),
    ]  # fmt: skip
    sec.text += (
        f" Jump up on the up-sweep at {f_up:.0f} Hz mesh frequency, down on the down-sweep at {f_down:.0f} Hz: a "
        f"hysteresis band of {f_up - f_down:.0f} Hz; the linear model peaks at {f_linear_peak:.0f} Hz, the nonlinear "
        f"response at {f_nonlinear_peak:.0f} Hz. Hold {hold * 1e3:.0f} ms per speed, RMS over the last "
        f"{measure * 1e3:.0f} ms."
    )
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.axvspan(f_down, f_up, color="0.9", label="hysteresis band")
    ax.plot(f, lin["dte_rms"] * 1e6, "k:", label="linear (LTV), teeth never separate")
    ax.plot(f, up["dte_rms"] * 1e6, "C0.-", label="nonlinear, up-sweep")
    ax.plot(f, down["dte_rms"] * 1e6, "C3.-", label="nonlinear, down-sweep")
    ax.set(xlabel="mesh frequency [Hz]", ylabel="RMS DTE [um]")
    _second(ax, MICROINCH * 1e6, "[uin]")
    ax.legend(fontsize=8)
    ctx.save(fig, "contact_hysteresis.png", "RMS DTE against mesh frequency, slow up- and down-sweeps", sec)
    return sec
