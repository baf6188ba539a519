# The wide envelope (issue 22, the worked example): campaigns/paper.yaml's faults and operating
# points flown as a clearance campaign would, with moderate Dryden turbulence at both points,
# doublets, pull-ups to 1.95 g and push-overs to 0.3 g. No constant threshold exists for r1, r2
# and r7: their J^f witness is a hard pull-up at approach (~1.9 g) after which the speed decays
# to 45 m/s and the aircraft departs near the end of the horizon, far above what a fault gives.
# Narrowed from the first try (pull-ups to 2 g held 3 s, push-overs to 0 g, 20 s), where hard
# pull-ups at approach with a +5 mm bias on y1 diverged (aircraft lost after 14 s), and approach
# push-overs below ~0.1 g masked the fs1 (-) bias and the runaway for > 1 s (J^d 0.006 mm).
# At the paper's budget (60, 2-4 restarts) the search still reaches a diverging scenario
# (approach pull-up, fs1 +, n_z 1.9-1.94, ka 0.75-0.87); this reduced budget runs to the end.
# Units: rod mm, surface deg, current mA, pressure as a fraction of 206.8 bar, pitch rate rad/s, time s.
version: 2
name: wide
description: >
  The paper's faults and operating points with moderate turbulence, doublets, pull-ups to 1.95 g and
  push-overs to 0.3 g: J^f and J^d by global search at a reduced budget (DIRECT-L 40 points, one
  seeded restart), 2 noise and gust realizations per point.
model: ../models/elevator_nonlinear.py
duration_s: 16.0           # the paper: 20 s; later, hard pull-ups at approach lose the aircraft (see above)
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
  - {name: approach, altitude_m: 300, speed_mps: 70, turbulence: moderate}
  - {name: cruise, altitude_m: 3000, speed_mps: 90, turbulence: moderate}
parameters:
  ka_scale: {min: 0.75, max: 1.25}
  dP_scale: {min: 0.9, max: 1.0}
maneuvers:
  - {kind: doublet, amplitude_rad_s: {min: 0.01, max: 0.03}, width_s: {min: 1.0, max: 2.0}, onset_s: 1.0}
  - {kind: pullup, n_z: {min: 1.1, max: 1.95}, duration_s: 2.5, ramp_s: 1.0, onset_s: 1.0}
  - {kind: pushover, n_z: {min: 0.3, max: 0.9}, duration_s: 2.5, ramp_s: 1.0, onset_s: 1.0}
faults:
  - {fault: fs1, kind: bias, amplitude: 5.0, signs: [1, -1], onset_s: 5.0}       # mm
  - {fault: fs2, kind: bias, amplitude: 2.85, signs: [1, -1], onset_s: 5.0}      # deg
  - {fault: fs3, kind: bias, amplitude: 5.0, signs: [1, -1], onset_s: 5.0}       # mm
  - {fault: fa, kind: runaway, i_runaway_mA: {min: 1.8, max: 2.2}, onset_s: 5.0} # ~20 deg/s
noise: {scale: 1.0, seed: 1, realizations: 2, coverage: {p: 0.01, beta: 1.0e-3, candidates: 2}}
detection_window: {delay_s: 1.0, length_s: 10.0}
threshold_policy: {kind: midpoint}
optimizer: {method: direct-l, budget: 40, restarts: 1, max_restarts: 2, tolerance: 0.02, polish: true}
# where no constant threshold exists (README, "When no constant threshold exists"): one constant
# threshold per altitude (the flight software schedules on it), and adaptive ones J_0 + c theta_rho(t)
# on the signals the model declares as measured
schedule: {over: [altitude_m]}
adaptive: {signals: [q_rad_s, u_mm, n_z_g, u_rate_mm_s]}
