"""Tests of wcopt.methods.direct: batched DIRECT-L / DIRECT against scipy.optimize.direct.

Known answers: the standard test functions of DIRECT (Jones et al. 1993; scipy's own
benchmark set), with their literature minima, each checked here first: the value at
the literature minimizer, and a local search from it (scipy L-BFGS-B / Nelder-Mead)
finding nothing lower. Two are built to be hard for DIRECT:

- ``rastrigin2``: 20 + sum x_i^2 - 10 cos(2 pi x_i), minimum 0 at the origin, on the
  box [-3.3, 5.7]^2, whose centre (1.2, 1.2) and trisection points miss it.
- ``kink3``: sum |x_i - c_i| with c = (0.21, 0.67, 0.43), minimum 0 at c, inside
  the box and on no ternary grid point; not differentiable at the minimum.

"Within tolerance": f - f* <= 1e-3 |f*|, or 1e-4 where f* = 0 (the issue's 0.1 %).
The number of evaluations to tolerance of the reference is measured in the test
(scipy's direct, its ``eps`` = 1e-4, ``locally_biased`` as ours); ours must get there
within that budget, with scipy's ``eps`` and with ours (0, the default).
"""

import math

import numpy as np
import pytest
from scipy.optimize import direct, minimize

from wcopt.errors import SpecError
from wcopt.methods.direct import (STATUS_BUDGET, STATUS_EXHAUSTED, STATUS_MINUS_INF, DirectResult, DirectSearch,
                                  batched_direct)


# ------------------------------------------------------------------ the functions, vectorized over rows
def branin(X):
    x, y = X[:, 0], X[:, 1]
    return (y - 5.1 / (4 * np.pi ** 2) * x ** 2 + 5 / np.pi * x - 6) ** 2 + 10 * (1 - 1 / (8 * np.pi)) * np.cos(x) + 10


def goldstein_price(X):
    x, y = X[:, 0], X[:, 1]
    a = 1 + (x + y + 1) ** 2 * (19 - 14 * x + 3 * x ** 2 - 14 * y + 6 * x * y + 3 * y ** 2)
    b = 30 + (2 * x - 3 * y) ** 2 * (18 - 32 * x + 12 * x ** 2 + 48 * y - 36 * x * y + 27 * y ** 2)
    return a * b


_ALPHA = np.array([1.0, 1.2, 3.0, 3.2])
_H3A = np.array([[3.0, 10, 30], [0.1, 10, 35], [3.0, 10, 30], [0.1, 10, 35]])
_H3P = 1e-4 * np.array([[3689, 1170, 2673], [4699, 4387, 7470], [1091, 8732, 5547], [381, 5743, 8828]])
_H6A = np.array([[10, 3, 17, 3.5, 1.7, 8], [0.05, 10, 17, 0.1, 8, 14], [3, 3.5, 1.7, 10, 17, 8],
                 [17, 8, 0.05, 10, 0.1, 14]])
_H6P = 1e-4 * np.array([[1312, 1696, 5569, 124, 8283, 5886], [2329, 4135, 8307, 3736, 1004, 9991],
                        [2348, 1451, 3522, 2883, 3047, 6650], [4047, 8828, 8732, 5743, 1091, 381]])


def hartmann3(X):
    return -(_ALPHA * np.exp(-(_H3A[None] * (X[:, None, :] - _H3P[None]) ** 2).sum(-1))).sum(-1)


def hartmann6(X):
    return -(_ALPHA * np.exp(-(_H6A[None] * (X[:, None, :] - _H6P[None]) ** 2).sum(-1))).sum(-1)


_SA = np.array([[4, 4, 4, 4], [1, 1, 1, 1], [8, 8, 8, 8], [6, 6, 6, 6], [3, 7, 3, 7], [2, 9, 2, 9], [5, 5, 3, 3],
                [8, 1, 8, 1], [6, 2, 6, 2], [7, 3.6, 7, 3.6]], dtype=float)
_SC = np.array([0.1, 0.2, 0.2, 0.4, 0.4, 0.6, 0.3, 0.7, 0.5, 0.5])


def _shekel(m):
    def shekel(X):
        return -(1.0 / (((X[:, None, :] - _SA[None, :m]) ** 2).sum(-1) + _SC[None, :m])).sum(-1)
    return shekel


def six_hump_camel(X):
    x, y = X[:, 0], X[:, 1]
    return (4 - 2.1 * x ** 2 + x ** 4 / 3) * x ** 2 + x * y + (-4 + 4 * y ** 2) * y ** 2


def rastrigin(X):
    return 10 * X.shape[1] + (X ** 2 - 10 * np.cos(2 * np.pi * X)).sum(1)


