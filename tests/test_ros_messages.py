"""Block -> message conversions of the ROS sink (no node, no DDS traffic)."""

import math

import numpy as np
import pytest

pytest.importorskip("rclpy")

from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from geardyn_ros.core import OperatingCondition, Stepper
from geardyn_ros.core.sensors import tach_signals
from geardyn_ros.ros import messages as conv


@pytest.fixture(scope="module")
def block(systems):
    sysm = systems["example_ii_b"]
    return Stepper(sysm, OperatingCondition(speed=510.5, torque=56.5)).advance(5120)


def _layout_messages(block, groups, frame_id, rate, blocks=1):
    """A BlockLayout's messages of ``blocks`` copies of ``block`` (stamps 3.25 s + 1 s each, sequences
    9, 10, ...) with its decimated rows at ``rate``, and the row indices."""
    idx = conv.decimation_indices(block, rate)
    layout = conv.BlockLayout(groups, frame_id=frame_id, n=block.n, rows=idx.size, sample_rate=block.sample_rate)
    msgs = layout.messages([block.channels] * blocks, stamps_ns=3_250_000_000 + 10**9 * np.arange(blocks),
                           sequences=9 + np.arange(blocks), rows=np.tile(idx, (blocks, 1)),
                           speeds=np.tile([510.5, 255.25], (blocks, 1)),
                           efforts=np.tile([56.5, 113.0], (blocks, 1)))  # fmt: skip
    return layout, msgs, idx


@pytest.mark.parametrize("frame_id", ["", "f", "gearbox_loa", "frame_of_seven_x"])
def test_block_layout_is_the_cdr_rclpy_reads(block, frame_id):
    from geardyn_msgs.msg import SignalBlock
    from rclpy.serialization import serialize_message

    groups = {"mesh": ("dte", "pinion_y", "pair0_normal_load"), "sensors/x": ("gear_x",), "probes": ("pinion_x",)}
    layout, (msgs,), idx = _layout_messages(block, groups, frame_id, 1000.0)
    assert idx.size == 100
    rows = ["joint_states"] * 100 + ["pinion_bearing/wrench"] * 100 + ["gear_bearing/wrench"] * 100
    assert layout.topics == ["mesh", "probes", *rows, "sensors/x"]
    assert layout.head == 2
    by_topic = {}
    for topic, data in zip(layout.topics, msgs, strict=True):
        by_topic.setdefault(topic, []).append(data)
    for topic, names in groups.items():
        data = by_topic[topic][0]
        msg = deserialize_message(data, SignalBlock)
        s = np.asarray(msg.samples).reshape(len(names), 5120)
        assert (msg.n_samples, msg.sequence, msg.sample_rate) == (5120, 9, 51200.0)
        for row, name in zip(s, names, strict=True):
            assert np.array_equal(row, block[name])
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (3, 250_000_000, frame_id)
        assert list(msg.channel_names) == list(names)
        assert len(data) == len(serialize_message(msg))  # the same layout (rclpy leaves its padding undefined)
    assert [str(u) for u in deserialize_message(by_topic["mesh"][0], SignalBlock).channel_units] == ["m", "m", "N"]
    stamps = 3.25 + idx / block.sample_rate
    for k in (0, 17, 99):
        j = deserialize_message(by_topic["joint_states"][k], JointState)
        assert list(j.name) == ["pinion", "gear"]
        assert list(j.position) == [block["pinion_rotation_angle"][idx[k]], block["gear_rotation_angle"][idx[k]]]
        assert list(j.velocity) == [510.5 + block["pinion_speed"][idx[k]], 255.25 + block["gear_speed"][idx[k]]]
        assert list(j.effort) == [56.5, 113.0]
        assert j.header.stamp.sec + j.header.stamp.nanosec * 1e-9 == pytest.approx(stamps[k], abs=1e-9)
        for body in ("pinion", "gear"):
            w = deserialize_message(by_topic[f"{body}_bearing/wrench"][k], WrenchStamped)
            assert w.header.frame_id == frame_id
            assert w.header.stamp == j.header.stamp
            assert (w.wrench.force.x, w.wrench.force.y) == (block[f"{body}_bearing_fx"][idx[k]],
                                                            block[f"{body}_bearing_fy"][idx[k]])  # fmt: skip
            assert (w.wrench.force.z, w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z) == (0, 0, 0, 0)


