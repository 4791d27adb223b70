"""The node's topics, and engine blocks turned into their serialised messages.

One place decides what a block publishes, so the live node, a recording made by the node and an
offline ``geardyn simulate --out run.mcap`` carry the same messages. Messages are serialised once
per block (CDR bytes) by a :class:`RosEncoder` that the publisher sink and the bag sink share.
The SignalBlock topics and their channels come from the channel registry (core.channels).
"""

from __future__ import annotations

import dataclasses
import importlib
import itertools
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
        self._layouts: dict[tuple[int, int], conv.BlockLayout] = {}  # (samples, decimated rows) -> layout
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
        keys = tuple(blocks[0].block.channels)
        if keys != self._group_keys:  # the channel set of a run is fixed: its grouping and layouts too
            self._group_keys, self._groups, self._layouts = keys, topic_groups(keys), {}
        rows = [conv.decimation_indices(rb.block, self.run.decimated_rate) for rb in blocks]
        shapes = [(rb.block.n, r.size) for rb, r in zip(blocks, rows, strict=True)]
        fixed: list[list[bytes]] = []
        a = 0
        for shape, run in itertools.groupby(shapes):  # blocks of one shape: one layout, one fill
            e = a + len(list(run))
            fixed += self._fixed(blocks[a:e], rows[a:e], shape)
            a = e
        fid, ratio = self.settings.frame_id, self.system.geometry.gear_ratio
        clocks = conv.clocks([rb.stamp_ns for rb in blocks]) if self.settings.clock else None
        out = []
        for j, (rb, msgs, shape) in enumerate(zip(blocks, fixed, shapes, strict=True)):
            layout = self._layouts[shape]
            pairs, cut = list(zip(layout.topics, msgs, strict=True)), layout.head  # the pulses after the head
            state = conv.gearbox_state(rb.block, stamp_ns=rb.stamp_ns, frame_id=fid, sequence=rb.index,
                                       ratio=ratio, rtf=rb.rtf)  # fmt: skip
            truth = conv.ground_truth(rb.block, stamp_ns=rb.stamp_ns, sequence=rb.index,
                                      hunting_period=self.hunting_period)  # fmt: skip
            out.append(([(CLOCK_TOPIC[0], clocks[j])] if clocks else []) + pairs[:cut] + self._pulses(rb)
                       + pairs[cut:] + [("state", state), ("truth", truth)])  # fmt: skip
        return out

    def _fixed(self, blocks: list[RunBlock], rows: list[np.ndarray],
               shape: tuple[int, int]) -> list[list[bytes]]:  # fmt: skip
        """The fixed-layout messages (SignalBlocks, JointState and wrench rows) of blocks of one
        shape: (samples, decimated rows)."""
        layout = self._layouts.get(shape)
        if layout is None:
            layout = conv.BlockLayout(self._groups, frame_id=self.settings.frame_id, n=shape[0],
                                      rows=shape[1], sample_rate=blocks[0].block.sample_rate)  # fmt: skip
            self._layouts[shape] = layout
        ratio = self.system.geometry.gear_ratio
        recs = [rb.block.record for rb in blocks]
        return layout.messages(
            [rb.block.channels for rb in blocks],
            stamps_ns=np.array([rb.stamp_ns for rb in blocks], dtype=np.int64),
            sequences=np.array([rb.index for rb in blocks], dtype=np.uint64),
            rows=np.array(rows).reshape(len(blocks), shape[1]),
            speeds=np.array([(r.speed, r.speed / ratio) for r in recs]),
            efforts=np.array([(r.drive_torque, r.torque * ratio) for r in recs]),
        )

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

    def status(self, st: RunStatus) -> bytes:
        """The serialised /diagnostics message of a status."""
        if self._last_status is not None and self._last_status[0] is st:
            return self._last_status[1]
        msg = conv.diagnostics(st, name=self.settings.diagnostics_name)
        data = serialize_message(msg)
        self._last_status = (st, data)
        return data
