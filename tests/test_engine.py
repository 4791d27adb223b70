"""The engine and its sinks (issue 13): one block loop, sensors computed once per block whatever
sinks are attached, run settings with one set of bounds, and the newcomer's recipe: a channel
added in the sensor model and the registry alone reaches the ROS topic, the bag, the npz and the
sweep index."""

import dataclasses
import json

import numpy as np
import pytest
import yaml
from bagtools import decoded

from geardyn_ros.cli import main
from geardyn_ros.core import GearSystem, OperatingCondition, SensorSuite, load_example
from geardyn_ros.core import channels as registry
from geardyn_ros.engine import Collector, Engine, RunSettings, Schedule, SettingsError, simulate
from geardyn_ros.engine.engine import MAX_LEAD


@pytest.fixture(scope="module")
def ii_b():
    return GearSystem.from_config(load_example("example_ii_b"))


@pytest.fixture
def counted(monkeypatch):
    """Notes SensorSuite.process calls (the sensor stage): (first sample, samples)."""
    calls = []
    real = SensorSuite.process

    def process(self, block, k0, **kw):
        calls.append((k0, block.n))
        return real(self, block, k0, **kw)

    monkeypatch.setattr(SensorSuite, "process", process)
    return calls


def test_sensors_run_once_per_block_whatever_the_sinks(tmp_path, capsys, counted):
    args = ["simulate", "--duration", "0.05", "--json"]
    assert main(args) == 0
    alone = list(counted)
    counted.clear()
    assert main([*args, "--out", str(tmp_path / "run.mcap"), "--rerun", str(tmp_path / "run.rrd")]) == 0
    capsys.readouterr()
    assert alone == [(0, 5 * 512)]  # 0.05 s in blocks of 10 ms, sensed in one pass (BATCH_SECONDS)
    assert counted == alone  # the same, with the bag, Rerun and the summary attached


def _noisy(system: GearSystem) -> GearSystem:
    """``system`` with noisy, filtered probes, a jittering tachometer and noisy accelerometers."""
    from geardyn_ros.core.config import GearboxConfig

    data = system.config.model_dump()
    data["sensors"]["probes"].update(noise_rms_v=0.01, bandwidth_hz=10000.0)
    data["sensors"]["tach"]["jitter_s"] = 1e-6
    data["sensors"]["accelerometer"]["noise_rms_m_per_s2"] = 0.3
    return GearSystem.from_config(GearboxConfig.model_validate(data))


def test_an_unpaced_run_gives_the_blocks_of_one_computed_block_by_block(ii_b):
    """An unpaced run computes BATCH_SECONDS of blocks in one pass (physics, sensors, messages):
    the same channels to rounding, the same noise and tachometer jitter, the same records, each
    tachometer edge in the block whose samples saw it, and the same message bytes from blocks that
    are the same."""
    from geardyn_ros.ros.outputs import OutputSettings, RosEncoder

    system = _noisy(ii_b)
    settings = RunSettings(seed=4, tach_pulses_per_rev=60)
    stepped = Engine(system, settings)
    singles = [stepped.step() for _ in range(13)]
    keep = Collector()
    assert Engine(system, settings).run([keep], samples=13 * settings.block_samples) == 13
    edges = keep.edges
    for i, (a, b) in enumerate(zip(singles, keep.blocks, strict=True)):
        assert (a.block.t0, a.block.sequence) == (b.t0, b.sequence)
        assert a.block.record == b.record
        for name, v in a.block.channels.items():
            np.testing.assert_allclose(b[name], v, rtol=0, atol=1e-9 * max(np.abs(v).max(), 1e-300), err_msg=name)
        for shaft, t in a.tach_edges.items():
            np.testing.assert_allclose(edges[shaft][i], t, rtol=0, atol=1e-12)
    assert sum(t.size for t in edges["pinion"]) >= 13 * 0.01 * 60 * 80 * 0.9  # 60 a revolution, 81 rev/s
    one_by_one, together = RosEncoder(ii_b, settings, OutputSettings(clock=True)), RosEncoder(
        ii_b, settings, OutputSettings(clock=True))  # fmt: skip
    together.encode(singles)
    assert [together.messages(rb) for rb in singles] == [one_by_one.messages(rb) for rb in singles]


