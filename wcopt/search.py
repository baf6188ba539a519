"""One family's subproblems: evaluate points through the model, search, keep the best.

The unit of work of every runner (:mod:`wcopt.runner`). An :class:`Evaluator`
answers points already known (the store, or a worker's copy of the
family's committed rows) and simulates the rest in one batch; one
simulation serves every residual's subproblem of the family. Each
subproblem is the best of seeded global searches
(:func:`wcopt.optimize.minimize`), restarted until the best two agree
within a tolerance or a cap is reached, and each point is evaluated under
the campaign's search noise seeds.

What a runner sends out is a :class:`SearchJob` (picklable: the campaign,
the model's files, the families), whose :meth:`~SearchJob.solve` takes a
:class:`FamilyTask` and gives a :class:`FamilyResult`, and whose
:meth:`~SearchJob.simulate` runs a batch of draws (:func:`simulate_draws`);
it builds the model and its simulator once per process.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import threading
import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from wcopt.kernel.occupancy import KernelCalls, calls_of
from wcopt.model.contract import Scenario
from wcopt.errors import SimulationError
from wcopt.optimize import OptimizeResult, minimize
from wcopt.scenarios import Family, Side, Subproblem
from wcopt.spec import Campaign

__all__ = ["Evaluation", "NewRow", "Worst", "Run", "SubproblemResult", "Settings", "spread", "restart_plan", "run_points",
           "worst_of", "bound_view", "diverged_text", "decoded", "stored_lookup", "Evaluator", "solve", "solve_family", "solve_families", "family_groups",
           "BatchEvaluator", "lock_step", "one_at_a_time",
           "settings",
           "objective_value", "FamilyTask", "FamilyResult", "SearchJob", "simulate_draws"]


@dataclass(frozen=True, slots=True)
class Evaluation:
    """What the store keeps of one simulated scenario: one row, per residual.

    The field names are those of :class:`~wcopt.model.contract.BatchOutput`
    (one of its rows); the store's JSON keeps its own short keys
    (:meth:`to_dict`), so stores written before read the same, bit for bit.

    Attributes
    ----------
    sup : tuple of float, shape (n_residuals,)
        sup over the run of theta_j [residual unit].
    sup_time_s : tuple of float, shape (n_residuals,)
        When it is attained [s].
    window_min : tuple of float, shape (n_residuals,)
        Smallest theta_j in the detection window (nan if none).
    window_min_time_s : tuple of float, shape (n_residuals,)
        When it is attained [s] (nan if no window).
    stall_count : int
        Substeps during which the actuator stalled (0 for linear models).
    diverged : bool
        The simulation diverged (non-finite state): the other fields are
        what the kernel had when it stopped, not results
        (:func:`bound_view` says what they count as).
    """

    sup: tuple
    sup_time_s: tuple
    window_min: tuple
    window_min_time_s: tuple
    stall_count: int = 0
    diverged: bool = False

    @classmethod
    def of(cls, res, k: int) -> "Evaluation":
        """Scenario ``k`` of a :class:`~wcopt.model.contract.BatchOutput`."""
        return cls(tuple(res.sup[k].tolist()), tuple(res.sup_time_s[k].tolist()),
                   tuple(res.window_min[k].tolist()), tuple(res.window_min_time_s[k].tolist()),
                   int(res.stall_count[k]), bool(_diverged(res)[k]))

    def to_dict(self) -> dict:
        """The store's form: ``{"sup", "sup_t", "wmin", "wmin_t": list of float, "stall": int}``.

        A diverged row also has ``"diverged": 1`` (the others are written as
        before it existed, bit for bit).
        """
        d = {"sup": list(self.sup), "sup_t": list(self.sup_time_s), "wmin": list(self.window_min),
             "wmin_t": list(self.window_min_time_s), "stall": self.stall_count}
        if self.diverged:
            d["diverged"] = 1
        return d

    @classmethod
    def from_dict(cls, d) -> "Evaluation":
        """Inverse of :meth:`to_dict` (a row without ``stall`` has 0); rows are checked before (worstcase)."""
        return cls(tuple(float(v) for v in d["sup"]), tuple(float(v) for v in d["sup_t"]),
                   tuple(float(v) for v in d["wmin"]), tuple(float(v) for v in d["wmin_t"]),
                   int(d.get("stall", 0)), d.get("diverged", 0) == 1)


def _diverged(res) -> np.ndarray:
    """``res.diverged`` of a BatchOutput (all False for a stand-in that has no such field)."""
    d = getattr(res, "diverged", None)
    return np.zeros(len(res.sup), dtype=bool) if d is None else d


@dataclass(frozen=True, slots=True)
class NewRow:
    """One new evaluation for the store: the row a search, a confirmation or a validation adds.

    :meth:`wcopt.store.EvaluationStore.record_many` takes these (its
    :class:`~wcopt.store.EvaluationRecord` is the same row read back, with
    its ``row_id``).

    Attributes
    ----------
    family_id : str
        The family the point belongs to.
    x : tuple of float
        The point, in the family's variables (their units).
    values : Evaluation
        What the simulation gave.
    seed : int
        The noise seed of the simulation.
    wall_time_s : float
        Wall time of its simulation [s] (0 where not measured).
    """

    family_id: str
    x: tuple
    values: Evaluation
    seed: int
    wall_time_s: float = 0.0

    @classmethod
    def of(cls, family_id: str, x, res, k: int, seed: int, wall_time_s: float = 0.0) -> "NewRow":
        """Scenario ``k`` of a :class:`~wcopt.model.contract.BatchOutput`, simulated at ``x`` under ``seed``."""
        return cls(family_id, tuple(float(v) for v in x), Evaluation.of(res, k), int(seed), wall_time_s)


@dataclass(frozen=True, slots=True)
class Worst:
    """The worst of a point's evaluations under several noise seeds, per residual.

    Attributes
    ----------
    sup : tuple of float, shape (n_residuals,)
        The largest sup theta_j.
    window_min : tuple of float, shape (n_residuals,)
        The smallest window minimum (nan propagates: no window).
    """

    sup: tuple
    window_min: tuple

    def value(self, side: Side, j: int) -> float:
        """The bound candidate of residual ``j`` on ``side``: sup theta_j (J^f) or the window minimum (J^d)."""
        return float(self.sup[j] if side == Side.FALSE else self.window_min[j])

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
_DETERMINISTIC = ("direct-l", "batched-direct-l", "mlsl", "grid")


def run_points(sim, duration_s: float, points, thresholds=None):
    """Simulate ``(family, x, seed)`` points in one batch; (BatchOutput, kernel parameters of each point)."""
    params = [fam.parameters(x) for fam, x, _ in points]
    scenarios = [Scenario(tuple(sorted(p.items())), int(seed), float(duration_s), tuple(map(float, fam.window(p))))
                 for (fam, _, seed), p in zip(points, params)]
    return sim.model.evaluate(scenarios, thresholds, simulator=sim), params


def bound_view(row: Evaluation, policy: str = "exclude") -> Evaluation:
    """What a row counts as in the bounds under ``on_divergence`` ``policy`` (a row that did not diverge: itself).

    A diverged row under ``exclude`` (or ``fail``, which never gets that far)
    is part of neither bound: sup theta = -inf (below every J^f candidate)
    and window minimum = +inf (above every J^d candidate). Under ``worst``
    its theta is unbounded: sup theta = +inf (J^f = inf), and the window
    minimum +inf as well (an unbounded theta is a detection, it does not
    lower J^d).
    """
    if not row.diverged:
        return row
    n = len(row.sup)
    sup = math.inf if policy == "worst" else -math.inf
    return Evaluation((sup,) * n, (math.nan,) * n, (math.inf,) * n, (math.nan,) * n, row.stall_count, True)


def worst_of(rows, policy: str = "exclude") -> Worst:
    """Per residual, the largest sup theta and the smallest window minimum over some :class:`Evaluation` s.

    Diverged rows count as :func:`bound_view` says under ``policy``.
    """
    rows = [bound_view(r, policy) for r in rows]
    return Worst(tuple(np.max([r.sup for r in rows], axis=0).tolist()),
                 tuple(np.min([r.window_min for r in rows], axis=0).tolist()))


def decoded(records) -> list:
    """Store records (:class:`~wcopt.store.EvaluationRecord`) with their values as :class:`Evaluation`."""
    return [dataclasses.replace(r, values=Evaluation.from_dict(r.values)) for r in records]


def stored_lookup(store):
    """``lookup(family_id, x, seed) -> Evaluation | None`` answering from an evaluation store."""
    def lookup(family_id: str, x, seed: int):
        hit = store.lookup(family_id, x, seed)
        return None if hit is None else Evaluation.from_dict(hit)
    return lookup


def diverged_text(where: str, fam: Family, x, seed: int) -> str:
    """``"<where>: simulation diverged at <scenario> (on_divergence: fail ...)"``: the line a failed run ends with."""
    p = fam.parameters(np.asarray(x, dtype=float))
    return (f"{where}: simulation diverged at {Scenario(tuple(sorted(p.items())), int(seed), 0.0, ()).describe()} "
            "(on_divergence: fail; the store keeps what was simulated; `on_divergence: exclude` or `worst` "
            "carries on and reports where the envelope diverged)")


class Evaluator:
    """Simulates points of a family under the search's noise seeds, answering known ones first.

    A point's value is :func:`worst_of` its realizations under ``seeds``
    (common to every point: :attr:`Settings.seeds`). ``lookup(family_id, x, seed) ->
    Evaluation | None`` and ``sink(rows)`` connect it to the store: the driver
    commits every batch as it is made; a worker keeps its rows in memory
    and returns them to the driver, which commits them.

    A diverged simulation is a row like any other (its
    :attr:`Evaluation.diverged` set), committed with the batch; its value
    is :func:`worst_of`'s under the campaign's ``on_divergence``, and with
    ``fail`` the batch is committed first, then :class:`SimulationError`
    names the subproblem and the scenario (a rerun resumes, and stops there
    again without simulating it).
    """

    def __init__(self, sim, campaign: Campaign, families, lookup, sink, seeds):
        self.sim, self.campaign, self.families = sim, campaign, families
        self.lookup, self.sink = lookup, sink
        self.seeds = tuple(seeds)
        self.policy = getattr(campaign, "on_divergence", "exclude")
        self.n_sim = 0
        self.n_reused = 0
        self.n_diverged = 0

    def __call__(self, sub: Subproblem, X: np.ndarray) -> list[Worst]:
        """The values of the points ``X`` (rows) of one subproblem's family."""
        return self.many([(sub, X)])[0]

    def many(self, requests) -> list[list[Worst]]:
        """The values of several subproblems' points in one batch: each new (point, seed) simulated once.

        Parameters
        ----------
        requests : sequence of (Subproblem, ndarray of shape (n, n_variables))
            Points asked for, per subproblem (of any families).

        Returns
        -------
        list of list of Worst
            Per request, one value per point, in order.
        """
        found: dict = {}
        todo: list = []             # (request index, key): the first request that asks for a new key
        for r, (sub, X) in enumerate(requests):
            fid = self.families[sub.family].id
            for x in X:
                for seed in self.seeds:
                    key = (fid, tuple(float(v) for v in x), seed)
                    if key in found:
                        continue
                    hit = self.lookup(fid, list(key[1]), seed)
                    if hit is None:
                        found[key] = None
                        todo.append((r, key))
                    else:
                        found[key] = hit
                        self.n_reused += 1
        if todo:
            self._simulate(requests, todo, found)
        if self.policy == "fail":
            self._fail_on_divergence(requests, found)
        return [[worst_of([found[(self.families[sub.family].id, tuple(float(v) for v in x), seed)]
                           for seed in self.seeds], self.policy) for x in X] for sub, X in requests]

    def _simulate(self, requests, todo, found) -> None:
        t0 = time.perf_counter()
        points = [(self.families[requests[r][0].family], np.array(key[1]), key[2]) for r, key in todo]
        res, _ = run_points(self.sim, self.campaign.duration_s, points)
        wall = (time.perf_counter() - t0) / len(todo)
        rows = [NewRow.of(key[0], np.array(key[1]), res, k, key[2], wall) for k, (_, key) in enumerate(todo)]
        for row, (_, key) in zip(rows, todo):
            found[key] = row.values
        self.sink(rows)           # diverged rows too, before anything is raised: a rerun resumes
        self.n_sim += len(todo)
        self.n_diverged += int(np.count_nonzero(_diverged(res)))

    def _fail_on_divergence(self, requests, found) -> None:
        """``on_divergence: fail``: one SimulationError line naming the first request's diverged scenario."""
        for sub, X in requests:
            fam = self.families[sub.family]
            for x in X:
                for seed in self.seeds:
                    if found[(fam.id, tuple(float(v) for v in x), seed)].diverged:
                        raise SimulationError(diverged_text(f"subproblem {sub.id}", fam, x, seed))