KINK_C = np.array([0.21, 0.67, 0.43])


def kink(X):
    return np.abs(X - KINK_C).sum(1)


#: name -> (function of rows, bounds, f*, a minimizer (literature, to its digits))
PROBLEMS = {
    "branin": (branin, [(-5.0, 10.0), (0.0, 15.0)], 0.397887357729738, (math.pi, 2.275)),
    "goldstein_price": (goldstein_price, [(-2.0, 2.0)] * 2, 3.0, (0.0, -1.0)),
    "hartmann3": (hartmann3, [(0.0, 1.0)] * 3, -3.86278214782076, (0.114614, 0.555649, 0.852547)),
    "hartmann6": (hartmann6, [(0.0, 1.0)] * 6, -3.32236801141551,
                  (0.20169, 0.150011, 0.476874, 0.275332, 0.311652, 0.6573)),
    "shekel5": (_shekel(5), [(0.0, 10.0)] * 4, -10.1531996790582, (4.00004, 4.00013, 4.00004, 4.00013)),
    "shekel7": (_shekel(7), [(0.0, 10.0)] * 4, -10.4029405668187, (4.00057, 4.00069, 3.99949, 3.99961)),
    "shekel10": (_shekel(10), [(0.0, 10.0)] * 4, -10.5364098166920, (4.00075, 4.00059, 3.99966, 3.99951)),
    "six_hump_camel": (six_hump_camel, [(-3.0, 3.0), (-2.0, 2.0)], -1.031628453489877, (0.0898, -0.7126)),
    "rastrigin2": (rastrigin, [(-3.3, 5.7)] * 2, 0.0, (0.0, 0.0)),
    "kink3": (kink, [(0.0, 1.0)] * 3, 0.0, tuple(KINK_C)),
}


def within(f, f_star):
    return f - f_star <= (1e-3 * abs(f_star) if f_star != 0 else 1e-4)


def first_within(history, f_star):
    """Evaluations until the best so far is within tolerance (history of (nfev, best))."""
    return next((n for n, f in history if within(f, f_star)), math.inf)


def on_unit_cube(fun, bounds):
    b = np.asarray(bounds, dtype=float)
    lo, span = b[:, 0], b[:, 1] - b[:, 0]
    return lambda U: fun(lo + U * span)


def scipy_to_tolerance(fun, bounds, f_star, locally_biased, maxfun=4000):
    """scipy.optimize.direct, one point a call: evaluations until within tolerance."""
    best, hist = [math.inf], []

    def g(x):
        v = float(fun(np.asarray(x, dtype=float)[None])[0])
        best[0] = min(best[0], v)
        hist.append((len(hist) + 1, best[0]))
        return v
    direct(g, bounds, maxfun=maxfun, maxiter=100_000, locally_biased=locally_biased, len_tol=1e-12, vol_tol=0.0)
    return first_within(hist, f_star)


# ------------------------------------------------------------------ the known answers are right
@pytest.mark.parametrize("name", sorted(PROBLEMS))
def test_the_literature_minimum_is_a_minimum(name):
    fun, bounds, f_star, x_star = PROBLEMS[name]
    scalar = lambda x: float(fun(np.asarray(x, dtype=float)[None])[0])
    assert scalar(x_star) == pytest.approx(f_star, rel=1e-6, abs=1e-9)
    for method in ("L-BFGS-B", "Nelder-Mead"):
        res = minimize(scalar, x_star, method=method, bounds=bounds, options={"maxiter": 2000})
        assert res.fun >= f_star - 1e-9 * max(1.0, abs(f_star)), method


# ------------------------------------------------------------------ against scipy.optimize.direct
@pytest.mark.parametrize("eps", [1e-4, 0.0], ids=["scipy-eps", "default-eps"])
@pytest.mark.parametrize("locally_biased", [True, False], ids=["direct-l", "direct"])
@pytest.mark.parametrize("name", sorted(PROBLEMS))
def test_reaches_the_known_minimum_within_scipys_evaluations(name, locally_biased, eps):
    fun, bounds, f_star, _ = PROBLEMS[name]
    n_scipy = scipy_to_tolerance(fun, bounds, f_star, locally_biased)
    assert n_scipy < math.inf, "the reference did not get there"
    res = batched_direct(on_unit_cube(fun, bounds), len(bounds), n_scipy, locally_biased=locally_biased, eps=eps)
    assert res.nfev <= n_scipy
    assert within(res.fun, f_star), (res.fun, f_star, n_scipy)
    # the best point is the point of the best value
    assert float(on_unit_cube(fun, bounds)(res.x[None])[0]) == res.fun


def test_the_best_point_is_near_an_interior_kink():
    res = batched_direct(kink, 3, 600)
    assert np.max(np.abs(res.x - KINK_C)) < 1e-4 and res.fun < 1e-4


