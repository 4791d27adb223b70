# Example II-B with a 1 mm root crack at 45 deg on pinion tooth 3 (scripts/make_bags.py)
name: example_ii_b
description: NASA Glenn gear noise rig spur pair (unity ratio), tip relief (II-B),
  paper Table 2
notes:
- 'Masses and polar inertias are not in Table 2: derived from the geometry (steel
  disk of the face width with a 1.0 in bore, teeth from the involute profile).'
- 'Assumed (not in the paper): combined shaft-bearing stiffness 20E6 lb/in as Example
  I, bearing damping ratio 0.02, mesh damping ratio 0.05, bore 1.0 in, MIL-PRF-23699
  oil.'
- 'Assumed (not in the paper): each shaft runs in SKF 6205 deep-groove ball bearings
  (25 mm bore), the rolling-element geometry of bearings.pinion and bearings.gear;
  no bearing defect.'
- Table 2 prints a profile contact ratio of 1.63, which corresponds to the standard
  outside diameter of 3.75 in; the printed 3.738 in gives 1.57.
- 'Default operating point: 4875 rpm, 500 lb in, 140 degF (Figs. 13-15).'
pinion:
  teeth: 28
  outside_diameter_m: 0.0949452
  root_diameter_m: 0.07973059999999998
  face_width_m: 0.00635
  tooth_thickness_m: 0.0048514
  bore_diameter_m: 0.0254
  material:
    youngs_modulus_pa: 206842718795.0508
    poisson_ratio: 0.3
    density_kg_per_m3: 7801.43348008696
  mass_kg: null
  polar_inertia_kg_m2: null
  tip_relief:
    shape: linear
    start_roll_angle_rad: 0.4276056667386107
    amount_m: 1.778e-05
  support:
    bearing_stiffness_x_n_per_m: 3502536704.9295273
    bearing_stiffness_y_n_per_m: 3502536704.9295273
    damping_ratio_x: 0.02
    damping_ratio_y: 0.02
    shaft: null
  probe_axial_offset_m: 0.0254
gear:
  teeth: 28
  outside_diameter_m: 0.0949452
  root_diameter_m: 0.07973059999999998
  face_width_m: 0.00635
  tooth_thickness_m: 0.0048514
  bore_diameter_m: 0.0254
  material:
    youngs_modulus_pa: 206842718795.0508
    poisson_ratio: 0.3
    density_kg_per_m3: 7801.43348008696
  mass_kg: null
  polar_inertia_kg_m2: null
  tip_relief:
    shape: linear
    start_roll_angle_rad: 0.4276056667386107
    amount_m: 1.778e-05
  support:
    bearing_stiffness_x_n_per_m: 3502536704.9295273
    bearing_stiffness_y_n_per_m: 3502536704.9295273
    damping_ratio_x: 0.02
    damping_ratio_y: 0.02
    shaft: null
  probe_axial_offset_m: 0.0254
pair:
  module_m: null
  diametral_pitch_per_m: 314.96062992125985
  pressure_angle_rad: 0.3490658503988659
  centre_distance_m: 0.08889999999999999
  mesh_damping_ratio: 0.05
  backlash_m: null
  contact: nonlinear
lubricant:
  name: MIL-PRF-23699 synthetic turbine oil (Mobil Jet Oil II typical properties)
  source: assumed; the paper does not name the oil. Typical catalogue values, Walther
    (ASTM D341) law through them
  viscosity_points:
  - temperature_c: 40.0
    kinematic_viscosity_m2_per_s: 2.76e-05
  - temperature_c: 100.0
    kinematic_viscosity_m2_per_s: 5.1e-06
  density_kg_per_m3_at_15c: 1003.0
  density_temperature_coefficient_per_k: 0.00065
friction:
  law: benedict_kelley
  mu: 0.0
  evaluation: mean
  surface_roughness_m: 1.32e-07
  mu_local_max: 0.15
mesh_stiffness:
  source: potential_energy
  table_path: null
  tip_corner_contact: true
  points_per_mesh_cycle: 256
