# The paper's setting (Sec. IV-VI) on the linear actuator of eq. (7), loop closed on y1.
# Units: rod mm, surface deg, servo current mA, time s. Same schema as campaigns/paper.yaml:
# a number is fixed, {min, max} is searched, a list makes one family per value.
version: 2
name: paper-linear
description: >
  ka +-25 %, step and doublet commands, the Sec. VI faults (5 mm rod-sensor biases,
  2.85 deg surface-sensor bias, a ~20 deg/s runaway as an fa ramp of 31 mA/s),
  alpha = beta = gamma = 0.2, S-bar of eq. (13).
model: ../models/paper_linear.py
duration_s: 20.0
evaluation: {alpha: 0.2, beta: 0.2, gamma: 0.2}
designed_matrix:            # eq. (13); columns fs1, fs2, fs3, fa
  - [1, 1, 0, 1]
  - [1, 0, 1, 1]
  - [1, 1, 0, 0]
  - [1, 0, 1, 0]
  - [1, 1, 1, 0]
  - [0, 1, 1, 0]
  - [0, 0, -1, 1]
parameters:
  ka: {min: 5.625, max: 9.375}               # actuator gain [mm/s/mA], nominal 7.5 +-25 %
maneuvers:
  - {kind: step, amplitude: {min: -5.0, max: 5.0}, onset_s: 1.0}                               # rod command [mm]
  - {kind: doublet, amplitude: {min: -3.0, max: 3.0}, width_s: {min: 1.0, max: 2.0}, onset_s: 1.0}
faults:
  - {fault: fs1, kind: bias, amplitude: 5.0, signs: [1, -1], onset_s: 5.0}    # mm
  - {fault: fs2, kind: bias, amplitude: 2.85, signs: [1, -1], onset_s: 5.0}   # deg
  - {fault: fs3, kind: bias, amplitude: 5.0, signs: [1, -1], onset_s: 5.0}    # mm
  - {fault: fa, kind: ramp, amplitude: 31.0, signs: [1, -1], onset_s: 5.0}    # mA/s (about 20 deg/s runaway)
detection_window: {delay_s: 1.0, length_s: 10.0}
# random inputs: each searched point under 2 noise realizations (seeds 1, 2, common to all points); the
# points that define each bound are confirmed under 688 fresh ones, so that with confidence 1 - beta a
# fresh realization there exceeds J^f (falls below J^d) with probability at most p
noise: {scale: 1.0, seed: 1, realizations: 2, coverage: {p: 0.01, beta: 1.0e-3, candidates: 2}}
threshold_policy: {kind: midpoint}
# each subproblem: DIRECT-L, then seeded CRS2 restarts (the third on with twice the budget, then four
# times) until the best two agree within 2 %, at most 4 runs
optimizer: {method: direct-l, budget: 60, restarts: 2, max_restarts: 4, tolerance: 0.02, polish: true}
