"""Offline runs into bags: the node's topics, as fast as possible, with no ROS graph.

Same engine and same message builder as the node, block for block, so a bag from
``geardyn simulate --out run.mcap`` holds the messages the node publishes (and records)
in ``time_mode:=sim`` with the same settings. An operating-point schedule (a linear ramp,
or the history recorded in another bag) enters between blocks, as a command does in the
node.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import deque
from collections.abc import Callable

from ..bag import BagWriter, QosSpec
from ..core import GearSystem, OperatingCondition
from ..core.block import Block, concatenate
from .engine import RunEngine
from .outputs import OutputSettings
from .recording import RunRecorder, run_metadata

__all__ = ["OfflineRun", "Ramp", "Schedule", "simulate_to_bag"]

NAMESPACE = "/gearbox"


@dataclasses.dataclass(frozen=True)
class Ramp:
    """Linear change of speed and/or torque from ``start`` to ``end`` [s], one step per block."""

    start: float
    end: float
    speed: float | None = None  # final pinion speed [rad/s]
    torque: float | None = None  # final pinion torque [N m]

    def __post_init__(self) -> None:
        if not (math.isfinite(self.start) and math.isfinite(self.end) and 0.0 <= self.start < self.end):
            raise ValueError(f"ramp from {self.start!r} s to {self.end!r} s: need 0 <= start < end")


@dataclasses.dataclass(frozen=True)
class OfflineRun:
    tail: Block  # the last ``keep`` seconds of the run (for a summary)
    paths: list  # the bag's files
    duration: float  # simulated [s] (whole blocks)
    samples: int
    messages: int


class Schedule:
    """The operating point of each block: the initial one, changed by a ramp or by a
    recorded history (``[{"block": k, ...OperatingCondition fields}]``)."""

    def __init__(
        self,
        initial: OperatingCondition,
        *,
        ramp: Ramp | None = None,
        history: list[dict] | None = None,
    ) -> None:
        self.initial = initial
        self.ramp = ramp
        self.changes = {}
        for entry in history or []:
            self.changes[int(entry["block"])] = OperatingCondition.from_dict(entry)

    def at(self, block: int, t: float, current: OperatingCondition) -> OperatingCondition:
        if block in self.changes:
            return self.changes[block]
        r = self.ramp
        if r is None:
            return current
        frac = min(max((t - r.start) / (r.end - r.start), 0.0), 1.0)
        op = self.initial
        speed = op.speed if r.speed is None else op.speed + frac * (r.speed - op.speed)
        torque = op.torque if r.torque is None else op.torque + frac * (r.torque - op.torque)
        return dataclasses.replace(op, speed=speed, torque=torque)


def simulate_to_bag(
    system: GearSystem,
    schedule: Schedule,
    *,
    out,
    duration: float,
    sample_rate: float = 51200.0,
    block_duration: float = 0.01,
    initial: str = "steady",
    outputs: OutputSettings | None = None,
    compression: str = "zstd",
    split_size: int | None = None,
    split_duration: float | None = None,
    seed: int = 0,
    command: str = "",
    settings: dict | None = None,
    keep: float = 1.0,
    progress: Callable[[int, int], None] | None = None,
    observer: Callable[[Block, int], None] | None = None,
    created: str | None = None,
) -> OfflineRun:
    """Run ``duration`` seconds (rounded up to whole blocks) into the bag ``out``; the
    returned tail is the last ``keep`` seconds (at most half the run after a non-steady
    start). ``observer(block, stamp_ns)`` sees every block (e.g. the Rerun sink). ``created``:
    a fixed text for the metadata's creation time; such a run writes 0 as the real-time factor
    of its state messages, so the bag depends on its inputs only."""
    outputs = outputs or OutputSettings()
    n = max(1, round(block_duration * sample_rate))
    t_block = n / sample_rate
    blocks_total = max(1, math.ceil(duration / t_block - 1e-9))
    run_settings = {
        "sample_rate": sample_rate,
        "block_duration": block_duration,
        "model": schedule.initial.kind,
        "duration": blocks_total * t_block,
        "initial": initial,
        "ramp": dataclasses.asdict(schedule.ramp) if schedule.ramp else None,
        **dataclasses.asdict(outputs),
        **(settings or {}),
    }
    writer = BagWriter(
        out,
        compression=compression,
        split_size=split_size,
        split_duration=split_duration,
        metadata=run_metadata(
            source="simulate",
            system=system,
            settings=run_settings,
            op=schedule.initial,
            seed=seed,
            command=command,
            created=created,
        ),
    )
    recorder = RunRecorder(writer, namespace=NAMESPACE, qos=QosSpec())
    engine = RunEngine(system, schedule.initial, sample_rate=sample_rate, block_samples=n, outputs=outputs,
                       seed=seed, initial=initial, recorder=recorder)  # fmt: skip
    window = max(1, round(keep / t_block))
    if initial != "steady":
        window = min(window, max(1, blocks_total // 2))
    tail: deque[Block] = deque(maxlen=window)
    op = schedule.initial
    rtf = 0.0
    wall0 = time.perf_counter()
    try:
        for k in range(blocks_total):
            op = schedule.at(k, k * t_block, op)
            stamp_ns = round(k * n * 1e9 / sample_rate)
            block, msgs = engine.step(k, op, stamp_ns=stamp_ns, rtf=rtf)
            engine.record(msgs, round((k + 1) * n * 1e9 / sample_rate))  # logged at the block's end
            if observer is not None:
                observer(engine.with_sensors(block), stamp_ns)
            tail.append(block)
            if created is None:  # a time-stamped run also reports its real-time factor
                rtf = (k + 1) * t_block / max(time.perf_counter() - wall0, 1e-9)
            if progress is not None:
                progress((k + 1) * n, blocks_total * n)
    finally:
        recorder.close()
    return OfflineRun(
        tail=concatenate(list(tail)),
        paths=recorder.paths,
        duration=blocks_total * t_block,
        samples=blocks_total * n,
        messages=writer.message_count,
    )
