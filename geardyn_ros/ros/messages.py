"""Blocks of the stepper to ROS 2 messages (the ROS sink's conversions; no node here).

Frames: vector channels are in the model frame of docs/model.md (x along the line of
action from the pinion base circle towards the gear's, y towards the pinion centre),
published with the configured ``frame_id``.
"""

from __future__ import annotations

import functools
import math
import struct

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geardyn_msgs.msg import Fault, GearboxState, GroundTruth, TachPulses

from ..core.block import Block, BlockRecord, unit_of
from ..engine import RunStatus

__all__ = [
    "diagnostics",
    "gearbox_state",
    "ground_truth",
    "joint_states",
    "sample_times_ns",
    "signal_block",
    "time_msg",
    "wrenches",
]


def time_msg(ns: int) -> TimeMsg:
    """A builtin_interfaces/Time from integer nanoseconds (ROS time stays exact at epoch
    scale, where a float in seconds resolves only ~0.2 us)."""
    ns = int(ns)
    return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def sample_times_ns(stamp_ns: int, offsets_s: np.ndarray) -> np.ndarray:
    """``stamp_ns`` plus offsets in seconds, as integer nanoseconds."""
    return int(stamp_ns) + np.round(np.asarray(offsets_s, dtype=float) * 1e9).astype(np.int64)


def signal_block(
    channels: dict[str, np.ndarray],
    names,
    *,
    stamp_ns: int,
    frame_id: str,
    sequence: int,
    sample_rate: float,
    units: dict[str, str] | None = None,
) -> bytes:
    """A serialised SignalBlock (channel-major samples) of ``names`` from a dict of equal-length
    arrays, written straight from the arrays into its CDR layout (the layout of a topic is built
    once: its frame, channels and units do not change from block to block)."""
    names = tuple(names)
    unit_list = _units(names) if not units else tuple(units.get(c) or unit_of(c) for c in names)
    n = len(channels[names[0]])
    tpl = _signal_layout(frame_id, names, unit_list, n)
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    fields = {"stamp_sec": sec, "stamp_nanosec": nsec, "sequence": sequence, "sample_rate": sample_rate,
              "n_samples": n, "samples": [channels[c] for c in names]}  # fmt: skip
    return tpl.one(fields)


