"""Rolling-element bearings (issue 17): kinematics, presets, load zone, defects with slip and what the
accelerometers show of them, the truth they leave, and bad input."""

import math

import numpy as np
import pytest
from pydantic import ValidationError

from geardyn_ros import cm
from geardyn_ros.core import ConfigError, GearSystem, OperatingCondition, Stepper, parse_config
from geardyn_ros.core.bearing_stage import BearingStage
from geardyn_ros.core.bearings import (
    BearingKinematics,
    LoadZone,
    _Passages,
    characteristic_orders,
    defect_profile,
)
from geardyn_ros.core.block import concatenate
from geardyn_ros.core.config import BearingFault, BearingSpec, parse_bearing_faults
from geardyn_ros.core.loading import load_example
from geardyn_ros.engine.engine import Engine
from geardyn_ros.engine.settings import RunSettings

FS = 51200.0


@pytest.fixture(scope="module")
def config():
    data = load_example("example_ii_b").model_dump(mode="json")
    data["sensors"] = {"pinion_bearing_accelerometer": {"noise_rms_m_per_s2": 2.0}}
    return parse_config(data)


@pytest.fixture(scope="module")
def system(config):
    return GearSystem.from_config(config)


def run(system, faults, seconds=1.0, seed=0, tooth_faults=None):
    """The blocks of a run of Example II-B at its default operating point with the bearing faults."""
    eng = Engine(system, RunSettings(seed=seed))
    if tooth_faults is not None:
        from geardyn_ros.engine.sources import Constant

        op = OperatingCondition.from_config(system.config, tooth_faults=tooth_faults)
        eng = Engine(system, RunSettings(seed=seed), Constant(op))
    eng.set_bearing_faults(tuple(BearingFault.model_validate(f) for f in faults))
    return concatenate([eng.step().block for _ in range(round(seconds / 0.01))])


def shaft_hz(system):
    return system.config.operating_point.pinion_speed_rad_per_s / (2 * math.pi)


def envelope(block, channel="pinion_bearing_acceleration"):
    x = block[channel]
    lo, hi, _ = cm.kurtogram_band(x, FS, min_frequency=2000.0)
    return cm.envelope_spectrum(x, FS, (lo, hi))


def peak(f, amp, freq, half=1.5):
    return float(amp[np.abs(f - freq) <= half].max())


def floor(f, amp):
    return float(np.median(amp[(f > 20) & (f < 2500)]))


# ---- kinematics and presets ---------------------------------------------------------------------------


def test_skf_6205_multiples_of_shaft_speed():
    o = characteristic_orders(BearingSpec.model_validate({"preset": "skf_6205"}))
    assert o["bpfo"] == pytest.approx(3.585, abs=5e-4)
    assert o["bpfi"] == pytest.approx(5.415, abs=5e-4)
    assert o["ftf"] == pytest.approx(0.398, abs=5e-4)
    assert o["bsf"] == pytest.approx(2.357, abs=5e-4)


def test_kinematic_formulas_with_a_contact_angle():
    b = BearingSpec(elements=12, element_diameter_m=0.01, pitch_diameter_m=0.05, contact_angle_rad=0.26)
    r = 0.01 * math.cos(0.26) / 0.05
    f = BearingKinematics(b).frequencies(2 * math.pi * 30.0)  # 30 Hz shaft
    assert f["ftf"] == pytest.approx(15.0 * (1 - r))
    assert f["bpfo"] == pytest.approx(12 * 15.0 * (1 - r))
    assert f["bpfi"] == pytest.approx(12 * 15.0 * (1 + r))
    assert f["bsf"] == pytest.approx(30.0 * 0.05 / 0.02 * (1 - r * r))
    assert f["bpfo"] + f["bpfi"] == pytest.approx(12 * 30.0)  # the elements pass both races


def test_phm_2009_gearbox_preset():
    """The PHM Society 2009 challenge gearbox's bearings (MB ER-10K: 8 x 0.3125 in on a 1.319 in pitch)."""
    b = BearingSpec.model_validate({"preset": "mb_er_10k"})
    assert (b.elements, b.element_diameter_m, b.pitch_diameter_m) == (8, 0.3125 * 0.0254, 1.319 * 0.0254)
    o = characteristic_orders(b)
    assert (round(o["bpfo"], 3), round(o["bpfi"], 3), round(o["ftf"], 3), round(o["bsf"], 3)) == (
        3.052, 4.948, 0.382, 1.992)  # fmt: skip


