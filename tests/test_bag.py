"""MCAP bags (issue 4), offline: layout, independent readers, compression and splitting,
damaged files and repair, the embedded configuration re-running the same run."""

import json
import random
from pathlib import Path

import numpy as np
import pytest
from bagtools import decoded, log_times
from mcap.reader import make_reader

from geardyn_ros.bag import Bag, BagError, BagWriter, QosSpec, message_definition, scan_file, type_hash
from geardyn_ros.cli import main
from geardyn_ros.core import GearSystem, OperatingCondition, load_example
from geardyn_ros.engine import simulate
from geardyn_ros.ros.outputs import block_topics

TOPICS = {f"/gearbox/{t}" for t in block_topics()}


def run_cli(capsys, *args) -> dict:
    assert main([*args, "--json"]) == 0, capsys.readouterr().err
    return json.loads(capsys.readouterr().out)


@pytest.fixture(scope="module")
def sim_bag(tmp_path_factory):
    """0.3 s of Example II-B at its operating point, written by `geardyn simulate`."""
    path = tmp_path_factory.mktemp("bags") / "run.mcap"
    assert main(["simulate", "--duration", "0.3", "--out", str(path), "--json"]) == 0
    return path


# ---- layout --------------------------------------------------------------------------------------


def test_schema_text_holds_nested_types_once_depth_first():
    text = message_definition("diagnostic_msgs/msg/DiagnosticArray")
    sections = text.split("=" * 80 + "\n")
    names = [s.splitlines()[0] for s in sections[1:]]
    assert names == [
        "MSG: std_msgs/Header",
        "MSG: builtin_interfaces/Time",
        "MSG: diagnostic_msgs/DiagnosticStatus",
        "MSG: diagnostic_msgs/KeyValue",
    ]
    assert "float64[] samples" in message_definition("geardyn_msgs/msg/SignalBlock")
    assert type_hash("geardyn_msgs/msg/SignalBlock").startswith("RIHS01_")


