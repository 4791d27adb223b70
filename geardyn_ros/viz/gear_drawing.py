"""The gear pair drawn in its plane (numpy only): tooth outlines, line of action, contact points.

Drawing frame [m]: the pinion centre at the origin, the gear centre at (C, 0); the pinion turns
counter-clockwise and drives. The line of action (LOA) runs from X, where it touches the
pinion base circle (below the line of centres), to Y on the gear base circle; the model's x
axis is along it (unit vector ``e``), the model's y axis points from the LOA towards the pinion
centre (unit vector ``n``).

Teeth are placed from the mesh phase so that the driving flank of a pinion tooth and the
driven flank of a gear tooth meet the LOA at each pair's roll distance
``L_XA + s + offset_i`` (s = phase x base pitch), which is where the contact analysis puts
pair i. For an involute flank the polar angle of the flank point at roll distance s from X is
linear in s (1 / r_b per metre), so the tooth angles follow the contact exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core import GearSystem
from ..core.geometry import involute
from ..core.tooth_stiffness import tooth_outline

__all__ = ["GearDrawing"]


def _gear_outline(r: np.ndarray, psi: np.ndarray, teeth: int, arc_points: int = 6) -> np.ndarray:
    """Closed outline (k, 2) of a gear at angle 0 (tooth 0 centred on +x): for each tooth the
    leading flank (angle + psi) from root to tip, the tip land, the trailing flank down, and the
    root arc to the next tooth."""
    pitch = 2 * math.pi / teeth
    pts = []
    for j in range(teeth):
        c = j * pitch
        up = c + psi  # leading (counter-clockwise) flank, root to tip
        down = (c - psi)[::-1]  # trailing flank, tip to root
        tip = np.linspace(up[-1], down[0], arc_points)[1:-1]
        root = np.linspace(down[-1], c + pitch + psi[0], arc_points)[1:-1]
        ang = np.concatenate([up, tip, down, root])
        rad = np.concatenate([r, np.full(tip.size, r[-1]), r[::-1], np.full(root.size, r[0])])
        pts.append(np.column_stack([rad * np.cos(ang), rad * np.sin(ang)]))
    out = np.concatenate(pts)
    return np.vstack([out, out[:1]])


def _rotate(points: np.ndarray, angle: float, centre=(0.0, 0.0)) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return points @ np.array([[c, s], [-s, c]]) + np.asarray(centre)


@dataclass(frozen=True)
class _Body:
    outline: np.ndarray  # (k, 2) at angle 0 about its own centre
    centre: tuple[float, float]
    r_b: float
    c: float  # half tooth angle at the base circle [rad] (psi_ref + inv(alpha_ref))
    teeth: int


class GearDrawing:
    """Geometry of one configured pair for drawing; all lengths in m, angles in rad."""

    def __init__(self, system: GearSystem, flank_points: int = 24) -> None:
        g = system.geometry
        cfg = system.config
        self.geometry = g
        a = g.operating_pressure_angle
        self.alpha = a
        C = g.centre_distance
        self.e = np.array([math.sin(a), math.cos(a)])  # along the LOA, X -> Y
        self.n = np.array([-math.cos(a), math.sin(a)])  # from the LOA towards the pinion centre
        self.X = g.r_bp * np.array([math.cos(a), -math.sin(a)])
        self.Y = np.array([C, 0.0]) + g.r_bg * np.array([-math.cos(a), math.sin(a)])
        bodies = {}
        for name, spec, r_b, r_ref, thick, centre in (
            ("pinion", cfg.pinion, g.r_bp, g.r_ref_p, g.thickness_p, (0.0, 0.0)),
            ("gear", cfg.gear, g.r_bg, g.r_ref_g, g.thickness_g, (C, 0.0)),
        ):
            r, psi = tooth_outline(spec, module=g.module, pressure_angle=g.pressure_angle, samples=400)
            keep = np.unique(np.linspace(0, r.size - 1, flank_points).round().astype(int))
            c = thick / (2 * r_ref) + float(involute(g.pressure_angle))
            bodies[name] = _Body(_gear_outline(r[keep], psi[keep], spec.teeth), centre, r_b, c, spec.teeth)
        self.pinion, self.gear = bodies["pinion"], bodies["gear"]

    def point(self, s) -> np.ndarray:
        """Point(s) of the LOA at roll distance s from X [m] -> (..., 2)."""
        s = np.asarray(s, dtype=float)
        return self.X + s[..., None] * self.e

    @property
    def path_points(self) -> dict[str, np.ndarray]:
        """X, A, B, P, C, D, Y on the LOA."""
        g = self.geometry
        at = {"X": 0.0, "A": g.L_XA, "B": g.L_XA + g.L_AB, "P": g.L_XP, "C": g.L_XA + g.L_AC,
              "D": g.L_XD, "Y": g.L_XY}  # fmt: skip
        return {k: self.point(v) for k, v in at.items()}

    def mesh_zone(self, scale: float = 1.0, margin_modules: float = 3.0):
        """((x_min, x_max), (y_min, y_max)) around the path of contact, times ``scale``."""
        g = self.geometry
        ends = self.point(np.array([g.L_XA, g.L_XD]))
        lo, hi = ends.min(axis=0) - margin_modules * g.module, ends.max(axis=0) + margin_modules * g.module
        return (float(lo[0] * scale), float(hi[0] * scale)), (float(lo[1] * scale), float(hi[1] * scale))

    def angles(self, s_contact: float) -> tuple[float, float]:
        """(pinion, gear) angles that put a pinion tooth's driving flank and a gear tooth's
        driven flank on the LOA at roll distance ``s_contact`` from X."""
        p, q = self.pinion, self.gear
        phi_p = -self.alpha - p.c + s_contact / p.r_b
        phi_g = math.pi - self.alpha - q.c + (self.geometry.L_XY - s_contact) / q.r_b
        return phi_p, phi_g

    def outlines(self, s_contact: float) -> tuple[np.ndarray, np.ndarray]:
        """Pinion and gear outlines [m] with teeth meshing at roll distance ``s_contact``."""
        phi_p, phi_g = self.angles(s_contact)
        return (
            _rotate(self.pinion.outline, phi_p, self.pinion.centre),
            _rotate(self.gear.outline, phi_g, self.gear.centre),
        )
