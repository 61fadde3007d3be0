# A sinusoidal row (amplitude 1 m, wavelength 30 m: curvature up to 0.044 1/m).
description: "Sinusoidal row (A = 1 m, 30 m), mild noise and lag, 1.5 m/s"
field: {shape: sinusoid, sine_amplitude: 1.0, sine_wavelength: 30.0, row_length: 100.0}
v_d: 1.5
duration: 60.0
lag: [0.1, 0.2]
noise: {px: 1.0, rad: 0.005}
start: {y: 0.1, theta: 0.0, jitter_y: 0.05, jitter_theta: 0.03}
appearance: {randomize: true}
