"""The paper's studies, each a section of the report: computations, figures and checks.

Operating points are the paper's, converted once with the exact factors of ``core.units``.
Figures show SI units with the paper's units on a second axis (lb in, lbf, micro-inch, degF).
Harmonic amplitudes come from a least-squares fit of the mesh orders to the periodic steady
state (``core.analysis.mesh_harmonics``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from ..core import (
    GearSystem,
    OperatingCondition,
    Stepper,
    eq21_frequencies,
    load_example,
    mesh_harmonics,
    ste_harmonics_vs_torque,
)
from ..core.analysis import amplitude_spectrum
from ..core.units import LBF, LBF_IN, LBF_PER_IN, MICROINCH, c_from_f, rad_per_s_from_rpm
from ..engine import simulate
from .report import Check, Section

__all__ = ["STUDIES", "Context"]

TABLE_3 = np.array(
    [  # paper Table 3: rows 104 ... 176 degF, columns 500 ... 900 lb in
        [0.032, 0.033, 0.034, 0.035, 0.036],
        [0.034, 0.036, 0.037, 0.037, 0.038],
        [0.036, 0.037, 0.038, 0.039, 0.040],
        [0.038, 0.040, 0.041, 0.041, 0.042],
        [0.040, 0.041, 0.042, 0.043, 0.044],
    ]
)
TEMPS_F = (104, 122, 140, 158, 176)
TORQUES_LBIN = (500, 600, 700, 800, 900)
RPM_II = 4875.0
PAPER_FREQS = {"eq21": (5130.0, 8473.0, 11780.0), "sdof": 6716.0, "oloa": 9748.0}  # Section 5.3, Example I


@dataclasses.dataclass
class Context:
    out: object  # Path of the report directory
    quick: bool
    _systems: dict = dataclasses.field(default_factory=dict)

    def system(self, name: str) -> GearSystem:
        if name not in self._systems:
            self._systems[name] = GearSystem.from_config(load_example(name))
        return self._systems[name]

    def save(self, fig, name: str, caption: str, section: Section) -> None:
        """The figure as a small PNG (256-colour palette) in the report directory."""
        from PIL import Image

        fig.tight_layout()
        path = self.out / name
        fig.savefig(path, dpi=72 if self.quick else 80)
        plt.close(fig)
        Image.open(path).convert("RGB").quantize(256).save(path, optimize=True)
        section.figures.append((name, caption))


def _op(system: GearSystem, **kw) -> OperatingCondition:
    return OperatingCondition.from_config(system.config, **kw)


def _second(ax, factor: float, label: str, axis: str = "y") -> None:
    """A second axis in the other unit system: value_there = value_here / factor."""
    funcs = (lambda v: v / factor, lambda v: v * factor)
    if axis == "y":
        ax.secondary_yaxis("right", functions=funcs).set_ylabel(label)
    else:
        ax.secondary_xaxis("top", functions=funcs).set_xlabel(label)


def _harmonics(system: GearSystem, op: OperatingCondition, channels, cycles: int) -> dict[str, np.ndarray]:
    fs = 51200.0
    f_m = system.geometry.mesh_frequency(op.speed)
    b = simulate(system, op, duration=cycles / f_m, sample_rate=fs)
    return {c: mesh_harmonics(b[c], fs, f_m) for c in channels}


def _monotonic(x) -> bool:
    return bool(np.all(np.diff(x) > 0))


def _within(
    id_: str, title: str, value: float, paper: float, rel: float, unit: str, known: str | None
) -> Check:
    """A value against the paper's, within a relative tolerance."""
    return Check(id_, title, float(value), paper, f"within {100 * rel:g} %", abs(value / paper - 1) < rel,
                 unit=unit, known_difference=known)  # fmt: skip


def _holds(id_: str, title: str, ok, paper: str, tolerance: str) -> Check:
    """A check of a stated trend or property: value "yes" or "no"."""
    return Check(id_, title, "yes" if ok else "no", paper, tolerance, bool(ok))


