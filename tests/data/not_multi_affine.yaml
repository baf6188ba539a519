# A campaign that searches the time constant of not_multi_affine_model.py: the L1 proof cannot apply.
version: 2
name: not_multi_affine
model: not_multi_affine_model.py
duration_s: 5.0
evaluation: {alpha: 0.5, beta: 0.5, gamma: 0.5}
parameters:
  tau: {min: 0.2, max: 0.3}          # s
maneuvers:
  - {kind: step, amplitude: {min: -1.0, max: 1.0}, onset_s: 1.0}
faults:
  - {fault: f1, kind: bias, amplitude: 1.0, onset_s: 2.0}
detection_window: {delay_s: 0.5, length_s: 2.0}
noise: {scale: 0.0, seed: 3}
optimizer: {method: direct-l, budget: 12, restarts: 1, polish: false}
