# Sparse, irregular plants: 40% missing, irregular spacing.
description: "Sparse irregular plants (40% gaps), flat ground, 1.5 m/s"
field: {shape: straight, plant_spacing: 0.4, plant_spacing_jitter: 0.6, gap_prob: 0.4, lateral_jitter: 0.04, size_variation: 0.6}
v_d: 1.5
duration: 60.0
noise: {px: 1.0, rad: 0.005}
start: {y: 0.15, theta: 0.05, jitter_y: 0.05, jitter_theta: 0.03}
appearance: {randomize: true}