def test_load_zone_matches_the_configured_stiffness_and_load():
    b = BearingSpec.model_validate({"preset": "skf_6205", "radial_clearance_m": 0.0})
    zone = LoadZone(b, stiffness=2.0e8, reference_load=1500.0)
    d = zone.delta_r(1500.0)
    k = (zone._force(d * 1.001, zone.K_n) - zone._force(d * 0.999, zone.K_n)) / (0.002 * d)
    assert k == pytest.approx(2.0e8, rel=1e-4)  # the configured stiffness at the reference load
    assert zone.half_angle(1500.0) == pytest.approx(math.pi / 2)  # no clearance: half the bearing loaded
    phi = 2 * math.pi * np.arange(9) / 9  # Stribeck: the elements' loads carry the radial load
    assert np.sum(zone.element_load(phi, 1500.0) * np.cos(phi)) == pytest.approx(1500.0, rel=0.02)
    tight = LoadZone(
        BearingSpec.model_validate({"preset": "skf_6205", "radial_clearance_m": 2e-5}), 2.0e8, 1500.0
    )
    assert tight.half_angle(1500.0) < 0.5 * math.pi  # clearance narrows it
    assert tight.half_angle(3000.0) > tight.half_angle(1500.0)  # load widens it


def test_defect_profile_entry_bottom_and_abrupt_exit():
    u = np.linspace(0.0, 0.999, 1000)
    h = defect_profile(u, width=1e-3, depth=2e-6, radius=4e-3)
    assert h.max() == pytest.approx(2e-6)  # a shallow defect: the element reaches its bottom
    assert np.all(np.diff(h[u < 0.5]) >= 0)  # down the entry edge
    entry, leave = np.abs(np.diff(h[u < 0.5])).max(), np.abs(np.diff(h[u > 0.9])).max()
    assert leave > 1.5 * entry  # thrown back at the exit edge, steeper than down the entry edge
    deep = defect_profile(u, width=1e-3, depth=1e-3, radius=4e-3)  # too narrow for the element to reach
    assert deep.max() == pytest.approx(4e-3 - math.sqrt(4e-3**2 - 0.5e-3**2), rel=1e-6)
    assert defect_profile(np.array([-0.1, 1.0, 1.5]), 1e-3, 1e-6, 4e-3).tolist() == [0.0, 0.0, 0.0]


def test_slip_makes_the_intervals_random_by_the_stated_amount():
    p = _Passages(seed=7, stream=300, slip=0.015)
    starts = p.start(np.arange(20000))
    gaps = np.diff(starts)
    assert np.mean(gaps) == pytest.approx(1.0, abs=1e-3)
    assert np.std(gaps) == pytest.approx(0.015, rel=0.05)
    again = _Passages(seed=7, stream=300, slip=0.015)
    np.testing.assert_array_equal(np.concatenate([again.start(np.arange(0, 700)), again.start(np.arange(700, 20000))]),
                                  starts)  # fmt: skip
    assert not np.array_equal(_Passages(seed=8, stream=300, slip=0.015).start(np.arange(100)), starts[:100])


# ---- what the accelerometers show ---------------------------------------------------------------------


def test_outer_race_defect_shows_bpfo_and_its_harmonics(system):
    b = run(system, [{"kind": "outer_race", "bearing": "pinion", "width_m": 2e-4, "depth_m": 1e-4}])
    f, amp = envelope(b)
    bpfo = characteristic_orders(system.config.bearings.pinion)["bpfo"] * shaft_hz(system)
    for k in (1, 2, 3):
        assert peak(f, amp, k * bpfo) > 8 * floor(f, amp), k
    healthy = run(system, [])
    fh, amph = envelope(healthy)
    assert peak(f, amp, bpfo) > 5 * peak(fh, amph, bpfo)


