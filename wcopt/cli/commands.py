"""Command line: ``wcopt run | signatures | simulate | gate | detectability | validate | migrate | report``.

Exit codes: 0 success; 1 the command ran and its check failed (``run --strict``
found a residual without a threshold, ``gate`` a margin regression, ``simulate
--witness`` a replay that is not bit-identical, ``validate`` a scenario that
crosses J_th); 2 bad input or a failed run
(one line on stderr naming the file and the field, the scenario or the
scheduler, never a traceback); 130 interrupted (128 + the signal for SIGTERM, SIGHUP).
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import io
import json
import math
import os
import re
import signal
import sys
import threading
from pathlib import Path

from wcopt._package import __version__
from wcopt.errors import WcoptError, SpecError

__all__ = ["main", "build_parser"]


# ------------------------------------------------------------------ run
#: Where ``--json`` output goes: the standard output main() was called with (everything else that
#: prints meanwhile, a model's own text included, goes to stderr).
_JSON_OUT: list = []


def _emit_json(data) -> None:
    """Print ``data`` as strict JSON on the command's standard output."""
    from wcopt.files.export import strict_json
    print(json.dumps(strict_json(data), indent=1, allow_nan=False), file=_JSON_OUT[-1] if _JSON_OUT else sys.stdout)


def _print_evidence(ts) -> None:
    """Unconverged bounds, and the proven brackets [found, proven] with their widths, under the table."""
    for r in ts.residuals:
        for side, value, ev in (("J^f", r.j_false, r.evidence_false), ("J^d", r.j_detect, r.evidence_detect)):
            if ev is None:
                continue
            br = ev.bracket(value)
            if br:
                lo, hi = sorted(br[:2])
                print(f"{r.residual:8} {side} bracket [{lo:.6g}, {hi:.6g}] {r.unit}, width {100 * br[2]:.3g} % "
                      f"({'found, proven' if side == 'J^f' else 'proven, found'})")
            if not ev.convergence.converged:
                print(f"{r.residual:8} {side} not converged: {ev.convergence.reason}")


def _cmd_run(args) -> int:
    from wcopt.api import write_outputs
    from wcopt.files.outdir import writer
    from wcopt.progress import Progress
    from wcopt.spec import load_campaign
    from wcopt.runner import check_backend
    from wcopt.worstcase import run_worstcase

    campaign = load_campaign(args.campaign)
    check_backend(args.workers, args.backend, args.scheduler)   # before anything is written
    shown = Path(args.out) if args.out else Path("out") / (campaign.name + ("-quick" if args.quick else ""))
    out = Path(os.path.abspath(shown))     # fixed before the model's code runs, whatever folder it moves to
    with writer(out):    # one writer per output folder
        prog = Progress(quiet=args.quiet or args.json, log_path=out / "run.log")
        try:
            ts = run_worstcase(campaign, args.campaign, out, quick=args.quick, progress=prog, workers=args.workers,
                               backend=args.backend, scheduler=args.scheduler, max_simulations=args.max_simulations)
        finally:
            prog.close()
        written = write_outputs(ts, out, not args.no_report, args.campaign)
    written = [shown / p.relative_to(out) if p.is_relative_to(out) else p for p in written]
    out, yml = shown, shown / "thresholds.yaml"
    if args.json:
        from wcopt.files.export import strict_json
        _emit_json(strict_json({
            "out": str(out), "thresholds_file": str(yml), "files": [str(p) for p in written],
            "all_feasible": ts.all_feasible,
            "residuals": {r.residual: {k: v for k, v in r.to_dict().items() if not k.startswith("witness")}
                          for r in ts.residuals},
        }))
    else:
        print(f"{'residual':8} {'unit':5} {'J^f':>10} {'J^d':>10} {'J_th':>10} {'margin':>10}  feasible")
        for r in ts.residuals:
            print(f"{r.residual:8} {r.unit:5} {r.j_false:10.4g} {r.j_detect:10.4g} {r.threshold:10.4g} "
                  f"{r.margin:10.4g}  {'yes' if r.feasible else 'NO: ' + r.note}")
        _print_evidence(ts)
        print("wrote " + ", ".join(str(p) for p in written))
    return 1 if (args.strict and not ts.all_feasible) else 0


# ------------------------------------------------------------------ signatures
def _cmd_signatures(args) -> int:
    from wcopt.model.loader import load_linear_model
    from wcopt.linear.signatures import analyze

    report = analyze(load_linear_model(args.model, command="wcopt signatures"))
    if args.json:
        _emit_json(report.to_dict())
    else:
        print(report.format_text())
    return 0


