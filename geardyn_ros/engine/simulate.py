"""A whole run at one operating point, as one block (the studies' and tests' shorthand), and a
stepped speed sweep with the state carried from point to point."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from ..core import Block, GearSystem, OperatingCondition
from .engine import Engine
from .settings import DECIMATED_RATE_HZ, RunSettings
from .sinks import Collector
from .sources import Constant

__all__ = ["simulate", "speed_sweep"]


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


def speed_sweep(system: GearSystem, op: OperatingCondition, speeds, *, hold: float, measure: float,
                sample_rate: float = 51200.0, block: int = 512) -> dict[str, np.ndarray]:  # fmt: skip
    """A stepped speed sweep with the state carried from one point to the next (no restart: the
    response stays on the branch it is on, as in a slow sweep on a rig): at each pinion speed of
    ``speeds`` [rad/s], in the order given, ``hold`` seconds, of which the last ``measure`` are
    summarised. Returns arrays over the points: ``speed`` [rad/s], ``mesh_frequency`` [Hz],
    ``dte_rms`` (about its mean) [m], ``separation_fraction``, ``back_contact_fraction`` and
    ``impacts`` per second [1/s]."""
    from ..core.stepper import Stepper

    if not 0 < measure <= hold:
        raise ValueError(f"measure = {measure!r} s must be positive and at most hold = {hold!r} s")
    speeds = np.asarray(speeds, dtype=float)
    st = Stepper(system, dataclasses.replace(op, speed=float(speeds[0])), sample_rate=sample_rate)
    n_hold = max(1, round(hold * sample_rate / block))
    n_measure = max(1, min(n_hold, round(measure * sample_rate / block)))
    names = ("dte_rms", "separation_fraction", "back_contact_fraction", "impacts")
    out: dict[str, list] = {k: [] for k in names}
    for w in speeds:
        st.set_operating_point(dataclasses.replace(op, speed=float(w)))
        blocks = [st.advance(block) for _ in range(n_hold)][-n_measure:]
        dte = np.concatenate([b["dte"] for b in blocks])
        state = np.concatenate([b["contact_state"] for b in blocks])
        out["dte_rms"].append(float(dte.std()))
        out["separation_fraction"].append(float(np.mean(state == 0.0)))
        out["back_contact_fraction"].append(float(np.mean(state < 0.0)))
        out["impacts"].append(sum(b.record.impacts for b in blocks) / (n_measure * block / sample_rate))
    mesh = np.array([1.0 / system.geometry.mesh_period(w) for w in speeds])
    return {"speed": speeds, "mesh_frequency": mesh, **{k: np.array(v) for k, v in out.items()}}
