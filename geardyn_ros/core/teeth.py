"""Which physical teeth are in mesh: the hunting-tooth bookkeeping (numpy only).

Teeth are numbered 0 ... z - 1 on each gear in the order they come into mesh, tooth 0 of both
being the pair that enters the path of contact (point A) at the start of mesh cycle 0. The pair
that enters at the start of cycle E is pinion tooth E mod z_p and gear tooth E mod z_g, so a
given pair of teeth meets again only after lcm(z_p, z_g) cycles (775 for 25/31), and a given
tooth of one gear returns once per revolution of that gear (every z cycles).

The stepper's pair slots hold the pairs at roll distance ``offset_i + s`` from A (slot 0 the
oldest); the pair in slot i during cycle C entered at cycle C - offset_i / base_pitch.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["hunting_period", "slot_teeth"]


def hunting_period(z_p: int, z_g: int) -> int:
    """Mesh cycles before the same two teeth meet again."""
    return z_p * z_g // math.gcd(z_p, z_g)


def slot_teeth(cycle, offsets: np.ndarray, base_pitch: float, z_p: int, z_g: int):
    """(pinion teeth, gear teeth), each shaped cycle.shape + (slots,), of the pairs in the slots
    during mesh cycle(s) ``cycle``."""
    entered = np.asarray(cycle, dtype=np.int64)[..., None] - np.round(offsets / base_pitch).astype(np.int64)
    return np.mod(entered, z_p), np.mod(entered, z_g)
