"""Gear eccentricity (issue 7): a once-per-revolution mesh excitation eps(t) of Eq. 9, carried
by shaft-oscillator states so the mesh-cycle discretisation stays exact."""

import math

import numpy as np
import pytest

from geardyn_ros.core import GearSystem, OperatingCondition, Stepper, load_example, parse_config
from geardyn_ros.core.reference import reference_solution


def eccentric(name="example_ii_b", **errors) -> GearSystem:
    cfg = load_example(name).model_dump(mode="json")
    cfg["gear_errors"] = errors
    return GearSystem.from_config(parse_config(cfg))


def op_of(system, **kw):
    d = system.config.operating_point
    return OperatingCondition(d.pinion_speed_rad_per_s, d.pinion_torque_n_m, d.oil_temperature_c, **kw)


def amplitudes(x, t, freqs) -> dict[float, float]:
    """Amplitudes of x at the frequencies ``freqs``, fitted jointly with the mean (least
    squares: no leakage between the mesh harmonics and their sidebands)."""
    cols = [np.ones_like(t)]
    for f in freqs:
        cols += [np.cos(2 * np.pi * f * t), np.sin(2 * np.pi * f * t)]
    c = np.linalg.lstsq(np.column_stack(cols), x, rcond=None)[0]
    return {f: float(np.hypot(c[1 + 2 * i], c[2 + 2 * i])) for i, f in enumerate(freqs)}


def spectrum_lines(block, f_s):
    f_m = block.record.mesh_frequency
    freqs = [
        f_s,
        2 * f_s,
        *(k * f_m for k in range(1, 6)),
        *(k * f_m + j * f_s for k in (1, 2, 3) for j in (-1, 1)),
    ]
    return amplitudes(block["dte"], block.times, freqs), f_m


def test_once_per_rev_line_and_sidebands():
    """Eccentricity e of the pinion: the DTE carries e at the shaft frequency (far below the
    modes the shafts follow the runout), and sidebands at f_m -+ f_s that the healthy gearbox
    does not have, linear in e. In this linear model they are small (about 1e-5 e): eps(t)
    enters Eq. 9 additively, and only its dynamic part is modulated by k(t)."""
    op = op_of(eccentric())
    f_s = op.speed / (2 * math.pi)
    n = int(51200.0 / f_s * 4)  # four revolutions, steady state
    runs = {e: spectrum_lines(Stepper(eccentric(pinion_eccentricity_m=e, pinion_eccentricity_phase_rad=0.4) if e
                                              else eccentric(), op).advance(n), f_s) for e in (0.0, 10e-6, 20e-6)}  # fmt: skip
    (h, f_m), (e1, _), (e2, _) = runs[0.0], runs[10e-6], runs[20e-6]
    assert e1[f_s] == pytest.approx(10e-6, rel=5e-3)
    assert e2[f_s] == pytest.approx(20e-6, rel=5e-3)
    assert h[f_s] < 1e-3 * 10e-6
    for f in (f_m - f_s, f_m + f_s):
        assert e1[f] > 20 * h[f]  # present with eccentricity, absent without
        assert e2[f] == pytest.approx(2 * e1[f], rel=0.03)  # linear in e


def test_gear_eccentricity_turns_at_the_gear_speed():
    sysm = eccentric("example_i", gear_eccentricity_m=5e-6)
    op = op_of(sysm)
    f_g = op.speed / sysm.geometry.gear_ratio / (2 * math.pi)
    f_p = op.speed / (2 * math.pi)
    b = Stepper(sysm, op).advance(int(51200.0 / f_g * 2))
    a = amplitudes(b["dte"], b.times, [f_g, f_p, *(k * b.record.mesh_frequency for k in range(1, 6))])
    assert a[f_g] == pytest.approx(5e-6, rel=5e-3)
    assert a[f_p] < 1e-3 * 5e-6


