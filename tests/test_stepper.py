"""The streaming stepper: accuracy against solve_ivp, state carried across blocks and changes."""

import dataclasses
import itertools
import subprocess
import sys

import numpy as np
import pytest
from conftest import default_op

from geardyn_ros.core import (
    DiscreteCycle,
    DivergenceError,
    GearSystem,
    OperatingCondition,
    Stepper,
    concatenate,
    load_example,
    parse_config,
)
from geardyn_ros.core.reference import reference_solution
from geardyn_ros.core.units import LBF_IN


def _rel_rms(a, ref):
    return np.sqrt(np.mean((a - ref) ** 2)) / np.std(ref)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "law"),
    [("example_i", None), ("example_ii_a", None), ("example_ii_b", None), ("example_ii_b", "local")],
)
def test_matches_tight_solve_ivp(systems, name, law):
    """Issue 2: delta(t) agrees with a tight-tolerance solve_ivp reference to < 1e-3 relative RMS.

    Started from rest, so the check covers the start transient of every mode, and with
    mu(roll angle) used directly (``local``) as well as the configured friction.
    """
    sysm = systems[name]
    if law == "local":  # mu(roll angle) directly in the dynamics
        data = sysm.config.model_dump()
        data["friction"].update(law="benedict_kelley", evaluation="local")
        sysm = GearSystem.from_config(parse_config(data))
    op = default_op(sysm)
    st = Stepper(sysm, op, initial="rest")
    m = st.discretisation.model
    n = int(2 * m.mesh_period * st.sample_rate)
    b = st.advance(n)
    ref = reference_solution(m, np.zeros(m.n_state), b.times, rtol=1e-9)
    dte_ref = ref[:, : m.n_dof] @ m.g
    err = _rel_rms(b["dte"], dte_ref)
    assert err < 1e-3, err
    assert err < 1e-4  # what the exact discretisation actually achieves: about 1e-7
    if m.n_dof > 1:
        assert _rel_rms(b["pinion_y"], ref[:, 3]) < 1e-3


def test_sdof_matches_solve_ivp(systems):
    sysm = systems["example_ii_a"]
    st = Stepper(sysm, default_op(sysm, kind="sdof"), initial="static")
    m = st.discretisation.model
    b = st.advance(100)
    z0 = np.zeros(2)
    z0[0] = np.linalg.solve(m.stiffness_damping(np.array(1e-9 * sysm.geometry.base_pitch))[0], m.forcing)[0]
    ref = reference_solution(m, z0, b.times, rtol=1e-9)
    assert _rel_rms(b["dte"], ref[:, 0]) < 1e-5


def test_block_size_does_not_change_the_result(systems):
    sysm = systems["example_ii_b"]
    one = Stepper(sysm, default_op(sysm), initial="rest").advance(1024)
    st = Stepper(sysm, default_op(sysm), initial="rest")
    parts = concatenate([st.advance(n) for n in (1, 511, 300, 212)])
    for ch in ("dte", "pinion_y", "gear_bearing_fx", "pair1_normal_load", "pinion_rotation_angle"):
        assert np.allclose(parts[ch], one[ch], rtol=1e-10, atol=1e-12 * np.abs(one[ch]).max()), ch
    assert np.allclose(parts.times, one.times, rtol=0, atol=1e-15)


def test_blocks_are_contiguous(systems):
    sysm = systems["example_ii_b"]
    st = Stepper(sysm, default_op(sysm))
    blocks = [st.advance(512) for _ in range(5)]
    for a, b in itertools.pairwise(blocks):
        assert b.sequence == a.sequence + 1
        assert b.t0 == pytest.approx(a.t0 + 512 / 51200.0, abs=1e-12)


def test_steady_start_is_periodic(systems):
    sysm = systems["example_i"]
    op = default_op(sysm)
    m = sysm.model(op)
    fs = 256 / m.mesh_period
    b = Stepper(sysm, op, sample_rate=fs).advance(256 * 3)
    assert np.allclose(b["dte"][:256], b["dte"][512:], rtol=1e-9)