# ---- Figs. 2, 11, 12: mesh stiffness ---------------------------------------------------------------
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
def example_i(ctx: Context) -> Section:
    sec = Section(
        "Example I: delta, F_pBx, F_pBy (Figs. 5-7)",
        text=(
            "Example I at 1000 rpm (t_c = 2.4 ms) and 2000 lb in, 6-DOF, Coulomb friction mu = 0 and 0.2, from "
            "the periodic steady state. Time histories over three mesh cycles and amplitude spectra."
        ),
    )
    system = ctx.system("example_i")
    fs = 51200.0
    f_m = system.geometry.mesh_frequency(_op(system).speed)
    runs = {
        mu: simulate(
            system,
            _op(system, friction_law="constant", mu=mu),
            duration=(20 if ctx.quick else 60) / f_m,
            sample_rate=fs,
        )
        for mu in (0.0, 0.2)
    }
    fig, axes = plt.subplots(3, 2, figsize=(11, 8.5))
    for row, (ch, label, factor, unit2) in enumerate(
        (
            ("dte", "delta [um]", 1e-6, MICROINCH),
            ("pinion_bearing_fx", "F_pBx [N]", 1.0, LBF),
            ("pinion_bearing_fy", "F_pBy [N]", 1.0, LBF),
        )
    ):
        for mu, b in runs.items():
            n = round(3 * fs / f_m)
            axes[row, 0].plot(b.times[:n] * 1e3, b[ch][:n] / factor, label=f"mu = {mu}")
            f, a = amplitude_spectrum(b[ch], fs)
            axes[row, 1].plot(f / 1e3, a / factor, label=f"mu = {mu}")
        axes[row, 0].set(xlabel="t [ms]", ylabel=label)
        axes[row, 1].set(xlabel="f [kHz]", ylabel=label.replace("[", "amplitude ["), xlim=(0, 6 * f_m / 1e3))
        _second(axes[row, 0], unit2 / factor, "[uin]" if ch == "dte" else "[lbf]")
        axes[row, 0].legend(fontsize=7)
    ctx.save(
        fig,
        "example_i.png",
        "Example I at t_c = 2.4 ms: delta, F_pBx, F_pBy and spectra, mu = 0 and 0.2",
        sec,
    )
    h = {mu: mesh_harmonics(b["dte"], fs, f_m) for mu, b in runs.items()}
    fy0 = float(np.max(np.abs(runs[0.0]["pinion_bearing_fy"])))
    fx0 = float(np.ptp(runs[0.0]["pinion_bearing_fx"]))
    sec.checks += [
        Check(
            "fig7_mu0",
            "No OLOA bearing force without friction (max |F_pBy| / p-p F_pBx)",
            fy0 / fx0,
            0.0,
            "< 1e-9",
            fy0 / fx0 < 1e-9,
        ),
        Check(
            "fig5_h2",
            "Friction raises delta's 2nd mesh harmonic (mu 0.2 / mu 0)",
            float(h[0.2][1] / h[0.0][1]),
            "> 1 (Sections 5.1-5.2)",
            "> 1.05",
            h[0.2][1] > 1.05 * h[0.0][1],
        ),
        Check(
            "fig7_mu02",
            "Friction excites the OLOA bearing force (p-p F_pBy / p-p F_pBx, mu 0.2)",
            float(np.ptp(runs[0.2]["pinion_bearing_fy"]) / np.ptp(runs[0.2]["pinion_bearing_fx"])),
            "comparable (Fig. 7)",
            "> 0.05",
            np.ptp(runs[0.2]["pinion_bearing_fy"]) > 0.05 * np.ptp(runs[0.2]["pinion_bearing_fx"]),
        ),
    ]
    return sec


