"""What ``wcopt tune`` shows: the front figure, each residual's front, and ``report.html`` of the tuning folder.

``tuning.png``
    Smallest normalized margin against worst-case time of every verified
    point (the front joined, the baseline and the chosen point marked), and
    the screening's estimate of each point next to it.
``tuning_residuals.png``
    Per residual, its normalized margin against its own worst-case
    detection time at every verified point, its own front joined.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from wcopt.files.export import save_figure
from wcopt.report.html import _document, _e, _g, _img, _table
from wcopt.tuning.front import VARIABLES, TuningResult

__all__ = ["front_figure", "residual_fronts_figure", "write_tuning_report"]


def _figure(figsize):
    from matplotlib.figure import Figure
    return Figure(figsize=figsize)


def _finite(v: float, late: float) -> float:
    return v if math.isfinite(v) else late


def front_figure(result: TuningResult):
    """The front: smallest normalized margin [-] against worst-case time [s], verified and estimated."""
    fig = _figure((7.5, 4.8))
    ax = fig.add_subplot(1, 1, 1)
    pts = result.points
    late = 1.1 * max([p.worst_time_s for p in pts if math.isfinite(p.worst_time_s)] or [1.0])
    t = np.array([_finite(p.worst_time_s, late) for p in pts])
    m = np.array([p.smallest_margin for p in pts])
    est = [(p.estimated_time_s, p.estimated_margin) for p in pts if math.isfinite(p.estimated_margin)]
    if est:
        ax.scatter([_finite(a, late) for a, _ in est], [b for _, b in est], marker="x", color="0.6",
                   label="screening estimate")
    ax.scatter(t, m, color="tab:blue", label="verified (a worst-case campaign each)")
    front = result.front
    ax.plot([_finite(p.worst_time_s, late) for p in front], [p.smallest_margin for p in front], "-o",
            color="tab:red", label="front (verified)")
    ax.scatter([t[0]], [m[0]], marker="*", s=220, color="k", zorder=5, label="baseline (the campaign's own)")
    if result.chosen is not None:
        c = result.points[result.chosen]
        ax.scatter([_finite(c.worst_time_s, late)], [c.smallest_margin], marker="o", s=160, facecolors="none",
                   edgecolors="tab:green", linewidths=2, zorder=6, label=f"chosen p{c.index:02d}")
    ax.axhline(0.0, color="0.3", lw=0.8)
    ax.set_xlabel(f"worst-case {result.time_objective.replace('_', ' ')} [s]")
    ax.set_ylabel("smallest normalized margin (J^d - J^f)/J^d [-]")
    ax.set_title(f"{result.campaign}: margin against {result.time_objective.replace('_', ' ')}")
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    return fig


def residual_fronts_figure(result: TuningResult):
    """Per residual: its normalized margin [-] against its worst-case detection time [s], its own front joined."""
    nr = len(result.residuals)
    cols = min(4, nr)
    rows = math.ceil(nr / cols)
    fig = _figure((3.2 * cols, 2.7 * rows))
    for j, name in enumerate(result.residuals):
        ax = fig.add_subplot(rows, cols, j + 1)
        t = np.array([p.times_s[j] for p in result.points])
        m = np.array([p.margins[j] for p in result.points])
        ax.scatter(t, m, s=12, color="tab:blue")
        on = [i for i in result.residual_front(j)]
        order = sorted(on, key=lambda i: (t[i], -m[i]))
        ax.plot(t[order], m[order], "-", color="tab:red")
        ax.scatter([t[0]], [m[0]], marker="*", s=120, color="k", zorder=5)
        ax.set_title(name, fontsize=9)
        ax.tick_params(labelsize=7)
        if j % cols == 0:
            ax.set_ylabel("normalized margin [-]", fontsize=8)
        if j >= nr - cols:
            ax.set_xlabel("worst detection time [s]", fontsize=8)
    fig.tight_layout()
    return fig


def _side_by_side(result: TuningResult) -> str:
    """The baseline and the chosen point, both objectives and every residual, side by side."""
    b = result.baseline
    c = result.points[result.chosen] if result.chosen is not None else None
    head = ["", "baseline p00"] + ([f"chosen p{c.index:02d}"] if c else [])
    rows = [[_e(n + (f" [{u}]" if u != "-" else "")), _g(b.settings[n])] + ([_g(c.settings[n])] if c else [])
            for n, u in VARIABLES]
    rows.append(["smallest normalized margin", _g(b.smallest_margin)] + ([_g(c.smallest_margin)] if c else []))
    rows.append([f"worst-case {result.time_objective.replace('_', ' ')} [s]", _g(b.worst_time_s)]
                + ([_g(c.worst_time_s)] if c else []))
    for j, r in enumerate(result.residuals):
        rows.append([f"{_e(r)}: normalized margin, worst detection time [s]",
                     f"{_g(b.margins[j])}, {_g(b.times_s[j])}"]
                    + ([f"{_g(c.margins[j])}, {_g(c.times_s[j])}"] if c else []))
    return _table(head, rows)


def _points_table(result: TuningResult) -> str:
    header = ["point"] + [n for n, _ in VARIABLES] + ["margin (estimate)", "margin", "time (estimate) [s]",
                                                       "time [s]", "front", "simulations", "wall [s]"]
    rows = [[f"p{p.index:02d}"] + [_g(v) for v in p.values]
            + [_g(p.estimated_margin), _g(p.smallest_margin), _g(p.estimated_time_s), _g(p.worst_time_s),
               "yes" if p.front else "", str(p.simulations), f"{p.wall_s:.1f}"] for p in result.points]
    return _table(header, rows)


def write_tuning_report(result: TuningResult, out) -> list[Path]:
    """``tuning.png``, ``tuning_residuals.png`` and ``report.html`` in the tuning folder ``out``."""
    out = Path(out)
    front = save_figure(front_figure(result), out / "tuning.png")
    per_res = save_figure(residual_fronts_figure(result), out / "tuning_residuals.png")
    s = result.screening
    parts = [f"<h1>wcopt tune: {_e(result.campaign)}</h1>",
             "<p>" + "<br>".join(_e(line) for line in result.words().splitlines()) + "</p>",
             "<h2>Front</h2>", _img(front, "front"),
             "<p class=\"note\">Every verified point is a worst-case campaign of its own (search, confirmation "
             "with fresh noise, detection times), in <code>points/pNN</code>; its figures are bounds with their "
             "evidence in its <code>thresholds.yaml</code>. The crosses are the screening's estimates "
             f"(NSGA-II, {s.get('estimates')} estimates on {s.get('pool_scenarios')} replayed scenarios), "
             "which only chose the points.</p>",
             "<h2>Baseline and chosen point</h2>", _side_by_side(result),
             "<h2>Each residual's front</h2>", _img(per_res, "per-residual fronts"),
             "<h2>Points</h2>", _points_table(result),
             f"<p>{result.simulations} simulations in {result.wall_s:.0f} s.</p>"]
    html_path = out / "report.html"
    from wcopt.files.export import write_text_atomic
    write_text_atomic(html_path, _document(f"wcopt tune {result.campaign}", parts))
    return [front, per_res, html_path]
