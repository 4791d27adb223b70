"""The paper's static studies: the single-pair and mesh stiffness and STE, the Benedict-Kelley
friction coefficient against Table 3, the STE harmonics against torque, the load sharing among
the pairs."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from ..core import (
    ste_harmonics_vs_torque,
)
from ..core.units import LBF, LBF_IN, LBF_PER_IN, MICROINCH, c_from_f, rad_per_s_from_rpm
from ..engine import simulate
from .common import (
    RPM_II,
    TABLE_3,
    TEMPS_F,
    TORQUES_LBIN,
    Context,
    _holds,
    _monotonic,
    _op,
    _second,
)
from .report import Check, Section


def stiffness(ctx: Context) -> Section:
    sec = Section(
        "Mesh stiffness k(t) (Figs. 2, 11, 12)",
        text=(
            "Single-pair stiffness along the path of contact and the combined k(t) over one mesh cycle, from "
            "the static loaded contact analysis (potential-energy tooth stiffness, Sainsot fillet, exact "
            "compatible deflections, premature tip-corner contact), for Examples I, II-A and II-B at 100, 500 "
            "and 900 lb in."
        ),
    )
    fig, axes = plt.subplots(3, 2, figsize=(11, 9))
    variation = {}
    for row, name in enumerate(("example_i", "example_ii_a", "example_ii_b")):
        st = ctx.system(name).stiffness
        g = ctx.system(name).geometry
        totals = {}
        for T in (100, 500, 900):
            u, k = st.single_pair_curve(T * LBF_IN)
            axes[row, 0].plot(u * 1e3, k / 1e6, label=f"{T} lb in")
            table = st.cycle_table(T * LBF_IN)
            s, _ = table.uniform(512)
            totals[T] = table.pair_stiffness(s).sum(axis=1)
            axes[row, 1].plot(s / g.base_pitch, totals[T] / 1e6, label=f"{T} lb in")
        variation[name] = float(np.sqrt(np.mean((totals[900] - totals[100]) ** 2)) / totals[100].mean())
        axes[row, 0].set(title=f"{name}: one pair", xlabel="roll distance from A [mm]", ylabel="k_i [N/um]")
        axes[row, 1].set(title=f"{name}: combined", xlabel="t / t_c", ylabel="k(t) [N/um]")
        _second(axes[row, 1], LBF_PER_IN, "[1e6 lbf/in]")
        for ax in axes[row]:
            ax.legend(fontsize=7)
    ctx.save(fig, "stiffness.png", "Single-pair and combined mesh stiffness at 100, 500 and 900 lb in", sec)
    k_m = (
        ctx.system("example_i").model(_op(ctx.system("example_i"), friction_law="none")).table.mean_stiffness
    )
    sec.checks += [
        Check(
            "fig11a",
            "II-A k(t) barely changes with torque (RMS change 100 -> 900 lb in / mean)",
            variation["example_ii_a"],
            "small (Fig. 11a, 12a)",
            "< 0.15",
            variation["example_ii_a"] < 0.15,
        ),
        Check(
            "fig11b",
            "II-B k(t) changes much more with torque than II-A's (ratio of RMS changes)",
            variation["example_ii_b"] / variation["example_ii_a"],
            "strongly load dependent (Fig. 11b)",
            "> 4",
            variation["example_ii_b"] / variation["example_ii_a"] > 4,
        ),
        Check(
            "kmean",
            "Example I mean mesh stiffness",
            k_m / 1e8,
            8.0,
            "within 10 %",
            abs(k_m / 8.0e8 - 1) < 0.10,
            unit="1e8 N/m",
            known_difference=(
                "the paper's k(t) comes from a finite-element contact model (its Eq. 21 frequencies imply "
                f"k_m ~ 8.0e8 N/m); the analytic potential-energy stiffness here is {100 * (k_m / 8.0e8 - 1):+.0f} %"
            ),
            note="Paper value implied by its Eq. 21 frequencies and Table 1.",
        ),
    ]
    ratio = {}
    for name, T in (("example_ii_b", 100), ("example_ii_a", 500)):
        table = ctx.system(name).stiffness.cycle_table(T * LBF_IN)
        s, _ = table.uniform(2000)
        ratio[name] = 1.0 + float(np.mean((table.pair_stiffness(s) > 0).sum(1) >= 2))
    sec.checks += [
        Check(
            "ratio_b",
            "II-B loaded contact ratio at 100 lb in",
            ratio["example_ii_b"],
            1.1,
            "+-0.06",
            abs(ratio["example_ii_b"] - 1.1) <= 0.06,
        ),
        Check(
            "ratio_a",
            "II-A loaded contact ratio at 500 lb in",
            ratio["example_ii_a"],
            1.6,
            "+-0.1",
            abs(ratio["example_ii_a"] - 1.6) <= 0.1,
            known_difference=(
                "the premature contact at the sharp tip corner lengthens contact; a real tip edge is rounded"
            ),
        ),
    ]
    return sec


# ---- Figs. 5-7: Example I -----------------------------------------------------------------------------


def friction(ctx: Context) -> Section:
    sec = Section(
        "Benedict-Kelley friction (Fig. 9, Table 3)",
        text=(
            "mu along the roll angle for Example II at 4875 rpm, and its mesh average over the 5 x 5 grid of "
            "oil temperature and torque of Table 3, using the LTCA load sharing."
        ),
    )
    w = rad_per_s_from_rpm(RPM_II)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    worst = {}
    for name in ("example_ii_a", "example_ii_b"):
        f = ctx.system(name).friction
        mu = np.array(
            [
                [f.mean_mu(torque=T * LBF_IN, speed=w, oil_temp_c=c_from_f(TF)) for T in TORQUES_LBIN]
                for TF in TEMPS_F
            ]
        )
        worst[name] = (mu, float(np.max(np.abs(mu / TABLE_3 - 1))))
    sysm = ctx.system("example_ii_a")
    for TF in (104, 176):
        u, mu_u, _ = sysm.friction.benedict_kelley(torque=500 * LBF_IN, speed=w, oil_temp_c=c_from_f(TF))
        axes[0].plot(np.degrees(sysm.geometry.pinion_roll_angle(u)), mu_u, label=f"{TF} degF, 500 lb in")
    axes[0].set(xlabel="pinion roll angle [deg]", ylabel="mu", title="Fig. 9")
    axes[0].legend()
    mu_a = worst["example_ii_a"][0]
    for i, TF in enumerate(TEMPS_F):
        axes[1].plot(TORQUES_LBIN, mu_a[i], "o-", label=f"model {TF} degF")
        axes[1].plot(TORQUES_LBIN, TABLE_3[i], "k:", lw=0.8)
    axes[1].set(xlabel="torque [lb in]", ylabel="mean mu", title="Table 3 (dotted: paper)")
    _second(axes[1], 1 / LBF_IN, "[N m]", axis="x")
    axes[1].legend(fontsize=7)
    ctx.save(
        fig,
        "friction.png",
        "Benedict-Kelley mu along the roll angle, and the mesh average against Table 3",
        sec,
    )
    rows = [
        "| T [degF] \\ torque [lb in] | " + " | ".join(map(str, TORQUES_LBIN)) + " |",
        "|---|" + "---|" * len(TORQUES_LBIN),
    ]
    for i, TF in enumerate(TEMPS_F):
        rows.append(
            f"| {TF} | "
            + " | ".join(f"{m:.4f} ({p:.3f})" for m, p in zip(mu_a[i], TABLE_3[i], strict=True))
            + " |"
        )
    sec.text += "\n\nII-A mesh-average mu, model (paper):\n\n" + "\n".join(rows)
    for name, (mu, dev) in worst.items():
        sec.checks.append(
            Check(
                f"table3_{name[-4:]}",
                f"Table 3 with {name} load sharing: largest |model/paper - 1|",
                dev,
                0.0,
                "< 0.10",
                dev < 0.10,
            )
        )
        sec.checks.append(
            Check(
                f"table3_trend_{name[-4:]}",
                f"mu rises with temperature and torque ({name})",
                "yes"
                if _monotonic(mu.T.ravel()[:5])
                and np.all(np.diff(mu, axis=0) > 0)
                and np.all(np.diff(mu, axis=1) > 0)
                else "no",
                "yes (Table 3)",
                "strictly",
                bool(np.all(np.diff(mu, axis=0) > 0) and np.all(np.diff(mu, axis=1) > 0)),
            )
        )
    return sec


# ---- Fig. 10: STE harmonics -------------------------------------------------------------------------------------


def ste_vs_torque(ctx: Context) -> Section:
    sec = Section(
        "STE mesh harmonics against torque (Fig. 10)",
        text=(
            "Amplitudes of the first five mesh harmonics of the static transmission error for II-A and II-B."
        ),
    )
    torques = np.arange(100, 901, 100 if ctx.quick else 50)
    h = {
        n: ste_harmonics_vs_torque(ctx.system(n).stiffness, torques * LBF_IN)
        for n in ("example_ii_a", "example_ii_b")
    }
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, (name, hh) in zip(axes, h.items(), strict=True):
        for k in range(5):
            ax.plot(torques, hh[:, k] * 1e6, "o-", ms=3, label=f"n = {k + 1}")
        ax.set(title=name, xlabel="torque [lb in]", ylabel="STE harmonic [um]")
        _second(ax, MICROINCH * 1e6, "[uin]")
        ax.legend(fontsize=7)
    ctx.save(fig, "ste_harmonics.png", "STE mesh harmonics 1-5 against torque, II-A and II-B", sec)
    t_min = [int(torques[np.argmin(h["example_ii_b"][:, k])]) for k in (0, 1)]
    h_a = h["example_ii_a"]
    sec.checks.append(
        _holds(
            "fig10_a",
            "II-A STE harmonics 1 and 2 grow with torque",
            _monotonic(h_a[:, 0]) and _monotonic(h_a[:, 1]),
            "monotonic growth",
            "strictly increasing",
        )
    )
    for order, suffix in ((1, ""), (2, "2")):
        t = float(t_min[order - 1])
        sec.checks.append(Check(f"fig10_b{suffix}", f"II-B STE harmonic {order} smallest near the design torque", t,
                                500.0, "+-100 lb in", abs(t - 500) <= 100, unit="lb in"))  # fmt: skip
    return sec


# ---- Fig. 13: pair loads ----------------------------------------------------------------------------------------


def pair_loads(ctx: Context) -> Section:
    sec = Section(
        "Normal and friction loads per pair (Fig. 13)",
        text=(
            "II-A and II-B at 500 lb in, 4875 rpm, 140 degF (t_c = 0.44 ms), Benedict-Kelley friction: the dynamic "
            "normal load and friction force of each tooth pair over two mesh cycles."
        ),
    )
    fig, axes = plt.subplots(2, 2, figsize=(11, 7))
    checks = []
    for col, name in enumerate(("example_ii_a", "example_ii_b")):
        system = ctx.system(name)
        op = _op(system)
        f_m = system.geometry.mesh_frequency(op.speed)
        b = simulate(system, op, duration=4 / f_m, sample_rate=204800.0)
        n = round(2 * b.sample_rate / f_m)
        t = b.times[:n] * f_m
        pairs = sorted(c[: -len("_normal_load")] for c in b.channels if c.endswith("_normal_load"))
        for row, kind in enumerate(("normal_load", "friction_force")):
            shown = [
                v[:n] for v in _by_tooth_pair(b, kind, len(pairs)) if np.nanmax(np.abs(v[:n]), initial=0) > 0
            ]
            for j, v in enumerate(shown):
                axes[row, col].plot(t, v, label=f"tooth pair {j + 1}")
        axes[0, col].set(title=f"{name}: normal loads", xlabel="t / t_c", ylabel="N_i [N]")
        axes[1, col].set(title=f"{name}: friction forces", xlabel="t / t_c", ylabel="F_f,i [N]")
        for ax in axes[:, col]:
            _second(ax, LBF, "[lbf]")
            ax.legend(fontsize=7)
        total = sum(b[f"{p}_normal_load"] for p in pairs)
        err = float(np.max(np.abs(total - b["mesh_normal_force"])) / np.max(b["mesh_normal_force"]))
        checks.append(
            Check(
                f"fig13_sum_{name[-4:]}",
                f"pair loads add up to the mesh force ({name})",
                err,
                0.0,
                "< 1e-9",
                err < 1e-9,
            )
        )
        flips = [
            bool(np.any(np.diff(np.sign(b[f"{p}_friction_force"][b[f"{p}_normal_load"] > 0])) != 0))
            for p in pairs
        ]
        checks.append(
            Check(
                f"fig13_pitch_{name[-4:]}",
                f"friction reverses at the pitch point ({name})",
                "yes" if any(flips) else "no",
                "yes (Fig. 13)",
                "sign change while loaded",
                any(flips),
            )
        )
    ctx.save(
        fig,
        "pair_loads.png",
        "Normal loads and friction forces per pair at 500 lb in, 4875 rpm, 140 degF",
        sec,
    )
    sec.checks += checks
    return sec


def _by_tooth_pair(b, kind: str, n_slots: int) -> list[np.ndarray]:
    """A per-pair channel followed along each physical tooth pair (NaN outside its mesh).

    The model stores pairs by slot within the mesh cycle (slot 0 the oldest); at each new cycle
    every pair moves one slot on, so pair j is in slot j - (cycles elapsed)."""
    phase = b["mesh_phase"]
    cycle = np.concatenate([[0], np.cumsum(np.diff(phase) < -0.5)])
    slots = np.stack([b[f"pair{i}_{kind}"] for i in range(n_slots)])
    out = []
    for j in range(int(cycle[-1]) + n_slots):
        slot = j - cycle
        ok = (slot >= 0) & (slot < n_slots)
        v = np.full(phase.size, np.nan)
        v[ok] = slots[slot[ok], np.flatnonzero(ok)]
        if np.nanmax(np.abs(v), initial=0.0) > 0:
            out.append(v)
    return out


# ---- Figs. 14-15: II-A against II-B -----------------------------------------------------------------------------