def test_stepper_matches_solve_ivp_with_eccentricity():
    """From rest, the 6-DOF model with eccentricity against DOP853 on the same equations."""
    sysm = eccentric(pinion_eccentricity_m=10e-6, pinion_eccentricity_phase_rad=0.4)
    st = Stepper(sysm, op_of(sysm), initial="rest")
    m = st.discretisation.model
    b = st.advance(int(2 * m.mesh_period * st.sample_rate))
    z0 = np.zeros(m.n_state)
    z0[2 * m.n_dof :] = m.oscillator(0.0, 0.0)
    ref = reference_solution(m, z0, b.times, rtol=1e-9)
    dte_ref = ref[:, : m.n_dof] @ m.g
    assert np.sqrt(np.mean((b["dte"] - dte_ref) ** 2)) / np.sqrt(np.mean(dte_ref**2)) < 1e-5


@pytest.mark.slow
def test_sidebands_are_those_of_an_independent_integration():
    """Over one pinion revolution from the steady state, the sideband amplitudes of the fast
    stepper equal those of solve_ivp on the same equations (SDOF, no friction)."""
    sysm = eccentric(pinion_eccentricity_m=10e-6)
    op = op_of(sysm, kind="sdof", friction_law="none")
    st = Stepper(sysm, op)
    m = st.discretisation.model
    f_s = op.speed / (2 * math.pi)
    b = st.advance(round(st.sample_rate / f_s))
    z0 = st.discretisation.steady_state(m.oscillator(0.0, 0.0))[:-1]
    ref = reference_solution(m, z0, b.times, rtol=1e-9)
    dte_ref = ref[:, : m.n_dof] @ m.g
    f_m = b.record.mesh_frequency
    freqs = [f_s, *(k * f_m for k in range(1, 6)), f_m - f_s, f_m + f_s]
    fast, slow = amplitudes(b["dte"], b.times, freqs), amplitudes(dte_ref, b.times, freqs)
    for f in (f_s, f_m - f_s, f_m + f_s):
        assert fast[f] == pytest.approx(slow[f], rel=1e-2), f


def test_truth_lists_the_eccentricity(tmp_path, capsys):
    import yaml
    from bagtools import decoded

    from geardyn_ros.bag import Bag
    from geardyn_ros.cli import main

    cfg = load_example("example_ii_b").model_dump(mode="json")
    cfg["gear_errors"] = {"pinion_eccentricity_m": 10e-6}
    path = tmp_path / "rig.yaml"
    path.write_text(yaml.safe_dump(cfg))
    bag = tmp_path / "run.mcap"
    assert main(["simulate", "--config", str(path), "--duration", "0.02", "--out", str(bag), "--json"]) == 0
    capsys.readouterr()
    truth = decoded(bag)["/gearbox/truth"]
    assert [(f.kind, f.gear, f.tooth, f.size) for f in truth[0].faults] == [
        ("eccentricity", "pinion", -1, 10e-6)
    ]
    assert Bag(bag).info().geardyn()["faults"][0]["size"] == 10e-6


def test_eccentricity_switched_on_while_running():
    """A run-time fault: the state carries over, the shaft phase is the current one, and the
    once-per-rev line builds up to the new eccentricity; the block info (and so `truth`) says so."""
    import dataclasses

    from geardyn_ros.core.block import concatenate

    sysm = eccentric()
    op = op_of(sysm)
    st = Stepper(sysm, op)
    before = st.advance(5120)
    st.set_operating_point(dataclasses.replace(op, pinion_eccentricity_m=10e-6))
    after = concatenate([st.advance(512) for _ in range(60)])
    assert before.record.pinion_eccentricity_m == 0.0
    assert after.record.pinion_eccentricity_m == 10e-6
    step = np.abs(np.diff(before["dte"])).max()
    assert abs(after["dte"][0] - before["dte"][-1]) < 2 * step  # no jump at the switch
    f_s = op.speed / (2 * math.pi)
    n = int(51200.0 / f_s * 4)
    f_m = after.record.mesh_frequency
    a = amplitudes(after["dte"][-n:], after.times[-n:], [f_s, *(k * f_m for k in range(1, 6))])
    assert a[f_s] == pytest.approx(10e-6, rel=0.01)
    with pytest.raises(ValueError, match="pinion_eccentricity_m"):
        dataclasses.replace(op, pinion_eccentricity_m=-1e-6)
