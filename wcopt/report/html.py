"""Self-contained HTML report of a ``wcopt run`` output folder.

:func:`write_report_html` reads what a run left in its folder
(``thresholds.yaml``, ``subproblems.json`` and ``store.sqlite``) and writes ``report.html`` next to three PNGs:

``margins.png``
    J^f, J^d and J_th per residual (:func:`wcopt.files.export.plot_margins`).
``witness_theta.png``
    theta_j(t) of the J^f and the J^d witness of every residual against
    J_th, replayed from the witness scenarios (:func:`~wcopt.report.replay.witness_traces`).
``convergence.png``
    |best value| against evaluations of every subproblem (from
    ``subproblems.json``).

With S-bar it tabulates the isolation result of every family
(:func:`~wcopt.report.replay.family_isolation`: each family's hardest witness point replayed at
J_th).

The HTML embeds the PNGs as base64 data URIs and its CSS inline, so it opens
without network and stays readable when copied alone. Whatever the folder
lacks (no ``subproblems.json``, no store) is skipped and the report says so.
"""

from __future__ import annotations

import base64
import datetime
import html
import json
import math
from collections.abc import Mapping
from pathlib import Path

from wcopt.errors import SpecError
from wcopt.report.figures import plot_convergence, plot_witness_theta
from wcopt.report.replay import family_isolation, run_model, witness_traces
from wcopt.scenarios import Side
from wcopt.thresholds import ThresholdSet

__all__ = ["write_report_html"]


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
    """HTML-escaped text, control characters from files replaced (:func:`wcopt.untrusted.printable`)."""
    from wcopt.files.untrusted import printable
    return html.escape(printable(x), quote=True)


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


def _read_subproblems(path: Path) -> tuple[list | None, str | None]:
    """``subproblems.json`` and why it could not be read.

    Returns
    -------
    subproblems : list of SubproblemEntry or None
        None when the file is missing, unreadable, or an untied list of an
        older wcopt (which cannot be shown to be this run's).
    error : str or None
        Why it is unreadable.
    """
    from wcopt.files.runrecord import read_subproblems
    if not path.is_file():
        return None, None
    try:
        sub = read_subproblems(path)
    except SpecError as exc:
        return None, str(exc)
    if sub.store_hash is None:
        return None, (f"{path}: written by an older wcopt without the run's store hash, so it cannot be shown "
                      "to belong to this run; remove it and `wcopt report --campaign FILE` rebuilds it from the store")
    return sub.entries, None


_ISOLATION_RULE = (
    "One row per family of <code>subproblems.json</code>. Every distinct witness point of the family "
    "(its subproblems' optima and its J^f/J^d bounds in <code>thresholds.yaml</code>) is replayed at "
    "J_th, all in one batch. The row shows the <em>hardest</em> point, the one with the smallest margin "
    "ratio: for a fault family the hardest to detect, min over the residuals that must fire (S̄ = 1) of "
    "wmin_j/J_th,j; for a fault-free family the closest to a false alarm, min over the residuals of "
    "J_th,j/sup_j (below 1: a residual is on the wrong side of its threshold). Fired: the residuals "
    "whose theta_j reached J_th,j, latched (eq. 17), by the end of the detection window, or at any time "
    "of the run for a fault-free family. Isolated: eq. (19) against S̄. Expected: the S̄ column that "
    "the family's J^d/J^f subproblems imply, <code>none</code> for a fault-free family. OK when the "
    "hardest point isolates the expected fault; the last column counts the family's points that do.")


