"""Benchmark the worst-case optimizers on a campaign whose sup is known.

Problem (a J^f subproblem of the paper's linear model, ``models/paper_linear.py``):
J^f of residual r1 = sup theta_1(t) over t in [0, 20] s and over

- the plant's ka scale in [0.75, 1.25] (the filter stays at nominal ka = 7.5),
- a doublet command of amplitude in [-5, 5] mm and pulse width in [0.5, 3] s
  (onset 0 s), no fault, no noise, sample time 10 ms.

The optimizers see it through wcopt: ``wcopt.simulate`` (one scenario per
call; a single ``Simulator`` is kept so each call costs one simulation) and
``wcopt.simulate.Simulator`` batches (for the batching methods), then
``wcopt.evaluate.narendra``; they minimize -theta_1.

True value, computed without wcopt's simulator or evaluator
-------------------------------------------------------------
Fault- and noise-free, y2 = kf x and x = kt/(s + kt) u with kt = kp ka the
true loop gain; row 1 of Q(s) (eq. 14) is r1 = h u - h (s + kn)/(kf kn) y2,
h = a/(s + a), kn = kp ka_nominal = 15, a = 5, so

    r1 = a s (kn - kt) / (kn (s + a)(s + kt)) u,

whose unit-step response is ``g(t) = c (exp(-a t) - exp(-kt t)) / (kt - a)``,
``c = a (kn - kt)/kn``. The simulated doublet is held over each 10 ms sample
(zero-order hold), so it is exactly three steps at the sample instants
0, n1 T and n2 T, with n1 = min{k : kT >= w}, n2 = min{k : kT >= 2w}, and
r1(kT) = A (g(kT) - 2 g(kT - n1 T) + g(kT - n2 T)) holds exactly. theta is
the exact zero-order-hold Narendra recursion of ``shared/paper-notes.md``,
written out here as a loop.

- Amplitude: r1 is linear in A and theta is positively homogeneous in |r1|,
  so theta(A) = |A|/5 theta(5): |A| = 5 is optimal (checked numerically).
- Width: theta depends on w only through (n1, n2); for w in [0.5, 3] s the
  pairs are (n1, 2 n1 - 1) and (n1, 2 n1), 501 of them (checked on a fine
  grid of w with the same floating-point comparisons). They are enumerated
  exhaustively: the sup over w is exact.
- ka: a grid of 101 scales for every pair, then a golden-section search on
  the bracket around the best grid point.

The continuous-time idealization (exact-width doublet, theta integrated on
a 0.1 ms grid) is computed too, to show what the 10 ms sampling changes.

Monte Carlo's odds are computed from the same closed form: the volume
fraction p of the box where theta >= (1 - eps) J* gives the median number of
uniform samples to get within eps, ``ln 2 / -ln(1 - p)``.

Runs
----
Every method of :mod:`wcopt.optimize` at budgets 50 ... 1600, seeds 0-4
(``direct-l`` is deterministic: one seed, checked against a second), with
the default polish and without; plain Monte Carlo also up to 12,800
(seeded uniform samples are a prefix of a longer run, which is checked).
"Evaluations needed" for a tolerance is the smallest budget from which the
median relative error over seeds stays within it; "first hit" is the median
over seeds of the evaluation count at which the best-so-far first got within
it in the largest run (reported without polish only). Five seeds hide rare
failures, so the cheap scalar methods are rerun with 20 seeds at budget 200
(the tail check). A method leads when every seed gets within 0.1 % at the
smallest budget and it has no failing tail.

Batched methods on known answers (``--known``)
-----------------------------------------------
Evaluations and calls (batches) to 0.1 % of the truth, side by side in one run, for
nlopt DIRECT-L one point a call (``wcopt.optimize.minimize(method="direct-l",
polish=False)``, as wcopt searches today), the batched DIRECT-L and DIRECT of
:mod:`wcopt.methods.direct` (every potentially optimal rectangle's new centres in one
call), scipy ``differential_evolution(vectorized=True, init="sobol")`` with ``popsize =
64 // dim`` (a generation of 64 points, one lane block; seeds 0-4, the median seed
shown, the worst too) and ``scipy.optimize.direct`` (DIRECT-L and DIRECT, one point a
call). "0.1 %": ``f - f* <= 1e-3 |f*|``, or ``1e-4`` where ``f* = 0``. A batched
method pays for its whole batch: its evaluations to tolerance run to the end of the
call in which the best first got within. Problems: scipy's DIRECT benchmark set with
literature minima (``tests/test_direct.py``, where each minimum is checked), including
a shifted Rastrigin and an interior kink ``sum |x_i - c_i|``; and two planted problems
through the paper's linear model: the J^f problem above (3-D, exact truth from the
closed form; the sup on the ka bound) and J^d of r1 in ``tests/data/interior.yaml``
(1-D, inf strictly inside the box at a kink; truth by a 0.01 mm grid refined by golden
section, as tests/test_campaign.py finds it).

Usage: ``python benchmarks/worstcase.py [--seeds 5] [--quick] [--json out.json]``;
``python benchmarks/worstcase.py --known [--json out.json]``
"""

from __future__ import annotations

import os

# One BLAS thread: on this 2-core machine, with any other load, OpenBLAS's second thread makes the
# 16x16 expm of every new ka scale about 10x slower (measured 0.5 vs 4-8 ms per scenario).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import json
import math
import platform
import time
from pathlib import Path

