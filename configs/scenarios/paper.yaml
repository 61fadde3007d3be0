# Section VI of the paper: a straight row with sparse, irregular plants on rough ground,
# v_d = 1.5 m/s for 60 s, the robot starting outside the crop field (beside its left edge
# row, which it follows; P first on a side column),
# a 20% miscalibrated nominal camera for the controllers, feature noise and actuator lag.
description: "Sec. VI: straight sparse row, rough terrain, 1.5 m/s, 20% miscalibration, noise, lag in [0.1, 0.5] s"
field:
  followed: left
  shape: straight
  row_length: 100.0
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
start: {x: 0.0, y: 0.6, theta: 0.25, jitter_y: 0.03, jitter_theta: 0.03}
appearance: {randomize: true}