def _family_isolation_html(ts: ThresholdSet, subproblems: list | None, notes: list, model) -> str:
    """The per-family isolation table (:func:`family_isolation`), or why it is absent."""
    head = "<h3>Isolation per fault family</h3>"
    if subproblems is None:
        return head + ('<p class="note">Per-family isolation needs the witness points of every family, which '
                       "a run's <code>subproblems.json</code> records; there is none "
                       "readable here, so only the witnesses above are isolated.</p>")
    try:
        if isinstance(model, Exception):
            raise model
        fams = family_isolation(ts, subproblems, model)
    except Exception as exc:  # a missing or changed model must not lose the rest of the report
        msg = f"family isolation skipped: {type(exc).__name__}: {exc}"
        notes.append(msg)
        return head + f'<p class="bad">{_e(msg)}</p>'
    rows = []
    for f in fams:
        result = '<span class="ok">OK</span>' if f.ok else '<span class="bad">WRONG</span>'
        counted = f"{f.n_correct}/{f.n_points}"
        rows.append([f"<code>{_e(f.family)}</code>", _e(" ".join(f.fired) or "(none)"), _e(f.isolated),
                     _e(f.expected), result, _e(f.point), _g(f.margin),
                     counted if f.n_correct == f.n_points else f'<span class="bad">{counted}</span>'])
    wrong = [f.family for f in fams if not f.ok or f.n_correct < f.n_points]
    if wrong:
        notes.append(f"isolation wrong in {len(wrong)} family(ies): {', '.join(wrong)}")
    if any(not f.replay_identical for f in fams):
        notes.append("some family witness replays differ from their stored values")
    table = _table(["family", "fired", "isolated", "expected", "result", "hardest point",
                    "margin ratio", "points OK"], rows, left=(0, 1, 2, 3, 4, 5))
    return head + f'<div id="family-isolation">{table}</div><p class="note">{_ISOLATION_RULE}</p>'


def _summary_html(ts: ThresholdSet, out: Path) -> list[str]:
    from wcopt.files.export import plot_margins
    rows = []
    for r in ts.residuals:
        feas = ('<span class="ok">yes</span>' if r.feasible else f'<span class="bad">NO</span>: {_e(r.note)}')
        rows.append([_e(r.residual), _e(r.unit), _g(r.j_false), _g(r.j_detect), _g(r.threshold), _g(r.margin),
                     feas, _e(r.note) if r.feasible else ""])
    bad = [r.residual for r in ts.residuals if not r.feasible]
    ref = ts.provenance.get("model", {}).get("reference_thresholds") or []
    verdict = []
    if len(ref) == len(ts.residuals):
        out_of = [f"{r.residual} (J_th = {x:g} not in ({_g(r.j_false)}, {_g(r.j_detect)}])"
                  for r, x in zip(ts.residuals, ref) if not r.j_false < x <= r.j_detect]
        verdict = [f'<p class="bad">The model\'s reference thresholds do not hold for {_e("; ".join(out_of))}: '
                   "a scenario that must not fire reaches them, or a fault that must be detected stays below.</p>"
                   if out_of else '<p class="ok">The model\'s reference thresholds all lie in (J^f, J^d].</p>']
    return ["<h2>Thresholds</h2>",
            _table(["residual", "unit", "J^f", "J^d", "J_th", "margin", "feasible", "note"], rows, left=(0, 1, 6, 7)),
            f'<p class="bad">Infeasible: {_e(", ".join(bad))}</p>' if bad
            else '<p class="ok">Every residual has a threshold J^f &lt; J_th ≤ J^d.</p>', *verdict,
            "<h2>Margins</h2>", _img(plot_margins(ts, out / "margins.png"), "J^f, J^d and J_th per residual")]


def _witness_html(ts: ThresholdSet, out: Path, notes: list, model) -> list[str]:
    parts = ["<h2>Witnesses: theta_j(t) against J_th</h2>"]
    try:
        if isinstance(model, Exception):
            raise model
        traces = witness_traces(ts, model)
    except Exception as exc:  # a missing or changed model must not lose the rest of the report
        msg = f"witness replay skipped: {type(exc).__name__}: {exc}"
        notes.append(msg)
        return parts + [f'<p class="bad">{_e(msg)}</p>']
    parts.append(_img(plot_witness_theta(ts, traces, out / "witness_theta.png"),
                      "theta_j(t) of the J^f and J^d witnesses"))
    words = {(r.residual, side): w.words() for r in ts.residuals
             for side, w in ((Side.FALSE, r.witness_false), (Side.DETECT, r.witness_detect)) if w is not None}
    rows = []
    for tr in traces:
        same = ('<span class="ok">identical</span>' if tr.identical
                else f'<span class="bad">DIFFERENT ({_g(tr.replayed)})</span>')
        rows.append([_e(tr.residual), "J^f (sup)" if tr.side == Side.FALSE else "J^d (window min)",
                     _e(words.get((tr.residual, tr.side), tr.family)), _g(tr.value), same,
                     _e(", ".join(tr.fired) or "(none)") if tr.isolated else "–", _e(tr.isolated or "–")])
    parts.append(_table(["residual", "bound", "witness scenario", "value", "replay", "fired at J_th", "isolated"],
                        rows, left=(0, 1, 2, 5, 6)))
    if any(not tr.identical for tr in traces):
        notes.append("some witness replays differ from the stored values")
    return parts


