"""Blocks of the stepper to ROS 2 messages (the ROS sink's conversions; no node here).

Frames: vector channels are in the model frame of ``model.md`` (x along the line of
action from the pinion base circle towards the gear's, y towards the pinion centre),
published with the configured ``frame_id``.
"""

from __future__ import annotations

import math
import struct
from array import array

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geardyn_msgs.msg import Fault, GearboxState, GroundTruth, SignalBlock, TachPulses

from ..core.block import Block, unit_of

__all__ = [
    "SIGNAL_GROUPS",
    "diagnostics",
    "gearbox_state",
    "ground_truth",
    "joint_states",
    "sample_times_ns",
    "signal_block",
    "tach_signals",
    "time_msg",
    "wrenches",
]

# topic name -> channels of that SignalBlock topic
SIGNAL_GROUPS: dict[str, tuple[str, ...]] = {
    "probes": ("pinion_x", "pinion_y", "gear_x", "gear_y"),
    "bearing_forces": ("pinion_bearing_fx", "pinion_bearing_fy", "gear_bearing_fx", "gear_bearing_fy"),
    "mesh": ("dte", "mesh_normal_force", "mesh_friction_force"),
}
TTL_HIGH_V = 5.0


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
) -> SignalBlock:
    """A SignalBlock (channel-major samples) of ``names`` from a dict of equal-length arrays."""
    msg = SignalBlock()
    msg.header.stamp = time_msg(stamp_ns)
    msg.header.frame_id = frame_id
    msg.sequence = sequence
    msg.sample_rate = float(sample_rate)
    n = len(channels[names[0]])
    msg.n_samples = n
    msg.channel_names = list(names)
    msg.channel_units = [(units or {}).get(c) or unit_of(c) for c in names]
    data = np.ascontiguousarray(np.concatenate([channels[c] for c in names]), dtype=np.float64)
    buf = array("d")
    buf.frombytes(data.tobytes())
    msg.samples = buf  # an array.array fills float64[] ~50x faster than a numpy array
    return msg


def tach_signals(block: Block, pulses_per_rev: int, duty: float, last_count: dict[str, int]):
    """TTL waveform channels and rising-edge times of both shafts' tachometers.

    A shaft's pulse k starts when its rotation angle passes 2 pi k / pulses_per_rev; the
    signal is high (5 V) for ``duty`` of each pulse period. ``last_count`` carries the
    pulse count across blocks (updated in place).
    """
    waves: dict[str, np.ndarray] = {}
    edges: dict[str, np.ndarray] = {}
    t = block.times
    for shaft in ("pinion", "gear"):
        phase = block[f"{shaft}_rotation_angle"] * pulses_per_rev / (2 * math.pi)
        count = np.floor(phase)
        waves[f"{shaft}_tach"] = np.where(phase - count < duty, TTL_HIGH_V, 0.0)
        prev = np.concatenate([[last_count.get(shaft, count[0])], count[:-1]])
        rise = np.flatnonzero(count > prev)
        times = []
        for k in rise:  # interpolate the crossing between samples k-1 and k
            if k == 0:
                times.append(t[0])
                continue
            p0, p1 = phase[k - 1], phase[k]
            frac = (count[k] - p0) / (p1 - p0) if p1 != p0 else 1.0
            times.append(t[k - 1] + frac * (t[k] - t[k - 1]))
        edges[shaft] = np.asarray(times)
        last_count[shaft] = float(count[-1])
    return waves, edges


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
            view[:] = np.asarray(values[name]).reshape(n, count)
        return [row.tobytes() for row in raw]


