"""Tooth faults (issue 7): root crack, spall, chipped and missing teeth in the physics, tracked
through the hunting-tooth cycle; fault growth; profile error; and what a CM metric sees."""

import dataclasses
import math

import numpy as np
import pytest

from geardyn_ros import cm
from geardyn_ros.core import ConfigError, GearSystem, OperatingCondition, Stepper, load_example, parse_config
from geardyn_ros.core.config import ToothFault, parse_tooth_faults
from geardyn_ros.core.reference import reference_solution

FS = 51200.0


def crack(depth, tooth=3, gear="pinion", **kw):
    return ToothFault(kind="root_crack", gear=gear, tooth=tooth, crack_depth_m=depth, **kw)


def op_with(system, faults=None, **kw):
    d = system.config.operating_point
    return OperatingCondition(d.pinion_speed_rad_per_s, d.pinion_torque_n_m, d.oil_temperature_c,
                              tooth_faults=faults, **kw)  # fmt: skip


def run(system, faults, seconds=0.25, **kw):
    st = Stepper(system, op_with(system, faults, **kw), sample_rate=FS)
    return st, st.advance(round(seconds * FS))


@pytest.fixture(scope="module")
def ii_b(systems):
    return systems["example_ii_b"]


@pytest.fixture(scope="module")
def healthy(ii_b):
    return run(ii_b, (), seconds=0.4)[1]


def in_mesh(system, block, gear, tooth):
    """Per sample: the faulty tooth's pair slot carries load, in that block."""
    tp, tg = system.slot_teeth(block["mesh_cycle"].astype(np.int64))
    teeth = tp if gear == "pinion" else tg
    loads = np.stack([block[f"pair{i}_normal_load"] for i in range(teeth.shape[1])], axis=1)
    return ((teeth == tooth) & (loads > 0)).any(axis=1)


# ---- configuration ----------------------------------------------------------------------------


def test_fault_config_errors_name_the_field():
    cfg = load_example("example_ii_b")
    bad = {
        "[{kind: root_crack, gear: pinion, tooth: 28, crack_depth_m: 0.001}]": "tooth = 28: the pinion has teeth 0 to 27",
        "[{kind: root_crack, gear: pinion, tooth: 1}]": "needs crack_depth_m > 0",
        "[{kind: spall, gear: gear, tooth: 1, length_m: 0.001}]": "needs width_m > 0",
        "[{kind: spall, gear: gear, tooth: 1, length_m: 0.001, width_m: 0.01}]": "exceeds the gear's face width",
        "[{kind: root_crack, gear: pinion, tooth: 1, crack_depth_m: 1.0e-4, growth_m_per_load_cycle: 1.0e-6}]":
            "needs max_size_m",
        "[{kind: crack, gear: pinion, tooth: 1}]": "kind",
        "[{kind: missing, gear: wheel, tooth: 1}]": "gear",
        "[{kind: root_crack, gear: pinion, tooth: 1, crack_depth_m: 1.0}]": "looks like millimetres",
        "{kind: missing": "not valid YAML",
        "3": "give a list of faults",
    }  # fmt: skip
    for text, expected in bad.items():
        with pytest.raises(ConfigError, match=expected.replace("(", r"\(")):
            parse_tooth_faults(text, cfg)
    assert parse_tooth_faults("[]", cfg) == ()
    data = cfg.model_dump(mode="json")
    data["gear_errors"] = {"tooth_faults": [{"kind": "missing", "gear": "gear", "tooth": 40}]}
    with pytest.raises(ConfigError, match=r"gear_errors.tooth_faults.0.tooth = 40"):
        parse_config(data)


def test_crack_through_the_tooth_is_refused(ii_b):
    with pytest.raises(ValueError, match="cut through the tooth"):
        Stepper(ii_b, op_with(ii_b, (crack(12e-3),)))


# ---- stiffness of a faulty pair (potential energy method) ------------------------------------