def _adaptive_html(ts: ThresholdSet, out: Path, notes: list, model) -> list[str]:
    """Scheduled and adaptive thresholds: tables, verdicts, witness plots with J_th(t), isolation with them."""
    if not ts.adaptive and not ts.scheduled:
        return []
    parts = ["<h2>Where no constant threshold exists</h2>", "<ul>" + "".join(
        f"<li>{_e(ts.verdict(n))}</li>" for n in ts.treated) + "</ul>"]
    if ts.scheduled:
        parts.append(f"<h3>Scheduled over {_e(', '.join(ts.scheduled[0].over))}</h3>")
        parts.append(_table(["residual", "entry", "cells", "J^f", "J^d", "J_th", "margin", "feasible"], [
            [_e(t.residual), _e(", ".join(f"{k} {v}" for k, v in e.key)), _e(", ".join(e.cells)),
             _g(e.bounds.j_false), _g(e.bounds.j_detect), _g(e.bounds.threshold), _g(e.bounds.margin),
             "yes" if e.bounds.feasible else '<span class="bad">no</span>'] for t in ts.scheduled for e in t.entries],
            left=(0, 1, 2)))
    if not ts.adaptive:
        return parts
    parts.append("<h3>Adaptive: J_th(t) = J_0 + c theta_rho(t)</h3>")
    parts.append(_table(["residual", "signal", "c", "J_0", "J^f(c)", "J^d(c)", "margin", "feasible"], [
        [_e(a.residual), _e(a.signal), _e(f"{a.c:.4g} {a.c_unit}"), _g(a.bounds.threshold), _g(a.bounds.j_false),
         _g(a.bounds.j_detect), _g(a.bounds.margin), "yes" if a.feasible else '<span class="bad">no</span>']
        for a in ts.adaptive], left=(0, 1, 2)))
    try:
        if isinstance(model, Exception):
            raise model
        from wcopt.model.loader import load_model
        from wcopt.files.export import save_figure
        from wcopt.report.adaptive import adaptive_figure, adaptive_traces, flight_isolation, isolation_figure
        built = load_model(model)
        traces = adaptive_traces(ts, built)
        parts.append(_img(save_figure(adaptive_figure(traces), out / "adaptive_theta.png"),
                          "theta_j(t) against J_th(t) at the adaptive witnesses"))
        bad = [tr for tr in traces if tr.replayed != tr.value]
        if bad:
            notes.append(f"{len(bad)} adaptive witness replays differ from the stored values")
        cases = flight_isolation(ts, built)
        if cases:
            parts.append(_img(save_figure(isolation_figure(ts, cases), out / "adaptive_isolation.png"),
                              "isolation at the flight thresholds"))
    except Exception as exc:  # a missing or changed model must not lose the rest of the report
        msg = f"adaptive witness replay skipped: {type(exc).__name__}: {exc}"
        notes.append(msg)
        parts.append(f'<p class="bad">{_e(msg)}</p>')
    return parts


