"""The node's topics, and engine blocks turned into their serialised messages.

One place decides what a block publishes, so the live node, a recording made by the node and an
offline ``geardyn simulate --out run.mcap`` carry the same messages. Messages are serialised once
per block (CDR bytes) by a :class:`RosEncoder` that the publisher sink and the bag sink share.
The SignalBlock topics and their channels come from the channel registry (core.channels).
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Sequence

import numpy as np
from rclpy.serialization import serialize_message

from ..core import GearSystem
from ..core.channels import topic_groups
from ..core.teeth import hunting_period
from ..engine import RunBlock, RunSettings, RunStatus
from . import messages as conv

__all__ = [
    "CLOCK_TOPIC",
    "DIAGNOSTICS_TOPIC",
    "NAMESPACE",
    "OutputSettings",
    "RosEncoder",
    "block_topics",
    "message_class",
]

NAMESPACE = "/gearbox"
DIAGNOSTICS_TOPIC = ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")
CLOCK_TOPIC = ("/clock", "rosgraph_msgs/msg/Clock")
_SIGNAL_BLOCK = "geardyn_msgs/msg/SignalBlock"


def block_topics() -> dict[str, str]:
    """Topic (relative to the node's namespace) -> message type, in publication order."""
    groups = topic_groups()
    first = {g: _SIGNAL_BLOCK for g in groups if not g.startswith("sensors/")}
    sensors = {g: _SIGNAL_BLOCK for g in groups if g.startswith("sensors/")}
    return {
        **first,
        "tach/pinion_pulses": "geardyn_msgs/msg/TachPulses",
        "tach/gear_pulses": "geardyn_msgs/msg/TachPulses",
        "joint_states": "sensor_msgs/msg/JointState",
        "pinion_bearing/wrench": "geometry_msgs/msg/WrenchStamped",
        "gear_bearing/wrench": "geometry_msgs/msg/WrenchStamped",
        **sensors,
        "state": "geardyn_msgs/msg/GearboxState",
        "truth": "geardyn_msgs/msg/GroundTruth",
    }


def message_class(type_name: str):
    """The Python class of ``pkg/msg/Type`` (ImportError/AttributeError if not installed)."""
    parts = type_name.split("/")
    pkg, typ = (parts[0], parts[-1]) if len(parts) in (2, 3) else (None, None)
    if pkg is None:
        raise ValueError(f"message type {type_name!r} is not of the form pkg/msg/Type")
    return getattr(importlib.import_module(f"{pkg}.msg"), typ)


@dataclasses.dataclass(frozen=True)
class OutputSettings:
    """What the ROS side adds to the run settings: the frame of vector channels, whether /clock
    is part of the run (simulated time), and the diagnostics' name."""

    frame_id: str = "gearbox_loa"
    clock: bool = False
    diagnostics_name: str = "gearbox: virtual gearbox"


class RosEncoder:
    """Serialised messages of every block of one run, built once per block and shared by the
    sinks that publish and record them."""

    def __init__(self, system: GearSystem, run: RunSettings, settings: OutputSettings | None = None) -> None:
        self.system = system
        self.run = run
        self.settings = settings or OutputSettings()
        g = system.geometry
        self.hunting_period = hunting_period(g.z_p, g.z_g)
        self._cache: dict[int, tuple[RunBlock, list]] = {}  # block index -> (block, its messages)
        self._group_keys: tuple[str, ...] = ()
        self._groups: dict[str, tuple[str, ...]] = {}
        self._last_status: tuple[RunStatus, bytes] | None = None

    def messages(self, rb: RunBlock) -> list[tuple[str, bytes]]:
        """``(relative topic, CDR bytes)`` of one block, in publication order (``/clock`` first
        in simulated time, absolute)."""
        hit = self._cache.get(rb.index)
        if hit is None or hit[0] is not rb:
            self.encode([rb])
        return self._cache[rb.index][1]

    def encode(self, blocks: Sequence[RunBlock]) -> None:
        """Serialise the messages of consecutive ``blocks`` now, for ``messages`` to return: those of
        blocks of one length together where that costs less (each SignalBlock topic's in one
        template fill), the same bytes as one by one."""
        if all((hit := self._cache.get(rb.index)) is not None and hit[0] is rb for rb in blocks):
            return
        blocks = list(blocks)
        self._cache = {rb.index: (rb, msgs) for rb, msgs in zip(blocks, self._encode(blocks), strict=True)}

    def _encode(self, blocks: list[RunBlock]) -> list[list[tuple[str, bytes]]]:
        first = blocks[0].block
        keys = tuple(first.channels)
        if keys != self._group_keys:  # the channel set of a run is fixed: its grouping too
            self._group_keys, self._groups = keys, topic_groups(keys)
        groups = self._groups
        fid = self.settings.frame_id
        together = len(blocks) > 1 and all(rb.block.n == first.n for rb in blocks)
        out: list[list[tuple[str, bytes]]] = [[] for _ in blocks]

        def signals(sensors: bool) -> None:
            for g, names in groups.items():
                if g.startswith("sensors/") != sensors:
                    continue
                if together:
                    msgs = conv.signal_blocks([rb.block.channels for rb in blocks], names, frame_id=fid,
                                              stamps_ns=[rb.stamp_ns for rb in blocks],
                                              sequences=[rb.index for rb in blocks],
                                              sample_rate=first.sample_rate)  # fmt: skip
                else:
                    msgs = [conv.signal_block(rb.block.channels, names, stamp_ns=rb.stamp_ns, frame_id=fid,
                                              sequence=rb.index, sample_rate=rb.block.sample_rate)
                            for rb in blocks]  # fmt: skip
                for o, m in zip(out, msgs, strict=True):
                    o.append((g, m))

        if self.settings.clock:
            for o, m in zip(out, conv.clocks([rb.stamp_ns for rb in blocks]), strict=True):
                o.append((CLOCK_TOPIC[0], m))
        signals(sensors=False)
        for o, rb, decimated in zip(out, blocks, self._decimated(blocks), strict=True):
            o += self._pulses(rb) + decimated
        signals(sensors=True)
        ratio = self.system.geometry.gear_ratio
        for o, rb in zip(out, blocks, strict=True):
            state = conv.gearbox_state(rb.block, stamp_ns=rb.stamp_ns, frame_id=fid, sequence=rb.index,
                                       ratio=ratio, rtf=rb.rtf)  # fmt: skip
            truth = conv.ground_truth(rb.block, stamp_ns=rb.stamp_ns, sequence=rb.index,
                                      hunting_period=self.hunting_period)  # fmt: skip
            o += [("state", state), ("truth", truth)]
        return out

    def _pulses(self, rb: RunBlock) -> list[tuple[str, bytes]]:
        """A block's tachometer pulses, one message a shaft."""
        block, fid = rb.block, self.settings.frame_id
        out = []
        for shaft, times in rb.tach_edges.items():
            times_ns = conv.sample_times_ns(rb.stamp_ns, times - block.t0)
            pulses = conv.tach_pulses(
                shaft, times_ns, stamp_ns=rb.stamp_ns, frame_id=fid, ppr=self.run.tach_pulses_per_rev
            )
            out.append((f"tach/{shaft}_pulses", pulses))
        return out

    def _decimated(self, blocks: list[RunBlock]) -> list[list[tuple[str, bytes]]]:
        """Each block's JointState and bearing wrenches at the decimated rate (the rows of all the
        blocks filled at once: ``conv.joint_states``' and ``conv.wrenches``' bytes)."""
        idxs = [conv.decimation_indices(rb.block, self.run.decimated_rate) for rb in blocks]
        ratio = self.system.geometry.gear_ratio
        if len(blocks) == 1:  # (the same bytes, for less work than gathering rows)
            rb, idx, rec = blocks[0], idxs[0], blocks[0].block.record
            joints = conv.joint_states(rb.block, idx, stamp0_ns=rb.stamp_ns,
                                       speeds=(rec.speed, rec.speed / ratio),
                                       torques=(rec.drive_torque, rec.torque * ratio))  # fmt: skip
            wrenches = conv.wrenches(rb.block, idx, stamp0_ns=rb.stamp_ns, frame_id=self.settings.frame_id)
            one = [("joint_states", m) for m in joints]
            return [one + [(f"{body}_bearing/wrench", m) for body, msgs in wrenches.items() for m in msgs]]
        counts = [i.size for i in idxs]
        stamps = np.concatenate([conv.sample_times_ns(rb.stamp_ns, i / rb.block.sample_rate)
                                 for rb, i in zip(blocks, idxs, strict=True)])  # fmt: skip

        def column(name: str) -> np.ndarray:
            return np.concatenate([rb.block[name][i] for rb, i in zip(blocks, idxs, strict=True)])

        def per_row(values: list) -> np.ndarray:
            return np.repeat(np.array(values, dtype=float), counts, axis=0)

        recs = [rb.block.record for rb in blocks]
        joints = conv.joint_state_rows(
            stamps,
            np.column_stack([column("pinion_rotation_angle"), column("gear_rotation_angle")]),
            np.column_stack([per_row([r.speed for r in recs]) + column("pinion_speed"),
                             per_row([r.speed / ratio for r in recs]) + column("gear_speed")]),
            per_row([(r.drive_torque, r.torque * ratio) for r in recs]),
        )  # fmt: skip
        topics = [("joint_states", joints)]
        for body in ("pinion", "gear"):
            msgs = conv.wrench_rows(stamps, column(f"{body}_bearing_fx"), column(f"{body}_bearing_fy"),
                                    frame_id=self.settings.frame_id)  # fmt: skip
            topics.append((f"{body}_bearing/wrench", msgs))
        out, a = [], 0
        for m in counts:
            out.append([(topic, msg) for topic, msgs in topics for msg in msgs[a : a + m]])
            a += m
        return out

    def status(self, st: RunStatus) -> bytes:
        """The serialised /diagnostics message of a status."""
        if self._last_status is not None and self._last_status[0] is st:
            return self._last_status[1]
        msg = conv.diagnostics(st, name=self.settings.diagnostics_name)
        data = serialize_message(msg)
        self._last_status = (st, data)
        return data
