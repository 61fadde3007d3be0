# The paper's perturbations at 2.5 m/s.
description: "As paper, at 2.5 m/s on a 160 m row"
field: {shape: straight, row_length: 160.0, plant_spacing: 0.3, plant_spacing_jitter: 0.5, gap_prob: 0.2, lateral_jitter: 0.03, terrain_roughness: 0.03, terrain_wavelength: 2.0}
v_d: 2.5
duration: 60.0
miscalibration: 0.2
lag: [0.1, 0.5]
noise: {px: 2.0, rad: 0.01}
start: {y: 0.15, theta: 0.05, jitter_y: 0.05, jitter_theta: 0.03}
appearance: {randomize: true}
