"""The geardyn ROS 2 node: the stepper in real (or simulated) time, publishing virtual sensors.

Topics (relative to the node's namespace, default ``/gearbox``):

* ``probes``, ``bearing_forces``, ``mesh``, ``tach`` - geardyn_msgs/SignalBlock, one per block
* ``tach/pinion_pulses``, ``tach/gear_pulses`` - geardyn_msgs/TachPulses
* ``joint_states`` - sensor_msgs/JointState, ``pinion_bearing/wrench``, ``gear_bearing/wrench``
  - geometry_msgs/WrenchStamped, decimated (``decimated_rate``, default 100 Hz)
* ``state`` - geardyn_msgs/GearboxState, one per block; ``/diagnostics`` at 1 Hz
* subscribed: ``cmd/speed`` [rad/s] and ``cmd/torque`` [N m] (std_msgs/Float64)
* services: ``reset`` and ``get_config`` (std_srvs/Trigger)

The node declares its parameters, wires the sinks (ROS publishers, and optionally the bag and
Rerun) to the engine and paces it: one worker thread runs the engine's block loop on an absolute
schedule; the executor (parameters, commands, services) runs in the main thread and hands new
set-points to the engine's source. Parameter checks that need the model run on a copy of the
gear system of their own, never on the one the worker steps.
"""

from __future__ import annotations

import dataclasses
import gc
import itertools
import json
import os
import signal
import sys
import threading
import time
from pathlib import Path

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from .. import __version__
from ..bag import ProcessBagWriter, QosSpec
from ..core import (
    EXAMPLES,
    ConfigError,
    DivergenceError,
    GearSystem,
    OperatingCondition,
    Stepper,
    load_config,
    load_example,
)
from ..core.bearing_stage import BearingStage
from ..core.config import parse_bearing_faults, parse_tooth_faults
from ..core.stepper import check_operating_point
from ..engine import (
    DECIMATED_RATE_HZ,
    Engine,
    Pacer,
    Profile,
    RunSettings,
    SetPoints,
    block_count,
    default_build_threads,
)
from ..engine.prebuild import ProcessBuilder
from ..viz.targets import DECIMATIONS, TARGETS, parse_target
from .outputs import OutputSettings, RosEncoder
from .publisher import RosPublisherSink
from .recording import BagSink, run_metadata

__all__ = ["GearboxNode", "main"]

_RECORDED_SETTINGS = (
    "config_file", "example", "model", "sample_rate", "block_duration", "frame_id", "decimated_rate",
    "tach_pulses_per_rev", "tach_duty", "time_mode", "rate_factor", "max_duration", "seed",
    "speed_ramp", "torque_ramp", "qos_depth", "qos_reliability",
)  # fmt: skip
_RUNTIME = ("pinion_speed", "pinion_torque", "oil_temperature", "mu", "friction_law", "pinion_eccentricity",
            "gear_eccentricity", "tooth_faults", "contact")  # fmt: skip
