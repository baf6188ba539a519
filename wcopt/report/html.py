"""Self-contained HTML report of a ``wcopt run`` output folder.

:func:`write_report_html` reads what a run left in its folder
(``thresholds.yaml``, ``subproblems.json`` and ``store.sqlite``) and writes ``report.html`` next to three PNGs:

``margins.png``
    J^f, J^d and J_th per residual (:func:`wcopt.export.plot_margins`).
``witness_theta.png``
    theta_j(t) of the J^f and the J^d witness of every residual against
    J_th, replayed from the witness scenarios (:func:`witness_traces`).
``convergence.png``
    |best value| against evaluations of every subproblem (from
    ``subproblems.json``).

With S-bar it tabulates the isolation result of every family
(:func:`family_isolation`: each family's hardest witness point replayed at
J_th).

The HTML embeds the PNGs as base64 data URIs and its CSS inline, so it opens
without network and stays readable when copied alone. Whatever the folder
lacks (no ``subproblems.json``, no store) is skipped and the report says so.
"""

from __future__ import annotations

import warnings

import base64
import datetime
import html
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from wcopt.errors import SpecError
from wcopt.thresholds import ThresholdSet

# a glyph the font lacks (a name from a file) is drawn as a box, not warned about on stderr
warnings.filterwarnings("ignore", message="Glyph .* missing from font")

__all__ = ["WitnessTrace", "witness_traces", "FamilyIsolation", "family_isolation", "witness_theta_figure",
           "plot_witness_theta", "convergence_figure", "plot_convergence", "write_report_html", "run_model"]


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


def _simulator(ts: ThresholdSet, model: str | None = None):
    """(model, simulator) for replays, built once per process.

    ``model`` is ``"path.py[:function]"``: :func:`write_report_html` passes
    the model that the run's campaign names (:func:`run_model`), never a
    path read from ``thresholds.yaml``. Without it (the Python API, on a
    :class:`ThresholdSet` the caller made), the file that ``ts``'s
    provenance names is used. Building a compiled kernel costs seconds;
    ``wcopt report`` and the tests replay several folders of one model.
    """
    from wcopt.model.loader import load_model, model_bundle, parse_model_ref

    if model is None:
        info = ts.provenance.get("model", {})
        if not info.get("file"):
            raise SpecError("thresholds.yaml: provenance.model.file is missing; cannot replay the witnesses")
        model = f"{info['file']}:{info.get('function', 'build')}"
    path, func = parse_model_ref(model)
    if not path.is_file():
        raise SpecError(f"{path}: model file not found")
    key = (str(path), func, model_bundle(path))   # the model and the sibling files it imports
    if key not in _SIMULATORS:
        built = load_model(f"{path}:{func}")
        _SIMULATORS[key] = (built, built.simulator())
    return _SIMULATORS[key]


def run_model(out_dir, ts: ThresholdSet, campaign=None) -> str:
    """The model of a run folder: its campaign's, checked against the recorded hash.

    Parameters
    ----------
    out_dir : path
        A ``wcopt run`` folder.
    ts : ThresholdSet
        Its thresholds (``provenance.model.sha256``: the hash of the model's files at run time).
    campaign : path, optional
        The run's campaign file, named by the user. Without it, the one that
        ``run.json`` records, if this user ran it here
        (:func:`wcopt.runrecord.campaign_of`): a folder never chooses the code.

    Returns
    -------
    str
        ``"path.py:function"``.

    Raises
    ------
    SpecError
        No campaign that may be trusted, or model files that changed since the run.
    """
    from wcopt.model.loader import bundle_sha, model_bundle, parse_model_ref
    from wcopt.files.runrecord import campaign_of
    from wcopt.spec import load_campaign
    campaign_path, _ = campaign_of(out_dir, campaign)
    path, func = parse_model_ref(load_campaign(campaign_path).model, campaign_path.parent)
    if not path.is_file():
        raise SpecError(f"{path}: model file not found (named by {campaign_path})")
    recorded = ts.provenance.get("model", {}).get("sha256")
    if bundle_sha(model_bundle(path)) != recorded:
        raise SpecError(f"{path}: the model's files changed since the run (hash {str(recorded)[:12]} recorded): "
                        "replays would not be the run's")
    return f"{path}:{func}"


