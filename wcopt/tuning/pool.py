"""The screening pool: scenarios replayed once, their bounds estimated for any alpha, beta, gamma and delay.

The residuals r_j(t) of a scenario do not depend on the evaluation (eq. 16
is applied by wcopt to what the model returns, and fed back to nothing),
so one replay of a scenario serves every weight and every detection delay.
:func:`build_pool` replays, with traces, the points a finished worst-case
run stored: per subproblem its best ``per_subproblem`` rows, and as many
more drawn at random from each family (seeded), so the pool also holds
scenarios that were not the worst at the run's own weights.
:func:`estimate` then gives, for a weight vector and a delay, the
estimated J^f_j, J^d_j, J_th,j, normalized margins, and worst-case
detection and isolation times over the pool (one compiled pass per
question, :func:`_summaries` and :func:`_crossings`).

These are estimates from below of every sup (J^f, times) and from above of
every inf (J^d) over the campaign: the pool is a subset of its scenarios.
:mod:`wcopt.tuning.front` only uses them to choose which points to verify
by a worst-case campaign of their own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from wcopt.model.contract import Scenario, window_frames
from wcopt.model.evaluate import narendra_weights
from wcopt.thresholds import place_threshold

__all__ = ["Pool", "Estimate", "normalized_margin", "pool_rows", "build_pool", "estimate", "estimates", "isolation_times"]


@dataclass(frozen=True)
class Pool:
    """Replayed scenarios of a campaign: |r_j(t)| and what each scenario bounds.

    Attributes
    ----------
    abs_r : ndarray, shape (n_scenarios, n_residuals, n_frames)
        |r_j| at every frame, in the residual's unit.
    entry : ndarray of int, shape (n_scenarios, n_residuals)
        S-bar entry of the scenario's fault for each residual (0: J^f,
        1: J^d, -1: neither; fault-free scenarios are 0).
    column : ndarray of int, shape (n_scenarios,)
        S-bar column of its fault (-1: fault-free).
    onset_s : ndarray, shape (n_scenarios,)
        Fault onset [s] (nan when fault-free).
    frame_s : float
        Frame [s].
    duration_s : float
        Horizon [s].
    S : ndarray of int, shape (n_residuals, n_faults)
        The designed S-bar.
    """

    abs_r: np.ndarray
    entry: np.ndarray
    column: np.ndarray
    onset_s: np.ndarray
    frame_s: float
    duration_s: float
    S: np.ndarray

    @property
    def size(self) -> int:
        """Scenarios in the pool."""
        return int(self.abs_r.shape[0])


@dataclass(frozen=True, slots=True)
class Estimate:
    """Bounds, thresholds and times over a pool at one weight vector and delay.

    Attributes
    ----------
    j_false, j_detect, threshold : ndarray, shape (n_residuals,)
        Estimated J^f_j, J^d_j and J_th,j (nan: no threshold), in the residual's unit.
    normalized_margin : ndarray, shape (n_residuals,)
        ``(J^d - J^f) / J^d`` [-] (-inf when J^d <= 0).
    detection_s : ndarray, shape (n_residuals, n_faults)
        Worst time from the onset to the first crossing [s] (nan: residual
        j need not detect fault i or has no threshold; inf: a scenario does
        not detect).
    isolation_s : ndarray, shape (n_faults,)
        Worst time from the onset until eq. (19) names the fault [s] (inf: never).
    """

    j_false: np.ndarray
    j_detect: np.ndarray
    threshold: np.ndarray
    normalized_margin: np.ndarray
    detection_s: np.ndarray
    isolation_s: np.ndarray

    @property
    def smallest_margin(self) -> float:
        """The smallest normalized margin over the residuals with a fault to detect [-] (nan: none)."""
        m = self.normalized_margin[~np.isnan(self.normalized_margin)]
        return float(np.min(m)) if m.size else math.nan

    def worst_time(self, objective: str = "detection_time") -> float:
        """The worst-case detection time over (fault, residual), or isolation time over faults [s]."""
        t = self.detection_s if objective == "detection_time" else self.isolation_s
        t = t[~np.isnan(t)]
        return float(np.max(t)) if t.size else math.inf


def normalized_margin(j_false: float, j_detect: float) -> float:
    """``(J^d - J^f) / J^d`` [-]: nan with no fault to detect (J^d = inf), -inf when J^d <= 0.

    Examples
    --------
    >>> normalized_margin(0.2, 1.0), normalized_margin(0.2, float("inf")), normalized_margin(0.2, 0.0)
    (0.8, nan, -inf)
    """
    if math.isinf(j_detect) and j_detect > 0:
        return math.nan
    return (j_detect - j_false) / j_detect if j_detect > 0 else -math.inf


def pool_rows(rows, plan, per_subproblem: int, seed: int) -> list:
    """The stored rows a pool replays: each subproblem's best, and as many drawn per family.

    Parameters
    ----------
    rows : sequence of EvaluationRecord
        A finished run's rows, values decoded (:func:`wcopt.search.decoded`).
    plan : CampaignPlan
        Its plan (families and subproblems).
    per_subproblem : int
        Best rows kept per subproblem; a family also gets that many random rows per residual.
    seed : int
        Seed of the random draw.

    Returns
    -------
    list of (int, tuple of float, int)
        ``(family index, x, noise seed)``, each once, in a fixed order.
    """
    index = {f.id: i for i, f in enumerate(plan.families)}
    by_family: dict = {}
    for r in rows:
        if r.family_id in index and not r.values.diverged:
            by_family.setdefault(index[r.family_id], []).append(r)
    chosen: dict = {}
    rng = np.random.default_rng(seed)
    for sub in plan.subs:
        fam_rows = by_family.get(sub.family, [])
        if sub.side == "false":
            key = lambda r: -r.values.sup[sub.residual]         # noqa: E731 - the best first
        else:
            key = lambda r: r.values.window_min[sub.residual]   # noqa: E731
        for r in sorted(fam_rows, key=key)[:per_subproblem]:
            chosen.setdefault((sub.family, tuple(r.x), int(r.seed)))
        if fam_rows:
            for k in rng.choice(len(fam_rows), size=min(per_subproblem, len(fam_rows)), replace=False):
                r = fam_rows[int(k)]
                chosen.setdefault((sub.family, tuple(r.x), int(r.seed)))
    return list(chosen)


def build_pool(plan, campaign, draws, batch: int = 256) -> Pool:
    """Replay ``draws`` (:func:`pool_rows`) with traces, keeping |r|.

    Parameters
    ----------
    plan : CampaignPlan
        The campaign's plan (its model and families).
    campaign : Campaign
        The campaign.
    draws : sequence of (int, tuple of float, int)
        ``(family index, x, noise seed)``.
    batch : int
        Scenarios per simulation (bounds the memory of the traces).

    Returns
    -------
    Pool
    """
    model, fams = plan.model, plan.families
    sim = model.simulator()
    S = np.asarray(plan.S, dtype=np.int64)
    parts, entry, column, onset = [], [], [], []
    for k in range(0, len(draws), batch):
        chunk = draws[k:k + batch]
        scen = []
        for f, x, seed in chunk:
            p = fams[f].parameters(np.asarray(x, dtype=float))
            scen.append(Scenario(tuple(sorted(p.items())), int(seed), float(campaign.duration_s),
                                 tuple(float(w) for w in fams[f].window(p))))
            entry.append([fams[f].entry(S, j) for j in range(S.shape[0])])
            column.append(fams[f].column)
            onset.append(p[fams[f].onset] if fams[f].column >= 0 else math.nan)
        out = model.evaluate(scen, traces=True, simulator=sim)
        parts.append(np.abs(np.asarray(out.r, dtype=np.float64)))
        frame_s = float(out.t[1] - out.t[0]) if out.t.size > 1 else float(campaign.duration_s)
    return Pool(np.concatenate(parts), np.asarray(entry, dtype=np.int64), np.asarray(column, dtype=np.int64),
                np.asarray(onset, dtype=float), frame_s, float(campaign.duration_s), S)


@numba.njit(cache=True, parallel=True)
def _summaries(abs_r, alpha, beta, w, c, k0, k1):  # pragma: no cover - numba
    """sup over the run and min over frames k0..k1 of theta (eq. 16), per weight vector, scenario and residual.

    ``alpha, beta, w, c``: shape (P,), one weight vector per row; ``k0, k1``:
    shape (P, n). Each |r| row is read once for all P (it stays in cache).
    """
    n, nr, nf = abs_r.shape
    P = alpha.size
    sup = np.full((P, n, nr), -np.inf)
    wmin = np.full((P, n, nr), np.inf)
    for i in numba.prange(n):
        z = np.zeros(P)
        s_loc = np.empty(P)
        w_loc = np.empty(P)
        lo = k0[:, i].copy()
        hi = k1[:, i].copy()
        for j in range(nr):
            z[:] = 0.0
            s_loc[:] = -np.inf
            w_loc[:] = np.inf
            for k in range(nf):
                a = abs_r[i, j, k]
                for q in range(P):
                    th = alpha[q] * a + beta[q] * z[q]
                    z[q] = w[q] * z[q] + c[q] * a
                    s_loc[q] = max(s_loc[q], th)
                    w_loc[q] = min(w_loc[q], th if lo[q] <= k <= hi[q] else np.inf)
            for q in range(P):
                sup[q, i, j] = s_loc[q]
                wmin[q, i, j] = w_loc[q]
    return sup, wmin


@numba.njit(cache=True, parallel=True)
def _crossings(abs_r, alpha, beta, w, c, thr, k_on):  # pragma: no cover - numba
    """First frame with theta_j >= thr[q, j], per weight vector q: from the start, and from frame k_on (-1: none)."""
    n, nr, nf = abs_r.shape
    P = alpha.size
    first = np.full((P, n, nr), -1, dtype=np.int64)
    after = np.full((P, n, nr), -1, dtype=np.int64)
    for i in numba.prange(n):
        z = np.zeros(P)
        f_loc = np.empty(P, dtype=np.int64)
        a_loc = np.empty(P, dtype=np.int64)
        on = k_on[i]
        for j in range(nr):
            z[:] = 0.0
            f_loc[:] = -1
            a_loc[:] = -1
            left = 0
            for q in range(P):
                if thr[q, j] == thr[q, j]:       # nan: no threshold, never fires
                    left += 1
                else:
                    a_loc[q] = -2                # never looked for
            for k in range(nf):
                if left == 0:
                    break
                a = abs_r[i, j, k]
                for q in range(P):
                    th = alpha[q] * a + beta[q] * z[q]
                    z[q] = w[q] * z[q] + c[q] * a
                    if a_loc[q] == -1 and th >= thr[q, j]:
                        if f_loc[q] < 0:
                            f_loc[q] = k
                        if k >= on:
                            a_loc[q] = k
                            left -= 1
            for q in range(P):
                first[q, i, j] = f_loc[q]
                after[q, i, j] = max(a_loc[q], -1)
    return first, after


def isolation_times(first_s: np.ndarray, column: np.ndarray, S: np.ndarray) -> np.ndarray:
    """When eq. (19) on the latched fired set first names each scenario's own fault [s in the run].

    Parameters
    ----------
    first_s : ndarray, shape (n_scenarios, n_residuals)
        First crossing per residual [s] (nan: never).
    column : ndarray of int, shape (n_scenarios,)
        Each scenario's fault column (>= 0).
    S : ndarray of int, shape (n_residuals, n_faults)
        Designed S-bar (1, 0, -1 don't care).

    Returns
    -------
    ndarray, shape (n_scenarios,)
        inf where the fault is never named.
    """
    n, nr = first_s.shape
    out = np.full(n, np.inf)
    ones, zeros = (S == 1), (S == 0)
    for j in range(nr):                         # the named set can only change at a crossing
        t = first_s[:, j]
        sig = first_s <= t[:, None]             # (n, nr): fired by t (nan compares False)
        match = ((sig[:, :, None] | ~ones[None]) & (~sig[:, :, None] | ~zeros[None])).all(axis=1)   # (n, nf)
        unique = match.sum(axis=1) == 1
        own = match[np.arange(n), column]
        hit = np.isfinite(t) & unique & own
        out = np.where(hit & (t < out), t, out)
    return out


def estimate(pool: Pool, alpha: float, beta: float, gamma: float, delay_s: float, length_s: float,
             policy: str = "midpoint", factor: float = 1.2) -> Estimate:
    """The bounds, thresholds and worst-case times over the pool at one weight vector and delay.

    Parameters
    ----------
    pool : Pool
        Replayed scenarios.
    alpha, beta, gamma : float
        Weights of eq. (16) (alpha [-], beta and gamma [1/s]).
    delay_s, length_s : float
        Detection window after the onset [s].
    policy, factor
        Threshold placement (:func:`wcopt.thresholds.place_threshold`).

    Returns
    -------
    Estimate
    """
    return estimates(pool, np.array([[alpha, beta, gamma, delay_s]]), length_s, policy, factor)[0]


def estimates(pool: Pool, points, length_s: float, policy: str = "midpoint", factor: float = 1.2) -> list:
    """:func:`estimate` of many points at once: each |r| row is read once for all of them.

    Parameters
    ----------
    pool : Pool
        Replayed scenarios.
    points : array_like, shape (P, 4)
        alpha [-], beta [1/s], gamma [1/s], delay_s [s] per row.
    length_s : float
        Detection window length [s].
    policy, factor
        Threshold placement.

    Returns
    -------
    list of Estimate
        One per row.
    """
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    dt, nf = pool.frame_s, pool.abs_r.shape[2]
    wc = [narendra_weights(g, dt, math) for g in pts[:, 2]]
    w, c = np.array([x[0] for x in wc], dtype=float), np.array([x[1] for x in wc], dtype=float)
    k0 = np.empty((len(pts), pool.size), dtype=np.int64)
    k1 = np.empty_like(k0)
    for q, d in enumerate(pts[:, 3]):
        win = np.stack([pool.onset_s + d, pool.onset_s + d + length_s], axis=1)
        k0[q], k1[q] = window_frames(win, dt, nf, pool.duration_s)
    a, b = np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1])
    sup, wmin = _summaries(pool.abs_r, a, b, w, c, k0, k1)
    nr, nfault = pool.S.shape
    jf = np.stack([np.max(np.where(pool.entry[None, :, j] == 0, sup[:, :, j], -np.inf), axis=1) for j in range(nr)], 1)
    jd = np.stack([np.min(np.where(pool.entry[None, :, j] == 1, wmin[:, :, j], np.inf), axis=1) for j in range(nr)], 1)
    thr = np.array([[place_threshold(f, d, policy, factor)[0] for f, d in zip(rf, rd)] for rf, rd in zip(jf, jd)])
    k_on = np.where(np.isfinite(pool.onset_s), np.ceil(np.nan_to_num(pool.onset_s) / dt - 1e-9), nf + 1)
    k_on = k_on.astype(np.int64)
    first, after = _crossings(pool.abs_r, a, b, w, c, np.ascontiguousarray(thr), k_on)
    out = []
    for q in range(len(pts)):
        margin = np.array([normalized_margin(f, d) for f, d in zip(jf[q], jd[q])])
        out.append(Estimate(jf[q], jd[q], thr[q], margin, _detection(pool, after[q], thr[q], k_on, dt, nr, nfault),
                            _isolation(pool, first[q], dt, nfault)))
    return out


def _detection(pool: Pool, after, thr, k_on, dt: float, nr: int, nfault: int) -> np.ndarray:
    """Worst detection time per (residual, fault) over the pool's scenarios that must detect it [s]."""
    out = np.full((nr, nfault), np.nan)
    for i in range(nfault):
        rows = pool.column == i
        for j in range(nr):
            if pool.S[j, i] != 1 or not math.isfinite(thr[j]) or not rows.any():
                continue
            k = after[rows, j]
            out[j, i] = math.inf if (k < 0).any() else float(np.max(np.maximum(k - k_on[rows], 0)) * dt)
    return out


def _isolation(pool: Pool, first, dt: float, nfault: int) -> np.ndarray:
    """Worst isolation time per fault over the pool's scenarios of that fault [s]."""
    faulty = pool.column >= 0
    t_first = np.where(first >= 0, first * dt, np.nan)[faulty]
    t_iso = isolation_times(t_first, pool.column[faulty], pool.S) - pool.onset_s[faulty]
    out = np.full(nfault, np.nan)
    for i in range(nfault):
        sel = pool.column[faulty] == i
        if sel.any():
            out[i] = float(np.max(np.maximum(t_iso[sel], 0.0)))
    return out
