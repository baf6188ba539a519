schema_version: 2
kind: wcopt-thresholds
wcopt_version: 0.1.0
provenance:
  store_hash: 9df51309c5f86348ded6b34ca1465783ba7d13f6474d2ea24cb7984192b4a136
  campaign: {name: paper, file: campaigns/paper.yaml, sha256: 6d3fa060ae868d5aaa2bc28578e0edd2895aeee09be62985f173146e6d651733,
    quick: false}
  model:
    file: /work/main/models/elevator_nonlinear.py
    function: build
    sha256: 352954de42e37c9020baefcf126768742f2a88d98ca704d16dbc6284bd597de4
    reference_thresholds: [0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 5.0]
    kernel: lanes L64+8 vecmath-1 znver5 96ebf6bdf1bdb47e
  wcopt_version: 0.1.0
  python: 3.11.7
  dependencies: {numpy: 2.4.6, scipy: 1.17.1, casadi: 3.8.2, nlopt: 2.11.0, numba: 0.68.1, pydantic: 2.14.4,
    yaml: 6.0.5}
  evaluation: {alpha: 0.2, beta: 0.2, gamma: 0.2}
  horizon: {duration_s: 20.0, sample_time_s: 0.01}
  detection_window: {delay_s: 1.0, length_s: 10.0}
  search:
    method: direct-l
    budget_per_subproblem: 60
    restarts: 2
    max_restarts: 4
    tolerance: 0.02
    polish: true
    noise_seeds: [1, 2]
    subproblems: 216
    families: 32
    simulations: 47474
    simulated_this_run: 47474
    reused_from_store: 3390
    confirmed_points: 27
    confirmation_realizations: 688
    workers: 2
    backend: joblib
    kernel:
      calls: 2043
      scenarios: 47474
      per_call: 23.237395986294665
      full_block_share: 0.40982432489362597
      full_blocks: 304
      small_scenarios: 11090
      small_blocks: 2269
      padding_lanes: 7062
      partial_blocks: 350
      partial_scenarios: 16928
      lanes: 64
      small_lanes: 8
      phases:
        search: {calls: 2024, scenarios: 28898, per_call: 14.277667984189723, full_block_share: 0.031005605924285418,
          full_blocks: 14, small_scenarios: 11074, small_blocks: 2267, padding_lanes: 7062, partial_blocks: 350,
          partial_scenarios: 16928, lanes: 64, small_lanes: 8}
        confirmation: {calls: 19, scenarios: 18576, per_call: 977.6842105263158, full_block_share: 0.9991386735572783,
          full_blocks: 290, small_scenarios: 16, small_blocks: 2, padding_lanes: 0, partial_blocks: 0,
          partial_scenarios: 0, lanes: 64, small_lanes: 8}
    proof: 'none: no proof method for this model'
  wall_time_s: 53.657
  model_kind: NonlinearModel
