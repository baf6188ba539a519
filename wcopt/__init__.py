"""wcopt: certified worst-case alarm thresholds for residual filter banks.

Stages and the module that owns each (imports point downstream only):

=====================  ===================================================
stage                  module
=====================  ===================================================
errors                 :mod:`wcopt.errors`
LTI algebra            :mod:`wcopt.lti` (state space, exact transfer matrices)
plant as data          :mod:`wcopt.plant` (named input groups u, d, f, n)
residual filter bank   :mod:`wcopt.filters` (Q(s), realizations, internal form R)
fault signatures       :mod:`wcopt.signatures` (structure matrix, AFSM, isolation)
model contract         :mod:`wcopt.contract` (declarations, Scenario, BatchOutput)
model files            :mod:`wcopt.model` (LinearModel; the one importer of model files)
linear adapter         :mod:`wcopt.adapter` (a LinearModel through the contract)
expansion              :mod:`wcopt.scenarios` (campaign -> families, subproblems)
Python API             :mod:`wcopt.api` (``wcopt.run``)
signals                :mod:`wcopt.signals` (commands and faults of time)
simulation             :mod:`wcopt.simulate` (linear closed loop, batched)
code generation        :mod:`wcopt.codegen` (casadi SX -> numba / numpy kernels)
random numbers         :mod:`wcopt.rng` (counter-based normals, (seed, step, channel))
nonlinear simulation   :mod:`wcopt.nonlinear` (NonlinearModel, BatchSimulator)
manoeuvres             :mod:`wcopt.maneuvers` (pitch-rate commands, casadi)
symbolic helpers       :mod:`wcopt.symbolic` (numbers or casadi symbols, kind codes)
turbulence             :mod:`wcopt.turbulence` (Dryden, MIL-F-8785C)
global optimizers      :mod:`wcopt.optimize` (nlopt, scipy, baselines)
evaluation store       :mod:`wcopt.store` (SQLite, resume)
campaigns              :mod:`wcopt.worstcase` (search, store, resume, serial/joblib/dask)
CI gate                :mod:`wcopt.gate` (margin regressions, JUnit)
detectability          :mod:`wcopt.detectability` (minimum fault amplitudes, linear)
report, progress       :mod:`wcopt.report` (report.html), :mod:`wcopt.progress` (bar, log)
evaluation, decision   :mod:`wcopt.evaluate` (Narendra theta, eq. 17, eq. 19)
campaign spec          :mod:`wcopt.spec` (YAML -> frozen pydantic models)
threshold synthesis    :mod:`wcopt.thresholds` (J^f, J^d, J_th, margins)
export                 :mod:`wcopt.export` (thresholds.yaml, report)
command line           :mod:`wcopt.cli`
=====================  ===================================================

Glossary
--------
r_j        residual j, output of the filter bank Q(s) fed with [y; u].
theta_j    Narendra evaluation of r_j (eq. 16):
           theta = alpha |r| + beta * int exp(-gamma (t - tau)) |r| dtau.
J_th,j     threshold of residual j; it fires when theta_j >= J_th,j (eq. 17).
S-bar      designed fault-signature matrix, shape (n_residuals, n_faults),
           entries 1 (steady-state response), -1 (transient only), 0 (none).
j_false    J^f_j: sup of theta_j over scenarios that must not fire r_j.
j_detect   J^d_j: inf of theta_j over the detection window, over scenarios
           with a fault that r_j must detect.
margin     j_detect - j_false; a threshold exists iff margin > 0.
"""

__version__ = "0.1.0"

#: Where each public name lives: imported on first use (PEP 562), so that ``wcopt --help`` and a
#: Ctrl-C at start-up do not wait for numpy, casadi and sympy.
_EXPORTS = {"run": "api", "write_outputs": "api", "Declaration": "contract", "FaultInput": "contract",
            "Kind": "contract", "OperatingPoint": "contract", "Parameter": "contract", "Scenario": "contract",
            "read_thresholds": "export", "LinearModel": "model", "load_model": "model", "Campaign": "spec",
            "load_campaign": "spec", "ThresholdSet": "thresholds", "validate": "validate",
            "write_report_html": "report", "rebuild_from_store": "worstcase", "compare_thresholds": "gate",
            "detectability": "detectability", "migrate_campaign": "migrate"}


def __getattr__(name: str):
    if name in _EXPORTS:
        import importlib
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'wcopt' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(_EXPORTS))


__all__ = ["__version__", "run", "write_outputs", "load_campaign", "load_model", "read_thresholds",
           "ThresholdSet", "Campaign", "LinearModel", "Declaration", "Parameter", "Kind", "FaultInput",
           "OperatingPoint", "Scenario", "validate", "write_report_html", "rebuild_from_store", "compare_thresholds",
           "detectability", "migrate_campaign"]