def test_engine_blocks_carry_sensors_and_a_typed_record(ii_b):
    settings = RunSettings(seed=3)
    op = OperatingCondition.from_config(ii_b.config)
    keep = Collector()
    assert Engine(ii_b, settings, Schedule(op)).run([keep], samples=3 * settings.block_samples) == 3
    block = keep.result()
    for name in ("dte", "pinion_x_probe", "housing_acceleration", "pinion_tach", "mesh_cycle"):
        assert name in block.channels
    rec = block.record
    assert rec.op == op
    assert rec.mesh_frequency == pytest.approx(op.speed * 28 / (2 * np.pi))
    assert len(rec.pinion_teeth) == len(rec.pairs_in_contact) == ii_b.stiffness.slot_offsets.size
    assert 1 <= sum(rec.pairs_in_contact) <= 2
    assert rec.natural_frequencies == tuple(sorted(rec.natural_frequencies))
    # the same run through simulate(): the same physics and the same seeded sensors
    same = simulate(ii_b, op, duration=3 * settings.block_seconds, block_size=settings.block_samples, seed=3)
    for name in block.channels:
        np.testing.assert_array_equal(same[name], block[name])


@pytest.mark.parametrize(
    ("values", "fragment"),
    [
        ({"sample_rate": 50.0}, "sample_rate = 50.0"),
        ({"block_duration": 20.0}, "block_duration = 20.0"),
        ({"decimated_rate": 60000.0}, "decimated_rate = 60000.0"),
        ({"tach_duty": 1.0}, "0 < duty < 1"),
        ({"model": "xdof"}, "model = 'xdof'"),
        ({"seed": -1}, "seed = -1"),
    ],
)
def test_run_settings_name_the_field_and_what_is_allowed(values, fragment):
    with pytest.raises(SettingsError, match="invalid run settings") as err:
        RunSettings.make(**values)
    assert fragment in str(err.value)


def test_the_bounds_are_the_same_for_simulate_and_sweeps(tmp_path, capsys):
    assert main(["simulate", "--sample-rate", "50", "--duration", "0.05"]) == 2
    assert "sample_rate = 50.0" in capsys.readouterr().err
    spec = tmp_path / "s.yaml"
    spec.write_text(yaml.safe_dump({"run": {"sample_rate_hz": 50.0}}))
    assert main(["sweep", str(spec), "--out", str(tmp_path / "d"), "--serial"]) == 2
    assert "sample_rate = 50.0" in capsys.readouterr().err


@pytest.fixture
def strain_gauge(monkeypatch):
    """The recipe of docs/architecture.md: a new sensor channel, touching only the sensor model
    and the registry."""
    registry.register(registry.Channel("shaft_strain", "1", "sensor", "strain gauge on the pinion shaft",
                                       topic="sensors/strain", view="strain", dataset=True))  # fmt: skip
    real = SensorSuite.process

    def process(self, block, k0, **kw):
        out = real(self, block, k0, **kw)
        out["shaft_strain"] = 1e-3 * block["pinion_bearing_fy"] / 1e4
        return out

    monkeypatch.setattr(SensorSuite, "process", process)
    yield
    registry.unregister("shaft_strain")


