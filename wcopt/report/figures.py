"""The report's figures: theta_j(t) of the witnesses against J_th, and optimizer convergence.

Built with :class:`matplotlib.figure.Figure` alone (no pyplot: the backend
is left as it is); ``plot_*`` write them as PNG.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np

from wcopt.report.replay import WitnessTrace
from wcopt.files.runrecord import SubproblemEntry, entries_of
from wcopt.scenarios import Side
from wcopt.thresholds import ThresholdSet

# a glyph the font lacks (a name from a file) is drawn as a box, not warned about on stderr
warnings.filterwarnings("ignore", message="Glyph .* missing from font")

__all__ = ["witness_theta_figure", "plot_witness_theta", "convergence_figure", "plot_convergence"]


def _figure(figsize):
    """A figure outside pyplot: no backend switch, nothing to close."""
    from matplotlib.figure import Figure
    return Figure(figsize=figsize)


def witness_theta_figure(ts: ThresholdSet, traces: list[WitnessTrace]):
    """theta_j(t) of each residual's witnesses against J_th.

    One subplot per residual. The y axis is logarithmic, so a fault-free
    witness orders of magnitude below the faulty one still shows how close
    it comes to J_th; a marker sits where each witness attains its bound
    (the sup, or the window minimum). Built with
    :class:`matplotlib.figure.Figure` alone (no pyplot, the backend is left
    as it is).

    Parameters
    ----------
    ts : ThresholdSet
        The thresholds J_th and bounds drawn.
    traces : list of WitnessTrace
        The replayed witnesses (:func:`witness_traces`).

    Returns
    -------
    matplotlib.figure.Figure
        Axes of shape ``(nrow, ncol)``, one per residual in bank order.
    """
    n = len(ts.residuals)
    ncol = 2 if n > 3 else 1
    nrow = -(-n // ncol)
    fig = _figure((5.2 * ncol, 2.1 * nrow + 0.6))
    axes = fig.subplots(nrow, ncol, squeeze=False)
    for k, r in enumerate(ts.residuals):
        _witness_panel(axes[k // ncol, k % ncol], r, [tr for tr in traces if tr.residual == r.residual])
    for k in range(n, nrow * ncol):
        axes[k // ncol, k % ncol].set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]", fontsize=8)
    fig.suptitle("theta_j(t) of the witnesses against J_th (log scale; markers: where each bound is attained)",
                 fontsize=10)
    fig.tight_layout()
    return fig


def _witness_panel(ax, r, traces: list[WitnessTrace]) -> None:
    """One residual's panel: its witnesses' theta(t), J_th, the detection window, log scale.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Where to draw.
    r : wcopt.thresholds.ResidualThreshold
        The residual's bounds and threshold.
    traces : list of WitnessTrace
        Its replayed witnesses.
    """
    levels = [v for v in (r.j_false, r.threshold, r.j_detect) if math.isfinite(v) and v > 0]
    top = max(levels, default=1.0)
    for tr in traces:
        th = np.asarray(tr.theta, dtype=float)
        if th.size and np.isfinite(th).any():
            top = max(top, float(np.nanmax(th)))
        if tr.side == Side.FALSE:
            _false_witness(ax, tr, th)
        else:
            _detect_witness(ax, tr, th)
    if math.isfinite(r.threshold):
        ax.axhline(r.threshold, color="tab:red", ls="--", lw=1, label=f"J_th = {r.threshold:.4g}")
    ax.set_yscale("log")
    ax.set_ylim(min(levels, default=top) / 30, top * 2)
    ax.set_title(f"{r.residual} [{r.unit}]" + ("" if r.feasible else "  INFEASIBLE"), fontsize=9,
                 color="black" if r.feasible else "red")
    ax.set_ylabel("theta", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=6, loc="best")


def _false_witness(ax, tr: WitnessTrace, th: np.ndarray) -> None:
    """A J^f witness's theta(t), a marker at its sup."""
    ax.plot(tr.t, th, lw=1, color="tab:blue", label=f"J^f witness ({tr.family})")
    if th.size:
        i = int(np.nanargmax(th))
        ax.plot(tr.t[i], th[i], "v", color="tab:blue", ms=4)