def _replay_batch(sim, scenarios, thresholds, traces: bool = False):
    """Replay scenarios of one horizon in a single batch.

    Parameters
    ----------
    sim : simulator of the contract
        The model's simulator (:func:`_simulator`).
    scenarios : sequence of wcopt.contract.Scenario
        Scenarios sharing ``duration_s`` [s].
    thresholds : sequence of float or None
        J_th per residual (model order) for the first-fire times; None: the
        model's reference thresholds.
    traces : bool
        Keep theta(t).

    Returns
    -------
    BatchOutput
    """
    durations = {float(sc.duration_s) for sc in scenarios}
    if len(durations) != 1:
        raise SpecError(f"one batch needs one horizon, got {sorted(durations)} s")
    P = np.vstack([sim.model.parameters([dict(sc.parameters)]) for sc in scenarios])
    return sim.run(P, [sc.seed for sc in scenarios], durations.pop(),
                   window_s=[list(sc.window_s) for sc in scenarios], thresholds=thresholds, traces=traces)


def _latched(first_fire_s, until_s: float = math.inf) -> np.ndarray:
    """Latched signature of eq. (17): which residuals reached J_th by ``until_s``.

    Parameters
    ----------
    first_fire_s : array_like, shape (n_residuals,)
        First time [s] theta_j >= J_th,j (nan: never), as in
        :attr:`wcopt.nonlinear.BatchOutput.first_fire_s`.
    until_s : float
        Time [s] the signature is read at (inf: the whole run).

    Returns
    -------
    ndarray of bool, shape (n_residuals,)
    """
    first = np.asarray(first_fire_s, dtype=float)
    return np.isfinite(first) & (first <= until_s + 1e-9)


def witness_traces(ts: ThresholdSet, model: str | None = None) -> list[WitnessTrace]:
    """Replay every witness of ``ts`` and return its theta_j(t) (``model``: see :func:`_simulator`).

    The witnesses are replayed through the model's own batched simulator,
    one batch per horizon. ``replayed`` is the sup of theta_j (J^f) or its minimum in the
    detection window (J^d), to compare with the stored ``value``.
    """
    from wcopt.model.evaluate import isolate

    items = list(_witnesses(ts))
    if not items:
        return []
    S = np.array(ts.designed)
    th = _finite_thresholds(ts)
    model, sim = _simulator(ts, model)
    out: list[WitnessTrace | None] = [None] * len(items)
    by_duration: dict[float, list[int]] = {}
    for i, (_, _, w) in enumerate(items):
        by_duration.setdefault(float(w.scenario.duration_s), []).append(i)
    for idx in by_duration.values():
        scs = [items[i][2].scenario for i in idx]
        res = _replay_batch(sim, scs, th, traces=True)
        for k, i in enumerate(idx):
            name, side, w = items[i]
            j = model.residuals.index(name)
            got = float(res.sup[k, j] if side == "false" else res.window_min[k, j])
            mask = _latched(res.first_fire_s[k])
            fired = [n for n, f in zip(model.residuals, mask) if f] if th else []
            iso = isolate(mask, S, ts.faults) if th else ""
            out[i] = WitnessTrace(name, side, w.family, float(w.value), got, np.asarray(res.t),
                                  np.asarray(res.theta[k, j]), tuple(scs[k].window_s), fired, iso)
    return out  # type: ignore[return-value]


FAULT_FREE = "fault-free"   # last component of a fault-free family's id (wcopt.scenarios.expand)


@dataclass
class FamilyIsolation:
    """Isolation (eq. 19) of one family's hardest witness point, replayed at J_th.

    Attributes
    ----------
    family : str
        Family id, e.g. ``"approach/m0:doublet/f0:fs2:bias:+"``.
    expected : str
        The family's fault (its S-bar column), ``"none"`` for a fault-free
        family, ``"?"`` when its subproblems match no single column.
    fired : list of str
        Residuals whose theta_j reached J_th,j (latched) by the end of the
        detection window; over the whole run for a fault-free family.
    isolated : str
        :func:`wcopt.evaluate.isolate` of that signature against S-bar.
    point : str
        Whose witness the shown point is: subproblems (``"r5:detect"``) and
        bounds of ``thresholds.yaml`` (``"J^d(r5)"``).
    margin : float
        Margin ratio [-] of that point (:func:`_margin_ratio`: for a fault
        family the smallest wmin_j/J_th,j over its must-fire residuals, for a
        fault-free one the smallest J_th,j/sup_j; below 1: a residual is on
        the wrong side of J_th).
    n_points, n_correct : int
        Distinct witness points of the family replayed, and how many of them
        isolate to ``expected``.
    replay_identical : bool
        Every point's replayed bound (sup or window minimum of theta_j)
        equals its stored value, bit for bit.
    """

    family: str
    expected: str
    fired: list
    isolated: str
    point: str
    margin: float
    n_points: int
    n_correct: int
    replay_identical: bool = True

    @property
    def ok(self) -> bool:
        """Whether the hardest point isolates the expected fault."""
        return self.isolated == self.expected


