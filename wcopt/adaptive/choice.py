"""The gain c of an adaptive threshold, chosen on the points the constant search evaluated.

For a gain c, J^f(c) = sup of theta_j - c theta_rho over the scenarios that
must not fire r_j, and J^d(c) = its inf in the detection window over the
faults r_j must detect. Each is a sup (inf) of functions affine in c, so
J^f(c) is convex, J^d(c) concave and the margin J^d(c) - J^f(c) concave in c:
its largest value over a grid of gains is found without local traps.

Here both are *estimated* on every point the constant campaign's search
simulated: one replay of the store on a probe model (:func:`probe_model`)
whose traces give theta_j(t) and theta_rho(t) of every residual and signal
tried, from which theta_j - c theta_rho is formed for every gain of the grid
(so the kernel does not grow with the grid). The chosen gain's bounds are
then searched as any bound (:mod:`wcopt.adaptive.synthesis`). The grid runs
from 0 to twice ``c_ref``, the gain at which ``c theta_rho`` equals theta_j at
the constant J^f witness's peak (it cancels that witness).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any
import numpy as np

from wcopt.adaptive.model import Adaptation, adapted
from wcopt.thresholds import GainCurve
from wcopt.model.contract import Scenario
from wcopt.scenarios import Side

__all__ = ["probe_model", "Probe", "reference_gains", "gain_curves"]


#: Scenarios per replayed batch (their traces: scenarios x columns x frames doubles).
_BATCH = 256


@dataclass(frozen=True, slots=True)
class Probe:
    """A model whose traces give theta_j(t) of the residuals and theta_rho(t) of the signals tried.

    Attributes
    ----------
    model : NonlinearModel
        Columns: theta_j of each residual (gain 0), then theta_r0 - theta_rho of
        each signal (gain 1 on the first residual r0).
    residuals, signals : tuple of str
        What it probes, in column order.
    sim : simulator
        The model's simulator (built once).
    """

    model: Any
    residuals: tuple
    signals: tuple
    sim: Any = None

    def split(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(theta_j, theta_rho)`` traces, shapes (n, residuals, frames) and (n, signals, frames)."""
        nr = len(self.residuals)
        return theta[:, :nr], theta[:, :1] - theta[:, nr:]


def probe_model(model, residuals, signals) -> Probe:
    """The :class:`Probe` of some residuals and signals of a model (one small kernel for any grid)."""
    residuals, signals = tuple(residuals), tuple(signals)
    asks = [Adaptation(r, signals[0], 0.0, f"{r}") for r in residuals]
    asks += [Adaptation(residuals[0], s, 1.0, f"{residuals[0]}-{s}") for s in signals]
    probe = adapted(model, asks)
    return Probe(probe, residuals, signals, probe.simulator())


def reference_gains(probe: Probe, witnesses, pairs) -> list[float]:
    """Per (residual, signal): ``theta_j / theta_rho`` at the peak of the residual's J^f witness.

    The gain at which ``c theta_rho`` cancels that witness's theta_j (nan
    where theta_rho is 0 there: the signal cannot adapt the residual there).

    Parameters
    ----------
    probe : Probe
        :func:`probe_model` of the residuals and signals.
    witnesses : mapping of str to Witness
        The constant J^f witness of each residual.
    pairs : sequence of (str, str)
        ``(residual, signal)``.

    Returns
    -------
    list of float
        Gains [residual unit / signal unit], in pair order.
    """
    out = []
    for r, s in pairs:
        w = witnesses[r]
        sc = w.scenario
        res = probe.model.evaluate([Scenario(sc.parameters, sc.seed, sc.duration_s, sc.window_s)], traces=True,
                                   simulator=probe.sim)
        th, rho = probe.split(res.theta)
        k = int(np.argmin(np.abs(res.t - w.time_s)))
        theta_j, theta_rho = th[0, probe.residuals.index(r), k], rho[0, probe.signals.index(s), k]
        out.append(float(theta_j / theta_rho) if theta_rho > 0 and np.isfinite(theta_j) else math.nan)
    return out