@functools.lru_cache(maxsize=256)
def _units(names: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(unit_of(c) for c in names)


@functools.lru_cache(maxsize=64)
def _signal_layout(frame_id: str, names: tuple[str, ...], units: tuple[str, ...], n: int) -> _CdrTemplate:
    tpl = _CdrTemplate()
    tpl.stamp("stamp")
    tpl.string(frame_id)
    tpl.scalar("sequence", "<u8")
    tpl.scalar("sample_rate", "<f8")
    tpl.scalar("n_samples", "<u4")
    tpl.strings(names)
    tpl.strings(units)
    tpl.doubles("samples", len(names) * n, sequence=True)
    return tpl


def tach_pulses(shaft: str, times_ns: np.ndarray, *, stamp_ns: int, frame_id: str, ppr: int) -> TachPulses:
    """Rising-edge times [ns of ROS time] of one shaft's tachometer in one block."""
    msg = TachPulses(shaft=shaft, pulses_per_revolution=ppr)
    msg.header.stamp = time_msg(stamp_ns)
    msg.header.frame_id = frame_id
    msg.pulse_times = [time_msg(x) for x in times_ns]
    return msg


def decimation_indices(block: Block, rate: float) -> np.ndarray:
    """Indices of the samples nearest to the instants j / rate inside the block."""
    t0, fs, n = block.t0, block.sample_rate, block.n
    j0 = math.ceil(t0 * rate - 1e-9)
    j1 = math.floor((t0 + (n - 1) / fs) * rate + 1e-9)
    idx = np.round((np.arange(j0, j1 + 1) / rate - t0) * fs).astype(int)
    return idx[(idx >= 0) & (idx < n)]


class _CdrTemplate:
    """The CDR bytes (little endian, as rclpy serialises) of a message whose layout is fixed,
    with the offsets of its variable float64 / time fields, so many messages can be filled
    at once with numpy. Padding is zeroed (rclpy's own serialiser leaves it undefined)."""

    def __init__(self) -> None:
        self.buf = bytearray(b"\x00\x01\x00\x00")  # CDR_LE encapsulation
        self.fields: dict[str, tuple[int, str, int]] = {}  # name -> (offset, dtype, count)

    def _align(self, n: int) -> None:
        self.buf += b"\0" * ((-(len(self.buf) - 4)) % n)

    def stamp(self, name: str) -> None:
        self._align(4)
        self.fields[name + "_sec"] = (len(self.buf), "<i4", 1)
        self.fields[name + "_nanosec"] = (len(self.buf) + 4, "<u4", 1)
        self.buf += b"\0" * 8

    def string(self, text: str) -> None:
        data = text.encode() + b"\0"
        self._align(4)
        self.buf += struct.pack("<I", len(data)) + data

    def strings(self, texts) -> None:
        self._align(4)
        self.buf += struct.pack("<I", len(texts))
        for t in texts:
            self.string(t)

    def scalar(self, name: str, dtype: str) -> None:
        size = np.dtype(dtype).itemsize
        self._align(size)
        self.fields[name] = (len(self.buf), dtype, 1)
        self.buf += b"\0" * size

    def doubles(self, name: str, count: int, *, sequence: bool) -> None:
        if sequence:
            self._align(4)
            self.buf += struct.pack("<I", count)
        self._align(8)
        self.fields[name] = (len(self.buf), "<f8", count)
        self.buf += b"\0" * (8 * count)

    def fill(self, n: int, values: dict[str, np.ndarray]) -> list[bytes]:
        """n messages: each field gets values[name] of shape (n,) or (n, count)."""
        raw = np.tile(np.frombuffer(bytes(self.buf), dtype=np.uint8), (n, 1))
        for name, (off, dtype, count) in self.fields.items():
            width = np.dtype(dtype).itemsize * count
            view = raw[:, off : off + width].view(dtype)
            view[:] = np.broadcast_to(np.asarray(values[name]).reshape(-1, count), (n, count))
        return [row.tobytes() for row in raw]

    def one(self, values: dict) -> bytes:
        """One message; a field's value may be a list of arrays, its rows in order (no copy
        into one array first)."""
        raw = np.frombuffer(bytearray(self.buf), dtype=np.uint8)
        for name, value in values.items():
            off, dtype, count = self.fields[name]
            view = raw[off : off + np.dtype(dtype).itemsize * count].view(dtype)
            if isinstance(value, list):
                view = view.reshape(len(value), -1)
                for i, row in enumerate(value):
                    view[i] = row
            else:
                view[:] = value
        return raw.tobytes()


def _stamps(ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return ns // 1_000_000_000, ns % 1_000_000_000


def joint_states(block: Block, idx: np.ndarray, *, stamp0_ns: int, speeds: tuple[float, float],
                 torques: tuple[float, float]) -> list[bytes]:  # fmt: skip
    """Serialised sensor_msgs/JointState of the two shafts at the decimated samples (angle
    rad, speed rad/s = nominal + vibratory, effort = applied torque N m)."""
    sec, nsec = _stamps(sample_times_ns(stamp0_ns, idx / block.sample_rate))
    n = idx.size
    return _joint_state_layout().fill(n, {
        "stamp_sec": sec, "stamp_nanosec": nsec,
        "position": np.column_stack([block["pinion_rotation_angle"][idx], block["gear_rotation_angle"][idx]]),
        "velocity": np.column_stack([speeds[0] + block["pinion_speed"][idx],
                                     speeds[1] + block["gear_speed"][idx]]),
        "effort": np.array([float(torques[0]), float(torques[1])]),
    })  # fmt: skip


@functools.cache
def _joint_state_layout() -> _CdrTemplate:
    tpl = _CdrTemplate()
    tpl.stamp("stamp")
    tpl.string("")
    tpl.strings(["pinion", "gear"])
    for name in ("position", "velocity", "effort"):
        tpl.doubles(name, 2, sequence=True)
    return tpl


def wrenches(block: Block, idx: np.ndarray, *, stamp0_ns: int, frame_id: str) -> dict[str, list[bytes]]:
    """Serialised geometry_msgs/WrenchStamped of each bearing's force on its shaft (Eq. 18) [N]."""
    tpl = _wrench_layout(frame_id)
    sec, nsec = _stamps(sample_times_ns(stamp0_ns, idx / block.sample_rate))
    out = {}
    for body in ("pinion", "gear"):
        w = np.zeros((idx.size, 6))
        w[:, 0], w[:, 1] = block[f"{body}_bearing_fx"][idx], block[f"{body}_bearing_fy"][idx]
        out[body] = tpl.fill(idx.size, {"stamp_sec": sec, "stamp_nanosec": nsec, "wrench": w})
    return out


@functools.lru_cache(maxsize=16)
def _wrench_layout(frame_id: str) -> _CdrTemplate:
    tpl = _CdrTemplate()
    tpl.stamp("stamp")
    tpl.string(frame_id)
    tpl.doubles("wrench", 6, sequence=False)  # force x y z, torque x y z
    return tpl


def gearbox_state(
    block: Block, *, stamp_ns: int, frame_id: str, sequence: int, ratio: float, rtf: float
) -> GearboxState:
    rec: BlockRecord = block.record
    msg = GearboxState()
    msg.header.stamp = time_msg(stamp_ns)
    msg.header.frame_id = frame_id
    msg.sequence = sequence
    msg.pinion_speed = rec.speed
    msg.gear_speed = rec.speed / ratio
    msg.pinion_torque = rec.torque
    msg.gear_torque = rec.torque * ratio
    msg.oil_temperature = rec.oil_temp_c
    msg.friction_law = rec.friction_law
    msg.friction_coefficient_mean = rec.mu_mean
    msg.friction_coefficient_in_force = float(block["mu_in_force"][0])
    msg.mesh_frequency = rec.mesh_frequency
    msg.mesh_phase = float(block["mesh_phase"][0])
    msg.pairs_in_contact = list(rec.pairs_in_contact)
    msg.model = rec.model
    msg.real_time_factor = float(rtf)
    return msg


def faults_in_force(rec: BlockRecord) -> list[Fault]:
    """The faults in force in a block (its record's fault records, see core.model.gear_faults)."""
    fields = Fault.get_fields_and_field_types()
    return [Fault(**{k: v for k, v in f.items() if k in fields}) for f in rec.faults]


def ground_truth(block: Block, *, stamp_ns: int, sequence: int, hunting_period: int) -> GroundTruth:
    """What the model did at the block's first sample: the physical teeth of the pairs carrying
    load, their loads, k, the STE and the faults in force (from the block's record)."""
    rec: BlockRecord = block.record
    msg = GroundTruth(sequence=sequence, hunting_period=hunting_period)
    msg.header.stamp = time_msg(stamp_ns)
    msg.mesh_cycle = rec.mesh_cycle
    on = [i for i, c in enumerate(rec.pairs_in_contact) if c]
    msg.pinion_teeth_in_contact = [rec.pinion_teeth[i] for i in on]
    msg.gear_teeth_in_contact = [rec.gear_teeth[i] for i in on]
    msg.pair_normal_loads = [float(block[f"pair{i}_normal_load"][0]) for i in on]
    msg.mesh_stiffness = float(block["mesh_stiffness"][0])
    msg.static_transmission_error = float(block["ste"][0])
    msg.faults = faults_in_force(rec)
    return msg


def diagnostics(st: RunStatus, *, name: str) -> DiagnosticArray:
    """The run's status as /diagnostics: ERROR when the model is unhealthy, WARN in real time with
    deadline misses or a computation slower than real time."""
    status = DiagnosticStatus(name=name, hardware_id="geardyn_ros virtual gearbox")
    if not st.healthy:
        status.level = DiagnosticStatus.ERROR
    elif st.realtime and (st.misses > 0 or st.compute_rtf < 1.0):
        status.level = DiagnosticStatus.WARN
    else:
        status.level = DiagnosticStatus.OK
    status.message = st.message
    lat = st.latency_ms if st.latency_ms.size else np.zeros(1)
    values = {
        "real_time_factor": f"{st.rtf:.3f}",
        "compute_real_time_factor": f"{st.compute_rtf:.3f}",
        "deadline_misses": str(st.misses),
        "block_latency_p50_ms": f"{np.percentile(lat, 50):.3f}",
        "block_latency_p99_ms": f"{np.percentile(lat, 99):.3f}",
        "block_latency_max_ms": f"{lat.max():.3f}",
        "model_healthy": str(st.healthy).lower(),
        "process_cpu_percent": f"{st.cpu_percent:.1f}",
    }
    status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    arr = DiagnosticArray(status=[status])
    arr.header.stamp = time_msg(st.stamp_ns)
    return arr