# ------------------------------------------------------------------ simulate
def _pairs(text: str, flag: str) -> dict:
    """``"k=v,k2=v2"`` -> dict, numbers as float, the rest as strings."""
    out = {}
    items = [t.strip() for t in (text or "").split(",")]
    if text is not None and not any(items):
        raise SpecError(f"{flag} {text!r}: expected NAME=VALUE[,NAME=VALUE...]")
    for item in filter(None, items):
        key, eq, val = item.partition("=")
        if not eq or not key:
            raise SpecError(f"{flag} {text!r}: expected NAME=VALUE[,NAME=VALUE...]")
        if key in out:
            raise SpecError(f"{flag} {text!r}: {key} is given twice")
        try:
            out[key] = float(val) if "_" not in val else val      # float() would read 1_0 as 10
        except ValueError:
            out[key] = val
        if isinstance(out[key], float) and not math.isfinite(out[key]):
            raise SpecError(f"{flag} {key}={val}: must be finite")
    return out


def _validated(cls, data, label: str):
    """``cls.model_validate(data)``, a failure as one line naming the flag and the field."""
    from pydantic import ValidationError
    try:
        return cls.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        field = ".".join(str(x) for x in err["loc"] if x != "values")
        raise SpecError(f"{label}: {field + ': ' if field else ''}{err['msg'].removeprefix('Value error, ')}") from None


def _window(text: str) -> tuple[float, float]:
    try:
        delay, length = (float(x) for x in text.split(","))
    except ValueError:
        raise SpecError(f"--window {text!r}: expected DELAY,LENGTH in s, e.g. 1,10") from None
    if not (math.isfinite(delay) and math.isfinite(length) and delay >= 0 and length > 0):
        raise SpecError(f"--window {text!r}: need a finite DELAY >= 0 and LENGTH > 0")
    return delay, length


def _adhoc_scenario(args, model):
    """The scenario that ``simulate``'s flags name, checked against the model's declaration."""
    from wcopt.model.contract import Scenario
    from wcopt.scenarios import onset_parameter, point_parameters
    from wcopt.spec import FaultFamily, Maneuver, OperatingPointCell, Value
    params = {}
    for text in args.parameter or ():
        for k, v in _pairs(text, "--parameter").items():
            params[k] = _validated(Value, v, f"--parameter {k}={v!r}")
    mv = _validated(Maneuver, _pairs(args.maneuver, "--maneuver"), f"--maneuver {args.maneuver!r}") \
        if args.maneuver is not None else None
    flt, sign = None, 1.0
    if args.fault is not None:
        fd = _pairs(args.fault, "--fault")
        sign = fd.pop("sign", 1.0)
        if sign not in (1.0, -1.0):
            raise SpecError(f"--fault {args.fault!r}: sign must be 1 or -1, got {sign!r}")
        flt = _validated(FaultFamily, fd, f"--fault {args.fault!r}")
    op = _validated(OperatingPointCell, {"name": "cli", **_pairs(args.operating_point, "--operating-point")},
                    f"--operating-point {args.operating_point!r}") if args.operating_point is not None else None
    kernel = point_parameters(model, params, mv, flt, op, sign)
    kernel.update(noise_scale=args.noise_scale)
    window = (math.nan, math.nan)
    delay, length = _window(args.window)           # checked even when no fault uses it
    if flt is not None:
        t0 = kernel.get(onset_parameter(model, flt), model.param_defaults[onset_parameter(model, flt)])
        window = (t0 + delay, t0 + delay + length)
    if not 0 <= args.seed < 2**63:
        raise SpecError(f"--seed {args.seed}: must be an integer in [0, 2**63)")
    return Scenario(tuple(sorted(kernel.items())), args.seed, args.duration, window)


def _thresholds_arg(value, n: int, default, names=None, units=None, weights=None) -> tuple:
    """J_th from a thresholds.yaml (checked against the model) or comma-separated numbers."""
    if value is None:
        return tuple(default)
    p = Path(value)
    if p.suffix in (".yaml", ".yml"):
        from wcopt.files.export import read_thresholds
        ts = read_thresholds(p)
        th = ts.thresholds
        got = [(r.residual, r.unit) for r in ts.residuals]
        if names is not None and [g[0] for g in got] != list(names):
            raise SpecError(f"--thresholds {p}: its residuals {[g[0] for g in got]} are not this model's "
                            f"{list(names)}")
        if units is not None and [g[1] for g in got] != list(units):
            raise SpecError(f"--thresholds {p}: its residual units {[g[1] for g in got]} are not this model's "
                            f"{list(units)}")
        ev = (ts.provenance or {}).get("evaluation") or {}
        if weights is not None and ev and tuple(float(ev.get(k, math.nan)) for k in ("alpha", "beta", "gamma")) \
                != tuple(float(w) for w in weights):
            raise SpecError(f"--thresholds {p}: computed for alpha, beta, gamma = "
                            f"{ev.get('alpha')}, {ev.get('beta')}, {ev.get('gamma')}, not this model's "
                            f"{', '.join(f'{w:g}' for w in weights)}: its J_th do not apply")
    else:
        try:
            th = tuple(float(x) for x in value.split(","))
        except ValueError:
            raise SpecError(f"--thresholds {value!r}: expected a YAML file or comma-separated numbers") from None
    if len(th) != n or not all(math.isfinite(x) and x > 0 for x in th):    # theta >= 0: J_th <= 0 fires at t = 0
        raise SpecError(f"--thresholds: need {n} finite positive values, got {list(th)}")
    return tuple(th)


