"""A recorded bag turned back into blocks for the Rerun sink (``geardyn view FILE.mcap``).

This is a block source like the engine: the SignalBlock topics of one namespace (those the
channel registry names) and its ``state`` are joined by block sequence number, and each block
gets its record from the state. A bag holds no per-pair channels: the recorded total mesh force
is shared among the pairs in contact by the static contact analysis at the block's operating
point, as the pair channels. The mesh phase of each sample is the block's recorded phase
advanced at the mesh frequency.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from rclpy.serialization import deserialize_message

from ..bag import Bag, BagError
from ..core import GearSystem, OperatingCondition, parse_config
from ..core.block import Block, BlockRecord
from ..core.channels import topic_groups

__all__ = ["bag_blocks", "bag_system"]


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


def bag_blocks(bag: Bag, system: GearSystem) -> Iterator[tuple[Block, int]]:
    """(block with its record, stamp of its first sample [ns]) for every recorded block."""
    from geardyn_msgs.msg import GearboxState, SignalBlock

    ns = _namespace(bag)
    signals = tuple(topic_groups())
    topics = [t for t in (f"{ns}/{k}" for k in (*signals, "state")) if t in bag.info().topics]
    models: dict[OperatingCondition, object] = {}
    pending: dict[int, dict] = {}
    for m in bag.messages(topics):
        kind = m.topic[len(ns) + 1 :]
        msg = deserialize_message(m.data, GearboxState if kind == "state" else SignalBlock)
        entry = pending.setdefault(msg.sequence, {})
        entry[kind] = msg
        if len(entry) == len(topics):  # every topic of this block is in
            del pending[msg.sequence]
            yield _block(entry, signals, system, models)


def _block(entry: dict, signals, system: GearSystem, models: dict) -> tuple[Block, int]:
    state = entry["state"]
    channels: dict[str, np.ndarray] = {}
    fs = n = None
    for kind in signals:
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
    law = state.friction_law
    op = OperatingCondition(
        speed=state.pinion_speed,
        torque=state.pinion_torque,
        oil_temp_c=state.oil_temperature,
        friction_law=law,
        mu=state.friction_coefficient_mean if law == "constant" else None,
        kind=state.model or "mdof",
    )
    model = models.get(op)
    if model is None:
        model = models[op] = system.model(op)
    table = model.table
    g = system.geometry
    pairs = np.asarray(state.pairs_in_contact, dtype=bool)
    u = channels["mesh_phase"][:, None] * g.base_pitch + table.offsets  # each sample, each slot
    share = np.nan_to_num(table.along_path(u.ravel(), table.load)).reshape(u.shape)
    share = np.where(pairs[None, : u.shape[1]], share, 0.0) if pairs.size >= u.shape[1] else share
    total = share.sum(axis=1, keepdims=True)
    loads = (
        np.divide(share, total, out=np.zeros_like(share), where=total > 0)
        * channels["mesh_normal_force"][:, None]
    )
    for i in range(u.shape[1]):
        channels[f"pair{i}_normal_load"] = loads[:, i]
        channels[f"pair{i}_friction_force"] = channels["mu_in_force"] * loads[:, i]
    record = BlockRecord(
        op=op,
        friction_law=law,
        mu_mean=state.friction_coefficient_mean,
        mesh_frequency=state.mesh_frequency,
        pinion_eccentricity_m=0.0,
        gear_eccentricity_m=0.0,
        pairs_in_contact=tuple(bool(p) for p in pairs),
        ltv_model=model,
        static_mesh_load=float(table.total_load),
    )
    block = Block(t0=stamp * 1e-9, sample_rate=fs, channels=channels, sequence=state.sequence, record=record)
    return block, stamp


def view_bag(paths, target: str, settings=None) -> dict:
    """Send a bag to a Rerun target (viewer or .rrd) with the default layout."""
    from ..core.channels import view_groups
    from .rerun_sink import RerunSink, open_recording

    bag = Bag(paths)
    system = bag_system(bag)
    blocks = bag_blocks(bag, system)
    first = next(blocks, None)
    if first is None:
        raise BagError(f"{', '.join(bag.info().files)}: no complete blocks to show")
    block, stamp = first
    rec, handle = open_recording(
        target, system, recording_id=Path(bag.files[0]).stem, groups=tuple(view_groups(block.channels))
    )
    kind = "timestamp" if stamp > 10**17 else "duration"  # ROS time since the epoch, or simulated from 0
    sink = RerunSink(system, rec, settings, time_kind=kind)
    count = 0
    for block, stamp in itertools.chain([first], blocks):
        sink.log_block(block, stamp)
        count += 1
    sink.close()
    return {"blocks": count, "samples": sink.logged_samples, "target": target, "server": handle}
