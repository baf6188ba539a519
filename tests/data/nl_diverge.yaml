# Tiny campaign on tests/data/nl_diverge.py: the state escapes to infinity for p > 1 (half of the box).
# Noise off and a 5 x 5 grid per family, so the stored points are known: p, q on linspace over their boxes.
version: 2
name: nl-diverge
model: nl_diverge.py
duration_s: 2.0
parameters:
  p: {min: 0.0, max: 2.0}
  q: {min: 0.5, max: 1.5}
maneuvers:
  - {kind: step, amplitude_mm: 0.5}
faults:
  - {fault: fy, kind: bias, amplitude: 3.0, onset_s: 1.0}
detection_window: {delay_s: 0.1, length_s: 0.5}
noise: {scale: 0.0, realizations: 1}
optimizer: {method: grid, budget: 25, restarts: 1, max_restarts: 1, polish: false}