def _witness_scenario(ref: str):
    """``FILE.yaml:RESIDUAL:false|detect`` -> (scenario, provenance)."""
    from wcopt.files.export import read_thresholds
    parts = ref.rsplit(":", 2)
    if len(parts) != 3 or parts[2] not in ("false", "detect"):
        raise SpecError(f"--witness {ref!r}: expected FILE.yaml:RESIDUAL:false|detect")
    from wcopt.files.runrecord import check_in_folder
    check_in_folder(parts[0])          # a run folder's thresholds.yaml must be that run's
    ts = read_thresholds(parts[0])
    try:
        res = ts.residual(parts[1])
    except KeyError as exc:
        raise SpecError(f"--witness {ref!r}: {parts[0]}: {exc.args[0]}") from None
    w = res.witness_false if parts[2] == "false" else res.witness_detect
    if w is None:
        raise SpecError(f"--witness {ref!r}: {_witness_field(ref)}: none (no fault to detect)")
    return w, ts


def _witness_field(ref: str) -> str:
    """``FILE: residuals.RESIDUAL.witness_SIDE`` of a ``--witness FILE:RESIDUAL:SIDE``."""
    path, name, side = ref.rsplit(":", 2)
    return f"{path}: residuals.{name}.witness_{side}"


@contextlib.contextmanager
def _naming_witness(ref: str | None):
    """An error while a witness is checked or replayed names its thresholds file and field (none without one)."""
    try:
        yield
    except WcoptError as exc:
        text = str(exc)
        if ref is None or text.startswith(ref.rsplit(":", 2)[0]):
            raise
        text = re.sub(r"^scenario 0: ", "", text)         # the one scenario of the batch
        raise type(exc)(f"{_witness_field(ref)}.scenario: {text}") from None


def _check_witness_model(ref: str, ts, thresholds: str = "") -> None:
    """Refuse to replay a witness on a model other than the run's (by the hash of its files)."""
    from wcopt.model.loader import bundle_sha, model_bundle, parse_model_ref
    recorded = ts.provenance.get("model", {}).get("sha256")
    path, _ = parse_model_ref(ref)
    if recorded and path.is_file() and bundle_sha(model_bundle(path)) != recorded:
        raise SpecError(f"{path}: not the model of this witness (its files hash to another value than the "
                        f"{str(recorded)[:12]} recorded in the thresholds file {thresholds}): a replay would not "
                        "be the run's")


