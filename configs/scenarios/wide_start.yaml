# Reaching from farther out: the paper's perturbations (straight sparse row, rough
# terrain, 1.5 m/s, 20% miscalibration, noise, lag in [0.1, 0.5] s), the robot starting
# 0.5-2 m off the followed (middle) row on either side, heading within +-0.3 rad of the
# row (toward or away from it), redrawn until the row is in the camera's view.
description: "As paper, starting 0.5-2 m off the row on either side, heading within 0.3 rad of it, the row in view"
field:
  followed: middle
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
start: {x: 0.0, y: 1.25, theta: 0.0, jitter_y: 0.75, jitter_theta: 0.3, both_sides: true, in_view: true}
appearance: {randomize: true}
