"""Worst-case detection and isolation times at the thresholds placed (issue 23).

For a fault i and a residual j that must detect it (S-bar[j, i] = 1), the
worst-case detection time is the sup over the scenarios of every family
of fault i (operating points, manoeuvres, parameters, signs) of the time
from the fault's onset to the first frame with ``theta_j >= J_th,j``; for
the fault, the worst-case isolation time is the sup of the time until the
isolation logic of eq. (19), on the residuals fired so far (latched), names
it. Each is searched as the bounds are (:func:`wcopt.search.solve`: the
campaign's method, seeded restarts until the best two agree; all searches
side by side in one batch per round, :func:`wcopt.search.lock_step`),
under the search's noise realizations, with the campaign's thresholds as
the kernel's J_th.

What a time covers: the searched points and realizations (a lower
estimate of the sup, as every searched bound); its evidence says how many
points, whether the restarts agreed, and how many searched scenarios fired
before the onset (a false alarm at J_th: those count as detected at the
onset). A scenario that does not detect (isolate) within the horizon makes
the time infinite: "not detected", with that scenario as the witness.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

from wcopt.model.contract import Scenario
from wcopt.model.evaluate import isolate
from wcopt.scenarios import Side, Subproblem
from wcopt.search import Evaluation, lock_step, run_points, settings, solve, worst_of
from wcopt.thresholds import ISOLATION, DetectionTime, Witness

__all__ = ["ISOLATION", "DetectionTime", "detection_times", "scenario_times", "isolation_time", "expected_times",
           "read_times", "write_times"]

def isolation_time(first_fire_s, column: int, S, faults) -> float:
    """When eq. (19), on the residuals fired so far (latched), first names fault ``column`` [s in the run].

    Parameters
    ----------
    first_fire_s : array_like, shape (n_residuals,)
        First crossing per residual [s] (nan: never).
    column : int
        The fault's S-bar column.
    S : array_like, shape (n_residuals, n_faults)
        Designed S-bar (entries 1, 0, -1).
    faults : sequence of str
        Fault names.

    Returns
    -------
    float
        The time [s], inf if it never names the fault in the run.

    Examples
    --------
    >>> S = [[1, 1], [1, 0], [0, 1]]
    >>> isolation_time([0.5, 0.7, float("nan")], 0, S, ["a", "b"])
    0.7
    >>> isolation_time([0.5, 0.9, 0.7], 0, S, ["a", "b"])       # r3 fired first: "b" then "unknown"
    inf
    """
    ff = np.asarray(first_fire_s, dtype=float)
    for t in np.unique(ff[np.isfinite(ff)]):
        if isolate(ff <= t, np.asarray(S), faults) == faults[column]:
            return float(t)
    return math.inf


def scenario_times(first_fire_s, onset_s: float, rows, column: int, S, faults) -> tuple[np.ndarray, int]:
    """Times from the onset of one scenario: per residual in ``rows``, then isolation; and early fires.

    Parameters
    ----------
    first_fire_s : array_like, shape (n_residuals,)
        First crossing per residual [s] (nan: never).
    onset_s : float
        The fault's onset [s].
    rows : sequence of int
        The residuals that must detect the fault.
    column : int
        The fault's S-bar column.
    S, faults
        As :func:`isolation_time`.

    Returns
    -------
    times : ndarray, shape (n_residuals + 1,)
        Per residual (inf where it never fires, nan for those not in
        ``rows``), then the isolation time; a crossing before the onset counts
        as 0 (detected at the onset).
    early : int
        Residuals of ``rows`` that fired before the onset.
    """
    ff = np.asarray(first_fire_s, dtype=float)
    out = np.full(ff.size + 1, np.nan)
    early = 0
    for j in rows:
        if not math.isfinite(ff[j]):
            out[j] = math.inf
        else:
            early += int(ff[j] < onset_s)
            out[j] = max(ff[j] - onset_s, 0.0)
    out[-1] = max(isolation_time(ff, column, S, faults) - onset_s, 0.0)
    return out, early


class _TimeEvaluator:
    """The search's evaluator for times: a point's value is the worst of its realizations (search seeds).

    Rows are :class:`wcopt.search.Evaluation` s whose ``sup`` holds the times
    (:func:`scenario_times`), so :func:`wcopt.search.solve` maximizes them
    as it maximizes a sup; a time that cannot be had (inf) is searched as
    ``duration_s`` + 1 s (later than any crossing) and reported as inf.
    """

    def __init__(self, sim, campaign, families, thresholds, S, faults, seeds) -> None:
        self.sim, self.campaign, self.families = sim, campaign, families
        self.thresholds = np.asarray(thresholds, dtype=float)
        self.S, self.faults, self.seeds = np.asarray(S), tuple(faults), tuple(seeds)
        self.late = float(campaign.duration_s) + 1.0
        self.memo: dict = {}
        self.early: dict = {}
        self.n_sim = 0

    def __call__(self, sub: Subproblem, X: np.ndarray):
        return self.many([(sub, X)])[0]

    def many(self, requests) -> list:
        todo: dict = {}               # insertion-ordered set of new (family, x, seed)
        for sub, X in requests:
            for x in X:
                for seed in self.seeds:
                    key = (sub.family, tuple(float(v) for v in x), seed)
                    if key not in self.memo:
                        todo.setdefault(key)
        if todo:
            self._simulate(list(todo))
        # a diverged scenario has no crossing time: it is left out of the times, whatever on_divergence says
        return [[worst_of([self.memo[(sub.family, tuple(float(v) for v in x), s)] for s in self.seeds], "exclude")
                 for x in X] for sub, X in requests]

    def _simulate(self, todo) -> None:
        points = [(self.families[f], np.array(x), seed) for f, x, seed in todo]
        out, params = run_points(self.sim, self.campaign.duration_s, points, self.thresholds)
        nr = self.thresholds.size
        for k, (key, (fam, _, _), p) in enumerate(zip(todo, points, params)):
            rows = [j for j in range(nr) if self.S[j, fam.column] == 1]
            t, early = scenario_times(out.first_fire_s[k], p[fam.onset], rows, fam.column, self.S, self.faults)
            t = np.where(np.isinf(t), self.late, t)
            self.memo[key] = Evaluation(tuple(np.nan_to_num(t, nan=-math.inf).tolist()), (math.nan,) * (nr + 1),
                                        (math.nan,) * (nr + 1), (math.nan,) * (nr + 1), 0, bool(out.diverged[k]))
            self.early[key] = early
        self.n_sim += len(todo)


def _searches(plan, thresholds) -> list[Subproblem]:
    """One search per fault family and residual that must detect it (with a threshold), plus its isolation."""
    S, nr = np.asarray(plan.S), len(plan.model.residuals)
    subs = []
    for f, fam in enumerate(plan.families):
        if fam.column < 0:
            continue
        for j in range(nr):
            if S[j, fam.column] == 1 and math.isfinite(thresholds[j]):
                subs.append(Subproblem(f"{fam.id}/{plan.model.residuals[j]}:time", f, j, Side.FALSE))
        subs.append(Subproblem(f"{fam.id}/{ISOLATION}:time", f, nr, Side.FALSE))
    return subs


def detection_times(thresholds, campaign, plan, progress=lambda m: None) -> tuple:
    """Worst-case detection times per fault and residual, and isolation times per fault, at ``thresholds``.

    Parameters
    ----------
    thresholds : sequence of float
        J_th per residual, in bank order (nan: no threshold, skipped; a fault
        whose signature needs it is then never isolated).
    campaign : Campaign
        The campaign (its ``detection_time`` search settings, or the defaults).
    plan : CampaignPlan
        Its expansion (:func:`wcopt.worstcase.plan_campaign`).
    progress : callable
        One-line messages.

    Returns
    -------
    tuple of DetectionTime
        Per fault (S-bar column order): one per residual that must detect
        it (bank order), then its isolation time.
    """
    from wcopt.spec import DetectionSearch
    spec = campaign.detection_time or DetectionSearch()
    thr = np.asarray(thresholds, dtype=float)
    cfg = dataclasses.replace(settings(campaign, False), budget=spec.budget, restarts=spec.restarts,
                              max_restarts=spec.max_restarts, polish=False)
    subs = _searches(plan, thr)
    model = plan.model
    sim = model.simulator()
    ev = _TimeEvaluator(sim, campaign, plan.families, thr, plan.S, model.faults, cfg.seeds)
    progress(f"detection times: {len(subs)} searches at J_th, budget {cfg.budget} x {cfg.restarts}-"
             f"{cfg.max_restarts} restarts x {len(cfg.seeds)} noise realizations")
    searches = [functools.partial(solve, sub, plan.families[sub.family], opt=campaign.optimizer, cfg=cfg)
                for sub in subs]
    results = lock_step(ev, searches)
    progress(f"detection times: {ev.n_sim} simulations")
    return _gathered(subs, results, ev, thr, campaign, plan, cfg)


def _gathered(subs, results, ev: _TimeEvaluator, thr, campaign, plan, cfg) -> tuple:
    """Per (fault, residual or isolation), the worst of its families' searches."""
    names = tuple(plan.model.residuals) + (ISOLATION,)
    groups: dict = {}
    for sub, res in zip(subs, results):
        groups.setdefault((plan.families[sub.family].column, sub.residual), []).append((sub, res))
    out = []
    for (col, k), items in sorted(groups.items()):
        sub, best = max(items, key=lambda it: it[1].value)
        fam = plan.families[sub.family]
        seed = max(cfg.seeds, key=lambda s: ev.memo[(sub.family, best.x, s)].sup[k])
        # the best point diverged: every point searched did (a diverged one ranks after any time, |fun| = inf)
        diverged = all(ev.memo[(sub.family, best.x, s)].diverged for s in cfg.seeds)
        value = best.value if 0.0 <= best.value <= campaign.duration_s else math.inf
        early = sum(v for (f, _, _), v in ev.early.items() if plan.families[f].column == col)
        out.append(DetectionTime(
            plan.model.faults[col], names[k], value, float(thr[k]) if k < thr.size else math.nan,
            _witness(fam, best.x, seed, value, campaign, diverged), len(items),
            sum(r.evaluations for _, r in items), all(r.converged for _, r in items),
            max((r.spread for _, r in items if math.isfinite(r.spread)), default=0.0),
            early if k < thr.size else 0, f"{campaign.optimizer.method} with seeded restarts (wcopt.search.solve)",
            _isolation_note(col, thr, plan) if k == thr.size else ""))
    return tuple(out)