def _cmd_simulate(args) -> int:
    import numpy as np
    from wcopt.model.evaluate import isolate
    from wcopt.model.loader import load_model

    model = load_model(args.model)
    witness = None
    S = np.array(model.designed)
    if args.witness:
        witness, ts = _witness_scenario(args.witness)
        _check_witness_model(args.model, ts, args.witness.rsplit(":", 2)[0])
        if args.witness.rsplit(":", 2)[1] not in model.residuals:     # a file without a model hash
            raise SpecError(f"{_witness_field(args.witness)}: not a residual of {args.model} (it has "
                            f"{', '.join(model.residuals)})")
        scenario, S = witness.scenario, np.array(ts.designed)   # isolate with the campaign's S-bar
        th = ts.thresholds if all(math.isfinite(x) for x in ts.thresholds) else model.thresholds
    else:
        scenario = _adhoc_scenario(args, model)
        th = _thresholds_arg(args.thresholds, len(model.residuals), model.thresholds, model.residuals,
                             model.residual_units)
    from wcopt.budget import check_trace_memory
    with _naming_witness(args.witness):
        check_trace_memory(scenario.duration_s, model.frame_s, 3 * len(model.residuals) + 8,
                           flag="duration_s" if witness is not None else "--duration")
        out = model.simulator().run(model.parameters([dict(scenario.parameters)]), [scenario.seed],
                                    scenario.duration_s, window_s=[list(scenario.window_s)], thresholds=th,
                                    traces=True)
    fired_mask = np.isfinite(out.first_fire_s[0])
    names = model.residuals
    res = {
        "scenario": scenario.to_dict(),
        "fired": [n for n, f in zip(names, fired_mask) if f],
        "isolated": isolate(fired_mask, S, model.faults),
        "detection_time_s": None if math.isnan(out.detection_time_s[0]) else float(out.detection_time_s[0]),
        "theta_max": dict(zip(names, map(float, out.sup[0]))),
        "theta_window_min": dict(zip(names, map(float, out.window_min[0]))),
        "theta_final": dict(zip(names, map(float, out.theta[0, :, -1]))),
        "r_final": dict(zip(names, map(float, out.r[0, :, -1]))),
        "r_max_abs": dict(zip(names, map(float, np.abs(out.r[0]).max(axis=1)))),
        "stall_count": int(out.stall_count[0]),
        "diverged": bool(out.diverged[0]),
        "thresholds": dict(zip(names, map(float, th))),
    }
    if args.plot:
        _plot_simulation(out, th, names, model.residual_units, args.plot)
    same = True
    if witness is not None:
        name, kind = args.witness.rsplit(":", 2)[1:]
        j = names.index(name)
        got = float(out.sup[0, j] if kind == "false" else out.window_min[0, j])
        same = got == witness.value
        res["witness"] = {"family": witness.family, "value": witness.value, "time_s": witness.time_s,
                          "replayed": got, "identical": same}
    if res["diverged"]:
        from wcopt.errors import SimulationError
        with _naming_witness(args.witness):
            raise SimulationError(f"the simulation diverged (a state left the model's envelope): scenario "
                                  f"{scenario.describe()}")
    if args.json:
        _emit_json(res)
        return 0 if same else 1
    print(f"scenario: {scenario.describe()}")
    print(f"fired: {', '.join(res['fired']) or '(none)'}; isolated: {res['isolated']}; "
          f"stalls {res['stall_count']}" + ("; DIVERGED" if res["diverged"] else ""))
    print(f"{'residual':8} {'max|r|':>10} {'max theta':>10} {'J_th':>8}")
    for j, rname in enumerate(names):
        print(f"{rname:8} {res['r_max_abs'][rname]:10.4g} {out.sup[0, j]:10.4g} {th[j]:8.4g}"
              + ("  fired" if rname in res["fired"] else ""))
    if witness is not None:
        print(f"{name}: replayed {'sup theta' if kind == 'false' else 'window minimum'} = {got:.10g}, witness "
              f"value = {witness.value:.10g} ({'identical' if same else 'DIFFERENT'}; {witness.family})")
    return 0 if same else 1


def _plot_simulation(out, thresholds, residuals, units, path) -> None:
    from matplotlib.figure import Figure
    from wcopt.files.export import save_figure

    n = len(residuals)
    fig = Figure(figsize=(9, 1.5 * n + 0.8))
    axes = fig.subplots(n, 2, sharex=True, squeeze=False)
    for j, name in enumerate(residuals):
        axes[j, 0].plot(out.t, out.r[0, j], lw=1)
        axes[j, 0].set_ylabel(f"{name} [{units[j]}]")
        axes[j, 1].plot(out.t, out.theta[0, j], lw=1, label="theta")
        axes[j, 1].axhline(thresholds[j], color="tab:red", ls="--", lw=1, label="J_th")
        axes[j, 1].set_ylabel(f"theta {name}")
    axes[0, 0].set_title("residual r_j")
    axes[0, 1].set_title("theta_j vs J_th")
    axes[0, 1].legend(fontsize=7, loc="upper left")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.tight_layout()
    save_figure(fig, path)


# ------------------------------------------------------------------ gate
def _cmd_gate(args) -> int:
    import time

    from wcopt.checks.gate import check_allowed, check_tolerance, compare_thresholds, format_gate, junit_xml, load_thresholds

    t0 = time.perf_counter()
    tolerance = check_tolerance(args.tolerance)
    check_allowed(args.allow)
    if args.junit and any(Path(args.junit).resolve() == Path(f).resolve() for f in (args.new, args.baseline)):
        raise SpecError(f"--junit {args.junit}: is one of the thresholds files compared; give another file")
    old = load_thresholds(args.baseline)
    new = load_thresholds(args.new)
    report = compare_thresholds(new, old, tolerance, args.relative, args.require_converged, args.allow)
    if args.junit:
        from wcopt.files.outdir import write_text_atomic
        write_text_atomic(Path(args.junit), junit_xml(report, time.perf_counter() - t0))
    if args.json:
        d = {"new_file": str(args.new), "baseline_file": str(args.baseline), **report.to_dict()}
        _emit_json(d)
    else:
        print(format_gate(report), end="")
    return 0 if report.passed else 1


# ------------------------------------------------------------------ report
def _cmd_report(args) -> int:
    from wcopt.files.outdir import writer

    out = Path(args.outdir)
    with writer(out, create=False):    # not while a run or a validation writes there
        return _rebuild_report(out, args.campaign)


