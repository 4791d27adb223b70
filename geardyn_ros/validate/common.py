"""What the paper's studies share: the report context, the paper's operating points and tables,
and small helpers for operating points, second axes, harmonics and checks."""

from __future__ import annotations

import dataclasses

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from ..core import (
    GearSystem,
    OperatingCondition,
    load_example,
    mesh_harmonics,
)
from ..engine import simulate
from .report import Check, Section

TABLE_3 = np.array(
    [  # paper Table 3: rows 104 ... 176 degF, columns 500 ... 900 lb in
        [0.032, 0.033, 0.034, 0.035, 0.036],
        [0.034, 0.036, 0.037, 0.037, 0.038],
        [0.036, 0.037, 0.038, 0.039, 0.040],
        [0.038, 0.040, 0.041, 0.041, 0.042],
        [0.040, 0.041, 0.042, 0.043, 0.044],
    ]
)
TEMPS_F = (104, 122, 140, 158, 176)
TORQUES_LBIN = (500, 600, 700, 800, 900)
RPM_II = 4875.0
PAPER_FREQS = {"eq21": (5130.0, 8473.0, 11780.0), "sdof": 6716.0, "oloa": 9748.0}  # Section 5.3, Example I


@dataclasses.dataclass
class Context:
    out: object  # Path of the report directory
    quick: bool
    _systems: dict = dataclasses.field(default_factory=dict)

    def system(self, name: str) -> GearSystem:
        if name not in self._systems:
            self._systems[name] = GearSystem.from_config(load_example(name))
        return self._systems[name]

    def save(self, fig, name: str, caption: str, section: Section) -> None:
        """The figure as a small PNG (256-colour palette) in the report directory."""
        from PIL import Image

        fig.tight_layout()
        path = self.out / name
        fig.savefig(path, dpi=72 if self.quick else 80)
        plt.close(fig)
        Image.open(path).convert("RGB").quantize(256).save(path, optimize=True)
        section.figures.append((name, caption))


def _op(system: GearSystem, **kw) -> OperatingCondition:
    """The configuration's operating point with overrides; the paper's linear (LTV) contact unless
    ``contact`` says otherwise (its comparisons are of that model)."""
    return OperatingCondition.from_config(system.config, **{"contact": "linear", **kw})


def _second(ax, factor: float, label: str, axis: str = "y") -> None:
    """A second axis in the other unit system: value_there = value_here / factor."""
    funcs = (lambda v: v / factor, lambda v: v * factor)
    if axis == "y":
        ax.secondary_yaxis("right", functions=funcs).set_ylabel(label)
    else:
        ax.secondary_xaxis("top", functions=funcs).set_xlabel(label)


def _harmonics(system: GearSystem, op: OperatingCondition, channels, cycles: int) -> dict[str, np.ndarray]:
    fs = 51200.0
    f_m = system.geometry.mesh_frequency(op.speed)
    b = simulate(system, op, duration=cycles / f_m, sample_rate=fs)
    return {c: mesh_harmonics(b[c], fs, f_m) for c in channels}


def _monotonic(x) -> bool:
    return bool(np.all(np.diff(x) > 0))


def _within(
    id_: str, title: str, value: float, paper: float, rel: float, unit: str, known: str | None
) -> Check:
    """A value against the paper's, within a relative tolerance."""
    return Check(id_, title, float(value), paper, f"within {100 * rel:g} %", abs(value / paper - 1) < rel,
                 unit=unit, known_difference=known)  # fmt: skip


def _holds(id_: str, title: str, ok, paper: str, tolerance: str) -> Check:
    """A check of a stated trend or property: value "yes" or "no"."""
    return Check(id_, title, "yes" if ok else "no", paper, tolerance, bool(ok))


# ---- Figs. 2, 11, 12: mesh stiffness ---------------------------------------------------------------