def test_a_new_channel_reaches_bag_npz_and_sweep_index(tmp_path, capsys, strain_gauge):
    bag, npz = tmp_path / "run.mcap", tmp_path / "run.npz"
    assert main(["simulate", "--duration", "0.03", "--out", str(bag), "--json"]) == 0
    assert main(["simulate", "--duration", "0.03", "--out", str(npz), "--json"]) == 0
    capsys.readouterr()
    msgs = decoded(bag)["/gearbox/sensors/strain"]
    assert len(msgs) == 3
    assert list(msgs[0].channel_names) == ["shaft_strain"]
    assert list(msgs[0].channel_units) == ["1"]
    data = np.load(npz)
    assert data["shaft_strain"].size == 1536
    np.testing.assert_allclose(np.asarray(msgs[0].samples), data["shaft_strain"][:512], rtol=0, atol=0)
    assert json.loads(str(data["metadata"]))["units"]["shaft_strain"] == "1"
    spec = tmp_path / "s.yaml"
    spec.write_text(yaml.safe_dump({"axes": {"seed": [0, 1]}, "run": {"duration_s": 0.02}}))
    assert main(["sweep", str(spec), "--out", str(tmp_path / "d"), "--serial", "--json"]) == 0
    capsys.readouterr()
    import pandas as pd

    index = pd.read_parquet(tmp_path / "d" / "index.parquet")
    assert (index["status"] == "ok").all()
    assert (index["shaft_strain_rms"] > 0).all()
    run = np.load(tmp_path / "d" / index["file"].iloc[0])
    assert "shaft_strain" in run.files


def test_a_new_channel_reaches_the_ros_topic(strain_gauge, ii_b):
    rclpy = pytest.importorskip("rclpy")
    from geardyn_msgs.msg import SignalBlock
    from rclpy.qos import QoSProfile

    from geardyn_ros.ros.outputs import RosEncoder
    from geardyn_ros.ros.publisher import RosPublisherSink

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=97)
    try:
        node = rclpy.create_node("strain_test", namespace="/gearbox", context=ctx)
        got = []
        node.create_subscription(SignalBlock, "sensors/strain", got.append, 10)
        settings = RunSettings()
        sink = RosPublisherSink(node, RosEncoder(ii_b, settings), QoSProfile(depth=10))
        ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        for _ in range(50):  # discovery of our own subscription
            ex.spin_once(timeout_sec=0.02)
        Engine(ii_b, settings).run([sink], samples=2 * settings.block_samples)
        for _ in range(200):
            ex.spin_once(timeout_sec=0.02)
            if len(got) >= 2:
                break
        assert [list(m.channel_names) for m in got] == [["shaft_strain"]] * 2
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


def test_npz_and_csv_carry_every_channel_the_node_publishes(tmp_path, capsys):
    """simulate --out x.npz|x.csv: physics, sensors (probe voltages, housing acceleration, tach)
    and bookkeeping, with their units; the npz also the tachometer edges."""
    from geardyn_ros.ros.outputs import block_topics

    npz, csv = tmp_path / "run.npz", tmp_path / "run.csv"
    for out in (npz, csv):
        assert main(["simulate", "--duration", "0.02", "--out", str(out), "--json"]) == 0
    capsys.readouterr()
    published = {c for names in registry.topic_groups().values() for c in names}
    assert {"pinion_x_probe", "housing_acceleration", "pinion_tach"} <= published
    assert "sensors/probes" in block_topics()
    data = np.load(npz)
    assert published <= set(data.files)
    assert data["pinion_tach_edges"].ndim == 1
    units = json.loads(str(data["metadata"]))["units"]
    assert units["housing_acceleration"] == "m/s^2"
    assert units["gear_y_probe"] == "V"
    header = csv.read_text().splitlines()[0].split(",")
    for name in published:
        unit = registry.unit_of(name).replace("/", "_per_")
        assert f"{name}_{unit}" in header
    rows = np.loadtxt(csv, delimiter=",", skiprows=1)
    col = header.index("housing_acceleration_m_per_s^2")
    np.testing.assert_allclose(rows[:, col], data["housing_acceleration"], rtol=1e-9)