def _rebuild_report(out: Path, campaign) -> int:
    from wcopt.report.html import write_report_html

    if not (out / "thresholds.yaml").is_file() or (
            (out / "store.sqlite").is_file() and not (out / "subproblems.json").is_file()):
        if not (out / "store.sqlite").is_file():
            raise SpecError(f"{out}: no thresholds.yaml and no store.sqlite here (give the output folder of "
                            f"`wcopt run`)")
        from wcopt.files.export import format_report, plot_margins, write_text_atomic, write_thresholds
        from wcopt.worstcase import rebuild_from_store
        ts = rebuild_from_store(out, campaign)
        write_thresholds(ts, out / "thresholds.yaml")
        write_text_atomic(out / "report.md", format_report(ts))
        plot_margins(ts, out / "margins.png")
        print(f"rebuilt {out / 'thresholds.yaml'}, {out / 'subproblems.json'} and {out / 'report.md'} "
              f"from {out / 'store.sqlite'}")
    path = write_report_html(out, campaign)
    print(f"wrote {path}")
    from wcopt.files.runrecord import campaign_of
    try:
        campaign_of(out, campaign)
    except SpecError as exc:      # the report says so too; a terminal user should not have to open it to learn
        from wcopt.files.untrusted import printable
        print(f"wcopt: note: the witnesses were not replayed: {printable(exc)}", file=sys.stderr)
    return 0


# ------------------------------------------------------------------ detectability
def _cmd_detectability(args) -> int:
    from wcopt.linear.detectability import detectability
    from wcopt.model.loader import load_linear_model

    model = load_linear_model(args.model, command="wcopt detectability")
    thresholds = _thresholds_arg(args.thresholds, len(model.thresholds), model.thresholds,
                                 model.filter_bank().residuals, model.residual_units,
                                 (model.alpha, model.beta, model.gamma))
    from wcopt.budget import check_trace_memory
    check_trace_memory(args.duration, model.sample_time_s, 4 * len(model.thresholds) + 8)
    variants = [_pairs(v, "--scale") for v in args.scale or ()] or [{}]
    for var in variants:
        if any(isinstance(x, str) for x in var.values()):
            raise SpecError(f"--scale {var}: expected NAME=FACTOR with a number")
    try:
        d = detectability(model, thresholds, variants=variants, duration_s=args.duration)
    except WcoptError as exc:       # a plant that the scale factors make non-finite: name the flag
        if not args.scale or str(exc).startswith("--scale"):
            raise
        raise SpecError(f"--scale {' '.join(args.scale)}: {exc}") from None
    if args.json:
        from wcopt.files.export import strict_json
        _emit_json(strict_json(d.to_dict()))
    else:
        print(d.format(), end="")
    return 0


# ------------------------------------------------------------------ validate
def _cmd_validate(args) -> int:
    from wcopt.files.export import strict_json
    from wcopt.checks.validate import validate

    v = validate(args.outdir, args.epsilon, args.beta, args.seed,
                 progress=lambda m: None if (args.quiet or args.json) else print(f"wcopt: {m}", file=sys.stderr),
                 workers=args.workers, backend=args.backend, scheduler=args.scheduler, campaign=args.campaign)
    if args.json:
        _emit_json(strict_json(v.to_dict()))
        return 1 if v.crossings else 0
    print(f"{'residual':8} {'unit':6} {'J^f':>10} {'max θ':>10} {'>J^f':>5} {'≥J_th':>5}   "
          f"{'J^d':>10} {'min θ':>10} {'<J^d':>5} {'<J_th':>5}")
    for r in v.residuals:
        print(f"{r.residual:8} {r.unit:6} {r.j_false:10.4g} {r.max_false:10.4g} {r.above_j_false:5d} "
              f"{r.false_alarms:5d}   {r.j_detect:10.4g} {r.min_detect:10.4g} {r.below_j_detect:5d} {r.missed:5d}")
    print(v.statement)
    if v.committed:
        print(f"{v.committed} scenarios beyond a bound were committed to the store: `wcopt run` on this folder "
              f"now includes them in J^f and J^d")
    return 1 if v.crossings else 0


# ------------------------------------------------------------------ migrate
def _cmd_migrate(args) -> int:
    from wcopt.files.migrate import migrate_campaign

    from wcopt.files.outdir import write_text_atomic
    from wcopt.files.untrusted import printable
    from wcopt.files.outdir import check_output
    out = Path(args.out) if args.out else None
    if out is not None:
        check_output(out, "--out")      # --force replaces a regular file only: never a link, FIFO or device
    if out is not None and (out.resolve() == Path(args.campaign).resolve() or (out.exists() and not args.force)):
        raise SpecError(f"--out {out}: exists (or is the input); give another file or --force")
    if out is not None and not out.parent.is_dir():
        raise SpecError(f"--out {out}: folder {out.parent} does not exist")
    text, notes = migrate_campaign(args.campaign, out.parent if out else None)
    if out is not None:
        write_text_atomic(out, text)      # before the notes: an error stays one line
    for note in notes:
        print(f"wcopt: note: {printable(note)}", file=sys.stderr)
    if out is None:
        print(text, end="")
        return 0
    print(f"wrote {out}")
    return 0