_STARTUP = {
    "config_file": ("", "gearbox YAML file (empty: use `example`)"),
    "example": ("example_ii_b", f"built-in example: {', '.join(EXAMPLES)}"),
    "model": ("mdof", "mdof (6-DOF) or sdof"),
    "sample_rate": (51200.0, "output sample rate [Hz]"),
    "block_duration": (0.01, "block length [s]"),
    "frame_id": ("gearbox_loa", "frame of vector channels (x along the LOA)"),
    "qos_depth": (10, "publisher history depth"),
    "qos_reliability": ("reliable", "reliable or best_effort"),
    "decimated_rate": (DECIMATED_RATE_HZ, "rate of JointState / WrenchStamped [Hz]"),
    "tach_pulses_per_rev": (1, "tachometer pulses per shaft revolution"),
    "tach_duty": (0.1, "fraction of a pulse period the TTL signal is high"),
    "time_mode": ("realtime", "realtime (wall clock) or sim (publish /clock)"),
    "rate_factor": (0.0, "sim mode: simulated s per wall s (0: as fast as possible)"),
    "max_duration": (0.0, "stop after this much simulated time [s] (0: run until shut down)"),
    "lookahead": (0.0, "paced: while the operating point stands, compute this much time of blocks "
                  "ahead [s], recomputed from a change on (0: every block just in time)"),
    "seed": (0, "seed of the sensors' noise (same seed, same data)"),
    "wait_for_subscribers": (0, "start once the node's topics have this many subscriptions in total"),
    "speed_ramp": (0.0, "max rate of change of the speed set-point [rad/s^2] (0: step)"),
    "torque_ramp": (0.0, "max rate of change of the torque set-point [N m/s] (0: step)"),
    "record": ("", "record every published topic to this .mcap file (empty: no recording)"),
    "record_compression": ("zstd", "chunk compression of the recording: zstd, lz4 or none"),
    "record_split_size": (0.0, "start a new bag file every this many MB (0: never)"),
    "record_split_duration": (0.0, "start a new bag file every this many s (0: never)"),
    "rerun": ("", "log to Rerun: spawn, connect[:URL], serve[:HOST:PORT] or FILE.rrd (empty: off)"),
    "rerun_rate": (1000.0, "Rerun time-series decimation buckets per second [Hz]"),
    "rerun_decimation": ("minmax", "Rerun decimation: minmax, stride or none"),
    "prebuild": (True, "realtime: build new operating points' discretisations in a second process; "
                 "the current point holds until they are ready, so blocks stay on time"),
    "cpu_affinity": (-1, "pin the stepping thread to this CPU (-1: no pinning)"),
    "realtime_priority": (-1, "run the stepping thread under SCHED_FIFO at this priority, 1 to 99, "
                          "refused where the OS does not permit it (CAP_SYS_NICE or an rtprio limit); "
                          "0: the normal scheduler; -1: in real time, 50 where permitted, else the "
                          "normal scheduler (the log says which)"),
}


_SWITCH_INTERVAL_S = 5e-4
# in simulated time, Fast DDS heartbeats every 10 ms, unless the user gives a profile of their own
SIM_TIME_FASTDDS_PROFILE = Path(__file__).with_name("fastdds_sim_time.xml")
_FASTDDS_PROFILE_VARS = ("FASTDDS_DEFAULT_PROFILES_FILE", "FASTRTPS_DEFAULT_PROFILES_FILE")

_RUN_SETTINGS = ("sample_rate", "block_duration", "decimated_rate", "tach_pulses_per_rev", "tach_duty",
                 "seed", "model")  # fmt: skip


class GearboxNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("gearbox", **kwargs)
        for name, (default, text) in _STARTUP.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=text, read_only=True))
        p = {name: self.get_parameter(name).value for name in _STARTUP}
        self._check_startup(p)
        self.p = p
        self._priority, scheduling = _stepping_priority(p["realtime_priority"], p["time_mode"] == "realtime")
        if scheduling:  # a fallback from SCHED_FIFO is a warning, as ros2_control's is
            (self.get_logger().info if self._priority else self.get_logger().warning)(scheduling)
        self.settings = RunSettings.make(origin="node parameters", **{k: p[k] for k in _RUN_SETTINGS})
        cfg = load_config(p["config_file"]) if p["config_file"] else load_example(p["example"])
        self.system = GearSystem.from_config(cfg)
        self._checker = GearSystem.from_config(cfg)  # parameter checks (executor thread) use this copy
        d = cfg.operating_point
        runtime = {
            "pinion_speed": (d.pinion_speed_rad_per_s, "pinion speed [rad/s]"),
            "pinion_torque": (d.pinion_torque_n_m, "pinion input torque [N m]"),
            "oil_temperature": (d.oil_temperature_c, "oil temperature [degC]"),
            "mu": (-1.0, "Coulomb coefficient; -1: from friction_law"),
            "friction_law": (cfg.friction.law, "none, constant or benedict_kelley"),
            "pinion_eccentricity": (-1.0, "pinion eccentricity [m] (a run-time fault); -1: as configured"),
            "gear_eccentricity": (-1.0, "gear eccentricity [m]; -1: as configured"),
            "tooth_faults": ("configured", "tooth faults as a YAML list, e.g. "
                             "[{kind: root_crack, gear: pinion, tooth: 3, crack_depth_m: 0.001}]; "
                             "[] none; 'configured': as in the configuration"),
            "contact": (cfg.pair.contact, "nonlinear (unilateral contact with backlash: teeth separate, "
                        "coast flanks strike) or linear (the paper's LTV model)"),
        }  # fmt: skip
        for name, (default, text) in runtime.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=text))
        self.declare_parameter("profile", "", ParameterDescriptor(
            description="play an operating-point profile (CSV or YAML: time_s, speed_rpm or speed_rad_per_s, "
            "torque_n_m[, oil_temperature_c]) from the next block; empty: the set-points"))  # fmt: skip
        self.declare_parameter("bearing_faults", "configured", ParameterDescriptor(
            description="rolling-element bearing defects as a YAML list, e.g. [{kind: outer_race, bearing: "
            "pinion, width_m: 0.0005, depth_m: 0.0001}] (kinds outer_race, inner_race, rolling_element); "
            "[] none; 'configured': as in the configuration"))  # fmt: skip
        bearing_faults = self._bearing_faults(self.get_parameter("bearing_faults").value)
        self._faults_text: tuple[str, tuple | None] = ("configured", None)
        op = self._op_from({n: self.get_parameter(n).value for n in _RUNTIME})
        check_operating_point(self._checker, op)
        n = self.settings.block_samples
        profile = self.get_parameter("profile").value
        profile = self._load_profile(profile, op) if profile else None
        start = op if profile is None else profile.block(op, 0.0, self.settings.block_seconds)
        self.setpoints = SetPoints(start, block_seconds=self.settings.block_seconds,
                                   speed_ramp=p["speed_ramp"], torque_ramp=p["torque_ramp"])  # fmt: skip
        if profile is not None:  # from block 0, as `geardyn simulate --profile` runs it
            self.setpoints.play(profile, op)
        # Load the compiled kernels now, not in the first real-time block (a switch of operating
        # point too: it has kernels of its own).
        warm = Stepper(self.system, start, sample_rate=self.settings.sample_rate)
        block = warm.advance(n)
        BearingStage(self.system, self.settings.sample_rate).warm(block)
        warm.set_operating_point(dataclasses.replace(start, speed=1.01 * start.speed))
        warm.advance(n)
        warm.warm()  # and those of a contact change
        sim = p["time_mode"] == "sim"
        self.builder = ProcessBuilder(cfg) if p["prebuild"] and not sim else None
        # in simulated time, as fast as it goes, the points of a moving profile are built ahead in threads
        threads = default_build_threads() if sim and p["rate_factor"] == 0 else 0
        self.engine = Engine(self.system, self.settings, self.setpoints, builder=self.builder,
                             build_threads=threads)  # fmt: skip
        self.engine.sensors.warm(block)
        if bearing_faults is not None:
            self.engine.set_bearing_faults(bearing_faults)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        best_effort = p["qos_reliability"] == "best_effort"
        qos = QoSProfile(
            depth=p["qos_depth"],
            reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        )
        outputs = OutputSettings(frame_id=p["frame_id"], clock=sim,
                                 diagnostics_name=f"{self.get_name()}: virtual gearbox")
        encoder = RosEncoder(self.system, self.settings, outputs)  # fmt: skip
        self.publisher = RosPublisherSink(self, encoder, qos)
        bag_qos = QosSpec(reliability=p["qos_reliability"], depth=p["qos_depth"])
        self.recorder = self._make_recorder(encoder, bag_qos) if p["record"] else None
        self.viz = self._make_viz() if p["rerun"] else None
        self.create_subscription(Float64, "cmd/speed", lambda m: self._command("pinion_speed", m.data), 10)
        self.create_subscription(Float64, "cmd/torque", lambda m: self._command("pinion_torque", m.data), 10)
        self.create_service(Trigger, "reset", self._on_reset)
        self.create_service(Trigger, "get_config", self._on_get_config)

        self.healthy = True
        self._stop = threading.Event()
        self.finished = threading.Event()
        self._worker = threading.Thread(target=self._run, name="geardyn-stepper", daemon=True)

    # ---- validation ---------------------------------------------------------------------------
    @staticmethod
    def _check_startup(p: dict) -> None:
        """The node's own parameters (the run settings are checked by RunSettings)."""
        checks = [
            ("qos_depth", 1 <= p["qos_depth"] <= 10000, "1 to 10000"),
            ("qos_reliability", p["qos_reliability"] in ("reliable", "best_effort"),
             "reliable or best_effort"),
            ("time_mode", p["time_mode"] in ("realtime", "sim"), "realtime or sim"),
            ("rate_factor", p["rate_factor"] >= 0.0, ">= 0"),
            ("max_duration", p["max_duration"] >= 0.0, ">= 0"),
            ("lookahead", 0.0 <= p["lookahead"] <= 1.0, "0 to 1 s"),
            ("wait_for_subscribers", 0 <= p["wait_for_subscribers"] <= 1000, "0 to 1000"),
            ("speed_ramp", p["speed_ramp"] >= 0.0, ">= 0"),
            ("torque_ramp", p["torque_ramp"] >= 0.0, ">= 0"),
            ("record", not p["record"] or p["record"].endswith(".mcap"), "empty, or a path ending in .mcap"),
            ("record_compression", p["record_compression"] in ("zstd", "lz4", "none"), "zstd, lz4 or none"),
            ("record_split_size", p["record_split_size"] == 0 or p["record_split_size"] >= 0.1,
             "0, or >= 0.1 MB"),
            ("record_split_duration", p["record_split_duration"] >= 0.0, ">= 0"),
            ("rerun_rate", p["rerun_rate"] >= 1.0, ">= 1 Hz"),
            ("rerun_decimation", p["rerun_decimation"] in DECIMATIONS, ", ".join(DECIMATIONS)),
            ("rerun", _rerun_target_ok(p["rerun"]), f"empty, {TARGETS}"),
            ("example", p["config_file"] or p["example"] in EXAMPLES, ", ".join(EXAMPLES)),
        ]  # fmt: skip
        for name, ok, allowed in checks:
            if not ok:
                raise ConfigError(f"parameter {name} = {p[name]!r} is not allowed; allowed: {allowed}")
        _check_scheduling(p["cpu_affinity"], p["realtime_priority"])

    def _op_from(self, values: dict) -> OperatingCondition:
        mu = values["mu"]
        law = values["friction_law"]
        if mu is not None and mu >= 0.0:
            law = "constant"
        return OperatingCondition(
            speed=float(values["pinion_speed"]),
            torque=float(values["pinion_torque"]),
            oil_temp_c=float(values["oil_temperature"]),
            friction_law=law,
            mu=mu if mu is not None and mu >= 0 else None,
            kind=self.settings.model,
            pinion_eccentricity_m=_configured_if_negative(values["pinion_eccentricity"]),
            gear_eccentricity_m=_configured_if_negative(values["gear_eccentricity"]),
            tooth_faults=self._tooth_faults(values["tooth_faults"]),
            contact=values["contact"],
        )

    def _tooth_faults(self, text) -> tuple | None:
        if not isinstance(text, str):
            raise ValueError(f"tooth_faults = {text!r} must be a string (a YAML list of faults)")
        if text.strip() == "configured":
            return None
        if text != self._faults_text[0]:  # parse once per distinct text
            self._faults_text = (text, parse_tooth_faults(text, self.system.config))
        return self._faults_text[1]

    def _bearing_faults(self, text) -> tuple | None:
        """The bearing faults of the parameter's text (None: as configured); ValueError if bad."""
        if not isinstance(text, str):
            raise ValueError(f"bearing_faults = {text!r} must be a string (a YAML list of faults)")
        if text.strip() == "configured":
            return None
        return parse_bearing_faults(text, self.system.config)

    def _on_set_parameters(self, params) -> SetParametersResult:
        bearing = [prm for prm in params if prm.name == "bearing_faults"]
        if bearing:
            try:
                self.engine.set_bearing_faults(self._bearing_faults(bearing[0].value))
            except ValueError as err:
                return SetParametersResult(successful=False, reason=str(err))
            if len(params) == 1:
                return SetParametersResult(successful=True)
        values = {n: self.get_parameter(n).value for n in _RUNTIME}
        for prm in params:
            if prm.name in _RUNTIME:
                values[prm.name] = prm.value
        try:
            for name in ("pinion_speed", "pinion_torque", "oil_temperature", "mu", "pinion_eccentricity",
                         "gear_eccentricity"):  # fmt: skip
                if not isinstance(values[name], int | float) or isinstance(values[name], bool):
                    raise ValueError(f"{name} = {values[name]!r} must be a number")
            op = self._op_from(values)
            check_operating_point(self._checker, op)
            profile = next((prm.value for prm in params if prm.name == "profile"), None)
            if profile:
                loaded = self._load_profile(profile, op)
            else:
                self._check_ramp(op)
        except ValueError as err:
            return SetParametersResult(successful=False, reason=str(err))
        if profile:
            self.setpoints.play(loaded, op)
        else:
            self._set(op)
        return SetParametersResult(successful=True)

    def _set(self, op: OperatingCondition) -> None:
        """A new target; without ramp limits it is the next block's operating point: start building it."""
        self.setpoints.set(op)
        if not (self.p["speed_ramp"] or self.p["torque_ramp"]):
            self.engine.prepare(op)

    def _load_profile(self, path, base: OperatingCondition):
        """The profile file at ``path``, checked against the model at ``base``."""
        if not isinstance(path, str):
            raise ValueError(f"profile = {path!r} must be a path (a string)")
        profile = Profile.from_file(path)
        profile.check(self._checker, base)
        return profile

    def _check_ramp(self, op: OperatingCondition) -> None:
        """ValueError if ramping to the target at ``speed_ramp`` decelerates the gear faster than
        the lower of the two loads can hold."""
        current = self.engine.op
        if self.p["speed_ramp"] > 0 and op.speed != current.speed:
            alpha = self.p["speed_ramp"] * (1.0 if op.speed > current.speed else -1.0)
            load = min(op.torque, current.torque)
            self._checker.mesh_torque(dataclasses.replace(op, torque=load, acceleration=alpha))

    def _command(self, name: str, value: float) -> None:
        try:
            values = {n: self.get_parameter(n).value for n in _RUNTIME} | {name: value}
            op = self._op_from(values)
            self._checker.check_speed(op)
            self._check_ramp(op)
        except ValueError as err:
            self.get_logger().warning(f"ignored cmd: {err}")
            return
        self._set(op)

    def _on_reset(self, request, response):
        self.engine.request_reset("steady")
        response.success = True
        response.message = "state reset to the steady state at the next block"
        return response

    def _on_get_config(self, request, response):
        response.success = True
        response.message = json.dumps(
            {
                "software": f"geardyn_ros {__version__}",
                "parameters": self.p,
                "operating_point": self.engine.op.as_dict(),
                "configuration": self.system.config.model_dump(mode="json"),
            }
        )
        return response

    def _make_recorder(self, encoder: RosEncoder, qos: QosSpec) -> BagSink:
        p = self.p
        settings = {k: v for k, v in p.items() if k in _RECORDED_SETTINGS}
        writer = ProcessBagWriter(
            p["record"],
            compression=p["record_compression"],
            split_size=round(p["record_split_size"] * 1e6) if p["record_split_size"] else None,
            split_duration=p["record_split_duration"] or None,
            metadata=run_metadata(
                source="node",
                system=self.system,
                settings=settings,
                op=self.setpoints.initial,
                seed=p["seed"],
                command="geardyn node --ros-args "
                + " ".join(f"-p {k}:={v!r}" for k, v in p.items() if v != ""),
            ),
        )
        return BagSink(
            writer, encoder, namespace=self.get_namespace(), qos=qos, diagnostics=True
        )

    def _make_viz(self):
        from ..viz.rerun_process import ProcessRerunSink
        from ..viz.rerun_sink import RerunSettings

        p = self.p
        settings = RerunSettings(rate=p["rerun_rate"], decimation=p["rerun_decimation"])
        kind = "duration" if p["time_mode"] == "sim" else "timestamp"
        return ProcessRerunSink(self.system.config, p["rerun"], settings, time_kind=kind,
                                recording_id=f"geardyn-node-{os.getpid()}")  # fmt: skip

    # ---- the worker ---------------------------------------------------------------------------------
    def start(self) -> None:
        if self.p["time_mode"] == "realtime":
            # A thread that wakes for its due instant waits for the GIL until a busy thread (the bag
            # writer, Rerun) yields it: at most the switch interval, 5 ms by default, a block's lateness.
            sys.setswitchinterval(_SWITCH_INTERVAL_S)
        # what start-up made stays (the model, tables, messages' classes): the collector need not
        # walk it again in the block loop
        gc.collect()
        gc.freeze()
        self._worker.start()

    def stop(self) -> None:
        """Stop stepping; the worker closes the sinks (the recording's summary and index written)."""
        self._stop.set()
        if self._worker.is_alive():
            self._worker.join(timeout=30.0)
        elif self._worker.ident is None:  # never started: the engine never opened (or closed) the sinks
            for sink in self._sinks():
                sink.close()
        if self.recorder is not None:
            self.get_logger().info(f"recording finished: {', '.join(map(str, self.recorder.paths))}")
            self.recorder = None
        if self.builder is not None:
            self.builder.close()
            self.builder = None

    def _sinks(self) -> list:
        return [s for s in (self.publisher, self.recorder, self.viz) if s is not None]

    def _run(self) -> None:
        sinks = self._sinks()
        _schedule_this_thread(self.p["cpu_affinity"], self._priority)
        try:
            self._loop(sinks)
        except DivergenceError as err:
            self.healthy = False
            self.get_logger().error(f"model diverged, publishing stopped: {err}")
        except Exception as err:  # never die silently: report, and exit non-zero
            self.healthy = False
            self.get_logger().error(f"stepping failed, publishing stopped: {err!r}")
            raise
        finally:
            self.finished.set()

    def _loop(self, sinks: list) -> None:
        p = self.p
        sim = p["time_mode"] == "sim"
        pacer = None
        if not sim or p["rate_factor"] > 0:  # simulated s per wall s
            pacer = Pacer(self.settings.block_seconds, p["rate_factor"] if sim else 1.0, stop=self._stop,
                          lookahead=p["lookahead"])  # fmt: skip
        while not self._stop.is_set() and self.publisher.subscriptions() < p["wait_for_subscribers"]:
            time.sleep(0.01)
        self.engine.time_origin_ns = 0 if sim else self.get_clock().now().nanoseconds
        samples = None
        if p["max_duration"]:
            samples = block_count(p["max_duration"], self.settings) * self.settings.block_samples
        self.engine.run(sinks, samples=samples, pacer=pacer, stop=self._stop, status_period=1.0,
                        realtime=not sim)  # fmt: skip