def test_statuses_carry_the_process_cpu_and_diagnostics_publish_it(ii_b, status_sink):
    from geardyn_ros.ros.messages import diagnostics

    sink = status_sink
    settings = RunSettings()
    Engine(ii_b, settings).run([sink], samples=30 * settings.block_samples, status_period=0.1)
    assert len(sink.seen) >= 3
    cpu = [st.cpu_percent for st in sink.seen[1:]]  # the first covers the time since the engine began
    assert all(np.isfinite(c) and c > 0 for c in cpu)  # an unpaced run is busy
    values = {kv.key: kv.value for kv in diagnostics(sink.seen[-1], name="x").status[0].values}
    assert float(values["process_cpu_percent"]) == pytest.approx(sink.seen[-1].cpu_percent, abs=0.05)


def test_a_paced_run_stages_publishers_before_the_due_instant_and_writes_the_rest_after(ii_b):
    """In a paced run a sink that publishes (``paced``) is staged right after its block is computed
    and written at the due instant; the other sinks get the block after it. The order is checked,
    not the times."""
    import threading

    from geardyn_ros.engine import Pacer

    events = []

    class Publisher:
        paced = True

        def open(self, run):
            pass

        def stage(self, blocks):
            events.append(("stage", [rb.index for rb in blocks]))

        def write(self, rb):
            events.append(("publish", rb.index))

        def close(self):
            pass

    class Recorder(Publisher):
        paced = False

        def write(self, rb):
            events.append(("record", rb.index))

    class Watch(Pacer):
        def wait(self, k, wake=None):
            events.append(("due", k))
            return super().wait(k, wake)

    settings = RunSettings(block_duration=0.002)
    pacer = Watch(settings.block_seconds, 4.0, stop=threading.Event())  # 4x real time: quick
    Engine(ii_b, settings).run([Recorder(), Publisher()], samples=3 * settings.block_samples, pacer=pacer)
    staged = [e for k in range(3) for e in (("stage", [k]), ("stage", [k]))]  # both sinks, one by one
    assert [e for e in events if e[0] == "stage"] == staged
    assert [e for e in events if e[0] != "stage"] == [
        e for k in range(3) for e in (("due", k), ("publish", k), ("record", k))]  # fmt: skip
    assert events.index(("due", 1)) > events.index(("stage", [1]))  # prepared before it is due
    assert 0.0 < pacer.lead <= MAX_LEAD * settings.block_seconds / 4.0 + 1e-12
    # unpaced: computed and staged BATCH_SECONDS at a time, every block staged before it is written
    from geardyn_ros.engine import BATCH_SECONDS

    events.clear()
    batch = round(BATCH_SECONDS / settings.block_seconds)
    Engine(ii_b, settings).run([Recorder()], samples=(batch + 2) * settings.block_samples)
    assert events == [("stage", list(range(batch))), *[("record", k) for k in range(batch)],
                      ("stage", [batch, batch + 1]), ("record", batch), ("record", batch + 1)]  # fmt: skip
    assert len(pacer.work_s) == 3


def test_collector_with_keep_holds_only_the_kept_blocks_and_their_edges():
    """A long run summarised by its tail (`geardyn simulate` without --out) keeps bounded memory: the
    tachometer edges of the blocks dropped go with them (they had piled up, ~0.7 MB/s)."""
    system = GearSystem.from_config(load_example("example_ii_b"))
    tail, whole = Collector(keep=3), Collector()
    Engine(system, RunSettings()).run([tail, whole], samples=512 * 20)
    assert len(tail.blocks) == 3
    assert [len(v) for v in tail.edges.values()] == [3, 3]
    kept = whole.tach_edges()["pinion"]
    t0 = tail.blocks[0].t0
    np.testing.assert_array_equal(tail.tach_edges()["pinion"], kept[kept >= t0 - 1e-12])


