"""The ROS 2 node, run as its own process and observed from this one (issue 3)."""

import contextlib
import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from geardyn_msgs.msg import GearboxState, SignalBlock, TachPulses  # noqa: E402
from geometry_msgs.msg import WrenchStamped  # noqa: E402
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from geardyn_ros.bag import Bag  # noqa: E402
from geardyn_ros.core import GearSystem, OperatingCondition, Stepper, load_example  # noqa: E402
from geardyn_ros.core.units import LBF_IN  # noqa: E402
from geardyn_ros.engine import simulate  # noqa: E402

pytestmark = pytest.mark.slow


@pytest.fixture
def ros(monkeypatch):
    """An rclpy context on a private DDS domain, discovery limited to this machine."""
    domain = 20 + (os.getpid() + int(time.time() * 1000)) % 80
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("observer", context=ctx)
    executor = _LazyExecutor(node, ctx)
    yield node, executor
    node.destroy_node()
    rclpy.shutdown(context=ctx)


class _LazyExecutor:
    """Adds the node to a fresh executor at the first spin, after the test made its
    subscriptions (a subscription made right after add_node can miss the wait set)."""

    def __init__(self, node, ctx):
        self.node, self.ctx, self.ex = node, ctx, None

    def spin_once(self, timeout_sec):
        if self.ex is None:
            self.ex = rclpy.executors.SingleThreadedExecutor(context=self.ctx)
            self.ex.add_node(self.node)
        self.ex.spin_once(timeout_sec=timeout_sec)


def start_node(*params: str, stderr=subprocess.PIPE, new_group: bool = False):
    args = [sys.executable, "-m", "geardyn_ros", "node", "--ros-args"]
    for p in params:
        args += ["-p", p]
    return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=stderr, text=True, env=os.environ.copy(),
                            start_new_session=new_group)  # fmt: skip


def spin_until(executor, cond, timeout):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        executor.spin_once(timeout_sec=0.02)
        if cond():
            return True
    return False


def collect(node, topics):
    got = {t: [] for t in topics}
    for topic, typ in topics.items():
        node.create_subscription(typ, topic, got[topic].append, 1000)
    return got


def test_every_block_of_every_topic_in_order(ros):
    node, ex = ros
    topics = {f"/gearbox/{t}": SignalBlock for t in ("probes", "bearing_forces", "mesh", "tach")}
    topics |= {"/gearbox/state": GearboxState, "/gearbox/tach/pinion_pulses": TachPulses}
    got = collect(node, topics)
    decimated = collect(
        node, {"/gearbox/joint_states": JointState, "/gearbox/gear_bearing/wrench": WrenchStamped}
    )
    proc = start_node("max_duration:=1.5", f"wait_for_subscribers:={len(topics) + len(decimated)}",
                      "decimated_rate:=1000.0")  # fmt: skip
    spin_until(ex, lambda: proc.poll() is not None, 40)
    spin_until(ex, lambda: False, 0.5)
    assert proc.wait(timeout=30) == 0
    for topic in topics:
        msgs = got[topic]
        assert len(msgs) == 150, (topic, len(msgs))
        if topic.endswith("_pulses"):
            continue
        assert [m.sequence for m in msgs] == list(range(150)), topic
        stamps = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in msgs])
        assert np.all(np.abs(np.diff(stamps) - 0.01) < 1 / 51200.0), topic
    for topic, msgs in decimated.items():  # 1 kHz, stamped on the 1 ms grid
        assert len(msgs) == 1500, (topic, len(msgs))
        t = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in msgs])
        assert np.all(np.abs(np.diff(t) - 1e-3) < 1 / 51200.0), topic
    mesh = got["/gearbox/mesh"][0]
    assert mesh.n_samples == 512
    assert list(mesh.channel_names) == ["dte", "mesh_normal_force", "mesh_friction_force", "mesh_back_force",
                                        "contact_state"]
    assert list(mesh.channel_units) == ["m", "N", "N", "N", "1"]
    pulses = sum(len(m.pulse_times) for m in got["/gearbox/tach/pinion_pulses"])
    assert pulses == pytest.approx(1.5 * 4875 / 60, abs=1.0)  # once per revolution


def _decode(msgs, channel):
    out = []
    for m in msgs:
        c = list(m.channel_names).index(channel)
        out.append(np.asarray(m.samples)[c * m.n_samples : (c + 1) * m.n_samples])
    return out