import numpy as np
import scipy
from scipy.signal import lfilter

import sys
import warnings

import nlopt
from wcopt import optimize as wo
from wcopt.methods.direct import batched_direct
from wcopt.evaluate import narendra
from wcopt.model import load_linear_model
from wcopt.simulate import Command, Scenario, Simulator, simulate
from machine import cpu_name  # noqa: E402  (benchmarks/machine.py)

ROOT = Path(__file__).resolve().parents[1]
DURATION_S = 20.0
SAMPLE_TIME_S = 0.01
#: (ka scale [-], doublet amplitude [mm], doublet pulse width [s])
BOUNDS = ((0.75, 1.25), (-5.0, 5.0), (0.5, 3.0))
NAMES = ("ka_scale", "amplitude_mm", "width_s")
BUDGETS = (50, 100, 200, 400, 800, 1600)
MC_MAX_BUDGET = 12800
TOLERANCES = (1e-2, 1e-3)
#: Methods whose run at budget b is the prefix of a longer run when not polished (checked at run time).
TAIL_SEEDS = 20
TAIL_BUDGET = 200
PREFIX_METHODS = ("direct-l", "crs2", "isres", "dual_annealing", "monte_carlo")


# ----------------------------------------------------------------------------------------------
# True value, independent of wcopt's simulator and evaluator
# ----------------------------------------------------------------------------------------------

class ClosedForm:
    """r1 and theta_1 of the paper's linear model, from the closed form."""

    def __init__(self, params: dict, alpha: float, beta: float, gamma: float):
        self.a = float(params["a"])
        self.kn = float(params["kp"]) * float(params["ka"])
        self.kp, self.ka = float(params["kp"]), float(params["ka"])
        self.alpha, self.beta, self.gamma = alpha, beta, gamma
        self.n_t = int(round(DURATION_S / SAMPLE_TIME_S)) + 1
        self.t = np.arange(self.n_t) * SAMPLE_TIME_S

    def step(self, t, kt):
        """Unit-step response of r1 at plant gain kt, any array t [s]."""
        a, kn = self.a, self.kn
        c = a * (kn - kt) / kn
        tt = np.maximum(t, 0.0)
        return np.where(t >= 0.0, c * (np.exp(-a * tt) - np.exp(-kt * tt)) / (kt - a), 0.0)

    def theta_sampled(self, scale, shapes, amplitude=5.0):
        """theta_1 on the 10 ms grid for doublets with edges (n1, n2), shape (n_shapes, n_t)."""
        kt = self.kp * self.ka * float(scale)
        S = np.asarray(shapes, dtype=float).reshape(-1, 2)
        t = self.t[None, :]
        T = SAMPLE_TIME_S
        r = amplitude * (self.step(t, kt) - 2.0 * self.step(t - S[:, :1] * T, kt)
                         + self.step(t - S[:, 1:] * T, kt))
        ar = np.abs(r)
        w = math.exp(-self.gamma * T)
        c = (1.0 - w) / self.gamma
        z = np.zeros_like(ar)
        for k in range(1, self.n_t):            # z[k] = w z[k-1] + (1-w)/gamma |r[k-1]|
            z[:, k] = w * z[:, k - 1] + c * ar[:, k - 1]
        return self.alpha * ar + self.beta * z

    def sup_sampled(self, scale, shapes, amplitude=5.0):
        return self.theta_sampled(scale, shapes, amplitude).max(axis=1)

    def sup_continuous(self, scale, width_s, amplitude=5.0, dt=1e-4):
        """Continuous-time idealization: exact-width doublet, theta by trapezoid on a dt grid."""
        kt = self.kp * self.ka * float(scale)
        t = np.arange(int(round(DURATION_S / dt)) + 1) * dt
        r = amplitude * (self.step(t, kt) - 2.0 * self.step(t - width_s, kt) + self.step(t - 2 * width_s, kt))
        ar = np.abs(r)
        w = math.exp(-self.gamma * dt)
        # z(t_k) = int_0^t_k exp(-gamma (t_k - tau)) |r| dtau, trapezoid per interval
        z = lfilter([dt / 2, w * dt / 2], [1.0, -w], ar)
        return float((self.alpha * ar + self.beta * z).max())


def doublet_shapes(t: np.ndarray) -> tuple[list, dict]:
    """The distinct sampled doublets for w in [0.5, 3] s, and a check on a fine w grid."""
    shapes = [(50, 100)] + [(n1, n2) for n1 in range(51, 301) for n2 in (2 * n1 - 1, 2 * n1)]
    w = np.linspace(BOUNDS[2][0], BOUNDS[2][1], 250_001)
    n1 = np.searchsorted(t, w, side="left")          # first k with t_k >= w
    n2 = np.searchsorted(t, 2 * w, side="left")
    seen = set(zip(n1.tolist(), n2.tolist()))
    return shapes, {"fine_grid_points": w.size, "pairs_seen": len(seen),
                    "all_seen_in_enumeration": seen <= set(shapes)}


def golden_max(f, lo, hi, tol=1e-10):
    """Golden-section search for the max of a unimodal f on [lo, hi]."""
    g = (math.sqrt(5) - 1) / 2
    a, b = lo, hi
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = f(c), f(d)
    n = 2
    while b - a > tol:
        if fc >= fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = f(d)
        n += 1
    x = (a + b) / 2
    return x, f(x), n