def test_blocks_computed_ahead_are_those_computed_just_in_time(ii_b, monkeypatch):
    """A paced run with a lookahead computes blocks ahead (in passes) while the operating point
    stands, and a change (two torque set-points, then a bearing defect) sends it back to the state
    before the first block not yet due to be computed. Every block is then the block computed just
    in time, one by one, with the same operating points and defect: channels (noise, filters,
    tachometer jitter) to rounding (as an unpaced run's passes), the records the same."""
    import threading

    from geardyn_ros.core.config import BearingFault
    from geardyn_ros.engine import Pacer, SetPoints

    system = _noisy(ii_b)
    settings = RunSettings(block_duration=0.01, seed=3)
    op0 = OperatingCondition.from_config(system.config)
    source = SetPoints(op0, block_seconds=settings.block_seconds)
    engine = Engine(system, settings, source)
    restores = []
    restore = Engine.restore
    monkeypatch.setattr(Engine, "restore", lambda self, state: (restores.append(state[0]), restore(self, state)))
    pacer = Pacer(settings.block_seconds, stop=threading.Event(), lookahead=0.05)
    fault = BearingFault(kind="outer_race", bearing="pinion", width_m=2e-4)

    pending = [(10, 1.2), (25, 0.9), (40, None)]  # (after block, torque factor or the defect)

    class Changing(Collector):
        """Keeps the blocks, and makes each change once the run has gone past its block with a
        block computed ahead that just in time would not be computed yet (so that some must be
        dropped, whatever the host's speed)."""

        computed = -1

        def stage(self, blocks):
            self.computed = blocks[-1].index

        def write(self, rb):
            super().write(rb)
            if not pending or rb.index < pending[0][0] or self.computed < rb.index + 2:
                return
            if pacer.committed(self.computed):
                return
            change = pending.pop(0)[1]
            if change is None:
                engine.set_bearing_faults((fault,))
            else:
                op = dataclasses.replace(op0, torque=change * op0.torque)
                source.set(op)
                engine.prepare(op)

    keep = Changing()
    engine.run([keep], samples=70 * settings.block_samples, pacer=pacer)
    assert not pending, "a change found no block computed ahead to drop"
    blocks = list(keep.blocks)
    assert len(blocks) == 70
    assert [b.sequence for b in blocks] == list(range(70))
    assert restores, "no block computed ahead was dropped"
    history = [{"block": k, **b.record.op.as_dict()} for k, b in enumerate(blocks)
               if k == 0 or b.record.op != blocks[k - 1].record.op]  # fmt: skip
    assert len(history) == 3  # both set-points came in
    with_fault = [k for k, b in enumerate(blocks) if any(f.get("kind") == "outer_race_defect" for f in b.record.faults)]
    assert with_fault
    assert with_fault == list(range(with_fault[0], 70))
    ref = Engine(system, settings, Schedule(op0, history=history))
    edges = keep.edges
    for k, b in enumerate(blocks):
        if k == with_fault[0]:
            ref.set_bearing_faults((fault,))
        a = ref.step()
        assert a.block.record == b.record, k
        for name, v in a.block.channels.items():
            np.testing.assert_allclose(b[name], v, rtol=0, atol=1e-9 * max(np.abs(v).max(), 1e-300),
                                       err_msg=f"{name}, block {k}")  # fmt: skip
        for shaft, t in a.tach_edges.items():
            np.testing.assert_allclose(edges[shaft][k], t, rtol=0, atol=1e-12)


