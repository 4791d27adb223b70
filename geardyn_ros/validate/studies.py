"""The paper's studies, each a section of the report: computations, figures and checks.

Operating points are the paper's, converted once with the exact factors of ``core.units``.
Figures show SI units with the paper's units on a second axis (lb in, lbf, micro-inch, degF).
Harmonic amplitudes come from a least-squares fit of the mesh orders to the periodic steady
state (``core.analysis.mesh_harmonics``). The static studies are in ``static.py``, the dynamic
ones in ``dynamic.py``, what they share in ``common.py``.
"""

from __future__ import annotations

from collections.abc import Callable

from .common import Context
from .contact import contact_hysteresis
from .dynamic import example_i, example_ii, harmonics, low_speed, natural_frequencies, stepper_accuracy
from .report import Section
from .static import friction, pair_loads, ste_vs_torque, stiffness

__all__ = ["STUDIES", "Context"]

STUDIES: list[Callable[[Context], Section]] = [
    stiffness,
    example_i,
    low_speed,
    friction,
    ste_vs_torque,
    pair_loads,
    example_ii,
    harmonics,
    natural_frequencies,
    stepper_accuracy,
    contact_hysteresis,
]