def restart_plan(method: str, budget: int, k: int) -> tuple[str, int]:
    """(method, budget) of restart ``k`` (0, 1, ...).

    Restart 0 is the campaign's method. DIRECT-L (nlopt's and the batched
    one), MLSL and grid are deterministic, so later restarts of theirs use
    seeded CRS2 (nlopt's controlled random search, from a random
    population); the others run again with seed k. (Batched DIRECT-L
    restarted on boxes warped by seed k found the same local maximum of
    r7's J^f on the paper campaign, 12 % low, at budgets 60 and 120; CRS2
    restarts find the sup.) Restarts from the third on double the budget each
    time, so a subproblem that keeps disagreeing gets searched harder.
    """
    m = method if k == 0 or method not in _DETERMINISTIC else "crs2"
    return m, budget * 2 ** max(0, k - 1)


def _restart(sub: Subproblem, bounds, ev: Evaluator, cfg: Settings, method: str, budget: int,
             seed: int) -> OptimizeResult:
    """One seeded search; without variables, the one exact evaluation as a result of ``method``."""
    if not bounds:
        fun = objective_value(ev(sub, np.zeros((1, 0)))[0], sub)
        finite = math.isfinite(fun)
        return OptimizeResult(x=np.zeros(0), fun=fun, success=finite, status=1 if finite else -1,
                              message="no variables: one exact evaluation", nfev=1, nit=1, method=method,
                              seed=seed, history=(), subproblem_id=sub.id)
    return minimize(None, bounds, method=method, budget=budget, seed=seed, polish=cfg.polish,
                    vectorized_fun=lambda X: np.array([objective_value(v, sub) for v in ev(sub, np.atleast_2d(X))]),
                    subproblem_id=sub.id)


