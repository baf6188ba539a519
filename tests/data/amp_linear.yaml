# The paper's linear model with no command and no noise: J^d of a constant bias is |a| times the unit
# fault's window minimum of theta, late in the horizon (theta settled): today's `wcopt detectability`.
version: 2
name: amp-linear
model: ../../models/paper_linear.py
duration_s: 40.0
evaluation: {alpha: 0.2, beta: 0.2, gamma: 0.2}
faults:
  - {fault: fs1, kind: bias, amplitude: 1.0, signs: [1, -1], onset_s: 1.0}
  - {fault: fs2, kind: bias, amplitude: 1.0, signs: [1, -1], onset_s: 1.0}
  - {fault: fs3, kind: bias, amplitude: 1.0, signs: [1, -1], onset_s: 1.0}
  - {fault: fa, kind: bias, amplitude: 1.0, signs: [1, -1], onset_s: 1.0}
detection_window: {delay_s: 38.0, length_s: 1.0}
noise: {scale: 0.0, seed: 1}
optimizer: {method: direct-l, budget: 10, restarts: 1, polish: false}
