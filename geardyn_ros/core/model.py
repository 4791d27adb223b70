"""The linear time-varying gear-pair model: 6-DOF (Eqs. 9-18) and SDOF (Eqs. 19-20).

Frame (docs/model.md): x along the line of action from X towards Y (the direction the
contact point travels), y perpendicular to it from the LOA towards the pinion centre,
z = x cross y (the pinion's sense of rotation); theta_p about +z, theta_g about -z.
N_i > 0 is compression: it pushes the pinion towards -x and the gear towards +x.
Friction F_i = mu s_i N_i with s_i = -1 in approach (A..P) and +1 in recess; it acts
on the pinion as -F_i along y and on the gear as +F_i.

Coordinates. The two rotations are replaced by the relative coordinate
delta_t = r_bp theta_p - r_bg theta_g and the rigid-body rotation psi with
theta_p = psi + a delta_t, theta_g = (r_bp / r_bg) psi - b delta_t,
a = J_g r_bp / D, b = J_p r_bg / D, D = J_p r_bg^2 + J_g r_bp^2, which decouples the
kinetic energy. The mesh forces depend on delta_t, not on psi; psi is the rig's mean
rotation, held at the nominal speed by its drive (which absorbs the friction loss), so the
5 elastic DOFs q = (delta_t, x_p, x_g, y_p, y_g) carry all of the dynamics of Eqs. 11-16:

    J_e delta_t'' = W - sum N_i - sum F_i rho_i,   rho_i = (J_g r_bp X_pi + J_p r_bg X_gi) / D
    m_p x_p'' + c x_p' + K x_p = -sum N_i          m_g x_g'' + c x_g' + K x_g = +sum N_i
    m_p y_p'' + c y_p' + K y_p = -sum F_i          m_g y_g'' + c y_g' + K y_g = +sum F_i

with W = T_e / D = T_p / r_bp for T_g = T_p r_bg / r_bp, delta = delta_t + x_p - x_g
(Eq. 17) and N_i = k_i delta + c_i delta' (Eq. 9, eps = 0 as in the paper's runs).
The SDOF model keeps delta_t only (rigid bearings): Eq. 19.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import operator
from dataclasses import dataclass
from functools import cached_property
from typing import Literal

import numpy as np

from ._kernels import end_terms, model_augmented, model_rhs
from .config import ConfigError, GearboxConfig, GearSpec, Support, ToothFault
from .friction import FrictionModel, FrictionState
from .geometry import GearPairGeometry
from .mesh_stiffness import CycleTable, MeshStiffnessModel
from .teeth import slot_teeth
from .tooth_stiffness import tooth_outline

__all__ = [
    "Bodies",
    "GearSystem",
    "LTVModel",
    "ModelKind",
    "OperatingCondition",
    "Regime",
    "eq21_frequencies",
    "gear_faults",
    "tooth_faults",
]

MIN_MESH_FREQUENCY_HZ = 1.0  # the model's lowest mesh frequency (GearSystem.min_speed)

ModelKind = Literal["mdof", "sdof"]
Regime = tuple[tuple[bool, ...], tuple[bool, ...]]
"""A contact state: (drive flank of each pair slot, coast flank of each coast slot), True where the
pair is in contact (carries load). The linear model is all drive pairs in contact, no coast pair."""
DOF_NAMES = ("delta_t", "pinion_x", "gear_x", "pinion_y", "gear_y")


def _shaft_stiffness(support: Support, E: float) -> float | None:
    """Eq. 5: K_S = 3 E I (a + b) [(a - b)^2 + a b] / (a^3 b^3), I = pi r^4 / 4 [N/m]."""
    s = support.shaft
    if s is None:
        return None
    a, b = s.bearing_distance_a_m, s.bearing_distance_b_m
    inertia = math.pi * (s.diameter_m / 2) ** 4 / 4
    return 3 * E * inertia * (a + b) * ((a - b) ** 2 + a * b) / (a**3 * b**3)


def _series(k_bearing: float, k_shaft: float | None) -> float:
    return k_bearing if k_shaft is None else 1.0 / (1.0 / k_bearing + 1.0 / k_shaft)


@dataclass(frozen=True)
class Bodies:
    """Inertias [kg, kg m^2], support stiffnesses [N/m] and damping [N s/m] of both bodies."""

    m_p: float
    m_g: float
    J_p: float
    J_g: float
    K_px: float
    K_py: float
    K_gx: float
    K_gy: float
    c_px: float
    c_py: float
    c_gx: float
    c_gy: float
    derived: tuple[str, ...] = ()

    @classmethod
    def from_config(cls, cfg: GearboxConfig, geo: GearPairGeometry) -> Bodies:
        derived: list[str] = []
        out: dict[str, float] = {}
        for tag, spec in (("p", cfg.pinion), ("g", cfg.gear)):
            m, J = _mass_from_geometry(spec, geo)
            if spec.mass_kg is None:
                derived.append(f"{'pinion' if tag == 'p' else 'gear'} mass {m:.6g} kg derived from geometry")
            if spec.polar_inertia_kg_m2 is None:
                derived.append(
                    f"{'pinion' if tag == 'p' else 'gear'} polar inertia {J:.6g} kg m^2 derived from geometry"
                )
            mass = spec.mass_kg if spec.mass_kg is not None else m
            out[f"m_{tag}"] = mass
            out[f"J_{tag}"] = spec.polar_inertia_kg_m2 if spec.polar_inertia_kg_m2 is not None else J
            sup = spec.support
            k_sh = _shaft_stiffness(sup, spec.material.youngs_modulus_pa)
            for ax, k_b, zeta in (("x", sup.bearing_stiffness_x_n_per_m, sup.damping_ratio_x),
                                  ("y", sup.bearing_stiffness_y_n_per_m, sup.damping_ratio_y)):  # fmt: skip
                K = _series(k_b, k_sh)
                out[f"K_{tag}{ax}"] = K
                out[f"c_{tag}{ax}"] = 2.0 * zeta * math.sqrt(K * mass)  # c_B = 2 zeta sqrt(K m)
        return cls(**out, derived=tuple(derived))


def _mass_from_geometry(spec: GearSpec, geo: GearPairGeometry) -> tuple[float, float]:
    """Mass [kg] and polar inertia [kg m^2] of a steel blank of the face width with its teeth."""
    r, psi = tooth_outline(spec, module=geo.module, pressure_angle=geo.pressure_angle)
    rho, b = spec.material.density_kg_per_m3, spec.face_width_m
    r_f, r_i = spec.root_diameter_m / 2, spec.bore_diameter_m / 2
    teeth_area = spec.teeth * np.trapezoid(2 * psi * r, r)
    teeth_j = spec.teeth * np.trapezoid(2 * psi * r**3, r)
    m = rho * b * (math.pi * (r_f**2 - r_i**2) + teeth_area)
    J = rho * b * (math.pi / 2 * (r_f**4 - r_i**4) + teeth_j)
    return float(m), float(J)


@dataclass
class GearSystem:
    """Everything about the configured pair that does not depend on the operating point."""

    config: GearboxConfig
    geometry: GearPairGeometry
    stiffness: MeshStiffnessModel
    friction: FrictionModel
    bodies: Bodies

    @classmethod
    def from_config(cls, cfg: GearboxConfig) -> GearSystem:
        geo = GearPairGeometry.from_config(cfg)
        stiff = MeshStiffnessModel.from_config(cfg, geo)
        system = cls(cfg, geo, stiff, FrictionModel(cfg, geo, stiff), Bodies.from_config(cfg, geo))
        if cfg.pair.contact == "nonlinear":
            system.backlash  # noqa: B018 - refuse a backlash the teeth cannot have, at load
        return system

    @property
    def D(self) -> float:
        b, g = self.bodies, self.geometry
        return b.J_p * g.r_bg**2 + b.J_g * g.r_bp**2

    @property
    def J_e(self) -> float:
        """Equivalent mass J_p J_g / (J_p r_bg^2 + J_g r_bp^2) [kg] (Eq. 8)."""
        return self.bodies.J_p * self.bodies.J_g / self.D

    @property
    def split(self) -> tuple[float, float]:
        """(a, b): theta_p = psi + a delta_t, theta_g = (r_bp/r_bg) psi - b delta_t."""
        return (self.bodies.J_g * self.geometry.r_bp / self.D,
                self.bodies.J_p * self.geometry.r_bg / self.D)  # fmt: skip

    def slot_teeth(self, cycle) -> tuple[np.ndarray, np.ndarray]:
        """(pinion teeth, gear teeth), shaped cycle.shape + (slots,), of the pairs in the pair
        slots during mesh cycle(s) ``cycle`` (core.teeth)."""
        g = self.geometry
        return slot_teeth(cycle, self.stiffness.slot_offsets, g.base_pitch, g.z_p, g.z_g)

    def model(self, op: OperatingCondition, slot_faults: tuple = (),
              regime: Regime | None = None) -> LTVModel:  # fmt: skip
        return LTVModel(self, op, slot_faults, regime)

    @property
    def min_speed(self) -> float:
        """The lowest pinion speed the model runs [rad/s]: a mesh frequency of
        ``MIN_MESH_FREQUENCY_HZ`` (below it a mesh cycle outlasts a second and the response is the
        quasi-static one; standstill itself is the static deflection, ``initial: static``)."""
        return MIN_MESH_FREQUENCY_HZ * self.geometry.base_pitch / self.geometry.r_bp

    def check_speed(self, op: OperatingCondition) -> None:
        if op.speed < self.min_speed * (1 - 1e-12):
            low, rpm = self.min_speed, 30 / math.pi
            raise ValueError(
                f"speed = {op.speed:.6g} rad/s ({op.speed * rpm:.6g} rpm) is below the model's minimum "
                f"{low:.6g} rad/s ({low * rpm:.6g} rpm, a mesh frequency of {MIN_MESH_FREQUENCY_HZ:g} Hz)"
            )

    def contact_law(self, op: OperatingCondition) -> str:
        """``nonlinear`` or ``linear``: the operating point's choice, else the configuration's."""
        return op.contact if op.contact is not None else self.config.pair.contact

    @cached_property
    def backlash(self) -> float:
        """Normal backlash b along the line of action [m]: ``pair.backlash_m``, else what the tooth
        thicknesses leave. ConfigError outside 0 to the gear's tooth space."""
        g, given = self.geometry, self.config.pair.backlash_m
        b = g.thickness_backlash if given is None else given
        field = "pair.backlash_m" if given is not None else "the tooth thicknesses (pair.backlash_m unset)"
        if not 0.0 <= b < g.max_backlash:
            raise ConfigError(
                f"{field}: backlash = {b:.6g} m is outside the allowed range 0 to {g.max_backlash:.6g} m "
                f"(the gear's tooth space along the line of action)"
                + ("; the teeth are too thick to mesh at this centre distance: set pair.backlash_m"
                   if given is None and b < 0 else "")
            )
        return b

    @cached_property
    def coast_slots(self) -> tuple[float, int]:
        """(c0, count): coast pair j sits at roll distance c0 + j lambda - s from A of its path at
        mesh phase s (the coast flanks roll the path backwards, D to A, mirrored about the line of
        centres), c0 in [u_lo, u_lo + lambda) for the support [u_lo, u_hi] of a pair's contact."""
        g = self.geometry
        lam = g.base_pitch
        u_lo, u_hi = self.stiffness.support
        c0 = (2.0 * g.L_AP + g.coast_phase - u_lo) % lam + u_lo
        return c0, math.ceil((u_hi - c0) / lam) + 1

    @property
    def gear_inertia_at_pinion(self) -> float:
        """J_g (r_bp / r_bg)^2 [kg m^2]: the gear's inertia seen from the pinion through the mesh."""
        return self.bodies.J_g * (self.geometry.r_bp / self.geometry.r_bg) ** 2

    def mesh_torque(self, op: OperatingCondition) -> float:
        """The pinion-side torque the mesh carries [N m]: the load torque plus the torque that
        accelerates the gear, J_g (r_bp/r_bg)^2 alpha_p (docs/operating-points.md). ValueError if
        negative: the gear's inertia would then drive the pinion (the coast flank), outside this
        model."""
        t = op.torque + self.gear_inertia_at_pinion * op.acceleration
        if t < 0:
            raise ValueError(
                f"acceleration = {op.acceleration:.6g} rad/s^2 at torque {op.torque:.6g} N m: the mesh would "
                f"carry {t:.6g} N m (< 0: the gear's inertia drives the pinion); decelerate by at most "
                f"{op.torque / self.gear_inertia_at_pinion:.6g} rad/s^2 at this load"
            )
        return t


