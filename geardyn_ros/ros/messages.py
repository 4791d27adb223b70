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
from geardyn_msgs.msg import Fault, GroundTruth
from rclpy.serialization import serialize_message

from ..core.block import Block, BlockRecord, unit_of
from ..engine import RunStatus

__all__ = [
    "BlockLayout",
    "diagnostics",
    "gearbox_state",
    "ground_truth",
    "sample_times_ns",
    "time_msg",
]


def time_msg(ns: int) -> TimeMsg:
    """A builtin_interfaces/Time from integer nanoseconds (ROS time stays exact at epoch
    scale, where a float in seconds resolves only ~0.2 us)."""
    ns = int(ns)
    return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def sample_times_ns(stamp_ns: int, offsets_s: np.ndarray) -> np.ndarray:
    """``stamp_ns`` plus offsets in seconds, as integer nanoseconds."""
    return int(stamp_ns) + np.round(np.asarray(offsets_s, dtype=float) * 1e9).astype(np.int64)


def clocks(stamps_ns: list[int]) -> list[bytes]:
    """Serialised rosgraph_msgs/Clock messages of ROS times [ns]."""
    sec, nsec = _stamps(np.asarray(stamps_ns, dtype=np.int64))
    return _clock_layout().fill(len(stamps_ns), {"clock_sec": sec, "clock_nanosec": nsec})


@functools.cache
def _clock_layout() -> _CdrTemplate:
    tpl = _CdrTemplate()
    tpl.stamp("clock")
    return tpl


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
    tpl.array("samples", "<f8", len(names) * n)
    return tpl


def tach_pulses(shaft: str, times_ns: np.ndarray, *, stamp_ns: int, frame_id: str, ppr: int) -> bytes:
    """A serialised TachPulses: the rising-edge times [ns of ROS time] of one shaft's tachometer in
    one block."""
    times_ns = np.asarray(times_ns, dtype=np.int64)
    sec, nsec = _stamps(times_ns)
    tpl = _tach_layout(frame_id, shaft, times_ns.size)
    s0, n0 = divmod(int(stamp_ns), 1_000_000_000)
    return tpl.one({"stamp_sec": s0, "stamp_nanosec": n0, "ppr": ppr,
                    "pulse_times": np.column_stack([sec, nsec]).astype(np.uint32)})  # fmt: skip


@functools.lru_cache(maxsize=64)
def _tach_layout(frame_id: str, shaft: str, pulses: int) -> _CdrTemplate:
    tpl = _CdrTemplate()
    tpl.stamp("stamp")
    tpl.string(frame_id)
    tpl.string(shaft)
    tpl.scalar("ppr", "<u4")
    tpl.array("pulse_times", "<u4", 2 * pulses, length=pulses)  # builtin_interfaces/Time[]: (sec, nanosec)
    return tpl


def decimation_indices(block: Block, rate: float) -> np.ndarray:
    """Indices of the samples nearest to the instants j / rate inside the block."""
    t0, fs, n = block.t0, block.sample_rate, block.n
    j0 = math.ceil(t0 * rate - 1e-9)
    j1 = math.floor((t0 + (n - 1) / fs) * rate + 1e-9)
    idx = np.round((np.arange(j0, j1 + 1) / rate - t0) * fs).astype(int)
    return idx[(idx >= 0) & (idx < n)]


