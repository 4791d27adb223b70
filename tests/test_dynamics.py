"""The 6-DOF and SDOF LTV models against the paper's checks (docs/model.md; paper Sections 4-5)."""

import math

import numpy as np
import pytest
from conftest import default_op

from geardyn_ros.core import (
    GearSystem,
    OperatingCondition,
    eq21_frequencies,
    load_example,
    mesh_harmonics,
    parse_config,
)
from geardyn_ros.core.units import LBF_IN
from geardyn_ros.engine import simulate


def _stiff_bearings(name: str, k: float = 1e13) -> GearSystem:
    cfg = load_example(name).model_dump()
    for g in ("pinion", "gear"):
        cfg[g]["support"]["bearing_stiffness_x_n_per_m"] = k
        cfg[g]["support"]["bearing_stiffness_y_n_per_m"] = k
    return GearSystem.from_config(parse_config(cfg))


def test_no_friction_no_off_line_of_action_response(systems):
    """Eqs. 15-16: mu = 0 gives y_p = y_g = 0 and no OLOA bearing forces (Fig. 7 a-b)."""
    sysm = systems["example_i"]
    b = simulate(sysm, default_op(sysm, friction_law="none"), duration=0.02, initial="rest")
    for ch in ("pinion_y", "gear_y", "pinion_bearing_fy", "gear_bearing_fy", "mesh_friction_force"):
        assert np.all(b[ch] == 0.0), ch
    assert np.ptp(b["pinion_bearing_fx"]) > 0


def test_static_equilibrium(systems):
    """Bearing forces equal and opposite; the mean normal load balances the input torque."""
    for name, sysm in systems.items():
        for law in ("none", None):
            op = default_op(sysm, friction_law=law)
            m = sysm.model(op)
            # 1024 samples a mesh cycle over 10 whole cycles: sample means are cycle means
            b = simulate(sysm, op, duration=10 * m.mesh_period, sample_rate=1024 / m.mesh_period)
            sel = slice(0, 10 * 1024)
            for ax in ("x", "y"):
                fp, fg = b[f"pinion_bearing_f{ax}"][sel].mean(), b[f"gear_bearing_f{ax}"][sel].mean()
                scale = np.std(b[f"pinion_bearing_f{ax}"]) + 1e-9 * abs(fp)
                assert abs(fp + fg) < 1e-3 * scale + 1e-9, (name, ax)
            torque = b["mesh_normal_force"][sel].mean() * sysm.geometry.r_bp
            tol = 2e-3 if law == "none" else 0.05  # friction carries part of the torque
            assert torque == pytest.approx(op.torque, rel=tol), (name, law)


def test_very_low_speed_follows_the_ste():
    """Fig. 8: at t_c = 1 s (Example I, 2000 lb in, mu = 0) delta(t) is the STE; friction widens it."""
    sysm = GearSystem.from_config(load_example("example_i"))
    g = sysm.geometry
    speed = g.base_pitch / (1.0 * g.r_bp)  # t_c = 1 s (2.4 rpm)
    res = {}
    for mu in (0.0, 0.1):
        op = OperatingCondition(
            speed=speed, torque=2000 * LBF_IN, friction_law="constant", mu=mu, kind="sdof"
        )
        b = simulate(sysm, op, duration=1.0, sample_rate=4000.0)
        ste = sysm.model(op).table.static_te(b["mesh_phase"] * g.base_pitch)
        res[mu] = (b["dte"], ste, b["mesh_phase"])
    dte, ste, _ = res[0.0]
    assert np.max(np.abs(dte - ste)) < 0.01 * np.ptp(ste)
    dte_f, _, _ = res[0.1]
    assert np.ptp(dte_f) > 1.05 * np.ptp(dte)  # friction raises the peak-to-peak value


def test_friction_raises_second_mesh_harmonic(systems):
    """Section 5.1/5.2, Fig. 5: sliding friction enhances the second mesh harmonic of delta (Example I)."""
    sysm = systems["example_i"]
    h = {}
    for mu in (0.0, 0.2):
        op = default_op(sysm, friction_law="constant", mu=mu)
        b = simulate(sysm, op, duration=0.05)
        h[mu] = mesh_harmonics(b["dte"], b.sample_rate, 1 / sysm.model(op).mesh_period)
    assert h[0.2][1] > 1.05 * h[0.0][1]


