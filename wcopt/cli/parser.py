"""The argument parser of ``wcopt``: subcommands, their options, usage errors as one line."""

from __future__ import annotations

import argparse
import sys

from wcopt._package import __version__
import wcopt.cli.commands as commands
import wcopt.cli.newcomer as newcomer
from wcopt.cli.output import _error

__all__ = ["build_parser"]


class _Parser(argparse.ArgumentParser):
    """argparse, with a usage error as one ``wcopt: error:`` line (exit 2) like every other error."""

    def error(self, message: str):
        _error(f"{self.prog}: {message} (see {self.prog} --help)")     # "wcopt: ..." is not said twice
        raise _UsageExit(2)

    def exit(self, status=0, message=None):
        if message:
            print(message, end="", file=sys.stderr)
        raise _UsageExit(status)


class _UsageExit(SystemExit):
    """argparse's own exit (``--help``, ``--version``, a usage error): passed through main()."""


def _add_worker_options(parser, what: str) -> None:
    """--workers, --backend and --scheduler, as ``run`` and ``validate`` share them."""
    parser.add_argument("--workers", type=int, default=1,
                        help="local worker processes (joblib, or the LocalCluster of "
                             "--backend dask); results do not depend on it")
    parser.add_argument("--backend", choices=["serial", "joblib", "dask"],
                        help=f"where {what} run (default: serial, or joblib with --workers > 1)")
    parser.add_argument("--scheduler", help="dask scheduler address tcp://HOST:PORT (implies --backend dask; "
                                            "default: a LocalCluster of --workers processes)")