def test_samples_equal_offline_simulate(ros):
    node, ex = ros
    got = collect(node, {"/gearbox/mesh": SignalBlock, "/gearbox/probes": SignalBlock})
    proc = start_node("time_mode:=sim", "max_duration:=2.0", "wait_for_subscribers:=2")
    spin_until(ex, lambda: proc.poll() is not None, 30)
    spin_until(ex, lambda: False, 0.5)
    assert proc.wait(timeout=30) == 0
    cfg = load_example("example_ii_b")
    d = cfg.operating_point
    ref = simulate(GearSystem.from_config(cfg), OperatingCondition(speed=d.pinion_speed_rad_per_s,
                   torque=d.pinion_torque_n_m, oil_temp_c=d.oil_temperature_c), duration=2.0)  # fmt: skip
    assert len(got["/gearbox/mesh"]) == 200
    for topic, ch in (("/gearbox/mesh", "dte"), ("/gearbox/probes", "pinion_y")):
        for msg, samples in zip(got[topic], _decode(got[topic], ch), strict=True):
            k = msg.sequence * 512
            # equal but for rounding (10 ms blocks in the node, 1 s blocks offline)
            assert np.allclose(samples, ref[ch][k : k + 512], rtol=1e-9, atol=1e-18), (topic, msg.sequence)


def _set(node, ex, **values):
    cli = node.create_client(SetParameters, "/gearbox/gearbox/set_parameters")
    assert cli.wait_for_service(timeout_sec=10)
    params = []
    for name, v in values.items():
        pv = ParameterValue()
        if isinstance(v, str):
            pv.type, pv.string_value = ParameterType.PARAMETER_STRING, v
        else:
            pv.type, pv.double_value = ParameterType.PARAMETER_DOUBLE, float(v)
        params.append(Parameter(name=name, value=pv))
    fut = cli.call_async(SetParameters.Request(parameters=params))
    assert spin_until(ex, fut.done, 10)
    return fut.result().results[0]


def test_parameter_change_and_rejection(ros, tmp_path):
    node, ex = ros
    got = collect(node, {"/gearbox/mesh": SignalBlock, "/gearbox/state": GearboxState})
    bag = tmp_path / "run.mcap"
    proc = start_node("max_duration:=4.0", "wait_for_subscribers:=2", f"record:={bag}")
    assert spin_until(ex, lambda: len(got["/gearbox/mesh"]) > 20, 30)
    for bad, fragment in ((dict(pinion_speed=-5.0), "speed"), (dict(pinion_torque=float("nan")), "torque"),
                          (dict(friction_law="stribeck"), "friction_law"),
                          (dict(contact="stiff"), "contact = 'stiff' is not one of nonlinear, linear")):  # fmt: skip
        res = _set(node, ex, **bad)
        assert not res.successful
        assert fragment in res.reason
    n_before = len(got["/gearbox/mesh"])
    res = _set(node, ex, pinion_torque=700 * LBF_IN)
    assert res.successful
    spin_until(ex, lambda: proc.poll() is not None, 30)
    spin_until(ex, lambda: False, 0.5)
    assert proc.wait(timeout=30) == 0
    msgs = got["/gearbox/mesh"]
    assert [m.sequence for m in msgs] == list(range(msgs[0].sequence, msgs[0].sequence + len(msgs)))
    assert len(msgs) > n_before + 50  # kept publishing after the rejected values
    torques = [s.pinion_torque for s in got["/gearbox/state"]]
    assert torques[0] == pytest.approx(500 * LBF_IN)
    assert torques[-1] == pytest.approx(700 * LBF_IN)
    dte = _decode(msgs, "dte")
    assert np.mean(dte[-1]) > 1.2 * np.mean(dte[0])  # the new, heavier-loaded steady state
    # The transient is the model's own: replay offline what was in force, block by block (the
    # recording's history). The new torque took effect at once: as an interim point (the stiffness
    # and friction of the load before) while the builder made the new point, which followed.
    switch = next(s.sequence for s in got["/gearbox/state"] if s.pinion_torque > 600 * LBF_IN)
    history = Bag(bag).info().geardyn()["operating_points"]
    changes = {e["block"]: OperatingCondition.from_dict(e) for e in history}
    op1, new = changes[0], dataclasses.replace(changes[0], torque=700 * LBF_IN)
    cfg = load_example("example_ii_b")
    full = switch  # the block from which the new point is in force
    if changes[switch] != new:  # (unless the build came within the block's slack)
        assert changes[switch] == dataclasses.replace(new, stiffness_torque=op1.torque)
        full = min(k for k in changes if k > switch)
        assert changes[full] == new
    st = Stepper(GearSystem.from_config(cfg), op1)
    offline = {}
    for k in range(full + 20):
        if k in changes and k:
            st.set_operating_point(changes[k])
        offline[k] = st.advance(512)["dte"]
    by_seq = dict(zip((m.sequence for m in msgs), dte, strict=True))
    for k in range(switch - 2, full + 20):
        assert np.allclose(by_seq[k], offline[k], rtol=1e-10, atol=1e-18), k
    # ... and a real transient that dies out once the new point is in force: 51200 / 2275 =
    # 2048 / 91, so the new steady state repeats every 2048 samples.
    x = np.concatenate([by_seq[k] for k in range(full, full + 20)])
    transient = x[:2048] - x[8192:10240]
    jump = x[8192:].mean() - np.concatenate([by_seq[k] for k in range(switch - 2, switch)]).mean()
    assert np.abs(transient[:50]).max() > 0.1 * jump
    assert np.abs(transient[-200:]).max() < 1e-3 * np.abs(transient[:50]).max()