def _stamps(ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return ns // 1_000_000_000, ns % 1_000_000_000


def joint_states(block: Block, idx: np.ndarray, *, stamp0_ns: int, speeds: tuple[float, float],
                 torques: tuple[float, float]) -> list[bytes]:  # fmt: skip
    """Serialised sensor_msgs/JointState of the two shafts at the decimated samples (angle
    rad, speed rad/s = nominal + vibratory, effort = applied torque N m)."""
    tpl = _CdrTemplate()
    tpl.stamp("stamp")
    tpl.string("")
    tpl.strings(["pinion", "gear"])
    for name in ("position", "velocity", "effort"):
        tpl.doubles(name, 2, sequence=True)
    sec, nsec = _stamps(sample_times_ns(stamp0_ns, idx / block.sample_rate))
    n = idx.size
    return tpl.fill(n, {
        "stamp_sec": sec, "stamp_nanosec": nsec,
        "position": np.column_stack([block["pinion_rotation_angle"][idx], block["gear_rotation_angle"][idx]]),
        "velocity": np.column_stack([speeds[0] + block["pinion_speed"][idx],
                                     speeds[1] + block["gear_speed"][idx]]),
        "effort": np.tile([float(torques[0]), float(torques[1])], (n, 1)),
    })  # fmt: skip


def wrenches(block: Block, idx: np.ndarray, *, stamp0_ns: int, frame_id: str) -> dict[str, list[bytes]]:
    """Serialised geometry_msgs/WrenchStamped of each bearing's force on its shaft (Eq. 18) [N]."""
    tpl = _CdrTemplate()
    tpl.stamp("stamp")
    tpl.string(frame_id)
    tpl.doubles("wrench", 6, sequence=False)  # force x y z, torque x y z
    sec, nsec = _stamps(sample_times_ns(stamp0_ns, idx / block.sample_rate))
    out = {}
    for body in ("pinion", "gear"):
        w = np.zeros((idx.size, 6))
        w[:, 0], w[:, 1] = block[f"{body}_bearing_fx"][idx], block[f"{body}_bearing_fy"][idx]
        out[body] = tpl.fill(idx.size, {"stamp_sec": sec, "stamp_nanosec": nsec, "wrench": w})
    return out


def gearbox_state(
    block: Block, *, stamp_ns: int, frame_id: str, sequence: int, ratio: float, rtf: float
) -> GearboxState:
    info = block.info
    msg = GearboxState()
    msg.header.stamp = time_msg(stamp_ns)
    msg.header.frame_id = frame_id
    msg.sequence = sequence
    msg.pinion_speed = info["speed"]
    msg.gear_speed = info["speed"] / ratio
    msg.pinion_torque = info["torque"]
    msg.gear_torque = info["torque"] * ratio
    msg.oil_temperature = info["oil_temp_c"]
    msg.friction_law = info["friction_law"]
    msg.friction_coefficient_mean = info["mu_mean"]
    msg.friction_coefficient_in_force = float(block["mu_in_force"][0])
    msg.mesh_frequency = info["mesh_frequency"]
    msg.mesh_phase = float(block["mesh_phase"][0])
    pairs = sorted(k for k in block.channels if k.startswith("pair") and k.endswith("_normal_load"))
    msg.pairs_in_contact = [bool(block[k][0] > 0) for k in pairs]
    msg.model = info["model"]
    msg.real_time_factor = float(rtf)
    return msg


def faults_in_force(info: dict) -> list[Fault]:
    """The faults in force in a block (``Block.info["faults"]``, see core.model.gear_faults)."""
    fields = Fault.get_fields_and_field_types()
    return [Fault(**{k: v for k, v in f.items() if k in fields}) for f in info.get("faults", ())]


def ground_truth(block: Block, *, stamp_ns: int, sequence: int, teeth: tuple[np.ndarray, np.ndarray],
                 hunting_period: int, faults=()) -> GroundTruth:  # fmt: skip
    """What the model did at the block's first sample: the physical teeth of the pairs carrying
    load (``teeth``: pinion and gear tooth of every pair slot), their loads, k and the STE."""
    msg = GroundTruth(sequence=sequence, hunting_period=hunting_period)
    msg.header.stamp = time_msg(stamp_ns)
    msg.mesh_cycle = int(block["mesh_cycle"][0])
    slots = sorted(int(k[4:].split("_")[0]) for k in block.channels
                   if k.startswith("pair") and k.endswith("_normal_load"))  # fmt: skip
    loads = np.array([block[f"pair{i}_normal_load"][0] for i in slots])
    on = np.flatnonzero(loads > 0)
    msg.pinion_teeth_in_contact = [int(teeth[0][i]) for i in on]
    msg.gear_teeth_in_contact = [int(teeth[1][i]) for i in on]
    msg.pair_normal_loads = [float(loads[i]) for i in on]
    msg.mesh_stiffness = float(block["mesh_stiffness"][0])
    msg.static_transmission_error = float(block["ste"][0])
    msg.faults = list(faults)
    return msg


def diagnostics(
    *,
    stamp_ns: int,
    name: str,
    rtf: float,
    compute_rtf: float,
    misses: int,
    latency_ms: np.ndarray,
    healthy: bool,
    message: str,
    realtime: bool,
) -> DiagnosticArray:
    status = DiagnosticStatus(name=name, hardware_id="geardyn_ros virtual gearbox")
    if not healthy:
        status.level = DiagnosticStatus.ERROR
    elif realtime and (misses > 0 or compute_rtf < 1.0):
        status.level = DiagnosticStatus.WARN
    else:
        status.level = DiagnosticStatus.OK
    status.message = message
    lat = latency_ms if latency_ms.size else np.zeros(1)
    values = {
        "real_time_factor": f"{rtf:.3f}",
        "compute_real_time_factor": f"{compute_rtf:.3f}",
        "deadline_misses": str(misses),
        "block_latency_p50_ms": f"{np.percentile(lat, 50):.3f}",
        "block_latency_p99_ms": f"{np.percentile(lat, 99):.3f}",
        "block_latency_max_ms": f"{lat.max():.3f}",
        "model_healthy": str(healthy).lower(),
    }
    status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    arr = DiagnosticArray(status=[status])
    arr.header.stamp = time_msg(stamp_ns)
    return arr
