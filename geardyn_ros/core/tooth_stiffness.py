"""Single-tooth-pair stiffness along the path of contact by the potential energy method.

Each tooth is a non-uniform cantilever built in at the root circle, loaded along the line
of action at the contact point. Its compliance is the sum of bending, shear and axial
compression terms (Yang & Lin 1987; Tian 2004; Chen & Shao 2011), the gear body's
fillet-foundation compliance (Sainsot, Velex & Duverger, J. Mech. Des. 126, 2004), and the
Hertzian contact compliance of the pair (Yang & Sun 1985). The profile is the true involute
down to the base circle and radial below it (to the root circle).

Frame of one tooth: y along its centre line from the gear centre outwards, h the half
thickness at y. The contact force makes the angle alpha1 = alpha_c - psi_c with the normal
to the centre line (alpha_c: pressure angle at the contact radius, psi_c: half tooth angle
there). All quantities SI.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import cumulative_trapezoid

from .config import GearSpec
from .geometry import involute

__all__ = [
    "ToothCompliance",
    "half_tooth_angle",
    "hertz_stiffness",
    "pair_stiffness_along_path",
    "tooth_outline",
]

# Sainsot et al. (2004), Table 1: X*(h_fi, theta_f) = A/theta_f^2 + B h_fi^2 + C h_fi/theta_f
# + D/theta_f + E h_fi + F, for X* = L*, M*, P*, Q*.
_SAINSOT = np.array(
    [  #  A            B            C            D            E        F
        [-5.574e-5, -1.9986e-3, -2.3015e-4, 4.7702e-3, 0.0271, 6.8045],  # L*
        [60.111e-5, 28.100e-3, -83.431e-4, -9.9256e-3, 0.1624, 0.9086],  # M*
        [-50.952e-5, 185.50e-3, 0.0538e-4, 53.300e-3, 0.2895, 0.9236],  # P*
        [-6.2042e-5, 9.0889e-3, -4.0964e-4, 7.8297e-3, -0.1472, 0.6904],  # Q*
    ]
)


def _plane_modulus(spec: GearSpec, face_width: float, tooth_thickness: float) -> float:
    """E for a thin (plane stress) or E/(1 - nu^2) for a wide (plane strain) tooth."""
    E, nu = spec.material.youngs_modulus_pa, spec.material.poisson_ratio
    return E / (1.0 - nu**2) if face_width >= 5.0 * tooth_thickness else E


def half_tooth_angle(r, r_b: float, psi_ref: float, alpha_ref: float):
    """Half tooth angle psi(r) [rad]: involute above the base circle, radial below it."""
    r = np.maximum(np.asarray(r, dtype=float), r_b)
    alpha = np.arccos(np.clip(r_b / r, -1.0, 1.0))
    return psi_ref + involute(alpha_ref) - involute(alpha)


def tooth_outline(spec: GearSpec, *, module: float, pressure_angle: float,
                  samples: int = 2000) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Half tooth angle psi [rad] against radius r [m], from the root to the tip circle.

    Involute above the form circle (where the rack-generated involute ends); below it the
    fillet is taken as a straight flank down to the root circle, where the tooth space
    equals the generating rack's tip land (the tooth is wider there than a radial flank).
    """
    r_ref = module * spec.teeth / 2
    r_b = r_ref * math.cos(pressure_angle)
    r_f, r_o = spec.root_diameter_m / 2, spec.outside_diameter_m / 2
    psi_ref = spec.tooth_thickness_m / (2 * r_ref)
    # Grid denser near the root, where the section is thin relative to its lever arm.
    r = r_f + (r_o - r_f) * np.linspace(0.0, 1.0, samples) ** 1.5
    psi = half_tooth_angle(r, r_b, psi_ref, pressure_angle)
    depth = r_ref - r_f
    h_rack = depth - 0.25 * module
    rho_form = max(r_ref * math.sin(pressure_angle) - h_rack / math.sin(pressure_angle), 0.0)
    r_form = max(math.hypot(r_b, rho_form), r_f)
    land = math.pi * module - spec.tooth_thickness_m - 2 * depth * math.tan(pressure_angle)
    psi_form = float(half_tooth_angle(r_form, r_b, psi_ref, pressure_angle))
    theta_root = max((2 * math.pi * r_f / spec.teeth - max(land, 0.0)) / (2 * r_f), psi_form)
    if r_form > r_f:
        below = r < r_form
        w = (r[below] - r_f) / (r_form - r_f)
        psi[below] = theta_root + (psi_form - theta_root) * w
    return r, psi