def true_value(model, log) -> dict:
    cf = ClosedForm(model.parameters, model.alpha, model.beta, model.gamma)
    t0 = time.perf_counter()
    shapes, check = doublet_shapes(cf.t)
    log(f"  sampled doublets for w in [0.5, 3] s: {len(shapes)} distinct (n1, n2) pairs; "
        f"a {check['fine_grid_points']}-point w grid hits {check['pairs_seen']}, all in the enumeration: "
        f"{check['all_seen_in_enumeration']}")
    assert check["all_seen_in_enumeration"]

    # amplitude: positive homogeneity
    hom = []
    for A in (-5.0, -2.5, 1.0, 3.7, 5.0):
        j = cf.sup_sampled(0.9, [(107, 213)], amplitude=A)[0]
        hom.append(abs(j - abs(A) / 5 * cf.sup_sampled(0.9, [(107, 213)], 5.0)[0]) / j)
    log(f"  amplitude: theta(A) = |A|/5 theta(5) holds to {max(hom):.1e} (relative), so |A| = 5 is optimal")

    # ka grid x all widths
    s_grid = np.linspace(*BOUNDS[0], 101)
    table = np.array([cf.sup_sampled(s, shapes) for s in s_grid])           # (n_s, n_shapes)
    i_s, i_w = np.unravel_index(np.argmax(table), table.shape)
    best_per_shape_s = s_grid[np.argmax(table, axis=0)]
    upper = table[s_grid > 1.0].max()
    log(f"  ka grid ({s_grid.size} scales) x {len(shapes)} doublets: best at scale {s_grid[i_s]:.4f}, "
        f"shape {shapes[i_w]} ({np.mean(best_per_shape_s == BOUNDS[0][0]) * 100:.0f} % of doublets peak at scale 0.75); "
        f"best for scale > 1: {upper:.6f} (a second, lower local max at 1.25)")
    monotone = bool(np.all(np.diff(table[s_grid <= 1.0, i_w]) < 0))
    log(f"  theta_1 decreases strictly in ka scale on [0.75, 1] for the best doublet: {monotone}")

    # golden search in ka around the best grid point, for the three best doublets
    top = np.argsort(table[i_s])[::-1][:3]
    lo_s, hi_s = s_grid[max(i_s - 1, 0)], s_grid[min(i_s + 1, s_grid.size - 1)]
    refined = []
    for j in top:
        s_star, v, n = golden_max(lambda s: float(cf.sup_sampled(s, [shapes[j]])[0]), lo_s, hi_s)
        refined.append((v, s_star, shapes[j], n))
    v_g, s_g, shape_gold, n_g = max(refined)
    shape_g = shapes[i_w]
    j_star = max(float(table[i_s, i_w]), v_g)
    if v_g > table[i_s, i_w]:
        shape_g = shape_gold
    log(f"  golden search on ka scale [{lo_s:.3f}, {hi_s:.3f}] for the 3 best doublets ({n_g} evaluations each, "
        f"tol 1e-10): best scale {s_g:.12f}, theta {v_g:.15f}; grid best at the bound: {table[i_s, i_w]:.15f}")
    width_lo, width_hi = (shape_g[0] - 1) * SAMPLE_TIME_S, shape_g[0] * SAMPLE_TIME_S
    if shape_g[1] == 2 * shape_g[0] - 1:
        width_hi = (shape_g[0] - 0.5) * SAMPLE_TIME_S
    else:
        width_lo = (shape_g[0] - 0.5) * SAMPLE_TIME_S
    witness = (BOUNDS[0][0], 5.0, (width_lo + width_hi) / 2)
    tr = simulate(model, Scenario(scales=(("ka", witness[0]),), command=Command("doublet", witness[1], 0.0, witness[2])),
                  DURATION_S, SAMPLE_TIME_S)
    j_sim = float(narendra(tr.r[0], model.alpha, model.beta, model.gamma, SAMPLE_TIME_S).max())
    agree = abs(j_sim - j_star) / j_star
    log(f"  J* = {j_star:.15f} mm at ka x 0.75, |A| = 5 mm, w in ({width_lo:.3f}, {width_hi:.3f}] s "
        f"(edges at {shape_g[0]} and {shape_g[1]} samples)")
    log(f"  cross-check: wcopt.simulate + narendra at the witness gives {j_sim:.15f} (relative difference {agree:.1e})")
    precision = max(agree, 1e-14)
    log(f"  precision: exact enumeration in w, the bound optimum in ka and A; arithmetic to ~{precision:.0e} relative")

    # continuous-time idealization
    fct = lambda w: cf.sup_continuous(BOUNDS[0][0], w)
    w_ct, j_ct, _ = golden_max(fct, 0.8, 1.4, tol=1e-6)
    j_ct2 = cf.sup_continuous(BOUNDS[0][0], w_ct, dt=5e-5)
    j_ct_076 = cf.sup_continuous(0.76, w_ct)
    log(f"  continuous-time idealization (exact-width doublet, theta on a 0.1 ms grid): sup {j_ct:.6f} at w = {w_ct:.4f} s "
        f"(0.05 ms grid: {j_ct2:.6f}; at ka x 0.76: {j_ct_076:.6f}); "
        f"the 10 ms sampled problem is {(j_star - j_ct) / j_ct * 100:+.2f} % off it")

    # Monte Carlo odds: volume fraction of the level sets
    eps_max = max(TOLERANCES)
    near = [j for j in range(len(shapes)) if table[0, j] >= (1 - eps_max) * j_star]
    s_fine = np.linspace(BOUNDS[0][0], BOUNDS[0][0] + 0.005, 101)
    tab_fine = np.array([cf.sup_sampled(s, [shapes[j] for j in near]) for s in s_fine])   # (n_s, n_near)
    w_measure = SAMPLE_TIME_S / 2          # each (n1, n2) pair covers T/2 of width
    odds = {}
    for eps in TOLERANCES:
        pa = np.clip(1.0 - (1.0 - eps) * j_star / tab_fine, 0.0, None)   # P(|A| >= 5 (1-eps) J*/J5)
        assert np.all(pa[-1] == 0.0), "ka range of the level set not covered"
        ds = s_fine[1] - s_fine[0]
        ps = ((pa[1:] + pa[:-1]) / 2).sum(axis=0) * ds / (BOUNDS[0][1] - BOUNDS[0][0])
        p = float(ps.sum() * w_measure / (BOUNDS[2][1] - BOUNDS[2][0]))
        odds[eps] = {"p": p, "median_samples": math.log(2) / -math.log1p(-p) if p > 0 else math.inf}
        log(f"  within {eps * 100:g} %: volume fraction p = {p:.3e}; Monte Carlo needs a median of "
            f"{odds[eps]['median_samples']:,.0f} samples (P(hit in {MC_MAX_BUDGET}) = {1 - (1 - p) ** MC_MAX_BUDGET:.3f})")
    log(f"  (true value: {time.perf_counter() - t0:.1f} s)")
    return {"j_star": j_star, "witness": witness, "j_sim": j_sim, "precision": precision, "j_continuous": j_ct,
            "w_continuous": w_ct, "odds": odds, "shape": shape_g}


