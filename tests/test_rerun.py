"""Rerun views (issue 5): .rrd files read back with Rerun's own dataframe API; decimation;
the gear drawing's geometry; `geardyn view`; the node's Rerun sink."""

import itertools
import json
import math
import os
import subprocess
import sys
import time

import numpy as np
import pytest
import rerun as rr

from geardyn_ros.cli import main
from geardyn_ros.core import GearSystem, OperatingCondition, Stepper, load_example
from geardyn_ros.viz.gear_drawing import GearDrawing
from geardyn_ros.viz.rerun_sink import GROUPS, decimate

PROBES = ("pinion_x", "pinion_y", "gear_x", "gear_y")


class _Dataset:
    """An .rrd file opened through Rerun's catalog (a local server) and its dataframe API."""

    def __init__(self, path) -> None:
        self.server = rr.server.Server(datasets={"run": [str(path)]})
        self.ds = rr.catalog.CatalogClient(self.server.url()).get_dataset("run")

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.server.shutdown()

    def entities(self) -> set[str]:
        return {c.entity_path for c in self.ds.schema().component_columns()}

    def scalars(self, entity: str) -> tuple[np.ndarray, np.ndarray]:
        """(times [ns], values (rows, series)) of a Scalars entity on the ros_time timeline."""
        tbl = self.ds.filter_contents(entity).reader(index="ros_time").to_arrow_table()
        times = tbl.column("ros_time").cast("int64").to_numpy()
        values = tbl.column(f"{entity}:Scalars:scalars").to_pylist()
        keep = [i for i, v in enumerate(values) if v is not None]
        return times[keep], np.array([values[i] for i in keep], dtype=float)


def read_entity(path, entity: str):
    with _Dataset(path) as d:
        return d.scalars(entity)


def entities(path) -> set[str]:
    with _Dataset(path) as d:
        return d.entities()


@pytest.fixture(scope="module")
def reference():
    """The stepper's own samples of the run the CLI makes (0.3 s, Example II-B defaults)."""
    system = GearSystem.from_config(load_example("example_ii_b"))
    d = system.config.operating_point
    st = Stepper(system, OperatingCondition(d.pinion_speed_rad_per_s, d.pinion_torque_n_m, d.oil_temperature_c))
    blocks = [st.advance(512) for _ in range(30)]
    return {c: np.concatenate([b[c] for b in blocks]) for c in blocks[0].channels}


def test_decimation_policies():
    t = np.arange(20, dtype=np.int64) * 100
    x = np.column_stack([np.sin(np.arange(20)), np.arange(20.0)])
    td, vd = decimate(t, x, 5, "minmax")
    assert td.tolist() == [0, 200, 500, 700, 1000, 1200, 1500, 1700]
    for b in range(4):  # each bucket: its min and max, in the order they occur
        seg = x[5 * b : 5 * b + 5, 0]
        lo, hi = seg.argmin(), seg.argmax()
        assert vd[2 * b : 2 * b + 2, 0].tolist() == [seg[min(lo, hi)], seg[max(lo, hi)]]
        assert vd[2 * b : 2 * b + 2, 1].tolist() == [5 * b, 5 * b + 4]
    ts, vs = decimate(t, x, 5, "stride")
    assert ts.tolist() == [0, 500, 1000, 1500]
    assert vs[:, 1].tolist() == [0, 5, 10, 15]
    tn, vn = decimate(t, x, 5, "none")
    assert (tn == t).all()
    assert (vn == x).all()