@dataclass(frozen=True)
class ToothCompliance:
    """Compliance of one tooth (bending + shear + axial + fillet foundation) [m/N]."""

    r_b: float
    r_ref: float
    r_f: float
    r_o: float
    half_angle_ref: float  # psi at the reference circle [rad]
    alpha_ref: float
    face_width: float
    E: float
    G: float
    h_fi: float
    y_grid: np.ndarray  # centre-line coordinate from the root section [m]
    J0: np.ndarray  # cumulative integrals of y^k / (E I) and of 1 / (2 h b)
    J1: np.ndarray
    J2: np.ndarray
    Ja: np.ndarray
    theta_f: float
    S_f: float

    @classmethod
    def build(cls, spec: GearSpec, *, module: float, pressure_angle: float, face_width: float,
              samples: int = 2000, crack: tuple[float, float] | None = None) -> ToothCompliance:  # fmt: skip
        """``crack``: (depth q [m], angle nu [rad] to the centre line) of a straight root crack
        from the fillet on the tension side (Chen & Shao, Mech. Mach. Theory 46, 2011): its tip
        lies h_q = h_root - q sin(nu) from the centre line, and every section below the height
        where the flank's half thickness falls to h_q keeps only h_q + h of its thickness."""
        r_ref = module * spec.teeth / 2
        r_b = r_ref * math.cos(pressure_angle)
        r_f, r_o = spec.root_diameter_m / 2, spec.outside_diameter_m / 2
        psi_ref = spec.tooth_thickness_m / (2 * r_ref)
        b = face_width
        E = _plane_modulus(spec, b, spec.tooth_thickness_m)
        G = spec.material.youngs_modulus_pa / (2 * (1 + spec.material.poisson_ratio))
        r, psi = tooth_outline(spec, module=module, pressure_angle=pressure_angle, samples=samples)
        y = r * np.cos(psi)
        h = r * np.sin(psi)
        yy = y - y[0]
        thickness = 2.0 * h
        if crack is not None and crack[0] > 0:
            h_q = h[0] - crack[0] * math.sin(crack[1])
            if h_q <= -0.9 * h[0]:
                raise ValueError(
                    f"crack_depth_m = {crack[0]!r}: at {crack[1]:.3g} rad the crack would cut through the "
                    f"tooth (at most {1.9 * h[0] / math.sin(crack[1]):.4g} m for this tooth)"
                )
            thickness = np.where(h > h_q, h + h_q, thickness)
        f0 = 12.0 / (E * b * thickness**3)  # 1 / (E I)
        fa = 1.0 / (thickness * b)  # 1 / A
        theta_f = float(psi[0])
        return cls(
            r_b=r_b, r_ref=r_ref, r_f=r_f, r_o=r_o, half_angle_ref=psi_ref,
            alpha_ref=pressure_angle, face_width=b, E=E, G=G,
            h_fi=r_f / (spec.bore_diameter_m / 2) if spec.bore_diameter_m > 0 else 8.0,
            y_grid=yy,
            J0=cumulative_trapezoid(f0, yy, initial=0.0),
            J1=cumulative_trapezoid(f0 * yy, yy, initial=0.0),
            J2=cumulative_trapezoid(f0 * yy**2, yy, initial=0.0),
            Ja=cumulative_trapezoid(fa, yy, initial=0.0),
            theta_f=theta_f, S_f=2.0 * r_f * theta_f,
        )  # fmt: skip

    def half_angle(self, r):
        """Half tooth angle psi(r) [rad] of this tooth."""
        return half_tooth_angle(r, self.r_b, self.half_angle_ref, self.alpha_ref)

    def compliance(self, r_c) -> dict[str, np.ndarray]:
        """Compliance terms [m/N] for contacts at radii r_c (on the involute, r_c >= r_b)."""
        r_c = np.asarray(r_c, dtype=float)
        alpha_c = np.arccos(np.clip(self.r_b / r_c, -1.0, 1.0))
        psi_c = self.half_angle(r_c)
        a1 = alpha_c - psi_c
        y_c = r_c * np.cos(psi_c) - (self.r_f * np.cos(self.theta_f))
        h_c = r_c * np.sin(psi_c)
        J0 = np.interp(y_c, self.y_grid, self.J0)
        J1 = np.interp(y_c, self.y_grid, self.J1)
        J2 = np.interp(y_c, self.y_grid, self.J2)
        Ja = np.interp(y_c, self.y_grid, self.Ja)
        ca, sa = np.cos(a1), np.sin(a1)
        bending = (ca**2 * (y_c**2 * J0 - 2 * y_c * J1 + J2)
                   - 2 * ca * sa * h_c * (y_c * J0 - J1) + (h_c * sa) ** 2 * J0)  # fmt: skip
        shear = 1.2 * ca**2 * Ja / self.G
        axial = sa**2 * Ja / self.E
        u_f = y_c - h_c * np.tan(a1)
        t = self.theta_f
        basis = np.array([1 / t**2, self.h_fi**2, self.h_fi / t, 1 / t, self.h_fi, 1.0])
        L, M, P, Q = _SAINSOT @ basis
        ratio = u_f / self.S_f
        fillet = (ca**2 / (self.E * self.face_width)
                  * (L * ratio**2 + M * ratio + P * (1 + Q * np.tan(a1) ** 2)))  # fmt: skip
        return {"bending": bending, "shear": shear, "axial": axial, "fillet": fillet}


def hertz_stiffness(pinion: GearSpec, gear: GearSpec, face_width: float) -> float:
    """Linearised Hertzian contact stiffness of a tooth pair [N/m] (Yang & Sun 1985)."""
    mp, mg = pinion.material, gear.material
    compliance_sum = (1 - mp.poisson_ratio**2) / mp.youngs_modulus_pa + (
        1 - mg.poisson_ratio**2
    ) / mg.youngs_modulus_pa
    return math.pi * face_width / (2.0 * compliance_sum)


def pair_stiffness_along_path(geo, pinion_tooth: ToothCompliance, gear_tooth: ToothCompliance,
                              k_hertz: float, u) -> np.ndarray:  # fmt: skip
    """Stiffness [N/m] of one tooth pair in contact at roll distance u [m] from A."""
    cp = pinion_tooth.compliance(geo.pinion_contact_radius(u))
    cg = gear_tooth.compliance(geo.gear_contact_radius(u))
    total = 1.0 / k_hertz + sum(cp.values()) + sum(cg.values())
    return 1.0 / total
