"""The gain c of an adaptive threshold, chosen on the points the constant search evaluated.

For a gain c, J^f(c) = sup of theta_j - c theta_rho over the scenarios that
must not fire r_j, and J^d(c) = its inf in the detection window over the
faults r_j must detect. Each is a sup (inf) of functions affine in c, so
J^f(c) is convex, J^d(c) concave and the margin J^d(c) - J^f(c) concave in c:
its largest value over a grid of gains is found without local traps.

Here both are *estimated* on every point the constant campaign's search
simulated (one replay of the store, with one column per gain in the same
simulation: :func:`wcopt.adaptive.model.adapted`); the chosen gain's bounds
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

__all__ = ["reference_gain", "gain_curves"]


def reference_gain(model, witness, signal: str, residual: str) -> float:
    """``theta_j / theta_rho`` at the time of a J^f witness's peak (nan when theta_rho is 0 there).

    Parameters
    ----------
    model : NonlinearModel
        The campaign's model (not adapted).
    witness : wcopt.thresholds.Witness
        The constant J^f witness of ``residual``.
    signal, residual : str
        Names.

    Returns
    -------
    float
        The gain [residual unit / signal unit].
    """
    probe = adapted(model, [Adaptation(residual, signal, 1.0)])
    sc = witness.scenario
    out = probe.evaluate([Scenario(sc.parameters, sc.seed, sc.duration_s, sc.window_s)], traces=True)
    j = model.residuals.index(residual)
    k = int(np.argmin(np.abs(out.t - witness.time_s)))
    theta_j, theta_rho = out.theta[0, j, k], out.theta[0, j, k] - out.theta[0, -1, k]
    return float(theta_j / theta_rho) if theta_rho > 0 and np.isfinite(theta_j) else math.nan


def gain_curves(model, plan, records, pairs, duration_s: float, points: int) -> list[GainCurve]:
    """Estimated J^f(c), J^d(c) of every (residual, signal, c_ref) pair on the stored points.

    Parameters
    ----------
    model : NonlinearModel
        The campaign's model.
    plan : wcopt.worstcase.CampaignPlan
        The constant campaign's plan (families, S-bar).
    records : sequence of EvaluationRecord
        The constant search's evaluated points.
    pairs : sequence of (str, str, float)
        ``(residual, signal, c_ref)``; a nan ``c_ref`` gets no grid.
    duration_s : float
        Horizon [s].
    points : int
        Gains per pair.

    Returns
    -------
    list of GainCurve
        One per pair, in order.
    """
    from wcopt.search import run_points
    grid = [(r, s, c_ref, tuple(float(c_ref) * 2.0 * k / (points - 1) for k in range(points)))
            for r, s, c_ref in pairs if math.isfinite(c_ref)]
    asks = [Adaptation(r, s, c, f"{r}~{s}#{k}") for r, s, _, cs in grid for k, c in enumerate(cs)]
    by_id = {fam.id: fam for fam in plan.families}
    rows = [(by_id[rec.family_id], np.asarray(rec.x, dtype=float), int(rec.seed)) for rec in records
            if rec.family_id in by_id]
    sup = np.full((0, len(asks)), -np.inf)
    wmin = np.full((0, len(asks)), np.inf)
    sides = np.zeros((0, len(asks)), dtype=int)
    if asks and rows:
        sim = adapted(model, asks).simulator()
        nr = len(model.residuals)
        parts = [run_points(sim, duration_s, rows[i:i + 4096])[0] for i in range(0, len(rows), 4096)]
        sup = np.vstack([p.sup[:, nr:] for p in parts])
        wmin = np.vstack([p.window_min[:, nr:] for p in parts])
        js = [model.residuals.index(a.residual) for a in asks]
        sides = np.array([[_side(plan.S, fam, j) for j in js] for fam, _, _ in rows], dtype=int)
    out, col = [], 0
    for r, s, c_ref in pairs:
        unit = f"{model.residual_units[model.residuals.index(r)]}/{model.measured_units[model.measured.index(s)]}"
        if not math.isfinite(c_ref):
            out.append(GainCurve(r, s, unit, math.nan, (), (), (), len(rows), math.nan))
            continue
        cs = grid[[g[:2] for g in grid].index((r, s))][3]
        jf = tuple(float(np.max(sup[sides[:, col + k] == 0, col + k], initial=-np.inf)) for k in range(points))
        jd = tuple(float(np.min(wmin[sides[:, col + k] == 1, col + k], initial=np.inf)) for k in range(points))
        col += points
        margin = [d - f for f, d in zip(jf, jd)]
        best = int(np.argmax(margin))                  # the first (smallest gain) of equal margins
        out.append(GainCurve(r, s, unit, float(c_ref), cs, jf, jd, len(rows), cs[best]))
    return out


def _side(S, fam, j: int) -> int:
    """0: the family must not fire residual j, 1: it must detect, -1: neither."""
    side = Side.of_entry(fam.entry(S, j))
    return -1 if side is None else (0 if side is Side.FALSE else 1)
