"""Offline runs into bags: the node's topics, as fast as possible, with no ROS graph.

The same engine, encoder and bag sink as the node, block for block, so a bag from
``geardyn simulate --out run.mcap`` holds the messages the node publishes (and records) in
``time_mode:=sim`` with the same settings.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from ..bag import BagWriter, ProcessBagWriter, QosSpec
from ..core import GearSystem, OperatingCondition
from ..engine import RunSettings
from ..engine.sources import Ramp
from .outputs import NAMESPACE, OutputSettings, RosEncoder
from .recording import BagSink, run_metadata

__all__ = ["bag_settings", "bag_sink"]


def bag_settings(
    settings: RunSettings, *, frame_id: str, ramp: Ramp | None = None, extra: dict | None = None
) -> dict:
    """The run settings as a bag's metadata records them (``--from-bag`` reads them back)."""
    return {
        "sample_rate": settings.sample_rate,
        "block_duration": settings.block_duration,
        "model": settings.model,
        "initial": settings.initial,
        "ramp": dataclasses.asdict(ramp) if ramp else None,
        "frame_id": frame_id,
        "decimated_rate": settings.decimated_rate,
        "tach_pulses_per_rev": settings.tach_pulses_per_rev,
        "tach_duty": settings.tach_duty,
        **(extra or {}),
    }


def bag_sink(
    system: GearSystem,
    settings: RunSettings,
    out: Path,
    *,
    initial: OperatingCondition,
    frame_id: str = "gearbox_loa",
    compression: str = "zstd",
    split_size: int | None = None,
    split_duration: float | None = None,
    command: str = "",
    ramp: Ramp | None = None,
    extra: dict | None = None,
    created: str | None = None,
    process: bool = False,
) -> BagSink:
    """A bag sink writing the node's block topics under /gearbox to ``out``. ``created``: a fixed
    text for the metadata's creation time (a sweep's: the bag then depends on its inputs only).
    ``process``: the bag is written by a process of its own, on another core, while this one steps
    (a long run; a short one, as a sweep's, would spend more on starting it than it saves)."""
    writer = (ProcessBagWriter if process else BagWriter)(
        out,
        compression=compression,
        split_size=split_size,
        split_duration=split_duration,
        metadata=run_metadata(
            source="simulate",
            system=system,
            op=initial,
            seed=settings.seed,
            settings=bag_settings(settings, frame_id=frame_id, ramp=ramp, extra=extra),
            command=command,
            created=created,
        ),
    )
    encoder = RosEncoder(system, settings, OutputSettings(frame_id=frame_id))
    return BagSink(writer, encoder, namespace=NAMESPACE, qos=QosSpec())