def _run_of(res: OptimizeResult) -> Run:
    """The :class:`Run` record of one restart's result."""
    return Run(int(res.seed), res.method, float(res.fun), int(res.nfev),
               tuple((int(n), float(f)) for n, f in res.history))


def solve(sub: Subproblem, fam: Family, ev, opt, cfg: Settings) -> SubproblemResult:
    """Seeded global searches of one subproblem until the best two agree (or ``cfg.max_restarts``).

    Restart k runs :func:`restart_plan`'s method and budget with seed k. A
    subproblem without variables is one exact evaluation (spread 0).
    """
    bounds = [(lo, hi) for _, lo, hi, _ in fam.variables]
    best: tuple[Run, OptimizeResult] | None = None
    runs: list[Run] = []
    for seed in range(cfg.max_restarts if bounds else 1):
        if seed >= cfg.restarts and spread([r.fun for r in runs]) <= cfg.tolerance:
            break
        method, budget = restart_plan(opt.method, cfg.budget, seed)
        res = _restart(sub, bounds, ev, cfg, method, budget, seed)
        runs.append(_run_of(res))
        if best is None or runs[-1].fun < best[0].fun:
            best = (runs[-1], res)
    assert best is not None      # at least one restart ran
    run, res = best
    if not bounds:
        runs.append(Run(0, "exact", run.fun, 1))     # nothing to search: exact, spread 0
    return SubproblemResult(run.fun, tuple(float(v) for v in res.x), run.nfev, run.seed, run.method, run.history,
                            runs=tuple(runs), tolerance=cfg.tolerance)


