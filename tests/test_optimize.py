"""Tests of wcopt.optimize: known answers, budgets, seeds, batching, NaN, errors.

Known-answer functions (minima derived by hand):

- ``quad4``: f = sum_i w_i (x_i - c_i)^2 + 3, w > 0, c inside the box:
  minimum 3 at x = c.
- ``rastrigin2``: f = sum_i y_i^2 + (1 - cos 2 pi y_i), y = x - c. Each term
  is >= 0 and zero only at y_i = 0, so the global minimum is 0 at x = c;
  there are local minima near every integer offset of y (36 in the box).
  c = (0.37, -0.61) is neither the box centre nor a trisection point, so
  DIRECT cannot hit it by construction.
- ``one_d``: f = (x - sqrt 2)^2 - cos(4 pi (x - sqrt 2)) on [-3, 3]: both
  terms are smallest at x = sqrt 2, minimum -1; local minima near
  x = sqrt 2 + k/2.
- ``corner``: f = (x0 - 2)^2 + x1 on [0, 1] x [-1, 1]: df/dx0 = 2 (x0 - 2) < 0
  and df/dx1 = 1 > 0 on the box, so the minimum is at the corner (1, -1),
  value 0 (a boundary optimum).

Budgets (``BUDGET``) are twice the smallest of 25, 50, 100, ..., 3200 at which
seeds 0-19 all got within the tolerance (measured once with this code);
the tolerance, 1e-8 in f, puts x within about 1e-4 of the minimizer for
these curvatures, so ``XTOL = 1e-3`` is safe.
"""

import dataclasses
import json
import math

import numpy as np
import pytest

from wcopt.errors import SpecError
from wcopt.optimize import DEFAULT_METHOD, METHODS, POLISH_SHARE, OptimizeResult, minimize

C4 = np.array([0.1, -0.7, 2.3, 1.9])
W4 = np.array([1.0, 2.0, 0.5, 3.0])
CR = np.array([0.37, -0.61])
R2 = math.sqrt(2.0)


def quad4(x):
    return float(np.sum(W4 * (x - C4) ** 2) + 3.0)


def quad4_v(X):
    return np.sum(W4 * (X - C4) ** 2, axis=1) + 3.0


def rastrigin2(x):
    y = np.asarray(x) - CR
    return float(np.sum(y ** 2 + (1.0 - np.cos(2 * np.pi * y))))


def rastrigin2_v(X):
    Y = X - CR
    return np.sum(Y ** 2 + (1.0 - np.cos(2 * np.pi * Y)), axis=1)


def one_d(x):
    return float((x[0] - R2) ** 2 - math.cos(4 * math.pi * (x[0] - R2)))


def one_d_v(X):
    return (X[:, 0] - R2) ** 2 - np.cos(4 * np.pi * (X[:, 0] - R2))


def corner(x):
    return float((x[0] - 2.0) ** 2 + x[1])


def corner_v(X):
    return (X[:, 0] - 2.0) ** 2 + X[:, 1]


# name: (fun, vectorized, bounds, f*, x*)
PROBLEMS = {
    "quad4": (quad4, quad4_v, [(-3.0, 3.0)] * 4, 3.0, C4),
    "rastrigin2": (rastrigin2, rastrigin2_v, [(-3.0, 3.0)] * 2, 0.0, CR),
    "one_d": (one_d, one_d_v, [(-3.0, 3.0)], -1.0, np.array([R2])),
    "corner": (corner, corner_v, [(0.0, 1.0), (-1.0, 1.0)], 0.0, np.array([1.0, -1.0])),
}