def test_torque_step_gives_transient_and_new_steady_state(systems):
    """A torque change at a block boundary: state continuous, transient, then the new steady state."""
    sysm = systems["example_ii_b"]
    op1 = default_op(sysm)
    op2 = dataclasses.replace(op1, torque=700 * LBF_IN)
    st = Stepper(sysm, op1)
    before = st.advance(512)
    st.set_operating_point(op2)
    after = concatenate([st.advance(512) for _ in range(20)])
    step = np.abs(np.diff(before["dte"])).max()
    assert abs(after["dte"][0] - before["dte"][-1]) < 2 * step  # no jump at the switch
    assert after.record.torque == op2.torque
    # The new steady state: compare the last mesh cycles with a stepper started at op2.
    ref = Stepper(sysm, op2, t0=after.t0)
    ref_b = concatenate([ref.advance(512) for _ in range(20)])
    # same mesh phase at the same time? both start at phase 0 only if the switch was at phase 0,
    # so compare harmonic content instead of samples.
    from geardyn_ros.core import mesh_harmonics

    f_m = after.record.mesh_frequency
    tail = slice(-4096, None)
    h_new = mesh_harmonics(after["dte"][tail], 51200.0, f_m)
    h_ref = mesh_harmonics(ref_b["dte"][tail], 51200.0, f_m)
    assert np.allclose(h_new, h_ref, rtol=1e-4)
    assert after["dte"][tail].mean() == pytest.approx(ref_b["dte"][tail].mean(), rel=1e-6)
    # and a real transient: right after the step, the response differs from the new steady state
    # a real transient: 51200 / 2275 = 2048 / 91, so the steady state repeats every 2048 samples
    transient = after["dte"][:2048] - after["dte"][4 * 2048 : 5 * 2048]
    jump = ref_b["dte"][tail].mean() - before["dte"].mean()
    assert np.abs(transient[:50]).max() > 0.1 * jump
    assert np.abs(transient[-200:]).max() < 1e-3 * np.abs(transient[:50]).max()  # and it decays


def test_speed_change_keeps_mesh_phase_continuous(systems):
    sysm = systems["example_ii_b"]
    op1 = default_op(sysm)
    op2 = dataclasses.replace(op1, speed=op1.speed * 1.2)
    st = Stepper(sysm, op1)
    a = st.advance(512)
    st.set_operating_point(op2)
    b = st.advance(512)
    rot = np.concatenate([a["pinion_rotation_angle"], b["pinion_rotation_angle"]])
    d = np.diff(rot) * 51200.0  # shaft speed, rad/s
    assert d[:500].mean() == pytest.approx(op1.speed, rel=1e-3)
    assert d[-500:].mean() == pytest.approx(op2.speed, rel=1e-3)
    assert np.all(d > 0.9 * op1.speed)  # no jump back or forward of the shaft angle
    assert b.record.mesh_frequency == pytest.approx(a.record.mesh_frequency * 1.2)


def test_divergence_is_detected(systems):
    sysm = systems["example_ii_a"]
    st = Stepper(sysm, default_op(sysm))
    st._z_cs = st._z_cs.copy()
    st._z_cs[0] = np.nan
    with pytest.raises(DivergenceError, match="ran away"):
        st.advance(100)
    st2 = Stepper(sysm, default_op(sysm))
    st2._z_cs = st2._z_cs * 1e6  # a runaway state (1e6 x the steady deflection)
    with pytest.raises(DivergenceError):
        st2.advance(100)


@pytest.mark.parametrize(
    ("kw", "fragment"),
    [
        ({"speed": -1.0}, "speed"),
        ({"torque": float("nan")}, "torque"),
        ({"friction_law": "stribeck"}, "friction_law"),
        ({"mu": 0.9}, "mu"),
        ({"oil_temp_c": 400.0}, "oil_temp_c"),
    ],
)
def test_bad_operating_point(kw, fragment):
    args = {"speed": 500.0, "torque": 50.0} | kw
    with pytest.raises(ValueError, match=fragment):
        OperatingCondition(**args)


def test_exact_sampling_agrees_with_hermite(systems):
    sysm = systems["example_ii_b"]
    m = sysm.model(default_op(sysm))
    d = DiscreteCycle.build(m)
    exact = dataclasses.replace(d, C=None)
    s = np.linspace(0, sysm.geometry.base_pitch * 0.999, 97)
    j, th = d.locate(s)
    z0 = np.tile(d.steady_state(), (1, 1))
    cyc = np.zeros(s.size, dtype=np.int64)
    a = d.states(j, th, cyc, z0)
    b = exact.states(j, th, cyc, z0)
    for col in range(a.shape[1]):  # Hermite error ~ (rho h)^4 / 384 of each state's scale
        assert np.allclose(a[:, col], b[:, col], rtol=0, atol=1e-4 * np.abs(b[:, col]).max()), col