@pytest.mark.parametrize("name", ["example_i", "example_ii_a", "example_ii_b"])
def test_gear_drawing_meshes_on_the_line_of_action(name):
    """Teeth placed from the mesh phase: the contact point lies on both outlines (to the
    polyline's chord error) and neither gear's outline enters the other's."""
    d = GearDrawing(GearSystem.from_config(load_example(name)))
    g = d.geometry

    def distance(p, poly):
        a, b = poly[:-1], poly[1:]
        ab = b - a
        t = np.clip(((p - a) * ab).sum(1) / (ab * ab).sum(1), 0, 1)
        return np.min(np.linalg.norm(a + t[:, None] * ab - p, axis=1))

    def inside(points, poly):
        x, y = points[:, 0], points[:, 1]
        res = np.zeros(len(points), bool)
        for (x1, y1), (x2, y2) in itertools.pairwise(poly):
            res ^= ((y1 > y) != (y2 > y)) & (x < (x2 - x1) * (y - y1) / (y2 - y1 + 1e-300) + x1)
        return res

    for s in np.linspace(g.L_XA, g.L_XD, 7):
        pinion, gear = d.outlines(s)
        for k in range(-2, 3):  # every pair in the path, a base pitch apart
            if g.L_XA <= s + k * g.base_pitch <= g.L_XD:
                p = d.point(s + k * g.base_pitch)
                assert distance(p, pinion) < 5e-3 * g.module, (s, k)
                assert distance(p, gear) < 5e-3 * g.module, (s, k)
        assert not inside(gear, pinion).any()
        assert not inside(pinion, gear).any()
    assert np.allclose(np.linalg.norm(d.X), g.r_bp)
    assert math.isclose(np.linalg.norm(d.path_points["P"]), math.hypot(g.r_bp, g.L_XP))


@pytest.mark.parametrize("policy", ["minmax", "stride", "none"])
def test_rrd_from_simulate_holds_the_decimated_samples(tmp_path, capsys, reference, policy):
    rrd, bag = tmp_path / "run.rrd", tmp_path / "run.mcap"
    assert main(["simulate", "--duration", "0.3", "--out", str(bag), "--rerun", str(rrd),
                 "--rerun-decimation", policy, "--json"]) == 0  # fmt: skip
    capsys.readouterr()
    names = entities(rrd)
    for g in GROUPS:
        assert f"/signals/{g}" in names, g
    for e in ("/gears/pinion", "/gears/gear", "/gears/contacts", "/gears/normal_forces", "/gears/friction_forces",
              "/gears/line_of_action", "/gears/path_points", "/spectra/dte", "/spectra/pinion_y",
              "/spectra/mesh_harmonics", "/spectra/natural_frequencies", "/state"):  # fmt: skip
        assert e in names, e
    t, v = read_entity(rrd, "/signals/probes")
    n = 1 if policy == "none" else round(51200 / 1000)
    whole = (15360 // n) * n
    times = np.round(np.arange(15360) * 1e9 / 51200).astype(np.int64)
    ref = np.column_stack([reference[c] for c in PROBES])
    t_ref, v_ref = decimate(times[:whole], ref[:whole], n, policy)
    assert t.tolist() == t_ref.tolist()  # sample counts and time range
    np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-12 * np.abs(ref).max())  # values
    assert t[0] == 0
    assert t[-1] <= 0.3e9


def test_rrd_has_the_default_blueprint(tmp_path, capsys):
    from rerun.chunk import RrdReader

    rrd = tmp_path / "run.rrd"
    assert main(["simulate", "--duration", "0.05", "--rerun", str(rrd), "--json"]) == 0
    capsys.readouterr()
    assert RrdReader(rrd).blueprints()  # the layout travels with the file


