"""wcopt: certified worst-case alarm thresholds for residual filter banks.

The data path, top to bottom (each layer imports only the ones above it;
``tests/test_architecture.py`` checks that no import cycle exists, function-level
imports included):

    campaign YAML --spec--> Campaign --scenarios--> families, subproblems
    model file --model.loader--> a model of the contract (linear.adapter | kernel.nonlinear)
    search + optimize --runner--> model.simulator(P) --> BatchOutput --> store (SQLite)
    store --worstcase--> confirm, evidence --> thresholds --> files.export (thresholds.yaml)
    thresholds.yaml --checks.validate | checks.gate | report--> verdicts, report.html

=========================  =======================================================================
layer / module             what it owns
=========================  =======================================================================
**foundation**
errors                     :mod:`wcopt.errors`: the exception kinds under WcoptError
_package                   :mod:`wcopt._package`: the version; the old flat import paths (``wcopt.plant``)
files/ (untrusted input)   :mod:`~wcopt.files.untrusted` (bounded YAML/JSON/text),
                           :mod:`~wcopt.files.outdir` (output folders, locks),
                           :mod:`~wcopt.files.codec` (exact float and point encoding)
**model layer**            :mod:`wcopt.model`
model.contract             declarations, Scenario, BatchOutput, check_model (what every model meets)
model.base                 Model: the contract as a base class (fields, parameters, evaluate, prove)
model.evaluate             Narendra theta (eq. 16), decision (eq. 17), isolation (eq. 19)
model.guard                the fence around a model's own code (output, cwd, time limit, threads)
model.describe             what a model declares, as ModelDescription (``wcopt describe``)
**linear analysis**        :mod:`wcopt.linear`
linear.lti                 state space, exact transfer matrices, realizations
linear.plant               the plant as data (named input groups u, d, f, n)
linear.filters             residual filter bank Q(s), realizations, internal form R
linear.model               LinearModel (plant + filter bank + evaluation defaults)
linear.signals             commands and faults as functions of time
linear.simulate            linear closed loop, batched, exact discretization
linear.checks              load checks of a linear model: names, stability, Q(s), command decoupling
linear.adapter             a LinearModel through the model contract
linear.signatures          fault signatures (``wcopt signatures``), one module per phase:
                           linear.signatures.structure (the structure matrix, exact and numeric),
                           linear.signatures.achievable (the AFSM: rows with certified generators),
                           linear.signatures.isolation (strong, unidirectional, weak isolation),
                           linear.signatures.designed (the smallest isolating set of AFSM rows),
                           linear.signatures.compare (reference rows against the AFSM),
                           linear.signatures.analysis (``analyze``: SignatureReport and its text),
                           linear.signatures.algebra (the exact rational helpers they share)
linear.l1bound             proven L1 brackets of the bounds (linear models)
linear.detectability       minimum detectable fault amplitudes (linear)
**kernel (nonlinear)**     :mod:`wcopt.kernel`
kernel.codegen             casadi SX -> numba / numpy source, the kernel cache
kernel.vecmath             vector libm for the lane kernel
kernel.rng                 counter-based normals, keyed (seed, step, channel)
kernel.lanes               the SIMD lane kernel (L scenarios per instruction)
kernel.nonlinear           NonlinearModel, BatchSimulator
kernel.evaluation          wcopt's eq. (16) around a model's functions; their structure checks
kernel.rest                the at-rest check: left alone, the residuals stay at zero
kernel.occupancy           kernel calls and lane occupancy (KernelCalls), counted by every simulator
                           (imports nothing of wcopt: the linear adapter counts with it too)
**signal library**         :mod:`wcopt.library` (used by model files only)
library.symbolic           numbers or casadi symbols, kind codes
library.maneuvers          pitch-rate manoeuvre commands (casadi)
library.turbulence         Dryden turbulence, MIL-F-8785C
library.discrete           exact zero-order-hold residual filters for casadi model files
**loading a model**
model.loader               the one importer of model files: ``load_model`` (linear or nonlinear)
**engine**
spec                       campaign YAML -> frozen pydantic models
scenarios                  campaign -> families, subproblems, designed S-bar columns
budget                     run estimates, time and size limits
optimize                   global optimizers (nlopt, scipy, baselines)
methods.direct             :mod:`wcopt.methods`: batched DIRECT / DIRECT-L on the unit cube (ask/tell)
search                     one subproblem's search: restarts, evaluator, SubproblemResult
store                      the SQLite evaluation store (resume)
runner                     serial, joblib and dask runners
confirm                    confirmation of bounds with fresh noise realizations
evidence                   convergence and noise-coverage evidence of a bound
thresholds                 J^f, J^d, J_th, margins: ThresholdSet
progress                   progress bar and run.log
adaptive.model             an adapted model: columns theta_j - c theta_rho after its residuals
adaptive.choice            the gain of each residual and signal, on the constant search's points
adaptive.synthesis         adaptive thresholds: choice, then worst-case bounds at the chosen gains
adaptive.schedule          scheduled thresholds: a constant one per value of the scheduled fields
adaptive.decide            the thresholds to fly, and the decision (17) / isolation (19) with them
worstcase                  the campaign: expand, search, store, resume, confirm, synthesize
tuning.detection           :mod:`wcopt.tuning`: worst-case detection and isolation times at the thresholds
tuning.pool                the screening pool: scenarios replayed once, bounds estimated for any weights and delay
tuning.front               tuning points, the Pareto front, NSGA-II screening (pymoo), the points to verify
tuning.tune                ``wcopt tune``: baseline, screening, one worst-case campaign per point, tuning.json
tuning.amplitude           minimum detectable fault amplitudes on any model (bisection
                           of the campaign's worst-case J^d searches; ``wcopt detectability CAMPAIGN``)
**files written**          :mod:`wcopt.files`
files.export               thresholds.yaml, figures, atomic writes
files.schemas              JSON schemas of the files wcopt writes
files.runrecord            run.json, subproblems.json, the hashes that tie a run's files
files.migrate              ``wcopt migrate`` (older campaign and thresholds files)
**after a run**            :mod:`wcopt.checks`, :mod:`wcopt.report`
checks.validate            validation with fresh noise (``wcopt validate``)
checks.gate                margin regressions, JUnit (``wcopt gate``)
checks.times               the gate on worst-case detection and isolation times
report.replay              witness replay: theta_j(t) of the witnesses, isolation per family
report.figures             witness theta_j(t) and convergence figures (PNG)
report.adaptive            adaptive witnesses: theta_j(t) against J_th(t); isolation at the flight thresholds
report.html                report.html: the sections, the figures embedded
report.tuning              ``wcopt tune``'s figures (the front, each residual's) and its report.html
report.detectability       report.html's minimum detectable amplitudes: table and figure
**front ends**
api                        the Python API (``wcopt.run``, ``wcopt.write_outputs``, ``wcopt.tune``)
cli.parser                 :mod:`wcopt.cli`: the command line's argparse parser (``build_parser``)
cli.commands               the commands (``wcopt run``, ...), calling the Python API
cli.newcomer               ``wcopt describe`` and ``wcopt new`` (templates: wcopt/templates/, package data)
cli.process                ``main``: exit codes, one line per error, signals, lingering threads
cli.output                 where the CLI's text goes (``--json`` output, the one error line)
cli.__main__               ``python -m wcopt.cli``
=========================  =======================================================================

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

import sys
import types

from wcopt import _package
from wcopt._package import __version__

_package.install()

#: Where each public name lives: imported on first use (PEP 562), so that ``wcopt --help`` and a
#: Ctrl-C at start-up do not wait for numpy, casadi and sympy.
_EXPORTS = {"run": "api", "run_into": "api", "write_outputs": "api", "Declaration": "model.contract", "FaultInput": "model.contract",
            "Kind": "model.contract", "OperatingPoint": "model.contract", "Parameter": "model.contract",
            "Scenario": "model.contract", "read_thresholds": "files.export", "LinearModel": "linear.model", "Model": "model.base",
            "load_model": "model.loader", "Campaign": "spec", "load_campaign": "spec", "ThresholdSet": "thresholds",
            "validate": "checks.validate", "write_report_html": "report.html", "rebuild_from_store": "worstcase",
            "compare_thresholds": "checks.gate", "detectability": "linear.detectability",
            "migrate_campaign": "files.migrate", "migrate_thresholds": "files.migrate",
            "AdaptiveThreshold": "thresholds", "ScheduledThreshold": "thresholds",
            "flight_thresholds": "adaptive.decide", "decide": "adaptive.decide",
            "tune": "api", "detection_times": "tuning.detection", "DetectionTime": "thresholds",
            "minimum_amplitudes": "tuning.amplitude"}


def __getattr__(name: str):
    if name in _EXPORTS:
        import importlib
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'wcopt' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(_EXPORTS))


class _Package(types.ModuleType):
    """The package ``wcopt``: an exported function keeps its name when a module of that name is imported.

    ``wcopt.validate`` and ``wcopt.detectability`` are functions of the API and
    also the old flat paths of their modules (:data:`wcopt._package.MOVED`);
    importing ``wcopt.validate`` as a module binds the module to the
    package's attribute, which would hide the function. The function stays.
    """

    def __setattr__(self, name: str, value) -> None:
        if name in _EXPORTS and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package


__all__ = ["__version__", "run", "run_into", "write_outputs", "load_campaign", "load_model", "read_thresholds",
           "ThresholdSet", "Campaign", "LinearModel", "Model", "Declaration", "Parameter", "Kind", "FaultInput",
           "OperatingPoint", "Scenario", "validate", "write_report_html", "rebuild_from_store", "compare_thresholds",
           "detectability", "migrate_campaign", "migrate_thresholds", "AdaptiveThreshold", "ScheduledThreshold", "flight_thresholds", "decide",
           "tune", "detection_times", "DetectionTime", "minimum_amplitudes"]