# ---- Fig. 8: very low speed ---------------------------------------------------------------------------------
def low_speed(ctx: Context) -> Section:
    sec = Section(
        "Very low speed: delta against the STE (Fig. 8)",
        text=(
            "Example I at t_c = 1 s (2.4 rpm), 2000 lb in, SDOF, mu = 0 and 0.1: the dynamic response is "
            "quasi-static and must follow the static transmission error; friction widens it."
        ),
    )
    system = ctx.system("example_i")
    g = system.geometry
    speed = g.base_pitch / (1.0 * g.r_bp)
    res = {}
    for mu in (0.0, 0.1):
        op = OperatingCondition(
            speed=speed, torque=2000 * LBF_IN, friction_law="constant", mu=mu, kind="sdof"
        )
        b = simulate(system, op, duration=1.0, sample_rate=2000.0 if ctx.quick else 4000.0)
        res[mu] = (b, system.model(op).table.static_te(b["mesh_phase"] * g.base_pitch))
    fig, ax = plt.subplots(figsize=(8, 4))
    for mu, (b, _) in res.items():
        ax.plot(b.times, b["dte"] * 1e6, label=f"delta, mu = {mu}")
    ax.plot(res[0.0][0].times, res[0.0][1] * 1e6, "k--", label="STE")
    ax.set(xlabel="t / t_c", ylabel="[um]")
    _second(ax, MICROINCH * 1e6, "[uin]")
    ax.legend()
    ctx.save(
        fig, "low_speed.png", "Example I at t_c = 1 s: delta(t) with mu = 0 and 0.1 against the STE", sec
    )
    b0, ste = res[0.0]
    dev = float(np.max(np.abs(b0["dte"] - ste)) / np.ptp(ste))
    widen = float(np.ptp(res[0.1][0]["dte"]) / np.ptp(b0["dte"]))
    sec.checks += [
        Check(
            "fig8_ste",
            "delta follows the STE at mu = 0 (max deviation / p-p STE)",
            dev,
            0.0,
            "< 0.01",
            dev < 0.01,
        ),
        Check(
            "fig8_mu",
            "friction widens delta (p-p mu 0.1 / p-p mu 0)",
            widen,
            "> 1 (Fig. 8)",
            "> 1.05",
            widen > 1.05,
        ),
    ]
    return sec


# ---- Fig. 9, Table 3: Benedict-Kelley friction ---------------------------------------------------------------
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
def example_ii(ctx: Context) -> Section:
    sec = Section(
        "Example II-A against II-B: x_p, y_p, delta (Figs. 14-15)",
        text=(
            "Both at 500 lb in, 4875 rpm, 140 degF with Benedict-Kelley friction: shaft displacements at the "
            "pinion and the dynamic transmission error, time histories and spectra."
        ),
    )
    fs = 51200.0
    runs = {}
    for name in ("example_ii_a", "example_ii_b"):
        system = ctx.system(name)
        op = _op(system)
        f_m = system.geometry.mesh_frequency(op.speed)
        runs[name] = simulate(system, op, duration=(40 if ctx.quick else 200) / f_m, sample_rate=fs)
    fig, axes = plt.subplots(3, 2, figsize=(11, 8.5))
    for row, ch in enumerate(("pinion_x", "pinion_y", "dte")):
        for name, b in runs.items():
            n = round(4 * fs / 2275.0)
            x = b[ch] - b[ch].mean()
            axes[row, 0].plot(b.times[:n] * 1e3, x[:n] * 1e6, label=name)
            f, a = amplitude_spectrum(b[ch], fs)
            axes[row, 1].plot(f / 1e3, a * 1e6, label=name)
        axes[row, 0].set(xlabel="t [ms]", ylabel=f"{ch} - mean [um]")
        axes[row, 1].set(xlabel="f [kHz]", ylabel=f"{ch} amplitude [um]", xlim=(0, 12))
        _second(axes[row, 0], MICROINCH * 1e6, "[uin]")
        axes[row, 0].legend(fontsize=7)
    ctx.save(fig, "example_ii.png", "II-A and II-B at 500 lb in: x_p, y_p, delta and their spectra", sec)
    rms = {n: {c: float(np.std(b[c])) for c in ("pinion_x", "pinion_y", "dte")} for n, b in runs.items()}
    red = 1 - rms["example_ii_b"]["pinion_x"] / rms["example_ii_a"]["pinion_x"]
    sec.checks += [
        Check(
            "fig14_x",
            "tip relief reduces the alternating x_p (1 - rms II-B / rms II-A)",
            red,
            0.9,
            ">= 0.9 ('over 90 %')",
            red >= 0.9,
            known_difference=(
                "with the geometry-derived Example II inertias the torsional mode (4399 Hz) sits near the "
                "2nd mesh harmonic (4550 Hz), which keeps II-B's LOA response large"
            ),
        ),
        Check(
            "fig14_y",
            "II-B: y_p exceeds x_p (rms y_p / rms x_p)",
            rms["example_ii_b"]["pinion_y"] / rms["example_ii_b"]["pinion_x"],
            "> 1",
            "> 1",
            rms["example_ii_b"]["pinion_y"] > rms["example_ii_b"]["pinion_x"],
            known_difference=(
                "same cause: the LOA response of II-B is amplified by the torsional mode near 2 f_m"
            ),
        ),
    ]
    return sec