def test_services(ros):
    node, ex = ros
    proc = start_node("max_duration:=60.0")  # still running when SIGINT comes, however slow the host
    try:
        for name in ("get_config", "reset"):
            cli = node.create_client(Trigger, f"/gearbox/{name}")
            assert cli.wait_for_service(timeout_sec=15)
            fut = cli.call_async(Trigger.Request())
            assert spin_until(ex, fut.done, 10)
            assert fut.result().success
            if name == "get_config":
                cfg = json.loads(fut.result().message)
                assert cfg["configuration"]["name"] == "example_ii_b"
                assert cfg["parameters"]["sample_rate"] == 51200.0
    finally:
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=10) == 0


@pytest.mark.parametrize(("sig", "to"), [(signal.SIGINT, "node"), (signal.SIGTERM, "node"), (signal.SIGINT, "group")])
def test_clean_shutdown_on_signals(ros, sig, to):
    """The node ends cleanly on SIGINT or SIGTERM, also on a Ctrl-C at a terminal, which reaches
    its whole process group: its builders, too, which once each printed a KeyboardInterrupt."""
    node, ex = ros
    got = collect(node, {"/gearbox/state": GearboxState})
    proc = start_node(new_group=to == "group")
    assert spin_until(ex, lambda: len(got["/gearbox/state"]) > 5, 30)
    if to == "group":
        os.killpg(proc.pid, sig)
    else:
        proc.send_signal(sig)
    _out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    assert "Traceback" not in err


def test_bad_startup_parameter_is_rejected(ros):
    proc = start_node("model:=xdof")
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 2
    assert "model" in err
    assert "xdof" in err
    for bad, words in (("lookahead:=2.0", ("lookahead = 2.0", "0 to 1 s")),
                       ("lookahead:=0", ("'lookahead'", "INTEGER", "DOUBLE", "0.0"))):  # fmt: skip
        proc = start_node(bad)
        _, err = proc.communicate(timeout=30)
        assert proc.returncode == 2
        assert all(w in err for w in words), err
        assert "Traceback" not in err


_SLOW_SUBSCRIBER = """
import sys, time
import rclpy
from geardyn_msgs.msg import SignalBlock
rclpy.init()
node = rclpy.create_node("slow_subscriber")
got = []
node.create_subscription(SignalBlock, "/gearbox/mesh", lambda m: got.append(m.sequence), 1000)
while not got:
    rclpy.spin_once(node, timeout_sec=0.05)
print("first", flush=True)
last = time.monotonic()
while time.monotonic() - last < 3.0:
    n = len(got)
    rclpy.spin_once(node, timeout_sec=0.05)
    if len(got) > n:
        last = time.monotonic()
print(len(got), len(set(got)), flush=True)
"""


