# The paper's perturbations at 2.5 m/s.
extends: paper
description: "As paper, at 2.5 m/s on a 160 m row"
field:
  row_length: 160.0
  # fast has always followed the middle row with the default size variation (0.3), not
  # paper's left edge row and 0.5; kept so that its fields and results stay the same
  followed: middle
  size_variation: 0.3
v_d: 2.5
start: {y: 0.15, theta: 0.05, jitter_y: 0.05}