def test_reset_modes(systems):
    sysm = systems["example_ii_a"]
    st = Stepper(sysm, default_op(sysm))
    st.advance(100)
    st.reset("rest")
    b = st.advance(1)
    assert b["dte"][0] == 0.0
    st.reset("static")
    assert st.advance(1)["dte"][0] > 0
    with pytest.raises(ValueError, match="initial"):
        st.reset("warm")


def test_warming_the_contact_kernels_leaves_the_run_as_it_is():
    system = GearSystem.from_config(load_example("example_ii_b"))
    op = OperatingCondition.from_config(system.config)
    plain, warmed = Stepper(system, op), Stepper(system, op)
    warmed.warm()
    np.testing.assert_array_equal(plain.advance(512)["dte"], warmed.advance(512)["dte"])


_FIRST_CHANGES = """
import dataclasses, math
from geardyn_ros.core import GearSystem, OperatingCondition, Stepper, _kernels, load_example
system = GearSystem.from_config(load_example("example_ii_a"))
held = OperatingCondition.from_config(system.config, speed=9400 * math.pi / 30, torque=100.0)
warm = Stepper(system, held)  # as the node warms up: a block, a new point's block, then warm()
warm.advance(512)
warm.set_operating_point(dataclasses.replace(held, speed=1.01 * held.speed))
warm.advance(512)
assert warm.contact_events == 0
warm.warm()
def signatures():
    return {n: set(map(str, f.signatures)) for n in dir(_kernels) if hasattr(f := getattr(_kernels, n), "signatures")}
before = signatures()
separating = Stepper(system, dataclasses.replace(held, torque=11.3))
separating.advance(2048)
assert separating.contact_events > 100, separating.contact_events
after = signatures()
print({n: sorted(after[n] - before[n]) for n in after if after[n] != before[n]})
"""


