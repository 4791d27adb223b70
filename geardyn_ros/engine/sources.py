"""Operating-point sources: where each block's speed, torque, oil temperature and faults come
from. A source is asked once per block, before the block is computed; the engine hands a changed
operating point to the stepper, which carries the state over (transients are real).
"""

from __future__ import annotations

import dataclasses
import math
import threading
from typing import Protocol

from ..core import OperatingCondition
from ..core.stepper import torque_step

__all__ = ["Constant", "OperatingPointSource", "Ramp", "Schedule", "SetPoints"]


class OperatingPointSource(Protocol):
    """Gives each block's operating point. A source may also say when its points stand still
    (``standing(current)``: every later block gets ``current`` until something changes) and
    signal a change (``changed``, a ``threading.Event`` it sets): a paced run then computes blocks
    ahead of time while it stands, and recomputes them from the change on (``Pacer.lookahead``).
    One whose ``at`` depends on its arguments alone (no set-points arriving) may say so
    (``planned = True``): an unpaced run then asks it for the next batch's points early, so that
    the build threads start on them sooner (``Engine.steps``)."""

    initial: OperatingCondition

    def at(self, block: int, t: float, current: OperatingCondition) -> OperatingCondition:
        """The operating point of block ``block``, which starts at run time ``t`` [s]."""


@dataclasses.dataclass(frozen=True)
class Constant:
    """One operating point for the whole run."""

    initial: OperatingCondition

    def at(self, block: int, t: float, current: OperatingCondition) -> OperatingCondition:
        return current

    def standing(self, current: OperatingCondition) -> bool:
        return True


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


class Schedule:
    """The initial operating point, changed by a ramp or by a recorded history
    (``[{"block": k, ...OperatingCondition fields}]``, as a bag's ``geardyn.operating_points``)."""

    planned = True  # (``at`` depends on its arguments alone: the engine may ask it ahead)

    def __init__(self, initial: OperatingCondition, *, ramp: Ramp | None = None,
                 history: list[dict] | None = None) -> None:  # fmt: skip
        self.initial = initial
        self.ramp = ramp
        self.changes = {int(e["block"]): OperatingCondition.from_dict(e) for e in history or []}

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
        ramping = r.speed is not None and r.start <= t < r.end
        alpha = (r.speed - op.speed) / (r.end - r.start) if ramping else 0.0  # the drive's, while it ramps
        return dataclasses.replace(op, speed=speed, torque=torque, acceleration=alpha)


class SetPoints:
    """Live set-points (the node's parameters and ``cmd/*`` topics), set from any thread, with
    optional ramp limits: the speed and torque move towards the target by at most
    ``speed_ramp`` [rad/s^2] and ``torque_ramp`` [N m/s] times the block length (0: a step). While
    the speed ramps, the block carries the drive's acceleration (the mesh carries the gear's
    inertia); an unlimited step changes the speed from one block to the next with no torque for
    it (set ``speed_ramp`` to model the drive's torque)."""

    def __init__(self, initial: OperatingCondition, *, block_seconds: float, speed_ramp: float = 0.0,
                 torque_ramp: float = 0.0) -> None:  # fmt: skip
        self.initial = initial
        self._target = initial
        self._profile: list | None = None  # [profile, run time of its start]
        self._lock = threading.Lock()
        self.changed = threading.Event()  # set when the target or profile changes
        self.dt = block_seconds
        self.speed_ramp, self.torque_ramp = speed_ramp, torque_ramp

    @property
    def target(self) -> OperatingCondition:
        with self._lock:
            return self._target

    def set(self, op: OperatingCondition) -> None:
        """A new target (ends a profile being played)."""
        with self._lock:
            if op != self._target or self._profile is not None:  # (a controller repeats its set-point)
                self.changed.set()
            self._target = op
            self._profile = None

    def play(self, profile, base: OperatingCondition) -> None:
        """Follow ``profile`` (a :class:`~geardyn_ros.engine.Profile`) from the next block on, its
        time 0 at that block; ``base`` gives what the profile does not. After its end its last
        values hold, until the next :meth:`set`."""
        with self._lock:
            self._target = base
            self._profile = [profile, None]
            self.changed.set()

    def standing(self, current: OperatingCondition) -> bool:
        """No profile playing and ``current`` at the target: every later block gets ``current``."""
        with self._lock:
            return self._profile is None and self._target == current

    def stepping(self, current: OperatingCondition) -> bool:
        """The next block's torque is a step from ``current``'s (``stepper.torque_step``): a target
        taken without a torque ramp, no profile playing."""
        with self._lock:
            return self._profile is None and self.torque_ramp <= 0 and torque_step(current, self._target)

    def at(self, block: int, t: float, current: OperatingCondition) -> OperatingCondition:
        with self._lock:
            playing = self._profile
            if playing is not None and playing[1] is None:
                playing[1] = t  # the profile starts now
        if playing is not None:
            profile, start = playing
            return profile.block(self.target, t - start, t - start + self.dt)
        target = self.target
        if current == target:
            return current
        speed, torque, alpha = target.speed, target.torque, 0.0
        if self.speed_ramp > 0:
            step = self.speed_ramp * self.dt
            speed = current.speed + max(-step, min(step, target.speed - current.speed))
            alpha = (speed - current.speed) / self.dt  # the drive's acceleration while it ramps
        if self.torque_ramp > 0:
            step = self.torque_ramp * self.dt
            torque = current.torque + max(-step, min(step, target.torque - current.torque))
        return dataclasses.replace(target, speed=speed, torque=torque, acceleration=alpha)