# ----------------------------------------------------------------------------------------------
# The objective through wcopt
# ----------------------------------------------------------------------------------------------

class Objective:
    """-theta_1 through wcopt: ``scalar`` (one scenario) and ``batch`` (one Simulator, a batch a call)."""

    def __init__(self, model):
        self.model = model
        self.sim = Simulator(model, SAMPLE_TIME_S)
        self.t = np.arange(int(round(DURATION_S / SAMPLE_TIME_S)) + 1) * SAMPLE_TIME_S
        self.n_sim = 0

    @staticmethod
    def scenario(x) -> Scenario:
        return Scenario(scales=(("ka", float(x[0])),), command=Command("doublet", float(x[1]), 0.0, float(x[2])))

    def theta(self, r1):
        m = self.model
        return narendra(r1, m.alpha, m.beta, m.gamma, SAMPLE_TIME_S).max(axis=-1)

    def scalar(self, x) -> float:
        self.n_sim += 1
        r, _ = self.sim.run([self.scenario(x)], self.t)
        return -float(self.theta(r[0, 0]))

    def batch(self, X) -> np.ndarray:
        self.n_sim += len(X)
        r, _ = self.sim.run([self.scenario(x) for x in X], self.t)
        return -self.theta(r[:, 0])


def run(obj, method, budget, seed, polish):
    t0 = time.perf_counter()
    res = wo.minimize(obj.scalar, BOUNDS, method=method, budget=budget, seed=seed, polish=polish,
                      vectorized_fun=obj.batch)
    return res, time.perf_counter() - t0


def first_hit(history, j_star, eps):
    for n, f in history:
        if (j_star + f) / j_star <= eps:
            return n
    return math.inf


def needed(budgets, med_err, eps):
    """Smallest budget from which the median error stays within eps."""
    ok = [e <= eps for e in med_err]
    for i, b in enumerate(budgets):
        if all(ok[i:]):
            return b
    return math.inf


def fmt_n(v, bound=None):
    if v == math.inf:
        return f">{bound}" if bound else "never"
    return f"{int(v)}"


def machine() -> str:
    cpu = cpu_name()
    load = os.getloadavg() if hasattr(os, "getloadavg") else ("?",)
    return (f"{platform.node()} {platform.system()} {platform.release()} {platform.machine()}, {cpu}, "
            f"{os.cpu_count()} logical cores, load {load[0]:.2f}; Python {platform.python_version()}, "
            f"numpy {np.__version__}, scipy {scipy.__version__}, nlopt {nlopt.__version__}")


# ----------------------------------------------------------------------------------------------
# Batched methods on known answers (--known)
# ----------------------------------------------------------------------------------------------

#: Evaluations per run on the test functions and on the two model problems.
KNOWN_BUDGET = 2000
MODEL_BUDGET = 1000
#: Seeds of differential_evolution (the others draw no random numbers).
DE_SEEDS = (0, 1, 2, 3, 4)
#: Points per generation of differential_evolution: one block of the lane kernel.
GENERATION = 64
#: The planted interior problem: J^d of r1 in tests/data/interior.yaml (step amplitude [mm]).
INTERIOR_BOUNDS = ((-13.7, 4.1),)
INTERIOR_BASE = dict(kf=1.5, command_code=1.0, command_onset_s=1.0, fault_input=1.0, fault_code=1.0,
                     fault_amplitude=2.0, fault_onset_s=5.0, alpha=0.2, beta=0.2, gamma=0.2, noise_scale=0.0)


def within_tol(f: float, f_star: float) -> bool:
    """The issue's 0.1 %: ``f - f* <= 1e-3 |f*|``, or ``1e-4`` where ``f* = 0``."""
    return f - f_star <= (1e-3 * abs(f_star) if f_star != 0 else 1e-4)


