# Tiny nonlinear campaign for tests: one cell, one manoeuvre, two faults.
version: 2
name: nl-tiny
model: ../../models/elevator_nonlinear.py
duration_s: 8.0
operating_points:
  - {name: approach, altitude_m: 300, speed_mps: 70}
parameters:
  ka_scale: {min: 0.75, max: 1.25}
maneuvers:
  - {kind: doublet, amplitude_rad_s: {min: 0.01, max: 0.03}, onset_s: 1.0, width_s: 1.5}
faults:
  - {fault: fs2, kind: bias, amplitude: 2.85, onset_s: 4.0}
  - {fault: fa, kind: runaway, onset_s: 4.0}
detection_window: {delay_s: 0.5, length_s: 3.0}
noise: {scale: 1.0, seed: 1, realizations: 2, coverage: {p: 0.2, beta: 0.05, candidates: 1}}   # 14 fresh realizations per confirmed point: small, for tests
optimizer: {method: direct-l, budget: 16, restarts: 1, polish: false}
