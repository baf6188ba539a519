"""One family's subproblems: evaluate points through the model, search, keep the best.

The unit of work of every runner (:mod:`wcopt.runner`). An :class:`Evaluator`
answers points already known (the store, or a worker's copy of the
family's committed rows) and simulates the rest in one batch; one
simulation serves every residual's subproblem of the family. Each
subproblem is the best of seeded global searches
(:func:`wcopt.optimize.minimize`), restarted until the best two agree
within a tolerance or a cap is reached, and each point is evaluated under
the campaign's search noise seeds.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from wcopt.model.contract import Scenario
from wcopt.errors import SimulationError
from wcopt.optimize import minimize
from wcopt.scenarios import Family, Subproblem
from wcopt.spec import Campaign

__all__ = ["Run", "SubproblemResult", "Settings", "spread", "restart_plan", "run_points", "row_values", "worst_of", "Evaluator", "solve",
           "solve_family", "settings", "objective_value"]

@dataclass(frozen=True, slots=True)
class Run:
    """One seeded search of a subproblem (a restart).

    Attributes
    ----------
    seed : int
        Restart seed (0, 1, ...).
    method : str
        Its method.
    fun : float
        Its best minimized value.
    nfev : int
        Points it evaluated (each under every search noise seed).
    history : tuple of (int, float)
        ``(nfev, best so far)``.
    """

    seed: int
    method: str
    fun: float
    nfev: int
    history: tuple = ()


@dataclass(frozen=True, slots=True)
class SubproblemResult:
    """The best of a subproblem's seeded searches, and whether they agree.

    Attributes
    ----------
    fun : float
        The minimized value: -J^f candidate (a J^f subproblem) or the window
        minimum (a J^d subproblem), in the residual's unit.
    x : tuple of float
        The point (the family's variables, in their units).
    nfev : int
        Evaluations of the best restart.
    seed : int
        Its seed.
    method : str
        Its method.
    history : tuple of (int, float)
        ``(nfev, best so far)`` of that restart.
    runs : tuple of Run
        Every restart, in order.
    tolerance : float
        Relative agreement asked of the best two restarts [-].
    """

    fun: float
    x: tuple
    nfev: int
    seed: int
    method: str
    history: tuple
    runs: tuple = ()
    tolerance: float = math.nan

    @property
    def value(self) -> float:
        """The bound candidate, ``|fun|``."""
        return abs(self.fun)

    @property
    def evaluations(self) -> int:
        """Points evaluated over all restarts."""
        return sum(r.nfev for r in self.runs) if self.runs else self.nfev

    @property
    def spread(self) -> float:
        """Relative gap between the best two restarts (0 with no variables; nan with one run)."""
        return spread([r.fun for r in self.runs]) if self.runs else math.nan

    @property
    def converged(self) -> bool:
        """Whether the best two restarts agree within ``tolerance``."""
        return bool(self.spread <= self.tolerance)

    def to_dict(self) -> dict:
        """JSON-safe form (what the store keeps)."""
        return {"fun": self.fun, "x": list(self.x), "nfev": self.nfev, "seed": self.seed, "method": self.method,
                "history": [list(h) for h in self.history], "tolerance": self.tolerance,
                "runs": [[r.seed, r.method, r.fun, r.nfev, [list(h) for h in r.history]] for r in self.runs]}

    @classmethod
    def from_dict(cls, d) -> "SubproblemResult":
        """Inverse of :meth:`to_dict` (results stored before restarts were recorded have no runs)."""
        return cls(float(d["fun"]), tuple(float(v) for v in d["x"]), int(d["nfev"]), int(d["seed"]),
                   str(d["method"]), tuple((int(n), float(f)) for n, f in d.get("history", ())),
                   tuple(_run(r) for r in d.get("runs", ())),
                   float(d.get("tolerance", math.nan)))


def _run(r) -> Run:
    """A :class:`Run` from its stored list ``[seed, method, fun, nfev, history]``."""
    hist = tuple((int(n), float(f)) for n, f in r[4]) if len(r) > 4 else ()
    return Run(int(r[0]), str(r[1]), float(r[2]), int(r[3]), hist)


def spread(funs) -> float:
    """Relative gap between the two smallest values of ``funs`` [-].

    0 when they are equal (including two infinities, or both within 1e-12
    of zero), nan with fewer than two values.
    """
    f = sorted(float(v) for v in funs)
    if len(f) < 2:
        return math.nan
    a, b = f[0], f[1]
    if a == b or abs(b - a) <= 1e-12:
        return 0.0
    if not (math.isfinite(a) and math.isfinite(b)):
        return math.inf
    return abs(b - a) / max(abs(a), abs(b))


@dataclass(frozen=True, slots=True)
class Settings:
    """How hard a run searches each subproblem (:func:`settings`).

    Attributes
    ----------
    budget : int
        Points per restart.
    restarts, max_restarts : int
        Restarts at least and at most; more run while the best two disagree.
    tolerance : float
        Relative agreement of the best two restarts that ends the search [-].
    polish : bool
        Local polish of each restart's best point.
    seeds : tuple of int
        Noise seeds of every searched point.
    confirm : bool
        Whether the bounds are confirmed with fresh noise (:mod:`wcopt.confirm`).
    quick : bool
        A quick run (``--quick``): no proof either.
    """

    budget: int
    restarts: int
    max_restarts: int
    tolerance: float
    polish: bool
    seeds: tuple
    confirm: bool
    quick: bool = False


def settings(campaign: Campaign, quick: bool) -> Settings:
    """The search settings of a run.

    quick: budget <= 12, one restart, no polish, one noise realization and no
    confirmation (a smoke test, not a bound).
    """
    opt, seeds = campaign.optimizer, campaign.noise.search_seeds
    if quick:
        return Settings(min(opt.budget, 12), 1, 1, opt.tolerance, False, seeds[:1], False, True)
    random = campaign.noise.scale > 0      # without noise one realization is all there is
    return Settings(opt.budget, opt.restarts, opt.max_restarts, opt.tolerance, opt.polish,
                    seeds if random else seeds[:1], random)


#: Methods that repeat themselves for another seed: their restarts use seeded CRS2.
_DETERMINISTIC = ("direct-l", "mlsl", "grid")


def run_points(sim, duration_s: float, points, thresholds=None):
    """Simulate ``(family, x, seed)`` points in one batch; (BatchOutput, kernel parameters of each point)."""
    params = [fam.parameters(x) for fam, x, _ in points]
    scenarios = [Scenario(tuple(sorted(p.items())), int(seed), float(duration_s), tuple(map(float, fam.window(p))))
                 for (fam, _, seed), p in zip(points, params)]
    return sim.model.evaluate(scenarios, thresholds, simulator=sim), params


def row_values(res, k: int) -> dict:
    """What the store keeps of scenario ``k`` of a :class:`~wcopt.contract.BatchOutput`."""
    return {"sup": res.sup[k].tolist(), "sup_t": res.sup_time_s[k].tolist(), "wmin": res.window_min[k].tolist(),
            "wmin_t": res.window_min_time_s[k].tolist(), "stall": int(res.stall_count[k])}


def worst_of(rows) -> dict:
    """Per residual, the largest sup theta and the smallest window minimum over some stored values."""
    rows = list(rows)
    return {"sup": np.max([r["sup"] for r in rows], axis=0).tolist(),
            "wmin": np.min([r["wmin"] for r in rows], axis=0).tolist()}


class Evaluator:
    """Simulates points of a family under the search's noise seeds, answering known ones first.

    A point's value is :func:`worst_of` its realizations under ``seeds``
    (common to every point: :attr:`Settings.seeds`). ``lookup(family_id, x, seed) ->
    values | None`` and ``sink(rows)`` connect it to the store: the driver
    commits every batch as it is made; a worker keeps its rows in memory
    and returns them to the driver, which commits them.
    """

    def __init__(self, sim, campaign: Campaign, families, lookup, sink, seeds):
        self.sim, self.campaign, self.families = sim, campaign, families
        self.lookup, self.sink = lookup, sink
        self.seeds = tuple(seeds)
        self.n_sim = 0
        self.n_reused = 0

    def __call__(self, sub: Subproblem, X: np.ndarray) -> list[dict]:
        # points are stored per family: one simulation serves every residual's subproblem
        fam = self.families[sub.family]
        found: dict = {}
        todo = []
        for i, x in enumerate(X):
            for seed in self.seeds:
                hit = self.lookup(fam.id, [float(v) for v in x], seed)
                if hit is None:
                    todo.append((i, seed))
                else:
                    found[i, seed] = hit
                    self.n_reused += 1
        if todo:
            self._simulate(sub, fam, X, todo, found)
        return [worst_of(found[i, seed] for seed in self.seeds) for i in range(len(X))]

    def _simulate(self, sub: Subproblem, fam, X, todo, found) -> None:
        t0 = time.perf_counter()
        res, params = run_points(self.sim, self.campaign.duration_s, [(fam, X[i], seed) for i, seed in todo])
        wall = (time.perf_counter() - t0) / len(todo)
        if res.diverged.any():
            b = int(np.flatnonzero(res.diverged)[0])
            raise SimulationError(f"subproblem {sub.id}: simulation diverged at "
                                  f"{Scenario(tuple(sorted(params[b].items())), todo[b][1], 0.0, ()).describe()}")
        rows = []
        for k, (i, seed) in enumerate(todo):
            found[i, seed] = vals = row_values(res, k)
            rows.append((fam.id, [float(v) for v in X[i]], vals, seed, wall))
        self.sink(rows)
        self.n_sim += len(todo)


def restart_plan(method: str, budget: int, k: int) -> tuple[str, int]:
    """(method, budget) of restart ``k`` (0, 1, ...).

    Restart 0 is the campaign's method. DIRECT-L, MLSL and grid are
    deterministic, so later restarts of theirs use seeded CRS2 (nlopt's
    controlled random search, from a random population); the others run
    again with seed k. Restarts from the third on double the budget each
    time, so a subproblem that keeps disagreeing gets searched harder.
    """
    m = method if k == 0 or method not in _DETERMINISTIC else "crs2"
    return m, budget * 2 ** max(0, k - 1)


def _restart(sub: Subproblem, bounds, ev: Evaluator, cfg: Settings, method: str, budget: int, seed: int):
    """One seeded search: (value, nfev, x, history)."""
    if not bounds:
        return objective_value(ev(sub, np.zeros((1, 0)))[0], sub), 1, [], []
    res = minimize(None, bounds, method=method, budget=budget, seed=seed, polish=cfg.polish,
                   vectorized_fun=lambda X: np.array([objective_value(v, sub) for v in ev(sub, np.atleast_2d(X))]),
                   subproblem_id=sub.id)
    return float(res.fun), int(res.nfev), [float(v) for v in res.x], [[int(n), float(f)] for n, f in res.history]


def solve(sub: Subproblem, fam: Family, ev: Evaluator, opt, cfg: Settings) -> SubproblemResult:
    """Seeded global searches of one subproblem until the best two agree (or ``cfg.max_restarts``).

    Restart k runs :func:`restart_plan`'s method and budget with seed k. A
    subproblem without variables is one exact evaluation (spread 0).
    """
    bounds = [(lo, hi) for _, lo, hi, _ in fam.variables]
    best, runs = None, []
    for seed in range(cfg.max_restarts if bounds else 1):
        if seed >= cfg.restarts and spread([r.fun for r in runs]) <= cfg.tolerance:
            break
        method, budget = restart_plan(opt.method, cfg.budget, seed)
        val, nfev, x, hist = _restart(sub, bounds, ev, cfg, method, budget, seed)
        hist = tuple(tuple(h) for h in hist)
        runs.append(Run(seed, method, val, nfev, hist))
        if best is None or val < best[0]:
            best = (val, tuple(x), nfev, seed, method, hist)
    if not bounds:
        runs.append(Run(0, "exact", best[0], 1))     # nothing to search: exact, spread 0
    return SubproblemResult(*best, runs=tuple(runs), tolerance=cfg.tolerance)


def objective_value(vals: dict, sub: Subproblem) -> float:
    """The minimized value of an evaluation: -sup theta_j (J^f) or the window minimum (J^d)."""
    if sub.side == "false":
        return -float(vals["sup"][sub.residual])
    v = float(vals["wmin"][sub.residual])
    return v if math.isfinite(v) else math.inf


def solve_family(state, family: int, sub_ids, quick: bool, lookup, sink, on_done=lambda sid, best, ev: None):
    """Solve the listed subproblems of one family, in order.

    Parameters
    ----------
    state : tuple
        ``(campaign, families, subproblems by id, simulator)``.
    family : int
        Index of the family.
    sub_ids : sequence of str
        Its pending subproblems.
    quick : bool
        See :func:`settings`.
    lookup, sink : callable
        ``lookup(family_id, x, seed) -> values | None`` and ``sink(rows)``, the
        evaluation store or a worker's memory of it.
    on_done : callable
        ``on_done(subproblem_id, best, evaluator)`` after each subproblem.

    Returns
    -------
    results : dict of str to SubproblemResult
        Best result per subproblem.
    evaluator : Evaluator
        Its counters (``n_sim``, ``n_reused``).
    """
    campaign, families, sub_by_id, sim = state
    cfg = settings(campaign, quick)
    ev = Evaluator(sim, campaign, families, lookup, sink, cfg.seeds)
    results = {}
    for sid in sub_ids:
        results[sid] = solve(sub_by_id[sid], families[family], ev, campaign.optimizer, cfg)
        on_done(sid, results[sid], ev)
    return results, ev
