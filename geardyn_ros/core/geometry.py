"""Spur-pair geometry and meshing timing (paper Section 2.2, Eqs. 1, 6, 7).

Lengths are measured along the line of action (LOA) from X, the point where it touches
the pinion base circle, towards Y, where it touches the gear base circle. The points of
the path of contact are A (start of active contact, on the gear tip circle), B (lowest
point of single-pair contact), P (pitch point), C (highest point of single-pair contact)
and D (end of contact, on the pinion tip circle). All quantities are SI.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import ConfigError, GearboxConfig, GearSpec

__all__ = ["GearPairGeometry", "GeometryError", "involute"]


class GeometryError(ConfigError):
    """The configured gears cannot mesh as described (interference, contact ratio < 1 ...)."""


def involute(alpha):
    """inv(alpha) = tan(alpha) - alpha [rad]."""
    return np.tan(alpha) - alpha


@dataclass(frozen=True)
class GearPairGeometry:
    """Undeformed geometry of the pair; every length in m, angle in rad."""

    z_p: int
    z_g: int
    module: float
    pressure_angle: float  # reference (generating) pressure angle
    centre_distance: float
    r_ref_p: float
    r_ref_g: float
    r_bp: float
    r_bg: float
    r_op: float
    r_og: float
    r_fp: float
    r_fg: float
    thickness_p: float  # circular tooth thickness on the reference circle
    thickness_g: float
    face_width: float
    operating_pressure_angle: float
    base_pitch: float  # lambda
    L_XY: float
    L_XA: float
    L_XP: float
    L_XD: float

    # ---- derived lengths (Fig. 1) -------------------------------------------------
    @property
    def contact_length(self) -> float:
        """L_AD [m]."""
        return self.L_XD - self.L_XA

    @property
    def contact_ratio(self) -> float:
        """Profile contact ratio sigma = L_AD / lambda."""
        return self.contact_length / self.base_pitch

    @property
    def n(self) -> int:
        """floor(sigma): the pairs i = 0 ... n are modelled (n + 1 = ceil(sigma))."""
        return math.floor(self.contact_ratio)

    @property
    def n_pairs(self) -> int:
        return self.n + 1

    @property
    def L_AP(self) -> float:
        return self.L_XP - self.L_XA

    @property
    def L_AB(self) -> float:
        """Roll distance in the cycle at which the oldest pair leaves contact at D."""
        return self.contact_length - self.n * self.base_pitch

    @property
    def L_AC(self) -> float:
        return self.base_pitch

    @property
    def L_YC(self) -> float:
        return self.L_XY - self.L_XA - self.base_pitch

    @property
    def gear_ratio(self) -> float:
        """z_g / z_p (= Omega_p / Omega_g)."""
        return self.z_g / self.z_p

    # ---- timing (Eq. 1) --------------------------------------------------------------
    def mesh_period(self, pinion_speed: float) -> float:
        """t_c = lambda / (Omega_p r_bp) [s] for a pinion speed in rad/s."""
        return self.base_pitch / (pinion_speed * self.r_bp)

    def mesh_frequency(self, pinion_speed: float) -> float:
        """f_m = 1 / t_c [Hz]."""
        return 1.0 / self.mesh_period(pinion_speed)

    def timing(self, pinion_speed: float) -> dict[str, float]:
        """t_c, t_b (oldest pair leaves) and t_p (a pair crosses P) within the cycle [s]."""
        t_c = self.mesh_period(pinion_speed)
        lam = self.base_pitch
        return {
            "t_c": t_c,
            "t_b": t_c * self.L_AB / lam,
            "t_p": t_c * (self.L_AP % lam) / lam,
        }

    # ---- along the path of contact ------------------------------------------------------
    def pinion_arm(self, u):
        """X_p: distance from X to a contact at roll distance u from A (Eq. 6) [m]."""
        return self.L_XA + np.asarray(u, dtype=float)

    def gear_arm(self, u):
        """X_g = |XY| - X_p: distance from Y to the contact (Eq. 7) [m]."""
        return self.L_XY - self.pinion_arm(u)

    def pinion_roll_angle(self, u):
        """Roll angle of the pinion profile at the contact [rad] (= tan of its pressure angle)."""
        return self.pinion_arm(u) / self.r_bp

    def gear_roll_angle(self, u):
        return self.gear_arm(u) / self.r_bg

    def pinion_contact_radius(self, u):
        return np.hypot(self.r_bp, self.pinion_arm(u))

    def gear_contact_radius(self, u):
        return np.hypot(self.r_bg, self.gear_arm(u))

    def surface_velocities(self, u, pinion_speed: float):
        """Tangential (rolling) velocities of pinion and gear surfaces at the contact [m/s].

        Returns (V_p, V_g, V_s, V_e): V_s = V_p - V_g is the sliding velocity (negative in
        approach, A..P, where the pinion flank is the slower), V_e = V_p + V_g the
        entraining velocity.
        """
        omega_g = pinion_speed / self.gear_ratio
        v_p = pinion_speed * self.pinion_arm(u)
        v_g = omega_g * self.gear_arm(u)
        return v_p, v_g, v_p - v_g, v_p + v_g

    def summary(self) -> dict[str, float]:
        return {
            "contact_ratio": self.contact_ratio,
            "base_pitch_m": self.base_pitch,
            "operating_pressure_angle_rad": self.operating_pressure_angle,
            "base_radius_pinion_m": self.r_bp,
            "base_radius_gear_m": self.r_bg,
            "L_XA_m": self.L_XA,
            "L_AB_m": self.L_AB,
            "L_AP_m": self.L_AP,
            "L_AC_m": self.L_AC,
            "L_AD_m": self.contact_length,
            "L_YC_m": self.L_YC,
            "L_XY_m": self.L_XY,
        }

    # ---- backlash and the coast flanks ----------------------------------------------
    def operating_thickness(self, gear: str) -> float:
        """Circular tooth thickness of the pinion or gear on its operating pitch circle [m]."""
        pinion = gear == "pinion"
        thick, r_ref = (self.thickness_p, self.r_ref_p) if pinion else (self.thickness_g, self.r_ref_g)
        r_w = r_ref * math.cos(self.pressure_angle) / math.cos(self.operating_pressure_angle)
        inv = float(involute(self.pressure_angle) - involute(self.operating_pressure_angle))
        return 2.0 * r_w * (thick / (2.0 * r_ref) + inv)

    @property
    def operating_circular_pitch(self) -> float:
        """Circular pitch on the operating pitch circles [m] (the base pitch over cos(alpha_w))."""
        return self.base_pitch / math.cos(self.operating_pressure_angle)

    @property
    def thickness_backlash(self) -> float:
        """Normal backlash along the line of action that the tooth thicknesses leave at this centre
        distance [m]: (p_w - s_wp - s_wg) cos(alpha_w); negative if the teeth are too thick to mesh."""
        thickness = self.operating_thickness("pinion") + self.operating_thickness("gear")
        j_t = self.operating_circular_pitch - thickness
        return j_t * math.cos(self.operating_pressure_angle)

    @property
    def max_backlash(self) -> float:
        """The largest normal backlash the gear's tooth space admits [m]: its space width on the
        operating pitch circle along the line of action (a pinion tooth of zero thickness)."""
        space = self.operating_circular_pitch - self.operating_thickness("gear")
        return space * math.cos(self.operating_pressure_angle)

    @property
    def coast_phase(self) -> float:
        """Roll distance [m] by which a pinion tooth's coast flank passes the pitch point after its
        drive flank: the tooth's thickness on the operating pitch circle seen on the base circle,
        s_wp cos(alpha_w), modulo the base pitch."""
        on_base = self.operating_thickness("pinion") * math.cos(self.operating_pressure_angle)
        return on_base % self.base_pitch

    # ---- construction and validation ---------------------------------------------------
    @classmethod
    def from_config(cls, cfg: GearboxConfig) -> GearPairGeometry:
        pair = cfg.pair
        m = pair.module
        a0 = pair.pressure_angle_rad
        p, g = cfg.pinion, cfg.gear
        r_ref_p, r_ref_g = m * p.teeth / 2, m * g.teeth / 2
        for label, spec, r_ref in (("pinion", p, r_ref_p), ("gear", g, r_ref_g)):
            _check_blank(label, spec, r_ref, m)
        r_bp, r_bg = r_ref_p * math.cos(a0), r_ref_g * math.cos(a0)
        C = pair.centre_distance_m
        cos_w = (r_bp + r_bg) / C
        if not 0.0 < cos_w < math.cos(0.1):
            raise GeometryError(
                f"pair.centre_distance_m = {C!r} gives no valid operating pressure angle "
                f"(the sum of base radii is {r_bp + r_bg:.6g} m; the centre distance must exceed "
                f"it, standard is {r_ref_p + r_ref_g:.6g} m)"
            )
        a_w = math.acos(cos_w)
        r_op, r_og = p.outside_diameter_m / 2, g.outside_diameter_m / 2
        r_fp, r_fg = p.root_diameter_m / 2, g.root_diameter_m / 2
        for label, r_o, r_f_other in (("pinion", r_op, r_fg), ("gear", r_og, r_fp)):
            if r_o + r_f_other >= C:
                raise GeometryError(
                    f"{label}.outside_diameter_m = {2 * r_o!r}: the tip would cut into the mating "
                    f"root circle (tip radius + mating root radius = {r_o + r_f_other:.6g} m must be "
                    f"below centre_distance_m = {C!r})"
                )
        L_XY = C * math.sin(a_w)
        L_XD = math.sqrt(r_op**2 - r_bp**2)
        L_XA = L_XY - math.sqrt(r_og**2 - r_bg**2)
        L_XP = r_bp * math.tan(a_w)
        lam = math.pi * m * math.cos(a0)
        if L_XA <= 0.0:
            raise GeometryError(
                f"gear.outside_diameter_m = {2 * r_og!r}: involute interference, the gear tip "
                f"reaches past the pinion base circle (start of contact {L_XA:.4g} m before X)"
            )
        if L_XD >= L_XY:
            raise GeometryError(
                f"pinion.outside_diameter_m = {2 * r_op!r}: involute interference, the pinion tip "
                f"reaches past the gear base circle"
            )
        geo = cls(
            z_p=p.teeth, z_g=g.teeth, module=m, pressure_angle=a0, centre_distance=C,
            r_ref_p=r_ref_p, r_ref_g=r_ref_g, r_bp=r_bp, r_bg=r_bg, r_op=r_op, r_og=r_og,
            r_fp=r_fp, r_fg=r_fg, thickness_p=p.tooth_thickness_m, thickness_g=g.tooth_thickness_m,
            face_width=min(p.face_width_m, g.face_width_m), operating_pressure_angle=a_w,
            base_pitch=lam, L_XY=L_XY, L_XA=L_XA, L_XP=L_XP, L_XD=L_XD,
        )  # fmt: skip
        geo._check_mesh(cfg)
        return geo

    def _check_mesh(self, cfg: GearboxConfig) -> None:
        sigma = self.contact_ratio
        if sigma < 1.0:
            raise GeometryError(
                f"contact ratio {sigma:.4f} is below 1 (allowed: >= 1): the pair loses contact "
                f"between teeth; increase the outside diameters or check the centre distance"
            )
        for label, spec, rho_sap, r_b, r_ref, r_f, thick, r_o in (
            ("pinion", cfg.pinion, self.L_XA, self.r_bp, self.r_ref_p, self.r_fp,
             self.thickness_p, self.r_op),
            ("gear", cfg.gear, self.L_XY - self.L_XD, self.r_bg, self.r_ref_g, self.r_fg,
             self.thickness_g, self.r_og),
        ):  # fmt: skip
            # Generation by a rack whose tip cuts the root circle (clearance 0.25 m):
            # the involute exists down to the roll length rho_form; beyond it, undercut.
            h_cutter = r_ref - r_f - 0.25 * self.module
            rho_form = r_ref * math.sin(self.pressure_angle) - h_cutter / math.sin(self.pressure_angle)
            if rho_form < 0.0:
                raise GeometryError(
                    f"{label}.root_diameter_m = {2 * r_f!r} with {spec.teeth} teeth: the tooth is "
                    f"undercut by generation (rack addendum {h_cutter:.4g} m exceeds "
                    f"r sin^2(alpha) = {r_ref * math.sin(self.pressure_angle) ** 2:.4g} m)"
                )
            if math.hypot(r_b, rho_sap) < r_f:
                raise GeometryError(
                    f"{label}: contact would start below the root circle (interference)"
                )
            a_tip = math.acos(r_b / r_o)
            a_ref = math.acos(r_b / r_ref)
            half_tip = thick / (2 * r_ref) + float(involute(a_ref) - involute(a_tip))
            if half_tip <= 0.0:
                raise GeometryError(
                    f"{label}.tooth_thickness_m = {thick!r}: the tooth is pointed before the tip "
                    f"circle (tip thickness {2 * r_o * half_tip:.4g} m)"
                )
            rel = spec.tip_relief
            if rel is not None:
                g_sap, g_tip = rho_sap / r_b, math.sqrt(r_o**2 - r_b**2) / r_b
                if not g_sap <= rel.start_roll_angle_rad < g_tip:
                    raise GeometryError(
                        f"{label}.tip_relief.start_roll_angle_rad = {rel.start_roll_angle_rad!r} must "
                        f"lie on the active profile, from {g_sap:.5f} rad (start of active profile, "
                        f"{math.degrees(g_sap):.2f} deg) to below {g_tip:.5f} rad (tip, "
                        f"{math.degrees(g_tip):.2f} deg); a longer relief exceeds the profile"
                    )


def _check_blank(label: str, spec: GearSpec, r_ref: float, m: float) -> None:
    r_o, r_f = spec.outside_diameter_m / 2, spec.root_diameter_m / 2
    addendum, dedendum = r_o - r_ref, r_ref - r_f
    if not 0.5 * m <= addendum <= 1.6 * m:
        raise GeometryError(
            f"{label}.outside_diameter_m = {spec.outside_diameter_m!r}: addendum {addendum:.4g} m is "
            f"outside 0.5 to 1.6 module ({0.5 * m:.4g} to {1.6 * m:.4g} m) for {spec.teeth} teeth of "
            f"module {m:.6g} m; check teeth, module and diameters"
        )
    if not 0.8 * m <= dedendum <= 2.0 * m:
        raise GeometryError(
            f"{label}.root_diameter_m = {spec.root_diameter_m!r}: dedendum {dedendum:.4g} m is outside "
            f"0.8 to 2.0 module ({0.8 * m:.4g} to {2.0 * m:.4g} m)"
        )
    if not 0.2 * math.pi * m <= spec.tooth_thickness_m <= 0.8 * math.pi * m:
        raise GeometryError(
            f"{label}.tooth_thickness_m = {spec.tooth_thickness_m!r} is outside 0.2 to 0.8 of the "
            f"circular pitch ({0.2 * math.pi * m:.4g} to {0.8 * math.pi * m:.4g} m)"
        )