# ------------------------------------------------------------------ parser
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
    r.set_defaults(func=_cmd_run)

    g = sub.add_parser("signatures", help="fault-signature analysis of a model",
                       description="Structure matrix, AFSM with generators, isolation and designed matrix.")
    g.add_argument("model", help="model file, path.py[:function]")
    g.add_argument("--json", action="store_true", help="print one JSON object")
    g.set_defaults(func=_cmd_signatures)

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
    s.set_defaults(func=_cmd_simulate)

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
    q.set_defaults(func=_cmd_gate)

    d = sub.add_parser("detectability", help="minimum detectable and isolable constant-fault amplitudes",
                       description="For a linear model: the smallest constant-fault amplitude that fires each "
                                   "residual (J_th / sup theta of the unit fault, transients included), and the "
                                   "amplitude range in which each fault is isolated as itself.")
    d.add_argument("model", help="linear model file, path.py[:function]")
    d.add_argument("--thresholds", help="thresholds.yaml or comma-separated J_th (default: the model's)")
    d.add_argument("--scale", action="append", metavar="NAME=FACTOR[,NAME=FACTOR]",
                   help="a set of plant-parameter scale factors to cover; repeat for several (the worst is "
                        "kept; default: the nominal plant)")
    d.add_argument("--duration", type=float, default=40.0, help="horizon [s] (default 40)")
    d.add_argument("--json", action="store_true", help="print one JSON object")
    d.set_defaults(func=_cmd_detectability)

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
    v.set_defaults(func=_cmd_validate)

    m = sub.add_parser("migrate", help="rewrite a version-1 campaign file in schema version 2",
                       description="Print (or write) a version-1 campaign in schema version 2; what changes in "
                                   "meaning (scale factors made absolute, the grid search) is said on stderr.")
    m.add_argument("campaign", help="version-1 campaign YAML file")
    m.add_argument("--out", help="write here instead of standard output")
    m.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    m.set_defaults(func=_cmd_migrate)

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
    h.set_defaults(func=_cmd_report)
    return p


def main(argv=None) -> int:
    """Entry point; returns the exit code.

    Called without ``argv``, as the program (the ``wcopt`` script,
    ``python -m wcopt.cli``), it reports an exception in a thread or in a
    ``__del__`` as one warning line (:func:`_one_line_hooks`), and it ends
    the process itself, with that code, when a model's code left threads
    running or registered exit handlers: they would keep it alive after its
    results are written, or write after them (:func:`_end_despite_threads`).
    """
    if argv is None:
        _one_line_hooks()
    code = _main(argv)
    if argv is None:
        _end_despite_threads(code)
    return code


#: Longest that the exit handlers may take once a model's code registered some [s].
EXIT_HANDLERS_S = 10.0


def _one_line_hooks() -> None:
    """Make an exception in a thread, or one Python ignores (``__del__``, atexit), one ``wcopt: warning:`` line."""
    import traceback
    from wcopt.files.untrusted import printable     # imported now: Python may be shutting down when a hook runs

    def warn(what: str, exc, tb) -> None:
        frames = traceback.extract_tb(tb) if tb is not None else []
        where = f" at {frames[-1].filename}:{frames[-1].lineno}" if frames else ""
        text = " ".join(str(exc).split())[:300]
        with contextlib.suppress(Exception):
            print(printable(f"wcopt: warning: {what} raised {type(exc).__name__}{': ' + text if text else ''}"
                            f"{where} (ignored)"), file=sys.stderr, flush=True)

    def thread_hook(args) -> None:
        if args.exc_type is not SystemExit:
            warn(f"thread {args.thread.name if args.thread is not None else '?'}", args.exc_value,
                 args.exc_traceback)

    def unraisable_hook(args) -> None:
        if isinstance(args.exc_value, KeyboardInterrupt):
            return      # wcopt's own signal, raised inside a finalizer: main() still ends as interrupted
        with contextlib.suppress(Exception):
            what = args.err_msg or "Exception ignored in"
            obj = getattr(args.object, "__qualname__", None) or type(args.object).__name__
            warn(f"{what.rstrip(': ').lower()} {obj}", args.exc_value, args.exc_traceback)
    threading.excepthook, sys.unraisablehook = thread_hook, unraisable_hook