class _Aborted(Exception):
    """Raised in a subproblem's thread when the lock-step batch it waits for failed."""


class _Asker:
    """What one subproblem's search sees as its evaluator: each call waits for the lock-step batch."""

    def __init__(self, step: "_LockStep", index: int) -> None:
        self.step, self.index = step, index

    def __call__(self, sub: Subproblem, X: np.ndarray) -> list[Worst]:
        return self.step.ask(self.index, sub, X)


class _LockStep:
    """Gathers the points the searches of several subproblems ask for into one batch per round.

    Each search runs in its own thread and blocks in :meth:`ask`; the calling
    thread (:func:`lock_step`) waits until every live search has asked or
    finished, evaluates all requests at once in search order
    (:meth:`Evaluator.many`: the store and the sink are touched only by it),
    and hands each search its values. A point's value does not depend on the
    batch it is simulated in, so each search follows the path it would follow
    alone, whatever else runs beside it.
    """

    def __init__(self, n: int) -> None:
        self.cv = threading.Condition()
        self.requests: dict = {}          # search index -> (sub, X)
        self.answers: dict = {}           # search index -> list of Worst
        self.finished: dict = {}          # search index -> (result, exception)
        self.live = n
        self.failed = False

    def ask(self, index: int, sub: Subproblem, X: np.ndarray) -> list[Worst]:
        with self.cv:
            self.requests[index] = (sub, X)
            self.cv.notify_all()
            self.cv.wait_for(lambda: index in self.answers or self.failed)
            if self.failed:
                raise _Aborted()
            return self.answers.pop(index)

    def finish(self, index: int, result, exc) -> None:
        with self.cv:
            self.finished[index] = (result, exc)
            self.live -= 1
            self.cv.notify_all()

    def round(self) -> tuple[dict, dict]:
        """Wait until every live search asked or finished; (requests, newly finished), both taken."""
        with self.cv:
            self.cv.wait_for(lambda: len(self.requests) == self.live)
            requests, self.requests = self.requests, {}
            done, self.finished = self.finished, {}
            return requests, done

    def answer(self, values: dict) -> None:
        with self.cv:
            self.answers.update(values)
            self.cv.notify_all()

    def abort(self) -> None:
        with self.cv:
            self.failed = True
            self.cv.notify_all()