# ---- Figs. 17-21: harmonics against torque and temperature ------------------------------------------------------
def harmonics(ctx: Context) -> Section:
    sec = Section(
        "Mesh harmonics against torque and temperature (Figs. 17-21)",
        text=(
            "Orders 1-5 of x_p, y_p and delta at 4875 rpm with Benedict-Kelley friction: against torque at 140 "
            "degF (II-A and II-B), and against oil temperature at 500 lb in (II-B). As in the paper, each is "
            "normalised by the first harmonic of y_p of II-B at 500 lb in, 140 degF."
        ),
    )
    torques = (500, 700, 900) if ctx.quick else TORQUES_LBIN
    temps = (104, 140, 176) if ctx.quick else TEMPS_F
    cycles = 30 if ctx.quick else 60
    chans = ("pinion_x", "pinion_y", "dte")
    vs_t = {
        n: np.array(
            [
                [*_harmonics(ctx.system(n), _op(ctx.system(n), torque=T * LBF_IN), chans, cycles).values()]
                for T in torques
            ]
        )
        for n in ("example_ii_a", "example_ii_b")
    }  # (torque, channel, order)
    sysb = ctx.system("example_ii_b")
    vs_f = np.array(
        [
            [
                *_harmonics(
                    sysb, _op(sysb, torque=500 * LBF_IN, oil_temp_c=c_from_f(TF)), chans, cycles
                ).values()
            ]
            for TF in temps
        ]
    )
    ref = vs_t["example_ii_b"][list(torques).index(500), 1, 0]
    fig, axes = plt.subplots(2, 3, figsize=(13, 7))
    for j, ch in enumerate(chans):
        for name, style in (("example_ii_b", "-"), ("example_ii_a", "--")):
            for k in range(5 if name == "example_ii_b" else 2):
                axes[0, j].plot(
                    torques,
                    vs_t[name][:, j, k] / ref,
                    style,
                    marker="o",
                    ms=3,
                    label=f"{name[-4:]} n = {k + 1}",
                )
        axes[0, j].set(
            title=f"{ch} against torque (140 degF)", xlabel="torque [lb in]", ylabel="normalised amplitude"
        )
        for k in range(5):
            axes[1, j].plot(temps, vs_f[:, j, k] / ref, marker="o", ms=3, label=f"II-B n = {k + 1}")
        axes[1, j].set(
            title=f"{ch} against temperature (500 lb in)",
            xlabel="oil temperature [degF]",
            ylabel="normalised amplitude",
        )
        _second(axes[0, j], 1 / LBF_IN, "[N m]", axis="x")
        for ax in axes[:, j]:
            ax.legend(fontsize=6)
    ctx.save(
        fig, "harmonics.png", "Mesh harmonics 1-5 of x_p, y_p and delta against torque and temperature", sec
    )
    xb, yb, db = (vs_t["example_ii_b"][:, j, :] for j in range(3))
    xa, da = vs_t["example_ii_a"][:, 0, :], vs_t["example_ii_a"][:, 2, :]
    spread = lambda a: float(np.ptp(a) / np.mean(a))  # noqa: E731
    sens_y, sens_x = spread(vs_f[:, 1, 0]), spread(vs_f[:, 0, 0])
    min_x = int(torques[int(np.argmin(xb[:, 0]))])
    i500 = list(torques).index(500)
    sec.checks += [
        _holds(
            "fig17_a",
            "II-A x_p harmonics 1-2 grow with torque",
            _monotonic(xa[:, 0]) and _monotonic(xa[:, 1]),
            "monotonic growth (Fig. 17)",
            "strictly increasing",
        ),
        Check(
            "fig17_b",
            "II-B x_p harmonic 1 smallest near the optimal torque",
            float(min_x),
            500.0,
            "at 500-600 lb in",
            min_x <= 600,
            unit="lb in",
        ),
        Check(
            "fig17_ab",
            "II-A x_p harmonics 1-2 exceed II-B's at the optimal torque (smaller ratio A / B of the two)",
            float(min(xa[i500, 0] / xb[i500, 0], xa[i500, 1] / xb[i500, 1])),
            "> 1 ('much higher values', Fig. 17)",
            "> 1",
            bool(xa[i500, 0] > xb[i500, 0] and xa[i500, 1] > xb[i500, 1]),
        ),
        _holds(
            "fig18",
            "II-B y_p harmonic 1 grows monotonically with torque",
            _monotonic(yb[:, 0]),
            "monotonic growth (Fig. 18)",
            "strictly increasing",
        ),
        _holds(
            "fig19_a",
            "II-A delta harmonics 1-2 grow with torque",
            _monotonic(da[:, 0]) and _monotonic(da[:, 1]),
            "monotonic growth (Fig. 19a)",
            "strictly increasing",
        ),
        Check(
            "fig19_b",
            "II-B delta: 2nd harmonic comparable to the 1st at 500 lb in (H2 / H1)",
            float(db[i500, 1] / db[i500, 0]),
            "comparable (Fig. 19)",
            ">= 0.5",
            db[i500, 1] >= 0.5 * db[i500, 0],
        ),
        Check(
            "fig20_21",
            "y_p more sensitive to temperature than x_p (spread of H1 over temperature, y / x)",
            sens_y / max(sens_x, 1e-300),
            "> 1 (Figs. 20-21)",
            "> 1",
            sens_y > sens_x,
        ),
    ]
    return sec


