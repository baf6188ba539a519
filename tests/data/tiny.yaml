# Small campaign for tests: closed-form checkable (no noise, one command family).
version: 1
name: tiny
model: ../../models/paper_linear.py
horizon: {duration_s: 12.0, sample_time_s: 0.01}
evaluation: {alpha: 0.2, beta: 0.2, gamma: 0.2}
uncertainty:
  ka: {min: 0.75, max: 1.25, points: 3}
commands:
  - kind: step
    amplitude: {min: -5.0, max: 5.0, points: 3}
    onset_s: 1.0
faults:
  - {name: fs2, kind: bias, amplitude: {min: 2.0, max: 4.0, points: 3}, signs: [1, -1], onset_s: 5.0}
  - {name: fa, kind: ramp, amplitude: 31.0, onset_s: 5.0}
detection_window: {delay_s: 1.0, length_s: 5.0}
noise: {scale: 0.0, seed: 1}
search: {refine: true, max_evaluations: 40, starts: 1}