# smallest budget with 20/20 seeds within FTOL (sweep over 25 ... 3200), times 2
SWEEP = {
    "quad4": {"direct-l": 100, "crs2": 200, "mlsl": 25, "isres": 100, "differential_evolution": 100,
              "dual_annealing": 100, "monte_carlo": 100, "latin_hypercube": 100},
    "rastrigin2": {"direct-l": 100, "crs2": 200, "mlsl": 100, "isres": 800, "differential_evolution": 200,
                   "dual_annealing": 400, "monte_carlo": 1600, "latin_hypercube": 800},
    # differential_evolution: 19/20 at 400 and at 3200 (seed 13 converges to the local min at sqrt 2 - 1/2)
    "one_d": {"direct-l": 100, "crs2": 400, "mlsl": 200, "isres": 200, "differential_evolution": 400,
              "dual_annealing": 400, "monte_carlo": 200, "latin_hypercube": 200},
    "corner": {"direct-l": 50, "crs2": 100, "mlsl": 25, "isres": 50, "differential_evolution": 100,
               "dual_annealing": 25, "monte_carlo": 50, "latin_hypercube": 50},
}
# batched-direct-l: the same sweep, 20 seeds (seed k > 0 runs on a warped box)
for _problem, _budget in {"quad4": 100, "rastrigin2": 200, "one_d": 200, "corner": 50}.items():
    SWEEP[_problem]["batched-direct-l"] = _budget
# grid draws no random numbers (every seed is the same run): the smallest budget of the same sweep
for _problem, _budget in {"quad4": 50, "rastrigin2": 100, "one_d": 200, "corner": 25}.items():
    SWEEP[_problem]["grid"] = _budget
BUDGET = {p: {m: 2 * b for m, b in d.items()} for p, d in SWEEP.items()}
FTOL = 1e-8
XTOL = 1e-3
STOCHASTIC = ("crs2", "isres", "differential_evolution", "dual_annealing", "monte_carlo", "latin_hypercube")


class Counter:
    """Wraps a function and its vectorized form; counts calls and rows."""

    def __init__(self, fun, vfun=None):
        self.fun, self.vfun = fun, vfun
        self.calls = self.vcalls = self.rows = 0

    def __call__(self, x):
        self.calls += 1
        return self.fun(x)

    def vectorized(self, X):
        assert X.ndim == 2
        self.vcalls += 1
        self.rows += X.shape[0]
        return self.vfun(X)

    @property
    def evaluations(self):
        return self.calls + self.rows


@pytest.mark.parametrize("problem", list(PROBLEMS))
@pytest.mark.parametrize("method", METHODS)
def test_known_answer(method, problem):
    fun, vfun, bounds, f_star, x_star = PROBLEMS[problem]
    budget = BUDGET[problem][method]
    for seed in (0, 1, 2):
        c = Counter(fun, vfun)
        res = minimize(c, bounds, method=method, budget=budget, seed=seed, vectorized_fun=c.vectorized)
        assert res.fun - f_star <= FTOL, (seed, res.fun, res.x)
        assert res.fun >= f_star - 1e-12
        np.testing.assert_allclose(res.x, x_star, atol=XTOL)
        assert res.nfev == c.evaluations <= budget
        assert res.success and res.status in (0, 1)
        assert fun(res.x) == res.fun            # x is the witness of fun
        lo, hi = np.array(bounds).T
        assert np.all(res.x >= lo) and np.all(res.x <= hi)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("budget", [1, 2, 5, 9, 10, 11, 37, 64])
def test_budget_never_exceeded(method, budget):
    for vectorized in (False, True):
        c = Counter(rastrigin2, rastrigin2_v)
        res = minimize(c, [(-3.0, 3.0)] * 2, method=method, budget=budget, seed=3,
                       vectorized_fun=c.vectorized if vectorized else None)
        assert res.nfev == c.evaluations <= budget
        assert len(res.history) == res.nfev
        assert res.status == (0 if res.nfev == budget else 1)