class _CdrTemplate:
    """The CDR bytes (little endian, as rclpy serialises) of a message layout: its constant parts
    (strings, sequence lengths) written once, and the offsets of its value fields, which numpy
    fills for one message (``one``) or many at once (``fill``). A layout fixes the lengths of its
    strings and sequences, so the callers cache one per distinct set of them. Padding is zeroed
    (rclpy's own serialiser leaves it undefined)."""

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

    def array(self, name: str, dtype: str, count: int, *, sequence: bool = True,
              length: int | None = None) -> None:  # fmt: skip
        """``count`` values of ``dtype``: a sequence (its ``length`` first, default ``count``: a
        sequence of structs of several values each has fewer elements) or a fixed array."""
        if sequence:
            self._align(4)
            self.buf += struct.pack("<I", count if length is None else length)
        size = np.dtype(dtype).itemsize
        self._align(size)
        self.fields[name] = (len(self.buf), dtype, count)
        self.buf += b"\0" * (size * count)

    def fill(self, n: int, values: dict[str, np.ndarray]) -> list[bytes]:
        """n messages: each field gets values[name], broadcast to shape (n,) or (n, count)."""
        raw, rows = self.rows(n)
        for name, value in values.items():
            rows[name] = value
        return self.split(raw)

    def rows(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """n copies of the message's bytes (the strings in place) and their fields as a numpy
        record array over them, to fill; ``split`` then gives each message's bytes."""
        raw = np.tile(np.frombuffer(bytes(self.buf), dtype=np.uint8), n)
        return raw, raw.view(self._records)

    def split(self, raw: np.ndarray) -> list[bytes]:
        data, size = raw.tobytes(), len(self.buf)
        return [data[i * size : (i + 1) * size] for i in range(len(data) // size)]

    @functools.cached_property
    def _records(self) -> np.dtype:
        """The message as a numpy record: its fields at their offsets (the rest: the constant bytes)."""
        fields = {name: (np.dtype((dtype, (count,))) if count > 1 else np.dtype(dtype), off)
                  for name, (off, dtype, count) in self.fields.items()}  # fmt: skip
        return np.dtype({"names": list(fields), "formats": [f for f, _ in fields.values()],
                         "offsets": [o for _, o in fields.values()], "itemsize": len(self.buf)})  # fmt: skip

    def one(self, values: dict) -> bytes:
        """One message; a field's value is anything numpy ravels to the field's values."""
        buf = bytearray(self.buf)
        places = self._places
        for name, value in values.items():
            off, dtype, count, packer = places[name]
            if packer is not None and not isinstance(value, (list, tuple, np.ndarray)):
                try:  # one scalar of the field's kind
                    packer.pack_into(buf, off, value)
                    continue
                except struct.error:  # (a float for an integer field: numpy converts it below)
                    pass
            np.frombuffer(buf, dtype, count, off)[:] = np.ravel(value)
        return bytes(buf)

    @functools.cached_property
    def _places(self) -> dict[str, tuple]:
        """name -> (offset, dtype, count, a struct packer for a single scalar, else None)."""
        codes = {"i4": "i", "u4": "I", "u8": "Q", "f8": "d", "u1": "B", "i8": "q"}
        out = {}
        for name, (off, dtype, count) in self.fields.items():
            dt = np.dtype(dtype)
            code = codes.get(dt.str[1:]) if count == 1 else None
            out[name] = (off, dt, count, struct.Struct("<" + code) if code else None)
        return out


class BlockLayout:
    """The fixed-layout messages of a run's blocks — each SignalBlock topic, then the JointState
    rows and each bearing's WrenchStamped rows at the block's decimated samples — laid end to end
    in one buffer. A pass of blocks is then written with a few numpy assignments, however many
    messages it holds; the fixed fields (frames, names, units, sample rate, sample count, the
    wrenches' zero components) are written once, here. One layout serves the blocks of ``n``
    samples with ``rows`` decimated samples each (callers cache one per pair)."""

    # the channels of a decimated row, in the order of ``_row_places``' first eight columns
    ROW_CHANNELS = ("pinion_rotation_angle", "gear_rotation_angle", "pinion_speed", "gear_speed",
                    "pinion_bearing_fx", "pinion_bearing_fy",
                    "gear_bearing_fx", "gear_bearing_fy")  # fmt: skip

    def __init__(self, groups: dict[str, tuple[str, ...]], *, frame_id: str, n: int, rows: int,
                 sample_rate: float) -> None:  # fmt: skip
        self.n, self.rows, self.sample_rate = n, rows, sample_rate
        sensors = [g for g in groups if g.startswith("sensors/")]
        self.head = len(groups) - len(sensors)  # the SignalBlock topics before the rows
        self.topics: list[str] = []  # each message's topic, in order
        self._bounds: list[tuple[int, int]] = []  # each message's (start, end) byte
        # each message's (uint32 word of its stamp, whose stamp: 0 the block's, 1 + r row r's)
        stamps: list[tuple[int, int]] = []
        sequences: list[int] = []  # uint64 word of each SignalBlock's sequence
        self._samples: list[tuple[int, str]] = []  # (float64 word, channel) of each SignalBlock channel
        row_places = np.zeros((rows, 10), dtype=np.intp)  # float64 words: ROW_CHANNELS' values, efforts
        buf = bytearray()

        def add(topic: str, tpl: _CdrTemplate, stamp: int) -> dict[str, int]:
            buf.extend(b"\0" * ((4 - len(buf)) % 8))  # each message at 4 mod 8: its float64s are aligned
            start = len(buf)
            buf.extend(tpl.buf)
            self.topics.append(topic)
            self._bounds.append((start, len(buf)))
            stamps.append(((start + tpl.fields["stamp_sec"][0]) // 4, stamp))
            return {name: start + off for name, (off, _, _) in tpl.fields.items()}

        for g in [g for g in groups if g not in sensors] + [""] + sensors:
            if g == "":  # the standard-type rows, between the two kinds of SignalBlock topic
                for r in range(rows):
                    at = add("joint_states", _joint_state_layout(), 1 + r)
                    words = [at[f] // 8 + i for f in ("position", "velocity", "effort") for i in (0, 1)]
                    row_places[r, [0, 1, 2, 3, 8, 9]] = words
                for body, col in (("pinion", 4), ("gear", 6)):
                    for r in range(rows):
                        at = add(f"{body}_bearing/wrench", _wrench_layout(frame_id), 1 + r)
                        row_places[r, col : col + 2] = at["wrench"] // 8 + np.arange(2)  # force x, y
                continue
            names = groups[g]
            at = add(g, _signal_layout(frame_id, names, _units(names), n), 0)
            buf[at["sample_rate"] : at["sample_rate"] + 8] = struct.pack("<d", sample_rate)
            buf[at["n_samples"] : at["n_samples"] + 4] = struct.pack("<I", n)
            sequences.append(at["sequence"] // 8)
            self._samples += [(at["samples"] // 8 + i * n, c) for i, c in enumerate(names)]
        buf.extend(b"\0" * ((-len(buf)) % 8))  # blocks end to end keep the alignment
        self._template = np.frombuffer(bytes(buf), dtype=np.uint8)
        self._stamp_words = np.array([w for w, _ in stamps], dtype=np.intp)
        self._stamp_source = np.array([src for _, src in stamps], dtype=np.intp)
        self._sequences = np.array(sequences, dtype=np.intp)
        self._row_places = row_places.reshape(-1)

    def messages(self, channel_sets: list[dict[str, np.ndarray]], *, stamps_ns: np.ndarray,
                 sequences: np.ndarray, rows: np.ndarray, speeds: np.ndarray,
                 efforts: np.ndarray) -> list[list[bytes]]:  # fmt: skip
        """Each block's messages (in ``topics`` order) from its channels, its ROS time [ns] and
        sequence, the indices of its decimated samples (blocks, rows), its nominal (pinion, gear)
        speeds [rad/s] and efforts [N m] (blocks, 2)."""
        k, size, n = len(channel_sets), self._template.size, self.n
        raw = np.tile(self._template, k).reshape(k, size)
        words, f8 = raw.view(np.uint32), raw.view(np.float64)  # (blocks, words)
        row_ns = sample_times_ns(0, np.asarray(rows) / self.sample_rate)  # offsets from the block's stamp
        ns = np.asarray(stamps_ns, dtype=np.int64)[:, None] + np.column_stack([np.zeros(k, np.int64), row_ns])
        sec, nsec = _stamps(ns[:, self._stamp_source])
        words[:, self._stamp_words] = sec
        words[:, self._stamp_words + 1] = nsec
        raw.view(np.uint64)[:, self._sequences] = np.asarray(sequences, dtype=np.uint64)[:, None]
        for values, channels in zip(f8, channel_sets, strict=True):
            for w, c in self._samples:
                values[w : w + n] = channels[c]
        if self.rows:
            by_block = zip(channel_sets, rows, strict=True)
            picked = np.array([[ch[c][r] for c in self.ROW_CHANNELS] for ch, r in by_block])  # (blocks, 8, r)
            efforts = np.repeat(np.asarray(efforts)[:, None, :], self.rows, axis=1)
            vals = np.concatenate([picked.transpose(0, 2, 1), efforts], axis=2)  # (blocks, rows, 10)
            vals[:, :, 2:4] += speeds[:, None, :]  # the nominal speeds plus the vibratory ones
            f8[:, self._row_places] = vals.reshape(k, -1)
        data = raw.tobytes()
        return [[data[b * size + a : b * size + e] for a, e in self._bounds] for b in range(k)]


def _stamps(ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return ns // 1_000_000_000, ns % 1_000_000_000


@functools.cache
def _joint_state_layout() -> _CdrTemplate:
    tpl = _CdrTemplate()
    tpl.stamp("stamp")
    tpl.string("")
    tpl.strings(["pinion", "gear"])
    for name in ("position", "velocity", "effort"):
        tpl.array(name, "<f8", 2)
    return tpl


@functools.lru_cache(maxsize=16)
def _wrench_layout(frame_id: str) -> _CdrTemplate:
    tpl = _CdrTemplate()
    tpl.stamp("stamp")
    tpl.string(frame_id)
    tpl.array("wrench", "<f8", 6, sequence=False)  # force x y z, torque x y z
    return tpl


def gearbox_state(
    block: Block, *, stamp_ns: int, frame_id: str, sequence: int, ratio: float, rtf: float
) -> bytes:
    """A serialised GearboxState of a block (its record, and its first sample)."""
    rec: BlockRecord = block.record
    tpl = _state_layout(frame_id, rec.friction_law, rec.model, len(rec.pairs_in_contact))
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return tpl.one({
        "stamp_sec": sec, "stamp_nanosec": nsec, "sequence": sequence,
        "op": [rec.speed, rec.speed / ratio, rec.torque, rec.torque * ratio, rec.oil_temp_c],
        "mesh": [rec.mu_mean, block["mu_in_force"][0], rec.mesh_frequency, block["mesh_phase"][0]],
        "pairs_in_contact": np.array(rec.pairs_in_contact, dtype=np.uint8), "real_time_factor": float(rtf),
    })  # fmt: skip


@functools.lru_cache(maxsize=64)
def _state_layout(frame_id: str, friction_law: str, model: str, pairs: int) -> _CdrTemplate:
    tpl = _CdrTemplate()
    tpl.stamp("stamp")
    tpl.string(frame_id)
    tpl.scalar("sequence", "<u8")
    tpl.array("op", "<f8", 5, sequence=False)  # pinion/gear speed, pinion/gear torque, oil temperature
    tpl.string(friction_law)
    tpl.array("mesh", "<f8", 4, sequence=False)  # mu mean, mu in force, mesh frequency, mesh phase
    tpl.array("pairs_in_contact", "<u1", pairs)
    tpl.string(model)
    tpl.scalar("real_time_factor", "<f8")
    return tpl


def faults_in_force(rec: BlockRecord) -> list[Fault]:
    """The faults in force in a block (its record's fault records, see core.model.gear_faults)."""
    fields = Fault.get_fields_and_field_types()
    return [Fault(**{k: v for k, v in f.items() if k in fields}) for f in rec.faults]


def ground_truth(block: Block, *, stamp_ns: int, sequence: int, hunting_period: int) -> bytes:
    """A serialised GroundTruth: what the model did at the block's first sample, the physical teeth
    of the pairs carrying load, their loads, k, the STE and the faults in force (from the block's
    record). Written straight into its CDR layout; with faults in force, by rclpy (nested types)."""
    rec: BlockRecord = block.record
    on = [i for i, c in enumerate(rec.pairs_in_contact) if c]
    pinion = [rec.pinion_teeth[i] for i in on]
    gear = [rec.gear_teeth[i] for i in on]
    loads = [float(block[f"pair{i}_normal_load"][0]) for i in on]
    k, ste = float(block["mesh_stiffness"][0]), float(block["ste"][0])
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    fractions = [rec.separation_fraction, rec.back_contact_fraction]
    if rec.faults:
        msg = GroundTruth(sequence=sequence, hunting_period=hunting_period, mesh_cycle=rec.mesh_cycle,
                          pinion_teeth_in_contact=pinion, gear_teeth_in_contact=gear, pair_normal_loads=loads,
                          mesh_stiffness=k, static_transmission_error=ste, contact_model=rec.contact,
                          separation_fraction=fractions[0], back_contact_fraction=fractions[1],
                          impacts=rec.impacts, faults=faults_in_force(rec))  # fmt: skip
        msg.header.stamp = TimeMsg(sec=sec, nanosec=nsec)
        return serialize_message(msg)
    return _truth_layout(len(on), rec.contact).one({
        "stamp_sec": sec, "stamp_nanosec": nsec, "sequence": sequence, "mesh_cycle": rec.mesh_cycle,
        "hunting_period": hunting_period, "pinion": pinion, "gear": gear, "loads": loads, "k_ste": [k, ste],
        "fractions": fractions, "impacts": rec.impacts,
    })  # fmt: skip


@functools.lru_cache(maxsize=16)
def _truth_layout(pairs: int, contact: str) -> _CdrTemplate:
    tpl = _CdrTemplate()
    tpl.stamp("stamp")
    tpl.string("")
    tpl.scalar("sequence", "<u8")
    tpl.scalar("mesh_cycle", "<u8")
    tpl.scalar("hunting_period", "<u4")
    tpl.array("pinion", "<i4", pairs)
    tpl.array("gear", "<i4", pairs)
    tpl.array("loads", "<f8", pairs)
    tpl.array("k_ste", "<f8", 2, sequence=False)  # mesh stiffness, static transmission error
    tpl.string(contact)
    tpl.array("fractions", "<f8", 2, sequence=False)  # separation, back-side contact
    tpl.scalar("impacts", "<u4")
    tpl.array("faults", "<u1", 0)  # Fault[]: none
    return tpl


def diagnostics(st: RunStatus, *, name: str) -> DiagnosticArray:
    """The run's status as /diagnostics: ERROR when the model is unhealthy, WARN in real time with
    deadline misses or a computation slower than real time, and WARN when the teeth lost contact
    (separated, or struck on their coast flanks) since the previous status."""
    status = DiagnosticStatus(name=name, hardware_id="geardyn_ros virtual gearbox")
    contact_loss = st.separation_fraction > 0 or st.back_contact_fraction > 0
    if not st.healthy:
        status.level = DiagnosticStatus.ERROR
    elif (st.realtime and (st.misses > 0 or st.compute_rtf < 1.0)) or contact_loss:
        status.level = DiagnosticStatus.WARN
    else:
        status.level = DiagnosticStatus.OK
    status.message = st.message
    if st.healthy and contact_loss:
        status.message = (f"{st.message}; contact loss: teeth separated {100 * st.separation_fraction:.1f} % "
                          f"of the time, coast flanks in contact {100 * st.back_contact_fraction:.1f} %, "
                          f"{st.impacts} impacts")  # fmt: skip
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
        "contact_model": st.contact,
        "contact_separation_fraction": f"{st.separation_fraction:.4f}",
        "contact_back_fraction": f"{st.back_contact_fraction:.4f}",
        "contact_impacts": str(st.impacts),
    }
    status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    arr = DiagnosticArray(status=[status])
    arr.header.stamp = time_msg(st.stamp_ns)
    return arr
