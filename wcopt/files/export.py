"""ThresholdSet <-> ``thresholds.yaml`` (versioned schema), report and plots.

``thresholds.yaml`` schema, version 1::

    schema_version: 1
    kind: wcopt-thresholds
    wcopt_version: "0.1.0"
    provenance: {campaign: {name, file, sha256}, model: {file, function, sha256,
                 parameters}, evaluation: {alpha, beta, gamma}, horizon: {...},
                 detection_window: {...}, search: {...}, wall_time_s}
    faults: [fs1, fs2, fs3, fa]
    designed_matrix: [[1, 1, 0, 1], ...]
    residuals:
      r1: {unit, j_false, j_detect, threshold, margin, feasible, note,
           witness_false: {family, value, time_s, scenario: {...}},
           witness_detect: {...} or null}

A witness ``scenario`` is a :class:`~wcopt.contract.Scenario`: every
kernel parameter of the model, the seed, the horizon and the detection
window. The ``time_s`` of a witness is when
theta attains the bound: the sup for J^f, the window minimum for J^d
(``.nan`` only in files written before wcopt recorded it).

Infinite values are written as ``.inf``; a missing threshold as ``null``.
Floats are written with ``repr`` precision, so witnesses replay exactly.
"""

from __future__ import annotations

import warnings

import math
from pathlib import Path

import yaml

from wcopt._package import __version__
from wcopt.errors import SpecError
from wcopt.files.outdir import write_bytes_atomic, write_text_atomic
from wcopt.thresholds import SCHEMA_VERSION, ThresholdSet

# a glyph the font lacks (a name from a file) is drawn as a box, not warned about on stderr
warnings.filterwarnings("ignore", message="Glyph .* missing from font")

__all__ = ["detection_lines", "write_text_atomic", "write_bytes_atomic", "save_figure", "SCHEMA_VERSION", "json_number", "strict_json",
           "write_thresholds", "read_thresholds", "format_report", "divergence_lines", "margins_figure", "plot_margins"]


def json_number(x):
    """Strict-JSON form of a float: finite as is, +-inf as ``"inf"``/``"-inf"``, nan/None as None."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return None
    if isinstance(x, float) and math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return float(x)


def strict_json(tree):
    """A copy of a JSON-like tree with every float through :func:`json_number` (for ``allow_nan=False``)."""
    if isinstance(tree, dict):
        return {k: strict_json(v) for k, v in tree.items()}
    if isinstance(tree, (list, tuple)):
        return [strict_json(v) for v in tree]
    if isinstance(tree, float):
        return json_number(tree)
    return tree


def save_figure(fig, path, dpi: int = 100) -> Path:
    """Save a matplotlib figure as PNG, whole or not at all (:func:`write_bytes_atomic`), and close it."""
    import io
    import matplotlib.pyplot as plt
    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", dpi=dpi)
    finally:
        plt.close(fig)
    return write_bytes_atomic(path, buf.getvalue())


def write_thresholds(ts: ThresholdSet, path) -> Path:
    """Write ``thresholds.yaml`` (atomically: :func:`write_text_atomic`); returns its path."""
    return write_text_atomic(path, yaml.safe_dump(ts.to_dict(), sort_keys=False, default_flow_style=None, width=100))


def read_thresholds(path) -> ThresholdSet:
    """Read a ``thresholds.yaml`` written by :func:`write_thresholds`.

    Parameters
    ----------
    path : path
        The thresholds file (untrusted: read within size and depth limits).

    Returns
    -------
    ThresholdSet
        The thresholds, margins, witnesses and provenance it records.

    Raises
    ------
    SpecError
        Any bad input (unreadable, not UTF-8, invalid YAML, not a
        thresholds file, wrong schema, wrong structure), in one line
        naming the file.
    """
    from wcopt.files.untrusted import load_yaml
    path = Path(path)
    data, _ = load_yaml(path, "wcopt thresholds file")
    if isinstance(data, dict) and data.get("kind") == "wcopt-thresholds" and data.get("schema_version") in (1, 2, 3):
        from wcopt.files.schemas import check_thresholds_doc
        check_thresholds_doc(data, str(path))     # types, strict booleans, sizes, no unknown key
    try:
        return ThresholdSet.from_dict(data, str(path))
    except SpecError as exc:
        raise SpecError(" ".join(str(exc).split())) from None
    except (AttributeError, IndexError, OverflowError) as exc:
        raise SpecError(f"{path}: malformed thresholds file: {type(exc).__name__}: {exc}") from None


def _g(x: float) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.4g}"


def _scheduled_lines(ts: ThresholdSet) -> list[str]:
    """The report's section on scheduled thresholds (none: no lines)."""
    if not ts.scheduled:
        return []
    over = ", ".join(ts.scheduled[0].over)
    lines = ["", f"## Scheduled thresholds (over {over})", "",
             "One constant threshold per value of the schedule's fields: the bounds over the families of the cells "
             "with that value, from the same search (no more simulation; the confirmation with fresh noise covers "
             "the points that define the campaign-wide bounds).", "",
             "| residual | entry | cells | J^f | J^d | J_th | margin | feasible |", "|---|---|---|---|---|---|---|---|"]
    for t in ts.scheduled:
        for en in t.entries:
            b = en.bounds
            lines.append(f"| {t.residual} | {', '.join(f'{k} {v}' for k, v in en.key)} | {', '.join(en.cells)} | "
                         f"{_g(b.j_false)} | {_g(b.j_detect)} | {_g(b.threshold)} | {_g(b.margin)} {b.unit} | "
                         f"{'yes' if b.feasible else 'no'} |")
    return lines