class _Once(argparse.Action):
    """An option that may be given once (``simulate`` runs one fault): a second one is a usage error."""

    def __call__(self, parser, namespace, values, option_string=None):
        if getattr(namespace, self.dest, None) is not None:
            parser.error(f"{option_string} given twice (one scenario has one fault)")
        setattr(namespace, self.dest, values)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``wcopt`` command."""
    p = _Parser(prog="wcopt", description="Certified worst-case alarm thresholds for residual filters.")
    p.add_argument("--version", action="version", version=f"wcopt {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    _add_run(sub)
    _add_signatures(sub)
    _add_simulate(sub)
    _add_gate(sub)
    _add_detectability(sub)
    _add_tune(sub)
    _add_validate(sub)
    _add_migrate(sub)
    _add_report(sub)
    _add_describe(sub)
    _add_new(sub)
    return p


def _add_run(sub) -> None:
    """``wcopt run``."""
    r = sub.add_parser("run", help="run a threshold campaign", description="Compute J^f, J^d, thresholds and margins.")
    r.add_argument("campaign", help="campaign YAML file")
    r.add_argument("--out", help="output folder (default: out/<campaign name>)")
    r.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    r.add_argument("--quiet", action="store_true", help="no progress messages")
    r.add_argument("--strict", action="store_true", help="exit 1 when a residual has no threshold")
    r.add_argument("--no-report", action="store_true", help="skip report.html (it replays every witness)")
    r.add_argument("--max-simulations", type=float, default=None, metavar="N",
                   help="refuse a campaign that may need more simulations (default 20,000,000)")
    _add_worker_options(r, "families")
    r.add_argument("--quick", action="store_true",
                   help="a small version (budget <= 12 per subproblem, no restarts)")
    r.add_argument("--no-proof", action="store_true",
                   help="skip the proven bracket of a linear model (recorded as \"not attempted\"; any model)")
    r.set_defaults(func=commands._cmd_run)


def _add_tune(sub) -> None:
    """``wcopt tune``."""
    t = sub.add_parser("tune", help="tune alpha, beta, gamma and the delay: margin against detection time",
                       description="The Pareto front of the smallest normalized margin against the worst-case "
                                   "detection (or isolation: tuning.objectives) time over the campaign's tuning "
                                   "ranges; each point verified by a worst-case campaign of its own, in "
                                   "OUT/points/pNN. Writes OUT/tuning.json, OUT/report.html and, when a point "
                                   "improves on the campaign's own settings, OUT/tuned.yaml (`wcopt run` "
                                   "reproduces it). The same command resumes a stopped tuning.")
    t.add_argument("campaign", help="campaign YAML file with a tuning section")
    t.add_argument("--out", help="output folder (default: out/<campaign name>-tune)")
    t.add_argument("--json", action="store_true", help="print tuning.json's summary on stdout")
    t.add_argument("--quiet", action="store_true", help="no progress messages")
    t.add_argument("--quick", action="store_true", help="each point's campaign as wcopt run --quick")
    _add_worker_options(t, "each point's families")
    t.set_defaults(func=commands._cmd_tune)


def _add_signatures(sub) -> None:
    """``wcopt signatures``."""
    g = sub.add_parser("signatures", help="fault-signature analysis of a model",
                       description="Structure matrix, AFSM with generators, isolation and designed matrix.")
    g.add_argument("model", help="model file, path.py[:function]")
    g.add_argument("--json", action="store_true", help="print one JSON object")
    g.set_defaults(func=commands._cmd_signatures)


def _add_simulate(sub) -> None:
    """``wcopt simulate``."""
    s = sub.add_parser("simulate", help="simulate one scenario", description="Simulate one scenario and isolate.")
    s.add_argument("model", help="model file, path.py[:function]")
    s.add_argument("--witness", help="replay a witness: THRESHOLDS.yaml:RESIDUAL:false|detect")
    s.add_argument("--parameter", action="append", metavar="NAME=VALUE",
                   help="a declared uncertain parameter (repeatable; default: nominal)")
    s.add_argument("--operating-point", metavar="FIELD=VALUE,...", help="operating-point fields the model declares")
    s.add_argument("--maneuver", metavar="kind=KIND,NAME=VALUE,...", help="a manoeuvre (command) the model declares")
    s.add_argument("--fault", action=_Once, metavar="fault=NAME,kind=KIND,NAME=VALUE,...[,sign=-1]",
                   help="a fault the model declares, e.g. fault=fs1,kind=bias,amplitude=5,onset_s=5")
    s.add_argument("--window", default="1,10", metavar="DELAY,LENGTH",
                   help="detection window after the fault onset [s] (default 1,10)")
    s.add_argument("--duration", type=float, default=20.0, help="horizon [s]")
    s.add_argument("--noise-scale", type=float, default=0.0, help="multiplier of the model's sensor noise")
    s.add_argument("--seed", type=int, default=1, help="noise seed")
    s.add_argument("--thresholds", help="thresholds.yaml or comma-separated J_th (default: the model's)")
    s.add_argument("--plot", help="write r_j and theta_j vs J_th to this PNG")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.set_defaults(func=commands._cmd_simulate)


def _add_gate(sub) -> None:
    """``wcopt gate``."""
    q = sub.add_parser("gate", help="fail CI when a margin regressed against a baseline",
                       description="Compare per residual the margin J^d - J^f of NEW against a baseline. "
                                   "Exit 0: no regression; 1: a margin shrank beyond the tolerance, a residual "
                                   "became infeasible or went missing (or, with --require-converged, a bound "
                                   "did not converge); 2: bad input.")
    q.add_argument("new", metavar="NEW.yaml", help="thresholds.yaml to check")
    q.add_argument("--baseline", required=True, metavar="OLD.yaml", help="baseline thresholds.yaml")
    q.add_argument("--tolerance", default="0", metavar="X",
                   help="allowed shrink of a margin, in the residual's unit (default 0)")
    q.add_argument("--relative", action="store_true", help="the tolerance is a fraction of |old margin|")
    q.add_argument("--allow", action="append", default=[], metavar="CHANGE",
                   help="a difference between the files that only warns: campaign, model, units or residuals "
                        "(repeat or comma-separate); without it, each fails the gate")
    q.add_argument("--require-converged", action="store_true",
                   help="also fail a residual whose J^f or J^d search did not converge (thresholds.yaml evidence)")
    q.add_argument("--junit", metavar="FILE", help="write JUnit XML to FILE")
    q.add_argument("--json", action="store_true", help="print one JSON object")
    q.add_argument("--time-tolerance", default=0.0, metavar="S",
                   help="allowed growth of a worst-case detection or isolation time [s] (default 0; compared "
                        "when NEW has detection times)")
    q.set_defaults(func=commands._cmd_gate)


def _add_detectability(sub) -> None:
    """``wcopt detectability``."""
    d = sub.add_parser("detectability", help="minimum detectable fault amplitudes (a campaign, or a linear model)",
                       description="For a campaign (CAMPAIGN.yaml, any model): per fault and residual that must "
                                   "detect it, the smallest fault amplitude whose worst-case J^d over the "
                                   "campaign's scenarios reaches J_th (bisection of worst-case searches; writes "
                                   "DIR/detectability.json and .png). For a linear model file (MODEL.py): the "
                                   "smallest constant-fault amplitude that fires each residual (J_th / sup theta "
                                   "of the unit fault, transients included), and the amplitude range in which "
                                   "each fault is isolated as itself.")
    d.add_argument("model", metavar="CAMPAIGN.yaml|MODEL.py",
                   help="a campaign file (.yaml, .yml), or a linear model file, path.py[:function]")
    d.add_argument("--thresholds", help="thresholds.yaml (a campaign: of a finished run; default DIR/thresholds.yaml)"
                                        " or, for a model file, comma-separated J_th (default: the model's)")
    d.add_argument("--out", metavar="DIR", help="a campaign: where detectability.json and .png go (default: the "
                                                "thresholds file's folder)")
    d.add_argument("--faults", metavar="NAME[,NAME]", help="a campaign: only these faults (default: all)")
    d.add_argument("--rtol", type=float, default=0.005,
                   help="a campaign: relative width of the amplitude bracket (default 0.005)")
    d.add_argument("--scan", type=int, default=0, metavar="N",
                   help="a campaign: also try N amplitudes below the campaign's (a monotonicity check)")
    d.add_argument("--quick", action="store_true", help="a campaign: quick search settings (a smoke test)")
    d.add_argument("--scale", action="append", metavar="NAME=FACTOR[,NAME=FACTOR]",
                   help="a model file: a set of plant-parameter scale factors to cover; repeat for several (the "
                        "worst is kept; default: the nominal plant)")
    d.add_argument("--duration", type=float, default=None, help="a model file: horizon [s] (default 40)")
    d.add_argument("--json", action="store_true", help="print one JSON object")
    d.set_defaults(func=commands._cmd_detectability)


def _add_validate(sub) -> None:
    """``wcopt validate``."""
    v = sub.add_parser("validate", help="Monte Carlo validation of a finished run, with a stated certificate",
                       description="Draw N >= ln(1/beta)/ln(1/(1-epsilon)) i.i.d. scenarios (families in equal "
                                   "shares, variables uniform, fresh noise), count bound and threshold crossings "
                                   "per residual, and state what holds with confidence 1 - beta. Exit 1 when a "
                                   "scenario crosses J_th.")
    v.add_argument("outdir", metavar="OUTDIR", help="output folder of a finished `wcopt run`")
    v.add_argument("--campaign", metavar="FILE", help="the run's campaign file (default: the one OUTDIR/run.json records, if "
                                      "you ran it on this machine; wcopt imports no model that only a folder "
                                      "names)")
    v.add_argument("--epsilon", type=float, default=1e-3, help="target crossing probability (default 1e-3)")
    v.add_argument("--beta", type=float, default=1e-6, help="risk of the statement (default 1e-6)")
    v.add_argument("--seed", type=int, default=1, help="seed of the draws (default 1)")
    _add_worker_options(v, "batches")
    v.add_argument("--quiet", action="store_true", help="no progress messages")
    v.add_argument("--json", action="store_true", help="print one JSON object")
    v.set_defaults(func=commands._cmd_validate)


def _add_migrate(sub) -> None:
    """``wcopt migrate``."""
    m = sub.add_parser("migrate", help="rewrite a version-1 campaign in schema 2, or a thresholds.yaml in schema 3",
                       description="Print (or write) a version-1 campaign in schema version 2, or a thresholds.yaml "
                                   "of schema 1 or 2 in schema 3 (the same thresholds; schema 3 may add adaptive and "
                                   "scheduled ones); what changes in meaning is said on stderr.")
    m.add_argument("campaign", help="version-1 campaign YAML file, or a thresholds.yaml")
    m.add_argument("--out", help="write here instead of standard output")
    m.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    m.set_defaults(func=commands._cmd_migrate)


def _add_report(sub) -> None:
    """``wcopt report``."""
    h = sub.add_parser("report", help="rebuild report.html and its PNGs from a run's output folder",
                       description="Write OUTDIR/report.html (self-contained) and margins.png, witness_theta.png "
                                   "and convergence.png. For a run whose thresholds.yaml or "
                                   "subproblems.json is missing, first rebuild them from store.sqlite "
                                   "(no simulation; a run that has not finished is refused).")
    h.add_argument("outdir", metavar="OUTDIR", help="output folder of `wcopt run`")
    h.add_argument("--campaign", metavar="FILE", help="the run's campaign file: its model replays the witnesses and, when "
                                      "thresholds.yaml or subproblems.json is missing, it rebuilds them from "
                                      "the store (default: the campaign OUTDIR/run.json records, if you ran it "
                                      "on this machine; wcopt imports no model that only a folder names)")
    h.set_defaults(func=commands._cmd_report)


def _add_describe(sub) -> None:
    """``wcopt describe``."""
    d = sub.add_parser("describe", help="what a model declares: parameters, kinds, faults, residuals, S-bar",
                       description="Print what a model declares, with units, nominal values and bounds: its "
                                   "parameters, operating-point fields, manoeuvre and fault kinds with their "
                                   "parameters (\"required\": a campaign must give it), faults, residuals, "
                                   "S-bar with its legend, sample time, and for a linear model whether the L1 "
                                   "proof applies (plant matrices multi-affine in its parameters).")
    d.add_argument("model", help="model file, path.py[:function]")
    d.add_argument("--json", action="store_true", help="print one JSON object")
    d.set_defaults(func=newcomer._cmd_describe)


def _add_new(sub) -> None:
    """``wcopt new``."""
    n = sub.add_parser("new", help="write a small model and a campaign that runs as it is",
                       description="Write DIR/NAME.py (a small, complete, commented model) and DIR/NAME.yaml "
                                   "(a campaign for it that runs in seconds), to edit into your own.")
    n.add_argument("name", metavar="NAME", help="model name (a Python identifier): the files' stem")
    kind = n.add_mutually_exclusive_group(required=True)
    kind.add_argument("--linear", action="store_true",
                      help="a LinearModel: a DC-motor speed loop with three parity residuals")
    kind.add_argument("--nonlinear", action="store_true",
                      help="a NonlinearModel (casadi): a level-controlled tank with a saturated pump")
    n.add_argument("--out", default=".", metavar="DIR", help="folder to write into (default: the current one)")
    n.add_argument("--force", action="store_true", help="overwrite NAME.py and NAME.yaml if they exist")
    n.set_defaults(func=newcomer._cmd_new)
