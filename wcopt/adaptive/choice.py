"""The gain c of an adaptive threshold, chosen on the points the constant search evaluated.

For a gain c, J^f(c) = sup of theta_j - c theta_rho over the scenarios that
must not fire r_j, and J^d(c) = its inf in the detection window over the
faults r_j must detect. Each is a sup (inf) of functions affine in c, so
J^f(c) is convex, J^d(c) concave and the margin J^d(c) - J^f(c) concave in c:
its largest value over a grid of gains is found without local traps.

Here both are *estimated* on every point the constant campaign's search
simulated (one replay of the store, with one column per gain in the same
simulation: :func:`grid_model`); the chosen gain's bounds
are then searched as any bound (:mod:`wcopt.adaptive.synthesis`). The grid
runs from 0 to twice ``c_ref``, the gain at which ``c theta_rho`` equals theta_j
at the constant J^f witness's peak (it cancels that witness).
"""

from __future__ import annotations

import math
import numpy as np

from wcopt.adaptive.model import Adaptation, adapted
from wcopt.thresholds import GainCurve
from wcopt.model.contract import Scenario
from wcopt.scenarios import Side

__all__ = ["grid_model", "reference_gains", "gain_curves"]


def grid_model(model, pairs, gains):
    """The model with one column per (pair, gain): ``"r1~u_mm#k"``, in pair order.

    Its kernel does not depend on the gains (they are parameters), so every
    grid of the same shape runs on one compiled kernel.
    """
    return adapted(model, [Adaptation(r, s, float(c), f"{r}~{s}#{k}") for (r, s), cs in zip(pairs, gains)
                           for k, c in enumerate(cs)])


def reference_gains(model, witnesses, pairs, points: int) -> list[float]:
    """Per (residual, signal): ``theta_j / theta_rho`` at the peak of the residual's J^f witness.

    The gain at which ``c theta_rho`` cancels that witness's theta_j (nan
    where theta_rho is 0 there: the signal cannot adapt the residual there).

    Parameters
    ----------
    model : NonlinearModel
        The campaign's model (not adapted).
    witnesses : mapping of str to Witness
        The constant J^f witness of each residual.
    pairs : sequence of (str, str)
        ``(residual, signal)``.
    points : int
        Gains per pair of the grid that follows (the probe runs on its kernel).

    Returns
    -------
    list of float
        Gains [residual unit / signal unit], in pair order.
    """
    probe = grid_model(model, pairs, [(0.0, 1.0) + (0.0,) * (points - 2)] * len(pairs))   # theta_j, theta_j - theta_rho
    out = []
    for n, (r, s) in enumerate(pairs):
        w = witnesses[r]
        sc = w.scenario
        res = probe.evaluate([Scenario(sc.parameters, sc.seed, sc.duration_s, sc.window_s)], traces=True)
        k = int(np.argmin(np.abs(res.t - w.time_s)))
        theta_j = res.theta[0, n * points, k]
        theta_rho = theta_j - res.theta[0, n * points + 1, k]
        out.append(float(theta_j / theta_rho) if theta_rho > 0 and np.isfinite(theta_j) else math.nan)
    return out


def gain_curves(model, plan, records, pairs, c_refs, duration_s: float, points: int) -> list[GainCurve]:
    """Estimated J^f(c), J^d(c) of every (residual, signal) on the stored points, over its grid.

    Parameters
    ----------
    model : NonlinearModel
        The campaign's model.
    plan : wcopt.worstcase.CampaignPlan
        The constant campaign's plan (families, S-bar).
    records : sequence of EvaluationRecord
        The constant search's evaluated points.
    pairs : sequence of (str, str)
        ``(residual, signal)``.
    c_refs : sequence of float
        :func:`reference_gains`; a nan one gets no grid (its curve is empty).
    duration_s : float
        Horizon [s].
    points : int
        Gains per pair, 0 to ``2 c_ref``.

    Returns
    -------
    list of GainCurve
        One per pair, in order.
    """
    from wcopt.search import run_points
    grids = [tuple(float(c) * 2.0 * k / (points - 1) for k in range(points)) if math.isfinite(c) else (0.0,) * points
             for c in c_refs]
    by_id = {fam.id: fam for fam in plan.families}
    rows = [(by_id[rec.family_id], np.asarray(rec.x, dtype=float), int(rec.seed)) for rec in records
            if rec.family_id in by_id and not _diverged(rec)]
    ncol = len(pairs) * points
    sup, wmin = np.full((0, ncol), -np.inf), np.full((0, ncol), np.inf)
    sides = np.zeros((0, len(pairs)), dtype=int)
    if rows and pairs:
        sim = grid_model(model, pairs, grids).simulator()
        parts = [run_points(sim, duration_s, rows[i:i + 4096])[0] for i in range(0, len(rows), 4096)]
        ok = np.concatenate([~p.diverged for p in parts])
        sup = np.vstack([p.sup for p in parts])[ok]
        wmin = np.vstack([p.window_min for p in parts])[ok]
        js = [model.residuals.index(r) for r, _ in pairs]
        sides = np.array([[_side(plan.S, fam, j) for j in js] for fam, _, _ in rows], dtype=int)[ok]
    out = []
    for n, ((r, s), c_ref, cs) in enumerate(zip(pairs, c_refs, grids)):
        unit = f"{model.residual_units[model.residuals.index(r)]}/{model.measured_units[model.measured.index(s)]}"
        if not math.isfinite(c_ref):
            out.append(GainCurve(r, s, unit, math.nan, (), (), (), len(rows), math.nan))
            continue
        cols = range(n * points, (n + 1) * points)
        jf = tuple(float(np.max(sup[sides[:, n] == 0, c], initial=-np.inf)) for c in cols)
        jd = tuple(float(np.min(wmin[sides[:, n] == 1, c], initial=np.inf)) for c in cols)
        margin = [d - f for f, d in zip(jf, jd)]
        out.append(GainCurve(r, s, unit, float(c_ref), cs, jf, jd, len(sup), cs[int(np.argmax(margin))]))
    return out


def _diverged(rec) -> bool:
    """A stored row of a diverged simulation (on_divergence): not a point of either bound."""
    values = rec.values if isinstance(rec.values, dict) else {}
    return bool(values.get("diverged", 0))


def _side(S, fam, j: int) -> int:
    """0: the family must not fire residual j, 1: it must detect, -1: neither."""
    side = Side.of_entry(fam.entry(S, j))
    return -1 if side is None else (0 if side is Side.FALSE else 1)
