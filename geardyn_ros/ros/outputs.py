"""The node's topics, and engine blocks turned into their serialised messages.

One place decides what a block publishes, so the live node, a recording made by the node and an
offline ``geardyn simulate --out run.mcap`` carry the same messages. Messages are serialised once
per block (CDR bytes) by a :class:`RosEncoder` that the publisher sink and the bag sink share.
The SignalBlock topics and their channels come from the channel registry (core.channels).
"""

from __future__ import annotations

import dataclasses
import importlib

from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock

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
        self._last: tuple[RunBlock, list] | None = None
        self._group_keys: tuple[str, ...] = ()
        self._groups: dict[str, tuple[str, ...]] = {}
        self._last_status: tuple[RunStatus, bytes] | None = None

    def messages(self, rb: RunBlock) -> list[tuple[str, bytes]]:
        """``(relative topic, CDR bytes)`` of one block, in publication order (``/clock`` first
        in simulated time, absolute)."""
        if self._last is not None and self._last[0] is rb:
            return self._last[1]
        block, stamp_ns, k = rb.block, rb.stamp_ns, rb.index
        fs, fid = block.sample_rate, self.settings.frame_id
        out: list[tuple[str, bytes]] = []
        if self.settings.clock:
            out.append((CLOCK_TOPIC[0], serialize_message(Clock(clock=conv.time_msg(stamp_ns)))))
        keys = tuple(block.channels)
        if keys != self._group_keys:  # the channel set of a run is fixed: its grouping too
            self._group_keys, self._groups = keys, topic_groups(keys)
        groups = self._groups

        def signal(group: str) -> tuple[str, bytes]:
            return group, conv.signal_block(
                block.channels, groups[group], stamp_ns=stamp_ns, frame_id=fid, sequence=k, sample_rate=fs
            )

        out += [signal(g) for g in groups if not g.startswith("sensors/")]
        for shaft, times in rb.tach_edges.items():
            times_ns = conv.sample_times_ns(stamp_ns, times - block.t0)
            pulses = conv.tach_pulses(
                shaft, times_ns, stamp_ns=stamp_ns, frame_id=fid, ppr=self.run.tach_pulses_per_rev
            )
            out.append((f"tach/{shaft}_pulses", pulses))
        rec = block.record
        idx = conv.decimation_indices(block, self.run.decimated_rate)
        ratio = self.system.geometry.gear_ratio
        joints = conv.joint_states(
            block,
            idx,
            stamp0_ns=stamp_ns,
            speeds=(rec.speed, rec.speed / ratio),
            torques=(rec.drive_torque, rec.torque * ratio),
        )
        out += [("joint_states", m) for m in joints]
        for body, msgs in conv.wrenches(block, idx, stamp0_ns=stamp_ns, frame_id=fid).items():
            out += [(f"{body}_bearing/wrench", m) for m in msgs]
        out += [signal(g) for g in groups if g.startswith("sensors/")]
        state = conv.gearbox_state(
            block, stamp_ns=stamp_ns, frame_id=fid, sequence=k, ratio=ratio, rtf=rb.rtf
        )
        out.append(("state", state))
        truth = conv.ground_truth(block, stamp_ns=stamp_ns, sequence=k, hunting_period=self.hunting_period)
        out.append(("truth", truth))
        self._last = (rb, out)
        return out

    def status(self, st: RunStatus) -> bytes:
        """The serialised /diagnostics message of a status."""
        if self._last_status is not None and self._last_status[0] is st:
            return self._last_status[1]
        msg = conv.diagnostics(st, name=self.settings.diagnostics_name)
        data = serialize_message(msg)
        self._last_status = (st, data)
        return data