@pytest.mark.parametrize("method", METHODS)
def test_history(method):
    res = minimize(rastrigin2, [(-3.0, 3.0)] * 2, method=method, budget=120, seed=2,
                   vectorized_fun=rastrigin2_v)
    n = [h[0] for h in res.history]
    best = [h[1] for h in res.history]
    assert n == list(range(1, res.nfev + 1))
    assert all(b1 <= b0 for b0, b1 in zip(best, best[1:]))
    assert best[-1] == res.fun
    assert minimize(rastrigin2, [(-3.0, 3.0)] * 2, method=method, budget=120, seed=2,
                    history=False).history == ()


@pytest.mark.parametrize("method", METHODS)
def test_same_seed_same_result(method):
    a = minimize(rastrigin2, [(-3.0, 3.0)] * 2, method=method, budget=150, seed=7, vectorized_fun=rastrigin2_v)
    b = minimize(rastrigin2, [(-3.0, 3.0)] * 2, method=method, budget=150, seed=7, vectorized_fun=rastrigin2_v)
    assert a == b
    assert a.to_dict() == b.to_dict()
    # another run in between must not leak state (nlopt's generator is global)
    minimize(rastrigin2, [(-3.0, 3.0)] * 2, method=method, budget=50, seed=99)
    c = minimize(rastrigin2, [(-3.0, 3.0)] * 2, method=method, budget=150, seed=7, vectorized_fun=rastrigin2_v)
    assert c == a


@pytest.mark.parametrize("method", STOCHASTIC)
def test_seeds_are_used(method):
    runs = [minimize(rastrigin2, [(-3.0, 3.0)] * 2, method=method, budget=60, seed=s, polish=False,
                     vectorized_fun=rastrigin2_v).history for s in (0, 1)]
    assert runs[0] != runs[1]


def test_direct_l_ignores_the_seed():
    a = minimize(rastrigin2, [(-3.0, 3.0)] * 2, method="direct-l", budget=100, seed=0)
    b = minimize(rastrigin2, [(-3.0, 3.0)] * 2, method="direct-l", budget=100, seed=5)
    assert a.history == b.history and np.array_equal(a.x, b.x)


@pytest.mark.parametrize("method", ["differential_evolution", "monte_carlo", "latin_hypercube"])
def test_batching_methods_use_vectorized_fun(method):
    c = Counter(lambda x: pytest.fail("fun called by a batching method"), quad4_v)
    res = minimize(c, [(-3.0, 3.0)] * 4, method=method, budget=300, seed=0, polish=False,
                   vectorized_fun=c.vectorized)
    assert c.calls == 0 and c.rows == res.nfev
    if method == "differential_evolution":
        assert c.vcalls == res.nit + 1           # initial population + one call per generation
        assert c.rows / c.vcalls >= 5
    else:
        assert c.vcalls == 1 and c.rows == 300   # one batch of the whole budget


def test_sampling_with_polish_batches_then_polishes():
    c = Counter(quad4, quad4_v)
    res = minimize(c, [(-3.0, 3.0)] * 4, method="monte_carlo", budget=200, seed=0, vectorized_fun=c.vectorized)
    n_polish = int(POLISH_SHARE * 200)
    assert c.vcalls == 1 and c.rows == 200 - n_polish
    assert 0 < c.calls <= n_polish
    assert res.fun - 3.0 < 1e-8


@pytest.mark.parametrize("method", ["direct-l", "crs2", "mlsl", "isres", "dual_annealing"])
def test_scalar_methods_call_fun_not_vectorized(method):
    c = Counter(quad4, quad4_v)
    res = minimize(c, [(-3.0, 3.0)] * 4, method=method, budget=100, vectorized_fun=c.vectorized)
    assert c.vcalls == 0 and c.calls == res.nfev


def test_vectorized_fun_alone():
    c = Counter(None, quad4_v)
    res = minimize(None, [(-3.0, 3.0)] * 4, method="direct-l", budget=100, vectorized_fun=c.vectorized)
    assert c.rows == c.vcalls == res.nfev and res.fun - 3.0 < 1e-8