def _executor():
    """The executor of the node's commands, parameters and services: one for the whole run
    (``rclpy.spin_once(node)`` builds and tears down the global executor's node list every call:
    a few % of a core at 20 Hz), event-driven where this rclpy has it."""
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor()
    return EventsExecutor()


def _check_scheduling(cpu: int, priority: int) -> None:
    """ConfigError naming the parameter if the stepping thread cannot be scheduled as asked here."""
    if not hasattr(os, "sched_setaffinity"):
        if cpu != -1 or priority > 0:
            raise ConfigError("parameters cpu_affinity and realtime_priority need Linux scheduling calls, "
                              "which this OS does not have; allowed here: cpu_affinity -1, "
                              "realtime_priority -1 or 0")  # fmt: skip
        return
    allowed = sorted(os.sched_getaffinity(0))
    if cpu != -1 and cpu not in allowed:
        raise ConfigError(f"parameter cpu_affinity = {cpu!r} is not allowed; allowed: -1 or one of the CPUs "
                          f"this process may use: {', '.join(map(str, allowed))}")  # fmt: skip
    if not -1 <= priority <= 99:
        raise ConfigError(f"parameter realtime_priority = {priority!r} is not allowed; allowed: -1 (in real "
                          "time, 50 where permitted), 0 (the normal scheduler) or 1 to 99")  # fmt: skip
    if priority > 0:
        try:  # try it on this thread, then put it back
            os.sched_setscheduler(0, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, os.sched_param(priority))
        except OSError as err:
            raise ConfigError(
                f"parameter realtime_priority = {priority!r} is not permitted here ({err.strerror}): "
                "SCHED_FIFO needs CAP_SYS_NICE or an rtprio limit (ulimit -r) of at least the priority; "
                "allowed here: 0"
            ) from None
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


