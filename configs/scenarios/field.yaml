# A whole field (docs/field.md): 6 straight rows of 30 m on the paper's 0.75 m spacing, a
# 6 m headland at each end, covered row after row in serpentine order; the robot starts
# in the headland 1 m before the first (rightmost) row, which it drives first.
description: "Whole field: 6 rows of 30 m, 6 m headlands, serpentine coverage, 20% miscalibration, 1.5 m/s"
field:
  n_rows: 6
  followed: right
  shape: straight
  row_length: 30.0
  gap_prob: 0.05
  weed_density: 0.2
  terrain_roughness: 0.01
  terrain_wavelength: 2.0
  margin: 8.0
layout: {headland: 6.0}
coverage: {rows: null, pattern: next_row, damage_per_entry: 5, entry_length: 3.0, turn_omega: 1.5, boundary_margin: 2.0}
v_d: 1.5
duration: 240.0
miscalibration: 0.2
lag: [0.05, 0.2]
noise: {px: 1.0, rad: 0.005}
start: {x: -1.0, y: 0.0, theta: 0.0, jitter_y: 0.05, jitter_theta: 0.03}
appearance: {randomize: true}