def gain_curves(probe: Probe, plan, records, pairs, c_refs, duration_s: float, points: int) -> tuple[list, list]:
    """Estimated J^f(c), J^d(c) of every (residual, signal) on the stored points, over its grid.

    Parameters
    ----------
    probe : Probe
        :func:`probe_model` of the residuals and signals.
    plan : wcopt.worstcase.CampaignPlan
        The constant campaign's plan (families, S-bar).
    records : sequence of EvaluationRecord
        The constant search's evaluated points, typed (:func:`wcopt.search.decoded`; diverged
        ones are left out).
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
    curves : list of GainCurve
        One per pair, in order.
    defining : list of tuple
        Per pair, ``(side, (family, x, seed))`` of the stored points that
        attain the estimates of J^f (side 0) and J^d (side 1) at the chosen gain (the synthesis replays
        them on the adapted kernel: a known scenario is never left out of
        a bound).
    """
    model = plan.model
    grids = [np.array([float(c) * 2.0 * k / (points - 1) for k in range(points)]) if math.isfinite(c)
             else np.zeros(points) for c in c_refs]
    by_id = {fam.id: fam for fam in plan.families}
    rows = [(by_id[rec.family_id], np.asarray(rec.x, dtype=float), int(rec.seed)) for rec in records
            if rec.family_id in by_id and not _diverged(rec)]
    jf = np.full((len(pairs), points), -np.inf)
    jd = np.full((len(pairs), points), np.inf)
    where = np.full((2, len(pairs), points), -1, dtype=np.int64)      # the rows attaining jf, jd
    used = 0
    for i in range(0, len(rows), _BATCH):
        used += _fold(probe, plan, rows[i:i + _BATCH], i, pairs, grids, duration_s, jf, jd, where)
    out: list = []
    defining: list = []
    for n, ((r, s), c_ref) in enumerate(zip(pairs, c_refs)):
        unit = f"{model.residual_units[model.residuals.index(r)]}/{model.measured_units[model.measured.index(s)]}"
        if not math.isfinite(c_ref):
            out.append(GainCurve(r, s, unit, math.nan, (), (), (), used, math.nan))
            defining.append(())
            continue
        best = int(np.argmax(jd[n] - jf[n]))            # the first (smallest gain) of equal margins
        out.append(GainCurve(r, s, unit, float(c_ref), tuple(map(float, grids[n])), tuple(map(float, jf[n])),
                             tuple(map(float, jd[n])), used, float(grids[n][best])))
        defining.append(tuple((side, rows[k]) for side, k in enumerate(where[:, n, best]) if k >= 0))
    return out, defining


def _fold(probe: Probe, plan, rows, offset: int, pairs, grids, duration_s: float, jf, jd, where) -> int:
    """Replay one batch of stored points; fold its theta_j - c theta_rho into ``jf``, ``jd`` (rows in ``where``)."""
    from wcopt.model.contract import window_frames
    res, params = _traced(probe, rows, duration_s)
    th, rho = probe.split(res.theta)
    n_frames = th.shape[2]
    windows = np.array([fam.window(p) for (fam, _, _), p in zip(rows, params)], dtype=float)
    k0, k1 = window_frames(windows, float(res.t[1] - res.t[0]) if n_frames > 1 else 1.0, n_frames, duration_s)
    frames = np.arange(n_frames)
    in_window = (frames[None, :] >= k0[:, None]) & (frames[None, :] <= k1[:, None])
    ok = ~np.asarray(res.diverged, dtype=bool)
    residuals = list(plan.model.residuals)
    side_of = {r: np.array([_side(plan.S, fam, residuals.index(r)) for fam, _, _ in rows]) for r in probe.residuals}
    for n, (r, s) in enumerate(pairs):
        j, i, sides = probe.residuals.index(r), probe.signals.index(s), side_of[r]
        col = th[:, j, None, :] - grids[n][None, :, None] * rho[:, i, None, :]      # (n, gains, frames)
        sup = np.where((ok & (sides == 0))[:, None], np.max(col, axis=2), -np.inf)            # (n, gains)
        low = np.where((ok & (sides == 1))[:, None],
                       np.min(np.where(in_window[:, None, :], col, np.inf), axis=2), np.inf)
        for side, vals, best, better in ((0, sup, jf, np.greater), (1, low, jd, np.less)):
            k = np.argmax(vals, axis=0) if side == 0 else np.argmin(vals, axis=0)
            v = vals[k, np.arange(vals.shape[1])]
            take = better(v, best[n])
            best[n] = np.where(take, v, best[n])
            where[side, n] = np.where(take, offset + k, where[side, n])
    return int(ok.sum())


def _traced(probe: Probe, rows, duration_s: float):
    """The probe's traces of stored points: (BatchOutput with traces, the points' kernel parameters)."""
    params = [fam.parameters(x) for fam, x, _ in rows]
    scenarios = [Scenario(tuple(sorted(p.items())), int(seed), float(duration_s), tuple(map(float, fam.window(p))))
                 for (fam, _, seed), p in zip(rows, params)]
    return probe.model.evaluate(scenarios, traces=True, simulator=probe.sim), params


def _diverged(rec) -> bool:
    """A stored row (typed values, :func:`wcopt.search.decoded`) of a diverged simulation: in neither bound."""
    return bool(rec.values.diverged)


def _side(S, fam, j: int) -> int:
    """0: the family must not fire residual j, 1: it must detect, -1: neither."""
    side = Side.of_entry(fam.entry(S, j))
    return -1 if side is None else (0 if side is Side.FALSE else 1)