def _end_despite_threads(code: int) -> None:
    """End the process with ``code`` now if a model left non-daemon threads running or exit handlers (else return).

    Python would wait for the threads at exit, possibly forever, and run
    the handlers, which may hang or write to standard output after
    ``--json``. Standard output and error are flushed first (``os._exit``
    does not), the threads are named on stderr unless the command already
    failed with its line, and the exit handlers run with descriptor 1
    pointing to standard error, for :data:`EXIT_HANDLERS_S` at most.
    """
    model = sys.modules.get("wcopt.model.guard")
    threads = model.lingering_threads() if model is not None else []
    handlers = model is not None and model.model_exit_handlers()
    if not threads and not handlers:
        return
    if threads and code != 2:
        names = ", ".join(t.name for t in threads[:3]) + (", ..." if len(threads) > 3 else "")
        print(f"wcopt: warning: the model's code left {len(threads)} thread(s) running ({names}); wcopt does not "
              "wait for them", file=sys.stderr)
    _flush_std()
    if handlers:
        _run_exit_handlers(code)
    os._exit(code)


def _flush_std() -> None:
    """Flush Python's standard output and error, whatever became of them."""
    for stream in (sys.stdout, sys.stderr, sys.__stdout__, sys.__stderr__):
        with contextlib.suppress(Exception):
            stream.flush()


def _run_exit_handlers(code: int) -> None:
    """Run the atexit handlers now, their output sent to stderr, and end the process if they outlast the limit."""
    import atexit
    with contextlib.suppress(OSError):
        os.dup2(2, 1)     # whatever they write to standard output would follow --json

    def stop() -> None:
        with contextlib.suppress(OSError):
            os.write(2, f"wcopt: warning: exit handlers that the model's code registered did not finish in "
                        f"{EXIT_HANDLERS_S:g} s; wcopt ended the process\n".encode())
        os._exit(code)
    timer = threading.Timer(EXIT_HANDLERS_S, stop)
    timer.daemon = True
    timer.start()
    with contextlib.suppress(BaseException):
        atexit._run_exitfuncs()
    _flush_std()


def _main(argv) -> int:
    """The command of ``argv``, and its exit code."""
    _reserve_std_fds()
    sys.stdout, sys.stderr = _writable(sys.stdout), _writable(sys.stderr)
    stdout, interrupted, depth = sys.stdout, [], len(_JSON_OUT)
    for stream in (sys.stdout, sys.stderr):     # a terminal that cannot show theta gets \u03b8, not an error
        with contextlib.suppress(AttributeError, ValueError, OSError):
            stream.reconfigure(errors="backslashreplace")
    previous = _watch_signals(interrupted)
    try:
        args = build_parser().parse_args(argv)
        if getattr(args, "json", False):     # a model that prints cannot break --json: its text goes to stderr
            _JSON_OUT.append(stdout)
            with contextlib.redirect_stdout(_Printable(sys.stderr)):
                code = int(args.func(args) or 0)
        else:
            with contextlib.redirect_stdout(_Printable(stdout)):   # names and units from files, never raw
                code = int(args.func(args) or 0)
        if interrupted:     # its KeyboardInterrupt was swallowed on the way (a finalizer, a library): still honoured
            return _failed(KeyboardInterrupt(), interrupted)
        return code
    except BrokenPipeError:  # output piped into `head`: not an error of ours
        sys.stderr.close()
        return 0
    except _UsageExit:
        raise
    except BaseException as exc:
        if isinstance(exc, (KeyboardInterrupt, SystemExit)) and os.environ.get("WCOPT_TRACEBACK"):
            raise
        return _failed(exc, interrupted)
    finally:
        sys.stdout = stdout
        del _JSON_OUT[depth:]
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _reserve_std_fds() -> None:
    """Give a closed descriptor 0, 1 or 2 to the null device, so that no file wcopt opens later (the store)
    gets its number and receives what C code writes to "standard error"."""
    for fd in (0, 1, 2):
        try:
            os.fstat(fd)
        except OSError:
            null = os.open(os.devnull, os.O_RDWR)
            if null != fd:
                os.dup2(null, fd)
                os.close(null)


def _writable(stream):
    """``stream``, or the null device if it was closed before wcopt started (``>&-``, ``2>&-``): what would be
    written there is lost, and the exit code is still the command's."""
    if stream is not None:
        try:
            os.fstat(stream.fileno())
            return stream
        except (AttributeError, ValueError, io.UnsupportedOperation):   # not a file (pytest's capture): usable
            return stream
        except OSError:
            pass
    return open(os.devnull, "w", encoding="utf-8")


