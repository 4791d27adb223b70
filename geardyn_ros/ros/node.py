"""The geardyn ROS 2 node: the stepper in real (or simulated) time, publishing virtual sensors.

Topics (relative to the node's namespace, default ``/gearbox``):

* ``probes``, ``bearing_forces``, ``mesh``, ``tach`` - geardyn_msgs/SignalBlock, one per block
* ``tach/pinion_pulses``, ``tach/gear_pulses`` - geardyn_msgs/TachPulses
* ``joint_states`` - sensor_msgs/JointState, ``pinion_bearing/wrench``, ``gear_bearing/wrench``
  - geometry_msgs/WrenchStamped, decimated (``decimated_rate``, default 1 kHz)
* ``state`` - geardyn_msgs/GearboxState, one per block; ``/diagnostics`` at 1 Hz
* subscribed: ``cmd/speed`` [rad/s] and ``cmd/torque`` [N m] (std_msgs/Float64)
* services: ``reset`` and ``get_config`` (std_srvs/Trigger)

Blocks are computed and published by one worker thread on an absolute schedule; the
executor (parameters, commands, services) runs in the main thread.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import signal
import sys
import threading
import time
from collections import deque

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from .. import __version__
from ..bag import BagWriter, QosSpec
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
from ..core.config import parse_tooth_faults
from ..viz.targets import DECIMATIONS, TARGETS, parse_target
from . import messages as conv
from .engine import RunEngine
from .outputs import BLOCK_TOPICS, CLOCK_TOPIC, DIAGNOSTICS_TOPIC, OutputSettings, message_class
from .recording import RunRecorder, run_metadata

__all__ = ["GearboxNode", "main"]

_RECORDED_SETTINGS = (
    "config_file", "example", "model", "sample_rate", "block_duration", "frame_id", "decimated_rate",
    "tach_pulses_per_rev", "tach_duty", "time_mode", "rate_factor", "max_duration", "seed",
    "speed_ramp", "torque_ramp", "qos_depth", "qos_reliability",
)  # fmt: skip
_RUNTIME = ("pinion_speed", "pinion_torque", "oil_temperature", "mu", "friction_law", "pinion_eccentricity",
            "gear_eccentricity", "tooth_faults")  # fmt: skip
_STARTUP = {
    "config_file": ("", "gearbox YAML file (empty: use `example`)"),
    "example": ("example_ii_b", f"built-in example: {', '.join(EXAMPLES)}"),
    "model": ("mdof", "mdof (6-DOF) or sdof"),
    "sample_rate": (51200.0, "output sample rate [Hz]"),
    "block_duration": (0.01, "block length [s]"),
    "frame_id": ("gearbox_loa", "frame of vector channels (x along the LOA)"),
    "qos_depth": (10, "publisher history depth"),
    "qos_reliability": ("reliable", "reliable or best_effort"),
    "decimated_rate": (1000.0, "rate of JointState / WrenchStamped [Hz]"),
    "tach_pulses_per_rev": (1, "tachometer pulses per shaft revolution"),
    "tach_duty": (0.1, "fraction of a pulse period the TTL signal is high"),
    "time_mode": ("realtime", "realtime (wall clock) or sim (publish /clock)"),
    "rate_factor": (0.0, "sim mode: simulated s per wall s (0: as fast as possible)"),
    "max_duration": (0.0, "stop after this much simulated time [s] (0: run until shut down)"),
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
}


class GearboxNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("gearbox", **kwargs)
        for name, (default, text) in _STARTUP.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=text, read_only=True))
        p = {name: self.get_parameter(name).value for name in _STARTUP}
        self._check_startup(p)
        self.p = p
        cfg = load_config(p["config_file"]) if p["config_file"] else load_example(p["example"])
        self.system = GearSystem.from_config(cfg)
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
        }
        for name, (default, text) in runtime.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=text))
        self._lock = threading.Lock()
        self._faults_text: tuple[str, tuple | None] = ("configured", None)
        self._target = self._op_from({n: self.get_parameter(n).value for n in _RUNTIME})
        self._op = self._target
        self.block_samples = max(1, round(p["block_duration"] * p["sample_rate"]))
        # Load the compiled kernels now, not in the first real-time block.
        Stepper(self.system, self._op, sample_rate=p["sample_rate"]).advance(self.block_samples)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        reliability = "best_effort" if p["qos_reliability"] == "best_effort" else "reliable"
        qos = QoSProfile(
            depth=p["qos_depth"],
            reliability=ReliabilityPolicy.BEST_EFFORT
            if reliability == "best_effort"
            else ReliabilityPolicy.RELIABLE,
        )
        self.pubs = {
            rel: self.create_publisher(message_class(t), rel, qos) for rel, t in BLOCK_TOPICS.items()
        }
        self.pub_diag = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC[0], 10)
        self.pub_clock = self.create_publisher(Clock, CLOCK_TOPIC[0], 10) if p["time_mode"] == "sim" else None
        settings = OutputSettings(frame_id=p["frame_id"], decimated_rate=p["decimated_rate"],
                                  tach_pulses_per_rev=p["tach_pulses_per_rev"],
                                  tach_duty=p["tach_duty"])  # fmt: skip
        bag_qos = QosSpec(reliability=reliability, depth=p["qos_depth"])
        recorder = self._make_recorder(bag_qos) if p["record"] else None
        self.engine = RunEngine(self.system, self._op, sample_rate=p["sample_rate"],
                                block_samples=self.block_samples, outputs=settings, seed=p["seed"],
                                recorder=recorder)  # fmt: skip
        self.stepper = self.engine.stepper
        self.viz, self._viz_server = self._make_viz() if p["rerun"] else (None, None)
        self.create_subscription(Float64, "cmd/speed", lambda m: self._command("pinion_speed", m.data), 10)
        self.create_subscription(Float64, "cmd/torque", lambda m: self._command("pinion_torque", m.data), 10)
        self.create_service(Trigger, "reset", self._on_reset)
        self.create_service(Trigger, "get_config", self._on_get_config)

        self.sequence = 0
        self._t0_ns = 0
        self.misses = 0
        self.latency_ms: deque[float] = deque(maxlen=2000)
        self.rtf = 0.0
        self.compute_rtf = 0.0
        self.healthy = True
        self.health_message = "running"
        self._reset_requested = False
        self._stop = threading.Event()
        self.finished = threading.Event()
        self._worker = threading.Thread(target=self._run, name="geardyn-stepper", daemon=True)

    # ---- validation ---------------------------------------------------------------------------
    @staticmethod
    def _check_startup(p: dict) -> None:
        checks = [
            ("model", p["model"] in ("mdof", "sdof"), "mdof or sdof"),
            ("sample_rate", 100.0 <= p["sample_rate"] <= 1e6, "100 Hz to 1 MHz"),
            ("block_duration", 1e-4 <= p["block_duration"] <= 10.0, "0.1 ms to 10 s"),
            ("qos_depth", 1 <= p["qos_depth"] <= 10000, "1 to 10000"),
            (
                "qos_reliability",
                p["qos_reliability"] in ("reliable", "best_effort"),
                "reliable or best_effort",
            ),
            ("decimated_rate", 0.0 < p["decimated_rate"] <= p["sample_rate"], "0 < rate <= sample_rate"),
            ("tach_pulses_per_rev", 1 <= p["tach_pulses_per_rev"] <= 1000, "1 to 1000"),
            ("tach_duty", 0.0 < p["tach_duty"] < 1.0, "0 < duty < 1"),
            ("time_mode", p["time_mode"] in ("realtime", "sim"), "realtime or sim"),
            ("rate_factor", p["rate_factor"] >= 0.0, ">= 0"),
            ("max_duration", p["max_duration"] >= 0.0, ">= 0"),
            ("wait_for_subscribers", 0 <= p["wait_for_subscribers"] <= 1000, "0 to 1000"),
            ("speed_ramp", p["speed_ramp"] >= 0.0, ">= 0"),
            ("torque_ramp", p["torque_ramp"] >= 0.0, ">= 0"),
            ("record", not p["record"] or p["record"].endswith(".mcap"), "empty, or a path ending in .mcap"),
            ("record_compression", p["record_compression"] in ("zstd", "lz4", "none"), "zstd, lz4 or none"),
            (
                "record_split_size",
                p["record_split_size"] == 0 or p["record_split_size"] >= 0.1,
                "0, or >= 0.1 MB",
            ),
            ("record_split_duration", p["record_split_duration"] >= 0.0, ">= 0"),
            ("rerun_rate", p["rerun_rate"] >= 1.0, ">= 1 Hz"),
            ("rerun_decimation", p["rerun_decimation"] in DECIMATIONS, ", ".join(DECIMATIONS)),
            ("rerun", _rerun_target_ok(p["rerun"]), f"empty, {TARGETS}"),
            ("example", p["config_file"] or p["example"] in EXAMPLES, ", ".join(EXAMPLES)),
        ]
        for name, ok, allowed in checks:
            if not ok:
                raise ConfigError(f"parameter {name} = {p[name]!r} is not allowed; allowed: {allowed}")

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
            kind=self.p["model"],
            pinion_eccentricity_m=_configured_if_negative(values["pinion_eccentricity"]),
            gear_eccentricity_m=_configured_if_negative(values["gear_eccentricity"]),
            tooth_faults=self._tooth_faults(values["tooth_faults"]),
        )

    def _tooth_faults(self, text) -> tuple | None:
        if not isinstance(text, str):
            raise ValueError(f"tooth_faults = {text!r} must be a string (a YAML list of faults)")
        if text.strip() == "configured":
            return None
        if text != self._faults_text[0]:  # parse once per distinct text
            self._faults_text = (text, parse_tooth_faults(text, self.system.config))
        return self._faults_text[1]

    def _on_set_parameters(self, params) -> SetParametersResult:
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
            self.stepper.check_faults(op)
        except ValueError as err:
            return SetParametersResult(successful=False, reason=str(err))
        with self._lock:
            self._target = op
        return SetParametersResult(successful=True)

    def _command(self, name: str, value: float) -> None:
        try:
            values = {n: self.get_parameter(n).value for n in _RUNTIME} | {name: value}
            op = self._op_from(values)
        except ValueError as err:
            self.get_logger().warning(f"ignored cmd: {err}")
            return
        with self._lock:
            self._target = op

    def _on_reset(self, request, response):
        self._reset_requested = True
        response.success = True
        response.message = "state reset to the steady state at the next block"
        return response

    def _on_get_config(self, request, response):
        response.success = True
        response.message = json.dumps(
            {
                "software": f"geardyn_ros {__version__}",
                "parameters": self.p,
                "operating_point": self._op.as_dict(),
                "configuration": self.system.config.model_dump(mode="json"),
            }
        )
        return response

    @property
    def recorder(self) -> RunRecorder | None:
        return self.engine.recorder

    def _make_recorder(self, qos: QosSpec) -> RunRecorder:
        p = self.p
        settings = {k: v for k, v in p.items() if k in _RECORDED_SETTINGS}
        writer = BagWriter(
            p["record"],
            compression=p["record_compression"],
            split_size=round(p["record_split_size"] * 1e6) if p["record_split_size"] else None,
            split_duration=p["record_split_duration"] or None,
            metadata=run_metadata(
                source="node",
                system=self.system,
                settings=settings,
                op=self._op,
                seed=p["seed"],
                command="geardyn node --ros-args "
                + " ".join(f"-p {k}:={v!r}" for k, v in p.items() if v != ""),
            ),
        )
        extra = {DIAGNOSTICS_TOPIC[0]: (DIAGNOSTICS_TOPIC[1], QosSpec())}
        if p["time_mode"] == "sim":
            extra[CLOCK_TOPIC[0]] = (CLOCK_TOPIC[1], QosSpec())
        return RunRecorder(writer, namespace=self.get_namespace(), qos=qos, extra_topics=extra, threaded=True)

    def _make_viz(self):
        from ..viz.rerun_sink import RerunSettings, RerunSink, ThreadedRerunSink, open_recording

        p = self.p
        settings = RerunSettings(rate=p["rerun_rate"], decimation=p["rerun_decimation"])
        rec, server = open_recording(p["rerun"], self.system, recording_id=f"geardyn-node-{os.getpid()}")
        kind = "duration" if p["time_mode"] == "sim" else "timestamp"
        sink = RerunSink(self.system, rec, settings, time_kind=kind, seed=p["seed"])
        return ThreadedRerunSink(sink), server

    # ---- the worker ---------------------------------------------------------------------------------
    def start(self) -> None:
        self._worker.start()

    def stop(self) -> None:
        """Stop stepping; finish the recording (summary and index written)."""
        self._stop.set()
        if self._worker.is_alive():
            self._worker.join(timeout=5.0)
        if self.recorder is not None:
            self.recorder.close()
            self.get_logger().info(f"recording finished: {', '.join(map(str, self.recorder.paths))}")
            self.engine.recorder = None
        if self.viz is not None:
            self.viz.close()
            self.viz = None
        if self._viz_server is not None:
            self._viz_server.terminate()
            self._viz_server = None

    def _next_op(self, dt: float) -> OperatingCondition:
        """The operating point for the next block: the target, rate-limited if ramps are set."""
        with self._lock:
            target = self._target
        op = self._op
        if op == target:
            return op
        speed, torque = target.speed, target.torque
        if self.p["speed_ramp"] > 0:
            step = self.p["speed_ramp"] * dt
            speed = op.speed + max(-step, min(step, target.speed - op.speed))
        if self.p["torque_ramp"] > 0:
            step = self.p["torque_ramp"] * dt
            torque = op.torque + max(-step, min(step, target.torque - op.torque))
        return dataclasses.replace(target, speed=speed, torque=torque)

    def _run(self) -> None:
        try:
            self._loop()
        except DivergenceError as err:
            self.healthy, self.health_message = False, str(err)
            self.get_logger().error(f"model diverged, publishing stopped: {err}")
            self._publish_diagnostics(self._stamp_ns(self.sequence))
        except Exception as err:  # never die silently: report, and exit non-zero
            self.healthy, self.health_message = False, f"internal error: {err!r}"
            self.get_logger().error(f"stepping failed, publishing stopped: {err!r}")
            raise
        finally:
            self.finished.set()

    def _loop(self) -> None:
        p = self.p
        fs, n = p["sample_rate"], self.block_samples
        t_block = n / fs
        sim = p["time_mode"] == "sim"
        paced = not sim or p["rate_factor"] > 0
        pace = p["rate_factor"] if sim and p["rate_factor"] > 0 else 1.0  # simulated s per wall s
        while not self._stop.is_set() and self._matched_subscriptions() < p["wait_for_subscribers"]:
            time.sleep(0.01)
        self._t0_ns = 0 if sim else self.get_clock().now().nanoseconds
        wall0 = time.monotonic()
        next_diag = 0.0
        while not self._stop.is_set():
            k = self.sequence
            t_sim = k * t_block
            if p["max_duration"] and t_sim >= p["max_duration"] - 1e-12:
                break
            if self._reset_requested:
                self._reset_requested = False
                self.stepper.reset("steady")
            self._op = self._next_op(t_block)
            stamp_ns, end_ns = self._stamp_ns(k), self._stamp_ns(k + 1)
            c0 = time.perf_counter()
            block, outgoing = self.engine.step(k, self._op, stamp_ns=stamp_ns, rtf=self.rtf)
            compute = time.perf_counter() - c0
            if sim:
                clock = serialize_message(Clock(clock=conv.time_msg(stamp_ns)))
                self.pub_clock.publish(clock)
                if self.recorder is not None:
                    self.recorder.write([(CLOCK_TOPIC[0], stamp_ns, clock)])
            # the block's data is complete, and so published, at the end of its span
            due = wall0 + (t_sim + t_block) / pace if paced else None
            if due is not None:
                self._sleep_until(due)
            for rel, data in outgoing:
                self.pubs[rel].publish(data)
            done = time.monotonic()
            self.engine.record(outgoing, end_ns)  # logged at the block's publication instant
            if self.viz is not None:  # handed to the Rerun thread (dropped, never late, if it lags)
                self.viz.log_block(self.engine.with_sensors(block), stamp_ns)
            if due is not None:
                late = (done - due) * 1e3
                self.latency_ms.append(late)
                if late > t_block * 1e3:
                    self.misses += 1
            self.rtf = (t_sim + t_block) / max(done - wall0, 1e-9)  # achieved: simulated s per wall s
            self.compute_rtf = t_block / max(compute, 1e-9)  # head-room of the computation alone
            self.sequence += 1
            if t_sim >= next_diag:
                self._publish_diagnostics(end_ns)
                next_diag = t_sim + 1.0

    def _stamp_ns(self, block: int) -> int:
        """ROS time [ns] of the first sample of block ``block``."""
        return self._t0_ns + round(block * self.block_samples * 1e9 / self.p["sample_rate"])

    def _matched_subscriptions(self) -> int:
        pubs = [*self.pubs.values(), *([self.pub_clock] if self.pub_clock else [])]
        return sum(pub.get_subscription_count() for pub in pubs)

    def _sleep_until(self, deadline: float) -> None:
        while not self._stop.is_set():
            left = deadline - time.monotonic()
            if left <= 0:
                return
            time.sleep(min(left, 0.05))

    def _publish_diagnostics(self, stamp_ns: int) -> None:
        lat = np.array(self.latency_ms) if self.latency_ms else np.zeros(0)
        msg = conv.diagnostics(
            stamp_ns=stamp_ns,
            name=f"{self.get_name()}: virtual gearbox",
            rtf=self.rtf,
            compute_rtf=self.compute_rtf,
            misses=self.misses,
            latency_ms=lat,
            healthy=self.healthy,
            message=self.health_message,
            realtime=self.p["time_mode"] == "realtime",
        )
        data = serialize_message(msg)
        self.pub_diag.publish(data)
        if self.recorder is not None:
            self.recorder.write([(DIAGNOSTICS_TOPIC[0], stamp_ns, data)])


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


def _with_options(argv: list[str]) -> list[str]:
    """Turn ``geardyn node [--record PATH ...] [--ros-args ...]`` options into parameters."""
    cut = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    parser = argparse.ArgumentParser(
        prog="geardyn node",
        description="Run the virtual gearbox node until Ctrl-C / SIGTERM. Node parameters: "
        "--ros-args -p name:=value (see the README).",
    )
    parser.add_argument("--record", metavar="PATH", help="record every published topic to PATH (.mcap)")
    parser.add_argument(
        "--compression", choices=["zstd", "lz4", "none"], help="chunk compression (default zstd)"
    )
    parser.add_argument(
        "--split-size", type=float, metavar="MB", help="start a new bag file every MB megabytes"
    )
    parser.add_argument(
        "--split-duration", type=float, metavar="S", help="start a new bag file every S seconds"
    )
    parser.add_argument(
        "--rerun", metavar="TARGET", help="Rerun: spawn, connect[:URL], serve[:HOST:PORT] or FILE.rrd"
    )
    opts = parser.parse_args(argv[1:cut])
    params = {
        "record": opts.record,
        "record_compression": opts.compression,
        "record_split_size": opts.split_size,
        "record_split_duration": opts.split_duration,
        "rerun": opts.rerun,
    }
    extra = [x for k, v in params.items() if v is not None for x in ("-p", f"{k}:={v}")]
    ros = argv[cut + 1 :] if cut < len(argv) else []
    return [argv[0], *(["--ros-args", *extra, *ros] if extra or cut < len(argv) else [])]


def main(argv: list[str] | None = None) -> int:
    """``geardyn node [--record PATH] [--ros-args ...]``: run the node until Ctrl-C / SIGTERM (exit 0)."""
    args = _with_options(list(sys.argv if argv is None else argv))
    # Our own handlers: stop the worker first, then tear ROS down in order (rclpy's would
    # shut the context down under a publishing thread).
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node = GearboxNode(namespace="/gearbox")
        node.start()
        while not stop.is_set() and not node.finished.is_set():
            rclpy.spin_once(node, timeout_sec=0.05)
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