def test_block_layout_fills_blocks_together_as_one_by_one(block):
    groups = {"mesh": ("dte", "pinion_y"), "sensors/x": ("gear_x",)}
    _, together, _ = _layout_messages(block, groups, "loa", 100.0, blocks=3)
    _, (first,), _ = _layout_messages(block, groups, "loa", 100.0)
    assert together[0] == first
    from geardyn_msgs.msg import SignalBlock

    third = deserialize_message(together[2][0], SignalBlock)
    assert (third.sequence, third.header.stamp.sec, third.header.stamp.nanosec) == (11, 5, 250_000_000)
    assert together[2][1:] != first[1:]
    assert len(together[2]) == len(first) == 2 + 3 * 10


def test_tach_pulses_once_per_revolution(block):
    count = {}
    waves, edges = tach_signals(block, 1, 0.1, count)
    revs = (block["pinion_rotation_angle"][-1] - block["pinion_rotation_angle"][0]) / (2 * math.pi)
    assert abs(edges["pinion"].size - revs) <= 1
    assert set(np.unique(waves["pinion_tach"])) <= {0.0, 5.0}
    assert np.all(np.diff(edges["pinion"]) == pytest.approx(2 * math.pi / 510.5, rel=1e-2))


@pytest.mark.parametrize("faulty", [False, True], ids=["healthy", "root crack"])
def test_state_truth_and_pulses_cdr_decode_with_rclpy(systems, faulty):
    from geardyn_msgs.msg import GearboxState, GroundTruth, TachPulses
    from rclpy.serialization import serialize_message

    from geardyn_ros.core.config import ToothFault

    sysm = systems["example_ii_b"]
    faults = (ToothFault(kind="root_crack", gear="pinion", tooth=2, crack_depth_m=0.001),) if faulty else None
    b = Stepper(sysm, OperatingCondition.from_config(sysm.config, tooth_faults=faults)).advance(512)
    rec = b.record
    st = deserialize_message(conv.gearbox_state(b, stamp_ns=7_000_000_123, frame_id="loa", sequence=4,
                                                ratio=2.0, rtf=1.5), GearboxState)  # fmt: skip
    assert (st.header.stamp.sec, st.header.stamp.nanosec, st.header.frame_id) == (7, 123, "loa")
    assert (st.sequence, st.pinion_speed, st.gear_speed) == (4, rec.speed, rec.speed / 2.0)
    assert (st.pinion_torque, st.gear_torque, st.oil_temperature) == (rec.torque, rec.torque * 2.0, rec.oil_temp_c)
    assert (st.friction_law, st.model, st.real_time_factor) == (rec.friction_law, rec.model, 1.5)
    assert st.friction_coefficient_mean == rec.mu_mean
    assert st.friction_coefficient_in_force == b["mu_in_force"][0]
    assert (st.mesh_frequency, st.mesh_phase) == (rec.mesh_frequency, b["mesh_phase"][0])
    assert list(st.pairs_in_contact) == list(rec.pairs_in_contact)
    assert len(serialize_message(st)) == len(conv.gearbox_state(b, stamp_ns=7_000_000_123, frame_id="loa",
                                                                  sequence=4, ratio=2.0, rtf=1.5))  # fmt: skip
    gt = deserialize_message(conv.ground_truth(b, stamp_ns=5, sequence=4, hunting_period=77), GroundTruth)
    on = [i for i, c in enumerate(rec.pairs_in_contact) if c]
    assert (gt.header.stamp.nanosec, gt.sequence, gt.mesh_cycle, gt.hunting_period) == (5, 4, rec.mesh_cycle, 77)
    assert list(gt.pinion_teeth_in_contact) == [rec.pinion_teeth[i] for i in on]
    assert list(gt.gear_teeth_in_contact) == [rec.gear_teeth[i] for i in on]
    assert list(gt.pair_normal_loads) == [b[f"pair{i}_normal_load"][0] for i in on]
    assert (gt.mesh_stiffness, gt.static_transmission_error) == (b["mesh_stiffness"][0], b["ste"][0])
    assert [f.kind for f in gt.faults] == (["root_crack"] if faulty else [])
    times = np.array([3_999_999_999, 4_000_000_001, 12_500_000_000])
    for n in (0, 3):
        tp = deserialize_message(conv.tach_pulses("gear", times[:n], stamp_ns=3_000_000_000, frame_id="f", ppr=2),
                                 TachPulses)  # fmt: skip
        assert (tp.shaft, tp.pulses_per_revolution, tp.header.stamp.sec, tp.header.frame_id) == ("gear", 2, 3, "f")
        assert [t.sec * 1_000_000_000 + t.nanosec for t in tp.pulse_times] == times[:n].tolist()


def test_clock_messages_are_rclpys_bytes():
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    stamps = [0, 7, 5_000_000_123, 1_797_476_968_244_636_530]
    assert conv.clocks(stamps) == [serialize_message(Clock(clock=conv.time_msg(t))) for t in stamps]