def _isolation_note(col: int, thr, plan) -> str:
    """Why eq. (19) cannot name fault ``col``: the residuals of its signature without a threshold (else empty)."""
    S = np.asarray(plan.S)
    missing = [plan.model.residuals[j] for j in range(S.shape[0]) if S[j, col] == 1 and not math.isfinite(thr[j])]
    return (f"{', '.join(missing)} {'has' if len(missing) == 1 else 'have'} no threshold: eq. (19) cannot name "
            f"{plan.model.faults[col]}") if missing else ""


def _witness(fam, x, seed: int, value: float, campaign, diverged: bool = False) -> Witness:
    """The scenario of a time: its parameters and seed (replays exactly), the crossing's time in the run."""
    params = fam.parameters(x)
    sc = Scenario(tuple(sorted(params.items())), int(seed), campaign.duration_s,
                  tuple(float(w) for w in fam.window(params)))
    at = params[fam.onset] + value if math.isfinite(value) else math.nan
    why = "; every scenario searched diverged: no crossing time to take" if diverged else ""
    return Witness(fam.id, sc, float(value), float(at), f"{fam.describe(x)}; noise seed {int(seed)}{why}")


def write_times(path, key: str, times) -> None:
    """Keep detection times in ``path`` (YAML, atomically) under ``key`` (what they depend on).

    Parameters
    ----------
    path : path-like
        The file (``OUT/detection_time.yaml``).
    key : str
        A digest of the store, thresholds and search settings they come from.
    times : sequence of DetectionTime
        The times.
    """
    import yaml
    from wcopt.files.outdir import write_text_atomic
    doc = {"kind": "wcopt-detection-times", "key": key, "times": [t.to_dict() for t in times]}
    write_text_atomic(path, yaml.safe_dump(doc, sort_keys=False))


