"""Self-contained HTML report of a ``wcopt run`` output folder.

:func:`write_report_html` reads what a run left in its folder
(``thresholds.yaml``; for nonlinear campaigns also ``subproblems.json`` and
``store.sqlite``) and writes ``report.html`` next to three PNGs:

``margins.png``
    J^f, J^d and J_th per residual (:func:`wcopt.export.plot_margins`).
``witness_theta.png``
    theta_j(t) of the J^f and the J^d witness of every residual against
    J_th, replayed from the witness scenarios (:func:`witness_traces`).
``convergence.png``
    |best value| against evaluations of every subproblem (from
    ``subproblems.json``; absent for linear campaigns).

The HTML embeds the PNGs as base64 data URIs and its CSS inline, so it opens
without network and stays readable when copied alone. Whatever the folder
lacks (no ``subproblems.json``, no store) is skipped and the report says so.
"""

from __future__ import annotations

import base64
import datetime
import hashlib
import html
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import SpecError
from .thresholds import ThresholdSet

__all__ = ["WitnessTrace", "witness_traces", "plot_witness_theta", "plot_convergence", "write_report_html"]


@dataclass
class WitnessTrace:
    """theta_j(t) of one witness, replayed.

    Attributes
    ----------
    residual : str
        The residual whose bound the witness attains.
    side : str
        ``"false"`` (J^f: sup of theta_j) or ``"detect"`` (J^d: minimum of
        theta_j in the detection window).
    family : str
        The witness's family.
    value : float
        The stored bound.
    replayed : float
        The same quantity computed from the replay.
    t, theta : ndarray
        Time [s] and theta_j(t) of the replay.
    window_s : tuple of float
        Detection window (nan, nan when none).
    fired : list of str
        Residuals that reached J_th in the replay (empty if thresholds are
        not all finite).
    isolated : str
        The isolated fault of eq. (19) for that firing pattern.
    """

    residual: str
    side: str
    family: str
    value: float
    replayed: float
    t: np.ndarray
    theta: np.ndarray
    window_s: tuple
    fired: list = field(default_factory=list)
    isolated: str = ""

    @property
    def identical(self) -> bool:
        """Whether the replay reproduces the stored value bit for bit."""
        return self.replayed == self.value or (math.isinf(self.value) and self.replayed == self.value)


def _witnesses(ts: ThresholdSet):
    for r in ts.residuals:
        for side, w in (("false", r.witness_false), ("detect", r.witness_detect)):
            if w is not None:
                yield r.residual, side, w


def _finite_thresholds(ts: ThresholdSet):
    th = ts.thresholds
    return th if all(math.isfinite(x) for x in th) else None


_SIMULATORS: dict = {}


def _nonlinear_simulator(path: Path):
    """(model, BatchSimulator) of a nonlinear model file, built once per process.

    Building the numba kernel costs seconds; ``wcopt report`` and the tests
    replay several folders of the same model in one process.
    """
    from .nonlinear import BatchSimulator
    from .worstcase import load_nonlinear_model

    path = Path(path).resolve()
    if not path.is_file():
        raise SpecError(f"{path}: model file not found")
    key = (str(path), hashlib.sha256(path.read_bytes()).hexdigest())
    if key not in _SIMULATORS:
        model, _ = load_nonlinear_model(path)
        _SIMULATORS[key] = (model, BatchSimulator(model))
    return _SIMULATORS[key]


