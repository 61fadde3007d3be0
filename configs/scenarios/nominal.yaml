# The ideal case: a regular straight row on flat ground, the true camera, no noise, no lag.
description: "Straight regular row, flat ground, true camera, no noise or lag, 1.5 m/s"
field: {shape: straight, row_length: 100.0, gap_prob: 0.02}
v_d: 1.5
duration: 60.0
start: {y: 0.15, theta: 0.05, jitter_y: 0.05, jitter_theta: 0.03}
