schema_version: 1
kind: wcopt-thresholds
wcopt_version: 0.1.0
provenance:
  campaign: {name: paper, file: campaigns/paper.yaml, sha256: 86cd230071042ac0b1ca99e5bd0a8ce4312c4d2cf7f4642309644d8ddc4e64ea,
    quick: false}
  model:
    file: /work/main/models/elevator_nonlinear.py
    function: build
    sha256: 5f51d492be374de3720ffe85f053719a38e25140cedbf055ab09f71a2e3012b4
    reference_thresholds: [0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 5.0]
  wcopt_version: 0.1.0
  python: 3.11.7
  dependencies: {numpy: 2.4.6, scipy: 1.17.1, casadi: 3.8.2, nlopt: 2.11.0, numba: 0.68.1, pydantic: 2.13.4,
    yaml: 6.0.3}
  evaluation: {alpha: 0.2, beta: 0.2, gamma: 0.2}
  horizon: {duration_s: 20.0, sample_time_s: 0.01}
  detection_window: {delay_s: 1.0, length_s: 10.0}
  search: {method: direct-l, budget_per_subproblem: 60, restarts: 1, polish: true, subproblems: 216, families: 32,
    simulations: 7726, simulated_this_run: 7726, reused_from_store: 5234, workers: 1, backend: serial}
  wall_time_s: 50.394
  model_kind: nonlinear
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
    j_false: 0.12330417224903541
    j_detect: 0.762669813260585
    threshold: 0.44298699275481024
    margin: 0.6393656410115496
    feasible: true
    note: midpoint of (J^f, J^d]
    witness_false:
      family: approach/m0:doublet/fault-free
      value: 0.12330417224903541
      time_s: 2.47
      scenario:
        parameters: {alpha: 0.2, beta: 0.2, dP_Pa: 18612000.0, gamma: 0.2, i_h_rad: -0.2612125922971091,
          ka_scale: 0.75, maneuver_code: 2.0, mass_kg: 120000.0, mv_amplitude_rad_s: 0.03, mv_dt_s: 0.8,
          mv_duration_s: 5.0, mv_f0_hz: 0.1, mv_f1_hz: 3.0, mv_n_z: 1.5, mv_onset_s: 1.0, mv_ramp_s: 1.0,
          mv_width_s: 1.2953028324447498, noise_scale: 1.0, rho_kgm3: 1.1901056828586871, theta0_rad: 0.10874845482556504,
          throttle_rad: 0.07765486184024477, u0_mps: 69.58648983820929, w0_mps: 7.5973963959236706, x_cg: 0.23}
        seed: 1
        duration_s: 20.0
        window_s: [.nan, .nan]
    witness_detect:
      family: approach/m1:pullup/f1:bias-y2:-
      value: 0.762669813260585
      time_s: 6.0
      scenario:
        parameters: {alpha: 0.2, beta: 0.2, dP_Pa: 20680000.0, fault_amplitude: -2.85, fault_code: 1.0,
          fault_frequency_hz: 1.0, fault_gain: 1.0, fault_i_runaway_mA: 2.05, fault_onset_s: 5.0, fault_sensor: 1.0,
          fault_value: 0.0, gamma: 0.2, i_h_rad: -0.2612125922971091, ka_scale: 1.25, maneuver_code: 5.0,
          mass_kg: 120000.0, mv_amplitude_rad_s: 0.02, mv_dt_s: 0.8, mv_duration_s: 3.0, mv_f0_hz: 0.1,
          mv_f1_hz: 3.0, mv_n_z: 1.5, mv_onset_s: 1.0, mv_ramp_s: 1.0, mv_width_s: 1.5, noise_scale: 1.0,
          rho_kgm3: 1.1901056828586871, theta0_rad: 0.10874845482556504, throttle_rad: 0.07765486184024477,
          u0_mps: 69.58648983820929, w0_mps: 7.5973963959236706, x_cg: 0.23}
        seed: 1
        duration_s: 20.0
        window_s: [6.0, 16.0]
  r2:
    unit: mm
    j_false: 0.1239098182616202
    j_detect: 1.645929416785738
    threshold: 0.8849196175236791
    margin: 1.5220195985241176
    feasible: true
    note: midpoint of (J^f, J^d]
    witness_false:
      family: approach/m0:doublet/fault-free
      value: 0.1239098182616202
      time_s: 2.44
      scenario:
        parameters: {alpha: 0.2, beta: 0.2, dP_Pa: 18612000.0, gamma: 0.2, i_h_rad: -0.2612125922971091,
          ka_scale: 0.75, maneuver_code: 2.0, mass_kg: 120000.0, mv_amplitude_rad_s: 0.03, mv_dt_s: 0.8,
          mv_duration_s: 5.0, mv_f0_hz: 0.1, mv_f1_hz: 3.0, mv_n_z: 1.5, mv_onset_s: 1.0, mv_ramp_s: 1.0,
          mv_width_s: 1.2953028324447498, noise_scale: 1.0, rho_kgm3: 1.1901056828586871, theta0_rad: 0.10874845482556504,
          throttle_rad: 0.07765486184024477, u0_mps: 69.58648983820929, w0_mps: 7.5973963959236706, x_cg: 0.23}
        seed: 1
        duration_s: 20.0
        window_s: [.nan, .nan]
    witness_detect:
      family: approach/m1:pullup/f0:bias-y1:+
      value: 1.645929416785738
      time_s: 6.0
      scenario:
        parameters: {alpha: 0.2, beta: 0.2, dP_Pa: 18612000.0, fault_amplitude: 5.0, fault_code: 1.0,
          fault_frequency_hz: 1.0, fault_gain: 1.0, fault_i_runaway_mA: 2.05, fault_onset_s: 5.0, fault_sensor: 0.0,
          fault_value: 0.0, gamma: 0.2, i_h_rad: -0.2612125922971091, ka_scale: 1.25, maneuver_code: 5.0,
          mass_kg: 120000.0, mv_amplitude_rad_s: 0.02, mv_dt_s: 0.8, mv_duration_s: 3.0, mv_f0_hz: 0.1,
          mv_f1_hz: 3.0, mv_n_z: 1.5, mv_onset_s: 1.0, mv_ramp_s: 1.0, mv_width_s: 1.5, noise_scale: 1.0,
          rho_kgm3: 1.1901056828586871, theta0_rad: 0.10874845482556504, throttle_rad: 0.07765486184024477,
          u0_mps: 69.58648983820929, w0_mps: 7.5973963959236706, x_cg: 0.23}
        seed: 1
        duration_s: 20.0
        window_s: [6.0, 16.0]
  r3:
    unit: deg
    j_false: 0.0076298731720735894
    j_detect: 0.98769706343403
    threshold: 0.4976634683030518
    margin: 0.9800671902619563
    feasible: true
    note: midpoint of (J^f, J^d]
    witness_false:
      family: approach/m1:pullup/f2:bias-y3:+
      value: 0.0076298731720735894
      time_s: 15.13
      scenario:
        parameters: {alpha: 0.2, beta: 0.2, dP_Pa: 19416222.222222224, fault_amplitude: 5.0, fault_code: 1.0,
          fault_frequency_hz: 1.0, fault_gain: 1.0, fault_i_runaway_mA: 2.05, fault_onset_s: 5.0, fault_sensor: 2.0,
          fault_value: 0.0, gamma: 0.2, i_h_rad: -0.2612125922971091, ka_scale: 0.8888888888888888, maneuver_code: 5.0,
          mass_kg: 120000.0, mv_amplitude_rad_s: 0.02, mv_dt_s: 0.8, mv_duration_s: 3.0, mv_f0_hz: 0.1,
          mv_f1_hz: 3.0, mv_n_z: 1.3, mv_onset_s: 1.0, mv_ramp_s: 1.0, mv_width_s: 1.5, noise_scale: 1.0,
          rho_kgm3: 1.1901056828586871, theta0_rad: 0.10874845482556504, throttle_rad: 0.07765486184024477,
          u0_mps: 69.58648983820929, w0_mps: 7.5973963959236706, x_cg: 0.23}
        seed: 1
        duration_s: 20.0
        window_s: [6.0, 16.0]
    witness_detect:
      family: approach/m1:pullup/f1:bias-y2:+
      value: 0.98769706343403
      time_s: 6.0
      scenario:
        parameters: {alpha: 0.2, beta: 0.2, dP_Pa: 19339629.62962963, fault_amplitude: 2.85, fault_code: 1.0,
          fault_frequency_hz: 1.0, fault_gain: 1.0, fault_i_runaway_mA: 2.05, fault_onset_s: 5.0, fault_sensor: 1.0,
          fault_value: 0.0, gamma: 0.2, i_h_rad: -0.2612125922971091, ka_scale: 1.1666666666666665, maneuver_code: 5.0,
          mass_kg: 120000.0, mv_amplitude_rad_s: 0.02, mv_dt_s: 0.8, mv_duration_s: 3.0, mv_f0_hz: 0.1,
          mv_f1_hz: 3.0, mv_n_z: 1.3, mv_onset_s: 1.0, mv_ramp_s: 1.0, mv_width_s: 1.5, noise_scale: 1.0,
          rho_kgm3: 1.1901056828586871, theta0_rad: 0.10874845482556504, throttle_rad: 0.07765486184024477,
          u0_mps: 69.58648983820929, w0_mps: 7.5973963959236706, x_cg: 0.23}
        seed: 1
        duration_s: 20.0
        window_s: [6.0, 16.0]
  r4:
    unit: mm
    j_false: 0.004418147682963601
    j_detect: 1.7310711689612635
    threshold: 0.8677446583221136
    margin: 1.7266530212782998
    feasible: true
    note: midpoint of (J^f, J^d]
    witness_false:
      family: approach/m1:pullup/f1:bias-y2:-
      value: 0.004418147682963601
      time_s: 10.61
      scenario:
        parameters: {alpha: 0.2, beta: 0.2, dP_Pa: 19416222.222222224, fault_amplitude: -2.85, fault_code: 1.0,
          fault_frequency_hz: 1.0, fault_gain: 1.0, fault_i_runaway_mA: 2.05, fault_onset_s: 5.0, fault_sensor: 1.0,
          fault_value: 0.0, gamma: 0.2, i_h_rad: -0.2612125922971091, ka_scale: 0.8333333333333334, maneuver_code: 5.0,
          mass_kg: 120000.0, mv_amplitude_rad_s: 0.02, mv_dt_s: 0.8, mv_duration_s: 3.0, mv_f0_hz: 0.1,
          mv_f1_hz: 3.0, mv_n_z: 1.2851851851851852, mv_onset_s: 1.0, mv_ramp_s: 1.0, mv_width_s: 1.5,
          noise_scale: 1.0, rho_kgm3: 1.1901056828586871, theta0_rad: 0.10874845482556504, throttle_rad: 0.07765486184024477,
          u0_mps: 69.58648983820929, w0_mps: 7.5973963959236706, x_cg: 0.23}
        seed: 1
        duration_s: 20.0
        window_s: [6.0, 16.0]
    witness_detect:
      family: approach/m0:doublet/f2:bias-y3:-
      value: 1.7310711689612635
      time_s: 6.0
      scenario:
        parameters: {alpha: 0.2, beta: 0.2, dP_Pa: 20641703.7037037, fault_amplitude: -5.0, fault_code: 1.0,
          fault_frequency_hz: 1.0, fault_gain: 1.0, fault_i_runaway_mA: 2.05, fault_onset_s: 5.0, fault_sensor: 2.0,
          fault_value: 0.0, gamma: 0.2, i_h_rad: -0.2612125922971091, ka_scale: 1.1666666666666665, maneuver_code: 2.0,
          mass_kg: 120000.0, mv_amplitude_rad_s: 0.013333333333333332, mv_dt_s: 0.8, mv_duration_s: 5.0,
          mv_f0_hz: 0.1, mv_f1_hz: 3.0, mv_n_z: 1.5, mv_onset_s: 1.0, mv_ramp_s: 1.0, mv_width_s: 1.5,
          noise_scale: 1.0, rho_kgm3: 1.1901056828586871, theta0_rad: 0.10874845482556504, throttle_rad: 0.07765486184024477,
          u0_mps: 69.58648983820929, w0_mps: 7.5973963959236706, x_cg: 0.23}
        seed: 1
        duration_s: 20.0
        window_s: [6.0, 16.0]
  r5:
    unit: mm
    j_false: 0.011918358643012248
    j_detect: 1.5187239042243086
    threshold: 0.7653211314336604
    margin: 1.5068055455812963
    feasible: true
    note: midpoint of (J^f, J^d]
    witness_false:
      family: approach/m0:doublet/fault-free
      value: 0.011918358643012248
      time_s: 12.66
      scenario:
        parameters: {alpha: 0.2, beta: 0.2, dP_Pa: 20335333.333333332, gamma: 0.2, i_h_rad: -0.2612125922971091,
          ka_scale: 0.8888888888888888, maneuver_code: 2.0, mass_kg: 120000.0, mv_amplitude_rad_s: 0.02222222222222222,
          mv_dt_s: 0.8, mv_duration_s: 5.0, mv_f0_hz: 0.1, mv_f1_hz: 3.0, mv_n_z: 1.5, mv_onset_s: 1.0,
          mv_ramp_s: 1.0, mv_width_s: 1.8333333333333333, noise_scale: 1.0, rho_kgm3: 1.1901056828586871,
          theta0_rad: 0.10874845482556504, throttle_rad: 0.07765486184024477, u0_mps: 69.58648983820929,
          w0_mps: 7.5973963959236706, x_cg: 0.23}
        seed: 1
        duration_s: 20.0
        window_s: [.nan, .nan]
    witness_detect:
      family: cruise/m0:doublet/f1:bias-y2:+
      value: 1.5187239042243086
      time_s: 6.0
      scenario:
        parameters: {alpha: 0.2, beta: 0.2, dP_Pa: 18726888.888888888, fault_amplitude: 2.85, fault_code: 1.0,
          fault_frequency_hz: 1.0, fault_gain: 1.0, fault_i_runaway_mA: 2.05, fault_onset_s: 5.0, fault_sensor: 1.0,
          fault_value: 0.0, gamma: 0.2, i_h_rad: -0.2111864014982297, ka_scale: 0.8333333333333334, maneuver_code: 2.0,
          mass_kg: 120000.0, mv_amplitude_rad_s: 0.028888888888888888, mv_dt_s: 0.8, mv_duration_s: 5.0,
          mv_f0_hz: 0.1, mv_f1_hz: 3.0, mv_n_z: 1.5, mv_onset_s: 1.0, mv_ramp_s: 1.0, mv_width_s: 1.5,
          noise_scale: 1.0, rho_kgm3: 0.9091218612162898, theta0_rad: 0.051917009757839624, throttle_rad: 0.07808833197620767,
          u0_mps: 89.87873532589576, w0_mps: 4.670432123216985, x_cg: 0.23}
        seed: 1
        duration_s: 20.0
        window_s: [6.0, 16.0]
  r6:
    unit: deg
    j_false: 0.008914050901230349
    j_detect: 0.9868330828362986
    threshold: 0.49787356686876444
    margin: 0.9779190319350682
    feasible: true
    note: midpoint of (J^f, J^d]
    witness_false:
      family: cruise/m0:doublet/f0:bias-y1:+
      value: 0.008914050901230349
      time_s: 12.66
      scenario:
        parameters: {alpha: 0.2, beta: 0.2, dP_Pa: 19646000.0, fault_amplitude: 5.0, fault_code: 1.0,
          fault_frequency_hz: 1.0, fault_gain: 1.0, fault_i_runaway_mA: 2.05, fault_onset_s: 5.0, fault_sensor: 0.0,
          fault_value: 0.0, gamma: 0.2, i_h_rad: -0.2111864014982297, ka_scale: 1.0, maneuver_code: 2.0,
          mass_kg: 120000.0, mv_amplitude_rad_s: 0.026666666666666665, mv_dt_s: 0.8, mv_duration_s: 5.0,
          mv_f0_hz: 0.1, mv_f1_hz: 3.0, mv_n_z: 1.5, mv_onset_s: 1.0, mv_ramp_s: 1.0, mv_width_s: 1.5,
          noise_scale: 1.0, rho_kgm3: 0.9091218612162898, theta0_rad: 0.051917009757839624, throttle_rad: 0.07808833197620767,
          u0_mps: 89.87873532589576, w0_mps: 4.670432123216985, x_cg: 0.23}
        seed: 1
        duration_s: 20.0
        window_s: [6.0, 16.0]
    witness_detect:
      family: approach/m0:doublet/f1:bias-y2:+
      value: 0.9868330828362986
      time_s: 6.0
      scenario:
        parameters: {alpha: 0.2, beta: 0.2, dP_Pa: 20028962.962962963, fault_amplitude: 2.85, fault_code: 1.0,
          fault_frequency_hz: 1.0, fault_gain: 1.0, fault_i_runaway_mA: 2.05, fault_onset_s: 5.0, fault_sensor: 1.0,
          fault_value: 0.0, gamma: 0.2, i_h_rad: -0.2612125922971091, ka_scale: 1.0555555555555556, maneuver_code: 2.0,
          mass_kg: 120000.0, mv_amplitude_rad_s: 0.013333333333333332, mv_dt_s: 0.8, mv_duration_s: 5.0,
          mv_f0_hz: 0.1, mv_f1_hz: 3.0, mv_n_z: 1.5, mv_onset_s: 1.0, mv_ramp_s: 1.0, mv_width_s: 1.8333333333333333,
          noise_scale: 1.0, rho_kgm3: 1.1901056828586871, theta0_rad: 0.10874845482556504, throttle_rad: 0.07765486184024477,
          u0_mps: 69.58648983820929, w0_mps: 7.5973963959236706, x_cg: 0.23}
        seed: 1
        duration_s: 20.0
        window_s: [6.0, 16.0]
  r7:
    unit: mm/s
    j_false: 6.06790392807446
    j_detect: 45.065314850667974
    threshold: 25.566609389371216
    margin: 38.99741092259352
    feasible: true
    note: midpoint of (J^f, J^d]
    witness_false:
      family: approach/m1:pullup/f0:bias-y1:+
      value: 6.06790392807446
      time_s: 5.18
      scenario:
        parameters: {alpha: 0.2, beta: 0.2, dP_Pa: 18612000.0, fault_amplitude: 5.0, fault_code: 1.0,
          fault_frequency_hz: 1.0, fault_gain: 1.0, fault_i_runaway_mA: 2.05, fault_onset_s: 5.0, fault_sensor: 0.0,
          fault_value: 0.0, gamma: 0.2, i_h_rad: -0.2612125922971091, ka_scale: 0.75, maneuver_code: 5.0,
          mass_kg: 120000.0, mv_amplitude_rad_s: 0.02, mv_dt_s: 0.8, mv_duration_s: 3.0, mv_f0_hz: 0.1,
          mv_f1_hz: 3.0, mv_n_z: 1.5, mv_onset_s: 1.0, mv_ramp_s: 1.0, mv_width_s: 1.5, noise_scale: 1.0,
          rho_kgm3: 1.1901056828586871, theta0_rad: 0.10874845482556504, throttle_rad: 0.07765486184024477,
          u0_mps: 69.58648983820929, w0_mps: 7.5973963959236706, x_cg: 0.23}
        seed: 1
        duration_s: 20.0
        window_s: [6.0, 16.0]
    witness_detect:
      family: approach/m1:pullup/f3:runaway-y1:+
      value: 45.065314850667974
      time_s: 6.0
      scenario:
        parameters: {alpha: 0.2, beta: 0.2, dP_Pa: 18612000.0, fault_amplitude: 0.0, fault_code: 7.0,
          fault_frequency_hz: 1.0, fault_gain: 1.0, fault_i_runaway_mA: 1.8, fault_onset_s: 5.0, fault_sensor: 0.0,
          fault_value: 0.0, gamma: 0.2, i_h_rad: -0.2612125922971091, ka_scale: 0.75, maneuver_code: 5.0,
          mass_kg: 120000.0, mv_amplitude_rad_s: 0.02, mv_dt_s: 0.8, mv_duration_s: 3.0, mv_f0_hz: 0.1,
          mv_f1_hz: 3.0, mv_n_z: 1.5, mv_onset_s: 1.0, mv_ramp_s: 1.0, mv_width_s: 1.5, noise_scale: 1.0,
          rho_kgm3: 1.1901056828586871, theta0_rad: 0.10874845482556504, throttle_rad: 0.07765486184024477,
          u0_mps: 69.58648983820929, w0_mps: 7.5973963959236706, x_cg: 0.23}
        seed: 1
        duration_s: 20.0
        window_s: [6.0, 16.0]