def test_view_bag_shows_the_recorded_signals(tmp_path, capsys):
    from bagtools import decoded

    bag, rrd = tmp_path / "run.mcap", tmp_path / "view.rrd"
    assert main(["simulate", "--duration", "0.2", "--out", str(bag), "--json"]) == 0
    capsys.readouterr()
    assert main(["view", str(bag), "--out", str(rrd), "--rerun-decimation", "stride", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["blocks"] == 20
    names = entities(rrd)
    for e in ("/signals/probes", "/signals/bearing_forces", "/signals/dte", "/signals/mesh_forces",
              "/signals/mu_in_force", "/signals/sensor_probes", "/signals/housing_acceleration",
              "/signals/bearing_accelerations",
              "/gears/contacts", "/spectra/dte", "/state"):  # fmt: skip
        assert e in names, e
    blocks = decoded(bag)["/gearbox/probes"]
    data = np.concatenate([np.asarray(b.samples).reshape(4, b.n_samples) for b in blocks], axis=1).T
    _t, v = read_entity(rrd, "/signals/probes")
    np.testing.assert_array_equal(v, data[::51][: len(v)])
    assert len(v) == 10240 // 51
    sensed = decoded(bag)["/gearbox/sensors/probes"]  # the transducers' topic, as recorded
    volts = np.concatenate([np.asarray(b.samples).reshape(4, b.n_samples) for b in sensed], axis=1).T
    np.testing.assert_array_equal(read_entity(rrd, "/signals/sensor_probes")[1], volts[::51][: len(v)])
    assert main(["view", str(tmp_path / "none.mcap"), "--out", str(rrd)]) == 2
    assert "no such file" in capsys.readouterr().err


def test_bad_rerun_target_is_named(capsys):
    assert main(["simulate", "--duration", "0.01", "--rerun", "nowhere"]) == 2
    err = capsys.readouterr().err
    assert "nowhere" in err
    assert "spawn" in err


@pytest.mark.slow
def test_node_logs_to_rerun(tmp_path, monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(20 + (os.getpid() * 3 + int(time.time())) % 80))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")  # (no other test's node sees this one)
    rrd = tmp_path / "node.rrd"
    proc = subprocess.run([sys.executable, "-m", "geardyn_ros", "node", "--rerun", str(rrd), "--ros-args",
                           "-p", "time_mode:=sim", "-p", "max_duration:=0.3", "-p", "rerun_decimation:=stride"],
                          capture_output=True, text=True, timeout=120, env=os.environ.copy())  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    t, _v = read_entity(rrd, "/signals/probes")
    assert len(t) == 15360 // 51  # every block reached the viewer (none dropped)
    assert t[0] == 0


def test_served_web_viewer_is_bound_to_localhost(tmp_path, capsys):
    import socket
    import urllib.request

    import psutil  # comes with rerun-sdk

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    try:
        assert main(["simulate", "--duration", "0.05", "--rerun", f"serve:127.0.0.1:{port}", "--json"]) == 0
        assert f"http://127.0.0.1:{port}" in capsys.readouterr().err
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as page:
            assert page.status == 200
        bound = {c.laddr.ip for c in psutil.net_connections("tcp") if c.status == "LISTEN" and c.laddr.port == port}
        assert bound == {"127.0.0.1"}
    finally:
        for proc in psutil.process_iter(["cmdline"]):
            if str(port) in (proc.info["cmdline"] or []) and "--serve-web" in (proc.info["cmdline"] or []):
                proc.kill()


def test_target_grammar():
    from geardyn_ros.viz.targets import parse_target

    assert parse_target("run.rrd") == ("rrd", "run.rrd")
    assert parse_target("connect") == ("connect", "rerun+http://127.0.0.1:9876/proxy")
    assert parse_target("connect:rerun+http://host:1/proxy") == ("connect", "rerun+http://host:1/proxy")
    assert parse_target("serve") == ("serve", ("127.0.0.1", 9090))
    assert parse_target("serve:0.0.0.0:9091") == ("serve", ("0.0.0.0", 9091))
    with pytest.raises(ValueError, match="serve:HOST:PORT"):
        parse_target("serve:abc")


def test_state_and_contacts_name_the_physical_teeth_and_the_fault(tmp_path, capsys):
    """With a cracked pinion tooth, the state panel lists the fault and the teeth in contact,
    and the contact points in the gear view say which pairs hold the faulty tooth."""
    import yaml

    cfg = load_example("example_ii_b").model_dump(mode="json")
    cfg["gear_errors"] = {"tooth_faults": [{"kind": "root_crack", "gear": "pinion", "tooth": 3, "crack_depth_m": 1e-3}]}
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(cfg))
    rrd = tmp_path / "run.rrd"
    assert main(["simulate", "--config", str(tmp_path / "c.yaml"), "--duration", "0.6", "--rerun", str(rrd),
                 "--json"]) == 0  # fmt: skip
    capsys.readouterr()
    with _Dataset(rrd) as d:
        state = d.ds.filter_contents("/state").reader(index="ros_time").to_arrow_table()
        texts = [x for row in state.column("/state:TextDocument:text").to_pylist() if row for x in row]
        contacts = d.ds.filter_contents("/gears/contacts").reader(index="ros_time").to_arrow_table()
        labels = [x for row in contacts.column("/gears/contacts:Points2D:labels").to_pylist() if row for x in row]
    assert texts
    assert all("fault: root_crack on the pinion tooth 3, 0.001 m" in t for t in texts)
    assert all("teeth in contact (pinion/gear): " in t for t in texts)
    faulty = [x for x in labels if "(fault)" in x]
    assert faulty
    assert all(x.startswith("pinion 3 / gear ") for x in faulty)
    assert any(x.startswith("pinion 10 / gear ") and "(fault)" not in x for x in labels)


def _all_columns(path) -> dict[str, list]:
    """Every component column of the recording on ros_time, as Python lists (row order kept)."""
    with _Dataset(path) as d:
        out = {}
        for entity in sorted(d.entities()):
            tbl = d.ds.filter_contents(entity).reader(index="ros_time").to_arrow_table()
            for name in tbl.column_names:
                if name not in ("rerun_segment_id", "log_time"):
                    out[f"{entity} {name}"] = tbl.column(name).to_pylist()
        return out


def test_the_nodes_rerun_process_logs_what_the_sink_logs_in_process(tmp_path):
    """The node's Rerun sink runs in a process of its own, sent only the channels it reads and the
    record without its model: the recording holds exactly what the sink makes in-process from
    the same blocks — every panel, the spectra with the natural frequencies, the gear view, the
    state — with a cracked tooth and a change of operating point in the run."""
    import dataclasses

    from geardyn_ros.core.config import ToothFault
    from geardyn_ros.engine import Engine, RunSettings, SetPoints
    from geardyn_ros.viz.rerun_process import ProcessRerunSink
    from geardyn_ros.viz.rerun_sink import RerunSettings, RerunSink, open_recording

    system = GearSystem.from_config(load_example("example_ii_b"))
    crack = ToothFault(kind="root_crack", gear="pinion", tooth=3, crack_depth_m=1e-3)
    base = OperatingCondition.from_config(system.config, tooth_faults=(crack,))
    settings = RunSettings()
    source = SetPoints(base, block_seconds=settings.block_seconds)
    engine = Engine(system, settings, source)
    blocks = [engine.step() for _ in range(30)]
    source.set(dataclasses.replace(base, torque=70.0))
    blocks += [engine.step() for _ in range(30)]
    assert blocks[-1].op.torque == 70.0
    view = RerunSettings(spectrum_period=0.2)
    rec, _ = open_recording(str(tmp_path / "here.rrd"), system, recording_id="same")
    here = RerunSink(system, rec, view)
    away = ProcessRerunSink(system.config, str(tmp_path / "away.rrd"), view, time_kind="duration",
                            recording_id="same", max_pending=len(blocks))  # (none dropped, however slow)
    for rb in blocks:
        here.write(rb)
        away.write(rb)
    here.close()
    rec.disconnect()
    away.close()
    assert away.dropped == 0
    want, got = _all_columns(tmp_path / "here.rrd"), _all_columns(tmp_path / "away.rrd")
    assert any("natural_frequencies" in k and "labels" in k for k in want)
    assert any(k.startswith("/gears/contacts") for k in want)
    assert got.keys() == want.keys()
    for k in want:
        assert got[k] == want[k], k



def test_blocks_left_out_of_the_view_leave_a_gap_and_nothing_else(tmp_path):
    """The node drops blocks from the view when it falls behind (a loaded host): the sink logs the
    blocks it gets, each curve with a gap where blocks were left out, the gear view resumed after
    the gap (it once indexed the first block after it 16 blocks back, and the view failed)."""
    from geardyn_ros.engine import Engine, RunSettings
    from geardyn_ros.viz.rerun_sink import RerunSettings, RerunSink, open_recording

    system = GearSystem.from_config(load_example("example_ii_b"))
    engine = Engine(system, RunSettings())
    blocks = [engine.step() for _ in range(40)]
    kept = blocks[:10] + blocks[26:]  # blocks 10 ... 25 left out
    rec, _ = open_recording(str(tmp_path / "gap.rrd"), system, recording_id="gap")
    sink = RerunSink(system, rec, RerunSettings(spectrum_period=0.1, gear_rate=50.0))
    for rb in kept:
        sink.write(rb)
    sink.close()
    rec.disconnect()
    t, v = read_entity(tmp_path / "gap.rrd", "/signals/probes")
    assert np.all(np.isfinite(v))
    assert np.all(np.diff(t) > 0)
    gap = (t >= blocks[10].stamp_ns) & (t < blocks[26].stamp_ns)
    assert not gap.any()
    assert (t < blocks[10].stamp_ns).sum() > 0
    assert (t >= blocks[26].stamp_ns).sum() > 0
    with _Dataset(tmp_path / "gap.rrd") as d:
        tbl = d.ds.filter_contents("/gears/pinion").reader(index="ros_time").to_arrow_table()
    frames = tbl.column("ros_time").cast("int64").to_numpy()
    assert not ((frames >= blocks[10].stamp_ns) & (frames < blocks[26].stamp_ns)).any()
    assert (frames >= blocks[26].stamp_ns).sum() >= 5  # 50 frames a second over the last 0.14 s


@pytest.mark.slow
def test_a_hard_kill_of_the_node_leaves_a_readable_rerun_file(tmp_path, monkeypatch):
    """The Rerun process ends with the node however the node ends (SIGKILL: no handler runs in the
    node): it logs what it was sent and closes the recording."""
    monkeypatch.setenv("ROS_DOMAIN_ID", str(20 + (os.getpid() * 7 + int(time.time())) % 80))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")  # (no other test's node sees this one)
    rrd = tmp_path / "killed.rrd"
    proc = subprocess.Popen([sys.executable, "-m", "geardyn_ros", "node", "--rerun", str(rrd)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=os.environ.copy())  # fmt: skip
    try:
        deadline = time.monotonic() + 90.0
        # Killed once the file holds 3 MB, however slow the node's start and steps on a loaded host:
        # the views' static part is under 0.2 MB and a second of the node's data about 1.1 MB, so
        # what the Rerun process has already written spans over 2 s (what the node had sent but
        # not yet handed to it may be lost; the file only grows).
        while not (rrd.exists() and rrd.stat().st_size > 3_000_000) and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        proc.kill()
        proc.wait(timeout=10)
    size, deadline = -1, time.monotonic() + 30.0
    while rrd.stat().st_size != size and time.monotonic() < deadline:  # the rest written, then closed
        size = rrd.stat().st_size
        time.sleep(1.0)
    t, v = read_entity(rrd, "/signals/probes")
    assert (t[-1] - t[0]) / 1e9 > 1.5
    assert np.all(np.diff(t) > 0)
    assert np.all(np.isfinite(v))


def test_a_rerun_process_that_dies_is_reported_and_the_sink_still_closes(tmp_path):
    """The views' process killed (out of memory, say): a later write says so, and closing neither
    hangs nor hides it."""
    from geardyn_ros.engine import Engine, RunSettings
    from geardyn_ros.viz.rerun_process import ProcessRerunSink
    from geardyn_ros.viz.rerun_sink import RerunSettings

    system = GearSystem.from_config(load_example("example_ii_b"))
    engine = Engine(system, RunSettings())
    blocks = [engine.step() for _ in range(3)]
    sink = ProcessRerunSink(system.config, str(tmp_path / "v.rrd"), RerunSettings(), time_kind="duration",
                            recording_id="v")  # fmt: skip
    sink.write(blocks[0])
    sink._proc.kill()
    sink._proc.join(10.0)

    def write_until_it_fails():
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline:  # (the feeder meets the broken pipe, then a write says so)
            sink.write(blocks[1])
            time.sleep(0.05)

    with pytest.raises(RuntimeError, match="feeder failed"):
        write_until_it_fails()
    t0 = time.monotonic()
    with pytest.raises(RuntimeError):
        sink.close()
    assert time.monotonic() - t0 < 30.0
    sink.close()  # (twice: nothing more)
