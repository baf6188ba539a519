"""One interface over global optimizers on a box, with a local polish.

:func:`minimize` minimizes a deterministic scalar function over a box
``lo <= x <= hi`` with one of :data:`METHODS` and a hard evaluation budget;
worst-case searches maximize ``theta`` by minimizing ``-theta``. It returns
an :class:`OptimizeResult` with scipy's field names.

Rules shared by every method:

- **Budget.** ``nfev <= budget``, always. Every call of ``fun`` counts one
  evaluation and every row of a ``vectorized_fun`` call counts one; the
  wrapper refuses to evaluate past the budget, whatever the method would do.
- **Normalized coordinates.** Methods search ``u`` in ``[0, 1]^dim``;
  ``fun`` is called at ``x = lo + u (hi - lo)``, clipped into the box. The
  returned ``x`` is the exact point that produced ``fun`` (a witness).
- **Determinism.** Same arguments and seed, same result: nlopt's generator is
  reseeded with ``nlopt.srand(seed)`` before each nlopt run, scipy methods
  and the baselines get ``numpy.random.default_rng(seed)`` streams.
- **Non-finite values.** NaN ranks as ``+inf`` (worse than every finite
  value); it still counts in ``nfev``. nlopt's algorithms fail on infinite
  values, so they see ``+-1e300`` instead.
- **Polish.** With ``polish=True``, :data:`POLISH_SHARE` of the budget is kept
  for a bounded local search (nlopt ``LN_BOBYQA``; ``LN_SBPLX`` in 1-D, where
  BOBYQA is not defined) from the best point; whatever the global phase
  leaves unused goes to the polish too.

Methods
-------
``direct-l``                nlopt ``GN_DIRECT_L`` (deterministic; ignores ``x0``)
``batched-direct-l``        :func:`wcopt.methods.direct.batched_direct` (locally biased, eps 0): every
                            new centre of an iteration in one ``vectorized_fun`` call; seed k > 0
                            runs it on the box warped per axis by ``u = v ** a`` (``a`` seeded in
                            [1/2, 2]), so restarts sample other points
``crs2``                    nlopt ``GN_CRS2_LM``
``mlsl``                    nlopt ``G_MLSL_LDS``, local ``LN_BOBYQA`` (1-D: ``LN_SBPLX``)
``isres``                   nlopt ``GN_ISRES``
``differential_evolution``  scipy, ``vectorized=True`` when ``vectorized_fun`` is given
``dual_annealing``          scipy (its own L-BFGS-B local steps)
``monte_carlo``             uniform samples, one batch
``latin_hypercube``         ``scipy.stats.qmc.LatinHypercube``, one batch

The default, :data:`DEFAULT_METHOD` = ``direct-l``, was chosen on
``benchmarks/worstcase.py`` (J^f of r1 of the paper's linear model over the actuator gain,
doublet amplitude and width; its sup is known in closed form). With the
polish, only ``direct-l`` and ``mlsl`` were within 0.1 % on every seed at 50
evaluations and had no failing seed among 20 at 200 (``crs2`` ended 2 runs in
20 at the other local maximum, 32 % low). ``direct-l`` then reaches the sup
to rounding from 100 evaluations and draws no random numbers, so one run is
the whole answer; ``mlsl`` is better without the polish (50 against 200
evaluations) but, unpolished, its result does not improve monotonically with
the budget.
Neither wins everywhere: on a 4-D Rastrigin-like function neither found the
global minimum in 6,400 evaluations where ``dual_annealing`` did, so
campaigns with many local maxima should restart with a second method.
"""

from __future__ import annotations

import math
import operator
import warnings
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from wcopt.files.codec import decode_float, encode_float
from wcopt.errors import SpecError

__all__ = ["METHODS", "DEFAULT_METHOD", "POLISH_SHARE", "OptimizeResult", "minimize"]

#: Names accepted by :func:`minimize`.
METHODS = ("direct-l", "batched-direct-l", "crs2", "mlsl", "isres", "differential_evolution", "dual_annealing",
           "monte_carlo", "latin_hypercube", "grid")

#: Method used when a campaign names none (see the module docstring for why).
DEFAULT_METHOD = "direct-l"

#: Share of the budget kept for the local polish when ``polish=True``.
POLISH_SHARE = 0.2

_NLOPT_BIG = 1e300          # what nlopt sees instead of +-inf (it fails on infinities)

_STATUS_BUDGET = 0          # the budget was used up
_STATUS_CONVERGED = 1       # the method stopped on its own criterion first
_STATUS_NO_FINITE = -1      # no evaluation gave a finite value