def test_inner_race_defect_shows_bpfi_with_shaft_sidebands(system):
    b = run(system, [{"kind": "inner_race", "bearing": "pinion", "width_m": 2e-4, "depth_m": 1e-4}])
    f, amp = envelope(b)
    fs_ = shaft_hz(system)
    bpfi = characteristic_orders(system.config.bearings.pinion)["bpfi"] * fs_
    base = floor(f, amp)
    assert peak(f, amp, bpfi) > 5 * base
    assert peak(f, amp, bpfi - fs_) > 5 * base  # the load zone modulates it at the shaft rate
    assert peak(f, amp, bpfi + fs_) > 5 * base
    assert peak(f, amp, fs_) > 5 * base


def test_element_defect_shows_twice_bsf_with_cage_sidebands(system):
    b = run(system, [{"kind": "rolling_element", "bearing": "pinion", "width_m": 2e-4, "depth_m": 1e-4}])
    f, amp = envelope(b)
    o = characteristic_orders(system.config.bearings.pinion)
    fs_ = shaft_hz(system)
    bsf2, ftf = 2 * o["bsf"] * fs_, o["ftf"] * fs_
    base = floor(f, amp)
    assert peak(f, amp, bsf2) > 5 * base
    assert peak(f, amp, bsf2 - ftf) > 4 * base  # it travels through the load zone with the cage
    assert peak(f, amp, bsf2 + ftf) > 4 * base
    assert peak(f, amp, ftf) > 5 * base


def test_defect_frequencies_follow_a_run_up(system):
    """On a run-up the defect follows the integrated shaft angle: the order-tracked envelope shows BPFO
    at 3.585 shaft orders while the speed rises by 60 %."""
    from geardyn_ros.engine.profile import Profile, ProfileSource

    op = OperatingCondition.from_config(system.config)
    profile = Profile.ramp(0.625 * op.speed, op.speed, 1.0, op.torque)
    eng = Engine(system, RunSettings(), ProfileSource(profile, op, block_seconds=0.01))
    eng.set_bearing_faults((BearingFault(kind="outer_race", bearing="pinion", width_m=2e-4),))
    runs = [eng.step() for _ in range(100)]
    b = concatenate([r.block for r in runs])
    edges = np.concatenate([r.tach_edges["pinion"] for r in runs])
    env = cm.envelope(b["pinion_bearing_acceleration"], FS, (15000.0, 24000.0))
    points = 64
    orders, amp = cm.order_spectrum(cm.order_track(b.times, env, edges, points), points)
    bpfo = characteristic_orders(system.config.bearings.pinion)["bpfo"]
    near = np.abs(orders - bpfo) < 0.05
    assert amp[near].max() > 10 * np.median(amp[(orders > 0.5) & (orders < 20)])
    assert orders[np.argmax(np.where((orders > 2) & (orders < 5), amp, 0))] == pytest.approx(bpfo, abs=0.03)


def test_envelope_peak_grows_with_the_defect(system):
    bpfo = characteristic_orders(system.config.bearings.pinion)["bpfo"] * shaft_hz(system)
    peaks = []
    for w in (0.05e-3, 0.1e-3, 0.3e-3):
        f, amp = envelope(
            run(system, [{"kind": "outer_race", "bearing": "pinion", "width_m": w}], seconds=0.6)
        )
        peaks.append(peak(f, amp, bpfo, half=2.5))
    assert peaks[0] < peaks[1] < peaks[2], peaks


def test_defect_moves_the_shaft_and_the_bearing_force(system):
    """A displacement excitation in the bearing: the shaft's motion (and so its probes) and the bearing
    force see it, the gear's side much less."""
    healthy = run(system, [], seconds=0.2)
    faulty = run(system, [{"kind": "outer_race", "bearing": "pinion", "width_m": 2e-4}], seconds=0.2)
    for name in ("pinion_x", "pinion_bearing_fx", "pinion_x_probe", "dte"):
        assert np.std(faulty[name] - healthy[name]) > 1e-3 * np.std(healthy[name]), name
    assert np.std(faulty["gear_y"] - healthy["gear_y"]) < 0.1 * np.std(
        faulty["pinion_x"] - healthy["pinion_x"]
    )


