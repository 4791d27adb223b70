"""Gear-pair and rig configuration: YAML in, validated immutable objects out.

Every quantity is SI and its unit is part of its key (``face_width_m``,
``pressure_angle_rad``, ``youngs_modulus_pa``); temperatures are in degrees Celsius
(``_c``), as ROS ``sensor_msgs/Temperature`` does. Values outside physically plausible
ranges are rejected with a message that names the field, the value, the allowed range and,
where the value looks like a common unit mistake (degrees for radians, millimetres or
inches for metres), says so.

Validation happens once, here, at the edge; the physics only ever sees these frozen objects.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Literal

import yaml
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, model_validator

__all__ = [
    "EXAMPLES",
    "ConfigError",
    "FrictionSpec",
    "GearSpec",
    "GearboxConfig",
    "Lubricant",
    "Material",
    "MeshStiffnessSpec",
    "OperatingPoint",
    "PairSpec",
    "ProbeSpec",
    "SensorsSpec",
    "ShaftSpec",
    "Support",
    "TipRelief",
    "ToothFault",
    "ViscosityPoint",
    "bounded",
    "format_errors",
    "parse_tooth_faults",
]

EXAMPLES = ("example_i", "example_ii_a", "example_ii_b")


class ConfigError(ValueError):
    """A configuration value is missing, unknown, malformed or out of its allowed range."""


def bounded(lo: float, hi: float, unit: str, *, hint_above: str = "", hint_below: str = ""):
    """A finite float type restricted to [lo, hi], whose error says the range and unit."""

    def check(value: float) -> float:
        if not (lo <= value <= hi):
            hint = ""
            if value > hi and hint_above:
                hint = f"; {hint_above}"
            elif value < lo and hint_below:
                hint = f"; {hint_below}"
            raise ValueError(f"{value!r} is outside the allowed range {lo:g} to {hi:g} {unit}{hint}")
        return value

    return Annotated[float, Field(allow_inf_nan=False), AfterValidator(check)]


_LENGTH_HINT = "the value looks like millimetres or inches: lengths are in metres"
_DEG_HINT = "the value looks like degrees: angles are in radians"

Length = bounded(1e-4, 5.0, "m", hint_above=_LENGTH_HINT)
SmallLength = bounded(0.0, 5e-3, "m", hint_above=_LENGTH_HINT)
Stiffness = bounded(1e4, 1e13, "N/m")
DampingRatio = bounded(0.0, 1.0, "(dimensionless)")


class Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class Material(Frozen):
    """Isotropic elastic material."""

    youngs_modulus_pa: bounded(1e9, 1e12, "Pa", hint_below="the value looks like psi or MPa")
    poisson_ratio: bounded(0.0, 0.49, "(dimensionless)")
    density_kg_per_m3: bounded(500.0, 25000.0, "kg/m^3")


class TipRelief(Frozen):
    """Tip relief of one gear: starts at a roll angle and grows to ``amount_m`` at the tip.

    The relief is measured normal to the profile (along the line of action); ``linear``
    grows in proportion to the roll angle beyond the start, ``parabolic`` with its square.
    """

    shape: Literal["linear", "parabolic"]
    start_roll_angle_rad: bounded(0.0, 1.5, "rad", hint_above=_DEG_HINT)
    amount_m: bounded(0.0, 1e-3, "m", hint_above=_LENGTH_HINT)


class ShaftSpec(Frozen):
    """Solid shaft between two bearings (paper Eq. 5, gear at distances a and b)."""

    diameter_m: Length
    bearing_distance_a_m: Length
    bearing_distance_b_m: Length


class Support(Frozen):
    """Shaft-bearing support of one gear body, in the LOA (x) and OLOA (y) directions.

    Without ``shaft`` the bearing stiffnesses are the combined shaft-bearing values (as
    the paper's Example I gives them); with ``shaft`` the Eq. 5 shaft stiffness acts in
    series with them.
    """

    bearing_stiffness_x_n_per_m: Stiffness
    bearing_stiffness_y_n_per_m: Stiffness
    damping_ratio_x: DampingRatio
    damping_ratio_y: DampingRatio
    shaft: ShaftSpec | None = None


class GearSpec(Frozen):
    """One gear of the pair (the pinion or the gear)."""

    teeth: Annotated[int, Field(strict=True)]
    outside_diameter_m: Length
    root_diameter_m: Length
    face_width_m: Length
    tooth_thickness_m: Annotated[
        Length, Field(description="circular tooth thickness on the reference pitch circle")
    ]
    bore_diameter_m: Annotated[
        bounded(0.0, 5.0, "m", hint_above=_LENGTH_HINT),
        Field(description="inner diameter of the gear body (fillet-foundation model)"),
    ]
    material: Material
    mass_kg: bounded(1e-3, 1e5, "kg") | None = None
    polar_inertia_kg_m2: bounded(1e-9, 1e5, "kg*m^2") | None = None
    tip_relief: TipRelief | None = None
    support: Support
    probe_axial_offset_m: Annotated[
        bounded(0.0, 5.0, "m", hint_above=_LENGTH_HINT),
        Field(description="axial distance from the gear mid-plane to the proximity probes"),
    ] = 0.0

    @model_validator(mode="after")
    def _check(self) -> GearSpec:
        if not 5 <= self.teeth <= 1000:
            raise ValueError(f"teeth = {self.teeth} is outside the allowed range 5 to 1000")
        if self.root_diameter_m >= self.outside_diameter_m:
            raise ValueError(
                f"root_diameter_m = {self.root_diameter_m!r} must be smaller than "
                f"outside_diameter_m = {self.outside_diameter_m!r}"
            )
        if self.bore_diameter_m >= self.root_diameter_m:
            raise ValueError(
                f"bore_diameter_m = {self.bore_diameter_m!r} must be smaller than "
                f"root_diameter_m = {self.root_diameter_m!r}"
            )
        return self


class PairSpec(Frozen):
    """Basic rack and mounting of the pair. Give exactly one of module or diametral pitch."""

    module_m: bounded(1e-4, 0.1, "m", hint_above="the value looks like millimetres") | None = None
    diametral_pitch_per_m: bounded(10.0, 1e4, "1/m", hint_below="the value looks like 1/inch") | None = None
    pressure_angle_rad: bounded(0.17, 0.62, "rad (10 to 35 deg)", hint_above=_DEG_HINT)
    centre_distance_m: Length
    mesh_damping_ratio: DampingRatio
    backlash_m: Annotated[
        SmallLength | None,
        Field(description="normal backlash along the line of action [m]; default: what the tooth "
                          "thicknesses leave at the centre distance"),
    ] = None
    contact: Annotated[
        Literal["nonlinear", "linear"],
        Field(description="nonlinear: unilateral contact per tooth pair with backlash (teeth separate, "
                          "coast flanks strike); linear: the paper's LTV model, teeth never separate"),
    ] = "nonlinear"

    @model_validator(mode="after")
    def _one_pitch(self) -> PairSpec:
        if (self.module_m is None) == (self.diametral_pitch_per_m is None):
            raise ValueError("give exactly one of module_m and diametral_pitch_per_m")
        return self

    @property
    def module(self) -> float:
        """Module [m]."""
        return self.module_m if self.module_m is not None else 1.0 / self.diametral_pitch_per_m


class ViscosityPoint(Frozen):
    temperature_c: bounded(-50.0, 300.0, "degC")
    kinematic_viscosity_m2_per_s: bounded(
        1e-7, 1e-2, "m^2/s", hint_above="the value looks like centistokes (1 cSt = 1e-6 m^2/s)"
    )


class Lubricant(Frozen):
    """Oil: Walther (ASTM D341) viscosity-temperature law through two catalogue points."""

    name: str
    source: str = ""
    viscosity_points: tuple[ViscosityPoint, ViscosityPoint]
    density_kg_per_m3_at_15c: bounded(500.0, 2000.0, "kg/m^3")
    density_temperature_coefficient_per_k: bounded(0.0, 2e-3, "1/K") = 6.5e-4

    @model_validator(mode="after")
    def _distinct(self) -> Lubricant:
        a, b = self.viscosity_points
        if abs(a.temperature_c - b.temperature_c) < 1.0:
            raise ValueError("viscosity_points need two different temperatures (>= 1 degC apart)")
        if (a.temperature_c - b.temperature_c) * (
            a.kinematic_viscosity_m2_per_s - b.kinematic_viscosity_m2_per_s
        ) >= 0:
            raise ValueError("viscosity_points: viscosity must fall as temperature rises")
        return self


FrictionLaw = Literal["none", "constant", "benedict_kelley"]


class FrictionSpec(Frozen):
    """Sliding friction at the mesh.

    ``constant``: Coulomb with ``mu``. ``benedict_kelley``: Eq. 22; with
    ``evaluation: mean`` its average over the roll angle is used as a Coulomb coefficient
    (the paper's Table 3 practice), with ``local`` mu(roll angle) is used directly.
    """

    law: FrictionLaw = "benedict_kelley"
    mu: bounded(0.0, 0.5, "(dimensionless)") = 0.0
    evaluation: Literal["mean", "local"] = "mean"
    surface_roughness_m: bounded(0.0, 5e-6, "m", hint_above="the value looks like micrometres")
    mu_local_max: bounded(0.0, 1.0, "(dimensionless)") = 0.15


class MeshStiffnessSpec(Frozen):
    """Where k(tau) comes from: the built-in analysis, or a user's CSV table.

    The table has a header line and two columns: the abscissa (``roll_distance_m`` along
    the line of action from the start of contact A, or ``cycle_fraction`` = tau / t_c from
    0 to at most ceil(sigma)) and ``stiffness_n_per_m`` of one tooth pair.
    """

    source: Literal["potential_energy", "table"] = "potential_energy"
    table_path: str | None = None
    tip_corner_contact: bool = Field(
        default=True,
        description="premature/prolonged contact of the loaded teeth at the tip corners (beyond A and D)",
    )
    points_per_mesh_cycle: Annotated[int, Field(ge=32, le=4096)] = 256

    @model_validator(mode="after")
    def _path(self) -> MeshStiffnessSpec:
        if self.source == "table" and not self.table_path:
            raise ValueError("source = 'table' needs table_path (a CSV file)")
        return self


class OperatingPoint(Frozen):
    """Operating point: pinion speed and input torque, oil temperature."""

    pinion_speed_rad_per_s: bounded(
        1e-3, 2.0e4, "rad/s", hint_above="the value looks like rpm: speeds are in rad/s"
    )
    pinion_torque_n_m: bounded(0.0, 1e6, "N*m")
    oil_temperature_c: bounded(-40.0, 250.0, "degC")


class RunoutHarmonic(Frozen):
    """One order of a target collar's runout: amplitude * cos(order * shaft angle + phase)."""

    order: Annotated[int, Field(strict=True, ge=1, le=50)]
    amplitude_m: bounded(0.0, 1e-3, "m", hint_above=_LENGTH_HINT)
    phase_rad: bounded(-2 * math.pi, 2 * math.pi, "rad", hint_above=_DEG_HINT, hint_below=_DEG_HINT) = 0.0


class ProbeSpec(Frozen):
    """Eddy-current proximity probes facing a collar on each shaft, one per axis (x along
    the LOA, y across it), on the positive side of their axis: the gap shrinks as the shaft
    moves towards the probe. Output (API 670 sense): V = -sensitivity * gap, plus runout of
    the collar (mechanical: the surface; electrical: its material, seen as an apparent gap),
    noise, a low-pass of the probe driver and the ADC."""

    sensitivity_v_per_m: bounded(100.0, 1e5, "V/m", hint_below="the value looks like V/mm or mV/mil") = (
        7874.0  # 200 mV/mil
    )
    gap_m: bounded(1e-5, 5e-3, "m", hint_above=_LENGTH_HINT) = 1.27e-3
    mechanical_runout: tuple[RunoutHarmonic, ...] = ()
    electrical_runout: tuple[RunoutHarmonic, ...] = ()
    noise_rms_v: bounded(0.0, 1.0, "V") = 0.0
    bandwidth_hz: bounded(0.0, 1e6, "Hz") = 0.0  # 2nd-order Butterworth -3 dB point; 0: none
    adc_bits: Annotated[int, Field(strict=True, ge=0, le=32)] = 0  # 0: no quantisation
    adc_min_v: bounded(-100.0, 100.0, "V") = -24.0
    adc_max_v: bounded(-100.0, 100.0, "V") = 0.0

    @model_validator(mode="after")
    def _range(self):
        if self.adc_max_v <= self.adc_min_v:
            raise ValueError(f"adc_max_v = {self.adc_max_v!r} must exceed adc_min_v = {self.adc_min_v!r}")
        return self


class HousingMode(Frozen):
    """One structural mode of the transfer path from the bearing forces to the housing
    accelerometer: a'' of H(s) = s^2 sum_i g_i F_i / (s^2 + 2 zeta w s + w^2)."""

    frequency_hz: bounded(1.0, 1e5, "Hz")
    damping_ratio: bounded(1e-4, 1.0, "(dimensionless)") = 0.03
    # acceleration per bearing force well above the mode [m/s^2 per N = 1/kg]
    gain_pinion_fx: bounded(-10.0, 10.0, "1/kg") = 0.0
    gain_pinion_fy: bounded(-10.0, 10.0, "1/kg") = 0.0
    gain_gear_fx: bounded(-10.0, 10.0, "1/kg") = 0.0
    gain_gear_fy: bounded(-10.0, 10.0, "1/kg") = 0.0


class AccelerometerSpec(Frozen):
    """A housing accelerometer driven by the bearing forces through a few structural modes."""

    modes: tuple[HousingMode, ...] = (
        HousingMode(frequency_hz=1800.0, damping_ratio=0.04, gain_pinion_fy=0.02, gain_gear_fy=0.02),
        HousingMode(frequency_hz=3900.0, damping_ratio=0.03, gain_pinion_fx=0.03, gain_gear_fx=-0.03),
        HousingMode(frequency_hz=7300.0, damping_ratio=0.02, gain_pinion_fx=0.015, gain_pinion_fy=0.01),
    )
    noise_rms_m_per_s2: bounded(0.0, 1e3, "m/s^2") = 0.0


class TachSpec(Frozen):
    """Keyphasor / tachometer edges: Gaussian jitter of each rising edge [s rms]."""

    jitter_s: bounded(0.0, 1e-3, "s", hint_above="the value looks like microseconds: times are in s") = 0.0


FaultKind = Literal["root_crack", "spall", "chipped", "missing", "profile_error"]
_FAULT_SIZE = {"root_crack": "crack_depth_m", "spall": "length_m", "chipped": "depth_m", "missing": None,
               "profile_error": "deviation_m"}  # fmt: skip


class ToothFault(Frozen):
    """A fault on one physical tooth (teeth numbered 0 ... z-1 in the order they come into
    mesh; tooth 0 of both gears enters at the start of mesh cycle 0).

    * ``root_crack``: a straight crack from the root fillet on the tension side, depth
      ``crack_depth_m``, at ``crack_angle_rad`` to the tooth centre line; it lowers the
      bending, shear and axial stiffness of the tooth (potential energy method).
    * ``spall``: material lost over ``width_m`` of the face width and ``length_m`` along the
      line of action, centred at ``profile_position`` (0: start of the active profile, 1:
      the tip; default the pitch point): the Hertzian contact stiffness there falls in
      proportion to the contact width lost.
    * ``chipped``: the tip is broken off over ``width_m`` of the face width and ``depth_m``
      along the line of action from the tip: contacts there carry on the remaining width.
    * ``missing``: the whole tooth is gone (no contact).
    * ``profile_error``: the flank of this tooth lies ``deviation_m`` below the others, normal
      to the profile (material removed: wear, a low tooth, a pitch error): a tooth-to-tooth part
      of the eps_p(t) of Eq. 9, entering the contact analysis as a separation of its pair. (A
      proud tooth is not offered: N_i = k_i delta needs a positive static deflection.)

    ``growth_m_per_load_cycle`` grows the size (crack depth, spall length, chip depth) by
    that much per revolution of its gear (the tooth is loaded once a revolution) up to
    ``max_size_m``; the model follows it in steps of ``growth_step_m``.
    """

    kind: FaultKind
    gear: Literal["pinion", "gear"]
    tooth: Annotated[int, Field(strict=True, ge=0)]
    crack_depth_m: bounded(0.0, 0.05, "m", hint_above=_LENGTH_HINT) = 0.0
    crack_angle_rad: bounded(0.05, 1.5, "rad", hint_above=_DEG_HINT) = math.pi / 4
    width_m: bounded(0.0, 5.0, "m", hint_above=_LENGTH_HINT) = 0.0
    length_m: bounded(0.0, 0.1, "m", hint_above=_LENGTH_HINT) = 0.0
    depth_m: bounded(0.0, 0.1, "m", hint_above=_LENGTH_HINT) = 0.0
    deviation_m: bounded(0.0, 1e-4, "m", hint_above=_LENGTH_HINT) = 0.0
    profile_position: bounded(0.0, 1.0, "(fraction of the active profile)") | None = None
    growth_m_per_load_cycle: bounded(0.0, 1e-3, "m") = 0.0
    max_size_m: bounded(0.0, 0.1, "m", hint_above=_LENGTH_HINT) | None = None
    growth_step_m: bounded(1e-9, 0.01, "m") = 1e-5

    @model_validator(mode="after")
    def _sized(self) -> ToothFault:
        field = _FAULT_SIZE[self.kind]
        if field is not None and getattr(self, field) <= 0 and self.growth_m_per_load_cycle <= 0:
            raise ValueError(f"a {self.kind} needs {field} > 0 (or a growth rate)")
        if self.kind in ("spall", "chipped") and self.width_m <= 0:
            raise ValueError(f"a {self.kind} needs width_m > 0 (the face width it covers)")
        if self.growth_m_per_load_cycle > 0 and field is None:
            raise ValueError("a missing tooth cannot grow (growth_m_per_load_cycle must be 0)")
        if self.growth_m_per_load_cycle > 0 and self.max_size_m is None:
            raise ValueError(f"a growing {self.kind} needs max_size_m (the size at which it stops growing)")
        return self

    @property
    def size_field(self) -> str | None:
        return _FAULT_SIZE[self.kind]

    @property
    def size(self) -> float:
        """The size that grows [m] (0 for a missing tooth)."""
        return getattr(self, self.size_field) if self.size_field else 0.0

    def at_load_cycles(self, load_cycles: int) -> ToothFault:
        """This fault after ``load_cycles`` revolutions of its gear (size quantised)."""
        if self.growth_m_per_load_cycle <= 0 or load_cycles <= 0:
            return self
        size = self.size + self.growth_m_per_load_cycle * load_cycles
        if self.max_size_m is not None:
            size = min(size, max(self.max_size_m, self.size))
        size = self.size + math.floor((size - self.size) / self.growth_step_m + 1e-9) * self.growth_step_m
        size = round(size, 12)
        return self if size == self.size else self.model_copy(update={self.size_field: size})


class GearErrors(Frozen):
    """Geometric errors of the gears: the eccentricity of each gear's pitch circle relative to
    its shaft (once per revolution of its own gear). Along the line of action it acts as a
    mesh displacement excitation eps(t) of Eq. 9: mesh deflection = delta + eps.

    ``*_profile_slope_error_m`` is a manufacturing profile (pressure angle) error of every
    tooth of that gear: material removed normal to the profile, growing linearly from 0 at
    the start of the active profile to the value at the tip (negative: added). It is the
    eps_p of Eq. 9 and enters the static contact analysis as a separation, as tip relief does,
    so the load sharing, k_i and the STE see it. ``tooth_faults`` are per-tooth faults."""

    pinion_eccentricity_m: bounded(0.0, 1e-3, "m", hint_above=_LENGTH_HINT) = 0.0
    pinion_eccentricity_phase_rad: bounded(-2 * math.pi, 2 * math.pi, "rad", hint_above=_DEG_HINT) = 0.0
    gear_eccentricity_m: bounded(0.0, 1e-3, "m", hint_above=_LENGTH_HINT) = 0.0
    gear_eccentricity_phase_rad: bounded(-2 * math.pi, 2 * math.pi, "rad", hint_above=_DEG_HINT) = 0.0
    pinion_profile_slope_error_m: bounded(-1e-4, 1e-4, "m", hint_above=_LENGTH_HINT) = 0.0
    gear_profile_slope_error_m: bounded(-1e-4, 1e-4, "m", hint_above=_LENGTH_HINT) = 0.0
    tooth_faults: tuple[ToothFault, ...] = ()

    @property
    def any(self) -> bool:
        return self.pinion_eccentricity_m > 0 or self.gear_eccentricity_m > 0


class SensorsSpec(Frozen):
    """The rig's transducers (defaults: ideal probes at 7.874 V/mm, 1.27 mm gap)."""

    probes: ProbeSpec = ProbeSpec()
    accelerometer: AccelerometerSpec = AccelerometerSpec()
    tach: TachSpec = TachSpec()


class GearboxConfig(Frozen):
    """A complete gear pair with its rig, lubricant and default operating point."""

    name: str
    description: str = ""
    notes: tuple[str, ...] = ()
    pinion: GearSpec
    gear: GearSpec
    pair: PairSpec
    lubricant: Lubricant
    friction: FrictionSpec
    mesh_stiffness: MeshStiffnessSpec = MeshStiffnessSpec()
    sensors: SensorsSpec = SensorsSpec()
    gear_errors: GearErrors = GearErrors()
    operating_point: OperatingPoint
    base_dir: str = Field(default="", exclude=True, description="for relative table paths")

    @model_validator(mode="after")
    def _fault_teeth(self) -> GearboxConfig:
        check_tooth_faults(self, self.gear_errors.tooth_faults, "gear_errors.tooth_faults")
        return self


def parse_tooth_faults(text: str, cfg: GearboxConfig, where: str = "tooth_faults") -> tuple[ToothFault, ...]:
    """Tooth faults from YAML/JSON text (a list of ToothFault mappings), checked against ``cfg``."""
    try:
        data = yaml.safe_load(text) if text.strip() else []
    except yaml.YAMLError as err:
        raise ConfigError(f"{where} is not valid YAML: {err}") from None
    if data is None:
        data = []
    if isinstance(data, Mapping):
        data = [data]
    if not isinstance(data, list):
        raise ConfigError(f"{where} = {text!r}: give a list of faults, e.g. "
                          "[{kind: root_crack, gear: pinion, tooth: 3, crack_depth_m: 0.001}]")  # fmt: skip
    faults = []
    for i, item in enumerate(data):
        try:
            faults.append(ToothFault.model_validate(item))
        except ValidationError as err:
            raise ConfigError(format_errors(err, f"{where}.{i}")) from None
    try:
        check_tooth_faults(cfg, faults, where)
    except ValueError as err:
        raise ConfigError(str(err)) from None
    return tuple(faults)


def check_tooth_faults(cfg: GearboxConfig, faults, where: str) -> None:
    """Raise ValueError if a fault names a tooth the gear does not have, or is wider than the face."""
    for i, f in enumerate(faults):
        spec = getattr(cfg, f.gear)
        if f.tooth >= spec.teeth:
            raise ValueError(f"{where}.{i}.tooth = {f.tooth}: the {f.gear} has teeth 0 to {spec.teeth - 1}")
        if f.width_m > spec.face_width_m * (1 + 1e-9):
            raise ValueError(f"{where}.{i}.width_m = {f.width_m!r} exceeds the {f.gear}'s face width "
                             f"{spec.face_width_m!r} m")  # fmt: skip


def format_errors(err: ValidationError, origin: str, what: str = "gearbox configuration") -> str:
    """A pydantic error as lines that name every bad field, its value and what is allowed."""
    lines = [f"invalid {what} ({origin}):"]
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"]) or "(top level)"
        msg = e["msg"].removeprefix("Value error, ")
        if e["type"] == "extra_forbidden":
            msg = "unknown key (check spelling and the unit suffix; units are SI)"
        elif e["type"] in ("float_parsing", "float_type", "int_type", "int_parsing"):
            msg += "; give a plain SI number (the unit is in the key name)"
        value = e.get("input")
        shown = "" if isinstance(value, dict) or e["type"] == "missing" else f" = {value!r}"
        lines.append(f"  {loc}{shown}: {msg}")
    return "\n".join(lines)


def resolve_table_path(cfg: GearboxConfig) -> Path:
    """Absolute path of the user's stiffness table (relative paths are relative to the YAML)."""
    assert cfg.mesh_stiffness.table_path is not None
    p = Path(cfg.mesh_stiffness.table_path)
    return p if p.is_absolute() else Path(cfg.base_dir or ".") / p