def test_sim_time_waits_for_a_reliable_subscriber_that_falls_behind(ros):
    """As fast as it goes, the node outruns a subscriber: here one stopped for a second (SIGSTOP)
    a few blocks in. It waits for its acknowledgements instead of overwriting what it has not
    read, so the subscriber gets every block."""
    sub = subprocess.Popen([sys.executable, "-c", _SLOW_SUBSCRIBER], stdout=subprocess.PIPE, text=True,
                           env=os.environ.copy())  # fmt: skip
    proc = start_node("time_mode:=sim", "max_duration:=10.0", "wait_for_subscribers:=1")
    try:
        assert sub.stdout.readline().strip() == "first"
        os.kill(sub.pid, signal.SIGSTOP)
        time.sleep(1.0)  # the node, alone, would run all of its 10 s of simulated time meanwhile
        os.kill(sub.pid, signal.SIGCONT)
        assert proc.wait(timeout=60) == 0
        count, distinct = map(int, sub.stdout.readline().split())
    finally:
        for p in (proc, sub):
            if p.poll() is None:
                os.kill(p.pid, signal.SIGCONT)
                p.kill()
    assert (count, distinct) == (1000, 1000)


def test_sim_time_shortens_the_fastdds_heartbeat():
    """A reliable subscriber's acknowledgements come with Fast DDS's heartbeats (every 3 s by
    default): in simulated time the node's writers heartbeat every 10 ms, through its profile,
    when the command line asks for simulated time."""
    import xml.etree.ElementTree as ET

    from geardyn_ros.ros.node import SIM_TIME_FASTDDS_PROFILE, _sim_time_asked

    ns = {"dds": "http://www.eprosima.com"}
    root = ET.parse(SIM_TIME_FASTDDS_PROFILE).getroot()
    writer = root.find("dds:profiles/dds:data_writer", ns)
    assert writer.get("is_default_profile") == "true"
    period = writer.find("dds:times/dds:heartbeat_period", ns)
    assert (period.find("dds:sec", ns).text, period.find("dds:nanosec", ns).text) == ("0", "10000000")
    assert _sim_time_asked(["geardyn", "--ros-args", "-p", "max_duration:=1", "-p", "time_mode:=sim"])
    assert _sim_time_asked(["geardyn", "--ros-args", "--param", "time_mode:=sim"])
    assert not _sim_time_asked(["geardyn", "--ros-args", "-p", "time_mode:=realtime"])
    assert not _sim_time_asked(["geardyn"])


def test_sim_time_publishes_clock_and_commands_ramp(ros):
    """Simulated-time mode: /clock advances with the block stamps; a torque command on
    cmd/torque is followed at the configured ramp rate."""
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64

    node, ex = ros
    got = collect(node, {"/clock": Clock, "/gearbox/state": GearboxState})
    pub = node.create_publisher(Float64, "/gearbox/cmd/torque", 10)
    proc = start_node("time_mode:=sim", "rate_factor:=1.0", "max_duration:=3.0", "torque_ramp:=100.0",
                      "wait_for_subscribers:=2")  # fmt: skip
    assert spin_until(ex, lambda: len(got["/gearbox/state"]) > 30, 30)
    last = [0.0]

    def command_sent_and_done():  # a rig controller repeats its set-point
        if time.monotonic() - last[0] > 0.2:
            pub.publish(Float64(data=90.0))
            last[0] = time.monotonic()
        return proc.poll() is not None

    spin_until(ex, command_sent_and_done, 30)
    spin_until(ex, lambda: False, 0.3)
    assert proc.wait(timeout=30) == 0
    clocks = np.array([c.clock.sec + c.clock.nanosec * 1e-9 for c in got["/clock"]])
    assert np.allclose(np.diff(clocks), 0.01, atol=1e-9)
    states = got["/gearbox/state"]
    stamps = {s.sequence: s.header.stamp.sec + s.header.stamp.nanosec * 1e-9 for s in states}
    assert all(abs(stamps[s.sequence] - s.sequence * 0.01) < 1e-9 for s in states)
    torques = np.array([s.pinion_torque for s in states])
    steps = np.diff(torques)
    assert steps.max() == pytest.approx(100.0 * 0.01, rel=1e-6)  # 100 N m/s in 10 ms blocks
    assert torques[-1] == pytest.approx(90.0)