@pytest.mark.slow
def test_gear_and_bearing_fault_together_are_separated(system):
    """A cracked pinion tooth and an outer-race defect: the TSA of the housing accelerometer (the crack,
    synchronous with the pinion) and the envelope of the pinion bearing's (the bearing, not
    synchronous) find each."""
    crack = [{"kind": "root_crack", "gear": "pinion", "tooth": 3, "crack_depth_m": 2e-3}]
    outer = [{"kind": "outer_race", "bearing": "pinion", "width_m": 2e-4}]
    from geardyn_ros.core.config import ToothFault

    tooth = tuple(ToothFault.model_validate(f) for f in crack)
    both = run(system, outer, seconds=2.0, tooth_faults=tooth)
    bearing_only = run(system, outer, seconds=2.0)
    z = system.geometry.z_p
    fs_ = shaft_hz(system)

    def tsa_fm4(b):
        t = b.times
        edges = np.arange(math.ceil(t[-1] * fs_)) / fs_ + 1e-9
        return cm.fm4(cm.difference(cm.tsa(t, b["housing_acceleration"], edges), z))

    assert tsa_fm4(both) > 2 * tsa_fm4(bearing_only)  # the crack stands out of the TSA
    assert tsa_fm4(bearing_only) < 4.5  # the bearing's impulses average out of it
    f, amp = envelope(both)
    bpfo = characteristic_orders(system.config.bearings.pinion)["bpfo"] * fs_
    assert peak(f, amp, bpfo) > 5 * floor(f, amp)  # the bearing still shows in the envelope


def test_same_seed_same_data_and_slip_smears_the_harmonics(system):
    fault = [{"kind": "outer_race", "bearing": "pinion", "width_m": 2e-4}]
    one, same, other = (run(system, fault, seconds=0.3, seed=s) for s in (1, 1, 2))
    np.testing.assert_array_equal(one["pinion_bearing_acceleration"], same["pinion_bearing_acceleration"])
    assert not np.allclose(one["pinion_bearing_fx"], other["pinion_bearing_fx"])  # other impact times
    # without slip the impacts are periodic: the envelope's high harmonics stay sharp
    data = system.config.model_dump(mode="json")
    data["bearings"]["pinion"]["slip"] = 0.0
    periodic = GearSystem.from_config(parse_config(data))
    bpfo = characteristic_orders(system.config.bearings.pinion)["bpfo"] * shaft_hz(system)

    def harmonic_ratio(sysm):
        f, amp = envelope(run(sysm, fault, seconds=1.0))
        return peak(f, amp, 8 * bpfo, half=1.0) / peak(f, amp, bpfo, half=1.0)

    assert harmonic_ratio(system) < 0.7 * harmonic_ratio(periodic)


def test_growth_and_truth_records(system):
    eng = Engine(system, RunSettings())
    eng.set_bearing_faults((BearingFault(kind="inner_race", bearing="gear", width_m=1e-4, depth_m=5e-5,
                                         growth_m_per_revolution=1e-6, max_width_m=1.5e-4),))  # fmt: skip
    sizes = []
    for _ in range(100):
        rec = eng.step().block.record
        (bear,) = [f for f in rec.faults if f.get("component") == "bearing"]
        sizes.append(bear["size"])
    assert bear["kind"] == "inner_race_defect"
    assert bear["gear"] == "gear"
    assert bear["tooth"] == -1
    assert bear["characteristic"] == "bpfi"
    assert bear["depth_m"] == 5e-5
    revs = 99 * 0.01 * shaft_hz(system) * system.geometry.z_p / system.geometry.z_g
    assert sizes[0] == pytest.approx(1e-4)
    assert sizes[40] == pytest.approx(1e-4 + 1e-6 * revs * 40 / 99, rel=0.02)  # per shaft revolution
    assert sizes[-1] == pytest.approx(1.5e-4)  # up to max_width_m
    assert np.all(np.diff(sizes) >= 0)
    eng.set_bearing_faults(())
    assert not [f for f in eng.step().block.record.faults if f.get("component") == "bearing"]