class Counted:
    """A function of rows ``(n, dim)`` (the caller's units): calls, rows, and the first call within 0.1 %."""

    def __init__(self, fun_rows, f_star: float):
        self.fun_rows, self.f_star = fun_rows, f_star
        self.sizes: list = []
        self.best = math.inf
        self.first = None          # (evaluations paid, calls) when the best first got within tolerance

    def __call__(self, X) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, dtype=float))
        v = np.asarray(self.fun_rows(X), dtype=float).reshape(-1)
        v = np.where(np.isnan(v), math.inf, v)
        self.sizes.append(v.size)
        self.best = min(self.best, float(v.min()))
        if self.first is None and within_tol(self.best, self.f_star):
            self.first = (sum(self.sizes), len(self.sizes))
        return v


def _nlopt_direct_l(c, bounds, budget, seed):
    wo.minimize(lambda x: float(c(x[None])[0]), bounds, method="direct-l", budget=budget, polish=False,
                history=False)


def _batched(locally_biased, eps):
    def run_it(c, bounds, budget, seed):
        b = np.asarray(bounds, dtype=float)
        lo, span = b[:, 0], b[:, 1] - b[:, 0]
        batched_direct(lambda U: c(lo + U * span), len(bounds), budget, locally_biased=locally_biased, eps=eps)
    return run_it


def _de(c, bounds, budget, seed):
    from scipy.optimize import differential_evolution
    dim = len(bounds)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")      # scipy's note that Sobol' rounds the population up to a power of 2
        differential_evolution(lambda U: c(np.asarray(U).T), bounds, vectorized=True, init="sobol",
                               popsize=GENERATION // dim, maxiter=budget // GENERATION - 1, tol=0.0, atol=0.0,
                               polish=False, updating="deferred", rng=np.random.default_rng(seed))
    assert c.sizes[0] == GENERATION, c.sizes[:3]


def _scipy_direct(locally_biased):
    def run_it(c, bounds, budget, seed):
        from scipy.optimize import direct
        direct(lambda x: float(c(np.asarray(x, dtype=float)[None])[0]), bounds, maxfun=budget, maxiter=10 ** 6,
               locally_biased=locally_biased, len_tol=1e-12, vol_tol=0.0)
    return run_it


#: label -> (runner, seeded, never past the budget)
KNOWN_METHODS = {
    "nlopt DIRECT-L (1 point/call)": (_nlopt_direct_l, False, True),
    "batched DIRECT-L, eps 1e-4": (_batched(True, 1e-4), False, True),
    "batched DIRECT-L, eps 0": (_batched(True, 0.0), False, True),
    "batched DIRECT, eps 1e-4": (_batched(False, 1e-4), False, True),
    f"scipy DE sobol, {GENERATION}/gen (5 seeds)": (_de, True, True),
    "scipy direct, DIRECT-L (1/call)": (_scipy_direct(True), False, False),
    "scipy direct, DIRECT (1/call)": (_scipy_direct(False), False, False),
}


class InteriorObjective:
    """J^d of r1 in tests/data/interior.yaml: the window minimum of theta_1 over [6, 9] s, by step amplitude."""

    def __init__(self):
        from wcopt.model import load_model
        from wcopt.model.contract import parameter_matrix
        self.model = load_model(str(ROOT / "models" / "paper_linear.py"))
        self.sim = self.model.simulator()
        self.parameter_matrix = parameter_matrix

    def __call__(self, X) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, dtype=float))
        P = self.parameter_matrix(self.model, [{**INTERIOR_BASE, "command_amplitude": float(x[0])} for x in X])
        out = self.sim.run(P, np.ones(len(X), dtype=np.int64), 10.0, window_s=np.tile([6.0, 9.0], (len(X), 1)))
        return np.asarray(out.window_min)[:, 0]


def interior_truth(obj, log) -> float:
    """The inf by a 0.01 mm grid (as tests/test_campaign.py), refined by golden section around its best node."""
    lo, hi = INTERIOR_BOUNDS[0]
    u = np.linspace(lo, hi, 1781)
    w = obj(u[:, None])
    k = int(np.argmin(w))
    a, b = u[max(k - 1, 0)], u[min(k + 1, u.size - 1)]
    x_g, v_g, n_g = golden_max(lambda x: -float(obj(np.array([[x]]))[0]), a, b, tol=1e-12)
    f_star = min(float(w[k]), -v_g)
    log(f"  interior J^d of r1: grid best {w[k]:.12f} at {u[k]:+.2f} mm (ends {w[0]:.4f}, {w[-1]:.4f}); golden "
        f"section on [{a:.2f}, {b:.2f}] ({n_g} evaluations): {-v_g:.12f} at {x_g:+.9f} mm "
        f"({(x_g - lo) / (hi - lo):.3f} of the box)")
    return f_star


def known_problems(log) -> dict:
    """name -> (function of rows, bounds, f*, budget): the test functions and the two model problems."""
    sys.path.insert(0, str(ROOT))
    from tests.test_direct import PROBLEMS
    out = {name: (fun, bounds, f_star, KNOWN_BUDGET) for name, (fun, bounds, f_star, _) in PROBLEMS.items()}
    model = load_linear_model(str(ROOT / "models" / "paper_linear.py"))
    log("planted problem 1: J^f of r1 of the paper's linear model (the closed form of the full run):")
    truth = true_value(model, lambda s: log(s) if "J* =" in s or "cross-check" in s else None)
    out["paper J^f r1 (3-D, -theta)"] = (Objective(model).batch, [list(b) for b in BOUNDS], -truth["j_star"],
                                        MODEL_BUDGET)
    log("planted problem 2: J^d of r1 of tests/data/interior.yaml:")
    interior = InteriorObjective()
    out["interior J^d r1 (1-D, kink)"] = (interior, [list(b) for b in INTERIOR_BOUNDS], interior_truth(interior, log),
                                          MODEL_BUDGET)
    return out