def test_fault_set_while_running(ros):
    """Issue 7: a gear eccentricity switched on through a parameter appears in the ground truth
    from the next block on; a bad size is rejected with its reason."""
    from geardyn_msgs.msg import GroundTruth

    node, ex = ros
    got = collect(node, {"/gearbox/truth": GroundTruth})
    proc = start_node("max_duration:=3.0", "wait_for_subscribers:=1")
    assert spin_until(ex, lambda: len(got["/gearbox/truth"]) > 20, 30)
    assert all(len(t.faults) == 0 for t in got["/gearbox/truth"])
    res = _set(node, ex, pinion_eccentricity=5e-3)  # 5 mm: outside 0 to 1 mm
    assert not res.successful
    assert "pinion_eccentricity_m" in res.reason
    res = _set(node, ex, pinion_eccentricity=10e-6)
    assert res.successful, res.reason
    n0 = len(got["/gearbox/truth"])
    assert spin_until(ex, lambda: any(t.faults for t in got["/gearbox/truth"][n0:]), 10)
    fault = next(t.faults[0] for t in got["/gearbox/truth"][n0:] if t.faults)
    assert (fault.kind, fault.gear, fault.tooth, fault.size, fault.size_unit) == (
        "eccentricity",
        "pinion",
        -1,
        10e-6,
        "m",
    )
    # a tooth fault through the tooth_faults parameter (YAML); a tooth the gear does not have is refused
    res = _set(node, ex, tooth_faults="[{kind: root_crack, gear: pinion, tooth: 99, crack_depth_m: 0.001}]")
    assert not res.successful
    assert "tooth = 99" in res.reason
    assert "0 to 27" in res.reason
    res = _set(node, ex, tooth_faults="[{kind: root_crack, gear: pinion, tooth: 3, crack_depth_m: -0.001}]")
    assert not res.successful
    assert "crack_depth_m" in res.reason
    res = _set(node, ex, tooth_faults="[{kind: root_crack, gear: pinion, tooth: 3, crack_depth_m: 0.001}]")
    assert res.successful, res.reason
    n0 = len(got["/gearbox/truth"])
    assert spin_until(ex, lambda: any(len(t.faults) == 2 for t in got["/gearbox/truth"][n0:]), 10)
    crack = next(t.faults[1] for t in got["/gearbox/truth"][n0:] if len(t.faults) == 2)
    assert (crack.kind, crack.gear, crack.tooth, crack.size, crack.size_unit) == (
        "root_crack",
        "pinion",
        3,
        0.001,
        "m",
    )
    # issue 17: a bearing defect through bearing_faults; one wider than the race is refused
    res = _set(node, ex, bearing_faults="[{kind: outer_race, bearing: pinion, width_m: 0.05}]")
    assert not res.successful
    assert "width_m = 0.05 is wider than the pinion bearing allows" in res.reason
    res = _set(node, ex, bearing_faults="[{kind: outer_race, bearing: pinion, width_m: 0.0005}]")
    assert res.successful, res.reason
    n0 = len(got["/gearbox/truth"])
    assert spin_until(ex, lambda: any(len(t.faults) == 3 for t in got["/gearbox/truth"][n0:]), 10)
    spall = next(t.faults[2] for t in got["/gearbox/truth"][n0:] if len(t.faults) == 3)
    assert (spall.kind, spall.gear, spall.tooth, spall.size) == ("outer_race_defect", "pinion", -1, 0.0005)
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=20)


def test_node_plays_a_profile_and_equals_the_offline_run(tmp_path):
    """Issue 14: the `profile` parameter drives the node's blocks; its recording equals
    `geardyn simulate --profile` message for message (the real-time factor aside); a bad
    profile is refused at start-up with the file, line and value."""
    from bagtools import decoded

    from geardyn_ros.cli import main

    profile = tmp_path / "p.csv"
    profile.write_text("time_s,speed_rpm,torque_n_m\n0,3000,40\n0.2,3600,40\n0.3,3600,60\n")
    bag, offline = tmp_path / "node.mcap", tmp_path / "offline.mcap"
    proc = start_node(f"profile:={profile}", "time_mode:=sim", "max_duration:=0.3", f"record:={bag}")
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert main(["simulate", "--profile", str(profile), "--out", str(offline), "--json"]) == 0
    node, off = decoded(bag), decoded(offline)
    speeds = [s.pinion_speed for s in node["/gearbox/state"]]
    assert len(speeds) == 30
    assert speeds[0] == pytest.approx((3000 + 15) * np.pi / 30)  # the first block's mean
    assert speeds[-1] == pytest.approx(3600 * np.pi / 30)
    for topic, msgs in off.items():
        assert node[topic] == msgs, topic
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,speed_rpm,torque_n_m\n0,3000,40\n0.2,-1,40\n")
    proc = start_node(f"profile:={bad}", "time_mode:=sim", "max_duration:=0.1")
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 2
    assert f"{bad} line 3: speed = -0.10472 rad/s" in err


