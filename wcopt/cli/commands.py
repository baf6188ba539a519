"""The commands: ``wcopt run | signatures | simulate | gate | report | detectability | validate | migrate``.

Each ``_cmd_<name>(args)`` takes the parsed arguments (:mod:`wcopt.cli.parser`)
and returns the exit code; an error is raised, and :mod:`wcopt.cli.process`
makes it one line. Every import of the engine is inside the command, so that
``wcopt --help`` does not wait for numpy.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import sys
from pathlib import Path

from wcopt.cli.output import _emit_json
from wcopt.errors import WcoptError, SpecError

__all__: list[str] = []     # the commands are reached through wcopt.cli.parser.build_parser


# ------------------------------------------------------------------ run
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
    _print_unproven(ts)


#: Reasons for no proof that are not news: the run was quick, or the model has no proof method.
_PLAIN_UNPROVEN = ("quick run", "no proof method for this model", "no proof for this model",
                   "no family on this side")


def _print_unproven(ts) -> None:
    """Why a bound has no proof, one line per reason, naming the bounds it concerns (``r1 J^f, r2 J^d: ...``).

    The reason is the proof's ``not proven: ...`` (a J^f proof's statement
    ends with it in parentheses); a trailing ``(family ...)`` is dropped so
    that the bounds with one cause share a line (thresholds.yaml keeps it).
    """
    groups: dict[str, list[str]] = {}
    for r in ts.residuals:
        for side, ev in (("J^f", r.evidence_false), ("J^d", r.evidence_detect)):
            if ev is None or ev.proven is not None or "not proven: " not in ev.proof:
                continue
            at = ev.proof.index("not proven: ")
            why = ev.proof[at + len("not proven: "):]
            if at > 0 and why.endswith(")"):      # "<statement> (not proven: ...)"
                why = why[:-1]
            why = re.sub(r" \(family [^()]*\)$", "", why)
            if why not in _PLAIN_UNPROVEN:
                groups.setdefault(why, []).append(f"{r.residual} {side}")
    every = 2 * len(ts.residuals)
    for why, bounds in groups.items():
        print(f"{'every bound' if len(bounds) == every > 2 else ', '.join(bounds)}: not proven: {why}")


def _cmd_run(args) -> int:
    from wcopt.api import run_into
    from wcopt.progress import Progress
    from wcopt.spec import load_campaign

    campaign = load_campaign(args.campaign)
    shown = Path(args.out) if args.out else Path("out") / (campaign.name + ("-quick" if args.quick else ""))
    out = Path(os.path.abspath(shown))     # fixed before the model's code runs, whatever folder it moves to
    prog = Progress(quiet=args.quiet or args.json, log_path=out / "run.log")    # closed when the search ends
    done = run_into(campaign, out, campaign_path=args.campaign, quick=args.quick, workers=args.workers,
                    backend=args.backend, scheduler=args.scheduler, report=not args.no_report, progress=prog,
                    max_simulations=args.max_simulations, proof=not args.no_proof)
    ts = done.thresholds
    written = [shown / p.relative_to(out) if p.is_relative_to(out) else p for p in done.files]
    out, yml = shown, shown / "thresholds.yaml"
    if args.json:
        from wcopt.files.export import strict_json
        _emit_json(strict_json({
            "out": str(out), "thresholds_file": str(yml), "files": [str(p) for p in written],
            "all_feasible": ts.all_feasible,
            "residuals": {r.residual: {k: v for k, v in r.to_dict().items() if not k.startswith("witness")}
                          for r in ts.residuals},
            "simulated_this_run": ts.provenance["search"]["simulated_this_run"],
            "kernel": ts.provenance["search"]["kernel"],     # this run's kernel calls (wcopt.kernel.occupancy)
            "all_covered": ts.all_covered,
            "adaptive": [{k: v for k, v in a.to_dict().items() if k != "bounds"} | {
                "j_false": a.bounds.to_dict()["j_false"], "j_detect": a.bounds.to_dict()["j_detect"],
                "margin": a.bounds.to_dict()["margin"]} for a in ts.adaptive],
            "scheduled": [t.to_dict() for t in ts.scheduled],
            "verdicts": {name: ts.verdict(name) for name in ts.treated},
            "detection_time": [{k: v for k, v in t.to_dict().items() if k != "witness"}
                               | {"witness": t.witness.words()} for t in ts.detection],
        }))
    else:
        print(f"{'residual':8} {'unit':5} {'J^f':>10} {'J^d':>10} {'J_th':>10} {'margin':>10}  feasible")
        for r in ts.residuals:
            print(f"{r.residual:8} {r.unit:5} {r.j_false:10.4g} {r.j_detect:10.4g} {r.threshold:10.4g} "
                  f"{r.margin:10.4g}  {'yes' if r.feasible else 'NO: ' + r.note}")
        _print_evidence(ts)
        for name in ts.treated:
            print(ts.verdict(name))
        for t in ts.detection:
            print(f"detection time: {t.words()}")
        print("wrote " + ", ".join(str(p) for p in written))
    return 1 if (args.strict and not ts.all_covered) else 0


# ------------------------------------------------------------------ tune
def _cmd_tune(args) -> int:
    from wcopt.api import tune
    from wcopt.progress import Progress
    from wcopt.spec import load_campaign

    campaign = load_campaign(args.campaign)
    shown = Path(args.out) if args.out else Path("out") / (campaign.name + "-tune")
    out = Path(os.path.abspath(shown))
    prog = Progress(quiet=args.quiet or args.json, log_path=out / "tune.log")
    result, files = tune(campaign, out, campaign_path=args.campaign, quick=args.quick, workers=args.workers,
                         backend=args.backend, scheduler=args.scheduler, progress=prog)
    written = [shown / p.relative_to(out) if p.is_relative_to(out) else p for p in files]
    if args.json:
        from wcopt.files.export import strict_json
        tree = result.to_dict()
        _emit_json(strict_json({"out": str(shown), "files": [str(p) for p in written], "chosen": tree["chosen"],
                                "front": tree["front"], "points": tree["points"], "wall_s": tree["wall_s"],
                                "simulations": tree["simulations"]}))
    else:
        print(result.words())
        print("wrote " + ", ".join(str(p) for p in written))
    return 0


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
    out: dict[str, float | str] = {}
    items = [t.strip() for t in (text or "").split(",")]
    if text is not None and not any(items):
        raise SpecError(f"{flag} {text!r}: expected NAME=VALUE[,NAME=VALUE...]")
    for item in filter(None, items):
        key, eq, val = item.partition("=")
        if not eq or not key:
            raise SpecError(f"{flag} {text!r}: expected NAME=VALUE[,NAME=VALUE...]")
        if key in out:
            raise SpecError(f"{flag} {text!r}: {key} is given twice")
        value: float | str
        try:
            value = float(val) if "_" not in val else val      # float() would read 1_0 as 10
        except ValueError:
            value = val
        if isinstance(value, float) and not math.isfinite(value):
            raise SpecError(f"{flag} {key}={val}: must be finite")
        out[key] = value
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


def _thresholds_arg(value, n: int, default, names=None, units=None, weights=None, allow_none: bool = False) -> tuple:
    """J_th from a thresholds.yaml (checked against the model) or comma-separated numbers.

    ``allow_none``: a thresholds.yaml's NaN (a residual without a constant
    threshold) is kept, as "no threshold"; numbers must be finite and positive.
    """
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
        ev = ts.provenance.evaluation or {}
        if weights is not None and ev and tuple(float(ev.get(k, math.nan)) for k in ("alpha", "beta", "gamma")) \
                != tuple(float(w) for w in weights):
            raise SpecError(f"--thresholds {p}: computed for alpha, beta, gamma = "
                            f"{ev.get('alpha')}, {ev.get('beta')}, {ev.get('gamma')}, not this model's "
                            f"{', '.join(f'{w:g}' for w in weights)}: its J_th do not apply")
        none_ok = allow_none
    else:
        try:
            th = tuple(float(x) for x in value.split(","))
        except ValueError:
            raise SpecError(f"--thresholds {value!r}: expected a YAML file or comma-separated numbers") from None
        none_ok = False
    if len(th) != n or not all((math.isfinite(x) and x > 0) or (none_ok and math.isnan(x)) for x in th):
        raise SpecError(f"--thresholds: need {n} finite positive values, got {list(th)}")   # J_th <= 0 fires at t = 0
    return tuple(th)


def _witness_scenario(ref: str):
    """``FILE.yaml:RESIDUAL:false|detect`` -> (scenario, provenance)."""
    from wcopt.files.export import read_thresholds
    from wcopt.scenarios import Side
    parts = ref.rsplit(":", 2)
    if len(parts) != 3 or parts[2] not in {s.value for s in Side}:
        raise SpecError(f"--witness {ref!r}: expected FILE.yaml:RESIDUAL:false|detect")
    from wcopt.files.runrecord import check_in_folder
    check_in_folder(parts[0])          # a run folder's thresholds.yaml must be that run's
    ts = read_thresholds(parts[0])
    try:
        res = ts.residual(parts[1])
    except KeyError as exc:
        raise SpecError(f"--witness {ref!r}: {parts[0]}: {exc.args[0]}") from None
    w = res.witness_false if Side(parts[2]) is Side.FALSE else res.witness_detect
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
    recorded = ts.provenance.model.get("sha256")
    path, _ = parse_model_ref(ref)
    if recorded and path.is_file() and bundle_sha(model_bundle(path)) != recorded:
        raise SpecError(f"{path}: not the model of this witness (its files hash to another value than the "
                        f"{str(recorded)[:12]} recorded in the thresholds file {thresholds}): a replay would not "
                        "be the run's")


def _cmd_simulate(args) -> int:
    from wcopt.model.loader import load_model
    from wcopt.scenarios import Side

    model = load_model(args.model)
    witness, scenario, S, th = _simulation_inputs(args, model)
    from wcopt.budget import check_trace_memory
    with _naming_witness(args.witness):
        check_trace_memory(scenario.duration_s, model.frame_s, 3 * len(model.residuals) + 8,
                           flag="duration_s" if witness is not None else "--duration")
        out = model.evaluate([scenario], thresholds=th, traces=True)
    res = _simulation_result(out, model, scenario, S, th)
    names = model.residuals
    if args.plot:
        _plot_simulation(out, th, names, model.residual_units, args.plot)
    same, got = True, None
    if witness is not None:
        name, kind = args.witness.rsplit(":", 2)[1:]
        side = Side(kind)              # checked by _witness_scenario
        j = names.index(name)
        got = float(out.sup[0, j] if side is Side.FALSE else out.window_min[0, j])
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
    _print_simulation(res, out, names, th, scenario)
    if witness is not None:
        print(f"{name}: replayed {'sup theta' if side is Side.FALSE else 'window minimum'} = {got:.10g}, witness "
              f"value = {witness.value:.10g} ({'identical' if same else 'DIFFERENT'}; {witness.family})")
    return 0 if same else 1


def _simulation_inputs(args, model) -> tuple:
    """``(witness or None, scenario, S-bar, J_th)`` of ``simulate``: a replayed witness's or the flags'."""
    import numpy as np

    if not args.witness:
        scenario = _adhoc_scenario(args, model)
        th = _thresholds_arg(args.thresholds, len(model.residuals), model.thresholds, model.residuals,
                             model.residual_units, allow_none=True)
        return None, scenario, np.array(model.designed), th
    witness, ts = _witness_scenario(args.witness)
    _check_witness_model(args.model, ts, args.witness.rsplit(":", 2)[0])
    if args.witness.rsplit(":", 2)[1] not in model.residuals:     # a file without a model hash
        raise SpecError(f"{_witness_field(args.witness)}: not a residual of {args.model} (it has "
                        f"{', '.join(model.residuals)})")
    ev = ts.provenance.evaluation or {}
    weights = tuple(ev[k] for k in ("alpha", "beta", "gamma")) if all(k in ev for k in ("alpha", "beta", "gamma")) \
        else None                  # the witness's run's: the J_th of --thresholds must be for the same theta
    th = _thresholds_arg(args.thresholds, len(model.residuals), ts.thresholds, model.residuals,
                         model.residual_units, weights, allow_none=True)    # NaN: no threshold, decision skipped
    return witness, witness.scenario, np.array(ts.designed), th    # isolate with the campaign's S-bar


def _simulation_result(out, model, scenario, S, th) -> dict:
    """What ``simulate --json`` prints of one simulated scenario (``out``: its BatchOutput, one row)."""
    import numpy as np
    from wcopt.model.evaluate import isolate

    fired_mask = np.isfinite(out.first_fire_s[0])
    names = model.residuals
    none = np.isnan(np.asarray(th, dtype=float))       # no threshold: no decision, "don't care" in isolation
    S = np.where(none[:, None], -1, np.asarray(S, dtype=int))
    return {
        "scenario": scenario.to_dict(),
        "fired": [n for n, f in zip(names, fired_mask) if f],
        "no_threshold": [n for n, x in zip(names, none) if x],
        "isolated": isolate(fired_mask & ~none, S, model.faults),
        "detection_time_s": None if math.isnan(out.detection_time_s[0]) else float(out.detection_time_s[0]),
        "theta_max": dict(zip(names, map(float, out.sup[0]))),
        "theta_window_min": dict(zip(names, map(float, out.window_min[0]))),
        "theta_final": dict(zip(names, map(float, out.theta[0, :, -1]))),
        "r_final": dict(zip(names, map(float, out.r[0, :, -1]))),
        "r_max_abs": dict(zip(names, map(float, np.abs(out.r[0]).max(axis=1)))),
        "stall_count": int(out.stall_count[0]),
        "diverged": bool(out.diverged[0]),
        "thresholds": {n: None if math.isnan(x) else float(x) for n, x in zip(names, th)},
    }


def _print_simulation(res: dict, out, names, th, scenario) -> None:
    """The text of ``simulate``: the scenario, what fired, and a line per residual."""
    print(f"scenario: {scenario.describe()}")
    print(f"fired: {', '.join(res['fired']) or '(none)'}; isolated: {res['isolated']}; "
          f"stalls {res['stall_count']}" + ("; DIVERGED" if res["diverged"] else ""))
    print(f"{'residual':8} {'max|r|':>10} {'max theta':>10} {'J_th':>8}")
    for j, rname in enumerate(names):
        print(f"{rname:8} {res['r_max_abs'][rname]:10.4g} {out.sup[0, j]:10.4g} "
              + (f"{'none':>8}  no threshold" if math.isnan(th[j]) else
                 f"{th[j]:8.4g}" + ("  fired" if rname in res["fired"] else "")))
    if res["no_threshold"]:
        print(f"no threshold for {', '.join(res['no_threshold'])} (no constant J_th separates J^f and J^d): "
              "not decided, and \"don't care\" in the isolation")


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
        if math.isfinite(thresholds[j]):      # NaN: no threshold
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
    report = compare_thresholds(new, old, tolerance, args.relative, args.require_converged, args.allow,
                                args.time_tolerance)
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

    if Path(args.model).suffix.lower() in (".yaml", ".yml"):
        return _campaign_detectability(args)
    for flag, value in (("--out", args.out), ("--faults", args.faults), ("--quick", args.quick or None),
                        ("--scan", args.scan or None), ("--rtol", None if args.rtol == 0.005 else args.rtol)):
        if value is not None:
            raise SpecError(f"{flag}: only for a campaign file (CAMPAIGN.yaml), not a model file")
    args.duration = 40.0 if args.duration is None else args.duration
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


def _campaign_detectability(args) -> int:
    """``wcopt detectability CAMPAIGN.yaml``: minimum detectable amplitudes on any model."""
    import json

    from wcopt.files.export import strict_json
    from wcopt.files.outdir import write_text_atomic, writer
    from wcopt.report.detectability import plot_amplitudes
    from wcopt.tuning.amplitude import format_table, minimum_amplitudes

    for flag, value in (("--scale", args.scale), ("--duration", args.duration)):
        if value is not None:
            raise SpecError(f"{flag}: only for a linear model file, not a campaign (the campaign sets the horizon)")
    if args.thresholds is None:
        if args.out is None or not (Path(args.out) / "thresholds.yaml").is_file():
            raise SpecError("--thresholds: give the thresholds.yaml of a finished `wcopt run` (or --out DIR "
                            "holding one)")
        args.thresholds = str(Path(args.out) / "thresholds.yaml")
    if not Path(args.thresholds).is_file():
        raise SpecError(f"--thresholds {args.thresholds}: no such file (give the thresholds.yaml of a finished "
                        "`wcopt run`)")
    if not Path(args.model).is_file():
        raise SpecError(f"{args.model}: no such campaign file")
    faults = [f.strip() for f in args.faults.split(",") if f.strip()] if args.faults else None
    say = (lambda m: None) if args.json else (lambda m: print(f"wcopt: {m}", file=sys.stderr))  # noqa: E731
    table = minimum_amplitudes(args.model, None, args.thresholds, faults=faults, rtol=args.rtol, progress=say,
                               quick=args.quick, scan=args.scan)
    out = Path(args.out) if args.out else Path(args.thresholds).parent
    with writer(out, create=True):
        tree = strict_json(table.to_dict())
        write_text_atomic(out / "detectability.json", json.dumps(tree, indent=1, allow_nan=False) + "\n")
        plot_amplitudes(table, out / "detectability.png")
    if args.json:
        _emit_json(tree)
    else:
        print(format_table(table), end="")
        print(f"wrote {out / 'detectability.json'} and {out / 'detectability.png'}"
              + (f" (`wcopt report {out}` adds them to report.html)" if (out / "thresholds.yaml").is_file() else ""))
    return 0


# ------------------------------------------------------------------ validate
def _cmd_validate(args) -> int:
    from wcopt.files.export import strict_json
    from wcopt.checks.validate import validate

    say = lambda m: None if (args.quiet or args.json) else print(f"wcopt: {m}", file=sys.stderr)  # noqa: E731
    folders = [Path(args.outdir)]
    adapted = Path(args.outdir) / "adaptive"
    if args.campaign is None and (adapted / "thresholds.yaml").is_file():
        folders.append(adapted)          # the run's adaptive thresholds: the adapted run, validated the same way
    results = [validate(folder, args.epsilon, args.beta, args.seed, progress=say, workers=args.workers,
                        backend=args.backend, scheduler=args.scheduler,
                        campaign=args.campaign if folder == folders[0] else None) for folder in folders]
    crossed = any(v.crossings for v in results)
    if args.json:
        tree = results[0].to_dict()
        if len(results) > 1:
            tree["adaptive"] = results[1].to_dict()
        _emit_json(strict_json(tree))
        return 1 if crossed else 0
    for folder, v in zip(folders, results):
        if folder != folders[0]:
            print(f"\nadaptive thresholds ({folder}): theta_j - c theta_rho against J_0")
        _print_validation(v)
    return 1 if crossed else 0


def _print_validation(v) -> None:
    """The validation table, its statement and what it committed."""
    print(f"{'residual':8} {'unit':6} {'J^f':>10} {'max θ':>10} {'>J^f':>5} {'≥J_th':>5}   "
          f"{'J^d':>10} {'min θ':>10} {'<J^d':>5} {'<J_th':>5}")
    for r in v.residuals:
        print(f"{r.residual:8} {r.unit:6} {r.j_false:10.4g} {r.max_false:10.4g} {r.above_j_false:5d} "
              f"{r.false_alarms:5d}   {r.j_detect:10.4g} {r.min_detect:10.4g} {r.below_j_detect:5d} {r.missed:5d}")
    print(v.statement)
    if v.committed:
        print(f"{v.committed} scenarios beyond a bound were committed to the store: `wcopt run` on this folder "
              f"now includes them in J^f and J^d")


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
    from wcopt.files.untrusted import load_yaml
    data, _ = load_yaml(Path(args.campaign), "campaign or thresholds file")
    if isinstance(data, dict) and data.get("kind") == "wcopt-thresholds":
        from wcopt.files.migrate import migrate_thresholds
        text, notes = migrate_thresholds(args.campaign)
    else:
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
