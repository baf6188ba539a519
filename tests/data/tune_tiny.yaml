# Small linear campaign for the tuning tests: tiny.yaml with detection times and a tuning section.
version: 2
name: tune_tiny
model: ../../models/paper_linear.py
duration_s: 12.0
evaluation: {alpha: 0.2, beta: 0.2, gamma: 0.2}
parameters:
  ka: {min: 5.625, max: 9.375}             # mm/s/mA, nominal 7.5 +-25 %
maneuvers:
  - {kind: step, amplitude: {min: -5.0, max: 5.0}, onset_s: 1.0}
faults:
  - {fault: fs2, kind: bias, amplitude: {min: 2.0, max: 4.0}, signs: [1, -1], onset_s: 5.0}
  - {fault: fa, kind: ramp, amplitude: 31.0, onset_s: 5.0}
detection_window: {delay_s: 1.0, length_s: 5.0}
noise: {scale: 0.0, seed: 1}
optimizer: {method: direct-l, budget: 45, restarts: 1, polish: true}
detection_time: {budget: 30, restarts: 2, max_restarts: 3}
tuning: {beta: {min: 0.05, max: 1.0}, gamma: {min: 0.05, max: 2.0}, delay_s: {min: 0.3, max: 1.5},
         points: 4, population: 12, generations: 6, pool: 6}