# ---- Section 5.3: natural frequencies -------------------------------------------------------------------------
def natural_frequencies(ctx: Context) -> Section:
    sec = Section(
        "Natural frequencies (Section 5.3, Eq. 21)",
        text=(
            "Example I: the three LOA modes of Eq. 21, the averaged 6-DOF modal analysis, the SDOF frequency and the "
            "OLOA bearing mode, next to the paper's 5130 / 8473 / 11 780 Hz, 6716 Hz and 9748 Hz."
        ),
    )
    system = ctx.system("example_i")
    m = system.model(_op(system, friction_law="none"))
    b = system.bodies
    k_m = m.table.mean_stiffness
    f21 = eq21_frequencies(k_m=k_m, m_e=system.J_e, m_p=b.m_p, m_g=b.m_g, K_px=b.K_px, K_gx=b.K_gx)
    f6 = m.natural_frequencies()
    f_sdof = math.sqrt(k_m / system.J_e) / (2 * math.pi)
    f_oloa = math.sqrt(b.K_py / b.m_p) / (2 * math.pi)
    sec.text += (
        f"\n\nEq. 21: {', '.join(f'{f:.0f}' for f in f21)} Hz; 6-DOF averaged: "
        f"{', '.join(f'{f:.0f}' for f in f6)} Hz; SDOF {f_sdof:.0f} Hz; OLOA {f_oloa:.0f} Hz. "
        f"Mean mesh stiffness {k_m:.3e} N/m. The LOA frequencies scale with sqrt(k_m): the analytic "
        "stiffness below the paper's FE value lowers them; the OLOA mode depends only on the bearing "
        "stiffness and mass of Table 1."
    )
    why = "the analytic mean mesh stiffness is about 16 % below the paper's FE-based one, and f ~ sqrt(k_m)"
    for i, (f, p) in enumerate(zip(f21, PAPER_FREQS["eq21"], strict=True)):
        sec.checks.append(_within(f"eq21_{i + 1}", f"Eq. 21 mode {i + 1}", f, p, 0.05, "Hz", why))
    matched = bool(
        np.allclose(
            np.sort(np.concatenate([f21, [f_oloa, math.sqrt(b.K_gy / b.m_g) / (2 * math.pi)]])), f6, rtol=1e-9
        )
    )
    sec.checks += [
        _holds("eq21_6dof", "Eq. 21 equals the averaged 6-DOF LOA modes", matched, "yes (Section 5.3)", "rtol 1e-9"),
        _within("sdof", "SDOF natural frequency", f_sdof, PAPER_FREQS["sdof"], 0.05, "Hz", why),
        _within("oloa", "OLOA bearing mode sqrt(K_py / m_p)", f_oloa, PAPER_FREQS["oloa"], 0.05, "Hz",
                "Table 1's bearing stiffness and pinion mass give 8683 Hz; the paper's 9748 Hz is not "
                "reproducible from its own Table 1"),
    ]  # fmt: skip
    return sec