def witness_traces(ts: ThresholdSet) -> list[WitnessTrace]:
    """Replay every witness of ``ts`` and return its theta_j(t).

    Nonlinear witnesses (:class:`~wcopt.nonlinear.NonlinearScenario`) are
    replayed in one batch of :class:`~wcopt.nonlinear.BatchSimulator` per
    horizon; linear ones with :func:`wcopt.simulate.simulate` and
    :func:`wcopt.evaluate.narendra` at the provenance's evaluation and
    horizon. ``replayed`` is the sup of theta_j (J^f) or its minimum in the
    detection window (J^d), to compare with the stored ``value``.
    """
    from .evaluate import isolate
    from .nonlinear import NonlinearScenario

    items = list(_witnesses(ts))
    if not items:
        return []
    names = [r.residual for r in ts.residuals]
    S = np.array(ts.designed)
    th = _finite_thresholds(ts)
    model_file = ts.provenance.get("model", {}).get("file")
    if not model_file:
        raise SpecError("thresholds.yaml: provenance.model.file is missing; cannot replay the witnesses")
    out: list[WitnessTrace | None] = [None] * len(items)

    nl = [i for i, (_, _, w) in enumerate(items) if isinstance(w.scenario, NonlinearScenario)]
    if nl:
        model, sim = _nonlinear_simulator(Path(model_file))
        by_duration: dict[float, list[int]] = {}
        for i in nl:
            by_duration.setdefault(float(items[i][2].scenario.duration_s), []).append(i)
        for duration, idx in by_duration.items():
            scs = [items[i][2].scenario for i in idx]
            P = np.vstack([model.parameters([dict(sc.parameters)]) for sc in scs])
            res = sim.run(P, [sc.seed for sc in scs], duration, window_s=[list(sc.window_s) for sc in scs],
                          thresholds=th, traces=True)
            for k, i in enumerate(idx):
                name, side, w = items[i]
                j = model.residuals.index(name)
                got = float(res.sup[k, j] if side == "false" else res.window_min[k, j])
                fired = [n for n, f in zip(model.residuals, np.isfinite(res.first_fire_s[k])) if f] if th else []
                iso = isolate([n in fired for n in model.residuals], S, ts.faults) if th else ""
                out[i] = WitnessTrace(name, side, w.family, float(w.value), got, np.asarray(res.t),
                                      np.asarray(res.theta[k, j]), tuple(scs[k].window_s), fired, iso)

    lin = [i for i in range(len(items)) if out[i] is None]
    if lin:
        from .evaluate import narendra
        from .model import load_model
        from .simulate import simulate
        fn = ts.provenance.get("model", {}).get("function", "build")
        model = load_model(f"{model_file}:{fn}")
        ev = ts.provenance.get("evaluation", {})
        alpha, beta, gamma = (ev.get(k, getattr(model, k)) for k in ("alpha", "beta", "gamma"))
        hz = ts.provenance.get("horizon", {})
        duration, dt = hz.get("duration_s", 20.0), hz.get("sample_time_s", 0.01)
        win = ts.provenance.get("detection_window", {})
        delay, length = win.get("delay_s", 0.0), win.get("length_s", math.inf)
        for i in lin:
            name, side, w = items[i]
            sc = w.scenario
            traj = simulate(model, sc, duration, dt)
            theta = narendra(traj.r, alpha, beta, gamma, dt)
            j = names.index(name)
            t = np.asarray(traj.t)
            if sc.faults:
                start = sc.faults[0].onset_s + delay
                window = (start, min(start + length, float(t[-1])))
            else:
                window = (math.nan, math.nan)
            if side == "false":
                got = float(theta[j].max())
            else:
                inwin = (t >= window[0] - 1e-9) & (t <= window[0] + length + 1e-9)
                got = float(theta[j][inwin].min()) if inwin.any() else math.nan
            fired, iso = [], ""
            if th:
                mask = [bool(np.any(theta[k] >= th[k])) for k in range(len(names))]
                fired = [n for n, f in zip(names, mask) if f]
                iso = isolate(mask, S, ts.faults)
            out[i] = WitnessTrace(name, side, w.family, float(w.value), got, t, np.asarray(theta[j]),
                                  window, fired, iso)
    return out  # type: ignore[return-value]


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_witness_theta(ts: ThresholdSet, traces: list[WitnessTrace], path) -> Path:
    """One subplot per residual: theta_j(t) of its J^f and J^d witnesses against J_th.

    The y axis is logarithmic, so a fault-free witness orders of magnitude
    below the faulty one still shows how close it comes to J_th; a marker
    sits where each witness attains its bound (the sup, or the window
    minimum).
    """
    plt = _plt()
    names = [r.residual for r in ts.residuals]
    n = len(names)
    ncol = 2 if n > 3 else 1
    nrow = -(-n // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(5.2 * ncol, 2.1 * nrow + 0.6), squeeze=False)
    for k, r in enumerate(ts.residuals):
        ax = axes[k // ncol, k % ncol]
        levels = [v for v in (r.j_false, r.threshold, r.j_detect) if math.isfinite(v) and v > 0]
        top = max(levels, default=1.0)
        for tr in traces:
            if tr.residual != r.residual:
                continue
            th = np.asarray(tr.theta, dtype=float)
            if th.size and np.isfinite(th).any():
                top = max(top, float(np.nanmax(th)))
            if tr.side == "false":
                ax.plot(tr.t, th, lw=1, color="tab:blue", label=f"J^f witness ({tr.family})")
                if th.size:
                    i = int(np.nanargmax(th))
                    ax.plot(tr.t[i], th[i], "v", color="tab:blue", ms=4)
            else:
                ax.plot(tr.t, th, lw=1, color="tab:green", label=f"J^d witness ({tr.family})")
                if all(math.isfinite(x) for x in tr.window_s):
                    ax.axvspan(tr.window_s[0], tr.window_s[1], color="tab:green", alpha=0.12,
                               label="detection window")
                    inwin = (tr.t >= tr.window_s[0] - 1e-9) & (tr.t <= tr.window_s[1] + 1e-9)
                    if inwin.any():
                        i = int(np.flatnonzero(inwin)[np.nanargmin(th[inwin])])
                        ax.plot(tr.t[i], th[i], "^", color="tab:green", ms=4)
        if math.isfinite(r.threshold):
            ax.axhline(r.threshold, color="tab:red", ls="--", lw=1, label=f"J_th = {r.threshold:.4g}")
        ax.set_yscale("log")
        ax.set_ylim(min(levels, default=top) / 30, top * 2)
        ax.set_title(f"{r.residual} [{r.unit}]" + ("" if r.feasible else "  INFEASIBLE"), fontsize=9,
                     color="black" if r.feasible else "red")
        ax.set_ylabel("theta", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=6, loc="best")
    for k in range(n, nrow * ncol):
        axes[k // ncol, k % ncol].set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]", fontsize=8)
    fig.suptitle("theta_j(t) of the witnesses against J_th (log scale; markers: where each bound is attained)",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)


def plot_convergence(subproblems: list, residuals, path) -> Path:
    """|best value| against evaluations, one thin line per subproblem, coloured by residual."""
    plt = _plt()
    residuals = list(residuals) + sorted({s["residual"] for s in subproblems} - set(residuals))
    cmap = plt.get_cmap("tab10")
    colour = {r: cmap(i % 10) for i, r in enumerate(residuals)}
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), squeeze=False)
    for ax, side, title in zip(axes[0], ("false", "detect"), ("J^f subproblems: sup theta", "J^d subproblems: window min")):
        seen = set()
        for s in subproblems:
            if s.get("side") != side or not s.get("history"):
                continue
            h = np.array(s["history"], dtype=float).reshape(-1, 2)
            y = np.abs(h[:, 1])
            ok = np.isfinite(y) & (y > 0)
            if not ok.any():
                continue
            lab = s["residual"] if s["residual"] not in seen else None
            seen.add(s["residual"])
            ax.plot(h[ok, 0], y[ok], lw=0.7, alpha=0.8, color=colour[s["residual"]], label=lab)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("evaluations")
        ax.set_ylabel("|best value|")
        ax.set_title(title, fontsize=9)
        if seen:
            hs, ls = ax.get_legend_handles_labels()
            order = sorted(range(len(ls)), key=lambda i: residuals.index(ls[i]))
            ax.legend([hs[i] for i in order], [ls[i] for i in order], fontsize=7, ncol=2)
        else:
            ax.text(0.5, 0.5, "no subproblem", ha="center", va="center", transform=ax.transAxes)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)