class BatchEvaluator(Protocol):
    """What :func:`lock_step` evaluates batches with: :class:`Evaluator`, or another ``many``."""

    def many(self, requests) -> list:
        """Per ``(subproblem, points)`` request, one value per point, in order."""


def lock_step(ev: BatchEvaluator, searches, on_done=lambda i, result: None) -> list:
    """Run searches side by side, their points evaluated in one batch per round.

    Parameters
    ----------
    ev : BatchEvaluator
        Evaluates the batches (in this thread only): an :class:`Evaluator`,
        or any object with its ``many``.
    searches : sequence of callable
        ``search(evaluator) -> result``; each calls ``evaluator(sub, X)`` for
        the values of points, as :func:`solve` does.
    on_done : callable
        ``on_done(index, result)``, in this thread, as each search ends
        (in index order among those ending in the same round).

    Returns
    -------
    list
        The searches' results, in order.

    Raises
    ------
    Exception
        The first error of a search (in index order) or of an evaluation;
        the other searches are stopped first.
    """
    if len(searches) == 1:           # nothing to run beside: no thread
        result = searches[0](ev)
        on_done(0, result)
        return [result]
    step = _LockStep(len(searches))

    def run(i: int) -> None:
        try:
            step.finish(i, searches[i](_Asker(step, i)), None)
        except BaseException as exc:     # noqa: BLE001 - handed to the driving thread, raised there
            step.finish(i, None, exc)

    threads = [threading.Thread(target=run, args=(i,), daemon=True, name=f"wcopt-search-{i}")
               for i in range(len(searches))]
    for t in threads:
        t.start()
    results: dict = {}
    try:
        while len(results) < len(searches):
            requests, done = step.round()
            for i in sorted(done):
                result, exc = done[i]
                if exc is not None and not isinstance(exc, _Aborted):
                    raise exc
                results[i] = result
                on_done(i, result)
            if requests:
                order = sorted(requests)
                values = ev.many([requests[i] for i in order])
                step.answer(dict(zip(order, values)))
    except BaseException:
        step.abort()
        for t in threads:
            t.join()
        raise
    for t in threads:
        t.join()
    return [results[i] for i in range(len(searches))]


