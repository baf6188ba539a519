# Tiny nonlinear campaign for tests: one cell, one manoeuvre, two faults.
version: 1
kind: nonlinear
name: nl-tiny
model: ../../models/elevator_nonlinear.py
duration_s: 8.0
operating_points:
  - {name: approach, altitude_m: 300, speed_mps: 70}
ka_scale: {min: 0.75, max: 1.25}
maneuvers:
  - {kind: doublet, amplitude_rad_s: {min: 0.01, max: 0.03}, onset_s: 1.0, width_s: 1.5}
faults:
  - {kind: bias, sensor: 1, amplitude: 2.85, onset_s: 4.0}
  - {kind: runaway, onset_s: 4.0}
detection_window: {delay_s: 0.5, length_s: 3.0}
noise: {scale: 1.0, seed: 1}
optimizer: {method: direct-l, budget: 16, restarts: 1, polish: false}