# ------------------------------------------------------------------ Jones' rule, checked from its definition
def potentially_optimal_brute_force(d, f, eps):
    """Class representatives (d ascending, distinct) for which some K > 0 satisfies Jones' two conditions."""
    f_min = f.min()
    out = []
    for j in range(d.size):
        lower = [(f[j] - f[i]) / (d[j] - d[i]) for i in range(d.size) if d[i] < d[j]]
        upper = [(f[i] - f[j]) / (d[i] - d[j]) for i in range(d.size) if d[i] > d[j]]
        k_lo, k_hi = max(lower + [0.0]), min(upper + [math.inf])
        if k_hi <= 0 or k_lo > k_hi:
            continue
        if k_hi == math.inf or f[j] - k_hi * d[j] <= f_min - eps * abs(f_min):
            out.append(j)
    return out


@pytest.mark.parametrize("seed", range(40))
@pytest.mark.parametrize("eps", [0.0, 1e-4, 1e-1])
def test_the_hull_selection_is_jones_rule(seed, eps):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 12))
    d = np.sort(rng.choice(3.0 ** -np.arange(20), size=n, replace=False))
    f = rng.normal(size=n) * rng.choice([1e-3, 1.0, 1e3]) + rng.choice([0.0, 5.0, -50.0])
    search = DirectSearch(2, 10, eps=eps)
    assert search._on_hull(d, f, float(f.min())) == potentially_optimal_brute_force(d, f, eps)


def test_the_first_two_batches_by_hand():
    """1-D, f(u) = u: the centre and 1/6, 5/6 first; then the thirds of the best rectangle [0, 1/3]."""
    s = DirectSearch(1, 100)
    U = s.ask()
    assert U[:, 0].tolist() == [0.5, 0.5 - 1 / 3, 0.5 + 1 / 3]
    s.tell(U[:, 0])
    U2 = s.ask()[:, 0]
    # three rectangles of size 1/3 (one class): DIRECT-L divides the lowest only, at 1/6
    assert U2.tolist() == pytest.approx([1 / 6 - 1 / 9, 1 / 6 + 1 / 9], abs=1e-15)


def test_jones_direct_selects_every_tie_of_a_class_and_direct_l_one():
    """f = 0 in 2-D. The first batch leaves two 1/3 x 1 rectangles (longest side 1) and three 1/3 squares.

    Every value ties, so the largest class is the only hull point: DIRECT takes both of its
    rectangles (2 points each, one long side), DIRECT-L the first created only.
    """
    for lb, expect in ((True, [[0.5 - 1 / 3, 0.5 - 1 / 3], [0.5 - 1 / 3, 0.5 + 1 / 3]]),
                       (False, [[0.5 - 1 / 3, 0.5 - 1 / 3], [0.5 - 1 / 3, 0.5 + 1 / 3],
                                [0.5 + 1 / 3, 0.5 - 1 / 3], [0.5 + 1 / 3, 0.5 + 1 / 3]])):
        s = DirectSearch(2, 1000, locally_biased=lb)
        s.tell(np.zeros(5))
        assert s.ask().tolist() == expect, lb


# ------------------------------------------------------------------ budget, determinism, batches
@pytest.mark.parametrize("budget", [1, 2, 3, 4, 5, 6, 7, 8, 37, 100, 513])
@pytest.mark.parametrize("locally_biased", [True, False])
def test_the_budget_is_never_exceeded_and_the_last_batch_is_truncated(budget, locally_biased):
    calls = []

    def f(U):
        calls.append(U.shape[0])
        assert sum(calls) <= budget
        return hartmann3(U)
    res = batched_direct(f, 3, budget, locally_biased=locally_biased)
    assert res.nfev == budget == sum(calls) and res.status == STATUS_BUDGET
    assert list(res.batch_sizes) == calls and res.nit == len(calls)


@pytest.mark.parametrize("locally_biased", [True, False])
def test_a_shorter_run_is_a_prefix_of_a_longer_one(locally_biased):
    fun = on_unit_cube(*PROBLEMS["shekel5"][:2])
    long = batched_direct(fun, 4, 900, locally_biased=locally_biased)
    for b in (1, 9, 10, 200, 451):
        short = batched_direct(fun, 4, b, locally_biased=locally_biased)
        assert short.history == tuple(h for h in long.history if h[0] <= b)
        assert short.batch_sizes[:-1] == long.batch_sizes[:len(short.batch_sizes) - 1]


