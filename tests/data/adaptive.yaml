# The toy of tests/data/nl_adaptive.py: no constant threshold for r; adapted on s_mm it has one.
version: 2
name: adaptive-toy
model: nl_adaptive.py
duration_s: 10.0
evaluation: {alpha: 0.2, beta: 0.2, gamma: 0.2}
parameters:
  kappa: {min: -0.5, max: 0.5}
maneuvers:
  - {kind: step, amplitude: {min: -5.0, max: 5.0}, onset_s: 1.0}
faults:
  - {fault: fy, kind: bias, amplitude: 0.3, signs: [1, -1], onset_s: 5.0}
detection_window: {delay_s: 1.0, length_s: 3.0}
noise: {scale: 0.0, seed: 1}
optimizer: {method: direct-l, budget: 40, restarts: 2, max_restarts: 3, polish: true}
adaptive: {signals: [s_mm, u_mm]}