def _adaptive_lines(ts: ThresholdSet) -> list[str]:
    """The report's section on adaptive thresholds (none: no lines)."""
    if not ts.adaptive:
        return []
    lines = ["", "## Adaptive thresholds", "",
             "J_th,j(t) = J_0 + c theta_rho(t): theta_rho is the signal's evaluation (eq. 16, the same alpha, beta, "
             "gamma); J^f(c) and J^d(c) are the worst cases of theta_j - c theta_rho, searched and confirmed as the "
             "constant bounds; c was chosen on the constant search's points (largest estimated margin).", "",
             "| residual | signal | c | J_0 | J^f(c) | J^d(c) | margin | feasible |", "|---|---|---|---|---|---|---|---|"]
    for a in ts.adaptive:
        b = a.bounds
        lines.append(f"| {a.residual} | {a.signal} | {a.c:.4g} {a.c_unit} | {_g(b.threshold)} | {_g(b.j_false)} | "
                     f"{_g(b.j_detect)} | {_g(b.margin)} {b.unit} | {'yes' if a.feasible else 'no'} |")
    return lines


def _verdict_lines(ts: ThresholdSet) -> list[str]:
    """One line per residual with a scheduled or adaptive threshold: what restores it (none: no lines)."""
    return [""] + [f"- {ts.verdict(name)}" for name in ts.treated] if ts.treated else []


def format_report(ts: ThresholdSet) -> str:
    """Short human-readable report (Markdown) of a threshold set."""
    p = ts.provenance
    lines = [f"# wcopt thresholds: {p.get('campaign', {}).get('name', '?')}", ""]
    lines += [f"- campaign: `{p.get('campaign', {}).get('file', '?')}` (sha256 {p.get('campaign', {}).get('sha256', '?')[:12]})",
              f"- model: `{p.get('model', {}).get('file', '?')}:{p.get('model', {}).get('function', '?')}`",
              f"- wcopt {p.get('wcopt_version', __version__)}, {p.get('search', {}).get('simulations', '?')} simulations, "
              f"{p.get('wall_time_s', '?')} s", ""]
    lines += ["| residual | unit | J^f | J^d | J_th | margin | feasible |", "|---|---|---|---|---|---|---|"]
    for r in ts.residuals:
        lines.append(f"| {r.residual} | {r.unit} | {_g(r.j_false)} | {_g(r.j_detect)} | {_g(r.threshold)} | "
                     f"{_g(r.margin)} | {'yes' if r.feasible else '**NO**'} |")
    lines += _evidence_lines(ts)
    lines += divergence_lines(ts)
    lines += _scheduled_lines(ts) + _adaptive_lines(ts) + _verdict_lines(ts) + detection_lines(ts)
    lines += ["", "## Witnesses", ""]
    for r in ts.residuals:
        lines.append(f"- **{r.residual}** J^f = {_g(r.j_false)} at t = {r.witness_false.time_s:.2f} s: "
                     f"{r.witness_false.words()}")
        if r.witness_detect is not None:
            when = (f"at t = {r.witness_detect.time_s:.2f} s" if math.isfinite(r.witness_detect.time_s)
                    else "in the detection window")
            lines.append(f"  J^d = {_g(r.j_detect)} {when}: {r.witness_detect.words()}")
        lines.append(f"  {r.note}")
    ref = p.get("model", {}).get("reference_thresholds")
    if ref and len(ref) == len(ts.residuals):
        lines += ["", "## The model's reference thresholds", ""]
        for r, x in zip(ts.residuals, ref):
            ok = r.j_false < x <= r.j_detect
            lines.append(f"- {r.residual}: J_th = {x:g} is {'inside' if ok else '**outside**'} "
                         f"(J^f, J^d] = ({_g(r.j_false)}, {_g(r.j_detect)}]")
    bad = [r for r in ts.residuals if not r.feasible]
    lines += ["", "## Verdict", ""]
    lines.append("Every residual has a threshold J^f < J_th <= J^d." if not bad else
                 f"No threshold exists for {', '.join(r.residual for r in bad)}: "
                 "a scenario that must not fire it reaches a higher theta than a fault it must detect "
                 "(see the witnesses above).")
    return "\n".join(lines) + "\n"