@pytest.mark.slow
def test_defect_response_matches_an_independent_integration(system):
    """The pair's response to a force at the pinion bearing against DOP853 on the whole LTV model with
    the same force: the averaged model plus the mesh's variation (defect_response.PASSES)."""
    from geardyn_ros.core.defect_response import DefectResponse
    from geardyn_ros.core.reference import reference_solution

    op = OperatingCondition.from_config(system.config, contact="linear")
    st = Stepper(system, op, sample_rate=FS)
    m = st.discretisation.model
    z0 = st.discretisation.steady_state()[:-1]
    healthy = st.advance(256)
    t = healthy.times

    def pulse(tt):
        return 800.0 * np.exp(-(((tt - 2.5e-3) / 0.8e-3) ** 2)) * np.sin(2 * np.pi * 900.0 * tt)

    forces = np.zeros((4, t.size))
    forces[0] = pulse(t)
    faulty = DefectResponse(FS).apply(healthy, forces)

    def force(tt):
        g = np.zeros(5)
        g[1] = pulse(tt)
        return g

    ref = reference_solution(m, z0, t, rtol=1e-9, force=force) - reference_solution(m, z0, t, rtol=1e-9)

    def err(a, r):
        return np.sqrt(np.mean((a - r) ** 2)) / np.sqrt(np.mean(r**2))

    assert err(faulty["pinion_x"] - healthy["pinion_x"], ref[:, 1]) < 3e-3
    assert err(faulty["gear_x"] - healthy["gear_x"], ref[:, 2]) < 0.05
    assert err(faulty["dte"] - healthy["dte"], ref[:, :5] @ m.g) < 0.04
    f_ref = -m.K_bear[1] * ref[:, 1] - m.C_bear[1] * ref[:, 6] + forces[0]
    d_f = faulty["pinion_bearing_fx"] - healthy["pinion_bearing_fx"]
    assert np.sqrt(np.mean((d_f - f_ref) ** 2)) < 3e-3 * np.sqrt(np.mean(forces[0] ** 2))


# ---- bad input ----------------------------------------------------------------------------------------


def test_element_larger_than_the_pitch_diameter_is_refused():
    with pytest.raises(
        ValidationError, match=r"element_diameter_m = 0.05 must be smaller than pitch_diameter_m"
    ):
        BearingSpec.model_validate({"preset": "skf_6205", "element_diameter_m": 0.05})
    with pytest.raises(ValidationError, match="do not fit on the pitch circle"):
        BearingSpec.model_validate({"preset": "skf_6205", "elements": 20})
    with pytest.raises(ValidationError, match="not a known bearing; known: skf_6205, mb_er_10k"):
        BearingSpec.model_validate({"preset": "skf_6206"})


def test_defect_wider_than_the_race_and_unknown_bearing_are_refused(config):
    with pytest.raises(ConfigError, match=r"bearing_faults.0.width_m = 0.02 is wider than the pinion bearing "
                                          r"allows: below 0.016\d* m \(the outer race arc"):  # fmt: skip
        parse_bearing_faults("[{kind: outer_race, bearing: pinion, width_m: 0.02}]", config)
    with pytest.raises(ConfigError, match=r"bearing_faults.0\):\n  bearing = 'idler': Input should be 'pinion' or 'gear'"):
        parse_bearing_faults("[{kind: outer_race, bearing: idler, width_m: 0.001}]", config)
    with pytest.raises(ConfigError, match=r"kind = 'cage': Input should be 'outer_race', 'inner_race' or"):
        parse_bearing_faults("[{kind: cage, bearing: pinion, width_m: 0.001}]", config)
    bare = load_example("example_ii_a")  # no rolling-element bearings configured
    with pytest.raises(ConfigError, match=r"no rolling-element bearing is configured there \(bearings.gear\); "
                                          r"configured: none"):  # fmt: skip
        parse_bearing_faults("[{kind: inner_race, bearing: gear, width_m: 0.001}]", bare)
    data = config.model_dump(mode="json")
    data["bearings"]["faults"] = [{"kind": "rolling_element", "bearing": "gear", "width_m": 0.01}]
    with pytest.raises(ConfigError, match=r"bearings.faults.0.width_m = 0.01 .*quarter circumference"):
        parse_config(data)