def test_a_torque_step_after_a_block_was_computed_is_in_that_block_if_it_has_not_gone_out(ii_b):
    """A paced run at a standing point: a torque step that comes after the block due next was
    computed just in time, before it went out, is computed again into it; a set-point within
    stepper.NEARBY of the torque in force goes, as before, into the block after. The blocks are
    those of a run with the same set-points from those blocks on."""
    import threading

    from geardyn_ros.core.stepper import NEARBY
    from geardyn_ros.engine import Pacer, SetPoints

    class Slow(Pacer):
        """Blocks computed well before they go out, whatever the host's speed."""

        @property
        def lead(self):
            return 0.8 * self.t_block / self.rate  # 80 ms: room for a host stall before it is due

    settings = RunSettings(block_duration=0.01)
    op0 = OperatingCondition.from_config(ii_b.config)
    source = SetPoints(op0, block_seconds=settings.block_seconds)
    engine = Engine(ii_b, settings, source)
    pending = {5: 1.5, 15: 1.5 * (1 + 0.5 * NEARBY)}  # staged block -> torque factor

    class Stepping(Collector):
        def stage(self, blocks):
            factor = pending.pop(blocks[-1].index, None)
            if factor is not None:
                op = dataclasses.replace(op0, torque=factor * op0.torque)
                source.set(op)
                engine.prepare(op)

    keep = Stepping()
    engine.run([keep], samples=25 * settings.block_samples, pacer=Slow(settings.block_seconds, rate=0.1,
                                                                        stop=threading.Event()))  # fmt: skip
    blocks = list(keep.blocks)
    assert [b.sequence for b in blocks] == list(range(25))
    torques = [b.record.op.torque for b in blocks]
    assert torques[4] == torques[0] == op0.torque
    assert torques[5] == 1.5 * op0.torque  # the step: in the block that was computed before it
    assert torques[15] == torques[5]
    assert torques[16] == 1.5 * (1 + 0.5 * NEARBY) * op0.torque  # a small one: in the block after
    history = [{"block": k, **b.record.op.as_dict()} for k, b in enumerate(blocks)
               if k == 0 or b.record.op != blocks[k - 1].record.op]  # fmt: skip
    ref = Engine(ii_b, settings, Schedule(op0, history=history))
    for k, b in enumerate(blocks):
        a = ref.step()
        assert a.block.record == b.record, k
        for name, v in a.block.channels.items():
            np.testing.assert_allclose(b[name], v, rtol=0, atol=1e-9 * max(np.abs(v).max(), 1e-300),
                                       err_msg=f"{name}, block {k}")  # fmt: skip


@pytest.mark.parametrize("lookahead", [None, 0.0, 0.05], ids=["unpaced", "just-in-time", "ahead"])
def test_a_run_away_state_is_reported_unhealthy_raised_and_the_sinks_closed(ii_b, status_sink, lookahead):
    """Whichever way the blocks are computed (unpaced passes, paced one by one, or ahead), a state
    that runs away stops the run: the status sinks hear why (unhealthy), the error goes on to the
    caller, and every sink is closed with the blocks written before it."""
    import threading

    from geardyn_ros.core import DivergenceError
    from geardyn_ros.engine import Pacer

    settings = RunSettings(block_duration=0.005)
    engine = Engine(ii_b, settings)

    class Corrupting(Collector):
        closed = False

        def write(self, rb):
            super().write(rb)
            if rb.index == 2:  # the state the next computation starts from runs away
                engine.stepper._z_cs = engine.stepper._z_cs * 1e6

        def close(self):
            self.closed = True

    sink = Corrupting()
    pacer = None if lookahead is None else Pacer(settings.block_seconds, stop=threading.Event(),
                                                 lookahead=lookahead)  # fmt: skip
    with pytest.raises(DivergenceError, match="ran away"):
        engine.run([sink, status_sink], samples=40 * settings.block_samples, pacer=pacer, status_period=10.0)
    assert sink.closed
    assert 3 <= len(sink.blocks) < 40
    last = status_sink.seen[-1]
    assert not last.healthy
    assert "ran away" in last.message