def test_bag_layout_is_rosbag2s(sim_bag):
    with open(sim_bag, "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        names = {m.name for m in reader.iter_metadata()}
    assert {"geardyn", "rosbag2"} <= names
    assert {c.topic for c in summary.channels.values()} == TOPICS
    for ch in summary.channels.values():
        schema = summary.schemas[ch.schema_id]
        assert ch.message_encoding == "cdr"
        assert schema.encoding == "ros2msg"
        assert schema.name == block_topics()[ch.topic.removeprefix("/gearbox/")]
        assert QosSpec.from_yaml(ch.metadata["offered_qos_profiles"]) == QosSpec()
        assert ch.metadata["topic_type_hash"] == type_hash(schema.name)
    assert {c.compression for c in summary.chunk_indexes} == {"zstd"}


def test_qos_yaml_reads_both_rosbag2_forms():
    q = QosSpec(reliability="best_effort", durability="transient_local", depth=7)
    assert QosSpec.from_yaml(q.to_yaml()) == q
    old = "- history: 1\n  depth: 5\n  reliability: 2\n  durability: 1\n  liveliness: 1\n"  # metadata v8
    assert QosSpec.from_yaml(old) == QosSpec(reliability="best_effort", durability="transient_local", depth=5)
    assert QosSpec.from_yaml("") is None
    assert QosSpec.from_yaml(":: not yaml [") is None


# ---- content -------------------------------------------------------------------------------------


def test_independent_readers_decode_every_message(sim_bag):
    """rosbags (pure Python, its own CDR decoder, types from the bag's schemas) and
    mcap-ros2-support both decode every message of every topic, custom types included."""
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    info = Bag(sim_bag).info()
    counts = {t.name: t.count for t in info.topics.values()}
    assert counts["/gearbox/probes"] == 30
    assert counts["/gearbox/joint_states"] == 30  # the default 100 Hz: one per block
    got: dict[str, int] = {}
    with AnyReader([sim_bag]) as reader:
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            got[conn.topic] = got.get(conn.topic, 0) + 1
            if conn.topic == "/gearbox/probes":
                assert list(msg.channel_names) == ["pinion_x", "pinion_y", "gear_x", "gear_y"]
                assert len(msg.samples) == 4 * msg.n_samples == 4 * 512
    assert got == counts
    got2: dict[str, int] = {}
    with open(sim_bag, "rb") as f:
        for _, channel, _, msg in make_reader(
            f, decoder_factories=[DecoderFactory()]
        ).iter_decoded_messages():
            got2[channel.topic] = got2.get(channel.topic, 0) + 1
            if channel.topic == "/gearbox/state":
                assert msg.model == "mdof"
                assert msg.mesh_frequency == pytest.approx(2275.0)
    assert got2 == counts


def test_bag_samples_equal_the_offline_model(sim_bag):
    """The probe and mesh samples in the bag are the stepper's. The block partition changes
    rounding only: 1e-13 in the states; up to ~2e-8 of the peak in the mesh forces at the few
    samples on the steep flanks of k(t) (premature tip contact), where the stiffness
    amplifies a rounding-level change of the mesh phase."""
    system = GearSystem.from_config(load_example("example_ii_b"))
    d = system.config.operating_point
    op = OperatingCondition(d.pinion_speed_rad_per_s, d.pinion_torque_n_m, d.oil_temperature_c)
    ref = simulate(system, op, duration=0.3, sample_rate=51200.0)
    msgs = decoded(sim_bag)
    for topic, names, tol in (("/gearbox/probes", ("pinion_x", "pinion_y", "gear_x", "gear_y"), 1e-11),
                              ("/gearbox/mesh", ("dte", "mesh_normal_force", "mesh_friction_force",
                                                 "mesh_back_force", "contact_state"), 1e-7)):  # fmt: skip
        blocks = msgs[topic]
        assert [b.sequence for b in blocks] == list(range(30))
        assert tuple(blocks[0].channel_names) == names
        data = np.concatenate(
            [np.asarray(b.samples).reshape(len(names), b.n_samples) for b in blocks], axis=1
        )
        for i, name in enumerate(names):
            scale = max(np.abs(ref[name]).max(), 1.0)
            np.testing.assert_allclose(data[i], ref[name], rtol=0, atol=tol * scale)
        stamps = [b.header.stamp.sec * 10**9 + b.header.stamp.nanosec for b in blocks]
        assert stamps == [round(k * 512 * 1e9 / 51200) for k in range(30)]
    # messages are logged when the block is complete (its end), in order
    lt = log_times(sim_bag, "/gearbox/probes")
    assert lt == [round((k + 1) * 0.01 * 1e9) for k in range(30)]


def test_decimated_topics_above_the_block_rate_come_in_bursts(tmp_path, capsys):
    out = tmp_path / "k.mcap"
    assert main(["simulate", "--duration", "0.1", "--decimated-rate", "1000", "--out", str(out), "--json"]) == 0
    capsys.readouterr()
    res = run_cli(capsys, "bag", "info", str(out))
    topics = {t["name"]: t for t in res["topics"]}
    assert topics["/gearbox/joint_states"]["count"] == 100
    assert topics["/gearbox/joint_states"]["rate_hz"] == pytest.approx(1000.0)  # ten per block, published together
    assert topics["/gearbox/gear_bearing/wrench"]["rate_hz"] == pytest.approx(1000.0)


@pytest.mark.parametrize("compression", ["lz4", "none"])
def test_compression_choice(tmp_path, compression, sim_bag):
    out = tmp_path / "c.mcap"
    assert (
        main(["simulate", "--duration", "0.3", "--compression", compression, "--out", str(out), "--json"])
        == 0
    )
    assert Bag(out).info().compression == [compression]
    assert decoded(out) == decoded(sim_bag)


def test_split_by_duration_and_size(tmp_path, sim_bag):
    out = tmp_path / "d.mcap"
    assert (
        main(["simulate", "--duration", "0.3", "--split-duration", "0.1", "--out", str(out), "--json"]) == 0
    )
    parts = sorted(tmp_path.glob("d_*.mcap"))
    assert [p.name for p in parts] == ["d_0.mcap", "d_1.mcap", "d_2.mcap"]
    for p in parts:  # every part is a complete bag with the run's description
        assert Bag(p).info().geardyn()["configuration"]["name"] == "example_ii_b"
    assert decoded(parts) == decoded(sim_bag)
    assert decoded(tmp_path) == decoded(sim_bag)  # the directory holding the parts
    out = tmp_path / "s" / "s.mcap"
    out.parent.mkdir()
    assert main(["simulate", "--duration", "0.3", "--split-size", "0.25", "--out", str(out), "--json"]) == 0
    parts = sorted(out.parent.glob("s_*.mcap"))
    assert len(parts) >= 2
    assert all(
        p.stat().st_size < 0.25e6 + 1.1 * 2**20 for p in parts
    )  # a part ends after the chunk that fills it
    assert decoded(parts) == decoded(sim_bag)


def test_chunks_close_on_size_and_log_time(tmp_path):
    w = BagWriter(tmp_path / "t.mcap", chunk_size=4096, chunk_duration=0.05)
    w.add_topic("/x", "std_msgs/msg/Float64")
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64

    for k in range(200):  # 12-byte messages every 1 ms: the 50 ms limit closes the chunks
        w.write("/x", k * 1_000_000, serialize_message(Float64(data=float(k))))
    w.close()
    info = Bag(w.paths).info()
    assert info.chunks == 4
    assert info.message_count == 200
    assert [m.data for m in decoded(w.paths)["/x"]] == [float(k) for k in range(200)]


# ---- damaged files -------------------------------------------------------------------------------


def _chunk_ends(path: Path) -> list[int]:
    with open(path, "rb") as f:
        s = make_reader(f).get_summary()
    return sorted(c.chunk_start_offset + c.chunk_length for c in s.chunk_indexes)


def test_cut_file_gives_a_clear_error_and_repair_recovers_complete_chunks(tmp_path):
    src = tmp_path / "full.mcap"
    assert main(["simulate", "--duration", "0.4", "--out", str(src), "--json"]) == 0
    size = src.stat().st_size
    full = decoded(src)
    order = [(m.topic, m.log_time_ns) for m in Bag(src).messages()]
    ends = _chunk_ends(src)
    assert len(ends) >= 3
    rng = random.Random(4)
    cuts = [0, 5, 8, 40, ends[0] - 1, ends[0] + 3, ends[1] + 1000, size - 1, size - 100]
    cuts += [rng.randrange(9, size) for _ in range(6)]
    for cut in cuts:
        bad = tmp_path / f"cut{cut}.mcap"
        bad.write_bytes(src.read_bytes()[:cut])
        with pytest.raises(BagError) as err:
            Bag(bad)
        text = str(err.value)
        complete = sum(e <= cut for e in ends)
        if cut >= 8:
            assert "cut off" in text or "incomplete" in text, text
            assert f"{complete} complete chunks" in text, text
            assert "geardyn bag repair" in text
        else:
            assert "empty" in text or "not an MCAP file" in text or "cut off" in text, text
        if complete == 0:
            continue
        fixed = tmp_path / f"fixed{cut}.mcap"
        scan = main(["bag", "repair", str(bad), "-o", str(fixed), "--json"])
        assert scan == 0
        got = decoded(fixed)
        n = sum(len(v) for v in got.values())
        assert n == scan_file(bad).messages
        assert n > 0
        # the recovered messages are exactly the first n of the original, in order
        assert [(m.topic, m.log_time_ns) for m in Bag(fixed).messages()] == order[:n]
        for topic, msgs in got.items():
            assert msgs == full[topic][: len(msgs)]
        assert Bag(fixed).info().geardyn() is not None  # the run description survives


def test_corrupt_chunk_is_reported_and_skipped_by_repair(tmp_path, capsys):
    src = tmp_path / "full.mcap"
    assert main(["simulate", "--duration", "0.4", "--out", str(src), "--json"]) == 0
    with open(src, "rb") as f:
        chunk = sorted(make_reader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)[1]
    data = bytearray(src.read_bytes())
    mid = chunk.chunk_start_offset + chunk.chunk_length // 2
    data[mid : mid + 64] = bytes(64)  # zero 64 bytes inside the compressed data
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(BagError, match="chunk"):
        list(Bag(bad).messages())
    fixed = tmp_path / "fixed.mcap"
    assert main(["bag", "repair", str(bad), "-o", str(fixed)]) == 0
    out = capsys.readouterr().out
    assert "corrupt" in out
    assert "skipped" in out
    n_total = Bag(src).info().message_count
    n_fixed = Bag(fixed).info().message_count
    assert 0 < n_fixed < n_total


def test_bag_info_on_a_damaged_file(tmp_path, capsys, sim_bag):
    bad = tmp_path / "cut.mcap"
    bad.write_bytes(sim_bag.read_bytes()[: sim_bag.stat().st_size * 2 // 3])
    assert main(["bag", "info", str(bad)]) == 2
    assert "geardyn bag repair" in capsys.readouterr().err
    res = run_cli(capsys, "bag", "info", str(bad), "--allow-damaged")
    assert res["damage"]
    assert res["message_count"] == scan_file(bad).messages
    assert main(["bag", "info", str(tmp_path / "missing.mcap")]) == 2
    assert "no such file" in capsys.readouterr().err
    stub = tmp_path / "stub.mcap"
    stub.write_bytes(sim_bag.read_bytes()[:12])  # cut inside the header record
    res = run_cli(capsys, "bag", "info", str(stub), "--allow-damaged")
    assert res["message_count"] == 0
    assert "cut off" in res["damage"][0]
    (tmp_path / "junk.mcap").write_bytes(b"hello world, not a bag")
    assert main(["bag", "info", str(tmp_path / "junk.mcap")]) == 2
    assert "not an MCAP file" in capsys.readouterr().err


# ---- how the bag was made --------------------------------------------------------------------------


def test_bag_info_json_and_the_embedded_configuration_reproduces_the_run(tmp_path, capsys, sim_bag):
    res = run_cli(capsys, "bag", "info", str(sim_bag), "--config-out", str(tmp_path / "cfg.yaml"))
    assert res["message_count"] == 30 * 12 + 30 * 3  # 12 block topics, 3 standard-type messages a block
    assert res["duration_s"] == pytest.approx(0.29)
    rates = {t["name"]: t["rate_hz"] for t in res["topics"]}
    assert rates["/gearbox/joint_states"] == pytest.approx(100.0)
    probes = next(t for t in res["topics"] if t["name"] == "/gearbox/probes")
    assert probes["count"] == 30
    assert probes["rate_hz"] == pytest.approx(100.0)
    run = res["geardyn"]
    assert run["configuration"]["name"] == "example_ii_b"
    assert run["source"] == "simulate"
    assert run["settings"]["sample_rate"] == 51200.0
    assert run["seed"] == "0"
    assert run["software"].startswith("geardyn_ros ")
    # the configuration written out by `bag info` runs the same model ...
    op = run["operating_point"]
    again = tmp_path / "again.mcap"
    assert main(["simulate", "--config", str(tmp_path / "cfg.yaml"), "--duration", "0.3",
                 "--speed-rpm", repr(op["speed"] * 30 / np.pi), "--torque-nm", repr(op["torque"]),
                 "--out", str(again), "--json"]) == 0  # fmt: skip
    capsys.readouterr()
    a, b = decoded(sim_bag), decoded(again)
    for topic in ("/gearbox/probes", "/gearbox/mesh", "/gearbox/bearing_forces"):
        for x, y in zip(a[topic], b[topic], strict=True):
            np.testing.assert_allclose(np.asarray(x.samples), np.asarray(y.samples), rtol=1e-12, atol=1e-18)
    # ... and --from-bag re-runs it exactly (configuration, settings, operating points)
    rerun = tmp_path / "rerun.mcap"
    assert main(["simulate", "--from-bag", str(sim_bag), "--out", str(rerun), "--json"]) == 0
    assert decoded(rerun) == decoded(sim_bag)


def test_torque_ramp_is_recorded_and_re_run(tmp_path, capsys):
    out = tmp_path / "ramp.mcap"
    res = run_cli(capsys, "simulate", "--duration", "0.2", "--torque-nm", "20", "--ramp-torque-to", "60",
                  "--ramp-start", "0.05", "--ramp-end", "0.15", "--out", str(out))  # fmt: skip
    assert res["torque_n_m"] == pytest.approx(60.0)
    states = decoded(out)["/gearbox/state"]
    torque = np.array([s.pinion_torque for s in states])
    t = np.arange(20) * 0.01
    np.testing.assert_allclose(torque, 20 + 40 * np.clip((t - 0.05) / 0.1, 0, 1), rtol=1e-12)
    hist = Bag(out).info().geardyn()["operating_points"]
    assert [h["block"] for h in hist] == [0, *range(6, 16)]  # the start, then a change every ramp block
    rerun = tmp_path / "rerun.mcap"
    assert main(["simulate", "--from-bag", str(out), "--out", str(rerun), "--json"]) == 0
    assert decoded(rerun) == decoded(out)


def test_bad_bag_options_are_named(tmp_path, capsys):
    assert main(["simulate", "--out", str(tmp_path / "x.mcap"), "--ramp-torque-to", "-5"]) == 2
    assert "torque" in capsys.readouterr().err
    assert main(["simulate", "--out", str(tmp_path / "x.npz"), "--ramp-torque-to", "50"]) == 2
    assert "--out FILE.mcap" in capsys.readouterr().err
    assert main(["simulate", "--out", str(tmp_path / "nodir" / "x.mcap")]) == 2
    assert "does not exist" in capsys.readouterr().err
    with pytest.raises(ValueError, match="compression"):
        BagWriter(tmp_path / "y.mcap", compression="gzip")