@dataclass(frozen=True)
class OperatingCondition:
    """An operating point and the model choices in force.

    ``friction_law``/``mu`` override the configuration's friction, ``*_eccentricity_m`` and
    ``tooth_faults`` its gear errors (None: as configured), so they can change while running.
    ``torque`` is the load (brake) torque referred to the pinion; ``acceleration`` the pinion's
    angular acceleration imposed by the drive, whose gear-side inertia the mesh also carries
    (:meth:`GearSystem.mesh_torque`). ``stiffness_torque`` [N m], when set, is the mesh torque at
    which the loaded contact analysis (the mesh stiffness) and the friction are evaluated instead
    of the mesh torque itself: a real-time node's *interim* point, which takes a new torque's
    forcing at once while the new point's own discretisation is built (``Stepper``).
    """

    speed: float  # pinion speed [rad/s]
    torque: float  # pinion input torque [N m]
    oil_temp_c: float = 60.0
    friction_law: str | None = None
    mu: float | None = None
    kind: ModelKind = "mdof"
    pinion_eccentricity_m: float | None = None
    gear_eccentricity_m: float | None = None
    tooth_faults: tuple[ToothFault, ...] | None = None
    acceleration: float = 0.0  # pinion angular acceleration [rad/s^2]
    contact: str | None = None  # nonlinear / linear (None: the configuration's pair.contact)
    stiffness_torque: float | None = None  # [N m] an interim point's (see above); None: the mesh torque

    def __post_init__(self) -> None:
        if self.stiffness_torque is not None and not (math.isfinite(self.stiffness_torque)
                                                      and self.stiffness_torque >= 0):  # fmt: skip
            raise ValueError(f"stiffness_torque = {self.stiffness_torque!r} N m must be a finite number >= 0")
        for name in ("speed", "torque", "oil_temp_c", "acceleration"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ValueError(f"{name} = {v!r} is not a finite number")
        if not self.speed > 0:
            raise ValueError(f"speed = {self.speed!r} rad/s: the pinion speed must be positive")
        if self.torque < 0:
            raise ValueError(f"torque = {self.torque!r} N m: the input torque must be >= 0")
        if not -40.0 <= self.oil_temp_c <= 250.0:
            raise ValueError(f"oil_temp_c = {self.oil_temp_c!r} is outside -40 to 250 degC")
        if self.friction_law not in (None, "none", "constant", "benedict_kelley"):
            raise ValueError(
                f"friction_law = {self.friction_law!r} is not one of none, constant, benedict_kelley"
            )
        if self.mu is not None and not (math.isfinite(self.mu) and 0.0 <= self.mu <= 0.5):
            raise ValueError(f"mu = {self.mu!r} is outside 0 to 0.5")
        if self.kind not in ("mdof", "sdof"):
            raise ValueError(f"kind = {self.kind!r} is not one of mdof, sdof")
        if self.contact not in (None, "nonlinear", "linear"):
            raise ValueError(f"contact = {self.contact!r} is not one of nonlinear, linear")
        for name in ("pinion_eccentricity_m", "gear_eccentricity_m"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and 0.0 <= v <= 1e-3):
                raise ValueError(f"{name} = {v!r} is outside 0 to 1e-3 m")

    def __hash__(self) -> int:
        # computed once: the stepper's caches are keyed by operating points, and hashing the faults'
        # models each time cost a tenth of a millisecond a block
        h = self.__dict__.get("_hash")
        if h is None:
            h = hash(_op_fields(self))
            object.__setattr__(self, "_hash", h)
        return h

    def __eq__(self, other: object) -> bool:
        # the same object, or (the hashes kept) one that differs is told apart without comparing
        # every field: the stepper's tables compare points every block
        if self is other:
            return True
        if other.__class__ is not self.__class__:
            return NotImplemented
        return hash(self) == hash(other) and _op_fields(self) == _op_fields(other)

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state.pop("_hash", None)  # (string hashes differ between processes)
        return state

    @classmethod
    def from_config(cls, cfg: GearboxConfig, **overrides) -> OperatingCondition:
        """The configuration's default operating point (``operating_point``), with any field
        replaced by ``overrides`` (e.g. ``kind="sdof"``, ``torque=...``)."""
        d = cfg.operating_point
        fields = {"speed": d.pinion_speed_rad_per_s, "torque": d.pinion_torque_n_m,
                  "oil_temp_c": d.oil_temperature_c}  # fmt: skip
        return cls(**{**fields, **overrides})

    def as_dict(self) -> dict:
        """JSON-ready fields (tooth faults as mappings); ``from_dict`` reads it back."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        if self.tooth_faults is not None:
            out["tooth_faults"] = [f.model_dump(mode="json") for f in self.tooth_faults]
        return out

    @classmethod
    def from_dict(cls, data: dict) -> OperatingCondition:
        """From ``as_dict`` output (unknown keys ignored, e.g. a history entry's block index)."""
        names = {f.name for f in dataclasses.fields(cls)}
        kw = {k: v for k, v in data.items() if k in names}
        if kw.get("tooth_faults") is not None:
            kw["tooth_faults"] = tuple(ToothFault.model_validate(f) for f in kw["tooth_faults"])
        return cls(**kw)


def eccentricities(errors, op: OperatingCondition) -> tuple[float, float]:
    """(pinion, gear) eccentricity in force [m]: the operating point's, else the configured."""
    return tuple(
        getattr(errors, f"{gear}_eccentricity_m") if getattr(op, f"{gear}_eccentricity_m") is None
        else getattr(op, f"{gear}_eccentricity_m")
        for gear in ("pinion", "gear")
    )  # fmt: skip


# an operating point's fields' values, in order (one C call: hashing and comparing points is done
# several times a block)
_op_fields = operator.attrgetter(*(f.name for f in dataclasses.fields(OperatingCondition)))


def tooth_faults(errors, op: OperatingCondition) -> tuple[ToothFault, ...]:
    """The tooth faults in force: the operating point's, else the configured."""
    return errors.tooth_faults if op.tooth_faults is None else op.tooth_faults


def gear_faults(errors, op: OperatingCondition, sized: tuple[ToothFault, ...] | None = None) -> list[dict]:
    """The gear errors in force, as ground-truth fault records (the fields of
    geardyn_msgs/Fault, plus details): an eccentricity is a whole-gear fault, tooth -1; a profile
    slope error a whole-gear fault too; then the tooth faults (at their sizes ``sized``, if
    given: they may have grown)."""
    from .faults import fault_record

    out = [
        {"kind": "eccentricity", "gear": gear, "tooth": -1, "size": size, "size_unit": "m",
         "phase_rad": getattr(errors, f"{gear}_eccentricity_phase_rad")}
        for gear, size in zip(("pinion", "gear"), eccentricities(errors, op), strict=True) if size > 0
    ]  # fmt: skip
    out += [
        {"kind": "profile_slope_error", "gear": gear, "tooth": -1,
         "size": getattr(errors, f"{gear}_profile_slope_error_m"), "size_unit": "m"}
        for gear in ("pinion", "gear") if getattr(errors, f"{gear}_profile_slope_error_m") != 0
    ]  # fmt: skip
    return out + [fault_record(f) for f in (tooth_faults(errors, op) if sized is None else sized)]


@dataclass
class LTVModel:
    """The model at one operating point: z' = A(s) z + b, s the roll distance in the cycle.

    State z = (q, q') with q = (delta_t, x_p, x_g, y_p, y_g) [m] for ``mdof`` and
    q = (delta_t,) for ``sdof``. ``augmented(s)`` returns [[A, b], [0, 0]].
    """

    system: GearSystem
    op: OperatingCondition
    slot_faults: tuple[tuple[int, ToothFault], ...] = ()  # faulty teeth in these pair slots
    regime: Regime | None = None  # the contact state (None: the linear model's)

    def __post_init__(self) -> None:
        sysm, g = self.system, self.system.geometry
        sysm.check_speed(self.op)
        self.contact = sysm.contact_law(self.op)
        self.backlash = sysm.backlash if self.contact == "nonlinear" else math.inf
        self.coast_start, n_coast = sysm.coast_slots
        n_slots = sysm.stiffness.slot_offsets.size
        if self.regime is None:
            self.regime = ((True,) * n_slots, (False,) * n_coast)
        drive, coast = self.regime
        if len(drive) != n_slots or len(coast) != n_coast:
            raise ValueError(f"regime {self.regime!r}: expected {n_slots} drive and {n_coast} coast slots")
        self.drive_on = np.array(drive, dtype=float)
        self.coast_on = np.array(coast, dtype=float)
        self.coasting = any(coast)
        if self.coasting and self.contact == "linear":
            raise ValueError("coast-flank contact needs contact: nonlinear")
        self.torque = sysm.mesh_torque(self.op)  # what the mesh carries [N m]
        load = self._load
        self.table: CycleTable = sysm.stiffness.cycle_table(load, self.slot_faults)
        self.friction: FrictionState = sysm.friction.state(
            torque=load, speed=self.op.speed, oil_temp_c=self.op.oil_temp_c,
            law=self.op.friction_law, mu=self.op.mu,
        )  # fmt: skip
        self.mesh_period = g.mesh_period(self.op.speed)
        self.W = self.torque / g.r_bp
        b = sysm.bodies
        if self.op.kind == "mdof":
            self.n_dof = 5
            self.mass = np.array([sysm.J_e, b.m_p, b.m_g, b.m_p, b.m_g])
            self.K_bear = np.array([0.0, b.K_px, b.K_gx, b.K_py, b.K_gy])
            self.C_bear = np.array([0.0, b.c_px, b.c_gx, b.c_py, b.c_gy])
            self.g = np.array([1.0, 1.0, -1.0, 0.0, 0.0])
            # the coast flanks' line of action is the drive one mirrored about the line of centres:
            # normal n_c = -cos(2 a_w) x - sin(2 a_w) y, friction direction -sin(2 a_w) x + cos(2 a_w) y
            c2, s2 = math.cos(2 * g.operating_pressure_angle), math.sin(2 * g.operating_pressure_angle)
            self.g_coast = np.array([-1.0, -c2, c2, -s2, s2])
            self.h_coast = np.array([0.0, s2, -s2, -c2, c2])
        else:
            self.n_dof = 1
            self.mass = np.array([sysm.J_e])
            self.K_bear = self.C_bear = np.zeros(1)
            self.g = np.ones(1)
            self.g_coast, self.h_coast = -np.ones(1), np.zeros(1)
        self._excitation()

    @property
    def _load(self) -> float:
        """The load of the contact analysis and the friction [N m]: the mesh torque, or an interim
        point's stiffness torque."""
        return self.torque if self.op.stiffness_torque is None else self.op.stiffness_torque

    def with_slot_faults(self, slot_faults: tuple[tuple[int, ToothFault], ...]) -> LTVModel:
        """This model with the faulty teeth of ``slot_faults`` in mesh instead (the same operating
        point and contact state): ``GearSystem.model(op, slot_faults, regime)``, for the price of its
        loaded contact analysis (a cached table) instead of the whole model's set-up; what is derived
        from the table (the cached properties) is derived again when asked."""
        if slot_faults == self.slot_faults:
            return self
        self.contact_args  # noqa: B018 - (formed once, for every copy: it does not depend on the table)
        out = copy.copy(self)
        for name in _DERIVED:
            out.__dict__.pop(name, None)
        out.slot_faults = slot_faults
        out.table = self.system.stiffness.cycle_table(self._load, slot_faults)
        return out

    def _excitation(self) -> None:
        """Gear eccentricities as a mesh excitation: the mesh deflection is g.q + c(t), with
        c(t) = exc . w the compression added by the gears' centre offsets projected on the LOA
        (docs/model.md, Eq. 9, writes delta = ... - eps(t): eps = -c). The oscillator states
        w = (cos th_p, sin th_p, cos th_g, sin th_g) turn with the shafts (w' = R w), so A(s)
        stays periodic in the mesh cycle; w carries the shaft angles across cycles."""
        e = self.system.config.gear_errors
        ep, eg = self.eccentricity = eccentricities(e, self.op)
        self.n_osc = 4 if ep > 0 or eg > 0 else 0
        if not self.n_osc:
            self.exc = self.exc_coast = np.zeros(0)
            self.R = np.zeros((0, 0))
            return
        g = self.system.geometry

        def projection(beta: float) -> np.ndarray:
            fp = e.pinion_eccentricity_phase_rad - beta
            fg = beta - e.gear_eccentricity_phase_rad
            return np.array([ep * math.cos(fp), -ep * math.sin(fp), -eg * math.cos(fg), eg * math.sin(fg)])

        # direction of the LOA in the gear plane, from the line of centres; the coast flanks' LOA is its
        # mirror image. The pinion centre offset e_p at (th_p + phase): + projection compresses the
        # mesh; the gear's offset turns the other way and compresses it with the opposite sign
        beta = math.pi / 2 - g.operating_pressure_angle
        self.exc, self.exc_coast = projection(beta), projection(-beta)
        w_p, w_g = self.op.speed, self.op.speed / g.gear_ratio
        self.R = np.array([[0, -w_p, 0, 0], [w_p, 0, 0, 0], [0, 0, 0, -w_g], [0, 0, w_g, 0]], dtype=float)

    @cached_property
    def faults(self) -> list[dict]:
        """The gear errors in force as fault records (``gear_faults``)."""
        return gear_faults(self.system.config.gear_errors, self.op)

    def fixed_rows(self) -> np.ndarray:
        """``augmented``'s rows that do not depend on the roll distance: the velocities' (q' = v)
        and the shaft oscillators' (w' = R w), and the augmented constant's (zero); the accelerations'
        rows, N to 2N-1, zero here."""
        N, n = self.n_dof, self.n_state
        out = np.zeros((n + 1, n + 1))
        out[:N, N : 2 * N] = np.eye(N)
        out[2 * N : n, 2 * N : n] = self.R
        return out

    # ---- per-pair coefficients ----------------------------------------------------------
    @property
    def dof_names(self) -> tuple[str, ...]:
        return DOF_NAMES[: self.n_dof]

    @property
    def n_state(self) -> int:
        """Elastic states (q, q') and the shaft oscillator states w, if any."""
        return 2 * self.n_dof + self.n_osc

    def oscillator(self, pinion_angle: float, gear_angle: float) -> np.ndarray:
        """The oscillator states w at the given shaft angles [rad] (empty without gear errors)."""
        if not self.n_osc:
            return np.zeros(0)
        p, g = pinion_angle, gear_angle
        return np.array([math.cos(p), math.sin(p), math.cos(g), math.sin(g)])

    @cached_property
    def breakpoints(self) -> np.ndarray:
        """Roll distances in [0, lambda) where A(s) jumps: entry, exit, pitch crossing; when a coast
        pair is in contact, also where its stiffness table has a node (k(s) is piecewise linear: its
        kinks on the grid keep the Magnus step fourth-order)."""
        g = self.system.geometry
        lam = g.base_pitch
        friction = self.friction.mu_mean > 0 or self.friction.local
        pts = [0.0, self.table.s_exit % lam]
        if friction:
            pts.append(g.L_AP % lam)
        if self.coasting:  # where a coast pair passes the ends of a slot's window, or the pitch point
            c0 = self.coast_start
            pts += [c0 % lam, (c0 - self.table.s_exit) % lam] + ([(c0 - g.L_AP) % lam] if friction else [])
            pts += list((c0 - self.table.s) % lam)
        return np.unique(np.array(pts))

    def _terms(self, u: np.ndarray, k: np.ndarray) -> dict[str, np.ndarray]:
        """c_i, signed friction mu_i s_i, moment arms and rho_i of pairs at roll distances u from A of
        their path with stiffness k (either flank: the coast one is the drive one mirrored)."""
        sysm, g = self.system, self.system.geometry
        c = 2.0 * sysm.config.pair.mesh_damping_ratio * np.sqrt(k * sysm.J_e)
        sign = np.where(u < g.L_AP, -1.0, 1.0)
        mu = self.friction.mu_at(u) * (k > 0)
        X_p = g.L_XA + u
        X_g = g.L_XY - X_p
        b = sysm.bodies
        rho = (b.J_g * g.r_bp * X_p + b.J_p * g.r_bg * X_g) / sysm.D
        return {"k": k, "c": c, "mu_s": mu * sign, "mu": mu, "X_p": X_p, "X_g": X_g, "rho": rho, "u": u}

    def pair_terms(self, s, *, all_pairs: bool = False) -> dict[str, np.ndarray]:
        """k_i, c_i, signed friction mu_i s_i, moment arms and rho_i of the drive pairs at roll
        distances s (k_i = 0 for a pair out of contact, unless ``all_pairs``)."""
        s = np.asarray(s, dtype=float)
        k = self.table.pair_stiffness(s)
        if not all_pairs and not all(self.regime[0]):
            k = k * self.drive_on
        return self._terms(s[..., None] + self.table.offsets, k)

    def end_terms(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(k, mu_s, k_coast) at roll distances s (P,): ``pair_terms(s, all_pairs=True)``'s k and
        mu_s (P, slots) and, for the nonlinear contact, ``coast_terms(s, all_pairs=True)``'s k (P,
        coast slots; (P, 0) for the linear model), compiled in one pass (what a discretisation keeps
        at the ends of its intervals)."""
        s = np.ascontiguousarray(s, dtype=float)
        # a[:6]: the table's segments (xs0, k0, xs1, k1), s_exit, the slot offsets; a[7:12]: the friction
        # table (mu_u, mu_v), mu_mean, local, L_AP (``_kernel_arguments``)
        a = self._kernel_arguments
        n_coast = self.coast_on.size if self.contact == "nonlinear" else 0
        k, mus, kc = np.empty((s.size, a[5].size)), np.empty((s.size, a[5].size)), np.empty((s.size, n_coast))
        lo, hi = self.system.stiffness.support
        end_terms(s, *a[:6], *a[7:12], float(self.coast_start), self.system.geometry.base_pitch, float(lo),
                  float(hi), k, mus, kc)  # fmt: skip
        return k, mus, kc

    def coast_positions(self, s) -> np.ndarray:
        """Roll distance from A of each coast pair's path [m] at mesh phase s: (..., coast slots)."""
        s = np.asarray(s, dtype=float)
        lam = self.system.geometry.base_pitch
        return self.coast_start + lam * np.arange(self.coast_on.size) - s[..., None]

    def coast_terms(self, s, *, all_pairs: bool = False) -> dict[str, np.ndarray]:
        """As ``pair_terms``, of the coast pairs (those in contact, or ``all_pairs``): each has the
        stiffness the loaded contact analysis gives a drive pair at the same place on the path."""
        u = self.coast_positions(s)
        lo, hi = self.system.stiffness.support
        inside = (u >= lo) & (u <= hi)
        k = np.where(inside, self.table.along_path(u.ravel(), self.table.k).reshape(u.shape), 0.0)
        return self._terms(u, k if all_pairs else k * self.coast_on)

    def coupling(self, s) -> tuple[np.ndarray, np.ndarray]:
        """Drive-flank coupling columns e_K, e_C (..., n_dof): force = -(e_K delta + e_C delta')."""
        t = self.pair_terms(s)
        Ks, Cs = t["k"].sum(-1), t["c"].sum(-1)
        KG = (t["mu_s"] * t["k"] * t["rho"]).sum(-1)  # friction torque term of the delta_t equation
        CG = (t["mu_s"] * t["c"] * t["rho"]).sum(-1)
        if self.n_dof == 1:
            return (Ks + KG)[..., None], (Cs + CG)[..., None]
        Kf, Cf = (t["mu_s"] * t["k"]).sum(-1), (t["mu_s"] * t["c"]).sum(-1)
        eK = np.stack([Ks + KG, Ks, -Ks, Kf, -Kf], axis=-1)
        eC = np.stack([Cs + CG, Cs, -Cs, Cf, -Cf], axis=-1)
        return eK, eC

    def coast_coupling(self, s) -> tuple[np.ndarray, np.ndarray]:
        """Coast-flank coupling columns (..., n_dof): force = -(e_K beta + e_C beta'), beta the coast
        compression g_coast . q - b (+ the gear errors' part)."""
        t = self.coast_terms(s)
        k, c, mus, rho = t["k"], t["c"], t["mu_s"], t["rho"]
        e0 = np.zeros(self.n_dof)
        e0[0] = 1.0
        out = []
        for x in (k, c):
            out.append(x.sum(-1)[..., None] * self.g_coast + (mus * x * rho).sum(-1)[..., None] * e0
                       + (mus * x).sum(-1)[..., None] * self.h_coast)  # fmt: skip
        return out[0], out[1]

    def _couplings(self, s) -> tuple:
        """(e_K, e_C) of the drive flanks and of the coast flanks ((None, None) without coast contact)."""
        return (*self.coupling(s), *(self.coast_coupling(s) if self.coasting else (None, None)))

    def _matrices(self, eK, eC, eKc, eCc) -> tuple[np.ndarray, np.ndarray]:
        """K and C from the flanks' coupling columns (``_couplings``)."""
        K = eK[..., :, None] * self.g + np.diag(self.K_bear)
        C = eC[..., :, None] * self.g + np.diag(self.C_bear)
        if eKc is not None:
            K = K + eKc[..., :, None] * self.g_coast
            C = C + eCc[..., :, None] * self.g_coast
        return K, C

    def stiffness_damping(self, s) -> tuple[np.ndarray, np.ndarray]:
        """K(s), C(s): (..., n_dof, n_dof) so that M q'' + C q' + K q = f."""
        return self._matrices(*self._couplings(s))

    @property
    def forcing(self) -> np.ndarray:
        """f = (W, 0, ...) [N] (without the coast flanks' backlash term, see ``augmented``)."""
        f = np.zeros(self.n_dof)
        f[0] = self.W
        return f

    def augmented(self, s) -> np.ndarray:
        """[[A(s), B(s) exc, b(s)], [0, R, 0], [0, 0, 0]]: (..., n+1, n+1), n = n_state (compiled)."""
        s = np.asarray(s, dtype=float)
        n = self.n_state
        out = np.empty((s.size, n + 1, n + 1))
        model_augmented(np.ascontiguousarray(s.ravel()), *self._kernel_arguments, self.exc @ self.R,
                        self.exc_coast @ self.R, self.R, out)  # fmt: skip
        return out.reshape(*s.shape, n + 1, n + 1)

    def _augmented(self, s: np.ndarray) -> np.ndarray:
        """``augmented`` in numpy (the compiled form's oracle)."""
        N, n = self.n_dof, self.n_state
        eK, eC, eKc, eCc = self._couplings(s)  # once: the matrices and the excitation columns share them
        K, C = self._matrices(eK, eC, eKc, eCc)
        out = np.zeros((*s.shape, n + 1, n + 1))
        out[..., :N, N : 2 * N] = np.eye(N)
        out[..., N : 2 * N, :N] = -K / self.mass[:, None]
        out[..., N : 2 * N, N : 2 * N] = -C / self.mass[:, None]
        out[..., N : 2 * N, n] = self.forcing / self.mass
        if self.coasting:
            out[..., N : 2 * N, n] += eKc * self.backlash / self.mass  # -e_K (g_c q - b)
        if self.n_osc:  # mesh force -eK (delta + eps) - eC (delta' + eps'), eps = exc w, eps' = exc R w
            gen = eK[..., :, None] * self.exc + eC[..., :, None] * (self.exc @ self.R)
            if self.coasting:
                gen = gen + eKc[..., :, None] * self.exc_coast + eCc[..., :, None] * (self.exc_coast @ self.R)
            out[..., N : 2 * N, 2 * N : n] = -gen / self.mass[:, None]
            out[..., 2 * N : n, 2 * N : n] = self.R
        return out

    @cached_property
    def _kernel_arguments(self) -> tuple:
        """What the compiled ``model_augmented`` and ``model_rhs`` take after their first arguments, up
        to the coast flanks' ``excc``: the stiffness table's segments, the friction table and the
        constants of ``_terms``, the matrices' parts, the coast slots. Built once per model (a reference
        integration calls ``rhs`` ~1e6 times)."""
        sysm, g, fr, t = self.system, self.system.geometry, self.friction, self.table
        b = sysm.bodies
        mu_u, mu_v = (fr.u, fr.mu_of_u) if fr.local else (np.zeros(1), np.zeros(1))
        lo, hi = sysm.stiffness.support
        return (*t.segment_stiffness, t.s_exit, t.offsets, self.drive_on,
                np.ascontiguousarray(mu_u, dtype=float), np.ascontiguousarray(mu_v, dtype=float),
                float(fr.mu_mean), bool(fr.local), g.L_AP, g.L_XA, g.L_XY, b.J_g * g.r_bp, b.J_p * g.r_bg,
                sysm.D, 2.0 * sysm.config.pair.mesh_damping_ratio, sysm.J_e,
                self.mass, self.K_bear, self.C_bear, self.g, self.forcing, self.exc,
                bool(self.coasting), float(self.coast_start), g.base_pitch, self.coast_on, float(lo),
                float(hi), self.g_coast, self.h_coast, float(self.backlash), self.exc_coast)  # fmt: skip

    def rhs(self, s: float, z: np.ndarray) -> np.ndarray:
        """dz/dt at roll distance s (for reference integrators; compiled)."""
        return model_rhs(float(s), np.asarray(z, dtype=float), *self._kernel_arguments, self.R)

    def _rhs(self, s: float, z: np.ndarray) -> np.ndarray:
        """``rhs`` in numpy (the compiled form's oracle)."""
        N = self.n_dof
        q, v, w = z[:N], z[N : 2 * N], z[2 * N :]
        eK, eC = self.coupling(np.asarray(s, dtype=float))
        eps, deps = (self.exc @ w, self.exc @ (self.R @ w)) if self.n_osc else (0.0, 0.0)
        force = (self.forcing - eK * (self.g @ q + eps) - eC * (self.g @ v + deps)
                 - self.K_bear * q - self.C_bear * v)  # fmt: skip
        if self.coasting:
            eKc, eCc = self.coast_coupling(np.asarray(s, dtype=float))
            eps_c, deps_c = (self.exc_coast @ w, self.exc_coast @ (self.R @ w)) if self.n_osc else (0.0, 0.0)
            beta, dbeta = self.g_coast @ q - self.backlash + eps_c, self.g_coast @ v + deps_c
            force = force - eKc * beta - eCc * dbeta
        acc = force / self.mass
        return np.concatenate([v, acc, self.R @ w])

    def compressions(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(delta, delta', beta, beta') of states z (..., n): the drive flanks' compression (the DTE
        with the gear errors' part) and the coast flanks' one, beta = g_coast . q - b (+ its part)."""
        N = self.n_dof
        q, v, w = z[..., :N], z[..., N : 2 * N], z[..., 2 * N : self.n_state]
        d, dd = q @ self.g, v @ self.g
        bc, dbc = q @ self.g_coast - self.backlash, v @ self.g_coast
        if self.n_osc:
            d, dd = d + w @ self.exc, dd + w @ (self.exc @ self.R)
            bc, dbc = bc + w @ self.exc_coast, dbc + w @ (self.exc_coast @ self.R)
        return d, dd, bc, dbc

    def contact_margins(self, s, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For every drive and coast pair, min(k x, k x + c x') [N] at phase s and state z (x the
        flank's compression): positive exactly where the pair is compressed and its contact force
        (elastic + damping) pushes, i.e. where the unilateral contact holds it in contact. Shapes
        (..., drive slots), (..., coast slots); 0 for a pair out of the path."""
        d, dd, bc, dbc = self.compressions(z)
        out = []
        for t, x, dx in ((self.pair_terms(s, all_pairs=True), d, dd),
                         (self.coast_terms(s, all_pairs=True), bc, dbc)):  # fmt: skip
            x, dx = np.asarray(x)[..., None], np.asarray(dx)[..., None]
            out.append(np.minimum(t["k"] * x, t["k"] * x + t["c"] * dx))
        return out[0], out[1]

    # ---- modal analysis ------------------------------------------------------------------
    def averaged_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """K and C averaged over the mesh cycle (exact for the piecewise-linear k table)."""
        lam = self.system.geometry.base_pitch
        nodes = np.unique(np.concatenate([self.table.s, self.breakpoints, [lam]]))
        a, b = nodes[:-1], nodes[1:]
        eps = 1e-9 * (b - a)
        Ka, Ca = self.stiffness_damping(a + eps)
        Kb, Cb = self.stiffness_damping(b - eps)
        w = ((b - a) / (2 * lam))[:, None, None]
        return (w * (Ka + Kb)).sum(0), (w * (Ca + Cb)).sum(0)

    def modes(self) -> tuple[np.ndarray, np.ndarray]:
        """Undamped modes of the time-averaged elastic model: (frequencies [Hz], shapes).

        Ascending; ``shapes[:, r]`` is mode r over ``dof_names``, unit largest entry. The
        6-DOF model also has one rigid-body rotation (0 Hz), not listed. With friction the
        averaged stiffness is not symmetric; the real parts of its eigenvalues are used.
        """
        K, _ = self.averaged_matrices()
        lam, vec = np.linalg.eig(K / self.mass[:, None])
        order = np.argsort(lam.real)
        vec = vec[:, order].real
        vec = vec / vec[np.abs(vec).argmax(axis=0), np.arange(vec.shape[1])]
        return np.sqrt(np.abs(lam.real[order])) / (2 * math.pi), vec

    @cached_property
    def natural_frequency_tuple(self) -> tuple[float, ...]:
        """``natural_frequencies()`` as a tuple, computed once per model (the block records read it)."""
        return tuple(float(f) for f in self.natural_frequencies())

    def natural_frequencies(self) -> np.ndarray:
        """Undamped natural frequencies [Hz] of the time-averaged elastic model (ascending)."""
        return self.modes()[0]

    @cached_property
    def contact_args(self) -> tuple:
        """The coupling and excitation arguments of the contact kernels (``_kernels.mesh_channels``,
        ``coast_channels``): g, g_coast, the backlash (0 under linear contact), the mesh damping's
        c_damp = 2 zeta sqrt(J_e), the excitations exc and exc R, exc_coast and exc_coast R. None of
        them depends on the contact table: a model with other faulty teeth keeps them."""
        c_damp = 2.0 * self.system.config.pair.mesh_damping_ratio * math.sqrt(self.system.J_e)
        excR = self.exc @ self.R if self.n_osc else self.exc
        excRc = self.exc_coast @ self.R if self.n_osc else self.exc_coast
        backlash = self.backlash if self.contact == "nonlinear" else 0.0
        return self.g, self.g_coast, backlash, c_damp, self.exc, excR, self.exc_coast, excRc

    @cached_property
    def spectral_radius(self) -> float:
        """Largest |eigenvalue| of A(s) over the cycle [1/s] (sets the step size)."""
        s = np.linspace(0.0, self.system.geometry.base_pitch, 33)[:-1] + 1e-9
        A = self.augmented(s)[:, :-1, :-1]
        return float(np.abs(np.linalg.eigvals(A)).max())


# an LTVModel's cached properties: what ``with_slot_faults`` leaves to be derived again (but those
# that do not depend on the contact table)
_DERIVED = tuple(name for name, v in vars(LTVModel).items()
                 if isinstance(v, cached_property) and name != "contact_args")  # fmt: skip


def eq21_frequencies(*, k_m: float, m_e: float, m_p: float, m_g: float, K_px: float,
                     K_gx: float) -> np.ndarray:  # fmt: skip
    """Natural frequencies [Hz] of the 3-DOF LOA eigenproblem of Eq. 21 (ascending)."""
    M = np.diag([m_e, m_p, m_g])
    K = np.array([[k_m, k_m, -k_m], [k_m, k_m + K_px, -k_m], [-k_m, -k_m, k_m + K_gx]])
    lam = np.linalg.eigvals(np.linalg.solve(M, K))
    return np.sort(np.sqrt(np.abs(lam.real))) / (2 * math.pi)