def test_crack_lowers_the_pair_stiffness_more_with_depth_and_towards_the_tip(ii_b):
    """Chen & Shao (2011), Fig. 9 trend: the cracked pair's stiffness falls monotonically with the
    crack depth, and the more the further the contact is from the root (longer lever arm)."""
    m = ii_b.stiffness
    u = np.linspace(0.0, m.contact_end, 41)  # pinion root (A) to pinion tip (D)
    k0 = m.unloaded_pair_stiffness(u)
    losses = [1 - m.unloaded_pair_stiffness(u, crack(q)) / k0 for q in (0.25e-3, 0.5e-3, 1e-3, 1.5e-3, 2e-3)]
    assert np.all(np.diff(losses, axis=0) > 0)  # deeper: lower everywhere
    assert np.all(np.diff(losses[-1]) > 0)  # and more towards the pinion tip
    assert 0.05 < losses[-1][-1] < 0.6  # a 2 mm crack (its tip 40 % of the way to the centre line)
    # a crack on the gear tooth: the loss grows towards the gear tip, which meets the pinion root (A)
    lg = 1 - m.unloaded_pair_stiffness(u, crack(2e-3, gear="gear")) / k0
    assert np.all(np.diff(lg) < 0)


def test_spall_chip_and_missing_tooth_stiffness(ii_b):
    m, g = ii_b.stiffness, ii_b.geometry
    u = np.linspace(0.0, m.contact_end, 401)
    k0 = m.unloaded_pair_stiffness(u)
    b = g.face_width
    spall = ToothFault(kind="spall", gear="pinion", tooth=0, width_m=b / 2, length_m=1e-3)
    ks = m.unloaded_pair_stiffness(u, spall)
    inside = np.abs(u - g.L_AP) <= 0.5e-3  # centred on the pitch point by default
    assert np.array_equal(ks[~inside], k0[~inside])
    assert np.all(ks[inside] < k0[inside])
    # half the contact width lost: the Hertz compliance doubles, the tooth body's is unchanged
    k_h = m._teeth[2]
    assert np.allclose(1 / ks[inside] - 1 / k0[inside], 1 / k_h)
    whole = ToothFault(kind="spall", gear="pinion", tooth=0, width_m=b, length_m=1e-3, profile_position=0.2)
    kw = m.unloaded_pair_stiffness(u, whole)
    assert np.all(kw[np.abs(u - 0.2 * m.contact_end) <= 0.5e-3] == 0.0)  # the flank does not touch there
    chip = ToothFault(kind="chipped", gear="gear", tooth=0, width_m=0.25 * b, depth_m=1e-3)
    kc = m.unloaded_pair_stiffness(u, chip)
    tip = u <= 1e-3  # the gear's tip meets the pinion root at A
    assert np.allclose(kc[tip], 0.75 * k0[tip])
    assert np.array_equal(kc[~tip], k0[~tip])
    assert np.all(m.unloaded_pair_stiffness(u, ToothFault(kind="missing", gear="gear", tooth=0)) == 0.0)


# ---- in the dynamics, through the hunting-tooth cycle ---------------------------------------------