def one_at_a_time(ev: Evaluator, searches, on_done=lambda i, result: None) -> list:
    """Run searches one after the other (the schedule before lock-step; ``WCOPT_LOCKSTEP=0``, for benchmarks).

    Parameters and results as :func:`lock_step`'s.
    """
    results = []
    for i, search in enumerate(searches):
        results.append(search(ev))
        on_done(i, results[-1])
    return results


def objective_value(worst: Worst, sub: Subproblem) -> float:
    """The minimized value of a point: -sup theta_j (J^f) or the window minimum (J^d, inf without a window)."""
    v = worst.value(sub.side, sub.residual)
    if sub.side == Side.FALSE:
        return -v
    return v if math.isfinite(v) else math.inf


def solve_family(job: "SearchJob", family: int, sub_ids, lookup, sink, on_done=lambda sid, best, ev: None):
    """Solve the listed subproblems of one family side by side (:func:`lock_step`).

    Their searches advance together, so one kernel call carries the points
    of all of them; ``WCOPT_LOCKSTEP=0`` runs them one after the other
    (:func:`one_at_a_time`), as before, with the same results.

    Parameters
    ----------
    job : SearchJob
        The campaign's search (its simulator, families and subproblems).
    family : int
        Index of the family.
    sub_ids : sequence of str
        Its pending subproblems.
    lookup, sink : callable
        ``lookup(family_id, x, seed) -> Evaluation | None`` and ``sink(rows)``
        (rows ``(family_id, x, Evaluation, seed, wall_time_s)``, the argument
        order of :meth:`wcopt.store.EvaluationStore.record`), the evaluation
        store or a worker's memory of it.
    on_done : callable
        ``on_done(subproblem_id, best, evaluator)`` after each subproblem.

    Returns
    -------
    results : dict of str to SubproblemResult
        Best result per subproblem.
    evaluator : Evaluator
        Its counters (``n_sim``, ``n_reused``).
    """
    return solve_families(job, [(family, tuple(sub_ids))], lookup, sink, on_done)


def solve_families(job: "SearchJob", tasks, lookup, sink, on_done=lambda sid, best, ev: None):
    """Solve the pending subproblems of several families, all side by side (:func:`lock_step`).

    Parameters and results as :func:`solve_family`'s; ``tasks`` is a
    sequence of ``(family index, subproblem ids)``.
    """
    campaign = job.campaign
    cfg = settings(campaign, job.quick)
    ev = Evaluator(job.simulator(), campaign, job.families, lookup, sink, cfg.seeds)
    sub_by_id = {s.id: s for s in job.subproblems}
    subs = [sub_by_id[sid] for _, ids in tasks for sid in ids]
    searches = [functools.partial(solve, sub, job.families[sub.family], opt=campaign.optimizer, cfg=cfg)
                for sub in subs]
    schedule = lock_step if os.environ.get("WCOPT_LOCKSTEP", "1") != "0" else one_at_a_time
    results = schedule(ev, searches, lambda i, res: on_done(subs[i].id, res, ev))
    return {sub.id: res for sub, res in zip(subs, results)}, ev


def family_groups(tasks, n_subproblems, n_seeds: int, lanes: int = 64) -> list[list]:
    """Consecutive families grouped so that each group's searches ask for about ``lanes`` scenarios at once.

    Parameters
    ----------
    tasks : sequence
        The families' tasks, in order.
    n_subproblems : callable
        ``n_subproblems(task) -> int``: its pending subproblems.
    n_seeds : int
        Noise realizations per point.
    lanes : int
        Scenarios that fill a kernel block.

    Returns
    -------
    list of list
        The tasks, in order, in groups of at least ``lanes`` scenarios per
        round (one point per search), the last group possibly fewer.
    """
    groups: list[list] = [[]]
    count = 0
    for task in tasks:
        if count >= lanes:
            groups.append([])
            count = 0
        groups[-1].append(task)
        count += n_subproblems(task) * n_seeds
    return [g for g in groups if g]


