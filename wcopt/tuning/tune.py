"""``wcopt tune``: the front of normalized margin against worst-case detection time, verified point by point.

1. **Baseline.** The campaign as written (its own alpha, beta, gamma and
   delay) is run as any campaign, with its detection times, in
   ``OUT/points/p00``.
2. **Screening.** The baseline's stored points (each subproblem's best and
   as many at random per family) are replayed once with traces
   (:mod:`wcopt.tuning.pool`); NSGA-II (pymoo) searches the tuning ranges on
   the estimates those give (:func:`wcopt.tuning.front.screen`).
3. **Verification.** Each of the ``points`` chosen from the screened
   population (:func:`~wcopt.tuning.front.select`) becomes a campaign file,
   ``OUT/points/pNN/campaign.yaml``: the user's campaign with those weights
   and that delay. It is run as any campaign (search, confirmation,
   evidence, detection times): its bounds are worst-case bounds, not
   estimates. Each folder resumes on its own, so a killed tuning resumes
   where it stopped.
4. **Front.** The verified points that no other dominates; the chosen point
   (the largest smallest margin among those at no longer a worst-case time
   than the baseline's) is copied to ``OUT/tuned.yaml``, which ``wcopt run``
   reproduces exactly (it is the file its folder was run from).
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np

from wcopt.errors import CampaignError, SpecError
from wcopt.spec import Campaign, DetectionSearch, load_campaign, locate_error
from wcopt.thresholds import ISOLATION
from wcopt.tuning.front import VARIABLES, TuningPoint, TuningResult, pareto_mask, screen, select
from wcopt.tuning.pool import normalized_margin

__all__ = ["tuning_ranges", "point_campaign_file", "verify_point", "tune", "write_tuning"]


def tuning_ranges(campaign: Campaign) -> dict:
    """``name -> (min, max)`` of alpha, beta, gamma and delay_s: the tuning section's, else the campaign's value.

    Raises
    ------
    SpecError
        The campaign has no ``tuning`` section.
    """
    t = campaign.tuning
    if t is None:
        raise SpecError("tuning: the campaign has no tuning section; add e.g. `tuning: {beta: {min: 0.05, max: 1}, "
                        "gamma: {min: 0.05, max: 2}}` (ranges of alpha, beta, gamma, delay_s)")
    own = {"alpha": campaign.evaluation.alpha, "beta": campaign.evaluation.beta,
           "gamma": campaign.evaluation.gamma, "delay_s": campaign.detection_window.delay_s}
    out = {}
    for name, _ in VARIABLES:
        v = getattr(t, name)
        out[name] = (float(own[name]), float(own[name])) if v is None else (float(v.min), float(v.max))
    return out


def point_campaign_file(campaign_path: Path, values, folder: Path, detection, quick: bool = False,
                        progress=lambda m: None):
    """Write ``folder/campaign.yaml``: the user's campaign with one point's weights and delay.

    The ``tuning`` section is dropped and the detection-time search is the
    campaign's (or the default); the rest is
    :func:`wcopt.worstcase.derived_campaign_file` (absolute model path, a
    folder of other settings moved aside, rewritten only when it differs, so
    a resumed tuning finds its run).

    Parameters
    ----------
    campaign_path : Path
        The user's campaign file.
    values : sequence of float
        alpha [-], beta [1/s], gamma [1/s], delay_s [s].
    folder : Path
        The point's run folder (``points/pNN``).
    detection : wcopt.spec.DetectionSearch
        The detection-time search.
    quick : bool
        The point runs as ``--quick`` (part of its store's identity).
    progress : callable
        One-line messages.

    Returns
    -------
    wcopt.worstcase.DerivedCampaign
        The file, the campaign it holds and its plan.
    """
    from wcopt.files.outdir import refuse_link
    from wcopt.worstcase import derived_campaign_file
    a, b, g, d = (float(v) for v in values)

    def edit(data: dict) -> None:
        data["evaluation"] = {"alpha": a, "beta": b, "gamma": g}
        data["detection_window"] = {**(data.get("detection_window") or {}), "delay_s": d}
        data["detection_time"] = detection.model_dump(mode="json")
        data.pop("tuning", None)
    refuse_link(folder.parent, "a tuning folder")           # points/: wcopt's own, never a link to elsewhere
    if folder.parent.exists() and not folder.parent.is_dir():
        raise SpecError(f"{folder.parent}: is not a folder; wcopt tune keeps each point's run there (remove it)")
    return derived_campaign_file(campaign_path, folder, edit,
                                 f"written by wcopt tune from {campaign_path.name}: alpha {a!r}, beta {b!r}, "
                                 f"gamma {g!r}, delay_s {d!r}", quick, progress,
                                 "the run of other settings (the campaign or its tuning section changed)", "tune")


def _objectives(ts, time_objective: str) -> tuple:
    """(smallest margin, worst time, margins, times per residual, isolation per fault) of a verified run."""
    margins = tuple(normalized_margin(r.j_false, r.j_detect) for r in ts.residuals)
    det = [t for t in ts.detection if t.residual != ISOLATION]
    iso = {t.fault: t.time_s for t in ts.detection if t.residual == ISOLATION}
    per_res = tuple(max((t.time_s for t in det if t.residual == r.residual), default=math.nan)
                    for r in ts.residuals)
    pool = [t.time_s for t in det] if time_objective == "detection_time" else list(iso.values())
    worst = max(pool) if pool else math.inf
    finite = [m for m in margins if not math.isnan(m)]
    return (min(finite) if finite else math.nan, worst, margins, per_res, tuple(iso.get(f, math.nan) for f in ts.faults))


def verify_point(index: int, values, est, campaign_path: Path, out: Path, detection, time_objective: str,
                 run_options: dict, progress) -> tuple:
    """Run one point's worst-case campaign (or resume it) and read its objectives.

    Parameters
    ----------
    index : int
        The point's number (its folder is ``points/pNN``).
    values : sequence of float
        alpha, beta, gamma, delay_s.
    est : tuple of float
        The screening's (smallest margin, worst time) estimate (nan, nan: none).
    campaign_path, out : Path
        The user's campaign file and the tuning folder.
    detection : wcopt.spec.DetectionSearch
        The detection-time search.
    time_objective : str
        ``detection_time`` or ``isolation_time``.
    run_options : dict
        ``quick``, ``workers``, ``backend``, ``scheduler`` of :func:`wcopt.worstcase.run_worstcase`.
    progress : callable
        One-line messages.

    Returns
    -------
    point : TuningPoint
        Its settings, estimate and verified objectives.
    plan : CampaignPlan
        Its campaign's plan (the model loaded once).
    """
    from wcopt.files.export import write_thresholds
    from wcopt.worstcase import run_worstcase
    folder = out / "points" / f"p{index:02d}"
    d = point_campaign_file(campaign_path, values, folder, detection, run_options["quick"], progress)
    t0 = time.perf_counter()
    ts = run_worstcase(d.campaign, d.path, folder, progress=lambda m: progress(f"p{index:02d}: {m}"),
                       setup=d.plan, **run_options)
    write_thresholds(ts, folder / "thresholds.yaml")
    smallest, worst, margins, per_res, iso = _objectives(ts, time_objective)
    sims = int(ts.provenance["search"]["simulations"])
    point = TuningPoint(index, tuple(float(v) for v in values), float(est[0]), float(est[1]), smallest, worst,
                        margins, per_res, iso, str(folder.relative_to(out)), sims, time.perf_counter() - t0)
    progress(f"p{index:02d} alpha {values[0]:.4g} beta {values[1]:.4g} gamma {values[2]:.4g} delay "
             f"{values[3]:.4g} s: smallest normalized margin {smallest:.4g} (estimate {est[0]:.4g}), worst "
             f"{time_objective.replace('_', ' ')} {worst:.4g} s (estimate {est[1]:.4g} s)")
    return point, d.plan


def _chosen(points) -> int | None:
    """The point with the largest smallest margin above the baseline's, at no longer a worst time (None: none)."""
    base = points[0]
    better = [p for p in points[1:] if p.smallest_margin > base.smallest_margin and p.smallest_margin > 0
              and p.worst_time_s <= base.worst_time_s]
    if not better:
        return None
    return max(better, key=lambda p: (p.smallest_margin, -p.worst_time_s)).index


def tune(campaign: Campaign, campaign_path, out, *, quick: bool = False, workers: int = 1, backend=None,
         scheduler=None, progress=lambda m: None) -> TuningResult:
    """Tune alpha, beta, gamma and the detection delay of a campaign (module docstring).

    Parameters
    ----------
    campaign : Campaign
        The validated campaign, with a ``tuning`` section.
    campaign_path : path-like
        Its file.
    out : path-like
        The tuning folder.
    quick : bool
        Each point's campaign as ``wcopt run --quick``.
    workers, backend, scheduler
        As :func:`wcopt.worstcase.run_worstcase`.
    progress : callable
        One-line messages.

    Returns
    -------
    TuningResult

    Raises
    ------
    CampaignError
        No tuning section (``file:line: tuning: ...``).
    """
    from wcopt.tuning.pool import build_pool, pool_rows
    t_start = time.perf_counter()
    campaign_path, out = Path(campaign_path), Path(out)
    try:
        ranges = tuning_ranges(campaign)
    except SpecError as exc:
        raise CampaignError(locate_error(campaign_path, str(exc))) from None
    spec = campaign.tuning
    assert spec is not None                      # tuning_ranges refused a campaign without one
    _check_tunable(campaign, campaign_path, ranges["delay_s"][1])
    _check_out(out, campaign.name)
    detection = campaign.detection_time or DetectionSearch()
    opts = {"quick": quick, "workers": workers, "backend": backend, "scheduler": scheduler}
    own = (campaign.evaluation.alpha, campaign.evaluation.beta, campaign.evaluation.gamma,
           campaign.detection_window.delay_s)
    progress("tune: the baseline (the campaign's own weights and delay)")
    base, plan = verify_point(0, own, (math.nan, math.nan), campaign_path, out, detection, spec.time_objective,
                              opts, progress)
    t0 = time.perf_counter()
    draws = pool_rows(_stored_rows(out / base.folder), plan, spec.pool, spec.seed)
    pool = build_pool(plan, load_campaign(out / base.folder / "campaign.yaml"), draws)
    X, F, n_est = screen(pool, spec, campaign, ranges, progress)
    picks = select(X, F, spec.points)
    screening = {"pool_scenarios": pool.size, "population": spec.population, "generations": spec.generations,
                 "estimates": n_est, "wall_s": time.perf_counter() - t0, "seed": spec.seed}
    points = [base]
    est = _estimated(pool, X[picks], campaign, spec.time_objective)
    for k, (i, e) in enumerate(zip(picks, est), start=1):
        progress(f"tune: point {k} of {len(picks)}")
        points.append(verify_point(k, X[i], e, campaign_path, out, detection, spec.time_objective, opts,
                                   progress)[0])
    mask = pareto_mask([p.smallest_margin for p in points], [p.worst_time_s for p in points])
    points = [dataclasses.replace(p, front=bool(m)) for p, m in zip(points, mask)]
    result = TuningResult(campaign.name, tuple(plan.model.residuals), tuple(plan.model.faults), ranges,
                          spec.time_objective, tuple(points), _chosen(points), screening,
                          sum(p.simulations for p in points) + pool.size, time.perf_counter() - t_start)
    return result


def _estimated(pool, X, campaign: Campaign, time_objective: str) -> list:
    """The screening's (smallest margin, worst time) of each row of ``X`` as estimated: nan, inf, not the ranks."""
    from wcopt.tuning.pool import estimates
    ests = estimates(pool, X, campaign.detection_window.length_s, campaign.threshold_policy.kind,
                     campaign.threshold_policy.factor)
    return [(e.smallest_margin, e.worst_time(time_objective)) for e in ests]


def _check_out(out: Path, name: str) -> None:
    """Refuse a folder that holds a ``wcopt run`` (its report.html would be replaced) or another campaign's tuning."""
    from wcopt.files.untrusted import load_json
    run = [f for f in ("thresholds.yaml", "store.sqlite", "run.json") if (out / f).exists()]
    if run:
        raise SpecError(f"--out {out}: holds a `wcopt run` ({', '.join(run)}); wcopt tune writes a folder of its own "
                        "(points/, tuning.json, report.html): give another --out")
    if (out / "tuning.json").is_file():
        try:
            other = load_json(out / "tuning.json", "tuning.json").get("campaign")
        except (SpecError, AttributeError):
            return                                # damaged: rewritten at the end
        if isinstance(other, str) and other != name:
            raise SpecError(f"--out {out}: holds the tuning of campaign {other!r}, not {name!r} (tuning.json): "
                            "give another --out")


def _check_tunable(campaign: Campaign, campaign_path: Path, delay_s: float) -> None:
    """Refuse, before the baseline runs, what no tuning point could run or score.

    A delay range whose longest delay leaves a fault no detection window, and
    a campaign in which no residual must detect a fault (no margin, no
    detection time to tune).
    """
    from wcopt.adaptive.model import adapt_for
    from wcopt.model.loader import load_model, parse_model_ref
    from wcopt.scenarios import expand
    window = campaign.detection_window.model_copy(update={"delay_s": max(delay_s, campaign.detection_window.delay_s)})
    wide = campaign.model_copy(update={"detection_window": window})
    model_path, model_func = parse_model_ref(campaign.model, campaign_path.parent)
    try:
        families, _, S = expand(wide, adapt_for(wide, load_model(f"{model_path}:{model_func}")))
    except SpecError as exc:
        if delay_s <= campaign.detection_window.delay_s:
            raise CampaignError(locate_error(campaign_path, str(exc))) from None
        raise CampaignError(locate_error(campaign_path, f"tuning.delay_s: max {delay_s:g} s leaves no detection "
                                                        f"window ({exc})")) from None
    if not any((np.asarray(S)[:, f.column] == 1).any() for f in families if f.column >= 0):
        raise CampaignError(locate_error(campaign_path, "tuning: no residual must detect a fault of the campaign "
                                         "(no 1 in the designed S-bar's columns of its faults): no normalized "
                                         "margin nor detection time to tune"))


def _stored_rows(folder: Path) -> list:
    """The decoded rows of a run folder's store."""
    from wcopt.search import decoded
    from wcopt.store import EvaluationStore
    with EvaluationStore.open(folder / "store.sqlite", None, read_only=True) as st:
        return decoded(st.evaluations())


def write_tuning(result: TuningResult, out) -> list[Path]:
    """``tuning.json``, ``tuned.yaml`` (the chosen point's campaign), the figures and ``report.html``, in ``out``.

    Parameters
    ----------
    result : TuningResult
        What :func:`tune` found.
    out : path-like
        The tuning folder.

    Returns
    -------
    list of Path
        The files written.
    """
    import json
    from wcopt.files.export import strict_json
    from wcopt.files.outdir import write_text_atomic
    from wcopt.report.tuning import write_tuning_report
    out = Path(out)
    files = [write_text_atomic(out / "tuning.json", json.dumps(strict_json(result.to_dict()), indent=1,
                                                                allow_nan=False) + "\n")]
    if result.chosen is not None:
        src = out / result.points[result.chosen].folder / "campaign.yaml"
        files.append(write_text_atomic(out / "tuned.yaml", src.read_text(encoding="utf-8")))
    return files + write_tuning_report(result, out)
