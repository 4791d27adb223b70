# The paper's Fig. 18 over a fine grid: mesh harmonics of the pinion's off-line-of-action
# displacement y_p against the input torque, Examples II-A and II-B at 4875 rpm, 140 degF,
# Benedict-Kelley friction. Torques: 500 to 900 lb in in steps of 25 lb in, converted to N m
# with the exact factor 0.1129848290276167 N m per lb in (4.4482216152605 N x 0.0254 m).
name: fig18_y_p_vs_torque
axes:
  base: [example_ii_a, example_ii_b]
  operating_point.pinion_torque_n_m: {range: [56.49241451380835, 101.68634612485503], num: 17}
run:
  duration_s: 0.06      # 136 mesh cycles from the periodic steady state
  discard_s: 0.0
outputs:
  npz: false
  features: true
  harmonics: 5
