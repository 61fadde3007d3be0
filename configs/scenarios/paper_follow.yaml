# The paper's perturbations (sparse row, rough terrain, 20% miscalibration, noise, lag)
# with the robot starting near the row instead of outside the field: the row-following
# phase alone, for the speed sweep (crowrow sweep --scenario paper_follow).
description: "paper perturbations, start near the row (row primitive from the start)"
field:
  shape: straight
  row_length: 200.0
  plant_spacing: 0.3
  plant_spacing_jitter: 0.5
  gap_prob: 0.2
  lateral_jitter: 0.03
  size_variation: 0.5
  terrain_roughness: 0.03
  terrain_wavelength: 2.0
v_d: 1.5
duration: 60.0
miscalibration: 0.2
lag: [0.1, 0.5]
noise: {px: 2.0, rad: 0.01}
start: {y: 0.15, theta: 0.05, jitter_y: 0.05, jitter_theta: 0.03}
appearance: {randomize: true}
