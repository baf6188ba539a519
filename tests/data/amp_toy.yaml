# The toy of tests/data/amp_toy.py: theta = |r| = kappa |phi(a)|, worst case kappa = 0.5.
version: 2
name: amp-toy
model: amp_toy.py
duration_s: 4.0
evaluation: {alpha: 1.0, beta: 0.0, gamma: 1.0}
parameters:
  kappa: {min: 0.5, max: 1.5}
  shape: 0
faults:
  - {fault: fy, kind: bias, amplitude: 1.0, signs: [1, -1], onset_s: 1.0}
detection_window: {delay_s: 0.5, length_s: 2.0}
noise: {scale: 0.0, seed: 1}
optimizer: {method: direct-l, budget: 20, restarts: 1, polish: true}