def test_bearing_stage_without_bearings_leaves_the_block_alone():
    sysm = GearSystem.from_config(load_example("example_ii_a"))
    st = Stepper(sysm, OperatingCondition.from_config(sysm.config))
    b = st.advance(512)
    assert BearingStage(sysm, st.sample_rate).process(b) is b


def test_bag_carries_the_defect_and_reproduces_the_run(tmp_path):
    """`simulate --bearing-faults --out` records the defect in the truth topic and the bag's metadata;
    `--from-bag` re-runs it message for message."""
    from bagtools import decoded

    from geardyn_ros.bag import Bag
    from geardyn_ros.cli import main

    first, again = tmp_path / "spall.mcap", tmp_path / "again.mcap"
    fault = "[{kind: inner_race, bearing: gear, width_m: 0.0003, depth_m: 0.0001}]"
    assert main(["simulate", "--duration", "0.1", "--bearing-faults", fault, "--out", str(first), "--json"]) == 0
    assert main(["simulate", "--from-bag", str(first), "--out", str(again), "--json"]) == 0
    run = Bag(first).info().geardyn()
    (rec,) = run["faults"]
    assert (rec["kind"], rec["gear"], rec["size"], rec["depth_m"], rec["characteristic"]) == (
        "inner_race_defect", "gear", 3e-4, 1e-4, "bpfi")  # fmt: skip
    one, two = decoded(first), decoded(again)
    truth = one["/gearbox/truth"][0].faults
    assert [(f.kind, f.gear, f.tooth, f.size) for f in truth] == [("inner_race_defect", "gear", -1, 3e-4)]
    topic = "/gearbox/sensors/accelerometer/gear_bearing"
    assert one[topic] == two[topic]
    assert main(["simulate", "--duration", "0.1", "--bearing-faults", "[{kind: outer_race, bearing: gear, "
                 "width_m: 0.5}]"]) == 2  # fmt: skip


def test_a_defect_growing_from_nothing(system):
    """width_m 0 with a growth rate: no force at first, then the defect appears and widens."""
    eng = Engine(system, RunSettings())
    eng.set_bearing_faults((BearingFault(kind="outer_race", bearing="pinion", width_m=0.0,
                                         growth_m_per_revolution=5e-6, max_width_m=2e-4),))  # fmt: skip
    healthy = Engine(system, RunSettings())
    first = [eng.step().block for _ in range(30)]
    base = [healthy.step().block for _ in range(30)]
    assert np.array_equal(first[0]["pinion_bearing_fx"], base[0]["pinion_bearing_fx"])  # no width yet
    late = first[-1]["pinion_bearing_fx"] - base[-1]["pinion_bearing_fx"]
    assert np.all(np.isfinite(late))
    assert np.abs(late).max() > 10.0  # 24 revolutions on: 0.12 mm wide


@pytest.mark.parametrize("slip", [0.0, 0.015])
def test_impact_intervals_vary_by_the_stated_slip(slip):
    """The outer-race impacts (the starts of the defect's force) come at BPFO on average, their
    intervals scattered by the configured slip (sample quantisation adds ~0.3 %)."""
    from geardyn_ros.core.bearings import BearingDefects

    bearing = BearingSpec.model_validate({"preset": "skf_6205", "slip": slip})
    fault = BearingFault(kind="outer_race", bearing="pinion", width_m=2e-4)
    defects = BearingDefects({"pinion": bearing}, {"pinion": 2e8}, {"pinion": 1500.0}, (fault,), seed=3)
    speed, n = 500.0, int(4 * FS)  # rad/s, 4 s
    theta = speed * np.arange(n) / FS
    f = np.concatenate([defects.forces({"pinion": theta[k : k + 512]}, 1500.0)[0] for k in range(0, n, 512)])
    on = np.abs(f) > 0
    starts = np.flatnonzero(on[1:] & ~on[:-1]) / FS
    gaps = np.diff(starts)
    bpfo = characteristic_orders(bearing)["bpfo"] * speed / (2 * math.pi)
    assert np.mean(gaps) == pytest.approx(1 / bpfo, rel=2e-3)
    spread = np.std(gaps) / np.mean(gaps)
    if slip:
        assert spread == pytest.approx(math.hypot(slip, 0.003), rel=0.15)
    else:
        assert spread < 0.005