class _BudgetExhausted(Exception):
    """Raised by the counting wrapper when a method asks past the budget."""


def _unhex(v) -> float:
    return decode_float(v) if isinstance(v, str) else float(v)


@dataclass(frozen=True, slots=True)
class OptimizeResult:
    """Outcome of one :func:`minimize` run (scipy's names plus provenance).

    Attributes
    ----------
    x : ndarray, shape (dim,)
        Best point, in the caller's units; exactly the point whose value is
        ``fun`` (replaying ``fun(x)`` gives ``fun`` again). Read-only.
    fun : float
        Best objective value found; ``inf`` if no evaluation was finite.
    success : bool
        ``status >= 0``: a finite value was found.
    status : int
        ``0`` the budget was used up; ``1`` the method stopped on its own
        criterion before the budget; ``-1`` no finite value was found.
    message : str
        Human-readable reason for stopping.
    nfev : int
        Objective evaluations made (each row of a batch counts one).
    nit : int
        Iterations of the global phase as the method counts them:
        generations (differential_evolution), annealing steps
        (dual_annealing), batches (monte_carlo, latin_hypercube: 1), and
        evaluations for the nlopt methods, which report no iterations.
    method : str
        The method name, one of :data:`METHODS`.
    seed : int
        The seed the run used.
    history : tuple of (int, float)
        ``(nfev, best_so_far)`` after every evaluation, in order; empty when
        the run was made with ``history=False``.
    subproblem_id : str
        Identifier of the subproblem this run solved (empty if none).
    """

    x: np.ndarray
    fun: float
    success: bool
    status: int
    message: str
    nfev: int
    nit: int
    method: str
    seed: int
    history: tuple
    subproblem_id: str = ""

    def __post_init__(self):
        x = np.array(self.x, dtype=float).reshape(-1)
        x.setflags(write=False)
        object.__setattr__(self, "x", x)

    def __eq__(self, other):
        if not isinstance(other, OptimizeResult):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    # no ``__hash__ = None`` here: the frozen dataclass writes its own __hash__
    # over the fields whatever the body says, and it raises TypeError (``x`` is
    # an array), so a result is unhashable as it always was

    def to_dict(self) -> dict:
        """JSON-safe form; floats as ``float.hex`` strings, so exact.

        Returns
        -------
        dict
            Keys are the field names; ``x`` a list of hex strings,
            ``history`` a list of ``[nfev, hex]`` pairs.
        """
        return {
            "x": [encode_float(v) for v in self.x],
            "fun": encode_float(self.fun),
            "success": bool(self.success),
            "status": int(self.status),
            "message": str(self.message),
            "nfev": int(self.nfev),
            "nit": int(self.nit),
            "method": str(self.method),
            "seed": int(self.seed),
            "history": [[int(n), encode_float(f)] for n, f in self.history],
            "subproblem_id": str(self.subproblem_id),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "OptimizeResult":
        """Inverse of :meth:`to_dict` (also accepts plain numbers for floats).

        Parameters
        ----------
        d : dict
            As made by :meth:`to_dict`.

        Returns
        -------
        OptimizeResult

        Raises
        ------
        SpecError
            On missing or unknown keys or values of the wrong type.
        """
        fields = set(cls.__dataclass_fields__)
        keys = set(d)
        missing = fields - keys - {"subproblem_id"}
        unknown = keys - fields
        if missing or unknown:
            raise SpecError(f"OptimizeResult: missing keys {sorted(missing)}, unknown keys {sorted(unknown)}")
        try:
            return cls(
                x=np.array([_unhex(v) for v in d["x"]], dtype=float),
                fun=_unhex(d["fun"]),
                success=bool(d["success"]),
                status=int(d["status"]),
                message=str(d["message"]),
                nfev=int(d["nfev"]),
                nit=int(d["nit"]),
                method=str(d["method"]),
                seed=int(d["seed"]),
                history=tuple((int(n), _unhex(f)) for n, f in d["history"]),
                subproblem_id=str(d.get("subproblem_id", "")),
            )
        except (TypeError, ValueError) as exc:
            raise SpecError(f"OptimizeResult: invalid value: {exc}") from None


class _Objective:
    """Counts, caps and records every evaluation; maps ``u`` to ``x``."""

    def __init__(self, fun, vectorized_fun, lo: np.ndarray, hi: np.ndarray, budget: int, history: bool) -> None:
        self.fun = fun
        self.vectorized_fun = vectorized_fun
        self.lo, self.hi = lo, hi
        self.span = hi - lo
        self.budget = budget
        self.record = history
        self.nfev = 0
        self.n_batch_calls = 0
        self.best_f = math.inf
        self.best_x = None
        self.first_x = None
        self.history: list = []
        self.failure: BaseException | None = None    # raised inside nlopt's callback, re-raised after it
        self.stop = None                               # the running nlopt optimizer's force_stop

    @property
    def remaining(self) -> int:
        return self.budget - self.nfev

    def to_x(self, u) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        return np.clip(self.lo + u * self.span, self.lo, self.hi)

    def to_u(self, x) -> np.ndarray:
        return np.clip((np.asarray(x, dtype=float) - self.lo) / self.span, 0.0, 1.0)

    def _note(self, x: np.ndarray, f: float) -> float:
        """Book one evaluation; returns the value the search sees."""
        self.nfev += 1
        if self.first_x is None:
            self.first_x = x.copy()
        if math.isnan(f):
            f = math.inf
        if f < self.best_f:
            self.best_f, self.best_x = f, x.copy()
        if self.record:
            self.history.append((self.nfev, self.best_f))
        return f

    def scalar(self, u) -> float:
        """Value at one normalized point (uses ``vectorized_fun`` if no ``fun``)."""
        if self.nfev >= self.budget:
            raise _BudgetExhausted
        x = self.to_x(u)
        if self.fun is not None:
            f = float(self.fun(x.copy()))
        else:
            f = float(self._call_batch(x[None, :])[0])
        return self._note(x, f)

    def _call_batch(self, X: np.ndarray) -> np.ndarray:
        self.n_batch_calls += 1
        F = np.asarray(self.vectorized_fun(X.copy()), dtype=float)
        if F.shape != (X.shape[0],):
            raise SpecError(f"vectorized_fun returned shape {F.shape} for {X.shape[0]} points; "
                            f"expected ({X.shape[0]},)")
        return F

    def batch(self, U) -> np.ndarray:
        """Values at rows of ``U`` (n, dim); past the budget, evaluates the rows that fit, then stops."""
        U = np.atleast_2d(np.asarray(U, dtype=float))
        n = U.shape[0]
        if self.remaining <= 0:
            raise _BudgetExhausted
        take = min(n, self.remaining)
        X = self.to_x(U[:take])
        if self.vectorized_fun is not None:
            F = self._call_batch(X)
        else:
            F = np.array([float(self.fun(x.copy())) for x in X])
        out = np.array([self._note(X[i], float(F[i])) for i in range(take)])
        if take < n:
            raise _BudgetExhausted
        return out

    def nlopt_fun(self, u, grad) -> float:
        if self.failure is not None:      # some nlopt methods call again before they see the stop
            return _NLOPT_BIG
        try:
            f = self.scalar(u)
        except _BudgetExhausted:
            raise
        except BaseException as exc:     # nlopt mangles exceptions (ForcedStop, SystemError): stop, carry it out
            self.failure = exc
            if self.stop is not None:
                self.stop()
            return _NLOPT_BIG
        return min(max(f, -_NLOPT_BIG), _NLOPT_BIG)


def _check_bounds(bounds) -> tuple[np.ndarray, np.ndarray]:
    try:
        b = np.asarray(bounds, dtype=float)
    except (TypeError, ValueError):
        raise SpecError(f"bounds must be a sequence of (lo, hi) pairs of numbers (got {bounds!r})") from None
    if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] < 1:
        raise SpecError(f"bounds must be a sequence of (lo, hi) pairs, shape (dim, 2); got shape {b.shape}")
    for i, (lo, hi) in enumerate(b):
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise SpecError(f"bounds[{i}] = ({lo}, {hi}) must be finite")
        if not lo < hi:
            raise SpecError(f"bounds[{i}] = ({lo}, {hi}): need lo < hi")
    return b[:, 0].copy(), b[:, 1].copy()


