"""The margin-time front: points, Pareto masks, the NSGA-II screening and the choice of points to verify.

A tuning point is a weight vector (alpha, beta, gamma; the bank's) and a
detection delay. Its two objectives are the smallest normalized margin
``min_j (J^d_j - J^f_j) / J^d_j`` (maximized) and the worst-case detection
(or isolation) time (minimized). :func:`screen` searches them with pymoo's
NSGA-II on a replayed pool (:mod:`wcopt.tuning.pool`: estimates, cheap);
:func:`select` picks the points that a worst-case campaign each then
verifies (:mod:`wcopt.tuning.tune`); the front reported is that of the
verified points (:func:`pareto_mask`), not of the estimates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wcopt.tuning.pool import Pool, estimates

__all__ = ["VARIABLES", "TuningPoint", "TuningResult", "pareto_mask", "screen", "select"]

#: The tunable quantities, in the order of a point's vector: (name, unit).
VARIABLES = (("alpha", "-"), ("beta", "1/s"), ("gamma", "1/s"), ("delay_s", "s"))

#: A time that cannot be had (not detected) ranks after every real one in the screening [s].
_LATE_S = 1e6


@dataclass(frozen=True, slots=True)
class TuningPoint:
    """One verified point of the front: its settings, the screening's estimate and its worst-case campaign.

    Attributes
    ----------
    index : int
        Its number (0: the campaign's own settings, the baseline).
    values : tuple of float
        alpha [-], beta [1/s], gamma [1/s], delay_s [s] (:data:`VARIABLES`).
    estimated_margin, estimated_time_s : float
        The screening's estimate of the two objectives (nan for the baseline if not screened).
    smallest_margin : float
        Verified: the smallest normalized margin over the residuals [-].
    worst_time_s : float
        Verified: the worst-case detection (or isolation) time [s] (inf: not detected).
    margins : tuple of float
        Normalized margin per residual [-].
    times_s : tuple of float
        Worst-case detection time per residual over the faults it must detect [s] (nan: none).
    isolation_s : tuple of float
        Worst-case isolation time per fault [s].
    folder : str
        Its run's folder, relative to the tuning folder.
    simulations : int
        Simulations its campaign and its detection times made.
    wall_s : float
        Wall time of its campaign [s].
    front : bool
        Not dominated by another verified point.
    """

    index: int
    values: tuple
    estimated_margin: float
    estimated_time_s: float
    smallest_margin: float
    worst_time_s: float
    margins: tuple
    times_s: tuple
    isolation_s: tuple
    folder: str
    simulations: int
    wall_s: float
    front: bool = False

    @property
    def settings(self) -> dict:
        """``{alpha, beta, gamma, delay_s}``."""
        return {name: float(v) for (name, _), v in zip(VARIABLES, self.values)}

    def to_dict(self) -> dict:
        """JSON-safe form (non-finite floats as they are: :func:`wcopt.files.export.strict_json` maps them)."""
        return {"index": self.index, **self.settings, "estimated": {"smallest_margin": self.estimated_margin,
                                                                   "worst_time_s": self.estimated_time_s},
                "smallest_margin": self.smallest_margin, "worst_time_s": self.worst_time_s,
                "margins": list(self.margins), "times_s": list(self.times_s), "isolation_s": list(self.isolation_s),
                "folder": self.folder, "simulations": self.simulations, "wall_s": self.wall_s, "front": self.front}


@dataclass(frozen=True, slots=True)
class TuningResult:
    """What ``wcopt tune`` found: every verified point, the front among them, the baseline and the choice.

    Attributes
    ----------
    campaign : str
        The campaign's name.
    residuals, faults : tuple of str
        Names.
    ranges : dict
        ``name -> (min, max)`` of each tuned quantity (fixed ones min == max).
    time_objective : str
        ``detection_time`` or ``isolation_time``.
    points : tuple of TuningPoint
        Baseline first.
    chosen : int or None
        Index of the point that best improves the smallest margin, to a
        positive one, without a longer worst-case time than the baseline's
        (None: no such point).
    screening : dict
        Pool size, NSGA-II population, generations and estimates made, wall time [s].
    simulations : int
        Every simulation the tuning made (replay, campaigns, times).
    wall_s : float
        Wall time [s].
    """

    campaign: str
    residuals: tuple
    faults: tuple
    ranges: dict
    time_objective: str
    points: tuple
    chosen: int | None
    screening: dict
    simulations: int
    wall_s: float

    @property
    def baseline(self) -> TuningPoint:
        """The campaign's own settings."""
        return self.points[0]

    @property
    def front(self) -> tuple:
        """The verified points that no other dominates, by increasing worst-case time."""
        return tuple(sorted((p for p in self.points if p.front), key=lambda p: (p.worst_time_s, -p.smallest_margin)))

    def residual_front(self, j: int) -> tuple:
        """Indices of the points on residual ``j``'s own front (its margin against its detection time)."""
        m = np.array([p.margins[j] for p in self.points])
        t = np.array([p.times_s[j] for p in self.points])
        keep = pareto_mask(m, np.nan_to_num(t, nan=0.0))
        return tuple(p.index for p, k in zip(self.points, keep) if k)

    def words(self) -> str:
        """A few lines: the baseline, the front's span, the choice against the baseline."""
        b = self.baseline
        tname = self.time_objective.replace("_", " ")
        lines = [f"baseline {_settings_text(b)}: smallest normalized margin {b.smallest_margin:.4g}, "
                 f"worst-case {tname} {b.worst_time_s:.4g} s",
                 f"{len(self.points)} points verified by a worst-case campaign each; {len(self.front)} on the front"]
        better = [p for p in self.points[1:] if p.smallest_margin > b.smallest_margin
                  and p.worst_time_s <= b.worst_time_s]
        if self.chosen is None and better:      # improved, but a residual still has J^f above J^d
            c = max(better, key=lambda p: (p.smallest_margin, -p.worst_time_s))
            lines.append(f"none chosen: no verified point reaches a positive smallest normalized margin (J^f below "
                         f"J^d for every residual) without a longer worst-case {tname} than the baseline's; the "
                         f"best, p{c.index:02d} {_settings_text(c)}, raises it from {b.smallest_margin:.4g} to "
                         f"{c.smallest_margin:.4g}")
        elif self.chosen is None:
            lines.append("no verified point improves the smallest margin without a longer worst-case "
                         f"{tname} than the baseline's")
        else:
            c = self.points[self.chosen]
            lines.append(f"chosen p{c.index:02d} {_settings_text(c)}: smallest normalized margin "
                         f"{c.smallest_margin:.4g} (baseline {b.smallest_margin:.4g}), worst-case {tname} "
                         f"{c.worst_time_s:.4g} s (baseline {b.worst_time_s:.4g} s)")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """The ``tuning.json`` document."""
        return {"kind": "wcopt-tuning", "schema_version": 1, "campaign": self.campaign,
                "residuals": list(self.residuals), "faults": list(self.faults),
                "ranges": {k: list(v) for k, v in self.ranges.items()}, "time_objective": self.time_objective,
                "baseline": 0, "chosen": self.chosen, "front": [p.index for p in self.front],
                "residual_fronts": {r: list(self.residual_front(j)) for j, r in enumerate(self.residuals)},
                "points": [p.to_dict() for p in self.points], "screening": dict(self.screening),
                "simulations": self.simulations, "wall_s": self.wall_s}


def _settings_text(p: TuningPoint) -> str:
    s = p.settings
    return f"(alpha {s['alpha']:.4g}, beta {s['beta']:.4g}, gamma {s['gamma']:.4g}, delay {s['delay_s']:.4g} s)"


def pareto_mask(margin, time_s) -> np.ndarray:
    """Points not dominated (a larger or equal margin and a shorter or equal time, one of them strictly).

    Parameters
    ----------
    margin : array_like, shape (n,)
        To maximize (nan ranks worst).
    time_s : array_like, shape (n,)
        To minimize (nan ranks worst).

    Returns
    -------
    ndarray of bool, shape (n,)

    Examples
    --------
    >>> pareto_mask([0.5, 0.4, 0.6, 0.6], [1.0, 0.5, 2.0, 3.0]).tolist()
    [True, True, True, False]
    """
    m = np.nan_to_num(np.asarray(margin, dtype=float), nan=-np.inf)
    t = np.nan_to_num(np.asarray(time_s, dtype=float), nan=np.inf)
    geq = (m[None, :] >= m[:, None]) & (t[None, :] <= t[:, None])
    strict = (m[None, :] > m[:, None]) | (t[None, :] < t[:, None])
    return ~(geq & strict).any(axis=1)


def _objectives(pool: Pool, X, fixed, spec, campaign) -> np.ndarray:
    """The screening's (-smallest margin, worst time) of each row of ``X`` (one pass over the pool for all)."""
    pts = np.array([[dict(fixed, **dict(zip(spec["names"], row)))[n] for n, _ in VARIABLES] for row in X])
    ests = estimates(pool, pts, campaign.detection_window.length_s, campaign.threshold_policy.kind,
                     campaign.threshold_policy.factor)
    F = np.empty((len(pts), 2))
    for q, est in enumerate(ests):
        t, m = est.worst_time(spec["time"]), est.smallest_margin
        F[q] = (-(max(m, -1e3) if not math.isnan(m) else -1e3), t if math.isfinite(t) else _LATE_S)
    return F


def screen(pool: Pool, tuning, campaign, ranges: dict, progress=lambda m: None):
    """NSGA-II (pymoo) on the pool's estimates: the final population, its objectives.

    Parameters
    ----------
    pool : Pool
        Replayed scenarios.
    tuning : wcopt.spec.Tuning
        Population, generations, seed, objectives.
    campaign : Campaign
        Window length and threshold policy.
    ranges : dict
        ``name -> (min, max)`` for each of :data:`VARIABLES`.
    progress : callable
        One-line messages.

    Returns
    -------
    X : ndarray, shape (n, 4)
        Points (alpha, beta, gamma, delay_s).
    F : ndarray, shape (n, 2)
        Estimated (-smallest margin, worst time [s]).
    n_eval : int
        Estimates made.
    """
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.core.problem import Problem
    from pymoo.optimize import minimize

    names = [n for n, _ in VARIABLES if ranges[n][1] > ranges[n][0]]
    fixed = {n: ranges[n][0] for n, _ in VARIABLES if n not in names}
    spec = {"names": names, "time": tuning.time_objective}

    class _Problem(Problem):
        def __init__(self) -> None:
            super().__init__(n_var=len(names), n_obj=2, xl=np.array([ranges[n][0] for n in names]),
                             xu=np.array([ranges[n][1] for n in names]))

        def _evaluate(self, x, out, *args, **kwargs) -> None:
            out["F"] = _objectives(pool, x, fixed, spec, campaign)

    res = minimize(_Problem(), NSGA2(pop_size=tuning.population), ("n_gen", tuning.generations),
                   seed=int(tuning.seed), verbose=False)
    Xs, F = res.pop.get("X"), res.pop.get("F")
    X = np.array([[dict(fixed, **dict(zip(names, row)))[n] for n, _ in VARIABLES] for row in Xs])
    progress(f"screening: {res.algorithm.evaluator.n_eval} estimates on a pool of {pool.size} scenarios")
    return X, F, int(res.algorithm.evaluator.n_eval)


def select(X: np.ndarray, F: np.ndarray, n: int) -> list[int]:
    """Up to ``n`` rows to verify: the estimated front first, spread along the margin, then the next ranks.

    Parameters
    ----------
    X : ndarray, shape (m, 4)
        Candidate points.
    F : ndarray, shape (m, 2)
        Their (-margin, time).
    n : int
        How many.

    Returns
    -------
    list of int
        Row indices, distinct points only.
    """
    from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting
    seen: set = set()
    chosen: list[int] = []
    for front in NonDominatedSorting().do(F):
        uniq = []
        for i in sorted((int(i) for i in front), key=lambda i: (F[i, 1], F[i, 0])):   # by time along the front
            if tuple(X[i]) not in seen:
                seen.add(tuple(X[i]))
                uniq.append(i)
        room = n - len(chosen)
        if len(uniq) <= room:
            chosen.extend(uniq)
        else:                                   # evenly along the front, both ends kept
            chosen.extend(uniq[k] for k in np.unique(np.round(np.linspace(0, len(uniq) - 1, room)).astype(int)))
        if len(chosen) >= n:
            break
    return chosen[:n]