def _detection_html(ts: ThresholdSet) -> list[str]:
    """Worst-case detection and isolation times per fault, with their evidence and witnesses (none: nothing)."""
    if not ts.detection:
        return []
    delay = (ts.provenance.get("detection_window") or {}).get("delay_s")
    rows = []
    for t in ts.detection:
        time_cell = (_g(t.time_s), "ok") if t.detected else ("not within the horizon", "bad")
        rows.append([_e(t.fault), _e(t.residual), time_cell, _g(t.threshold), str(t.evaluations),
                     "yes" if t.converged else f"no (spread {t.spread:.2g})", str(t.early), _e(t.witness.words())])
    return ["<h2>Worst-case detection times</h2>",
            "<p>Per fault, the sup over its searched scenarios of the time from the onset to the first "
            "theta_j &ge; J_th,j of each residual that must detect it, and until the isolation logic (eq. 19) "
            "names it; searched as the bounds are, under the search's noise realizations"
            + (f". The detection delay is {_g(float(delay))} s: at a threshold at most J^d every detecting "
               "residual has fired by then" if delay is not None else "") + ".</p>",
            _table(["fault", "residual", "time [s]", "J_th", "points", "restarts agree", "fired before onset",
                    "witness"], rows, left=(0, 1, 7))]


def _signature_html(ts: ThresholdSet, subproblems, notes: list, model) -> list[str]:
    rows = [[_e(name)] + [(_e(v), {1: "s1", 0: "s0"}.get(v, "sm")) for v in row]
            for name, row in zip([r.residual for r in ts.residuals], ts.designed)]
    parts = ["<h2>Designed fault-signature matrix S̄</h2>", _table(["residual"] + list(ts.faults), rows),
             '<p class="note">1: must fire (J^d), 0: must not fire (J^f), −1: don\'t care. '
             "The witness table above gives, for each witness replayed at the designed thresholds, "
             "the residuals that fire and the isolated fault (eq. 19); the table below does so for "
             "every fault family.</p>"]
    rows = [[_e(r.residual), f"<code>{_e(r.witness_false.family)}</code>" if r.witness_false else "–",
             f"<code>{_e(r.witness_detect.family)}</code>" if r.witness_detect else "– (no fault to detect)"]
            for r in ts.residuals]
    parts.append(_table(["residual", "J^f witness family", "J^d witness family"], rows, left=(0, 1, 2)))
    parts.append(_family_isolation_html(ts, subproblems, notes, model))
    return parts


def _convergence_html(ts: ThresholdSet, out: Path, subproblems, sp_error, notes: list) -> list[str]:
    parts = ["<h2>Optimizer convergence</h2>"]
    if sp_error is not None:
        notes.append(f"subproblems.json unreadable: {sp_error}")
        return parts + [f'<p class="bad">subproblems.json unreadable: {_e(sp_error)}</p>']
    if subproblems is None:
        notes.append("no subproblems.json: convergence skipped")
        return parts + ['<p class="note">No <code>subproblems.json</code> in this folder: no convergence plot.</p>']
    names = [r.residual for r in ts.residuals]
    nfev = sum(int(r.nfev or 0) for s in subproblems for r in s.restarts())
    methods = sorted({str(r.method) for s in subproblems for r in s.restarts()})
    return parts + [_img(plot_convergence(subproblems, names, out / "convergence.png"),
                         "per residual: the subproblems that define its bounds, and their restarts"),
                    f"<p>{len(subproblems)} subproblems, {nfev} evaluations over all restarts, "
                    f"method(s): {_e(', '.join(methods))}. Each panel shows, for one residual, every restart "
                    "of the three subproblems with the largest J^f (solid) and the smallest J^d (dashed); "
                    "the first of each is the one that defines the bound.</p>"]


def _evidence_rows(ts: ThresholdSet) -> list:
    rows = []
    for r in ts.residuals:
        for label, value, ev in (("J^f", r.j_false, r.evidence_false), ("J^d", r.j_detect, r.evidence_detect)):
            if ev is None:
                continue
            c, n = ev.convergence, ev.noise
            conv = ('<span class="ok">yes</span>' if c.converged else f'<span class="bad">NO</span>: {_e(c.reason)}')
            br = ev.bracket(value)
            proof = (f"{_g(ev.proven)} (width {100 * br[2]:.3g} %)" if br else "–") + f"<br><small>{_e(ev.proof)}</small>"
            val = ev.validation
            vtxt = "–" if val is None else f"{val.beyond_bound} of {val.scenarios} beyond (worst {_g(val.worst)})"
            rows.append([_e(r.residual), label, _g(value), _g(n.search_value), _e(n.statement), proof,
                         f"{c.evaluations} evals, {c.restarts} restarts, spread "
                         f"{'–' if c.spread is None else _g(100 * c.spread) + ' %'}", conv,
                         _e(vtxt)])
    return rows


