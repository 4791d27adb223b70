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
    "BEARING_PRESETS",
    "EXAMPLES",
    "AccelerometerSpec",
    "BearingFault",
    "BearingSpec",
    "BearingsSpec",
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
    "check_bearing_faults",
    "defect_limit",
    "format_errors",
    "parse_bearing_faults",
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
    """An accelerometer on the housing, driven by the bearing forces through a few structural
    modes (its transfer path), then its own low-pass (``bandwidth_hz``: 2nd-order Butterworth -3 dB
    point, 0: none), white noise and an ADC (``adc_bits`` over +-``range_m_per_s2``, 0: none)."""

    modes: tuple[HousingMode, ...] = (
        HousingMode(frequency_hz=1800.0, damping_ratio=0.04, gain_pinion_fy=0.02, gain_gear_fy=0.02),
        HousingMode(frequency_hz=3900.0, damping_ratio=0.03, gain_pinion_fx=0.03, gain_gear_fx=-0.03),
        HousingMode(frequency_hz=7300.0, damping_ratio=0.02, gain_pinion_fx=0.015, gain_pinion_fy=0.01),
    )
    noise_rms_m_per_s2: bounded(0.0, 1e3, "m/s^2") = 0.0
    bandwidth_hz: bounded(0.0, 1e6, "Hz") = 0.0
    adc_bits: Annotated[int, Field(strict=True, ge=0, le=32)] = 0
    range_m_per_s2: bounded(1e-3, 1e6, "m/s^2") = 500.0


# The accelerometers on the two bearing housings (defaults: a documented, generic path, each
# dominated by its own bearing through a housing mode and a high-frequency resonance, with a
# weaker cross path from the other bearing through the casing).
PINION_BEARING_ACCELEROMETER = AccelerometerSpec(modes=(
    HousingMode(frequency_hz=2600.0, damping_ratio=0.04, gain_pinion_fx=0.02, gain_pinion_fy=0.01,
                gain_gear_fx=-0.004),
    HousingMode(frequency_hz=11500.0, damping_ratio=0.02, gain_pinion_fx=0.03, gain_pinion_fy=0.02,
                gain_gear_fy=0.003),
))  # fmt: skip
GEAR_BEARING_ACCELEROMETER = AccelerometerSpec(modes=(
    HousingMode(frequency_hz=2300.0, damping_ratio=0.04, gain_gear_fx=0.02, gain_gear_fy=0.01,
                gain_pinion_fx=-0.004),
    HousingMode(frequency_hz=9800.0, damping_ratio=0.02, gain_gear_fx=0.03, gain_gear_fy=0.02,
                gain_pinion_fy=0.003),
))  # fmt: skip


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


INCH = 0.0254  # m, exact
BEARING_PRESETS: dict[str, dict] = {
    # SKF 6205 deep-groove ball bearing (as in the Case Western Reserve bearing data): 25 mm bore,
    # 52 mm outside diameter, 9 balls of 0.3126 in on a 1.537 in pitch circle; C0 clearance.
    "skf_6205": {"elements": 9, "element_diameter_m": 7.94e-3, "pitch_diameter_m": 39.04e-3,
                 "contact_angle_rad": 0.0, "radial_clearance_m": 1.0e-5,
                 "source": "SKF 6205 deep-groove ball bearing (9 x 7.94 mm balls, 39.04 mm pitch diameter)"},
    # MB Manufacturing ER-10K, the bearings of the PHM Society's 2009 data-challenge gearbox
    # (phmsociety.org: 8 elements, 0.3125 in rollers, 1.319 in pitch diameter, contact angle 0)
    "mb_er_10k": {"elements": 8, "element_diameter_m": 0.3125 * INCH, "pitch_diameter_m": 1.319 * INCH,
                  "contact_angle_rad": 0.0, "radial_clearance_m": 1.0e-5,
                  "source": "MB Manufacturing ER-10K (PHM 2009 challenge gearbox): 8 x 0.3125 in, "
                            "1.319 in pitch diameter"},
}  # fmt: skip