def test_crack_lowers_mesh_stiffness_only_while_its_tooth_is_in_contact(ii_b, healthy):
    _, b = run(ii_b, (crack(1e-3),), seconds=0.4)
    k, k0 = b["mesh_stiffness"], healthy["mesh_stiffness"]
    differs = np.abs(k - k0) > 1e-9 * k0
    contact = in_mesh(ii_b, b, "pinion", 3)
    assert differs.any()
    assert np.all(contact[differs])  # only while pinion tooth 3 carries load
    assert np.all(k[differs] < k0[differs])  # and lower
    # once per pinion revolution (28 mesh cycles): in every revolution, at cycles 2..4 of it
    cycles = np.unique(b["mesh_cycle"][differs].astype(int))
    assert set(cycles % 28) <= {2, 3, 4}
    assert set(cycles // 28) == set(range(int(b["mesh_cycle"][-1]) // 28 + (b["mesh_cycle"][-1] % 28 > 4)))


def test_gear_tooth_fault_recurs_once_per_gear_revolution(systems):
    """Example I (25/31): a gear tooth fault returns every 31 mesh cycles, meeting a different
    pinion tooth each time (the hunting-tooth cycle is 775 cycles)."""
    s = systems["example_i"]
    _, b0 = run(s, (), seconds=0.25)
    _, b = run(s, (ToothFault(kind="missing", gear="gear", tooth=7),), seconds=0.25)
    differs = np.abs(b["mesh_stiffness"] - b0["mesh_stiffness"]) > 1.0
    assert np.all(in_mesh(s, b0, "gear", 7)[differs])
    starts = np.unique(b["mesh_cycle"][differs].astype(int))
    firsts = starts[np.concatenate([[True], np.diff(starts) > 3])]
    assert len(firsts) >= 3
    assert np.all(np.diff(firsts) == 31)
    tp, tg = s.slot_teeth(firsts)
    pinions = [int(tp[i][tg[i] == 7][0]) for i in range(len(firsts))]
    assert len(set(pinions)) == len(pinions)  # a different pinion tooth each revolution


def test_tsa_shows_the_crack_once_per_revolution_and_na4_rises_with_depth(ii_b):
    """The TSA of delta over pinion revolutions holds the fault at the cracked tooth's angle, and
    NA4 of the residual (baseline: the healthy run) rises monotonically with the crack depth;
    FM4 jumps from the Gaussian-like level to an impulsive one."""
    z = ii_b.config.pinion.teeth
    rng = np.random.default_rng(7)
    pitch = 2 * math.pi / z
    na4, fm4, base_var = [], [], None
    for depth in (0.0, 0.25e-3, 0.5e-3, 1e-3, 1.5e-3, 2e-3):
        _, b = run(ii_b, (crack(depth),) if depth else (), seconds=0.5)
        t = b.times
        rot = b["pinion_rotation_angle"]
        edges = np.interp(
            np.arange(np.ceil(rot[0] / (2 * np.pi)), rot[-1] // (2 * np.pi) + 1) * 2 * np.pi, rot, t
        )
        x = b["dte"] + rng.normal(0.0, 20e-9, t.size)  # 20 nm rms measurement noise
        r = cm.difference(cm.tsa(t, x, edges), z)
        if base_var is None:
            base_var = float(np.var(r))
        na4.append(cm.na4(r, base_var))
        fm4.append(cm.fm4(r))
        if depth >= 0.5e-3:
            clean = cm.difference(cm.tsa(t, b["dte"], edges), z)
            peak = np.argmax(np.abs(clean)) / clean.size * 2 * np.pi
            # tooth 3 is in mesh from its entry (3 pitches after the tach edge) for 1.6 pitches
            assert 3 * pitch <= peak <= 4.7 * pitch
    assert np.all(np.diff(na4) > 0), na4
    assert fm4[0] < 4.0, fm4
    assert min(fm4[2:]) > 10.0, fm4


def test_faulty_run_starts_in_its_periodic_steady_state(ii_b):
    """With a fault the response repeats every pinion revolution (28 cycles), not every mesh
    cycle: the start (the product of the cycles' transitions over one revolution) is periodic."""
    st = Stepper(ii_b, op_with(ii_b, (crack(1.5e-3),)), sample_rate=FS)
    per_rev = 28 * st.discretisation.model.mesh_period * FS
    assert abs(per_rev - round(per_rev)) > 0.0  # not an integer sample count: compare by the stepper's state
    z0 = st._z_cs.copy()
    st.advance(round(per_rev) + 1)
    # after 28 cycles the cycle-start state repeats
    rev = np.eye(z0.size)
    for d in st._cycle_discs(np.arange(28)):
        rev = d.monodromy @ rev
    assert np.allclose(rev @ z0, z0, rtol=0, atol=1e-12 * np.abs(z0).max())


def test_missing_tooth_and_its_neighbours_tip_corners(ii_b, healthy):
    """A missing pinion tooth leaves a gap in the contact that only the neighbours' prolonged and
    premature (tip corner) contact bridges: the STE rises by tens of um there."""
    _st, b = run(ii_b, (ToothFault(kind="missing", gear="pinion", tooth=10),), seconds=0.4)
    assert np.ptp(b["ste"]) > 5 * np.ptp(healthy["ste"])
    assert np.ptp(b["dte"]) > 5 * np.ptp(healthy["dte"])
    assert np.isfinite(b["dte"]).all()


def test_growth_per_load_cycle_in_steps(ii_b):
    f = crack(0.2e-3, growth_m_per_load_cycle=2e-5, max_size_m=0.6e-3, growth_step_m=1e-4)
    st = Stepper(ii_b, op_with(ii_b, (f,)), sample_rate=FS)
    sizes, cycles = [], []
    for _ in range(12):
        b = st.advance(2560)
        sizes.append(b.record.faults[0]["size"])
        cycles.append(int(b["mesh_cycle"][0]))
    load_cycles = [max((c - 3) // 28, 0) for c in cycles]  # revolutions of tooth 3 completed
    expect = [min(0.2e-3 + math.floor(lc * 2e-5 / 1e-4 + 1e-9) * 1e-4, 0.6e-3) for lc in load_cycles]
    assert np.allclose(sizes, expect, rtol=0, atol=1e-15)
    assert sizes[-1] == pytest.approx(0.6e-3)
    assert len(set(sizes)) == 5


def test_faults_set_while_running(ii_b, healthy):
    """A fault set at run time takes effect from the next block; its growth counts from then;
    bad faults are refused at the call."""
    st = Stepper(ii_b, op_with(ii_b), sample_rate=FS)
    first = st.advance(6400)
    assert np.allclose(first["dte"], healthy["dte"][:6400], rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match="tooth = 30"):
        st.set_operating_point(op_with(ii_b, (crack(1e-3, tooth=30),)))
    st.set_operating_point(op_with(ii_b, (crack(1e-3),)))
    b = st.advance(6400)
    assert list(b.record.faults) == [{"kind": "root_crack", "gear": "pinion", "tooth": 3, "size": 1e-3, "size_unit": "m",
                                 "crack_angle_rad": math.pi / 4}]  # fmt: skip
    differs = np.abs(b["mesh_stiffness"] - healthy["mesh_stiffness"][6400:12800]) > 1.0
    assert differs.any()
    assert np.all(in_mesh(ii_b, b, "pinion", 3)[differs])
    st.set_operating_point(op_with(ii_b, ()))  # repaired
    b = st.advance(6400)
    assert b.record.faults == ()
    assert np.abs(b["mesh_stiffness"] - healthy["mesh_stiffness"][12800:19200]).max() < 1.0


def test_profile_slope_error_changes_the_static_te(ii_b):
    """A pressure-angle (profile slope) error is the eps_p of Eq. 9: through the static contact
    analysis it raises the STE at mesh frequency (the load shares unevenly along the profile)."""
    data = ii_b.config.model_dump(mode="json")
    data["gear_errors"] = {"pinion_profile_slope_error_m": 5e-6}
    s = GearSystem.from_config(parse_config(data))
    t0, t1 = ii_b.stiffness.cycle_table(56.49), s.stiffness.cycle_table(56.49)
    assert np.ptp(t1.ste) > 1.2 * np.ptp(t0.ste)
    from geardyn_ros.core.model import gear_faults

    recs = gear_faults(s.config.gear_errors, op_with(s))
    assert recs == [
        {"kind": "profile_slope_error", "gear": "pinion", "tooth": -1, "size": 5e-6, "size_unit": "m"}
    ]


@pytest.mark.slow
def test_faulty_cycles_agree_with_a_reference_integrator(ii_b):
    """The stepper's per-cycle variants against DOP853 on each cycle's own model, across the
    passage of a cracked tooth."""
    st = Stepper(ii_b, op_with(ii_b, (crack(1.5e-3),)), sample_rate=FS)
    b = st.advance(round(8 * st.discretisation.model.mesh_period * FS))
    t_c = st.discretisation.model.mesh_period
    z_start = Stepper(ii_b, op_with(ii_b, (crack(1.5e-3),)), sample_rate=FS)._z_cs[:-1]
    err = 0.0
    for c, disc in enumerate(st._cycle_discs(np.arange(7))):
        sel = b["mesh_cycle"] == c
        t_eval = np.concatenate([b.times[sel], [(c + 1) * t_c]])
        ref = reference_solution(disc.model, z_start, t_eval, t_start=c * t_c)
        err = max(err, np.abs(ref[:-1, 0] + ref[:-1, 1] - ref[:-1, 2] - b["dte"][sel]).max())
        z_start = ref[-1]
    assert err < 1e-4 * np.ptp(b["dte"]), err


def test_bag_records_faults_and_a_run_time_change_re_runs(tmp_path, ii_b):
    """The truth topic carries each block's faults; a fault switched on mid-run is in the bag's
    operating-point history, and `simulate --from-bag` reproduces the run exactly."""
    from bagtools import decoded

    from geardyn_ros.bag import Bag
    from geardyn_ros.cli import main
    from geardyn_ros.engine import Engine, RunSettings, Schedule
    from geardyn_ros.ros.offline import bag_sink

    op0 = op_with(ii_b)
    faulty = op_with(
        ii_b, (crack(0.3e-3, growth_m_per_load_cycle=5e-5, max_size_m=1e-3, growth_step_m=5e-5),)
    )
    assert OperatingCondition.from_dict(faulty.as_dict()) == faulty
    out = tmp_path / "fault.mcap"
    settings = RunSettings()
    source = Schedule(op0, history=[{"block": 0, **op0.as_dict()}, {"block": 5, **faulty.as_dict()}])
    Engine(ii_b, settings, source).run([bag_sink(ii_b, settings, out, initial=op0, extra={"duration": 0.2})],
                                       samples=20 * settings.block_samples)  # fmt: skip
    truth = decoded(out)["/gearbox/truth"]
    assert all(not t.faults for t in truth[:5])
    sizes = [t.faults[0].size for t in truth[5:]]
    assert sizes[0] == pytest.approx(0.3e-3)
    assert np.all(np.diff(sizes) >= 0)
    assert sizes[-1] > 0.5e-3  # grown (the tooth meets ~80 load cycles a second)
    assert {t.faults[0].kind for t in truth[5:]} == {"root_crack"}
    hist = Bag(out).info().geardyn()["operating_points"]
    assert hist[-1]["tooth_faults"][0]["kind"] == "root_crack"
    rerun = tmp_path / "rerun.mcap"
    assert main(["simulate", "--from-bag", str(out), "--out", str(rerun), "--json"]) == 0
    assert decoded(rerun) == decoded(out)


def test_profile_error_of_one_tooth_is_a_separation(ii_b, healthy):
    """A low tooth (material removed from its flank) unloads its pair while in mesh: the others
    carry more, the STE rises in those cycles only, once per revolution."""
    f = ToothFault(kind="profile_error", gear="pinion", tooth=5, deviation_m=5e-6)
    m = ii_b.stiffness
    t0 = m.cycle_table(ii_b.config.operating_point.pinion_torque_n_m)
    t1 = m.cycle_table(ii_b.config.operating_point.pinion_torque_n_m, ((1, f),))
    assert np.array_equal(m.unloaded_pair_stiffness(np.linspace(0, m.contact_end, 9), f),
                          m.unloaded_pair_stiffness(np.linspace(0, m.contact_end, 9)))  # fmt: skip
    assert t1.ste.max() > t0.ste.max()
    assert np.all(t1.load[:, 1] <= t0.load[:, 1] + 1e-9)
    _, b = run(ii_b, (f,), seconds=0.4)
    differs = np.abs(b["ste"] - healthy["ste"]) > 1e-12
    assert differs.any()
    assert np.all(in_mesh(ii_b, healthy, "pinion", 5)[differs])
    assert set(np.unique(b["mesh_cycle"][differs].astype(int)) % 28) <= {4, 5, 6}
    with pytest.raises(ConfigError, match="deviation_m"):
        parse_tooth_faults(
            "[{kind: profile_error, gear: pinion, tooth: 1, deviation_m: -1.0e-6}]",
            load_example("example_ii_b"),
        )


def test_the_keys_of_a_schedule_without_growth_repeat_with_its_period(ii_b):
    """Without growth a schedule's keys come from one period's table (the same key objects for the
    same faulty cycles): equal to those located cycle by cycle, for faults on the pinion, on the
    gear and on both, at any cycle; with growth they are located every time."""
    from geardyn_ros.core.faults import FaultSchedule

    cycles = np.concatenate([np.arange(0, 200), np.arange(10**7, 10**7 + 150), [3, 3 + 28 * 47 * 9]])
    for faults in ((crack(1e-3),), (crack(1e-3, tooth=40, gear="gear"),), (crack(1e-3), crack(5e-4, gear="gear"))):
        schedule = FaultSchedule(faults, ii_b, since=17)
        assert schedule.keys(cycles) == schedule._keys(cycles)
        a, b = schedule.keys(np.array([5])), schedule.keys(np.array([5 + schedule.period]))
        assert a[0] is b[0]
    growing = FaultSchedule((crack(1e-4, growth_m_per_load_cycle=1e-6, max_size_m=2e-3),), ii_b)
    assert growing.keys(cycles) == growing._keys(cycles)
    sized = [k for k in growing.keys(np.array([3, 3 + 28 * 50])) if k]
    assert sized[0] != sized[1]  # (it grew)


def test_a_model_with_other_faulty_teeth_in_mesh_is_the_one_made_with_them(ii_b):
    """``LTVModel.with_slot_faults`` (what a cycle's fault key takes from the model in force) is the
    model ``GearSystem.model`` makes with those teeth in mesh: its equations at any roll distance,
    its interval-end terms, breakpoints and spectral radius, at a constant and at an interim point,
    and back to no fault."""
    from geardyn_ros.core.faults import FaultSchedule

    op = op_with(ii_b, (crack(1e-3),), friction_law="benedict_kelley")
    keys = [k for k in dict.fromkeys(FaultSchedule((crack(1e-3),), ii_b).keys(np.arange(28))) if k]
    assert len(keys) == 3  # (the crack entering, in mid-mesh and leaving the mesh)
    lam = ii_b.geometry.base_pitch
    s = np.concatenate([np.random.default_rng(3).uniform(0.0, lam, 300), [0.0, lam]])
    interim = dataclasses.replace(op, torque=60.0, stiffness_torque=ii_b.mesh_torque(op))
    for point in (op, interim):
        healthy = ii_b.model(point)
        healthy.spectral_radius, healthy.breakpoints  # noqa: B018 - cached before: derived again
        for key in (*keys, ()):
            made, derived = ii_b.model(point, key), healthy.with_slot_faults(key)
            assert derived.slot_faults == key
            assert derived.table is made.table
            assert np.array_equal(derived.augmented(s), made.augmented(s))
            for a, b in zip(derived.end_terms(s), made.end_terms(s), strict=True):
                assert np.array_equal(a, b)
            assert np.array_equal(derived.breakpoints, made.breakpoints)
            assert derived.spectral_radius == made.spectral_radius
        assert not np.array_equal(ii_b.model(point, keys[1]).augmented(s), healthy.augmented(s))
        assert healthy.with_slot_faults(()) is healthy
    # and the rows of the equations that do not depend on the roll distance (a family's points share
    # them): all but the accelerations', with the shaft oscillators of gear errors too
    for m in (ii_b.model(op), ii_b.model(dataclasses.replace(op, pinion_eccentricity_m=2e-5), keys[1])):
        A, N = m.augmented(s), m.n_dof
        fixed = np.broadcast_to(m.fixed_rows(), A.shape)
        assert np.array_equal(np.delete(A, np.s_[N : 2 * N], axis=1), np.delete(fixed, np.s_[N : 2 * N], axis=1))
        assert not fixed[:, N : 2 * N].any()
    assert m.n_osc == 4


def test_a_pinion_and_a_gear_tooth_fault_meeting_in_one_pair(ii_b):
    """Faults on both gears whose teeth mesh together (Example II-B is 28:28: pinion tooth 3 meets gear
    tooth 3 every revolution): that pair's key holds both, its stiffness is below either fault's
    alone, and the run goes on (the key's faults were once sorted as objects, which failed)."""
    p, g = crack(1e-3), crack(1e-3, gear="gear")
    st, block = run(ii_b, (p, g), seconds=0.05)
    both = [k for k in st._keys(st.op) if len(k) == 2 and k[0][0] == k[1][0]]
    assert both
    assert np.all(np.isfinite(block["dte"]))
    slot = both[0][0][0]

    def peak(*faults):
        return ii_b.stiffness.cycle_table(56.5, tuple((slot, f) for f in faults)).k[:, slot].max()

    assert peak(p, g) < min(peak(p), peak(g)) < peak()