def _evidence_html(ts: ThresholdSet) -> list[str]:
    """Per residual and bound: search, noise coverage, proof, convergence and validation."""
    rows = _evidence_rows(ts)
    if not rows:
        return ["<h2>Evidence behind the bounds</h2>",
                '<p class="note">This thresholds.yaml (schema 1) records no evidence.</p>']
    return ["<h2>Evidence behind the bounds</h2>",
            _table(["residual", "bound", "value", "search only", "random inputs", "proven", "search",
                    "converged", "validation"], rows, left=(0, 1, 4, 5, 6, 7, 8)),
            '<p class="note">value: the reported bound, over every stored evaluation (the search\'s '
            "realizations, the confirmation's fresh ones, validation exceedances). search only: the bound "
            "over the search's own noise realizations. proven: a bound proven for every scenario of the "
            "campaign (J^f from above, J^d from below), where a proof exists. converged: the restarts of "
            "the subproblem that defines the bound agree within the tolerance and no other subproblem "
            "could still reach it.</p>"]


def _divergence_html(ts: ThresholdSet) -> list[str]:
    """Where the envelope diverged (:attr:`ThresholdSet.divergence`): the policy, then per family."""
    div = ts.divergence
    if div is None:
        return []
    parts = ["<h2>Where the envelope diverged</h2>", f"<p>on_divergence: <b>{_e(div.policy)}</b>: {_e(div.meaning)}.</p>"]
    if not div.scenarios:
        return parts + ["<p>No scenario diverged.</p>"]
    items = "".join(f"<li>{_e(f.words())}<ul>" + "".join(f"<li>witness: {_e(w.get('description', ''))}</li>"
                                                         for w in f.witnesses) + "</ul></li>" for f in div.families)
    return parts + [f"<p>{div.scenarios} diverged scenario(s); region: min .. max per variable over the diverged "
                    "points; the witnesses' scenarios are in <code>provenance.divergence</code>.</p>",
                    f"<ul>{items}</ul>"]


def _store_html(out: Path, notes: list) -> list[str]:
    parts = ["<h2>Evaluation store</h2>"]
    st_path = out / "store.sqlite"
    if not st_path.is_file():
        notes.append("no store.sqlite: store summary skipped")
        return parts + ['<p class="note">No <code>store.sqlite</code> in this folder.</p>']
    try:
        from wcopt.store import EvaluationStore
        with EvaluationStore.open(st_path, None, read_only=True) as st:
            n_rows, n_done = st.count(), len(st.done())
    except Exception as exc:
        notes.append(f"store unreadable: {exc}")
        return parts + [f'<p class="bad">store.sqlite unreadable: {_e(exc)}</p>']
    return parts + [f"<p><code>store.sqlite</code>: {n_rows} evaluations committed, "
                    f"{n_done} subproblems marked done.</p>"]


def _validation_html(out: Path, notes: list) -> list[str]:
    """The section of ``validation.json`` (``wcopt validate``), if there is one."""
    path = out / "validation.json"
    if not path.is_file():
        return []
    from wcopt.files.untrusted import load_json
    try:
        v = load_json(path, "validation.json")
        rows = [[_e(r["residual"]), _e(r["unit"]), _g(r["j_false"]), _g(r["max_false"]), r["above_j_false"],
                 r["false_alarms"], _g(r["j_detect"]), _g(r["min_detect"]), r["below_j_detect"], r["missed"]]
                for r in v["residuals"]]
        cls = "bad" if v["crossings"] else "ok"
        return ["<h2>Validation (<code>wcopt validate</code>)</h2>",
                f'<p class="{cls}">{_e(v["statement"])}.</p>',
                _table(["residual", "unit", "J^f", "max θ", "> J^f", "≥ J_th", "J^d", "min θ", "< J^d", "< J_th"],
                       rows, left=(0, 1)),
                f'<p class="note">{v["n_scenarios"]} i.i.d. scenarios, seed {v["seed"]}; max θ over the '
                "side that must not fire, min θ in the window over the side that must; "
                f"{v['committed']} scenarios beyond a bound were committed to the store.</p>"]
    except (SpecError, ValueError, KeyError, TypeError) as exc:
        notes.append(f"validation.json unreadable: {exc}")
        return [f'<p class="bad">validation.json unreadable: {_e(exc)}</p>']