class BearingSpec(Frozen):
    """A rolling-element bearing supporting one shaft: inner ring on the shaft, outer ring in the
    housing. ``preset`` fills the geometry of a catalogue bearing (any field given overrides it).

    ``radial_clearance_m`` is the radial internal clearance (the ring's total radial play,
    Harris's P_d); ``slip`` the rms random slip of the cage against its kinematic speed (real
    bearings: 1-2 %), which makes the defect impacts non-periodic. The bearing's stiffness stays
    the support's configured one; the geometry sets its characteristic frequencies, its load
    zone and what a defect does (docs/bearings.md).
    """

    preset: str | None = None
    source: str = ""
    elements: Annotated[int, Field(strict=True, ge=3, le=100)]
    element_diameter_m: bounded(1e-4, 0.5, "m", hint_above=_LENGTH_HINT)
    pitch_diameter_m: bounded(1e-3, 5.0, "m", hint_above=_LENGTH_HINT)
    contact_angle_rad: bounded(0.0, 1.2, "rad", hint_above=_DEG_HINT) = 0.0
    radial_clearance_m: bounded(0.0, 1e-3, "m", hint_above=_LENGTH_HINT) = 0.0
    slip: bounded(0.0, 0.1, "(fraction of the cage speed, rms)") = 0.015

    @model_validator(mode="before")
    @classmethod
    def _preset(cls, data):
        if isinstance(data, Mapping) and data.get("preset") is not None:
            name = data["preset"]
            if name not in BEARING_PRESETS:
                known = ", ".join(BEARING_PRESETS)
                raise ValueError(f"preset = {name!r} is not a known bearing; known: {known}")
            data = {**BEARING_PRESETS[name], **data}
        return data

    @model_validator(mode="after")
    def _geometry(self) -> BearingSpec:
        d, D = self.element_diameter_m, self.pitch_diameter_m
        if d >= D:
            raise ValueError(f"element_diameter_m = {d!r} must be smaller than pitch_diameter_m = {D!r} "
                             f"(allowed: below {D!r} m)")  # fmt: skip
        if self.elements * d >= math.pi * D:
            raise ValueError(f"elements = {self.elements} of element_diameter_m = {d!r} do not fit on the "
                             f"pitch circle (circumference {math.pi * D:.6g} m): at most "
                             f"{math.ceil(math.pi * D / d) - 1} elements")  # fmt: skip
        return self


BearingFaultKind = Literal["outer_race", "inner_race", "rolling_element"]


class BearingFault(Frozen):
    """A localised defect (a spall) in a rolling-element bearing: on the outer race (fixed in the
    housing), the inner race (turning with the shaft) or one rolling element.

    ``width_m`` is its extent along the rolling direction, ``depth_m`` how deep it is (an element
    narrower than the defect cannot reach the bottom: it drops at most D/2 - sqrt(D^2/4 - w^2/4)).
    ``position_rad``: outer race, the defect's angle from the centre of the load zone; inner race,
    its angle from the load direction at shaft angle 0; element, the element's angle from the load
    direction at the start of the run. ``growth_m_per_revolution`` widens it by that much per
    revolution of its shaft up to ``max_width_m``.
    """

    kind: BearingFaultKind
    bearing: Literal["pinion", "gear"]
    width_m: bounded(0.0, 0.05, "m", hint_above=_LENGTH_HINT)
    depth_m: bounded(1e-7, 5e-3, "m", hint_above=_LENGTH_HINT) = 1e-4
    position_rad: bounded(-2 * math.pi, 2 * math.pi, "rad", hint_above=_DEG_HINT, hint_below=_DEG_HINT) = 0.0
    growth_m_per_revolution: bounded(0.0, 1e-4, "m") = 0.0
    max_width_m: bounded(0.0, 0.05, "m", hint_above=_LENGTH_HINT) | None = None

    @model_validator(mode="after")
    def _sized(self) -> BearingFault:
        if self.width_m <= 0 and self.growth_m_per_revolution <= 0:
            raise ValueError(f"a {self.kind} defect needs width_m > 0 (or a growth rate)")
        if self.growth_m_per_revolution > 0 and self.max_width_m is None:
            raise ValueError("a growing bearing defect needs max_width_m (where it stops growing)")
        return self

    def width_after(self, revolutions: float) -> float:
        """The width [m] after ``revolutions`` of its shaft since the fault was set."""
        if self.growth_m_per_revolution <= 0 or revolutions <= 0:
            return self.width_m
        grown = self.width_m + self.growth_m_per_revolution * revolutions
        return min(grown, max(self.max_width_m, self.width_m))


class BearingsSpec(Frozen):
    """The shafts' rolling-element bearings (None: a plain linear support, no bearing faults) and
    the bearing defects in force."""

    pinion: BearingSpec | None = None
    gear: BearingSpec | None = None
    faults: tuple[BearingFault, ...] = ()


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
    """The rig's transducers (defaults: ideal probes at 7.874 V/mm, 1.27 mm gap). ``accelerometer``
    is the generic housing accelerometer; ``*_bearing_accelerometer`` sit on the bearing housings."""

    probes: ProbeSpec = ProbeSpec()
    accelerometer: AccelerometerSpec = AccelerometerSpec()
    pinion_bearing_accelerometer: AccelerometerSpec = PINION_BEARING_ACCELEROMETER
    gear_bearing_accelerometer: AccelerometerSpec = GEAR_BEARING_ACCELEROMETER
    tach: TachSpec = TachSpec()

    @model_validator(mode="before")
    @classmethod
    def _bearing_defaults(cls, data):
        """A bearing accelerometer given in part keeps its default transfer path (modes) unless
        the part names its own."""
        if isinstance(data, Mapping):
            data = dict(data)
            for key, default in (("pinion_bearing_accelerometer", PINION_BEARING_ACCELEROMETER),
                                 ("gear_bearing_accelerometer", GEAR_BEARING_ACCELEROMETER)):  # fmt: skip
                if isinstance(data.get(key), Mapping) and "modes" not in data[key]:
                    data[key] = {"modes": default.modes, **data[key]}
        return data

    def accelerometers(self) -> dict[str, AccelerometerSpec]:
        """Location -> accelerometer (the channel is ``<location>_acceleration``)."""
        return {"housing": self.accelerometer, "pinion_bearing": self.pinion_bearing_accelerometer,
                "gear_bearing": self.gear_bearing_accelerometer}  # fmt: skip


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
    bearings: BearingsSpec = BearingsSpec()
    operating_point: OperatingPoint
    base_dir: str = Field(default="", exclude=True, description="for relative table paths")

    @model_validator(mode="after")
    def _fault_teeth(self) -> GearboxConfig:
        check_tooth_faults(self, self.gear_errors.tooth_faults, "gear_errors.tooth_faults")
        check_bearing_faults(self, self.bearings.faults, "bearings.faults")
        return self