def test_sdof_and_mdof_agree_with_rigid_bearings():
    """Section 4: the SDOF model is the 6-DOF model with bearings much stiffer than the mesh."""
    sysm = _stiff_bearings("example_ii_b")
    for law in ("none", None):
        out = {}
        for kind in ("mdof", "sdof"):
            b = simulate(sysm, default_op(sysm, friction_law=law, kind=kind), duration=0.01)
            out[kind] = b["dte"]
        err = np.sqrt(np.mean((out["mdof"] - out["sdof"]) ** 2)) / np.std(out["sdof"])
        assert err < 1e-3, (law, err)


def test_eq21_matches_averaged_6dof_modes(systems):
    """Section 5.3: Eq. 21's three LOA modes are those of the averaged 6-DOF model (mu = 0)."""
    for sysm in systems.values():
        m = sysm.model(default_op(sysm, friction_law="none"))
        b = sysm.bodies
        f21 = eq21_frequencies(k_m=m.table.mean_stiffness, m_e=sysm.J_e, m_p=b.m_p, m_g=b.m_g,
                               K_px=b.K_px, K_gx=b.K_gx)  # fmt: skip
        f6 = m.natural_frequencies()
        oloa = np.array([math.sqrt(b.K_py / b.m_p), math.sqrt(b.K_gy / b.m_g)]) / (2 * math.pi)
        assert np.allclose(np.sort(np.concatenate([f21, oloa])), f6, rtol=1e-9)


def test_eq21_tends_to_sdof_with_rigid_bearings():
    sysm = _stiff_bearings("example_i")
    m = sysm.model(default_op(sysm, friction_law="none"))
    b = sysm.bodies
    f21 = eq21_frequencies(
        k_m=m.table.mean_stiffness, m_e=sysm.J_e, m_p=b.m_p, m_g=b.m_g, K_px=b.K_px, K_gx=b.K_gx
    )
    f_sdof = math.sqrt(m.table.mean_stiffness / sysm.J_e) / (2 * math.pi)
    assert f21[0] == pytest.approx(f_sdof, rel=1e-3)
    assert m.__class__(sysm, default_op(sysm, kind="sdof", friction_law="none")).natural_frequencies()[0] == (
        pytest.approx(f_sdof, rel=1e-9)
    )


def test_newton_third_law_in_the_mesh(systems):
    """Mesh and friction forces on the two bodies are equal and opposite: x_p + x_g and y_p + y_g
    stay zero for identical supports (Example II is symmetric)."""
    sysm = systems["example_ii_b"]
    b = simulate(sysm, default_op(sysm), duration=0.01, initial="rest")
    assert np.max(np.abs(b["pinion_x"] + b["gear_x"])) < 1e-10 * np.max(np.abs(b["pinion_x"]))
    assert np.max(np.abs(b["pinion_y"] + b["gear_y"])) < 1e-10 * np.max(np.abs(b["pinion_y"]))


def test_friction_sign_convention(systems):
    """Approach (A..P): friction helps the pinion, so the normal load there rises (Section 5.2)."""
    sysm = systems["example_i"]
    g = sysm.geometry
    speed = g.base_pitch / (1.0 * g.r_bp)
    loads = {}
    for mu in (0.0, 0.1):
        op = OperatingCondition(
            speed=speed, torque=2000 * LBF_IN, friction_law="constant", mu=mu, kind="sdof"
        )
        b = simulate(sysm, op, duration=1.0, sample_rate=2000.0)
        loads[mu] = (b["mesh_normal_force"], b["mesh_phase"])
    n0, phase = loads[0.0]
    n1, _ = loads[0.1]
    # single-pair zone in approach: between B (t_b) and P (t_p) the only pair is before the pitch point
    t = g.timing(speed)
    approach = (phase > t["t_b"] / t["t_c"] + 0.02) & (phase < t["t_p"] / t["t_c"] - 0.02)
    recess = (phase > t["t_p"] / t["t_c"] + 0.02) & (phase < 0.98)
    assert np.all(n1[approach] > n0[approach])
    assert np.all(n1[recess] < n0[recess])