def _check_int(name: str, v, minimum: int) -> int:
    if isinstance(v, bool):
        raise SpecError(f"{name} must be an integer (got {v!r})")
    try:
        iv = operator.index(v)
    except TypeError:
        if isinstance(v, float) and v.is_integer():
            iv = int(v)
        else:
            raise SpecError(f"{name} must be an integer (got {v!r})") from None
    if iv < minimum:
        raise SpecError(f"{name} must be >= {minimum} (got {iv})")
    return iv


def _polish_budget(budget: int, dim: int, polish: bool) -> int:
    """Evaluations kept for the polish: the share, if enough for one local model."""
    if not polish:
        return 0
    n = int(math.floor(POLISH_SHARE * budget))
    needed = 2 * dim + 3 if dim >= 2 else 4      # BOBYQA's 2n+1 model points and a step
    return n if n >= needed else 0   # a share too small for one local model: no polish (said in the message)


def _nlopt_opt(algorithm, dim: int):
    import nlopt
    opt = nlopt.opt(algorithm, dim)
    opt.set_lower_bounds([0.0] * dim)
    opt.set_upper_bounds([1.0] * dim)
    return opt


def _local_algorithm(dim: int):
    import nlopt
    return nlopt.LN_BOBYQA if dim >= 2 else nlopt.LN_SBPLX