def parse_tooth_faults(text: str, cfg: GearboxConfig, where: str = "tooth_faults") -> tuple[ToothFault, ...]:
    """Tooth faults from YAML/JSON text (a list of ToothFault mappings), checked against ``cfg``."""
    example = "[{kind: root_crack, gear: pinion, tooth: 3, crack_depth_m: 0.001}]"
    return _parse_faults(text, cfg, where, ToothFault, check_tooth_faults, example)


def check_tooth_faults(cfg: GearboxConfig, faults, where: str) -> None:
    """Raise ValueError if a fault names a tooth the gear does not have, or is wider than the face."""
    for i, f in enumerate(faults):
        spec = getattr(cfg, f.gear)
        if f.tooth >= spec.teeth:
            raise ValueError(f"{where}.{i}.tooth = {f.tooth}: the {f.gear} has teeth 0 to {spec.teeth - 1}")
        if f.width_m > spec.face_width_m * (1 + 1e-9):
            raise ValueError(f"{where}.{i}.width_m = {f.width_m!r} exceeds the {f.gear}'s face width "
                             f"{spec.face_width_m!r} m")  # fmt: skip


def parse_bearing_faults(text: str, cfg: GearboxConfig,
                         where: str = "bearing_faults") -> tuple[BearingFault, ...]:  # fmt: skip
    """Bearing faults from YAML/JSON text (a list of BearingFault mappings), checked against ``cfg``."""
    example = "[{kind: outer_race, bearing: pinion, width_m: 0.0005, depth_m: 0.0001}]"
    return _parse_faults(text, cfg, where, BearingFault, check_bearing_faults, example)


def _parse_faults(text: str, cfg: GearboxConfig, where: str, kind: type[Frozen], check,
                  example: str) -> tuple:  # fmt: skip
    """A YAML/JSON list of ``kind`` mappings, each validated, then ``check``ed against ``cfg``."""
    try:
        data = yaml.safe_load(text) if text.strip() else []
    except yaml.YAMLError as err:
        raise ConfigError(f"{where} is not valid YAML: {err}") from None
    if data is None:
        data = []
    if isinstance(data, Mapping):
        data = [data]
    if not isinstance(data, list):
        raise ConfigError(f"{where} = {text!r}: give a list of faults, e.g. {example}")
    faults = []
    for i, item in enumerate(data):
        try:
            faults.append(kind.model_validate(item))
        except ValidationError as err:
            raise ConfigError(format_errors(err, f"{where}.{i}")) from None
    try:
        check(cfg, faults, where)
    except ValueError as err:
        raise ConfigError(str(err)) from None
    return tuple(faults)


def defect_limit(bearing: BearingSpec, kind: str) -> float:
    """The widest defect [m] of ``kind`` the model takes on ``bearing``: on a race, narrower than the
    arc between two elements there (one element in the defect at a time); on an element, narrower
    than a quarter of its circumference (it strikes both races once per spin revolution)."""
    d, D, Z = bearing.element_diameter_m, bearing.pitch_diameter_m, bearing.elements
    dc = d * math.cos(bearing.contact_angle_rad)
    if kind == "outer_race":
        return math.pi * (D + dc) / Z
    if kind == "inner_race":
        return math.pi * (D - dc) / Z
    return math.pi * d / 4


def check_bearing_faults(cfg: GearboxConfig, faults, where: str) -> None:
    """Raise ValueError if a fault names a bearing that is not configured, or is wider than the
    model allows on its race or element (``defect_limit``)."""
    for i, f in enumerate(faults):
        bearing = getattr(cfg.bearings, f.bearing)
        if bearing is None:
            known = [b for b in ("pinion", "gear") if getattr(cfg.bearings, b) is not None]
            raise ValueError(f"{where}.{i}.bearing = {f.bearing!r}: no rolling-element bearing is "
                             f"configured there (bearings.{f.bearing}); configured: "
                             f"{', '.join(known) or 'none'}")  # fmt: skip
        limit = defect_limit(bearing, f.kind)
        for field in ("width_m", "max_width_m"):
            w = getattr(f, field)
            if w is not None and w >= limit:
                place = "the element's quarter circumference" if f.kind == "rolling_element" else (
                    f"the {f.kind.replace('_', ' ')} arc between two elements")
                raise ValueError(f"{where}.{i}.{field} = {w!r} is wider than the {f.bearing} bearing allows: "
                                 f"below {limit:.6g} m ({place})")  # fmt: skip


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