def _side_entries(subs: list, names) -> np.ndarray:
    """S-bar column a family's subproblems imply: 1 (J^d), 0 (J^f), -1 (none).

    Parameters
    ----------
    subs : list of dict
        The family's entries of ``subproblems.json``.
    names : sequence of str
        Residuals in bank order.

    Returns
    -------
    ndarray of int, shape (n_residuals,)
    """
    entries = np.full(len(names), -1, dtype=int)
    for s in subs:
        entries[list(names).index(s["residual"])] = 1 if s["side"] == "detect" else 0
    return entries


def _family_column(family: str, entries, S) -> int | None:
    """S-bar column of a family: -1 when fault-free, None when not unique.

    A fault family has a J^d subproblem where its column is 1 and a J^f one
    where it is 0 (:func:`wcopt.scenarios.expand`), so ``entries``
    (:func:`_side_entries`) equals its column.
    """
    if family.rsplit("/", 1)[-1] == FAULT_FREE:
        return -1
    S = np.asarray(S, dtype=int)
    hits = [c for c in range(S.shape[1]) if np.array_equal(S[:, c], entries)]
    return hits[0] if len(hits) == 1 else None


def _margin_ratio(sup, wmin, thresholds, entries) -> float:
    """How far a scenario is from a wrong decision, as a ratio [-] (below 1: wrong).

    With residuals that must fire (``entries == 1``): the smallest
    wmin_j/J_th,j over them (how hard the fault is to detect). Without
    (fault-free): the smallest J_th,j/sup_j over the residuals that must not
    fire (how close it comes to a false alarm). nan counts as -inf.

    Parameters
    ----------
    sup, wmin : array_like, shape (n_residuals,)
        sup of theta_j over the run and its minimum in the detection window,
        in each residual's unit.
    thresholds : array_like, shape (n_residuals,)
        J_th,j, in each residual's unit.
    entries : array_like of int, shape (n_residuals,)
        The family's S-bar column (all 0 when fault-free).

    Returns
    -------
    float
        inf when no residual is constrained.
    """
    th, e = np.asarray(thresholds, dtype=float), np.asarray(entries)
    with np.errstate(divide="ignore", invalid="ignore"):
        if (e == 1).any():
            r = np.asarray(wmin, dtype=float)[e == 1] / th[e == 1]
        else:
            r = th[e == 0] / np.asarray(sup, dtype=float)[e == 0]
    r = np.where(np.isnan(r), -np.inf, r)
    return float(r.min()) if r.size else math.inf