faults: [fs1, fs2, fs3, fa]
designed_matrix:
- [1, 1, 0, 1]
- [1, 0, 1, 1]
- [1, 1, 0, 0]
- [1, 0, 1, 0]
- [1, 1, 1, 0]
- [0, 1, 1, 0]
- [0, 0, -1, 1]
residuals:
  r1:
    unit: mm
    j_false: 0.13847196482303578
    j_detect: 0.7569026088480276
    threshold: 0.4476872868355317
    margin: 0.6184306440249918
    feasible: true
    note: midpoint of (J^f, J^d]
    witness_false:
      family: approach/m0:doublet/fault-free
      value: 0.13847196482303578
      time_s: 2.13
      description: 'approach, doublet, fault-free: ka_scale 0.75, dP_scale 0.9, doublet.amplitude_rad_s
        0.03 rad/s, doublet.width_s 1 s; noise seed 3013160140445685277'
      scenario:
        parameters: {alpha: 0.2, beta: 0.2, dP_Pa: 18612000.0, gamma: 0.2, i_h_rad: -0.2612125922971091,
          ka_scale: 0.75, maneuver_code: 2.0, mass_kg: 120000.0, mv_amplitude_rad_s: 0.03, mv_onset_s: 1.0,
          mv_width_s: 1.0, noise_scale: 1.0, rho_kgm3: 1.1901056828586871, theta0_rad: 0.10874845482556504,
          throttle_rad: 0.07765486184024477, u0_mps: 69.58648983820929, w0_mps: 7.5973963959236706, x_cg: 0.23}
        seed: 3013160140445685277
        duration_s: 20.0
        window_s: [.nan, .nan]
    witness_detect:
      family: approach/m1:pullup/f1:fs2:bias:-
      value: 0.7569026088480276
      time_s: 6.0
      description: 'approach, pullup, fs2 bias (-): ka_scale 1.25, dP_scale 1, pullup.n_z 1.5 g; noise
        seed 3175877872834149627'
      scenario:
        parameters: {alpha: 0.2, beta: 0.2, dP_Pa: 20680000.0, fault_amplitude: -2.85, fault_code: 1.0,
          fault_onset_s: 5.0, fault_sensor: 1.0, gamma: 0.2, i_h_rad: -0.2612125922971091, ka_scale: 1.25,
          maneuver_code: 5.0, mass_kg: 120000.0, mv_duration_s: 3.0, mv_n_z: 1.5, mv_onset_s: 1.0, mv_ramp_s: 1.0,
          noise_scale: 1.0, rho_kgm3: 1.1901056828586871, theta0_rad: 0.10874845482556504, throttle_rad: 0.07765486184024477,
          u0_mps: 69.58648983820929, w0_mps: 7.5973963959236706, x_cg: 0.23}
        seed: 3175877872834149627
        duration_s: 20.0
        window_s: [6.0, 16.0]
    evidence:
      j_false:
        convergence: {subproblems: 12, evaluations: 1800, defining: 'approach/m0:doublet/f2:fs3:bias:+/r1:false',
          restarts: 2, spread: 0.0, tolerance: 0.02, converged: true, reason: ''}
        noise: {realizations: 2, p: 0.01, beta: 0.001, confirmations: 688, points: 27, search_value: 0.13173812509167732,
          statement: 'at each of the 27 confirmed points, with confidence 1 - 0.001, a fresh noise realization
            exceeds J^f with probability at most 0.01 (688 fresh realizations, none above)'}
        proven: null
        proof: 'not proven: no proof method for this model'
        validation: null
      j_detect:
        convergence: {subproblems: 20, evaluations: 3232, defining: 'approach/m1:pullup/f1:fs2:bias:-/r1:detect',
          restarts: 2, spread: 0.004589820597845379, tolerance: 0.02, converged: true, reason: ''}
        noise: {realizations: 2, p: 0.01, beta: 0.001, confirmations: 688, points: 27, search_value: 0.7626698132605871,
          statement: 'at each of the 27 confirmed points, with confidence 1 - 0.001, a fresh noise realization
            stays below J^d in the window with probability at most 0.01 (688 fresh realizations, none
            below)'}
        proven: null
        proof: 'not proven: no proof method for this model'
        validation: null
  r2:
    unit: mm
    j_false: 0.13627744708793707
    j_detect: 1.6396266924455942
    threshold: 0.8879520697667657
    margin: 1.5033492453576571
    feasible: true
    note: midpoint of (J^f, J^d]
    witness_false:
      family: approach/m0:doublet/fault-free
      value: 0.13627744708793707
      time_s: 2.16
      description: 'approach, doublet, fault-free: ka_scale 0.75, dP_scale 0.9, doublet.amplitude_rad_s
        0.03 rad/s, doublet.width_s 1 s; noise seed 878181434869832294'
      scenario:
        parameters: {alpha: 0.2, beta: 0.2, dP_Pa: 18612000.0, gamma: 0.2, i_h_rad: -0.2612125922971091,
          ka_scale: 0.75, maneuver_code: 2.0, mass_kg: 120000.0, mv_amplitude_rad_s: 0.03, mv_onset_s: 1.0,
          mv_width_s: 1.0, noise_scale: 1.0, rho_kgm3: 1.1901056828586871, theta0_rad: 0.10874845482556504,
          throttle_rad: 0.07765486184024477, u0_mps: 69.58648983820929, w0_mps: 7.5973963959236706, x_cg: 0.23}
        seed: 878181434869832294
        duration_s: 20.0
        window_s: [.nan, .nan]
    witness_detect:
      family: approach/m1:pullup/f0:fs1:bias:+
      value: 1.6396266924455942
      time_s: 6.0
      description: 'approach, pullup, fs1 bias (+): ka_scale 1.25, dP_scale 0.9, pullup.n_z 1.5 g; noise
        seed 1596821348159702823'
      scenario:
        parameters: {alpha: 0.2, beta: 0.2, dP_Pa: 18612000.0, fault_amplitude: 5.0, fault_code: 1.0,
          fault_onset_s: 5.0, fault_sensor: 0.0, gamma: 0.2, i_h_rad: -0.2612125922971091, ka_scale: 1.25,
          maneuver_code: 5.0, mass_kg: 120000.0, mv_duration_s: 3.0, mv_n_z: 1.5, mv_onset_s: 1.0, mv_ramp_s: 1.0,
          noise_scale: 1.0, rho_kgm3: 1.1901056828586871, theta0_rad: 0.10874845482556504, throttle_rad: 0.07765486184024477,
          u0_mps: 69.58648983820929, w0_mps: 7.5973963959236706, x_cg: 0.23}
        seed: 1596821348159702823
        duration_s: 20.0
        window_s: [6.0, 16.0]
    evidence:
      j_false:
        convergence: {subproblems: 12, evaluations: 2139, defining: 'approach/m0:doublet/f1:fs2:bias:+/r2:false',
          restarts: 2, spread: 0.0, tolerance: 0.02, converged: true, reason: ''}
        noise: {realizations: 2, p: 0.01, beta: 0.001, confirmations: 688, points: 27, search_value: 0.1291585071866579,
          statement: 'at each of the 27 confirmed points, with confidence 1 - 0.001, a fresh noise realization
            exceeds J^f with probability at most 0.01 (688 fresh realizations, none above)'}
        proven: null
        proof: 'not proven: no proof method for this model'
        validation: null
      j_detect:
        convergence: {subproblems: 20, evaluations: 3349, defining: 'approach/m1:pullup/f0:fs1:bias:+/r2:detect',
          restarts: 2, spread: 0.00458548113361388, tolerance: 0.02, converged: true, reason: ''}
        noise: {realizations: 2, p: 0.01, beta: 0.001, confirmations: 688, points: 27, search_value: 1.6448573026512345,
          statement: 'at each of the 27 confirmed points, with confidence 1 - 0.001, a fresh noise realization
            stays below J^d in the window with probability at most 0.01 (688 fresh realizations, none
            below)'}
        proven: null
        proof: 'not proven: no proof method for this model'
        validation: null
  r3:
    unit: deg
    j_false: 0.011006136600316341
    j_detect: 0.9833209515851942
    threshold: 0.49716354409275526
    margin: 0.9723148149848778
    feasible: true
    note: midpoint of (J^f, J^d]
    witness_false:
      family: approach/m1:pullup/fault-free
      value: 0.011006136600316341
      time_s: 19.36
      description: 'approach, pullup, fault-free: ka_scale 1.065, dP_scale 0.9632, pullup.n_z 1.433 g;
        noise seed 1110319505835403101'
      scenario:
        parameters: {alpha: 0.2, beta: 0.2, dP_Pa: 19918926.903975543, gamma: 0.2, i_h_rad: -0.2612125922971091,
          ka_scale: 1.0653594714293566, maneuver_code: 5.0, mass_kg: 120000.0, mv_duration_s: 3.0, mv_n_z: 1.4325979045611967,
          mv_onset_s: 1.0, mv_ramp_s: 1.0, noise_scale: 1.0, rho_kgm3: 1.1901056828586871, theta0_rad: 0.10874845482556504,
          throttle_rad: 0.07765486184024477, u0_mps: 69.58648983820929, w0_mps: 7.5973963959236706, x_cg: 0.23}
        seed: 1110319505835403101
        duration_s: 20.0
        window_s: [.nan, .nan]
    witness_detect:
      family: approach/m0:doublet/f1:fs2:bias:+
      value: 0.9833209515851942
      time_s: 6.0
      description: 'approach, doublet, fs2 bias (+): ka_scale 1, dP_scale 0.9265, doublet.amplitude_rad_s
        0.02 rad/s, doublet.width_s 1.5 s; noise seed 1133208302618104904'
      scenario:
        parameters: {alpha: 0.2, beta: 0.2, dP_Pa: 19160913.580246914, fault_amplitude: 2.85, fault_code: 1.0,
          fault_onset_s: 5.0, fault_sensor: 1.0, gamma: 0.2, i_h_rad: -0.2612125922971091, ka_scale: 1.0,
          maneuver_code: 2.0, mass_kg: 120000.0, mv_amplitude_rad_s: 0.019999999999999997, mv_onset_s: 1.0,
          mv_width_s: 1.5, noise_scale: 1.0, rho_kgm3: 1.1901056828586871, theta0_rad: 0.10874845482556504,
          throttle_rad: 0.07765486184024477, u0_mps: 69.58648983820929, w0_mps: 7.5973963959236706, x_cg: 0.23}
        seed: 1133208302618104904
        duration_s: 20.0
        window_s: [6.0, 16.0]
    evidence:
      j_false:
        convergence: {subproblems: 16, evaluations: 1908, defining: 'cruise/m0:doublet/f2:fs3:bias:+/r3:false',
          restarts: 2, spread: 0.002669527465138526, tolerance: 0.02, converged: true, reason: ''}
        noise: {realizations: 2, p: 0.01, beta: 0.001, confirmations: 688, points: 27, search_value: 0.008301945192461434,
          statement: 'at each of the 27 confirmed points, with confidence 1 - 0.001, a fresh noise realization
            exceeds J^f with probability at most 0.01 (688 fresh realizations, none above)'}
        proven: null
        proof: 'not proven: no proof method for this model'
        validation: null
      j_detect:
        convergence: {subproblems: 16, evaluations: 1900, defining: 'cruise/m1:pullup/f1:fs2:bias:+/r3:detect',
          restarts: 2, spread: 1.5644655460651502e-05, tolerance: 0.02, converged: true, reason: ''}
        noise: {realizations: 2, p: 0.01, beta: 0.001, confirmations: 688, points: 27, search_value: 0.987171386368193,
          statement: 'at each of the 27 confirmed points, with confidence 1 - 0.001, a fresh noise realization
            stays below J^d in the window with probability at most 0.01 (688 fresh realizations, none
            below)'}
        proven: null
        proof: 'not proven: no proof method for this model'
        validation: null
  r4:
    unit: mm
    j_false: 0.006633028105142371
    j_detect: 1.728944569479625
    threshold: 0.8677887987923837
    margin: 1.7223115413744827
    feasible: true
    note: midpoint of (J^f, J^d]
    witness_false:
      family: approach/m1:pullup/fault-free
      value: 0.006633028105142371
      time_s: 10.17
      description: 'approach, pullup, fault-free: ka_scale 1.065, dP_scale 0.9632, pullup.n_z 1.433 g;
        noise seed 724224480172473638'
      scenario:
        parameters: {alpha: 0.2, beta: 0.2, dP_Pa: 19918926.903975543, gamma: 0.2, i_h_rad: -0.2612125922971091,
          ka_scale: 1.0653594714293566, maneuver_code: 5.0, mass_kg: 120000.0, mv_duration_s: 3.0, mv_n_z: 1.4325979045611967,
          mv_onset_s: 1.0, mv_ramp_s: 1.0, noise_scale: 1.0, rho_kgm3: 1.1901056828586871, theta0_rad: 0.10874845482556504,
          throttle_rad: 0.07765486184024477, u0_mps: 69.58648983820929, w0_mps: 7.5973963959236706, x_cg: 0.23}
        seed: 724224480172473638
        duration_s: 20.0
        window_s: [.nan, .nan]
    witness_detect:
      family: approach/m0:doublet/f2:fs3:bias:+
      value: 1.728944569479625
      time_s: 6.0
      description: 'approach, doublet, fs3 bias (+): ka_scale 0.75, dP_scale 0.9, doublet.amplitude_rad_s
        0.03 rad/s, doublet.width_s 1 s; noise seed 3573067741212546256'
      scenario:
        parameters: {alpha: 0.2, beta: 0.2, dP_Pa: 18612000.0, fault_amplitude: 5.0, fault_code: 1.0,
          fault_onset_s: 5.0, fault_sensor: 2.0, gamma: 0.2, i_h_rad: -0.2612125922971091, ka_scale: 0.75,
          maneuver_code: 2.0, mass_kg: 120000.0, mv_amplitude_rad_s: 0.03, mv_onset_s: 1.0, mv_width_s: 1.0,
          noise_scale: 1.0, rho_kgm3: 1.1901056828586871, theta0_rad: 0.10874845482556504, throttle_rad: 0.07765486184024477,
          u0_mps: 69.58648983820929, w0_mps: 7.5973963959236706, x_cg: 0.23}
        seed: 3573067741212546256
        duration_s: 20.0
        window_s: [6.0, 16.0]
    evidence:
      j_false:
        convergence: {subproblems: 16, evaluations: 1920, defining: 'cruise/m1:pullup/f1:fs2:bias:+/r4:false',
          restarts: 2, spread: 0.012734022723304038, tolerance: 0.02, converged: true, reason: ''}
        noise: {realizations: 2, p: 0.01, beta: 0.001, confirmations: 688, points: 27, search_value: 0.004458734765229576,
          statement: 'at each of the 27 confirmed points, with confidence 1 - 0.001, a fresh noise realization
            exceeds J^f with probability at most 0.01 (688 fresh realizations, none above)'}
        proven: null
        proof: 'not proven: no proof method for this model'
        validation: null
      j_detect:
        convergence: {subproblems: 16, evaluations: 1910, defining: 'approach/m1:pullup/f2:fs3:bias:-/r4:detect',
          restarts: 2, spread: 6.3924187934879e-05, tolerance: 0.02, converged: true, reason: ''}
        noise: {realizations: 2, p: 0.01, beta: 0.001, confirmations: 688, points: 27, search_value: 1.7310682857212711,
          statement: 'at each of the 27 confirmed points, with confidence 1 - 0.001, a fresh noise realization
            stays below J^d in the window with probability at most 0.01 (688 fresh realizations, none
            below)'}
        proven: null
        proof: 'not proven: no proof method for this model'
        validation: null
  r5:
    unit: mm
    j_false: 0.015038347712821696
    j_detect: 1.5130496871747803
    threshold: 0.764044017443801
    margin: 1.4980113394619585
    feasible: true
    note: midpoint of (J^f, J^d]
    witness_false:
      family: approach/m1:pullup/fault-free
      value: 0.015038347712821696
      time_s: 14.370000000000001
      description: 'approach, pullup, fault-free: ka_scale 0.75, dP_scale 0.9334, pullup.n_z 1.405 g;
        noise seed 323460577851783217'
      scenario:
        parameters: {alpha: 0.2, beta: 0.2, dP_Pa: 19302456.59898821, gamma: 0.2, i_h_rad: -0.2612125922971091,
          ka_scale: 0.75, maneuver_code: 5.0, mass_kg: 120000.0, mv_duration_s: 3.0, mv_n_z: 1.404759754708321,
          mv_onset_s: 1.0, mv_ramp_s: 1.0, noise_scale: 1.0, rho_kgm3: 1.1901056828586871, theta0_rad: 0.10874845482556504,
          throttle_rad: 0.07765486184024477, u0_mps: 69.58648983820929, w0_mps: 7.5973963959236706, x_cg: 0.23}
        seed: 323460577851783217
        duration_s: 20.0
        window_s: [.nan, .nan]
    witness_detect:
      family: approach/m1:pullup/f1:fs2:bias:+
      value: 1.5130496871747803
      time_s: 6.0
      description: 'approach, pullup, fs2 bias (+): ka_scale 1, dP_scale 0.9607, pullup.n_z 1.3 g; noise
        seed 1330097878937569307'
      scenario:
        parameters: {alpha: 0.2, beta: 0.2, dP_Pa: 19867267.489711933, fault_amplitude: 2.85, fault_code: 1.0,
          fault_onset_s: 5.0, fault_sensor: 1.0, gamma: 0.2, i_h_rad: -0.2612125922971091, ka_scale: 1.0,
          maneuver_code: 5.0, mass_kg: 120000.0, mv_duration_s: 3.0, mv_n_z: 1.3, mv_onset_s: 1.0, mv_ramp_s: 1.0,
          noise_scale: 1.0, rho_kgm3: 1.1901056828586871, theta0_rad: 0.10874845482556504, throttle_rad: 0.07765486184024477,
          u0_mps: 69.58648983820929, w0_mps: 7.5973963959236706, x_cg: 0.23}
        seed: 1330097878937569307
        duration_s: 20.0
        window_s: [6.0, 16.0]
    evidence:
      j_false:
        convergence: {subproblems: 8, evaluations: 952, defining: 'approach/m0:doublet/fault-free/r5:false',
          restarts: 2, spread: 0.01384865935683439, tolerance: 0.02, converged: true, reason: ''}
        noise: {realizations: 2, p: 0.01, beta: 0.001, confirmations: 688, points: 27, search_value: 0.01226339136888212,
          statement: 'at each of the 27 confirmed points, with confidence 1 - 0.001, a fresh noise realization
            exceeds J^f with probability at most 0.01 (688 fresh realizations, none above)'}
        proven: null
        proof: 'not proven: no proof method for this model'
        validation: null
      j_detect:
        convergence: {subproblems: 24, evaluations: 2848, defining: 'cruise/m1:pullup/f1:fs2:bias:+/r5:detect',
          restarts: 2, spread: 8.981168424249139e-05, tolerance: 0.02, converged: true, reason: ''}
        noise: {realizations: 2, p: 0.01, beta: 0.001, confirmations: 688, points: 27, search_value: 1.5185547395571826,
          statement: 'at each of the 27 confirmed points, with confidence 1 - 0.001, a fresh noise realization
            stays below J^d in the window with probability at most 0.01 (688 fresh realizations, none
            below)'}
        proven: null
        proof: 'not proven: no proof method for this model'
        validation: null
  r6:
    unit: deg
    j_false: 0.010416942988693457
    j_detect: 0.982699219880979
    threshold: 0.4965580814348362
    margin: 0.9722822768922855
    feasible: true
    note: midpoint of (J^f, J^d]
    witness_false:
      family: approach/m1:pullup/f0:fs1:bias:+
      value: 0.010416942988693457
      time_s: 10.38
      description: 'approach, pullup, fs1 bias (+): ka_scale 1.25, dP_scale 0.9919, pullup.n_z 1.304 g;
        noise seed 3655010378544861189'
      scenario:
        parameters: {alpha: 0.2, beta: 0.2, dP_Pa: 20513388.728802565, fault_amplitude: 5.0, fault_code: 1.0,
          fault_onset_s: 5.0, fault_sensor: 0.0, gamma: 0.2, i_h_rad: -0.2612125922971091, ka_scale: 1.25,
          maneuver_code: 5.0, mass_kg: 120000.0, mv_duration_s: 3.0, mv_n_z: 1.304135543501141, mv_onset_s: 1.0,
          mv_ramp_s: 1.0, noise_scale: 1.0, rho_kgm3: 1.1901056828586871, theta0_rad: 0.10874845482556504,
          throttle_rad: 0.07765486184024477, u0_mps: 69.58648983820929, w0_mps: 7.5973963959236706, x_cg: 0.23}
        seed: 3655010378544861189
        duration_s: 20.0
        window_s: [6.0, 16.0]
    witness_detect:
      family: approach/m1:pullup/f1:fs2:bias:+
      value: 0.982699219880979
      time_s: 6.0
      description: 'approach, pullup, fs2 bias (+): ka_scale 1, dP_scale 0.9607, pullup.n_z 1.3 g; noise
        seed 1330097878937569307'
      scenario:
        parameters: {alpha: 0.2, beta: 0.2, dP_Pa: 19867267.489711933, fault_amplitude: 2.85, fault_code: 1.0,
          fault_onset_s: 5.0, fault_sensor: 1.0, gamma: 0.2, i_h_rad: -0.2612125922971091, ka_scale: 1.0,
          maneuver_code: 5.0, mass_kg: 120000.0, mv_duration_s: 3.0, mv_n_z: 1.3, mv_onset_s: 1.0, mv_ramp_s: 1.0,
          noise_scale: 1.0, rho_kgm3: 1.1901056828586871, theta0_rad: 0.10874845482556504, throttle_rad: 0.07765486184024477,
          u0_mps: 69.58648983820929, w0_mps: 7.5973963959236706, x_cg: 0.23}
        seed: 1330097878937569307
        duration_s: 20.0
        window_s: [6.0, 16.0]
    evidence:
      j_false:
        convergence: {subproblems: 16, evaluations: 1909, defining: 'cruise/m0:doublet/f0:fs1:bias:+/r6:false',
          restarts: 2, spread: 0.00428322728258741, tolerance: 0.02, converged: true, reason: ''}
        noise: {realizations: 2, p: 0.01, beta: 0.001, confirmations: 688, points: 27, search_value: 0.00893711475473192,
          statement: 'at each of the 27 confirmed points, with confidence 1 - 0.001, a fresh noise realization
            exceeds J^f with probability at most 0.01 (688 fresh realizations, none above)'}
        proven: null
        proof: 'not proven: no proof method for this model'
        validation: null
      j_detect:
        convergence: {subproblems: 16, evaluations: 1920, defining: 'approach/m0:doublet/f1:fs2:bias:+/r6:detect',
          restarts: 2, spread: 8.1063422821648e-05, tolerance: 0.02, converged: true, reason: ''}
        noise: {realizations: 2, p: 0.01, beta: 0.001, confirmations: 688, points: 27, search_value: 0.9868330828363013,
          statement: 'at each of the 27 confirmed points, with confidence 1 - 0.001, a fresh noise realization
            stays below J^d in the window with probability at most 0.01 (688 fresh realizations, none
            below)'}
        proven: null
        proof: 'not proven: no proof method for this model'
        validation: null
  r7:
    unit: mm/s
    j_false: 7.023440214066696
    j_detect: 44.61657978138805
    threshold: 25.82000999772737
    margin: 37.59313956732135
    feasible: true
    note: midpoint of (J^f, J^d]
    witness_false:
      family: cruise/m0:doublet/f0:fs1:bias:+
      value: 7.023440214066696
      time_s: 5.17
      description: 'cruise, doublet, fs1 bias (+): ka_scale 0.75, dP_scale 0.9, doublet.amplitude_rad_s
        0.03 rad/s, doublet.width_s 1.998 s; noise seed 682797822292203238'
      scenario:
        parameters: {alpha: 0.2, beta: 0.2, dP_Pa: 18612000.0, fault_amplitude: 5.0, fault_code: 1.0,
          fault_onset_s: 5.0, fault_sensor: 0.0, gamma: 0.2, i_h_rad: -0.2111864014982297, ka_scale: 0.75,
          maneuver_code: 2.0, mass_kg: 120000.0, mv_amplitude_rad_s: 0.03, mv_onset_s: 1.0, mv_width_s: 1.9984026422393844,
          noise_scale: 1.0, rho_kgm3: 0.9091218612162898, theta0_rad: 0.051917009757839624, throttle_rad: 0.07808833197620767,
          u0_mps: 89.87873532589576, w0_mps: 4.670432123216985, x_cg: 0.23}
        seed: 682797822292203238
        duration_s: 20.0
        window_s: [6.0, 16.0]
    witness_detect:
      family: approach/m1:pullup/f3:fa:runaway:+
      value: 44.61657978138805
      time_s: 6.0
      description: 'approach, pullup, fa runaway (+): ka_scale 0.75, dP_scale 0.9, pullup.n_z 1.5 g, fa.i_runaway_mA
        1.8 mA; noise seed 554373844060806594'
      scenario:
        parameters: {alpha: 0.2, beta: 0.2, dP_Pa: 18612000.0, fault_code: 7.0, fault_i_runaway_mA: 1.8,
          fault_onset_s: 5.0, gamma: 0.2, i_h_rad: -0.2612125922971091, ka_scale: 0.75, maneuver_code: 5.0,
          mass_kg: 120000.0, mv_duration_s: 3.0, mv_n_z: 1.5, mv_onset_s: 1.0, mv_ramp_s: 1.0, noise_scale: 1.0,
          rho_kgm3: 1.1901056828586871, theta0_rad: 0.10874845482556504, throttle_rad: 0.07765486184024477,
          u0_mps: 69.58648983820929, w0_mps: 7.5973963959236706, x_cg: 0.23}
        seed: 554373844060806594
        duration_s: 20.0
        window_s: [6.0, 16.0]
    evidence:
      j_false:
        convergence: {subproblems: 20, evaluations: 3354, defining: 'cruise/m0:doublet/f0:fs1:bias:+/r7:false',
          restarts: 3, spread: 0.0, tolerance: 0.02, converged: true, reason: ''}
        noise: {realizations: 2, p: 0.01, beta: 0.001, confirmations: 688, points: 27, search_value: 6.871700640276055,
          statement: 'at each of the 27 confirmed points, with confidence 1 - 0.001, a fresh noise realization
            exceeds J^f with probability at most 0.01 (688 fresh realizations, none above)'}
        proven: null
        proof: 'not proven: no proof method for this model'
        validation: null
      j_detect:
        convergence: {subproblems: 4, evaluations: 1195, defining: 'approach/m1:pullup/f3:fa:runaway:+/r7:detect',
          restarts: 2, spread: 0.0, tolerance: 0.02, converged: true, reason: ''}
        noise: {realizations: 2, p: 0.01, beta: 0.001, confirmations: 688, points: 27, search_value: 45.065314850668095,
          statement: 'at each of the 27 confirmed points, with confidence 1 - 0.001, a fresh noise realization
            stays below J^d in the window with probability at most 0.01 (688 fresh realizations, none
            below)'}
        proven: null
        proof: 'not proven: no proof method for this model'
        validation: null