# ------------------------------------------------------------------------ the work a runner sends out

@dataclass(frozen=True, slots=True)
class FamilyTask:
    """One family's pending subproblems: the item a runner gives :meth:`SearchJob.solve`.

    Attributes
    ----------
    family : int
        Index of the family.
    subproblem_ids : tuple of str
        Its pending subproblems, in order.
    known : tuple of EvaluationRecord
        The family's committed evaluations, values as :class:`Evaluation`
        (:func:`decoded`): a worker answers them without the store (which
        only the driver writes) and never recomputes a committed point.
        Empty for a task solved against the store itself.
    """

    family: int
    subproblem_ids: tuple
    known: tuple = ()


@dataclass(frozen=True, slots=True)
class FamilyResult:
    """What solving one :class:`FamilyTask` gave.

    Attributes
    ----------
    family : int
        Index of the family.
    rows : tuple of NewRow
        New evaluations to commit; empty when they were committed as they
        were made.
    results : dict of str to SubproblemResult
        Best result per subproblem.
    reused : int
        Points answered from what was known.
    simulated : int
        Evaluations it added.
    kernel : KernelCalls
        The kernel calls it made, in the process that solved it (the
        driver sums them: :mod:`wcopt.kernel.occupancy`).
    """

    family: int
    rows: tuple
    results: dict
    reused: int
    simulated: int
    kernel: KernelCalls = KernelCalls()


class _State:
    """A job's model and its simulator (built on first use), once per process."""

    def __init__(self, model) -> None:
        self.model = model
        self._sim = None
        self.drawn = KernelCalls()      # the driver's: kernel calls of the draws simulate_draws brought back

    def simulator(self):
        if self._sim is None:
            self._sim = self.model.simulator()
        return self._sim


#: The state of the job this worker process last ran, by its store hash (one at a time).
_STATES: dict = {}


def _worker_state(job: "SearchJob") -> _State:
    """Load the job's model from the model files it carries, once per process."""
    if job.store_hash not in _STATES:
        from wcopt.kernel.codegen import cache_root
        from wcopt.model.loader import bundle_sha, load_model
        # the driver's model files, written where this worker can import them (content-addressed)
        folder = cache_root() / "models" / bundle_sha(job.bundle)[:20]
        folder.mkdir(parents=True, exist_ok=True)
        for name, text in job.bundle:
            target = folder / name
            if not target.exists() or target.read_text(encoding="utf-8") != text:
                tmp = target.with_suffix(f".{os.getpid()}.tmp")
                tmp.write_text(text, encoding="utf-8")
                os.replace(tmp, target)
        from wcopt.adaptive.model import adapt_for
        model = adapt_for(job.campaign, load_model(f"{folder / job.model_file}:{job.model_function}"))
        _STATES.clear()
        _STATES[job.store_hash] = _State(model)
    return _STATES[job.store_hash]