# ------------------------------------------------------------------ HTML
_CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;margin:2em auto;max-width:1100px;padding:0 1em;color:#222}
h1{font-size:1.5em}h2{font-size:1.2em;border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:1.6em}
table{border-collapse:collapse;margin:.6em 0;font-size:.9em}
th,td{border:1px solid #ccc;padding:.25em .6em;text-align:right}th{background:#f3f3f3}
td.l,th.l{text-align:left}.bad{color:#b00;font-weight:bold}.ok{color:#070}.note{color:#666;font-style:italic}
img{max-width:100%;border:1px solid #ddd}code{background:#f6f6f6;padding:0 .2em}
td.s1{background:#cfe8cf}td.s0{background:#fff}td.sm{background:#eee}
"""


def _e(x) -> str:
    return html.escape(str(x), quote=True)


def _g(x) -> str:
    if x is None:
        return "–"
    if isinstance(x, float):
        if math.isnan(x):
            return "–"
        if math.isinf(x):
            return "∞" if x > 0 else "−∞"
        return f"{x:.6g}"
    return _e(x)


def _img(path: Path, alt: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return (f'<p><img src="data:image/png;base64,{data}" alt="{_e(alt)}"></p>'
            f'<p class="note">Also written as <code>{_e(path.name)}</code> next to this file.</p>')


def _table(header, rows, left=(0,)) -> str:
    h = "".join(f'<th class="l">{_e(c)}</th>' if i in left else f"<th>{_e(c)}</th>" for i, c in enumerate(header))
    body = []
    for row in rows:
        cells = []
        for i, c in enumerate(row):
            cls = ' class="l"' if i in left else ""
            if isinstance(c, tuple):  # (html, css class)
                cells.append(f'<td class="{c[1]}">{c[0]}</td>')
            else:
                cells.append(f"<td{cls}>{c}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><thead><tr>{h}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _flat(d, prefix="") -> list:
    rows = []
    for k, v in (d or {}).items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            rows += _flat(v, key + ".")
        else:
            rows.append((key, v))
    return rows


def write_report_html(out_dir) -> Path:
    """Write ``out_dir/report.html`` and its PNGs from a ``wcopt run`` folder.

    Parameters
    ----------
    out_dir : path
        Folder holding ``thresholds.yaml`` (required), and optionally
        ``subproblems.json`` and ``store.sqlite``.

    Returns
    -------
    Path
        The path of ``report.html``.

    Raises
    ------
    SpecError
        The folder has no ``thresholds.yaml`` (or it is not readable).
    """
    from .export import plot_margins, read_thresholds

    out = Path(out_dir)
    yml = out / "thresholds.yaml"
    if not yml.is_file():
        raise SpecError(f"{out}: no thresholds.yaml (is this a `wcopt run` output folder?)")
    ts = read_thresholds(yml)
    prov = ts.provenance or {}
    names = [r.residual for r in ts.residuals]
    parts: list[str] = []
    notes: list[str] = []

    camp = prov.get("campaign", {})
    title = f"wcopt report: {camp.get('name', out.name)}"
    parts.append(f"<h1>{_e(title)}</h1>")
    parts.append(f'<p class="note">Built {datetime.datetime.now().isoformat(timespec="seconds")} from '
                 f"<code>{_e(out)}</code>. Model kind: {_e(prov.get('model_kind', 'linear'))}.</p>")

    # ---- summary table
    rows = []
    for r in ts.residuals:
        feas = ('<span class="ok">yes</span>' if r.feasible else f'<span class="bad">NO</span>: {_e(r.note)}')
        rows.append([_e(r.residual), _e(r.unit), _g(r.j_false), _g(r.j_detect), _g(r.threshold), _g(r.margin),
                     feas, _e(r.note) if r.feasible else ""])
    parts.append("<h2>Thresholds</h2>")
    parts.append(_table(["residual", "unit", "J^f", "J^d", "J_th", "margin", "feasible", "note"], rows,
                        left=(0, 1, 6, 7)))
    bad = [r.residual for r in ts.residuals if not r.feasible]
    parts.append(f'<p class="bad">Infeasible: {_e(", ".join(bad))}</p>' if bad
                 else '<p class="ok">Every residual has a threshold J^f &lt; J_th ≤ J^d.</p>')

    # ---- margins
    parts.append("<h2>Margins</h2>")
    parts.append(_img(plot_margins(ts, out / "margins.png"), "J^f, J^d and J_th per residual"))

    # ---- witnesses
    parts.append("<h2>Witnesses: theta_j(t) against J_th</h2>")
    try:
        traces = witness_traces(ts)
    except Exception as exc:  # a missing or changed model must not lose the rest of the report
        traces = None
        msg = f"witness replay skipped: {type(exc).__name__}: {exc}"
        notes.append(msg)
        parts.append(f'<p class="bad">{_e(msg)}</p>')
    if traces is not None:
        parts.append(_img(plot_witness_theta(ts, traces, out / "witness_theta.png"),
                          "theta_j(t) of the J^f and J^d witnesses"))
        rows = []
        for tr in traces:
            same = ('<span class="ok">identical</span>' if tr.identical
                    else f'<span class="bad">DIFFERENT ({_g(tr.replayed)})</span>')
            rows.append([_e(tr.residual), "J^f (sup)" if tr.side == "false" else "J^d (window min)",
                         f"<code>{_e(tr.family)}</code>", _g(tr.value), same,
                         _e(", ".join(tr.fired) or "(none)") if tr.isolated else "–", _e(tr.isolated or "–")])
        parts.append(_table(["residual", "bound", "witness family", "value", "replay", "fired at J_th",
                             "isolated"], rows, left=(0, 1, 2, 5, 6)))
        if any(not tr.identical for tr in traces):
            notes.append("some witness replays differ from the stored values")

    # ---- signature matrix
    parts.append("<h2>Designed fault-signature matrix S̄</h2>")
    head = ["residual"] + list(ts.faults)
    rows = []
    for name, row in zip(names, ts.designed):
        cells = [_e(name)]
        for v in row:
            cells.append((_e(v), {1: "s1", 0: "s0"}.get(v, "sm")))
        rows.append(cells)
    parts.append(_table(head, rows))
    parts.append('<p class="note">1: must fire (J^d), 0: must not fire (J^f), −1: don\'t care. '
                 "The witness table above gives, for each witness replayed at the designed thresholds, "
                 "the residuals that fire and the isolated fault (eq. 19).</p>")
    rows = []
    for r in ts.residuals:
        rows.append([_e(r.residual), f"<code>{_e(r.witness_false.family)}</code>" if r.witness_false else "–",
                     f"<code>{_e(r.witness_detect.family)}</code>" if r.witness_detect else "– (no fault to detect)"])
    parts.append(_table(["residual", "J^f witness family", "J^d witness family"], rows, left=(0, 1, 2)))

    # ---- convergence
    parts.append("<h2>Optimizer convergence</h2>")
    sp_path = out / "subproblems.json"
    if sp_path.is_file():
        try:
            subproblems = json.loads(sp_path.read_text())
        except (OSError, ValueError) as exc:
            subproblems = None
            notes.append(f"subproblems.json unreadable: {exc}")
            parts.append(f'<p class="bad">subproblems.json unreadable: {_e(exc)}</p>')
        if subproblems is not None:
            parts.append(_img(plot_convergence(subproblems, names, out / "convergence.png"),
                              "best value against evaluations per subproblem"))
            nfev = sum(int(s.get("nfev", 0)) for s in subproblems)
            methods = sorted({str(s.get("method")) for s in subproblems})
            parts.append(f"<p>{len(subproblems)} subproblems, {nfev} evaluations in total, "
                         f"method(s): {_e(', '.join(methods))}. |best| is plotted: the J^f subproblems "
                         "minimise −sup theta, the J^d ones the window minimum.</p>")
    else:
        parts.append('<p class="note">No <code>subproblems.json</code> in this folder (a linear campaign, '
                     "which samples densely and refines instead of running per-subproblem optimizers): "
                     "no convergence plot.</p>")
        notes.append("no subproblems.json: convergence skipped")

    # ---- store
    parts.append("<h2>Evaluation store</h2>")
    st_path = out / "store.sqlite"
    if st_path.is_file():
        try:
            from .store import EvaluationStore
            with EvaluationStore.open(st_path, None, read_only=True) as st:
                n_rows, n_done = st.count(), len(st.done())
            parts.append(f"<p><code>store.sqlite</code>: {n_rows} evaluations committed, "
                         f"{n_done} subproblems marked done.</p>")
        except Exception as exc:
            notes.append(f"store unreadable: {exc}")
            parts.append(f'<p class="bad">store.sqlite unreadable: {_e(exc)}</p>')
    else:
        parts.append('<p class="note">No <code>store.sqlite</code> in this folder (linear campaigns keep '
                     "no evaluation store).</p>")
        notes.append("no store.sqlite: store summary skipped")

    # ---- provenance
    parts.append("<h2>Provenance</h2>")
    rows = [[f"<code>{_e(k)}</code>", _e(json.dumps(v) if isinstance(v, (list, tuple)) else v)]
            for k, v in _flat(prov)]
    parts.append(_table(["field", "value"], rows, left=(0, 1)))
    if notes:
        parts.append("<h2>Notes</h2><ul>" + "".join(f"<li>{_e(n)}</li>" for n in notes) + "</ul>")

    doc = ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
           f"<title>{_e(title)}</title><style>{_CSS}</style></head><body>\n"
           + "\n".join(parts) + "\n</body></html>\n")
    path = out / "report.html"
    tmp = out / "report.html.tmp"
    tmp.write_text(doc, encoding="utf-8")
    tmp.replace(path)
    return path
