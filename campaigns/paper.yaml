# The paper's threshold campaign (Sec. V-C, VI) on the nonlinear model: the elevator
# servo-actuator of eq. (1) in the RCAM longitudinal loop, 7 residuals of eq. (14),
# alpha = beta = gamma = 0.2, S-bar of eq. (13). Units: rod mm, surface deg, current mA,
# pressure as a fraction of 206.8 bar, pitch rate rad/s, time s.
# A number is fixed, {min, max} is searched, a list makes one family per value; every
# name is one that models/elevator_nonlinear.py declares (wcopt model models/elevator_nonlinear.py).
version: 2
name: paper
description: >
  J^f and J^d by global search (nlopt DIRECT-L) over ka +-25 %, hydraulic pressure -10 %,
  pitch-rate doublets and pull-ups, at approach and at RCAM's fastest point, with the
  Sec. VI faults: 5 mm biases on the rod sensors, 2.85 deg on the surface sensor, and a
  ~20 deg/s runaway (servo current held at 1.8-2.2 mA).
model: ../models/elevator_nonlinear.py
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
operating_points:
  - {name: approach, altitude_m: 300, speed_mps: 70}
  - {name: cruise, altitude_m: 3000, speed_mps: 90}
parameters:
  ka_scale: {min: 0.75, max: 1.25}
  dP_scale: {min: 0.9, max: 1.0}
maneuvers:
  - {kind: doublet, amplitude_rad_s: {min: 0.01, max: 0.03}, width_s: {min: 1.0, max: 2.0}, onset_s: 1.0}
  - {kind: pullup, n_z: {min: 1.1, max: 1.5}, duration_s: 3.0, ramp_s: 1.0, onset_s: 1.0}
faults:
  - {fault: fs1, kind: bias, amplitude: 5.0, signs: [1, -1], onset_s: 5.0}       # mm
  - {fault: fs2, kind: bias, amplitude: 2.85, signs: [1, -1], onset_s: 5.0}      # deg
  - {fault: fs3, kind: bias, amplitude: 5.0, signs: [1, -1], onset_s: 5.0}       # mm
  - {fault: fa, kind: runaway, i_runaway_mA: {min: 1.8, max: 2.2}, onset_s: 5.0} # ~20 deg/s
# random inputs: each searched point under 2 noise realizations (seeds 1, 2, common to all points); the
# points that define each bound are confirmed under 688 fresh ones, so that with confidence 1 - beta a
# fresh realization there exceeds J^f (falls below J^d) with probability at most p
noise: {scale: 1.0, seed: 1, realizations: 2, coverage: {p: 0.01, beta: 1.0e-3, candidates: 2}}
detection_window: {delay_s: 1.0, length_s: 10.0}
threshold_policy: {kind: midpoint}
# each subproblem: DIRECT-L, then seeded CRS2 restarts (the third on with twice the budget, then four
# times) until the best two agree within 2 %, at most 4 runs
optimizer: {method: direct-l, budget: 60, restarts: 2, max_restarts: 4, tolerance: 0.02, polish: true}
# after the bounds, at the thresholds: the worst-case time from each fault's onset to the first crossing of every
# residual that must detect it, and until eq. (19) isolates it (searched as the bounds are; not part of the store's
# identity, so adding it reruns nothing)
detection_time: {budget: 40, restarts: 2, max_restarts: 3}
# `wcopt tune campaigns/paper.yaml`: the front of the smallest normalized margin (J^d - J^f)/J^d against the
# worst-case detection time. alpha stays fixed: scaling alpha and beta together scales theta, J^f, J^d and J_th
# alike, so neither objective moves; beta/alpha, gamma and the delay are what trade margin against time.
tuning:
  beta: {min: 0.02, max: 2.0}      # 1/s
  gamma: {min: 0.02, max: 2.0}     # 1/s
  delay_s: {min: 0.5, max: 1.5}    # s
  objectives: [normalized_margin, detection_time]
  points: 20
