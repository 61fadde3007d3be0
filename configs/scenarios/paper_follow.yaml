# The paper's perturbations (sparse row, rough terrain, 20% miscalibration, noise, lag)
# with the robot starting near the row instead of outside the field: the row-following
# phase alone, for the speed sweep (crowrow sweep --scenario paper_follow).
extends: paper
description: "paper perturbations, start near the row (row primitive from the start)"
field:
  followed: middle
  row_length: 200.0
start: {y: 0.15, theta: 0.05, jitter_y: 0.05}