class _Printable:
    """A text stream that shows control characters (escape, bell...) as ``?``: text from files never
    reaches the terminal raw."""

    def __init__(self, stream):
        self._stream = stream

    def write(self, text: str) -> int:
        from wcopt.files.untrusted import printable
        return self._stream.write(printable(text))

    def __getattr__(self, name):
        return getattr(self._stream, name)


def _failed(exc: BaseException, interrupted: list) -> int:
    """The exit code of a command that raised ``exc``, with its one line on stderr."""
    if interrupted:      # a Ctrl-C or a kill, whatever it broke on its way (numba's loader, nlopt's callback...)
        sig = interrupted[0]
        if sig == signal.SIGINT:
            print("wcopt: interrupted", file=sys.stderr)
        else:
            print(f"wcopt: stopped by {signal.Signals(sig).name}; every committed evaluation is kept, and the "
                  "same command resumes a run", file=sys.stderr)
        return 128 + sig
    if isinstance(exc, WcoptError):
        _error(str(exc))
    elif isinstance(exc, (MemoryError, RecursionError)):
        _error(f"out of {'memory' if isinstance(exc, MemoryError) else 'stack'} ({type(exc).__name__}); "
               "nothing more was written")
    elif isinstance(exc, OSError) and exc.filename is not None:     # the environment: a path too long, gone...
        _error(f"{exc.filename}: {exc.strerror or exc}")
    elif isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EIO, errno.EBADF):   # >/dev/full
        _error(f"cannot write the output: {exc.strerror or exc}")
    elif os.environ.get("WCOPT_TRACEBACK"):
        raise exc
    else:     # a model's exit() or KeyboardInterrupt, or a case no check foresaw: still one line
        _error(_unforeseen(exc))
    return 2


#: What ``_error`` prints itself: a message that already begins so is not prefixed twice.
_WCOPT_PREFIX = re.compile(r"^(?:wcopt:\s*(?:error:\s*)?)+")


def _error(text: str) -> None:
    """Print ``text`` as one ``wcopt: error:`` line, control characters made visible."""
    from wcopt.files.untrusted import printable     # names and units from files never reach the terminal raw
    lines = [" ".join(x.split()) for x in text.splitlines() if x.strip()] or ["error"]
    line = lines[0] + (f" (and: {'; '.join(lines[1:])})" if len(lines) > 1 else "")
    line = _WCOPT_PREFIX.sub("", line) or "error"    # a message that already starts "wcopt: (error:)"
    print(f"wcopt: error: {printable(line)[:2000]}", file=sys.stderr)


def _unforeseen(exc: BaseException) -> str:
    """One line for an exception no check caught: the model's code that raised it, or an internal error."""
    text = " ".join(str(exc).split())[:300]
    kind = type(exc).__name__ if not isinstance(exc, SystemExit) else f"exit({exc.code!r})"
    frame = _model_frame(exc)
    if frame is not None:
        return (f"{frame.filename}:{frame.lineno}: the model's code (in {frame.name}) raised {kind}"
                + (f": {text}" if text and not isinstance(exc, SystemExit) else ""))
    return f"internal error {kind}: {text} (please report it; WCOPT_TRACEBACK=1 shows where)"


def _model_frame(exc: BaseException):
    """The frame of the model's code that raised ``exc``, or None when wcopt's own code raised it.

    The innermost frame that is neither Python's nor an installed package's
    decides: in a file of wcopt, the error is wcopt's; anywhere else (the
    model file, a module it imports), the model's.
    """
    import sysconfig
    import traceback
    own = Path(__file__).resolve().parents[1]     # the wcopt package
    libs = {Path(sysconfig.get_paths()[k]).resolve() for k in ("stdlib", "platstdlib", "purelib", "platlib")}
    for frame in reversed(traceback.extract_tb(exc.__traceback__)):
        if frame.filename.startswith("<"):
            continue
        path = Path(frame.filename).resolve()
        if any(lib in path.parents for lib in libs) and own not in path.parents:
            continue
        return None if own in path.parents else frame
    return None


def _watch_signals(seen: list) -> dict:
    """Turn SIGINT (Ctrl-C), SIGTERM and SIGHUP into KeyboardInterrupt, noting which came.

    Only signals at their default handling are taken (``nohup`` keeps its
    SIGHUP ignored). Returns the previous handlers, to restore.
    """
    if threading.current_thread() is not threading.main_thread():
        return {}

    def on_signal(signum, frame):
        seen.append(signum)
        raise KeyboardInterrupt
    defaults = {signal.SIGINT: signal.default_int_handler}
    previous = {}
    for name in ("SIGINT", "SIGTERM", "SIGHUP"):
        sig = getattr(signal, name, None)
        if sig is not None and signal.getsignal(sig) is defaults.get(sig, signal.SIG_DFL):
            previous[sig] = signal.signal(sig, on_signal)
    return previous


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