def _detect_witness(ax, tr: WitnessTrace, th: np.ndarray) -> None:
    """A J^d witness's theta(t), its detection window, a marker at its minimum there."""
    ax.plot(tr.t, th, lw=1, color="tab:green", label=f"J^d witness ({tr.family})")
    if all(math.isfinite(x) for x in tr.window_s):
        ax.axvspan(tr.window_s[0], tr.window_s[1], color="tab:green", alpha=0.12,
                   label="detection window")
        inwin = (tr.t >= tr.window_s[0] - 1e-9) & (tr.t <= tr.window_s[1] + 1e-9)
        if inwin.any():
            i = int(np.flatnonzero(inwin)[np.nanargmin(th[inwin])])
            ax.plot(tr.t[i], th[i], "^", color="tab:green", ms=4)


def plot_witness_theta(ts: ThresholdSet, traces: list[WitnessTrace], path) -> Path:
    """Write :func:`witness_theta_figure` as PNG (100 dpi).

    Parameters
    ----------
    ts : ThresholdSet
        The thresholds J_th and bounds drawn.
    traces : list of WitnessTrace
        The replayed witnesses (:func:`witness_traces`).
    path : str or path-like
        Where to write the PNG.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    from wcopt.files.export import save_figure
    return save_figure(witness_theta_figure(ts, traces), path)


#: Subproblems drawn per residual and bound in the convergence panels: the one that defines it, then the next.
_PANEL_SUBPROBLEMS = 3


def _defining(subproblems: list, residual: str, side: Side) -> list:
    """The subproblems of one residual and bound, the one that defines it first (largest J^f, smallest J^d)."""
    subs = [s for s in entries_of(subproblems) if s.residual == residual and s.side == side
            and s.value is not None and math.isfinite(abs(float(s.value)))]
    subs.sort(key=lambda s: (-float(s.value) if side == Side.FALSE else float(s.value), s.id))
    return subs[:_PANEL_SUBPROBLEMS]


def _restarts(s: SubproblemEntry) -> list:
    """(label, history) of each restart of a subproblem entry (older files: the best restart only)."""
    return [(f"{r.method} #{r.seed}", list(r.history)) for r in s.restarts()]


def convergence_figure(subproblems: list, residuals):
    """One panel per residual: the subproblems that define its bounds, and their restarts.

    In each panel, |best value| against evaluations for every restart of
    the (up to 3) subproblems with the largest J^f values (solid) and the
    smallest J^d values (dashed); one colour per subproblem, the first
    being the one that defines the bound. Built with
    :class:`matplotlib.figure.Figure` alone (no pyplot, the backend is left
    as it is).

    Parameters
    ----------
    subproblems : list of dict
        Entries of ``subproblems.json`` (``id``, ``residual``, ``side``,
        ``value``, ``runs`` with their ``history`` of ``[evaluations, best
        value]`` pairs).
    residuals : sequence of str
        Residual names in bank order: one panel each.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib
    residuals = list(residuals)
    ncols = max(1, min(4, len(residuals)))
    nrows = max(1, math.ceil(len(residuals) / ncols))
    fig = _figure((3.2 * ncols, 2.7 * nrows))
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    cmap = matplotlib.colormaps["tab10"]
    for ax, name in zip(axes, residuals):
        drawn = 0
        for side, style in ((Side.FALSE, "-"), (Side.DETECT, "--")):
            for k, s in enumerate(_defining(subproblems, name, side)):
                runs = _restarts(s)
                for i, (_, hist) in enumerate(runs):
                    h = np.array(hist, dtype=float).reshape(-1, 2)
                    y = np.abs(h[:, 1])
                    ok = np.isfinite(y) & (y > 0)
                    if ok.any():     # one colour per subproblem, one legend entry for all its restarts
                        label = f"{side.symbol} {k + 1} ({len(runs)} runs)" if i == 0 else None
                        ax.plot(h[ok, 0], y[ok], style, lw=0.9, color=cmap(k + 3 * side.entry), label=label)
                        drawn += 1
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("evaluations", fontsize=8)
        if drawn:
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.legend(fontsize=6, ncol=2, loc="best")
        else:
            ax.text(0.5, 0.5, "no subproblem", ha="center", va="center", transform=ax.transAxes)
    for ax in axes[len(residuals):]:
        ax.set_visible(False)
    fig.tight_layout()
    return fig


def plot_convergence(subproblems: list, residuals, path) -> Path:
    """Write :func:`convergence_figure` as PNG (100 dpi).

    Parameters
    ----------
    subproblems : list of dict
        Entries of ``subproblems.json``.
    residuals : sequence of str
        Residual names in bank order.
    path : str or path-like
        Where to write the PNG.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    from wcopt.files.export import save_figure
    return save_figure(convergence_figure(subproblems, residuals), path)