def test_one_slow_pass_does_not_stop_the_blocks_ahead(ii_b):
    """The size of a pass ahead follows the cost of the last one; a pass inflated by a stall of
    the host (here: said to have cost 0.1 s a block) must not stop the blocks ahead for good."""
    import threading

    from geardyn_ros.engine import Pacer

    settings = RunSettings(block_duration=0.01)
    engine = Engine(ii_b, settings)
    pacer = Pacer(settings.block_seconds, stop=threading.Event(), lookahead=0.05)

    class Watch(Collector):
        written = -1
        stalled = False

        def __init__(self):
            super().__init__()
            self.ahead_after_stall: list[int] = []

        def stage(self, blocks):
            # just in time, the block computed is the one after the last written
            if self.stalled and blocks[-1].index > self.written + 1:
                self.ahead_after_stall.append(blocks[-1].index)

        def write(self, rb):
            super().write(rb)
            self.written = rb.index
            if rb.index == 5:
                engine._ahead_cost = 0.1
                self.stalled = True

    watch = Watch()
    engine.run([watch], samples=45 * settings.block_samples, pacer=pacer)
    assert watch.ahead_after_stall, "no block was computed ahead after the stall"


def test_a_torque_step_is_computed_at_once():
    """A block that is a torque step (``SetPoints.stepping``: no torque ramp, no profile) is computed
    at once, not at its due instant less the lead, and without waiting for a build: it has all the
    time to its due instant for the work of its step, which is several times a standing block's. A
    change that is not a step leaves the block to be computed just in time."""
    import threading
    import time

    from geardyn_ros.engine import Pacer, Profile, SetPoints

    pacer = Pacer(1.0, stop=threading.Event())  # 1 s blocks: a host's stall cannot change the answers
    pacer.work_s.extend([0.01] * 100)  # a lead of 16 ms
    k = 0
    while pacer.due(k) - time.monotonic() < 0.9:  # computed just in time 0.9 ... 1.9 s from now
        k += 1
    wake = threading.Event()
    assert pacer.wait_compute(k, wake, lambda: True) == 0.0
    assert time.monotonic() < pacer.due(k) - pacer.lead  # at once
    asked = []

    def controller():  # a speed set-point, then a torque step
        time.sleep(0.05)
        wake.set()
        time.sleep(0.05)
        asked.append("step")
        wake.set()

    threading.Thread(target=controller).start()
    assert pacer.wait_compute(k, wake, lambda: bool(asked)) == 0.0
    assert asked
    assert time.monotonic() < pacer.due(k) - pacer.lead  # at the step, before its time

    op = OperatingCondition(speed=300.0, torque=50.0)
    source = SetPoints(op, block_seconds=0.01)
    source.set(dataclasses.replace(op, torque=52.0))  # within 5 %: no step
    assert not source.stepping(op)
    source.set(dataclasses.replace(op, torque=60.0))
    assert source.stepping(op)
    assert not SetPoints(op, block_seconds=0.01, torque_ramp=100.0).stepping(dataclasses.replace(op, torque=10.0))
    source.play(Profile.ramp(300.0, 400.0, 1.0, 60.0), dataclasses.replace(op, torque=60.0))
    assert not source.stepping(op)  # a profile's blocks come as it says


def test_the_pacer_leads_by_the_longest_recent_work_and_takes_a_step_by_the_median():
    """The lead covers the longest recent block (1.5 times it, plus 1 ms, up to MAX_LEAD of a block);
    a step is computed again into a block already computed if a block of the median work would still
    go out on time: one slow block in a hundred does not hold every step back by a block."""
    import threading
    import time

    from geardyn_ros.engine import Pacer

    pacer = Pacer(1.0, stop=threading.Event())  # 1 s blocks: a host's stall cannot change the answers
    pacer.work_s.extend([0.01] * 99 + [0.2])
    assert pacer.lead == pytest.approx(1.5 * 0.2 + 1e-3)
    pacer.work_s.append(2.0)
    assert pacer.lead == pytest.approx(MAX_LEAD * 1.0)
    k = 0
    while pacer.due(k) - time.monotonic() < 0.5:  # a block due 0.5 ... 1.5 s from now
        k += 1
    assert pacer.typical_work == pytest.approx(0.01)
    assert pacer.in_time_for(k)  # by the median, not by 1.5 x the longest (3 s)
    pacer.work_s.extend([2.0] * 100)
    assert not pacer.in_time_for(k)
