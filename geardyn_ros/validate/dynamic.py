"""The paper's dynamic studies: Example I and Example II responses, the low-speed limit, the
mesh harmonics against torque and temperature, the natural frequencies (Eq. 21) and the stepper
against an independent integrator."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from ..core import (
    OperatingCondition,
    Stepper,
    eq21_frequencies,
    mesh_harmonics,
)
from ..core.analysis import amplitude_spectrum
from ..core.units import LBF, LBF_IN, MICROINCH, c_from_f
from ..engine import simulate
from .common import (
    PAPER_FREQS,
    TEMPS_F,
    TORQUES_LBIN,
    Context,
    _harmonics,
    _holds,
    _monotonic,
    _op,
    _second,
    _within,
)
from .report import Check, Section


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
            speed=speed, torque=2000 * LBF_IN, friction_law="constant", mu=mu, kind="sdof", contact="linear"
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
