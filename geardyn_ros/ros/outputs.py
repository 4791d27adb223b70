"""The node's topics, and stepper blocks turned into their serialised messages.

One place decides what a block publishes, so the live node, a recording made by the node
and an offline ``geardyn simulate --out run.mcap`` carry the same messages. Messages are
serialised once (CDR bytes): the node publishes the bytes and the recorder stores them.
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable

import numpy as np
from rclpy.serialization import serialize_message

from ..core import GearSystem, SensorSuite
from ..core.block import Block
from ..core.sensors import PROBES
from ..core.teeth import hunting_period
from . import messages as conv

__all__ = [
    "BLOCK_TOPICS",
    "DIAGNOSTICS_TOPIC",
    "SENSOR_GROUPS",
    "BlockOutputs",
    "OutputSettings",
    "message_class",
]

# what the rig's transducers read (core.sensors): probe gap voltages, housing acceleration
SENSOR_GROUPS: dict[str, tuple[str, ...]] = {
    "sensors/probes": tuple(f"{p}_probe" for p in PROBES),
    "sensors/accelerometer": ("housing_acceleration",),
}
# topic (relative to the node's namespace) -> message type
BLOCK_TOPICS: dict[str, str] = {
    **{g: "geardyn_msgs/msg/SignalBlock" for g in (*conv.SIGNAL_GROUPS, "tach", *SENSOR_GROUPS)},
    "tach/pinion_pulses": "geardyn_msgs/msg/TachPulses",
    "tach/gear_pulses": "geardyn_msgs/msg/TachPulses",
    "joint_states": "sensor_msgs/msg/JointState",
    "pinion_bearing/wrench": "geometry_msgs/msg/WrenchStamped",
    "gear_bearing/wrench": "geometry_msgs/msg/WrenchStamped",
    "state": "geardyn_msgs/msg/GearboxState",
    "truth": "geardyn_msgs/msg/GroundTruth",
}
DIAGNOSTICS_TOPIC = ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")
CLOCK_TOPIC = ("/clock", "rosgraph_msgs/msg/Clock")


def message_class(type_name: str):
    """The Python class of ``pkg/msg/Type`` (ImportError/AttributeError if not installed)."""
    parts = type_name.split("/")
    pkg, typ = (parts[0], parts[-1]) if len(parts) in (2, 3) else (None, None)
    if pkg is None:
        raise ValueError(f"message type {type_name!r} is not of the form pkg/msg/Type")
    return getattr(importlib.import_module(f"{pkg}.msg"), typ)


@dataclasses.dataclass(frozen=True)
class OutputSettings:
    frame_id: str = "gearbox_loa"
    decimated_rate: float = 1000.0  # JointState / WrenchStamped rate [Hz]
    tach_pulses_per_rev: int = 1
    tach_duty: float = 0.1


class BlockOutputs:
    """Serialised messages of every block topic for successive blocks of one run."""

    def __init__(self, system: GearSystem, settings: OutputSettings, *, seed: int = 0) -> None:
        self.system = system
        self.settings = settings
        self.seed = seed
        self._tach_count: dict[str, float] = {}
        self._sensors: SensorSuite | None = None
        self._sensed: dict[str, np.ndarray] = {}
        g = system.geometry
        self.hunting_period = hunting_period(g.z_p, g.z_g)

    def with_sensors(self, block: Block) -> Block:
        """``block`` with the transducer channels published for it by the last ``messages``
        call (for other sinks, so the sensors run once per block)."""
        return dataclasses.replace(block, channels={**block.channels, **self._sensed})

    def messages(self, block: Block, *, stamp_ns: int, sequence: int, rtf: float) -> list[tuple[str, bytes]]:
        """``(relative topic, CDR bytes)`` of one block, in publication order. ``stamp_ns`` is
        the ROS time of the block's first sample."""
        s, fs, fid = self.settings, block.sample_rate, self.settings.frame_id
        ser: Callable = serialize_message
        out: list[tuple[str, bytes]] = []
        if self._sensors is None:
            self._sensors = SensorSuite(self.system.config.sensors, fs, seed=self.seed)
        k0 = round(block.t0 * fs)  # the block's first sample in the run: keys the seeded noise
        sensed = self._sensed = self._sensors.process(block, k0)
        for group, names in conv.SIGNAL_GROUPS.items():
            msg = conv.signal_block(
                block.channels, names, stamp_ns=stamp_ns, frame_id=fid, sequence=sequence, sample_rate=fs
            )
            out.append((group, ser(msg)))
        ppr = s.tach_pulses_per_rev
        waves, edges = conv.tach_signals(block, ppr, s.tach_duty, self._tach_count)
        tach = conv.signal_block(
            waves,
            ("pinion_tach", "gear_tach"),
            stamp_ns=stamp_ns,
            frame_id=fid,
            sequence=sequence,
            sample_rate=fs,
            units={"pinion_tach": "V", "gear_tach": "V"},
        )
        out.append(("tach", ser(tach)))
        for i, (shaft, times) in enumerate(edges.items()):
            times = self._sensors.jitter(times, k0, i)
            times_ns = conv.sample_times_ns(stamp_ns, times - block.t0)
            pulses = conv.tach_pulses(shaft, times_ns, stamp_ns=stamp_ns, frame_id=fid, ppr=ppr)
            out.append((f"tach/{shaft}_pulses", ser(pulses)))
        idx = conv.decimation_indices(block, s.decimated_rate)
        info = block.info
        ratio = self.system.geometry.gear_ratio
        joints = conv.joint_states(
            block,
            idx,
            stamp0_ns=stamp_ns,
            speeds=(info["speed"], info["speed"] / ratio),
            torques=(info["torque"], info["torque"] * ratio),
        )
        out += [("joint_states", m) for m in joints]
        for body, msgs in conv.wrenches(block, idx, stamp0_ns=stamp_ns, frame_id=fid).items():
            out += [(f"{body}_bearing/wrench", m) for m in msgs]
        for group, names in SENSOR_GROUPS.items():
            msg = conv.signal_block(
                sensed, names, stamp_ns=stamp_ns, frame_id=fid, sequence=sequence, sample_rate=fs
            )
            out.append((group, ser(msg)))
        state = conv.gearbox_state(
            block, stamp_ns=stamp_ns, frame_id=fid, sequence=sequence, ratio=ratio, rtf=rtf
        )
        out.append(("state", ser(state)))
        teeth = self.system.slot_teeth(block["mesh_cycle"][0])
        truth = conv.ground_truth(block, stamp_ns=stamp_ns, sequence=sequence, teeth=teeth,
                                  hunting_period=self.hunting_period,
                                  faults=conv.faults_in_force(info))  # fmt: skip
        out.append(("truth", ser(truth)))
        return out
