# Reaching from farther out: the paper's perturbations (straight sparse row, rough
# terrain, 1.5 m/s, 20% miscalibration, noise, lag in [0.1, 0.5] s), the robot starting
# 0.5-2 m off the followed (middle) row on either side, heading within +-0.3 rad of the
# row (toward or away from it), redrawn until the row is in the camera's view.
extends: paper
description: "As paper, starting 0.5-2 m off the row on either side, heading within 0.3 rad of it, the row in view"
field: {followed: middle}
start: {y: 1.25, theta: 0.0, jitter_y: 0.75, jitter_theta: 0.3, both_sides: true, in_view: true}