AUTO_PRIORITY = 50  # realtime_priority -1: ros2_control's controller manager tries SCHED_FIFO 50 the same way


def _stepping_priority(priority: int, realtime: bool) -> tuple[int, str]:
    """The stepping thread's SCHED_FIFO priority (0: the normal scheduler) for the parameter's value
    (as checked), and what the log says of it. -1: in real time, AUTO_PRIORITY where the OS permits
    it (a controller in the loop holds its deadlines on a shared machine only so), else the normal
    scheduler; in simulated time, the normal scheduler (a run as fast as it goes would hold a core)."""
    if priority != -1:
        return priority, f"stepping thread under SCHED_FIFO at priority {priority}" if priority else ""
    if not realtime:
        return 0, ""
    said = f"stepping thread under SCHED_FIFO at priority {AUTO_PRIORITY} (realtime_priority: -1)"
    try:
        _check_scheduling(-1, AUTO_PRIORITY)
    except ConfigError:
        return 0, (f"stepping thread under the normal scheduler: SCHED_FIFO (realtime_priority -1 tries "
                   f"{AUTO_PRIORITY}) is not permitted here; it needs CAP_SYS_NICE or an rtprio limit "
                   f"(ulimit -r) of at least {AUTO_PRIORITY}, see docs/node.md; realtime_priority:=0 "
                   "chooses the normal scheduler without this note")  # fmt: skip
    return AUTO_PRIORITY, said


