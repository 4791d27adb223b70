"""A recorded bag turned back into blocks for the Rerun sink (``geardyn view FILE.mcap``).

The signal-block topics of one namespace (``probes``, ``bearing_forces``, ``mesh``) and its
``state`` are joined by block sequence number. A bag holds no per-pair channels: the gear view
shares the recorded total mesh force by the static contact analysis (see RerunSink). The mesh
phase of each sample is the block's recorded phase advanced at the mesh frequency.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from rclpy.serialization import deserialize_message

from ..bag import Bag, BagError
from ..core import GearSystem, parse_config
from ..core.block import Block

__all__ = ["bag_blocks", "bag_system"]

_SIGNALS = ("probes", "bearing_forces", "mesh", "sensors/probes", "sensors/accelerometer")


def bag_system(bag: Bag) -> GearSystem:
    """The gear system a geardyn bag was recorded with."""
    run = bag.info().geardyn()
    if run is None:
        files = ", ".join(bag.info().files)
        raise BagError(f"{files}: no geardyn configuration in the bag (not made by geardyn)")
    return GearSystem.from_config(parse_config(run["configuration"]))


def _namespace(bag: Bag) -> str:
    states = [t for t, info in bag.info().topics.items() if info.type_name == "geardyn_msgs/msg/GearboxState"]
    if not states:
        files = ", ".join(bag.info().files)
        raise BagError(f"{files}: no geardyn_msgs/GearboxState topic to join the blocks by")
    return states[0].rsplit("/", 1)[0]


def bag_blocks(bag: Bag) -> Iterator[tuple[Block, int, list[bool]]]:
    """(block, stamp of its first sample [ns], pairs in contact) for every recorded block."""
    from geardyn_msgs.msg import GearboxState, SignalBlock

    ns = _namespace(bag)
    topics = [t for t in (f"{ns}/{k}" for k in (*_SIGNALS, "state")) if t in bag.info().topics]
    pending: dict[int, dict] = {}
    for m in bag.messages(topics):
        kind = m.topic[len(ns) + 1 :]
        msg = deserialize_message(m.data, GearboxState if kind == "state" else SignalBlock)
        entry = pending.setdefault(msg.sequence, {})
        entry[kind] = msg
        if len(entry) == len(topics):  # every topic of this block is in
            del pending[msg.sequence]
            yield _block(entry)


def _block(entry: dict) -> tuple[Block, int, list[bool]]:
    state = entry["state"]
    channels: dict[str, np.ndarray] = {}
    fs = n = None
    for kind in _SIGNALS:
        msg = entry.get(kind)
        if msg is None:
            continue
        fs, n = msg.sample_rate, msg.n_samples
        data = np.asarray(msg.samples, dtype=float).reshape(len(msg.channel_names), n)
        channels.update(dict(zip(msg.channel_names, data, strict=True)))
    if n is None:
        raise BagError("a block with a state but no signal blocks")
    stamp = state.header.stamp.sec * 1_000_000_000 + state.header.stamp.nanosec
    channels["mesh_phase"] = (state.mesh_phase + state.mesh_frequency * np.arange(n) / fs) % 1.0
    channels["mu_in_force"] = np.full(n, state.friction_coefficient_in_force)
    info = {
        "speed": state.pinion_speed, "torque": state.pinion_torque, "oil_temp_c": state.oil_temperature,
        "model": state.model, "friction_law": state.friction_law, "mu_mean": state.friction_coefficient_mean,
        "mesh_frequency": state.mesh_frequency,
    }  # fmt: skip
    block = Block(t0=stamp * 1e-9, sample_rate=fs, channels=channels, info=info)
    return block, stamp, list(state.pairs_in_contact)


def view_bag(paths, target: str, settings=None) -> dict:
    """Send a bag to a Rerun target (viewer or .rrd) with the default layout."""
    from .rerun_sink import RerunSink, _groups, open_recording

    bag = Bag(paths)
    system = bag_system(bag)
    blocks = bag_blocks(bag)
    first = next(blocks, None)
    if first is None:
        raise BagError(f"{', '.join(bag.info().files)}: no complete blocks to show")
    block, stamp, pairs = first
    rec, handle = open_recording(
        target, system, recording_id=Path(bag.files[0]).stem, groups=_groups(block.channels)
    )
    kind = "timestamp" if stamp > 10**17 else "duration"  # ROS time since the epoch, or simulated from 0
    sink = RerunSink(system, rec, settings, time_kind=kind)
    count = 0
    for block, stamp, pairs in itertools.chain([first], blocks):
        sink.log_block(block, stamp, pairs_in_contact=pairs)
        count += 1
    sink.close()
    return {"blocks": count, "samples": sink.logged_samples, "target": target, "server": handle}