def write_report_html(out_dir, campaign=None) -> Path:
    """Write ``out_dir/report.html`` and its PNGs from a ``wcopt run`` folder.

    Parameters
    ----------
    out_dir : path
        Folder holding ``thresholds.yaml`` (required), and optionally
        ``subproblems.json`` and ``store.sqlite``.
    campaign : path, optional
        The run's campaign file, whose model replays the witnesses (default:
        the one ``run.json`` records, if this user ran it on this machine;
        otherwise the report says why the replays were skipped).

    Returns
    -------
    Path
        The path of ``report.html``.

    Raises
    ------
    SpecError
        The folder has no ``thresholds.yaml`` (or it is not readable).
    """
    from wcopt.files.export import read_thresholds
    from wcopt.files.runrecord import check_tied

    out = Path(out_dir)
    yml = out / "thresholds.yaml"
    if not yml.is_file():
        raise SpecError(f"{out}: no thresholds.yaml (is this a `wcopt run` output folder?)")
    check_tied(out)             # every file of the folder from one run, before any is shown
    ts = read_thresholds(yml)
    prov: Mapping = ts.provenance or {}
    notes: list[str] = []
    title = f"wcopt report: {prov.get('campaign', {}).get('name', out.name)}"
    subproblems, sp_error = _read_subproblems(out / "subproblems.json")
    parts = [f"<h1>{_e(title)}</h1>",
             f'<p class="note">Built {datetime.datetime.now().isoformat(timespec="seconds")} from '
             f"<code>{_e(out)}</code>. Model kind: {_e(prov.get('model_kind', 'unknown'))}.</p>"]
    model: str | SpecError       # "path.py:function", or why there is none to replay with
    try:       # replays use the model of a trusted campaign, never a path from thresholds.yaml or run.json
        model = run_model(out, ts, campaign)
    except SpecError as exc:
        model = exc
    parts += _summary_html(ts, out) + _evidence_html(ts) + _divergence_html(ts) + _witness_html(ts, out, notes, model)
    parts += _adaptive_html(ts, out, notes, model) + _detection_html(ts)
    parts += _signature_html(ts, subproblems, notes, model)
    parts += _validation_html(out, notes)
    from wcopt.report.detectability import detectability_html
    parts += detectability_html(out, notes)
    parts += _convergence_html(ts, out, subproblems, sp_error, notes) + _store_html(out, notes)
    parts += _provenance_html(prov)
    if notes:
        parts.append("<h2>Notes</h2><ul>" + "".join(f"<li>{_e(n)}</li>" for n in notes) + "</ul>")
    from wcopt.files.outdir import write_text_atomic
    return write_text_atomic(out / "report.html", _document(title, parts))


def _provenance_html(prov) -> list[str]:
    """Every field of ``thresholds.yaml``'s provenance, flattened to dotted names."""
    rows = [[f"<code>{_e(k)}</code>", _e(json.dumps(v) if isinstance(v, (list, tuple)) else v)]
            for k, v in _flat(prov)]
    return ["<h2>Provenance</h2>", _table(["field", "value"], rows, left=(0, 1))]


def _document(title: str, parts: list[str]) -> str:
    """The whole page: its sections under a title, the CSS inline."""
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{_e(title)}</title><style>{_CSS}</style></head><body>\n"
            + "\n".join(parts) + "\n</body></html>\n")