def test_monte_carlo_prefix_property():
    long = minimize(quad4, [(-3.0, 3.0)] * 4, method="monte_carlo", budget=500, seed=4, polish=False)
    short = minimize(quad4, [(-3.0, 3.0)] * 4, method="monte_carlo", budget=50, seed=4, polish=False)
    assert short.history == long.history[:50]


@pytest.mark.parametrize("method", METHODS)
def test_nan_treated_as_inf_and_counted(method):
    def f(x):       # NaN on the right half; minimum 0 at (-1, 0.5) on the left
        return math.nan if x[0] > 0.0 else float((x[0] + 1.0) ** 2 + (x[1] - 0.5) ** 2)

    def fv(X):
        return np.array([f(x) for x in X])

    c = Counter(f, fv)
    res = minimize(c, [(-2.0, 2.0), (-2.0, 2.0)], method=method, budget=300, seed=0, vectorized_fun=c.vectorized)
    assert res.nfev == c.evaluations <= 300
    assert math.isfinite(res.fun) and res.x[0] <= 0.0
    assert res.fun < 0.05
    assert all(not math.isnan(b) for _, b in res.history)


@pytest.mark.parametrize("method", METHODS)
def test_all_nan(method):
    c = Counter(lambda x: math.nan, lambda X: np.full(len(X), math.nan))
    res = minimize(c, [(0.0, 1.0), (2.0, 3.0)], method=method, budget=40, vectorized_fun=c.vectorized)
    assert res.nfev == c.evaluations and res.nfev <= 40
    assert res.fun == math.inf and not res.success and res.status == -1
    assert 0.0 <= res.x[0] <= 1.0 and 2.0 <= res.x[1] <= 3.0


def test_result_round_trip_json():
    res = minimize(rastrigin2, [(-3.0, 3.0)] * 2, budget=60, subproblem_id="r1:false:cell0")
    d = json.loads(json.dumps(res.to_dict()))
    back = OptimizeResult.from_dict(d)
    assert back == res
    assert np.array_equal(back.x, res.x) and back.fun == res.fun and back.history == res.history
    assert back.subproblem_id == "r1:false:cell0" and back.method == "direct-l"
    inf = dataclasses.replace(res, fun=math.inf, history=((1, math.inf),))
    assert OptimizeResult.from_dict(json.loads(json.dumps(inf.to_dict()))).fun == math.inf
    with pytest.raises(SpecError, match="unknown keys"):
        OptimizeResult.from_dict({**d, "extra": 1})
    with pytest.raises(SpecError, match="missing keys"):
        OptimizeResult.from_dict({k: v for k, v in d.items() if k != "fun"})


def test_result_is_immutable():
    res = minimize(quad4, [(-3.0, 3.0)] * 4, budget=30)
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.fun = 0.0
    with pytest.raises(ValueError):
        res.x[0] = 1.0


def test_x0_is_used():
    x0 = C4 + 0.01
    for method in ("monte_carlo", "latin_hypercube"):
        c = Counter(quad4, quad4_v)
        minimize(c, [(-3.0, 3.0)] * 4, method=method, budget=20, polish=False, x0=x0, vectorized_fun=c.vectorized)
        assert c.rows == 20
    res = minimize(quad4, [(-3.0, 3.0)] * 4, method="monte_carlo", budget=20, polish=False, x0=x0)
    assert res.history[0][1] == quad4(x0)


@pytest.mark.parametrize("bounds", [[(1.0, 1.0)], [(2.0, 1.0)], [(0.0, math.nan)], [(-math.inf, 1.0)],
                                    [], [(0.0, 1.0, 2.0)], "abc", [(0.0, 1.0), (3.0, 3.0)]])
def test_bad_bounds(bounds):
    with pytest.raises(SpecError, match="bounds"):
        minimize(quad4, bounds)


def test_unknown_method_names_the_known_ones():
    with pytest.raises(SpecError) as err:
        minimize(quad4, [(0.0, 1.0)] * 4, method="newton")
    for m in METHODS:
        assert m in str(err.value)