def family_isolation(ts: ThresholdSet, subproblems: list, model: str | None = None) -> list[FamilyIsolation]:
    """Replay every family's witness points at J_th and isolate them (eqs. 17-19).

    Every distinct witness point of the subproblems of ``subproblems.json``
    and of the bounds of ``ts`` (:func:`_family_points`) is replayed at
    ``ts``'s thresholds, all in one :class:`~wcopt.nonlinear.BatchSimulator`
    batch, under the search's noise seeds (a witness of ``ts`` under its
    own) and the campaign's horizon. A point's signature is latched (:func:`_latched`) up to the
    end of its detection window, or over the whole run for a fault-free
    family, and isolated with :func:`wcopt.evaluate.isolate` against S-bar.
    Each family reports its hardest point: the smallest
    :func:`_margin_ratio` (the first on ties).

    Parameters
    ----------
    ts : ThresholdSet
        Thresholds of a campaign (every J_th finite).
    subproblems : list of dict
        ``subproblems.json`` of the same run (id, family, residual, side,
        value, witness parameters).

    Returns
    -------
    list of FamilyIsolation
        One per family with at least one witness point, in the order of
        ``subproblems``.

    Raises
    ------
    SpecError
        A threshold is not finite, the model file is missing, or its
        residuals differ from ``ts``'s.
    """
    from wcopt.model.contract import Scenario
    from wcopt.model.evaluate import isolate

    th = _finite_thresholds(ts)
    if th is None:
        raise SpecError("per-family isolation needs a finite threshold for every residual")
    names = [r.residual for r in ts.residuals]
    S = np.array(ts.designed, dtype=int)
    _, sim = _simulator(ts, model)
    if list(sim.model.residuals) != names:
        raise SpecError(f"model residuals {list(sim.model.residuals)} differ from thresholds.yaml's {names}")
    ref = ts.residuals[0].witness_false.scenario    # one horizon per campaign
    seeds = tuple(ts.provenance.get("search", {}).get("noise_seeds") or (ref.seed,))

    by_family: dict[str, list] = {}
    for s in subproblems:
        by_family.setdefault(s["family"], []).append(s)
    scenarios: list = []
    families = []   # (id, entries, column, point indices, owners with the indices of their points)
    for fid, subs in by_family.items():
        entries = _side_entries(subs, names)
        col = _family_column(fid, entries, S)
        points, owners = _family_points(ts, fid, subs, seeds)
        first = len(scenarios)
        scenarios += [Scenario(params, seed, ref.duration_s, window) for (params, seed), window in points.items()]
        index = {key: first + i for i, key in enumerate(points)}
        families.append((fid, entries, col, list(index.values()),
                         [(o[:4], [index[k] for k in o[4]]) for o in owners]))
    res = _replay_batch(sim, scenarios, th) if scenarios else None

    out = []
    for fid, entries, col, idx, owners in families:
        if not idx:
            continue
        expected = "none" if col == -1 else "?" if col is None else ts.faults[col]
        rows = []
        for k in idx:
            until = scenarios[k].window_s[1] if col != -1 else math.inf
            mask = _latched(res.first_fire_s[k], until)
            labels = ", ".join(o[3] for o, ks in owners if k in ks)
            rows.append((_margin_ratio(res.sup[k], res.window_min[k], th, entries), mask,
                         isolate(mask, S, ts.faults), labels))
        identical = True
        for (name, side, value, _), ks in owners:   # a subproblem's value: the worst of its noise seeds
            j = names.index(name)
            got = max(res.sup[k, j] for k in ks) if side == "false" else min(res.window_min[k, j] for k in ks)
            identical &= float(got) == float(value)
        margin, mask, iso, labels = min(rows, key=lambda row: row[0])
        out.append(FamilyIsolation(fid, expected, [n for n, f in zip(names, mask) if f], iso, labels, margin,
                                   len(rows), sum(row[2] == expected for row in rows), identical))
    return out