def detection_lines(ts: ThresholdSet) -> list[str]:
    """The "Worst-case detection times" section: one line per fault and residual, and per fault isolated (none: no lines)."""
    if not ts.detection:
        return []
    delay = (ts.provenance.get("detection_window") or {}).get("delay_s")
    head = ["", "## Worst-case detection times", "",
            "Sup over each fault's searched scenarios of the time from the onset to the first theta_j >= J_th,j "
            "(and until eq. 19 names the fault), under the search's noise realizations"
            + (f"; the detection delay is {delay:g} s" if delay is not None else "") + ".", ""]
    return head + [f"- {t.words()}" for t in ts.detection]


def _evidence_lines(ts: ThresholdSet) -> list[str]:
    """The "What the bounds rest on" section: search only, proven bracket, convergence, per bound."""
    rows = [(r, side, value, ev) for r in ts.residuals
            for side, value, ev in (("J^f", r.j_false, r.evidence_false), ("J^d", r.j_detect, r.evidence_detect))
            if ev is not None]
    if not rows:
        return []
    out = ["", "## What the bounds rest on", "",
           "| residual | bound | value | search only | proven | width | converged |", "|---|---|---|---|---|---|---|"]
    for r, side, value, ev in rows:
        br = ev.bracket(value)
        conv = "yes" if ev.convergence.converged else f"**no**: {ev.convergence.reason}"
        out.append(f"| {r.residual} | {side} | {_g(value)} | {_g(ev.noise.search_value)} | "
                   f"{_g(ev.proven) if br else 'not proven'} | {f'{100 * br[2]:.3g} %' if br else '-'} | {conv} |")
    out += ["", f"Random inputs: {rows[0][3].noise.statement}."]
    return out


def divergence_lines(ts: ThresholdSet) -> list[str]:
    """The "Where the envelope diverged" section (Markdown): the policy, and per family count, region, witnesses.

    Empty for a file written before wcopt recorded divergences.
    """
    div = ts.divergence
    if div is None:
        return []
    out = ["", "## Where the envelope diverged", "", f"on_divergence: **{div.policy}**: {div.meaning}.", ""]
    if not div.scenarios:
        return out + ["No scenario diverged."]
    out.append(f"{div.scenarios} diverged scenario(s); the region is the box of the diverged points "
               "(min .. max per variable); each witness replays to a divergence "
               "(`provenance.divergence` in thresholds.yaml holds their scenarios).")
    out.append("")
    for fam in div.families:
        out.append(f"- {fam.words()}")
        out += [f"  - witness: {w.get('description', '')}" for w in fam.witnesses]
    return out


def margins_figure(ts: ThresholdSet):
    """Bar chart of J^f, J^d and J_th per residual (log scale).

    Built with :class:`matplotlib.figure.Figure` alone: no pyplot, and the
    process-wide backend (e.g. a Jupyter session's) is left as it is. In
    Jupyter the returned figure shows inline; ``fig.savefig(path)`` writes
    it (:func:`plot_margins` does so as PNG).

    Parameters
    ----------
    ts : ThresholdSet
        The set to draw.

    Returns
    -------
    matplotlib.figure.Figure
        One axes: bars of J^f and J^d, a red line at J_th per residual.
    """
    import numpy as np
    from matplotlib.figure import Figure

    names = [r.residual for r in ts.residuals]
    x = np.arange(len(names))
    fig = Figure(figsize=(7, 3.5))
    ax = fig.subplots()
    jf = [r.j_false if math.isfinite(r.j_false) else np.nan for r in ts.residuals]    # inf: a divergence (worst)
    jd = [r.j_detect if math.isfinite(r.j_detect) else np.nan for r in ts.residuals]
    ax.bar(x - 0.2, jf, 0.4, label="J^f (sup, must not fire)", color="tab:blue")
    ax.bar(x + 0.2, jd, 0.4, label="J^d (inf, must detect)", color="tab:green")
    for i, r in enumerate(ts.residuals):
        if math.isfinite(r.threshold):
            ax.hlines(r.threshold, i - 0.45, i + 0.45, colors="tab:red", lw=2, label="J_th" if i == 0 else "")
        if not r.feasible:
            ax.annotate("infeasible", (i, max(jf[i], 1e-6) if math.isfinite(jf[i]) else 1e-6), ha="center",
                        va="bottom", color="red")
    ax.set_xticks(x, [f"{n}\n[{r.unit}]" for n, r in zip(names, ts.residuals)])
    drawn = [v for v in jf + jd + [r.threshold for r in ts.residuals] if math.isfinite(v) and v > 0]
    if drawn:                        # nothing positive and finite (every bound inf or 0): a log axis has no scale
        ax.set_yscale("log")
    ax.set_ylabel("theta")
    ax.legend(fontsize=8)
    ax.set_title("Bounds and thresholds per residual")
    fig.tight_layout()
    return fig


def plot_margins(ts: ThresholdSet, path) -> Path:
    """Write :func:`margins_figure` of a set as PNG.

    Parameters
    ----------
    ts : ThresholdSet
        The set to draw.
    path : str or path-like
        Where to write the PNG (110 dpi).

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    return save_figure(margins_figure(ts), path, dpi=110)