def expected_times(plan, thresholds) -> tuple:
    """``(fault, residual, threshold)`` of each time :func:`detection_times` gives, in its order.

    Parameters
    ----------
    plan : CampaignPlan
        The campaign's expansion.
    thresholds : sequence of float
        J_th per residual (nan: none).

    Returns
    -------
    tuple of tuple
        Per fault (S-bar column order), the residuals that must detect it
        and have a threshold, then ``isolation`` (threshold nan).
    """
    thr = np.asarray(thresholds, dtype=float)
    names = tuple(plan.model.residuals) + (ISOLATION,)
    pairs = sorted({(plan.families[sub.family].column, sub.residual) for sub in _searches(plan, thr)})
    return tuple((plan.model.faults[c], names[k], float(thr[k]) if k < thr.size else math.nan) for c, k in pairs)


def _same(t: DetectionTime, want: tuple) -> bool:
    """A time read back is the one expected (fault, residual, threshold exact) and agrees with its witness."""
    fault, residual, threshold = want
    thr_ok = (math.isnan(t.threshold) and math.isnan(threshold)) or t.threshold == threshold
    return (t.fault, t.residual) == (fault, residual) and thr_ok and t.witness.value == t.time_s


def read_times(path, key: str, expected=None):
    """The detection times kept in ``path`` under ``key``; None when absent, of another key, or malformed.

    Parameters
    ----------
    path : path-like
        The file.
    key : str
        The digest they must have been kept under.
    expected : sequence of tuple, optional
        :func:`expected_times`: the file must hold exactly these times, in
        this order (else None: searched again).

    Returns
    -------
    tuple of DetectionTime or None
    """
    from pathlib import Path
    from wcopt.errors import SpecError
    from wcopt.files.schemas import DetectionTimeDoc
    from wcopt.files.untrusted import load_yaml
    if not Path(path).is_file():
        return None
    try:
        doc, _ = load_yaml(path, "detection times")
        if not isinstance(doc, dict) or doc.get("key") != key or doc.get("kind") != "wcopt-detection-times":
            return None
        for t in doc["times"]:
            DetectionTimeDoc.model_validate(t)
        times = tuple(DetectionTime.from_dict(t) for t in doc["times"])
        if expected is not None and (len(times) != len(expected)
                                     or not all(_same(t, w) for t, w in zip(times, expected))):
            return None
        return times
    except (SpecError, KeyError, TypeError, ValueError):
        return None            # searched again, and the file rewritten