def _family_points(ts: ThresholdSet, family: str, subs: list, seeds: tuple) -> tuple[dict, list]:
    """Distinct witness points of one family, with their noise seeds: its subproblems' and ``ts``'s.

    Parameters
    ----------
    ts : ThresholdSet
        Its J^f/J^d witnesses of ``family`` join the points, each with its
        own seed (the final bounds are taken over every stored evaluation,
        so they may be none of the subproblems' optima).
    family : str
        Family id.
    subs : list of dict
        The family's entries of ``subproblems.json``.
    seeds : tuple of int
        The search's noise seeds: a subproblem's value is the worst over them.

    Returns
    -------
    points : dict
        ``(sorted (parameter, value) pairs, seed)`` -> detection window [s].
    owners : list
        ``(residual, side, stored value, label, point keys)``; labels read
        ``r5:detect`` (a subproblem) or ``J^d(r5)`` (a bound of ``thresholds.yaml``).
    """
    points: dict[tuple, tuple] = {}
    owners: list = []
    for s in subs:
        if s.get("witness") is not None and s.get("window_s") is not None:   # older files lack window_s
            params = tuple(sorted((k, float(v)) for k, v in s["witness"].items()))
            keys = [(params, int(seed)) for seed in seeds]
            for key in keys:
                points.setdefault(key, tuple(float(w) for w in s["window_s"]))
            owners.append((s["residual"], s["side"], s["value"], f"{s['residual']}:{s['side']}", keys))
    for name, side, w in _witnesses(ts):
        if w.family == family:
            key = (tuple(sorted((k, float(v)) for k, v in w.scenario.parameters)), int(w.scenario.seed))
            points.setdefault(key, tuple(w.scenario.window_s))
            owners.append((name, side, w.value, f"{'J^f' if side == 'false' else 'J^d'}({name})", [key]))
    return points, owners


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
    names = [r.residual for r in ts.residuals]
    n = len(names)
    ncol = 2 if n > 3 else 1
    nrow = -(-n // ncol)
    fig = _figure((5.2 * ncol, 2.1 * nrow + 0.6))
    axes = fig.subplots(nrow, ncol, squeeze=False)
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
    return fig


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


def _defining(subproblems: list, residual: str, side: str) -> list:
    """The subproblems of one residual and bound, the one that defines it first (largest J^f, smallest J^d)."""
    subs = [s for s in subproblems if s.get("residual") == residual and s.get("side") == side
            and s.get("value") is not None and math.isfinite(abs(float(s["value"])))]
    subs.sort(key=lambda s: (-float(s["value"]) if side == "false" else float(s["value"]), s.get("id", "")))
    return subs[:_PANEL_SUBPROBLEMS]


def _restarts(s: dict) -> list:
    """(label, history) of each restart of a subproblem entry (older files: the best restart only)."""
    runs = s.get("runs") or [{"seed": s.get("seed"), "method": s.get("method"), "history": s.get("history") or []}]
    return [(f"{r.get('method')} #{r.get('seed')}", r.get("history") or []) for r in runs]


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
        for side, style in (("false", "-"), ("detect", "--")):
            for k, s in enumerate(_defining(subproblems, name, side)):
                runs = _restarts(s)
                for i, (_, hist) in enumerate(runs):
                    h = np.array(hist, dtype=float).reshape(-1, 2)
                    y = np.abs(h[:, 1])
                    ok = np.isfinite(y) & (y > 0)
                    if ok.any():     # one colour per subproblem, one legend entry for all its restarts
                        label = f"{'J^f' if side == 'false' else 'J^d'} {k + 1} ({len(runs)} runs)" if i == 0 else None
                        ax.plot(h[ok, 0], y[ok], style, lw=0.9, color=cmap(k + 3 * (side == "detect")), label=label)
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
    subproblems : list of dict or None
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
             for side, w in (("false", r.witness_false), ("detect", r.witness_detect)) if w is not None}
    rows = []
    for tr in traces:
        same = ('<span class="ok">identical</span>' if tr.identical
                else f'<span class="bad">DIFFERENT ({_g(tr.replayed)})</span>')
        rows.append([_e(tr.residual), "J^f (sup)" if tr.side == "false" else "J^d (window min)",
                     _e(words.get((tr.residual, tr.side), tr.family)), _g(tr.value), same,
                     _e(", ".join(tr.fired) or "(none)") if tr.isolated else "–", _e(tr.isolated or "–")])
    parts.append(_table(["residual", "bound", "witness scenario", "value", "replay", "fired at J_th", "isolated"],
                        rows, left=(0, 1, 2, 5, 6)))
    if any(not tr.identical for tr in traces):
        notes.append("some witness replays differ from the stored values")
    return parts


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
    nfev = sum(sum(int(r.get("nfev") or 0) for r in (s.get("runs") or [s])) for s in subproblems)
    methods = sorted({str(r.get("method")) for s in subproblems for r in (s.get("runs") or [s])})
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
            vtxt = "–" if not val else (f"{val.get('beyond_bound')} of {val.get('scenarios')} beyond "
                                        f"(worst {_g(val.get('worst'))})")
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
    prov = ts.provenance or {}
    notes: list[str] = []
    title = f"wcopt report: {prov.get('campaign', {}).get('name', out.name)}"
    subproblems, sp_error = _read_subproblems(out / "subproblems.json")
    parts = [f"<h1>{_e(title)}</h1>",
             f'<p class="note">Built {datetime.datetime.now().isoformat(timespec="seconds")} from '
             f"<code>{_e(out)}</code>. Model kind: {_e(prov.get('model_kind', 'unknown'))}.</p>"]
    try:       # replays use the model of a trusted campaign, never a path from thresholds.yaml or run.json
        model = run_model(out, ts, campaign)
    except SpecError as exc:
        model = exc
    parts += _summary_html(ts, out) + _evidence_html(ts) + _witness_html(ts, out, notes, model)
    parts += _signature_html(ts, subproblems, notes, model)
    parts += _validation_html(out, notes)
    parts += _convergence_html(ts, out, subproblems, sp_error, notes) + _store_html(out, notes)
    rows = [[f"<code>{_e(k)}</code>", _e(json.dumps(v) if isinstance(v, (list, tuple)) else v)]
            for k, v in _flat(prov)]
    parts += ["<h2>Provenance</h2>", _table(["field", "value"], rows, left=(0, 1))]
    if notes:
        parts.append("<h2>Notes</h2><ul>" + "".join(f"<li>{_e(n)}</li>" for n in notes) + "</ul>")
    doc = ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
           f"<title>{_e(title)}</title><style>{_CSS}</style></head><body>\n"
           + "\n".join(parts) + "\n</body></html>\n")
    from wcopt.files.outdir import write_text_atomic
    return write_text_atomic(out / "report.html", doc)