def test_scheduling_parameters_are_checked_and_applied(ros, monkeypatch):
    """cpu_affinity must name a CPU this process may use; realtime_priority is refused, with the
    reason, where the OS does not permit SCHED_FIFO; where it does, the node runs with both."""
    from geardyn_ros.core import ConfigError
    from geardyn_ros.ros import node as node_module

    proc = start_node("cpu_affinity:=999")
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 2
    assert "cpu_affinity = 999" in err
    with pytest.raises(ConfigError, match=r"realtime_priority = 100 is not allowed; allowed: -1 \(in real "
                       r"time, 50 where permitted\), 0 \(the normal scheduler\) or 1 to 99"):  # fmt: skip
        node_module._check_scheduling(-1, 100)
    with pytest.raises(ConfigError, match="realtime_priority = -2 is not allowed"):
        node_module._check_scheduling(-1, -2)

    def refused(*_):
        raise PermissionError(1, "Operation not permitted")

    with monkeypatch.context() as m:
        m.setattr(node_module.os, "sched_setscheduler", refused)
        with pytest.raises(ConfigError, match="realtime_priority = 10 is not permitted here"):
            node_module._check_scheduling(-1, 10)
        # the default (-1) falls back to the normal scheduler, and says why
        priority, said = node_module._stepping_priority(-1, realtime=True)
        assert priority == 0
        assert "SCHED_FIFO (realtime_priority -1 tries 50) is not permitted here" in said
    assert node_module._stepping_priority(-1, realtime=False) == (0, "")  # simulated time: never
    assert node_module._stepping_priority(0, realtime=True) == (0, "")
    assert node_module._stepping_priority(7, realtime=False)[0] == 7
    try:
        node_module._check_scheduling(min(os.sched_getaffinity(0)), 10)
    except ConfigError:
        pytest.skip("SCHED_FIFO is not permitted on this machine")
    cpu = min(os.sched_getaffinity(0))
    proc = start_node(f"cpu_affinity:={cpu}", "realtime_priority:=10", "max_duration:=0.3")
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err


def _policies(pid: int) -> dict[int, tuple[int, int]]:
    """(policy without flags, priority) of every thread of process ``pid`` and of its descendants."""
    out = {}
    for task in Path(f"/proc/{pid}/task").glob("*"):
        with contextlib.suppress(OSError):
            out[int(task.name)] = (os.sched_getscheduler(int(task.name)) & ~os.SCHED_RESET_ON_FORK,
                                   os.sched_getparam(int(task.name)).sched_priority)  # fmt: skip
        with contextlib.suppress(OSError):
            for child in (task / "children").read_text().split():
                out.update(_policies(int(child)))
    return out


def test_stepping_thread_under_sched_fifo_by_default_and_nothing_else(tmp_path, monkeypatch):
    """At the defaults in real time the stepping thread, and no other thread of the node or of its
    helper processes (the bag writer, the builders), runs under SCHED_FIFO, at 50, where the OS
    permits it; what that thread starts gets the normal scheduler."""
    import threading

    from geardyn_ros.core import ConfigError
    from geardyn_ros.ros import node as node_module

    try:
        node_module._check_scheduling(-1, node_module.AUTO_PRIORITY)
    except ConfigError:
        pytest.skip("SCHED_FIFO is not permitted on this machine")
    started: list[int] = []

    def stepping() -> None:
        node_module._schedule_this_thread(-1, 10)
        started.append(os.sched_getscheduler(0) & ~os.SCHED_RESET_ON_FORK)
        t = threading.Thread(target=lambda: started.append(os.sched_getscheduler(0)))
        t.start()
        t.join()
        probe = subprocess.run([sys.executable, "-c", "import os; print(os.sched_getscheduler(0))"],
                               capture_output=True, text=True, check=True)  # fmt: skip
        started.append(int(probe.stdout))

    t = threading.Thread(target=stepping)
    t.start()
    t.join()
    assert started == [os.SCHED_FIFO, os.SCHED_OTHER, os.SCHED_OTHER]

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")  # no other test's node meets this one
    proc = start_node(f"record:={tmp_path / 'run.mcap'}", "max_duration:=3.0")
    seen: dict[int, tuple[int, int]] = {}
    while proc.poll() is None:
        seen.update(_policies(proc.pid))
        time.sleep(0.05)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert "stepping thread under SCHED_FIFO at priority 50" in err
    fifo = [tid for tid, (policy, _) in seen.items() if policy == os.SCHED_FIFO]
    assert len(fifo) == 1, seen
    assert seen[fifo[0]][1] == node_module.AUTO_PRIORITY
    assert len(seen) > 20  # the node's threads and its helpers' were seen