@pytest.mark.parametrize("budget", [0, -1, 2.5, True, "10"])
def test_bad_budget(budget):
    with pytest.raises(SpecError, match="budget"):
        minimize(quad4, [(0.0, 1.0)] * 4, budget=budget)


def test_other_bad_input():
    with pytest.raises(SpecError, match="x0"):
        minimize(quad4, [(0.0, 1.0)] * 4, x0=[2.0, 0.0, 0.0, 0.0])
    with pytest.raises(SpecError, match="x0"):
        minimize(quad4, [(0.0, 1.0)] * 4, x0=[0.5, 0.5])
    with pytest.raises(SpecError, match="fun"):
        minimize(None, [(0.0, 1.0)])
    with pytest.raises(SpecError, match="shape"):
        minimize(quad4, [(0.0, 1.0)] * 4, method="monte_carlo", vectorized_fun=lambda X: np.zeros(3))
    with pytest.raises(SpecError, match="seed"):
        minimize(quad4, [(0.0, 1.0)] * 4, seed=-1)
    with pytest.raises(SpecError, match="seed"):
        minimize(quad4, [(0.0, 1.0)] * 4, seed=2 ** 32)


def test_default_method_is_known():
    assert DEFAULT_METHOD in METHODS


# ------------------------------------------------------------------ grid
def grid_nodes(lo, hi, k):
    """The k^dim tensor grid on the box, corners included, as a set of tuples."""
    axes = [np.linspace(a, b, k) for a, b in zip(lo, hi)]
    return {tuple(p) for p in np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(lo))}


def test_grid_evaluates_a_tensor_grid_with_the_corners():
    seen = []

    def vfun(X):
        seen.append(X.copy())
        return rastrigin2_v(X)

    lo, hi = (-3.0, -1.0), (3.0, 2.0)
    res = minimize(None, list(zip(lo, hi)), method="grid", budget=50, polish=False, vectorized_fun=vfun)
    assert len(seen) == 1 and res.nfev == 49 and res.nit == 1           # one batch: 7 x 7 nodes fit in 50
    got = {tuple(x) for x in seen[0]}
    assert len(got) == 49
    nodes = grid_nodes(lo, hi, 7)
    assert max(min(max(abs(a - b) for a, b in zip(g, n)) for n in nodes) for g in got) < 1e-12
    corners = {(a, b) for a in (lo[0], hi[0]) for b in (lo[1], hi[1])}
    assert corners <= got                                              # exactly the corners
    assert res.fun == min(rastrigin2_v(seen[0]))                        # the best node, no polish
    assert res.status == 1                                              # the 50th evaluation was not needed


def test_grid_finds_a_boundary_minimum_exactly():
    res = minimize(corner, [(0.0, 1.0), (-1.0, 1.0)], method="grid", budget=9, polish=False,
                   vectorized_fun=corner_v)
    assert res.fun == 0.0 and res.x.tolist() == [1.0, -1.0] and res.nfev == 9


def test_grid_polish_finds_a_minimum_between_the_nodes():
    # CR is on no node of a 8 x 8 grid on [-3, 3]^2; the grid alone stops at the nearest node
    bounds = [(-3.0, 3.0)] * 2
    coarse = minimize(rastrigin2, bounds, method="grid", budget=80, polish=False, vectorized_fun=rastrigin2_v)
    assert coarse.fun > 0.01
    c = Counter(rastrigin2, rastrigin2_v)
    res = minimize(c, bounds, method="grid", budget=80, polish=True, vectorized_fun=c.vectorized)
    n_polish = int(POLISH_SHARE * 80)
    assert c.vcalls == 1 and c.rows == 64                    # floor(sqrt(80 - 16)) = 8 nodes per axis
    assert 0 < c.calls <= 80 - 64 and res.nfev == c.evaluations <= 80
    assert n_polish == 16 and "polish" in res.message
    assert res.fun < 1e-6 and np.allclose(res.x, CR, atol=1e-3)
    assert rastrigin2(res.x) == res.fun


