"""Ground truth (issue 7): which physical teeth are in mesh over the hunting-tooth cycle, and
the truth topic recorded beside the signals."""

import math

import numpy as np
import pytest
from bagtools import decoded

from geardyn_ros.cli import main
from geardyn_ros.core import GearSystem, OperatingCondition, Stepper, load_example
from geardyn_ros.core.teeth import hunting_period, slot_teeth


@pytest.fixture(scope="module")
def system():
    """Example I: 25 / 31 teeth, a hunting pair."""
    return GearSystem.from_config(load_example("example_i"))


def test_hunting_tooth_cycle(system):
    g = system.geometry
    assert (g.z_p, g.z_g) == (25, 31)
    assert hunting_period(25, 31) == 775
    offsets = system.stiffness.slot_offsets
    entering = int(np.flatnonzero(np.isclose(offsets, 0.0))[0])
    p, q = slot_teeth(np.arange(775), offsets, g.base_pitch, 25, 31)
    pairs = set(zip(p[:, entering].tolist(), q[:, entering].tolist(), strict=True))
    assert len(pairs) == 775  # every pinion tooth meets every gear tooth exactly once
    p2, q2 = slot_teeth(np.arange(775, 1550), offsets, g.base_pitch, 25, 31)
    assert np.array_equal(p, p2)
    assert np.array_equal(q, q2)
    # the older slot holds the pair that entered one cycle before
    assert np.array_equal(p[1:, entering - 1], p[:-1, entering])


def test_mesh_cycle_count_follows_the_mesh_through_operating_changes(system):
    d = system.config.operating_point
    op = OperatingCondition(d.pinion_speed_rad_per_s, d.pinion_torque_n_m, d.oil_temperature_c)
    st = Stepper(system, op)
    blocks = [st.advance(512) for _ in range(20)]
    st.set_operating_point(OperatingCondition(0.7 * op.speed, 1.3 * op.torque, op.oil_temp_c))
    blocks += [st.advance(512) for _ in range(20)]
    cycle = np.concatenate([b["mesh_cycle"] for b in blocks])
    phase = np.concatenate([b["mesh_phase"] for b in blocks])
    angle = np.concatenate([b["pinion_rotation_angle"] for b in blocks])
    steps = np.diff(cycle)
    assert set(np.unique(steps)) <= {0.0, 1.0}
    assert np.array_equal(steps == 1, np.diff(phase) < -0.5)  # one count per wrap of the mesh phase
    # a pinion tooth comes back once per pinion revolution: at every cycle start the pinion angle
    # is 2 pi / z_p times the cycle count (plus a constant), across the speed change too
    starts = np.flatnonzero(steps == 1) + 1
    lag = (angle[starts] - phase[starts] * 2 * math.pi / 25) - cycle[starts] * 2 * math.pi / 25
    assert np.ptp(lag) < 1e-3


def test_truth_topic_in_the_bag(tmp_path, capsys, system):
    bag = tmp_path / "run.mcap"
    assert main(["simulate", "--example", "example_i", "--duration", "0.1", "--out", str(bag), "--json"]) == 0
    capsys.readouterr()
    msgs = decoded(bag)
    truth, mesh = msgs["/gearbox/truth"], msgs["/gearbox/mesh"]
    assert [t.sequence for t in truth] == list(range(10))
    table = system.stiffness.cycle_table(system.config.operating_point.pinion_torque_n_m)
    states = msgs["/gearbox/state"]
    for t, m, st in zip(truth, mesh, states, strict=True):
        assert t.hunting_period == 775
        assert len(t.faults) == 0  # a healthy gearbox
        assert t.header.stamp == m.header.stamp
        names = list(m.channel_names)
        normal = np.asarray(m.samples).reshape(len(names), m.n_samples)[names.index("mesh_normal_force")]
        assert sum(t.pair_normal_loads) == pytest.approx(normal[0], rel=1e-9)
        assert len(t.pinion_teeth_in_contact) in (1, 2, 3)
        assert all(0 <= k < 25 for k in t.pinion_teeth_in_contact)
        assert all(0 <= k < 31 for k in t.gear_teeth_in_contact)
        ste = float(table.static_te(np.array([st.mesh_phase * system.geometry.base_pitch]))[0])
        assert t.static_transmission_error == pytest.approx(ste, rel=1e-12)
        assert t.mesh_stiffness == pytest.approx(float(table.pair_stiffness(
            np.array([st.mesh_phase * system.geometry.base_pitch])).sum()), rel=0.05)  # fmt: skip
    # the teeth in contact move on by one each mesh cycle: tooth numbers follow the cycle count
    for t in truth:
        newest = t.pinion_teeth_in_contact[-1]
        assert newest in {t.mesh_cycle % 25, (t.mesh_cycle + 1) % 25}
