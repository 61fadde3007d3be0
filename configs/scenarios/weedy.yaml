# Weeds between the rows (2 per square metre) that perception must not take for the row.
description: "Weeds between the rows (2 per m^2), straight row, 1.5 m/s"
field: {shape: straight, weed_density: 2.0}
v_d: 1.5
duration: 60.0
noise: {px: 1.0, rad: 0.005}
start: {y: 0.15, theta: 0.05, jitter_y: 0.05, jitter_theta: 0.03}
appearance: {randomize: true}
