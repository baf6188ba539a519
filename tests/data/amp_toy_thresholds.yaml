schema_version: 2
kind: wcopt-thresholds
wcopt_version: 0.1.0
provenance:
  store_hash: 27e24baa8442574178378410a18779fb403a8c46241547d76976ab3e886781c0
  campaign: {name: amp-toy, file: tests/data/amp_toy.yaml, sha256: e68c63b4b2d4ef5a418b73af45133c8fd1414a8d299ecee30467ca69b55e7a3d,
    quick: false}
  model:
    file: /work/wt/amp/tests/data/amp_toy.py
    function: build
    sha256: f5423955a11e7a4654edfdbe392a15c29647ef9647259c69f5588330b18f2a61
    reference_thresholds: [0.3]
    kernel: lanes L64+8 vecmath-1 znver5 8d99639958e327fe
  wcopt_version: 0.1.0
  python: 3.11.7
  dependencies: {numpy: 2.4.6, scipy: 1.17.1, casadi: 3.8.2, nlopt: 2.11.0, numba: 0.68.1, pydantic: 2.14.4,
    yaml: 6.0.5}
  evaluation: {alpha: 1.0, beta: 0.0, gamma: 1.0}
  horizon: {duration_s: 4.0, sample_time_s: 0.01}
  detection_window: {delay_s: 0.5, length_s: 2.0}
  search:
    method: direct-l
    budget_per_subproblem: 20
    restarts: 1
    max_restarts: 4
    tolerance: 0.02
    polish: true
    noise_seeds: [1]
    subproblems: 3
    families: 3
    simulations: 102
    simulated_this_run: 102
    reused_from_store: 18
    confirmed_points: 0
    confirmation_realizations: 0
    workers: 1
    backend: serial
    kernel:
      calls: 35
      scenarios: 102
      per_call: 2.914285714285714
      full_block_share: 0.0
      full_blocks: 0
      small_scenarios: 102
      small_blocks: 35
      padding_lanes: 178
      partial_blocks: 0
      partial_scenarios: 0
      lanes: 64
      small_lanes: 8
      phases:
        search: {calls: 35, scenarios: 102, per_call: 2.914285714285714, full_block_share: 0.0, full_blocks: 0,
          small_scenarios: 102, small_blocks: 35, padding_lanes: 178, partial_blocks: 0, partial_scenarios: 0,
          lanes: 64, small_lanes: 8}
        confirmation: {calls: 0, scenarios: 0, per_call: 0.0, full_block_share: 0.0, full_blocks: 0, small_scenarios: 0,
          small_blocks: 0, padding_lanes: 0, partial_blocks: 0, partial_scenarios: 0, lanes: 0, small_lanes: 0}
    proof: 'none: no proof method for this model'
  wall_time_s: 1.624
  model_kind: NonlinearModel
  divergence:
    policy: exclude
    meaning: 'diverged scenarios are part of neither bound (on_divergence: exclude, the default: the model
      left its valid domain or the aircraft was lost, outside the envelope in which the FDI must work);
      each bound says how many of its scenarios it excludes'
    scenarios: 0
    families: []
faults: [fy]
designed_matrix:
- [1]
residuals:
  r:
    unit: mm
    j_false: 0.0
    j_detect: 1.0
    threshold: 0.5
    margin: 1.0
    feasible: true
    note: midpoint of (J^f, J^d]
    witness_false:
      family: m0:default/fault-free
      value: 0.0
      time_s: 0.0
      description: 'default, fault-free: kappa 0.5001; noise seed 1'
      scenario:
        parameters: {alpha: 1.0, beta: 0.0, gamma: 1.0, kappa: 0.5001143748173449, noise_scale: 0.0, shape: 0.0}
        seed: 1
        duration_s: 4.0
        window_s: [.nan, .nan]
    witness_detect:
      family: m0:default/f0:fy:bias:+
      value: 1.0
      time_s: 1.5
      description: 'default, fy bias (+): kappa 0.5; noise seed 1'
      scenario:
        parameters: {alpha: 1.0, beta: 0.0, fault_mm: 1.0, fault_onset_s: 1.0, gamma: 1.0, kappa: 0.5,
          noise_scale: 0.0, shape: 0.0}
        seed: 1
        duration_s: 4.0
        window_s: [1.5, 3.5]
    evidence:
      j_false:
        convergence: {subproblems: 1, evaluations: 40, defining: 'm0:default/fault-free/r:false', restarts: 2,
          spread: 0.0, tolerance: 0.02, converged: true, reason: ''}
        noise: {realizations: 1, p: null, beta: null, confirmations: 0, points: 0, search_value: 0.0,
          statement: no random input (noise scale 0)}
        proven: null
        proof: 'not proven: no proof method for this model'
        validation: null
      j_detect:
        convergence: {subproblems: 2, evaluations: 80, defining: 'm0:default/f0:fy:bias:+/r:detect', restarts: 2,
          spread: 0.0, tolerance: 0.02, converged: true, reason: ''}
        noise: {realizations: 1, p: null, beta: null, confirmations: 0, points: 0, search_value: 1.0,
          statement: no random input (noise scale 0)}
        proven: null
        proof: 'not proven: no proof method for this model'
        validation: null