def _run_nlopt(obj: _Objective, method: str, dim: int, n_global: int, seed: int, u0) -> tuple[int, str]:
    import nlopt
    algorithm = {"direct-l": nlopt.GN_DIRECT_L, "crs2": nlopt.GN_CRS2_LM,
                 "mlsl": nlopt.G_MLSL_LDS, "isres": nlopt.GN_ISRES}[method]
    opt = _nlopt_opt(algorithm, dim)
    opt.set_min_objective(obj.nlopt_fun)
    opt.set_maxeval(n_global)
    if method == "mlsl":
        local = _nlopt_opt(_local_algorithm(dim), dim)
        local.set_xtol_rel(1e-6)
        local.set_maxeval(max(4 * dim + 4, n_global // 10))
        opt.set_local_optimizer(local)
    start = obj.nfev
    nlopt.srand(int(seed))
    obj.stop = opt.force_stop
    try:
        opt.optimize(np.asarray(u0, dtype=float))
        code = opt.last_optimize_result()
        message = f"nlopt {method}: result code {code}"
    except _BudgetExhausted:
        message = f"nlopt {method}: budget used"
    except (nlopt.RoundoffLimited, nlopt.ForcedStop) as exc:
        message = f"nlopt {method}: stopped ({type(exc).__name__})"
    except RuntimeError as exc:  # nlopt failure codes; the best point so far stands
        message = f"nlopt {method}: failed ({exc or 'runtime error'})"
    if obj.failure is not None:   # a diverged simulation, a Ctrl-C: not the end of a search
        failure, obj.failure = obj.failure, None
        raise failure
    return obj.nfev - start, message


def _warp(dim: int, seed: int) -> np.ndarray:
    """Per-axis exponents of restart ``seed``'s warped box (all 1 for seed 0)."""
    if seed == 0:
        return np.ones(dim)
    return np.exp(np.random.default_rng(seed).uniform(-math.log(2.0), math.log(2.0), dim))


def _run_batched_direct(obj: _Objective, dim: int, n_global: int, seed: int) -> tuple[int, str]:
    from wcopt.methods.direct import batched_direct
    powers = _warp(dim, seed)
    try:
        res = batched_direct(lambda V: obj.batch(np.asarray(V, dtype=float) ** powers), dim, max(1, n_global))
    except _BudgetExhausted:         # only when the polish share left nothing for the global phase
        return 0, "batched DIRECT-L: budget used"
    warped = "" if seed == 0 else f" on the box warped by exponents {np.round(powers, 3).tolist()}"
    return int(res.nit), (f"batched DIRECT-L{warped}: {res.message} ({res.nfev} points in "
                          f"{len(res.batch_sizes)} calls)")


def _run_differential_evolution(obj: _Objective, dim: int, n_global: int, seed: int, u0):
    from scipy.optimize import differential_evolution
    # population S individuals, maxiter+1 generations of S evaluations; about ten generations at least
    size = max(5, min(15 * dim, n_global // 10))
    popsize = max(1, size // dim)
    size = max(5, popsize * dim)
    maxiter = max(0, n_global // size - 1)
    vectorized = obj.vectorized_fun is not None

    if vectorized:
        def func(U):                      # U shape (dim, S)
            return obj.batch(np.asarray(U).T)
    else:
        def func(u):
            return obj.scalar(u)
    try:
        res = differential_evolution(
            func, [(0.0, 1.0)] * dim, maxiter=maxiter, popsize=popsize, tol=0.0, atol=0.0,
            polish=False, init="latinhypercube", updating="deferred" if vectorized else "immediate",
            vectorized=vectorized, rng=np.random.default_rng(seed), x0=u0)
        return int(res.nit), f"differential_evolution: {res.message}"
    except _BudgetExhausted:
        return maxiter, "differential_evolution: budget used"


def _run_dual_annealing(obj: _Objective, dim: int, n_global: int, seed: int, u0):
    from scipy.optimize import dual_annealing
    nit = [0]

    def callback(x, f, context):
        nit[0] += 1
        return False
    try:
        with warnings.catch_warnings():
            # its finite differences subtract inf from inf next to non-finite (NaN) points
            warnings.filterwarnings("ignore", message="invalid value encountered in subtract",
                                    category=RuntimeWarning, module=r"scipy\.optimize\._numdiff")
            res = dual_annealing(obj.scalar, [(0.0, 1.0)] * dim, maxfun=n_global,
                                 rng=np.random.default_rng(seed), x0=u0, callback=callback)
        return int(res.nit), f"dual_annealing: {res.message[0] if isinstance(res.message, list) else res.message}"
    except _BudgetExhausted:
        return nit[0], "dual_annealing: budget used"


def _run_sampling(obj: _Objective, method: str, dim: int, n_global: int, seed: int, u0):
    n = n_global - (u0 is not None)
    if method == "grid":   # a full tensor grid with the box's corners, as many points per axis as fit
        k = max(2, int(math.floor(max(n, 1) ** (1.0 / max(dim, 1)) + 1e-9)))
        axes = np.linspace(0.0, 1.0, k)
        U = np.stack(np.meshgrid(*[axes] * dim, indexing="ij"), axis=-1).reshape(-1, dim)[:max(n, 0)]
    elif method == "monte_carlo":
        U = np.random.default_rng(seed).random((n, dim))
    else:
        from scipy.stats import qmc
        U = qmc.LatinHypercube(d=dim, rng=np.random.default_rng(seed)).random(n) if n > 0 else np.empty((0, dim))
    if u0 is not None:
        U = np.vstack([np.asarray(u0, dtype=float)[None, :], U])
    if U.shape[0]:
        obj.batch(U)
    return 1, f"{method}: {U.shape[0]} samples"


def _polish(obj: _Objective, dim: int, seed: int, n_global: int) -> str:
    import nlopt
    n = obj.remaining
    if obj.best_x is None or not math.isfinite(obj.best_f) or n < (2 * dim + 3 if dim >= 2 else 4):
        return f"; polish skipped ({n} evaluations left, a local model needs {2 * dim + 3 if dim >= 2 else 4})"
    opt = _nlopt_opt(_local_algorithm(dim), dim)
    opt.set_min_objective(obj.nlopt_fun)
    opt.set_maxeval(n)
    opt.set_xtol_abs(1e-10)
    # about half the spacing of the global phase's points, in normalized units
    opt.set_initial_step(float(np.clip(0.5 * max(n_global, 1) ** (-1.0 / dim), 1e-3, 0.25)))
    nlopt.srand(int(seed))
    before = obj.best_f
    obj.stop = opt.force_stop
    try:
        opt.optimize(obj.to_u(obj.best_x))
        why = f"code {opt.last_optimize_result()}"
    except _BudgetExhausted:
        why = "budget used"
    except (nlopt.RoundoffLimited, nlopt.ForcedStop, RuntimeError) as exc:
        why = type(exc).__name__
    if obj.failure is not None:
        failure, obj.failure = obj.failure, None
        raise failure
    gain = before - obj.best_f
    return f"; polish ({'BOBYQA' if dim >= 2 else 'SBPLX'}, {why}) improved by {gain:.3g}"


def minimize(fun: Callable[[np.ndarray], float] | None, bounds: Sequence, method: str = "direct-l",
             budget: int = 200, seed: int = 0, polish: bool = True,
             vectorized_fun: Callable[[np.ndarray], np.ndarray] | None = None,
             history: bool = True, x0=None, subproblem_id: str = "") -> OptimizeResult:
    """Minimize a deterministic function on a box within a budget.

    Parameters
    ----------
    fun : callable or None
        ``fun(x) -> float`` with ``x`` an ndarray, shape (dim,), in the
        units of ``bounds``. May be ``None`` when ``vectorized_fun`` is
        given (single points then go through it as one-row batches).
    bounds : sequence of (float, float)
        ``(lo, hi)`` per variable, finite, ``lo < hi``, in the variable's unit.
    method : str
        One of :data:`METHODS` (default ``"direct-l"``; campaigns use
        :data:`DEFAULT_METHOD`).
    budget : int
        Maximum number of evaluations (>= 1), polish included.
    seed : int
        Seed of the method's random choices, in [0, 2**32).
    polish : bool
        Keep :data:`POLISH_SHARE` of the budget for a bounded local search
        from the best point (skipped when that share is too small to build
        one local model: fewer than ``2 dim + 3`` evaluations).
    vectorized_fun : callable, optional
        ``vectorized_fun(X) -> ndarray, shape (n,)`` for ``X`` of shape
        ``(n, dim)``. Used by ``differential_evolution`` (whole generations),
        ``monte_carlo``, ``latin_hypercube`` and ``grid`` (one batch: a
        tensor grid with the corners, refined by the polish); the others call
        ``fun``.
    history : bool
        Record ``(nfev, best_so_far)`` after every evaluation.
    x0 : array_like, shape (dim,), optional
        A point to start from: nlopt's start (``direct-l`` ignores it),
        a member of the first DE population, dual annealing's start, the
        first sample of the baselines. Must lie in the box.
    subproblem_id : str
        Copied into the result.

    Returns
    -------
    OptimizeResult
        ``x``, ``fun``, ``success``, ``status``, ``message``, ``nfev``,
        ``nit``, ``method``, ``seed``, ``history``, ``subproblem_id``.

    Raises
    ------
    SpecError
        On bad bounds, an unknown method (the known ones are named),
        ``budget < 1``, a seed outside [0, 2**32), ``x0`` outside the box or of the
        wrong length, a missing objective, or a ``vectorized_fun`` result of
        the wrong shape.

    Examples
    --------
    >>> res = minimize(lambda x: (x[0] - 0.3) ** 2 + (x[1] + 0.2) ** 2,
    ...                [(-1.0, 1.0), (-1.0, 1.0)], budget=100)
    >>> bool(res.nfev <= 100), [round(float(v), 4) for v in res.x]
    (True, [0.3, -0.2])
    """
    if method not in METHODS:
        raise SpecError(f"unknown optimizer method {method!r}; known: {', '.join(METHODS)}")
    lo, hi = _check_bounds(bounds)
    dim = lo.size
    budget = _check_int("budget", budget, 1)
    seed = _check_int("seed", seed, 0)
    if seed >= 2 ** 32:
        raise SpecError(f"seed must be < 2**32 (nlopt.srand and numpy take it as is; got {seed})")
    if fun is None and vectorized_fun is None:
        raise SpecError("minimize needs fun or vectorized_fun")
    u0 = None
    if x0 is not None:
        x0a = np.asarray(x0, dtype=float).reshape(-1)
        if x0a.size != dim or not np.all(np.isfinite(x0a)) or np.any(x0a < lo) or np.any(x0a > hi):
            raise SpecError(f"x0 = {list(x0a)} must have {dim} finite values inside the bounds")
        u0 = np.clip((x0a - lo) / (hi - lo), 0.0, 1.0)

    obj = _Objective(fun, vectorized_fun, lo, hi, budget, bool(history))
    n_global = budget - _polish_budget(budget, dim, polish)

    if method in ("direct-l", "crs2", "mlsl", "isres"):
        nit, message = _run_nlopt(obj, method, dim, n_global, seed,
                                  u0 if u0 is not None else np.full(dim, 0.5))
    elif method == "batched-direct-l":
        nit, message = _run_batched_direct(obj, dim, n_global, seed)
    elif method == "differential_evolution":
        nit, message = _run_differential_evolution(obj, dim, n_global, seed, u0)
    elif method == "dual_annealing":
        nit, message = _run_dual_annealing(obj, dim, n_global, seed, u0)
    else:
        nit, message = _run_sampling(obj, method, dim, n_global, seed, u0)

    if polish:
        message += _polish(obj, dim, seed, n_global)
    status = _STATUS_BUDGET if obj.nfev >= budget else _STATUS_CONVERGED

    if obj.best_x is None or not math.isfinite(obj.best_f) and obj.best_f > 0:
        status = _STATUS_NO_FINITE
        message += "; no finite objective value"
        x = obj.best_x if obj.best_x is not None else (obj.first_x if obj.first_x is not None
                                                        else obj.to_x(np.full(dim, 0.5)))
    else:
        x = obj.best_x
    return OptimizeResult(
        x=x, fun=float(obj.best_f), success=status >= 0, status=status, message=message,
        nfev=obj.nfev, nit=int(nit), method=method, seed=seed, history=tuple(obj.history),
        subproblem_id=str(subproblem_id))