# ---- accuracy of the stepper ----------------------------------------------------------------------------------
def stepper_accuracy(ctx: Context) -> Section:
    from ..core.reference import reference_solution

    sec = Section(
        "Accuracy of the fast stepper against solve_ivp",
        text=(
            "The exact-discretisation stepper against scipy's DOP853 at rtol 1e-9, from rest (every mode's start "
            "transient), over two mesh cycles at 51.2 kHz output, for each example."
        ),
    )
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for name in ("example_i",) if ctx.quick else ("example_i", "example_ii_a", "example_ii_b"):
        system = ctx.system(name)
        st = Stepper(system, _op(system), initial="rest")
        m = st.discretisation.model
        b = st.advance(int(2 * m.mesh_period * st.sample_rate))
        ref = reference_solution(m, np.zeros(m.n_state), b.times, rtol=1e-9)
        dte_ref = ref[:, : m.n_dof] @ m.g
        err = float(np.sqrt(np.mean((b["dte"] - dte_ref) ** 2)) / np.sqrt(np.mean(dte_ref**2)))
        ax.plot(b.times * 1e3, (b["dte"] - dte_ref) * 1e9, label=f"{name}: rel. RMS {err:.1e}")
        sec.checks.append(
            Check(
                f"stepper_{name}",
                f"stepper vs DOP853, delta relative RMS error ({name})",
                err,
                0.0,
                "< 1e-5",
                err < 1e-5,
            )
        )
    ax.set(xlabel="t [ms]", ylabel="delta error [nm]")
    ax.legend(fontsize=7)
    ctx.save(fig, "stepper_accuracy.png", "Stepper minus DOP853 reference, from rest", sec)
    return sec


STUDIES: list[Callable[[Context], Section]] = [
    stiffness,
    example_i,
    low_speed,
    friction,
    ste_vs_torque,
    pair_loads,
    example_ii,
    harmonics,
    natural_frequencies,
    stepper_accuracy,
]
