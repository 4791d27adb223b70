"""Recording from the node and replay through a ROS graph (issue 4); separate processes on a
private DDS domain."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from bagtools import decoded  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from test_node import _LazyExecutor, spin_until  # noqa: E402

from geardyn_ros.bag import Bag, BagError  # noqa: E402
from geardyn_ros.cli import main  # noqa: E402
from geardyn_ros.ros.outputs import message_class  # noqa: E402

pytestmark = pytest.mark.slow
BAGS = Path(__file__).resolve().parent.parent / "bags"


@pytest.fixture
def ros(monkeypatch):
    domain = 20 + (os.getpid() * 7 + int(time.time() * 1000)) % 80
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("bag_observer", context=ctx)
    yield node, _LazyExecutor(node, ctx)
    node.destroy_node()
    rclpy.shutdown(context=ctx)


def geardyn(*args, **kw):
    return subprocess.Popen([sys.executable, "-m", "geardyn_ros", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=os.environ.copy(), **kw)  # fmt: skip


def finish(proc, timeout=60):
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err


@pytest.fixture(scope="module")
def short_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("ros_bags") / "short.mcap"
    assert main(["simulate", "--duration", "0.5", "--out", str(path), "--json"]) == 0
    return path


# ---- recording from the node ----------------------------------------------------------------------


def test_node_recording_equals_offline_simulate(ros, tmp_path, short_bag):
    """The node in simulated time records the same decoded messages as `geardyn simulate`
    with the same settings (the machine-dependent real-time factor aside)."""
    path = tmp_path / "node.mcap"
    proc = geardyn("node", "--record", str(path), "--ros-args", "-p", "time_mode:=sim", "-p", "max_duration:=0.5")
    code, _, err = finish(proc)
    assert code == 0, err
    got = decoded(path)
    assert set(got) - set(decoded(short_bag)) == {"/clock", "/diagnostics"}
    ref = decoded(short_bag)
    for topic, msgs in ref.items():
        assert got[topic] == msgs, topic
    clock = [c.clock.sec * 10**9 + c.clock.nanosec for c in got["/clock"]]
    assert clock == [k * 10_000_000 for k in range(50)]
    run = Bag(path).info().geardyn()
    assert run["source"] == "node"
    assert run["settings"]["time_mode"] == "sim"
    assert run["operating_points"][0]["block"] == 0
    # the node's bag re-runs offline from its own description
    rerun = tmp_path / "rerun.mcap"
    assert main(["simulate", "--from-bag", str(path), "--out", str(rerun), "--json"]) == 0
    assert decoded(rerun) == decoded(path, exclude=("/clock", "/diagnostics"))


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_during_real_time_recording_leaves_a_finished_file(ros, tmp_path, sig):
    path = tmp_path / "rt.mcap"
    proc = geardyn("node", "--record", str(path), "--compression", "lz4")
    t0 = time.monotonic()
    while not path.exists() and time.monotonic() - t0 < 30:
        time.sleep(0.05)
    time.sleep(1.5)
    proc.send_signal(sig)
    code, _, err = finish(proc)
    assert code == 0, err
    assert "Traceback" not in err
    info = Bag(path).info()  # opens through its index: finished, not damaged
    assert not info.damage
    assert info.compression == ["lz4"]
    counts = {t.name: t.count for t in info.topics.values()}
    blocks = counts["/gearbox/state"]
    assert blocks > 50
    for topic in ("probes", "bearing_forces", "mesh", "tach", "tach/pinion_pulses"):
        assert counts[f"/gearbox/{topic}"] == blocks
    assert counts["/gearbox/joint_states"] == blocks  # the default 100 Hz: one per block
    assert "geardyn.operating_points" in info.metadata
    seq = [m.sequence for m in decoded(path)["/gearbox/probes"]]
    assert seq == list(range(blocks))  # nothing lost, nothing out of order


def test_a_hard_kill_of_the_node_leaves_a_complete_bag(ros, tmp_path):
    """The node's bag is written by a process of its own, which finishes the file when the node dies
    outright (SIGKILL: no handler, no exit code runs): every block handed over is in it, in order."""
    path = tmp_path / "killed.mcap"
    proc = geardyn("node", "--record", str(path))
    t0 = time.monotonic()
    while not path.exists() and time.monotonic() - t0 < 30:
        time.sleep(0.05)
    time.sleep(3.0)
    proc.kill()
    proc.communicate(timeout=10)
    deadline = time.monotonic() + 30.0
    while True:
        try:
            info = Bag(path).info()
            break
        except BagError:  # the writer is still writing what was queued
            assert time.monotonic() < deadline, "the bag was not finished"
            time.sleep(0.1)
    seq = [m.sequence for m in decoded(path)["/gearbox/probes"]]
    assert seq == list(range(len(seq)))
    assert len(seq) >= 250  # 3 s at 100 blocks/s, less what was in flight
    assert info.message_count >= 15 * len(seq)


# ---- replay -----------------------------------------------------------------------------------------


def _subscribe(node, topics: dict[str, str], got: dict):
    """Raw subscriptions that keep (bytes, source timestamp [ns]) of each message."""
    for topic, type_name in topics.items():
        got[topic] = []
        node.create_subscription(
            message_class(type_name), topic,
            lambda data, info, t=topic: got[t].append((data, info["source_timestamp"])), 2000, raw=True,
        )  # fmt: skip


@pytest.mark.serial
def test_replay_round_trip_preserves_messages_order_and_timing(ros, short_bag):
    node, ex = ros
    info = Bag(short_bag).info()
    topics = {t.name: t.type_name for t in info.topics.values()}
    got: dict = {}
    _subscribe(node, topics, got)
    proc = geardyn("replay", str(short_bag), "--wait-for-subscribers", str(len(topics)))
    total = info.message_count
    assert spin_until(ex, lambda: sum(map(len, got.values())) >= total, 30), {k: len(v) for k, v in got.items()}
    code, _, err = finish(proc)
    assert code == 0, err
    ref = decoded(short_bag)
    log = {t: [m.log_time_ns for m in Bag(short_bag).messages([t])] for t in topics}
    offsets = []
    for topic, msgs in got.items():
        cls = message_class(topics[topic])
        received = [deserialize_message(d, cls) for d, _ in msgs]
        if topics[topic] == "geardyn_msgs/msg/GearboxState":
            for m in received:
                m.real_time_factor = 0.0
        assert received == ref[topic], topic  # equal, complete, in order
        sent = np.array([ts for _, ts in msgs], dtype=np.int64)
        logged = np.array(log[topic], dtype=np.int64)
        # paced at the recorded rate: neither a burst nor a different speed
        span_sent, span_log = (sent[-1] - sent[0]) * 1e-9, (logged[-1] - logged[0]) * 1e-9
        assert abs(span_sent - span_log) < 0.1 * span_log + 0.02, (topic, span_sent, span_log)
        offsets.append((sent - logged) * 1e-6)
    # Timing through the run, not only at its ends: each message's source timestamp against its
    # recorded log time, about their common offset. A burst would put the median ~250 ms off;
    # the bound leaves room for a loaded shared host (its jitter is for scripts/bench_replay.py
    # to measure, not for a test to assert).
    offset_ms = np.concatenate(offsets)
    residual_ms = np.abs(offset_ms - np.median(offset_ms))
    assert np.median(residual_ms) < 5.0, np.percentile(residual_ms, [50, 75, 95, 100])


def test_replay_options_select_remap_offset_clock_and_stamps(ros, short_bag):
    node, ex = ros
    from rosgraph_msgs.msg import Clock

    got: dict = {}
    _subscribe(node, {"/replayed/state": "geardyn_msgs/msg/GearboxState"}, got)
    clocks = []
    node.create_subscription(Clock, "/clock", clocks.append, 1000)
    now = time.time()
    proc = geardyn("replay", str(short_bag), "--topics", "/gearbox/state", "--remap", "/gearbox/state:=/replayed/state",
                   "--start-offset", "0.1", "--duration", "0.2", "--clock", "200", "--stamps", "now",
                   "--rate", "2", "--wait-for-subscribers", "1")  # fmt: skip
    spin_until(ex, lambda: proc.poll() is not None, 30)
    spin_until(ex, lambda: False, 0.3)
    code, _, err = finish(proc)
    assert code == 0, err
    states = [deserialize_message(d, message_class("geardyn_msgs/msg/GearboxState")) for d, _ in got["/replayed/state"]]
    # log times 0.01 ... 0.50 s: the window [0.11, 0.31) holds blocks 10 ... 29
    assert [s.sequence for s in states] == list(range(10, 30))
    stamps = np.array([s.header.stamp.sec + s.header.stamp.nanosec * 1e-9 for s in states])
    assert abs(stamps[0] - now) < 20.0  # shifted to now
    np.testing.assert_allclose(np.diff(stamps), 0.01, atol=1e-6)  # spacing kept
    # --rate 2: message k is due 5 ms after message k - 1. A message is never sent before it is due,
    # but a host stall makes a run of them late and then sends them in a burst, so the test is on
    # each send time less its due offset, about the earliest of them: small at rate 2, a spread
    # of ~24 ms or more at rate 1 or 4.
    sent = np.array([ts for _, ts in got["/replayed/state"]]) * 1e-6  # [ms]
    lateness_ms = sent - 5.0 * np.arange(len(sent))
    assert np.median(lateness_ms - lateness_ms.min()) < 8.0, np.sort(lateness_ms - lateness_ms.min())
    ticks = np.array([c.clock.sec + c.clock.nanosec * 1e-9 for c in clocks])
    assert len(ticks) >= 30
    np.testing.assert_allclose(np.diff(ticks), 0.005, atol=1e-6)  # bag time at 200 Hz


def test_replay_rejects_bad_input_clearly(ros, tmp_path, short_bag):
    bad = tmp_path / "cut.mcap"
    bad.write_bytes(short_bag.read_bytes()[:300_000])
    code, _, err = finish(geardyn("replay", str(bad)))
    assert code == 2
    assert "complete chunks" in err
    assert "geardyn bag repair" in err
    code, _, err = finish(geardyn("replay", str(short_bag), "--topics", "/nope"))
    assert code == 2
    assert "/nope" in err
    assert "/gearbox/probes" in err
    code, _, err = finish(geardyn("replay", str(short_bag), "--rate", "0"))
    assert code == 2
    assert "--rate" in err


def test_replay_skips_a_topic_recorded_with_another_definition_of_its_type(ros, tmp_path, short_bag):
    """A bag from an older geardyn_ros whose GroundTruth had other fields (its recorded type hash is
    not the installed one): that topic is skipped with the reason, the rest replays."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    old = tmp_path / "old.mcap"
    with open(short_bag, "rb") as src, open(old, "wb") as dst:
        reader, writer = make_reader(src), Writer(dst)
        writer.start(profile="ros2", library="test")
        schemas, channels = {}, {}
        for schema, channel, message in reader.iter_messages():
            if schema.id not in schemas:
                schemas[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                meta = dict(channel.metadata)
                if channel.topic == "/gearbox/truth":
                    meta["topic_type_hash"] = "RIHS01_" + "0" * 64
                channels[channel.id] = writer.register_channel(channel.topic, channel.message_encoding,
                                                               schemas[schema.id], meta)  # fmt: skip
            writer.add_message(channels[channel.id], message.log_time, message.data, message.publish_time)
        writer.finish()
    code, _, err = finish(geardyn("replay", str(old), "--stamps", "now", "--duration", "0.05"))
    assert code == 0, err
    assert "skipping /gearbox/truth: recorded as geardyn_msgs/msg/GroundTruth of another definition" in err
    assert "skipped /gearbox/truth" in err


@pytest.mark.serial  # (it checks the replay's timing too)
def test_replay_reads_a_rosbag2_directory_with_standard_and_unknown_types(ros, tmp_path):
    """A bag written by another implementation of rosbag2's MCAP storage (the rosbags
    library: a directory with metadata.yaml), standard types, plus a type not installed here."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg("float64 value\n", "acme_msgs/msg/Reading"))
    Imu, String, Reading = store.types["sensor_msgs/msg/Imu"], store.types["std_msgs/msg/String"], store.types["acme_msgs/msg/Reading"]
    Header, Time = store.types["std_msgs/msg/Header"], store.types["builtin_interfaces/msg/Time"]
    Quat, Vec = store.types["geometry_msgs/msg/Quaternion"], store.types["geometry_msgs/msg/Vector3"]
    bagdir = tmp_path / "rosbag2_run"
    t0 = 1_700_000_000_000_000_000
    with Writer(bagdir, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c_imu = w.add_connection("/imu", "sensor_msgs/msg/Imu", typestore=store)
        c_str = w.add_connection("/chatter", "std_msgs/msg/String", typestore=store)
        c_acme = w.add_connection("/acme", "acme_msgs/msg/Reading", typestore=store)
        for k in range(20):
            t = t0 + k * 20_000_000
            imu = Imu(Header(Time(t // 10**9, t % 10**9), "imu"), Quat(0.0, 0.0, 0.0, 1.0), np.zeros(9),
                      Vec(0.1 * k, 0.0, 0.0), np.zeros(9), Vec(0.0, 0.0, 9.81), np.zeros(9))  # fmt: skip
            w.write(c_imu, t, store.serialize_cdr(imu, "sensor_msgs/msg/Imu"))
            w.write(c_str, t + 1000, store.serialize_cdr(String(f"hello {k}"), "std_msgs/msg/String"))
            w.write(c_acme, t + 2000, store.serialize_cdr(Reading(float(k)), "acme_msgs/msg/Reading"))
    assert main(["bag", "info", str(bagdir), "--json"]) == 0
    node, ex = ros
    got: dict = {}
    _subscribe(node, {"/imu": "sensor_msgs/msg/Imu", "/chatter": "std_msgs/msg/String"}, got)
    proc = geardyn("replay", str(bagdir), "--wait-for-subscribers", "2")
    assert spin_until(ex, lambda: sum(map(len, got.values())) >= 40, 30)
    code, _, err = finish(proc)
    assert code == 0, err
    assert "acme_msgs/msg/Reading is not installed" in err
    imu = [deserialize_message(d, message_class("sensor_msgs/msg/Imu")) for d, _ in got["/imu"]]
    assert [m.angular_velocity.x for m in imu] == pytest.approx([0.1 * k for k in range(20)])
    assert imu[3].header.stamp.sec * 10**9 + imu[3].header.stamp.nanosec == t0 + 3 * 20_000_000
    chatter = [deserialize_message(d, message_class("std_msgs/msg/String")).data for d, _ in got["/chatter"]]
    assert chatter == [f"hello {k}" for k in range(20)]
    sent = np.array([ts for _, ts in got["/imu"]])
    assert np.median(np.abs(np.diff(sent) * 1e-6 - 20.0)) < 1.0  # the 20 ms spacing, played as recorded


def test_sample_bags_replay(ros):
    """Every bag in bags/ is described in bags/README.md, opens finished, and replays."""
    bags = sorted(BAGS.glob("*.mcap"))
    assert len(bags) >= 3
    readme = (BAGS / "README.md").read_text()
    for bag in bags:
        assert bag.name in readme
        assert bag.stat().st_size < 5e6
        info = Bag(bag).info()
        assert not info.damage
        assert info.geardyn() is not None
    node, ex = ros
    bag = bags[0]
    info = Bag(bag).info()
    got: dict = {}
    _subscribe(node, {"/gearbox/state": "geardyn_msgs/msg/GearboxState"}, got)
    proc = geardyn("replay", str(bag), "--rate", "5", "--wait-for-subscribers", "1")
    n = info.topics["/gearbox/state"].count
    assert spin_until(ex, lambda: len(got["/gearbox/state"]) >= n, 60)
    assert finish(proc)[0] == 0
