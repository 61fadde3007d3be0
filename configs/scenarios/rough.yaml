# Uneven ground: 5 cm relief at a 1.5 m wavelength.
description: "Rough terrain (5 cm relief, 1.5 m wavelength), straight row, 1.5 m/s"
field: {shape: straight, terrain_roughness: 0.05, terrain_wavelength: 1.5}
v_d: 1.5
duration: 60.0
lag: [0.1, 0.3]
start: {y: 0.15, theta: 0.05, jitter_y: 0.05, jitter_theta: 0.03}
appearance: {randomize: true}