@pytest.mark.parametrize("budget,dim", [(1, 1), (2, 1), (3, 2), (5, 3), (7, 3), (8, 3), (26, 3), (27, 3),
                                        (63, 3), (64, 3), (100, 4)])
def test_grid_respects_the_budget(budget, dim):
    for polish in (False, True):
        c = Counter(quad4 if dim == 4 else (lambda x: float(np.sum(x ** 2))),
                    quad4_v if dim == 4 else (lambda X: np.sum(X ** 2, axis=1)))
        res = minimize(c, [(-3.0, 3.0)] * dim, method="grid", budget=budget, polish=polish,
                       vectorized_fun=c.vectorized)
        assert res.nfev == c.evaluations <= budget
        n_global = budget - (int(POLISH_SHARE * budget) if polish and int(POLISH_SHARE * budget) >=
                             (2 * dim + 3 if dim >= 2 else 4) else 0)
        k = max(2, int(math.floor(n_global ** (1.0 / dim) + 1e-9)))
        assert c.rows == min(k ** dim, n_global)               # the whole grid, or as much of it as fits


def test_grid_ignores_the_seed_and_takes_x0_first():
    a = minimize(rastrigin2, [(-3.0, 3.0)] * 2, method="grid", budget=60, seed=0, vectorized_fun=rastrigin2_v)
    b = minimize(rastrigin2, [(-3.0, 3.0)] * 2, method="grid", budget=60, seed=9, vectorized_fun=rastrigin2_v)
    assert a.history == b.history and np.array_equal(a.x, b.x)
    seen = []
    minimize(None, [(-3.0, 3.0)] * 2, method="grid", budget=10, polish=False, x0=[0.5, 0.25],
             vectorized_fun=lambda X: seen.append(X.copy()) or rastrigin2_v(X))
    assert seen[0][0].tolist() == [0.5, 0.25] and len(seen[0]) == 10      # x0, then the 3 x 3 grid
    assert {tuple(x) for x in seen[0][1:]} == grid_nodes((-3.0, -3.0), (3.0, 3.0), 3)


@pytest.mark.parametrize("method", ["direct-l", "crs2", "mlsl", "isres"])
def test_an_error_inside_an_nlopt_search_is_raised_as_itself(method):
    """nlopt mangles a callback's exception (SystemError, or a ForcedStop taken as the end of the search)."""
    from wcopt.errors import SimulationError
    calls = [0]

    def f(x):
        calls[0] += 1
        if calls[0] == 5:
            raise SimulationError("scenario 5 diverged")
        return float(np.sum(x ** 2))
    with pytest.raises(SimulationError, match="scenario 5 diverged"):
        minimize(f, [(-1, 1), (-1, 1)], method=method, budget=40, seed=1)
    assert calls[0] == 5       # stopped there, not called again with the exception pending

    def g(x):
        raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        minimize(g, [(-1, 1), (-1, 1)], method=method, budget=40, seed=1)


def test_batched_direct_l_proposes_whole_iterations_and_restarts_on_warped_boxes():
    c = Counter(quad4, quad4_v)
    res = minimize(None, [(-3.0, 3.0)] * 4, method="batched-direct-l", budget=200, seed=0, polish=False,
                   vectorized_fun=c.vectorized)
    assert c.rows == res.nfev == 200 and c.vcalls < 200 / 4        # batches, not single points
    first = minimize(None, [(-3.0, 3.0)] * 4, method="batched-direct-l", budget=9, seed=0, polish=False,
                     vectorized_fun=quad4_v)
    other = minimize(None, [(-3.0, 3.0)] * 4, method="batched-direct-l", budget=9, seed=1, polish=False,
                     vectorized_fun=quad4_v)
    assert "warped" in other.message and "warped" not in first.message
    assert not np.allclose(first.x, other.x)                  # another seed samples other points