def _schedule_this_thread(cpu: int, priority: int) -> None:
    """Pin the calling thread to ``cpu`` and run it under SCHED_FIFO at ``priority`` (as checked).
    Threads and processes it starts get the normal scheduler: Linux would otherwise hand them the
    policy, and a helper at the stepping thread's priority would compete with it for its core (the
    helpers start from the main thread today; this keeps any that a sink starts later in its place)."""
    if cpu != -1:
        os.sched_setaffinity(0, {cpu})  # 0: the calling thread
    if priority:
        os.sched_setscheduler(0, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, os.sched_param(priority))


def _configured_if_negative(value: float) -> float | None:
    return None if value < 0 else float(value)


def _rerun_target_ok(target: str) -> bool:
    if not target:
        return True
    try:
        parse_target(target)
    except ValueError:
        return False
    return True


def _sim_time_asked(args: list[str]) -> bool:
    """``time_mode:=sim`` among the command line's parameter overrides (``-p`` / ``--param``)."""
    return any(a in ("-p", "--param") and b.replace(" ", "") == "time_mode:=sim"
               for a, b in itertools.pairwise(args))  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    """Run the node until Ctrl-C / SIGTERM (exit 0); ``argv`` as rclpy takes it (``[prog, --ros-args,
    ...]``). ``geardyn node`` (geardyn_ros.cli.node) turns its options into parameters."""
    args = list(sys.argv if argv is None else argv)
    # Our own handlers: stop the worker first, then tear ROS down in order (rclpy's would
    # shut the context down under a publishing thread).
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    if _sim_time_asked(args) and not any(v in os.environ for v in _FASTDDS_PROFILE_VARS):
        os.environ[_FASTDDS_PROFILE_VARS[0]] = str(SIM_TIME_FASTDDS_PROFILE)  # read when DDS starts
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node = GearboxNode(namespace="/gearbox")
        executor = _executor()
        executor.add_node(node)
        node.start()
        while not stop.is_set() and not node.finished.is_set():
            executor.spin_once(timeout_sec=0.05)
    except InvalidParameterTypeException as err:  # e.g. lookahead:=0 for a floating-point parameter
        print(f"geardyn node: error: {err} (write a floating-point value with a decimal point, e.g. 0.0)",
              file=sys.stderr)  # fmt: skip
        return 2
    except (ConfigError, ValueError, RuntimeError) as err:  # RuntimeError: e.g. no Rerun viewer to spawn
        print(f"geardyn node: error: {err}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.stop()
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0 if node is None or node.healthy else 1


if __name__ == "__main__":
    sys.exit(main())