def test_warming_loads_every_kernel_the_first_contact_changes_use():
    """In a fresh process (the kernels' signatures are per process): after ``warm`` a run whose
    pairs separate and strike in every mesh cycle loads no compiled kernel of its own (each load,
    from numba's cache, cost the block of the first change 8-10 ms in real time)."""
    out = subprocess.run([sys.executable, "-c", _FIRST_CHANGES], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip() == "{}"


@pytest.mark.parametrize("case", ["healthy", "root crack", "separating"])
def test_blocks_computed_in_one_pass_are_the_blocks_one_by_one(systems, case):
    """``advance_blocks`` (an unpaced run's way) gives the samples of ``advance`` called block by
    block, to rounding (1e-9 of a channel's range: a sample at a tooth's entry, where the stiffness
    jumps, moves by the rounding of its mesh phase), and each block its own record: the mesh cycle and teeth of its first sample,
    its faults, its separations and impacts (Example II-A at 11.3 N m, 9 400 rpm separates and
    strikes in every mesh cycle)."""
    from geardyn_ros.core.config import ToothFault

    system = systems["example_ii_a" if case == "separating" else "example_ii_b"]
    kw = {"speed": 9400 * np.pi / 30, "torque": 11.3} if case == "separating" else {}
    if case == "root crack":
        kw["tooth_faults"] = (ToothFault(kind="root_crack", gear="pinion", tooth=2, crack_depth_m=0.001),)
    op = OperatingCondition.from_config(system.config, **kw)
    one_by_one = Stepper(system, op)
    together = Stepper(system, op)
    singles = [one_by_one.advance(512) for _ in range(24)]
    passes = [*together.advance_blocks(512, 10), *together.advance_blocks(512, 14)]
    fields = ("mesh_cycle", "pinion_teeth", "gear_teeth", "pairs_in_contact", "faults", "impacts",
              "separation_fraction", "back_contact_fraction", "op")  # fmt: skip
    for a, b in zip(singles, passes, strict=True):
        assert (a.t0, a.sequence, a.n) == (b.t0, b.sequence, b.n)
        assert [getattr(a.record, f) for f in fields] == [getattr(b.record, f) for f in fields]
        for name in ("dte", "mesh_normal_force", "pinion_bearing_fx", "gear_bearing_fy", "pinion_rotation_angle"):
            np.testing.assert_allclose(b[name], a[name], rtol=0, atol=1e-9 * np.abs(a[name]).max())
        assert np.array_equal(a["contact_state"], b["contact_state"])
    if case == "separating":
        assert sum(b.record.impacts for b in passes) > 24 * 20
    with pytest.raises(ValueError, match="count = 0"):
        together.advance_blocks(512, 0)


@pytest.mark.parametrize("case", ["healthy", "root crack", "separating"])
def test_the_states_within_a_pass_are_those_of_the_blocks_one_by_one(systems, case):
    """A paced run computing blocks ahead goes back to the state before any of them:
    ``advance_blocks_with_states`` gives it, for each block of a pass, as ``advance`` block by block
    leaves it (to rounding), and a stepper restored to one continues with the pass's blocks. A pass
    that changes its contact state (II-A separating in every mesh cycle) gives no states."""
    from geardyn_ros.core.config import ToothFault

    system = systems["example_ii_a" if case == "separating" else "example_ii_b"]
    kw = {"speed": 9400 * np.pi / 30, "torque": 11.3} if case == "separating" else {}
    if case == "root crack":
        kw["tooth_faults"] = (ToothFault(kind="root_crack", gear="pinion", tooth=2, crack_depth_m=0.001),)
    op = OperatingCondition.from_config(system.config, **kw)
    one_by_one, together = Stepper(system, op), Stepper(system, op)
    one_by_one.advance(512)
    together.advance(512)
    blocks, states = together.advance_blocks_with_states(512, 7)
    if case == "separating":
        assert states is None
        return
    assert len(states) == 7
    for st in states:
        now = one_by_one.state()
        assert [st[k] for k in ("_k", "_cycles_done", "_cycles", "_sequence", "_op")] == [
            now[k] for k in ("_k", "_cycles_done", "_cycles", "_sequence", "_op")]
        assert st["_t_cs"] == pytest.approx(now["_t_cs"], rel=1e-13, abs=0)
        assert st["_rot0"] == pytest.approx(now["_rot0"], rel=1e-13, abs=0)
        np.testing.assert_allclose(st["_z_cs"], now["_z_cs"], rtol=0, atol=1e-9 * np.abs(now["_z_cs"]).max())
        one_by_one.advance(512)
    together.restore(states[4])
    again = together.advance_blocks(512, 3)
    for a, b in zip(again, blocks[4:], strict=True):
        assert (a.t0, a.sequence, a.record.mesh_cycle, a.record.faults) == (b.t0, b.sequence, b.record.mesh_cycle,
                                                                          b.record.faults)
        for name in ("dte", "mesh_normal_force", "pinion_bearing_fx", "pinion_rotation_angle"):
            np.testing.assert_allclose(a[name], b[name], rtol=0, atol=1e-9 * np.abs(b[name]).max())


@pytest.mark.parametrize("case", ["ii_a", "ii_b_local", "coulomb", "sdof", "eccentric", "cracked", "separated",
                                  "coasting", "coasting_local_eccentric", "coasting_sdof"])
def test_the_compiled_augmented_matrix_is_the_numpy_one_bit_for_bit(systems, case):
    """``LTVModel.augmented`` (compiled) gives what the numpy form gives, to the last bit, in every
    contact state: every discretisation is built from it; so are the pair terms it keeps at its
    intervals' ends (``end_terms``). ``rhs`` (compiled too) to rounding."""
    from geardyn_ros.core.config import ToothFault

    sysm = systems["example_ii_a" if case == "ii_a" else "example_ii_b"]
    if "local" in case:  # mu(roll angle) directly: the tabulated friction
        data = sysm.config.model_dump()
        data["friction"].update(law="benedict_kelley", evaluation="local")
        sysm = GearSystem.from_config(parse_config(data))
    kw = {"coulomb": dict(friction_law="constant", mu=0.05),
          "sdof": dict(kind="sdof"), "eccentric": dict(pinion_eccentricity_m=2e-5, gear_eccentricity_m=1e-5),
          "separated": dict(contact="nonlinear"), "coasting": dict(contact="nonlinear"),
          "coasting_local_eccentric": dict(contact="nonlinear", pinion_eccentricity_m=2e-5, gear_eccentricity_m=1e-5),
          "coasting_sdof": dict(contact="nonlinear", kind="sdof")}.get(case, {})  # fmt: skip
    op = default_op(sysm, **kw)
    slot_faults, regime = (), None
    if case == "cracked":
        slot_faults = ((1, ToothFault(kind="root_crack", gear="pinion", tooth=0, crack_depth_m=1e-3)),)
    n_slots, (_, n_coast) = sysm.stiffness.slot_offsets.size, sysm.coast_slots
    if case == "separated":
        regime = ((True,) + (False,) + (True,) * (n_slots - 2), (False,) * n_coast)
    if case.startswith("coasting"):  # a pair let go on the drive flanks, the coast flanks touching
        regime = ((False,) + (True,) * (n_slots - 1), (True,) * n_coast)
    m = sysm.model(op, slot_faults, regime)
    assert m.coasting == case.startswith("coasting")
    assert m.friction.local == ("local" in case)
    lam = sysm.geometry.base_pitch
    s = np.concatenate([np.random.default_rng(1).uniform(0.0, lam, 500), m.table.s, m.breakpoints, [0.0, lam]])
    compiled, numpy_form = m.augmented(s), m._augmented(s)
    assert np.array_equal(compiled, numpy_form)
    k, mus, kc = m.end_terms(s)  # and the terms a discretisation keeps at its intervals' ends
    t = m.pair_terms(s, all_pairs=True)
    assert np.array_equal(k, t["k"])
    assert np.array_equal(mus, t["mu_s"])
    coast = m.coast_terms(s, all_pairs=True)["k"] if m.contact == "nonlinear" else np.zeros((s.size, 0))
    assert np.array_equal(kc, coast)
    even = 2 * (s.size // 2)  # and in the caller's shape
    assert np.array_equal(m.augmented(s[:even].reshape(2, -1)), numpy_form[:even].reshape(2, -1, *numpy_form.shape[1:]))
    # and the right-hand side the reference integrators call, at random states
    rng = np.random.default_rng(2)
    for x in s[::50]:
        z = rng.standard_normal(m.n_state) * np.concatenate([np.full(2 * m.n_dof, 1e-5), np.ones(m.n_osc)])
        np.testing.assert_allclose(m.rhs(x, z), m._rhs(x, z), rtol=1e-13, atol=0)


def test_an_interim_points_discretisation_is_the_point_in_forces_scaled(systems):
    """An interim point (a new torque's forcing, the stiffness and friction of the load in force)
    takes the discretisation of the point in force with the forcing's column scaled: the exact
    build of its own model to rounding (its transitions, samples and contact margins), so a
    real-time node needs no build, and no copy of the arrays, to take a new torque."""
    from geardyn_ros.core import DiscreteCycle

    sysm = systems["example_ii_b"]
    for op, factor in itertools.product((default_op(sysm), default_op(sysm, speed=100 * np.pi / 30)), (1.3, 0.6)):
        base = DiscreteCycle.build(sysm.model(op))
        assert (base.C is None) == (op.speed < 20)  # at 100 rpm the samples are exact (no Hermite)
        interim = dataclasses.replace(op, torque=factor * op.torque, stiffness_torque=sysm.mesh_torque(op))
        model = sysm.model(interim)
        assert abs(model.W / base.model.W - factor) < 1e-14
        assert model.table.total_load == base.model.table.total_load  # the load in force's contact analysis
        scaled, built = base.scaled(model), DiscreteCycle.build(model)
        assert scaled.P is base.P  # shared: no copies, no build
        close = dict(rtol=0, atol=1e-13 * np.abs(built.monodromy).max())
        np.testing.assert_allclose(scaled.monodromy, built.monodromy, **close)
        lam = sysm.geometry.base_pitch
        for x in (0.0, 0.3 * lam, 0.77 * lam, lam):
            np.testing.assert_allclose(scaled.transition(x), built.transition(x), **close)
        # the samples of a cycle from a state, and the contact margins there
        Z0 = built.steady_state()[None, :]
        j, theta = built.locate(np.linspace(0.0, lam, 97))
        cyc = np.zeros(j.size, dtype=np.int64)
        a, b = scaled.states(j, theta, cyc, Z0), built.states(j, theta, cyc, Z0)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * np.abs(b).max())
        np.testing.assert_allclose(scaled.steady_state(), built.steady_state(), rtol=1e-10)
        s = np.linspace(0.0, lam, 33)
        m_a, m_b = scaled.cycle_margins(Z0[0], s, 0), built.cycle_margins(Z0[0], s, 0)
        np.testing.assert_allclose(m_a, m_b, rtol=0, atol=1e-9 * np.abs(m_b).max())
        # and the forcing's part is what moved: the response's mean follows the new load
        assert np.abs(scaled.steady_state() - base.steady_state()).max() > 0.1 * np.abs(base.steady_state()[:-1]).max()
    with pytest.raises(ValueError, match="stiffness_torque"):
        dataclasses.replace(op, stiffness_torque=-1.0)