sensors:
  probes:
    sensitivity_v_per_m: 7874.0
    gap_m: 0.00127
    mechanical_runout: []
    electrical_runout: []
    noise_rms_v: 0.0
    bandwidth_hz: 0.0
    adc_bits: 0
    adc_min_v: -24.0
    adc_max_v: 0.0
  accelerometer:
    modes:
    - frequency_hz: 1800.0
      damping_ratio: 0.04
      gain_pinion_fx: 0.0
      gain_pinion_fy: 0.02
      gain_gear_fx: 0.0
      gain_gear_fy: 0.02
    - frequency_hz: 3900.0
      damping_ratio: 0.03
      gain_pinion_fx: 0.03
      gain_pinion_fy: 0.0
      gain_gear_fx: -0.03
      gain_gear_fy: 0.0
    - frequency_hz: 7300.0
      damping_ratio: 0.02
      gain_pinion_fx: 0.015
      gain_pinion_fy: 0.01
      gain_gear_fx: 0.0
      gain_gear_fy: 0.0
    noise_rms_m_per_s2: 0.0
    bandwidth_hz: 0.0
    adc_bits: 0
    range_m_per_s2: 500.0
  pinion_bearing_accelerometer:
    modes:
    - frequency_hz: 2600.0
      damping_ratio: 0.04
      gain_pinion_fx: 0.02
      gain_pinion_fy: 0.01
      gain_gear_fx: -0.004
      gain_gear_fy: 0.0
    - frequency_hz: 11500.0
      damping_ratio: 0.02
      gain_pinion_fx: 0.03
      gain_pinion_fy: 0.02
      gain_gear_fx: 0.0
      gain_gear_fy: 0.003
    noise_rms_m_per_s2: 0.0
    bandwidth_hz: 0.0
    adc_bits: 0
    range_m_per_s2: 500.0
  gear_bearing_accelerometer:
    modes:
    - frequency_hz: 2300.0
      damping_ratio: 0.04
      gain_pinion_fx: -0.004
      gain_pinion_fy: 0.0
      gain_gear_fx: 0.02
      gain_gear_fy: 0.01
    - frequency_hz: 9800.0
      damping_ratio: 0.02
      gain_pinion_fx: 0.0
      gain_pinion_fy: 0.003
      gain_gear_fx: 0.03
      gain_gear_fy: 0.02
    noise_rms_m_per_s2: 0.0
    bandwidth_hz: 0.0
    adc_bits: 0
    range_m_per_s2: 500.0
  tach:
    jitter_s: 0.0
gear_errors:
  pinion_eccentricity_m: 0.0
  pinion_eccentricity_phase_rad: 0.0
  gear_eccentricity_m: 0.0
  gear_eccentricity_phase_rad: 0.0
  pinion_profile_slope_error_m: 0.0
  gear_profile_slope_error_m: 0.0
  tooth_faults:
  - kind: root_crack
    gear: pinion
    tooth: 3
    crack_depth_m: 0.001
    crack_angle_rad: 0.7853981633974483
bearings:
  pinion:
    preset: skf_6205
    source: SKF 6205 deep-groove ball bearing (9 x 7.94 mm balls, 39.04 mm pitch diameter)
    elements: 9
    element_diameter_m: 0.00794
    pitch_diameter_m: 0.03904
    contact_angle_rad: 0.0
    radial_clearance_m: 1.0e-05
    slip: 0.015
  gear:
    preset: skf_6205
    source: SKF 6205 deep-groove ball bearing (9 x 7.94 mm balls, 39.04 mm pitch diameter)
    elements: 9
    element_diameter_m: 0.00794
    pitch_diameter_m: 0.03904
    contact_angle_rad: 0.0
    radial_clearance_m: 1.0e-05
    slip: 0.015
  faults: []
operating_point:
  pinion_speed_rad_per_s: 510.5088062083414
  pinion_torque_n_m: 56.49241451380834
  oil_temperature_c: 60.0