@pytest.mark.parametrize("locally_biased", [True, False])
def test_deterministic_bit_for_bit(locally_biased):
    fun = on_unit_cube(*PROBLEMS["hartmann6"][:2])
    a = batched_direct(fun, 6, 700, locally_biased=locally_biased)
    b = batched_direct(fun, 6, 700, locally_biased=locally_biased)
    assert a.to_dict() == b.to_dict() and a.x.tobytes() == b.x.tobytes()
    assert DirectResult.from_dict(a.to_dict()) == a


def test_ask_tell_in_lock_step_is_the_same_as_one_by_one():
    """Three searches whose asks go to one concatenated call give the results of three separate runs."""
    funs = [on_unit_cube(*PROBLEMS[n][:2]) for n in ("branin", "six_hump_camel", "goldstein_price")]
    alone = [batched_direct(f, 2, 300) for f in funs]
    searches = [DirectSearch(2, 300) for _ in funs]
    n_calls = 0
    while not all(s.done for s in searches):
        live = [i for i, s in enumerate(searches) if not s.done]
        asks = [searches[i].ask() for i in live]
        assert [a.shape[0] for a in asks] == [searches[i].ask().shape[0] for i in live]    # asking again: same
        U = np.concatenate(asks)
        n_calls += 1
        values = np.concatenate([funs[i](a) for i, a in zip(live, asks)])
        edges = np.cumsum([0] + [a.shape[0] for a in asks])
        for i, lo, hi in zip(live, edges[:-1], edges[1:]):
            searches[i].tell(values[lo:hi])
        assert U.shape[1] == 2
    assert [s.result() for s in searches] == alone
    assert n_calls == max(r.nit for r in alone)


@pytest.mark.parametrize("name", sorted(PROBLEMS))
def test_batches_hold_many_points(name):
    fun, bounds, _, _ = PROBLEMS[name]
    for lb, floor in ((True, 4.0), (False, 10.0)):
        res = batched_direct(on_unit_cube(fun, bounds), len(bounds), 1000, locally_biased=lb)
        assert res.mean_batch > floor and res.batch_sizes[0] == 1 + 2 * len(bounds)
        assert sum(res.batch_sizes) == res.nfev


# ------------------------------------------------------------------ non-finite values
def test_inf_and_nan_regions_are_avoided_and_the_minimum_found():
    """Branin, but +inf where x1 > 0.6 and NaN where x2 < 0.1: the minimum (pi, 2.275) maps into the rest."""
    fun = on_unit_cube(branin, PROBLEMS["branin"][1])

    def masked(U):
        v = fun(U)
        v = np.where(U[:, 0] > 0.6, np.inf, v)
        return np.where(U[:, 1] < 0.1, np.nan, v)
    res = batched_direct(masked, 2, 400)
    assert within(res.fun, 0.397887357729738) and np.isfinite(res.fun)
    assert res.x[0] <= 0.6 and res.x[1] >= 0.1


def test_everything_infinite_or_nan_runs_to_the_budget():
    res = batched_direct(lambda U: np.where(U[:, 0] < 0.5, np.inf, np.nan), 3, 200)
    assert res.nfev == 200 and res.fun == math.inf and res.history == () and res.status == STATUS_BUDGET
    assert res.mean_batch > 1


def test_minus_inf_stops_the_search():
    res = batched_direct(lambda U: np.where(U[:, 0] > 0.8, -np.inf, U[:, 0]), 2, 500)
    assert res.fun == -math.inf and res.status == STATUS_MINUS_INF and res.nfev < 500
    assert res.x[0] > 0.8


def test_a_tiny_max_level_exhausts_the_box():
    res = batched_direct(lambda U: U[:, 0], 1, 10_000, max_level=3)
    assert res.status == STATUS_EXHAUSTED and res.nfev == 27 and res.message == "box exhausted"


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize("kwargs, match", [
    ({"dim": 0, "budget": 5}, "dim"), ({"dim": 2, "budget": 0}, "budget"), ({"dim": 2.0, "budget": 5}, "dim"),
    ({"dim": 2, "budget": 5, "eps": -1.0}, "eps"), ({"dim": 2, "budget": 5, "eps": math.nan}, "eps"),
    ({"dim": 2, "budget": 5, "max_level": 40}, "max_level")])
def test_bad_arguments_are_one_spec_error(kwargs, match):
    with pytest.raises(SpecError, match=match):
        DirectSearch(**kwargs)


def test_tell_checks_the_shape_and_refuses_after_the_end():
    s = DirectSearch(2, 5)
    with pytest.raises(SpecError, match=r"shape \(4,\) for 5 asked points"):
        s.tell(np.zeros(4))
    s.tell(np.arange(5.0))
    assert s.done and s.ask().shape == (0, 2)
    with pytest.raises(SpecError, match="no batch"):
        s.tell(np.zeros(0))