@dataclass(frozen=True, slots=True)
class SearchJob:
    """A campaign's work in picklable form: its families' searches and its draws' simulations.

    What a runner's workers need, and nothing of the driver's files: the
    campaign, the model's source files and the expansion (families and
    subproblems, so a worker does not expand again). The driver's job holds
    the live model (:meth:`of`); a pickled copy leaves it behind and loads
    the model from :attr:`bundle`, once per process (keyed by the store hash).

    Attributes
    ----------
    store_hash : str
        The run's store hash (campaign, model files, ``--quick``, kernel).
    campaign : Campaign
        The campaign.
    quick : bool
        A ``--quick`` run (:func:`settings`).
    model_file, model_function : str
        The model file's name in :attr:`bundle` and its function.
    bundle : tuple of (str, str)
        ``(file name, text)`` of the model file and the files it imports.
    families : tuple of Family
        The campaign's families.
    subproblems : tuple of Subproblem
        Their subproblems.
    live : object
        This process's model state, or None (a worker's copy).
    """

    store_hash: str
    campaign: Campaign
    quick: bool
    model_file: str
    model_function: str
    bundle: tuple
    families: tuple
    subproblems: tuple
    live: object = dataclasses.field(default=None, compare=False, repr=False)

    @classmethod
    def of(cls, plan, campaign: Campaign, quick: bool) -> "SearchJob":
        """The job of a :class:`~wcopt.worstcase.CampaignPlan`, holding its live model."""
        return cls(plan.store_hash, campaign, quick, plan.model_path.name, plan.model_func, tuple(plan.bundle),
                   tuple(plan.families), tuple(plan.subs), _State(plan.model))

    def __reduce__(self):
        fields = (f.name for f in dataclasses.fields(self) if f.name != "live")     # without the live model
        return type(self), tuple(getattr(self, name) for name in fields)

    def simulator(self):
        """The model's simulator, built once per process (a worker loads the model first)."""
        return (self.live if self.live is not None else _worker_state(self)).simulator()

    def solve(self, task: FamilyTask) -> FamilyResult:
        """A family's pending subproblems answered from ``task.known``; returns the new rows.

        For a worker: it never opens the store, and returns the rows for the
        driver to commit.
        """
        return self.solve_group((task,))

    def solve_group(self, tasks) -> FamilyResult:
        """Several families' pending subproblems, side by side (:func:`solve_families`), as :meth:`solve`.

        Parameters
        ----------
        tasks : sequence of FamilyTask
            The families, each with its committed rows.

        Returns
        -------
        FamilyResult
            Of the first family's index, with every family's new rows and results.
        """
        mem = {(self.families[t.family].id, tuple(float(v) for v in r.x), int(r.seed)): r.values
               for t in tasks for r in t.known}
        rows: list = []

        def sink(new) -> None:
            for r in new:
                mem[(r.family_id, r.x, r.seed)] = r.values
            rows.extend(new)

        before = calls_of(self.simulator())
        results, ev = solve_families(self, [(t.family, t.subproblem_ids) for t in tasks],
                                     lambda fid, x, seed: mem.get((fid, tuple(x), int(seed))), sink)
        return FamilyResult(tasks[0].family, tuple(rows), results, ev.n_reused, len(rows),
                            calls_of(self.simulator()) - before)

    def simulate(self, draws, thresholds=None):
        """The :class:`~wcopt.model.contract.BatchOutput` of ``(family index, x, seed)`` draws.

        ``thresholds``: J_th per residual, for the first-crossing times.
        """
        points = [(self.families[f], x, seed) for f, x, seed in draws]
        return run_points(self.simulator(), self.campaign.duration_s, points, thresholds)[0]

    def _simulate_counted(self, draws, thresholds=None) -> tuple:
        """(:meth:`simulate`'s BatchOutput, the KernelCalls it made here)."""
        before = calls_of(self.simulator())
        return self.simulate(draws, thresholds), calls_of(self.simulator()) - before

    @property
    def drawn(self) -> KernelCalls:
        """Kernel calls of every batch :func:`simulate_draws` ran for this job, wherever it ran (the driver's job)."""
        return self.live.drawn if isinstance(self.live, _State) else KernelCalls()


def simulate_draws(runner, job: SearchJob, batches, thresholds=None):
    """Batch outputs of batches of draws, in order, through ``runner``.

    Parameters
    ----------
    runner : callable
        A runner (:mod:`wcopt.runner`): here, or in its workers.
    job : SearchJob
        The campaign's job.
    batches : sequence of list of (int, sequence of float, int)
        ``(family index, point, noise seed)`` draws.
    thresholds : array_like, optional
        J_th per residual, for the first-crossing times.

    Returns
    -------
    iterator of BatchOutput
        One per batch, in order; their kernel calls are added to ``job.drawn``.
    """
    for out, calls in runner(functools.partial(job._simulate_counted, thresholds=thresholds), batches):
        if isinstance(job.live, _State):
            job.live.drawn = job.live.drawn + calls
        yield out
