"""A whole run at one operating point, as one block (the studies' and tests' shorthand)."""

from __future__ import annotations

import math
from collections.abc import Callable

from ..core import Block, GearSystem, OperatingCondition
from .engine import Engine
from .settings import DECIMATED_RATE_HZ, RunSettings
from .sinks import Collector
from .sources import Constant

__all__ = ["simulate"]


def simulate(
    system: GearSystem,
    op: OperatingCondition,
    *,
    duration: float,
    sample_rate: float = 51200.0,
    initial: str = "steady",
    block_size: int = 51200,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
) -> Block:
    """``duration`` seconds from ``initial`` at ``op``: every channel, sensors included."""
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration = {duration!r} s must be positive")
    total = max(round(duration * sample_rate), 1)
    block = min(block_size, total, math.floor(10.0 * sample_rate))  # blocks of at most 10 s
    settings = RunSettings.make(
        sample_rate=sample_rate,
        block_duration=block / sample_rate,
        model=op.kind,
        initial=initial,
        seed=seed,
        decimated_rate=min(DECIMATED_RATE_HZ, sample_rate),
    )
    keep = Collector()
    Engine(system, settings, Constant(op)).run([keep], samples=total, report_rtf=False, progress=progress)
    return keep.result()