def _one_method(runner, seeded, hard_budget, fun, bounds, f_star, budget) -> dict:
    runs = []
    for seed in (DE_SEEDS if seeded else (0,)):
        c = Counted(fun, f_star)
        t0 = time.perf_counter()
        runner(c, bounds, budget, seed)
        dt = time.perf_counter() - t0
        n = sum(c.sizes)
        assert n <= budget or not hard_budget, (n, budget)     # scipy's direct finishes its iteration
        err = (c.best - f_star) / abs(f_star) if f_star != 0 else c.best - f_star
        runs.append({"evals": c.first[0] if c.first else math.inf, "calls": c.first[1] if c.first else math.inf,
                     "nfev": n, "ncalls": len(c.sizes), "err": err, "time_s": dt})
    key = lambda r: (r["evals"], r["calls"])
    med = sorted(runs, key=key)[len(runs) // 2]
    return {"evals": med["evals"], "calls": med["calls"], "worst_evals": max(r["evals"] for r in runs),
            "reached": sum(r["evals"] < math.inf for r in runs), "runs": len(runs),
            "mean_batch": float(np.mean([r["nfev"] / r["ncalls"] for r in runs])),
            "err": float(np.median([r["err"] for r in runs])), "time_s": float(np.mean([r["time_s"] for r in runs])),
            "nfev": runs[0]["nfev"], "ncalls": runs[0]["ncalls"]}


def known_answers(args) -> int:
    """Evaluations and calls to 0.1 % on the known-answer problems, every method side by side."""
    log = lambda s="": print(s, flush=True)
    t_start = time.perf_counter()
    log(f"machine: {machine()}")
    problems = known_problems(log)
    table: dict = {}
    for name, (fun, bounds, f_star, budget) in problems.items():
        log()
        log(f"{name}: dim {len(bounds)}, f* = {f_star:.12g}, budget {budget} per run")
        log(f"  {'method':36s}{'evals':>8s}{'calls':>7s}{'worst':>8s}{'hit':>6s}{'pts/call':>9s}"
            f"{'err at budget':>14s}{'s/run':>7s}")
        for label, (runner, seeded, hard) in KNOWN_METHODS.items():
            r = _one_method(runner, seeded, hard, fun, bounds, f_star, budget)
            table.setdefault(label, {})[name] = r
            log(f"  {label:36s}{fmt_n(r['evals'], budget):>8s}{fmt_n(r['calls'], budget):>7s}"
                f"{fmt_n(r['worst_evals'], budget):>8s}{r['reached']:>3d}/{r['runs']:<2d}{r['mean_batch']:>9.1f}"
                f"{r['err']:>14.1e}{r['time_s']:>7.2f}")
    log()
    log("summary: evaluations and calls to 0.1 % summed over the problems every method reached (DE: median seed),")
    log("ratios to nlopt DIRECT-L (geometric mean over those problems), problems reached (DE: by every seed)")
    ref = "nlopt DIRECT-L (1 point/call)"
    common = [p for p in problems if all(table[m][p]["worst_evals"] < math.inf for m in table)]
    log(f"  problems every method reached on every seed: {len(common)} of {len(problems)}")
    log(f"  {'method':36s}{'reached':>8s}{'evals':>8s}{'calls':>8s}{'evals/ref':>10s}{'calls/ref':>10s}"
        f"{'all: evals':>11s}{'calls':>7s}")
    summary = {}
    for label, rows in table.items():
        reached = sum(rows[p]["worst_evals"] < math.inf for p in problems)
        ev = sum(rows[p]["evals"] for p in common)
        ca = sum(rows[p]["calls"] for p in common)
        g_ev = math.exp(np.mean([math.log(rows[p]["evals"] / table[ref][p]["evals"]) for p in common])) if common else math.nan
        g_ca = math.exp(np.mean([math.log(rows[p]["calls"] / table[ref][p]["calls"]) for p in common])) if common else math.nan
        ev_all = sum(rows[p]["worst_evals"] for p in problems)       # inf unless every problem was reached
        ca_all = sum(rows[p]["calls"] for p in problems)
        summary[label] = {"reached": reached, "evals": ev, "calls": ca, "evals_ratio": g_ev, "calls_ratio": g_ca,
                          "evals_all_worst": ev_all, "calls_all": ca_all}
        log(f"  {label:36s}{reached:>5d}/{len(problems):<2d}{ev:>8d}{ca:>8d}{g_ev:>10.2f}{g_ca:>10.3f}"
            f"{fmt_n(ev_all, ''):>11s}{fmt_n(ca_all, ''):>7s}")
    log("  ('all': summed over every problem, DE's worst seed; 'never' if some problem was not reached)")
    log()
    log(f"lock-step: the {len(problems)} searches of a method advance together, their asks in one call "
        f"(runs to the budget); only an ask/tell method can (nlopt and scipy call the objective themselves)")
    log(f"  {'method':36s}{'calls':>7s}{'points':>8s}{'points/call':>12s}")
    for label, rows in table.items():
        if not label.startswith("batched"):
            continue
        n_calls = max(rows[p]["ncalls"] for p in problems)
        n_points = sum(rows[p]["nfev"] for p in problems)
        summary[label]["lock_step"] = {"calls": n_calls, "points": n_points}
        log(f"  {label:36s}{n_calls:>7d}{n_points:>8d}{n_points / n_calls:>12.1f}")
    log(f"total run time {time.perf_counter() - t_start:.0f} s")
    if args.json:
        args.json.write_text(json.dumps({"machine": machine(), "table": table, "summary": summary}, default=str,
                                        indent=1))
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--known", action="store_true",
                    help="only the batched methods on the known-answer problems (see the docstring)")
    ap.add_argument("--seeds", type=int, default=5, help="seeds per random method (default 5)")
    ap.add_argument("--quick", action="store_true", help="budgets up to 400, 2 seeds, Monte Carlo to 3200")
    ap.add_argument("--json", type=Path, help="write the raw results here")
    args = ap.parse_args(argv)
    if args.known:
        return known_answers(args)
    budgets = BUDGETS[:4] if args.quick else BUDGETS
    n_seeds = 2 if args.quick else args.seeds
    mc_max = 3200 if args.quick else MC_MAX_BUDGET
    t_start = time.perf_counter()
    log = lambda s="": print(s, flush=True)

    log(f"machine: {machine()}")
    log(f"problem: J^f of r1 = sup theta_1 over ka x [0.75, 1.25], doublet A in [-5, 5] mm, w in [0.5, 3] s; "
        f"{DURATION_S:g} s at {SAMPLE_TIME_S * 1e3:g} ms, no noise")
    model = load_linear_model(str(ROOT / "models" / "paper_linear.py"))
    log("true value (closed form, independent of wcopt.simulate/evaluate):")
    truth = true_value(model, log)
    j_star = truth["j_star"]

    obj = Objective(model)
    x = np.array([[0.8, 3.0, 1.234], [1.2, -4.0, 0.7]])
    same = [obj.scalar(xi) for xi in x] == list(obj.batch(x))
    log(f"scalar path (one scenario a call) and the batch path agree bit for bit: {same}")

    rows = {}          # label -> dict(budget -> list of (err, nfev, time)), plus first hits

    def record(label, budget, res, dt):
        err = (j_star + res.fun) / j_star
        if err < -1e-12:
            log(f"  !! {label} at budget {budget} found theta {-res.fun:.15f} > J* (error {err:.1e})")
        assert res.nfev <= budget
        rows.setdefault(label, {"runs": {}, "hist": [], "time": 0.0, "nfev": 0})
        rows[label]["runs"].setdefault(budget, []).append(err)
        rows[label]["time"] += dt
        rows[label]["nfev"] += res.nfev

    deterministic = {"direct-l"}
    for method in wo.METHODS:
        seeds = [0] if method in deterministic else list(range(n_seeds))
        for polish in (True, False):
            label = method + ("" if polish else " (no polish)")
            if not polish and method in PREFIX_METHODS:
                # the run at budget b is the first b evaluations of the longest run (the budget only
                # stops these methods); checked at two budgets per seed, else every budget is run
                top = mc_max if method == "monte_carlo" else budgets[-1]
                ladder = tuple(b for b in budgets + (3200, 6400) if b < top and (b in budgets or method == "monte_carlo"))
                for seed in seeds:
                    res, dt = run(obj, method, top, seed, False)
                    record(label, top, res, dt)
                    rows[label]["hist"].append(res.history)
                    checks = [run(obj, method, b, seed, False)[0] for b in (budgets[0], budgets[len(budgets) // 2])]
                    if all(c.history == res.history[:c.nfev] and c.nfev == len(c.history) for c in checks):
                        for b in ladder:
                            best = res.history[min(b, len(res.history)) - 1][1]
                            rows[label]["runs"].setdefault(b, []).append((j_star + best) / j_star)
                        rows[label]["derived"] = True
                    else:
                        log(f"  {label}: seed {seed}: not a prefix run, running every budget")
                        for b in ladder:
                            r2, dt2 = run(obj, method, b, seed, False)
                            record(label, b, r2, dt2)
                continue
            for b in budgets:
                for seed in seeds:
                    res, dt = run(obj, method, b, seed, polish)
                    record(label, b, res, dt)
                    if b == budgets[-1]:
                        rows[label]["hist"].append(res.history)
            if method in deterministic:
                other, _ = run(obj, method, budgets[1], 1, polish)
                mine, _ = run(obj, method, budgets[1], 0, polish)
                assert {**other.to_dict(), "seed": 0} == mine.to_dict(), f"{method} depends on the seed"
        log(f"  {method}: done ({time.perf_counter() - t_start:.0f} s so far)")

    # tables
    all_b = sorted({b for r in rows.values() for b in r["runs"]})
    log()
    log(f"median relative error (J* - found)/J* over seeds, J* = {j_star:.9f}; '.' = within 1e-12")
    head = f"{'method':38s}" + "".join(f"{b:>9d}" for b in all_b)
    log(head)
    for label, r in rows.items():
        cells = []
        for b in all_b:
            if b in r["runs"]:
                e = float(np.median(r["runs"][b]))
                cells.append(f"{'.' if e <= 1e-12 else f'{e:.1e}':>9s}")
            else:
                cells.append(f"{'':>9s}")
        log(f"{label:38s}" + "".join(cells))

    log()
    log("evaluations needed: smallest ladder budget from which the median (worst) error over seeds stays within;")
    log("first hit: median over seeds of the evaluation at which the best so far first got within, in the largest")
    log("run (only without polish: with it, the polish starts at 80 % of the budget, so a first hit says little)")
    log(f"{'method':38s}{'1 %':>7s}{'0.1 %':>7s}{'worst 1 %':>10s}{'worst 0.1 %':>12s}{'hit 1 %':>9s}"
        f"{'hit 0.1 %':>10s}{'seeds':>6s}{'time s':>8s}{'ms/eval':>8s}")
    summary = {}
    for label, r in rows.items():
        bs = sorted(r["runs"])
        med = [float(np.median(r["runs"][b])) for b in bs]
        worst = [float(np.max(r["runs"][b])) for b in bs]
        need = [needed(bs, med, eps) for eps in TOLERANCES]
        need_w = [needed(bs, worst, eps) for eps in TOLERANCES]
        hits = [float(np.median([first_hit(h, j_star, eps) for h in r["hist"]])) for eps in TOLERANCES]
        summary[label] = {"needed": need, "needed_worst_seed": need_w, "first_hit": hits, "time_s": r["time"],
                          "nfev": r["nfev"], "median_error": dict(zip(bs, med)), "worst_error": dict(zip(bs, worst))}
        polished = "(no polish)" not in label
        h = ["-", "-"] if polished else [fmt_n(v, bs[-1]) for v in hits]
        log(f"{label:38s}{fmt_n(need[0], bs[-1]):>7s}{fmt_n(need[1], bs[-1]):>7s}"
            f"{fmt_n(need_w[0], bs[-1]):>10s}{fmt_n(need_w[1], bs[-1]):>12s}{h[0]:>9s}{h[1]:>10s}"
            f"{len(r['runs'][bs[-1]]):>6d}{r['time']:>8.1f}{r['time'] / max(r['nfev'], 1) * 1e3:>8.2f}")

    # the claim
    default = wo.DEFAULT_METHOD
    d_need = summary[default]["needed"][1]
    mc_label = "monte_carlo (no polish)"
    mc = summary[mc_label]
    mc_need_emp = mc["needed"][0]
    mc_need_odds = truth["odds"][1e-2]["median_samples"]
    mc_bound = mc_need_emp if mc_need_emp != math.inf else max(all_b)
    holds_emp = 10 * d_need <= mc_bound
    log()
    log(f"claim: the default optimizer ({default}, polish) reaches 0.1 % with at least 10x fewer evaluations "
        f"than Monte Carlo needs for 1 %")
    log(f"  default needs {fmt_n(d_need)} for 0.1 %; plain Monte Carlo needs "
        f"{fmt_n(mc_need_emp, max(all_b))} for 1 % (empirical, {len(rows[mc_label]['hist'])} seeds), "
        f"{mc_need_odds:,.0f} by the level-set volume")
    log(f"  holds: {holds_emp and 10 * d_need <= mc_need_odds} "
        f"(ratio >= {mc_bound / d_need:.0f} empirical, {mc_need_odds / d_need:.0f} by the volume)")

    # tails: five seeds hide a method that fails one run in ten; the scalar methods are cheap enough for 20
    log()
    log(f"tail check, with polish, {TAIL_SEEDS} seeds at budget {TAIL_BUDGET}: share within 0.1 %, worst error, "
        f"distinct results")
    tails = {}
    for method in ("direct-l", "crs2", "mlsl", "isres", "dual_annealing"):
        errs = [(j_star + run(obj, method, TAIL_BUDGET, seed, True)[0].fun) / j_star for seed in range(TAIL_SEEDS)]
        tails[method] = {"share": float(np.mean(np.array(errs) <= 1e-3)), "worst": float(max(errs)),
                         "distinct": len(set(errs))}
        log(f"  {method:24s} {tails[method]['share'] * 100:5.0f} %   worst {max(errs):9.1e}   "
            f"{tails[method]['distinct']:2d} distinct")

    # the choice: for a certificate the worst seed counts, not the median
    best_b = min(summary[lab]["needed_worst_seed"][1] for lab in summary if "(no polish)" not in lab)
    leaders = [lab for lab in summary if "(no polish)" not in lab and summary[lab]["needed_worst_seed"][1] == best_b
               and tails.get(lab, {"share": 1.0})["share"] == 1.0]
    log()
    log(f"within 0.1 % on every seed at the smallest budget ({best_b}) with polish, and no failing tail: {leaders}")
    for lab in leaders:
        np_ = summary.get(lab + " (no polish)")
        top = max(summary[lab]["worst_error"])
        log(f"  {lab}: worst error at {top}: {summary[lab]['worst_error'][top]:.1e}; without polish 0.1 % on every "
            f"seed from {fmt_n(np_['needed_worst_seed'][1], top) if np_ else '?'}")
    log(f"DEFAULT_METHOD = {default!r} ({'one of the leaders' if default in leaders else 'NOT among the leaders'})")
    log(f"total run time {time.perf_counter() - t_start:.0f} s")
    if args.json:
        args.json.write_text(json.dumps({"machine": machine(), "truth": {k: v for k, v in truth.items() if k != "odds"}
                                         | {"odds": {str(k): v for k, v in truth["odds"].items()}},
                                         "summary": summary, "tails": tails}, default=str, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
