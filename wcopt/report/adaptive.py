"""The report's adaptive thresholds: theta_j(t) against J_th(t) = J_0 + c theta_rho(t), and isolation with them.

:func:`adaptive_traces` replays the J^f and J^d witness of each adaptive
threshold on a probe of the model (theta_j and theta_rho in one run) and
returns theta_j(t) and J_th(t); :func:`flight_isolation` replays each J^d
witness at the flight thresholds (:mod:`wcopt.adaptive.decide`: constant
where a constant threshold exists, adaptive where it does not) and names the
fault eq. (19) isolates, as the paper's Fig. 4 shows it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wcopt.model.contract import Scenario
from wcopt.thresholds import ThresholdSet

__all__ = ["AdaptiveTrace", "adaptive_traces", "flight_isolation", "adaptive_figure", "isolation_figure"]


@dataclass
class AdaptiveTrace:
    """theta_j(t) and J_th(t) of one witness of an adaptive threshold.

    Attributes
    ----------
    residual, signal, side : str
        The residual, the signal and ``"false"`` or ``"detect"``.
    description : str
        The witness in words.
    value, replayed : float
        The stored bound of theta_j - c theta_rho and the replay's.
    t, theta, threshold : ndarray
        Time [s], theta_j(t) and J_th(t) [residual unit] (where the
        adaptive threshold is not feasible, J^f(c) + c theta_rho(t): the
        lowest that no must-not-fire scenario crosses).
    window_s : tuple of float
        Detection window (nan, nan when none).
    feasible : bool
        The adaptive threshold separates the scenarios.
    """

    residual: str
    signal: str
    side: str
    description: str
    value: float
    replayed: float
    t: np.ndarray
    theta: np.ndarray
    threshold: np.ndarray
    window_s: tuple
    feasible: bool = True


def adaptive_traces(ts: ThresholdSet, model) -> list[AdaptiveTrace]:
    """Replay the witnesses of each residual's best adaptive threshold of ``ts`` on ``model`` (not adapted).

    Two kernels serve every threshold, both compiled by the run: the adapted
    model of all the gains (its columns give the replayed bounds, bit for
    bit) and the probe of the choice (theta_j and theta_rho, for J_th(t)).
    """
    from wcopt.adaptive.choice import probe_model
    from wcopt.adaptive.model import Adaptation, adapted
    if not ts.adaptive:
        return []
    names = tuple(dict.fromkeys(a.residual for a in ts.adaptive))
    signals = tuple(dict.fromkeys(a.signal for a in ts.adaptive))
    probe = probe_model(model, names, signals)
    columns = adapted(model, [Adaptation(a.residual, a.signal, a.c) for a in ts.adaptive])
    col_sim = columns.simulator()
    out = []
    best: dict[str, int] = {}
    for n, a in enumerate(ts.adaptive):          # per residual its best try: the feasible one, else the closest
        if a.residual not in best or a.bounds.margin > ts.adaptive[best[a.residual]].bounds.margin:
            best[a.residual] = n
    for n, a in enumerate(ts.adaptive):
        if best[a.residual] != n:
            continue
        # the threshold drawn: J_0 + c theta_rho, or (no J_0) the lowest one that no must-not-fire scenario crosses
        level = a.bounds.threshold if math.isfinite(a.bounds.threshold) else a.bounds.j_false
        for side, w in (("false", a.bounds.witness_false), ("detect", a.bounds.witness_detect)):
            if w is None:
                continue
            sc = Scenario(w.scenario.parameters, w.scenario.seed, w.scenario.duration_s, w.scenario.window_s)
            res = columns.evaluate([sc], simulator=col_sim)
            traced = probe.model.evaluate([sc], traces=True, simulator=probe.sim)
            th, rho = probe.split(traced.theta)
            theta = th[0, names.index(a.residual)]
            got = float(res.sup[0, n] if side == "false" else res.window_min[0, n])
            out.append(AdaptiveTrace(a.residual, a.signal, side, w.description, float(w.value), got,
                                     np.asarray(traced.t), theta, level + a.c * rho[0, signals.index(a.signal)],
                                     tuple(sc.window_s), math.isfinite(a.bounds.threshold)))
    return out


def flight_isolation(ts: ThresholdSet, model) -> list[tuple]:
    """``[(scenario words, expected fault, Decision, t, theta / J_th per residual)]`` for each adaptive J^d witness."""
    from wcopt.adaptive.decide import decide, flight_model, flight_thresholds
    chosen = flight_thresholds(ts)
    fm = flight_model(ts, model)
    thr = np.array([f.j0 for f in chosen], dtype=float)
    out = []
    for a in ts.adaptive:
        w = a.bounds.witness_detect
        if w is None or not a.feasible:
            continue
        sc = Scenario(w.scenario.parameters, w.scenario.seed, w.scenario.duration_s, w.scenario.window_s)
        column = fm.evaluate([sc], thr, traces=True).theta[0]        # theta_j - c_j theta_rho_j
        theta = model.evaluate([sc], traces=True)
        (d,) = decide(ts, model, [sc])
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = theta.theta[0] / (thr[:, None] + theta.theta[0] - column)     # theta_j / J_th,j(t)
        out.append((w.description, w.family, d, np.asarray(theta.t), ratio))
    return out


def adaptive_figure(traces: list[AdaptiveTrace]):
    """One panel per witness: theta_j(t) (solid) against J_th(t) = J_0 + c theta_rho(t) (dashed)."""
    from wcopt.report.figures import _figure
    n = max(1, len(traces))
    ncol = 2
    nrow = -(-n // ncol)
    fig = _figure((10.4, 2.3 * nrow + 0.6))
    axes = fig.subplots(nrow, ncol, squeeze=False)
    for k, tr in enumerate(traces):
        ax = axes[k // ncol, k % ncol]
        ax.plot(tr.t, tr.theta, lw=1.0, label=f"theta_{tr.residual}")
        ax.plot(tr.t, tr.threshold, "--", lw=1.0, label=(f"J_th(t) on {tr.signal}" if tr.feasible else
                                                         f"J^f(c) + c theta_{tr.signal}(t): no J_0 fits"))
        if all(math.isfinite(v) for v in tr.window_s):
            ax.axvspan(*tr.window_s, color="0.9")
        ax.set_title(f"{tr.residual} {'J^f' if tr.side == 'false' else 'J^d'} witness: {tr.description}"[:90],
                     fontsize=7)
        ax.legend(fontsize=6, loc="upper left")
        ax.tick_params(labelsize=7)
    for k in range(len(traces), nrow * ncol):
        axes[k // ncol, k % ncol].set_visible(False)
    fig.suptitle("each residual's best adaptive threshold: theta_j(t) against J_th(t) = J_0 + c theta_rho(t) at "
                 "its witnesses (grey: detection window)", fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    return fig


def isolation_figure(ts: ThresholdSet, cases: list[tuple]):
    """theta_j(t) / J_th,j(t) of every residual at the flight thresholds, per case (above 1: fired)."""
    from wcopt.report.figures import _figure
    n = max(1, len(cases))
    fig = _figure((6.0, 2.4 * n + 0.5))
    axes = fig.subplots(n, 1, squeeze=False)
    names = [r.residual for r in ts.residuals]
    for k, (words, family, d, t, ratio) in enumerate(cases):
        ax = axes[k, 0]
        for j, name in enumerate(names):
            if np.all(np.isnan(ratio[j])):
                continue
            ax.plot(t, np.clip(ratio[j], 1e-3, None), lw=0.9, label=name + (" *" if name in d.fired else ""))
        ax.axhline(1.0, color="k", lw=0.6)
        ax.set_yscale("log")
        ax.set_title(f"{family}: fired {', '.join(d.fired) or 'none'} -> isolated {d.isolated}"[:90], fontsize=7)
        ax.legend(fontsize=6, ncol=4, loc="upper left")
        ax.tick_params(labelsize=7)
    axes[-1, 0].set_xlabel("t [s]", fontsize=8)
    fig.suptitle("decision (17) and isolation (19) at the flight thresholds: theta_j(t) / J_th,j(t) "
                 "(above 1: fired, *)", fontsize=9)
    fig.tight_layout()
    return fig
