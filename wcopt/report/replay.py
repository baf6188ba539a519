"""Witness replay: the witnesses of a run, and every family's witness points, simulated again.

:func:`witness_traces` replays the J^f and J^d witness of every residual
and returns theta_j(t); :func:`family_isolation` replays every family's
witness points at J_th and isolates them (eqs. 17-19). Both replay through
the model of the run's campaign (:func:`run_model`), never a model that only
``thresholds.yaml`` names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Iterator

import numpy as np

from wcopt.errors import SpecError
from wcopt.model.base import Model
from wcopt.files.runrecord import entries_of
from wcopt.scenarios import Side
from wcopt.thresholds import ThresholdSet, Witness

__all__ = ["WitnessTrace", "witness_traces", "FamilyIsolation", "family_isolation", "run_model"]


@dataclass
class WitnessTrace:
    """theta_j(t) of one witness, replayed.

    Attributes
    ----------
    residual : str
        The residual whose bound the witness attains.
    side : Side
        ``Side.FALSE`` (J^f: sup of theta_j) or ``Side.DETECT`` (J^d: minimum
        of theta_j in the detection window); equal to ``"false"``/``"detect"``.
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
    side: Side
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


def _witnesses(ts: ThresholdSet) -> Iterator[tuple[str, Side, Witness]]:
    for r in ts.residuals:
        for side, w in ((Side.FALSE, r.witness_false), (Side.DETECT, r.witness_detect)):
            if w is not None:
                yield r.residual, side, w


def _finite_thresholds(ts: ThresholdSet):
    th = ts.thresholds
    return th if all(math.isfinite(x) for x in th) else None


_SIMULATORS: dict[tuple[str, str, tuple], tuple[Model, Any]] = {}


def _simulator(ts: ThresholdSet, model: str | None = None) -> tuple[Model, Any]:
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
    built, sim = _simulator(ts, model)
    out: dict[int, WitnessTrace] = {}
    by_duration: dict[float, list[int]] = {}
    for i, (_, _, w) in enumerate(items):
        by_duration.setdefault(float(w.scenario.duration_s), []).append(i)
    for idx in by_duration.values():
        scs = [items[i][2].scenario for i in idx]
        res = sim.model.evaluate(scs, th, traces=True, simulator=sim)
        for k, i in enumerate(idx):
            name, side, w = items[i]
            j = built.residuals.index(name)
            got = float(res.sup[k, j] if side == Side.FALSE else res.window_min[k, j])
            mask = _latched(res.first_fire_s[k])
            fired = [n for n, f in zip(built.residuals, mask) if f] if th else []
            iso = isolate(mask, S, ts.faults) if th else ""
            out[i] = WitnessTrace(name, side, w.family, float(w.value), got, np.asarray(res.t),
                                  np.asarray(res.theta[k, j]), tuple(scs[k].window_s), fired, iso)
    return [out[i] for i in range(len(items))]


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
    subs : list of SubproblemEntry
        The family's entries of ``subproblems.json``.
    names : sequence of str
        Residuals in bank order.

    Returns
    -------
    ndarray of int, shape (n_residuals,)
    """
    entries = np.full(len(names), -1, dtype=int)
    for s in subs:
        entries[list(names).index(s.residual)] = 1 if s.side is Side.DETECT else 0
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
    model : str, optional
        ``"path.py:function"`` of the run's model (:func:`run_model`);
        default: the file ``ts``'s provenance names (:func:`_simulator`).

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
    th = _finite_thresholds(ts)
    if th is None:
        raise SpecError("per-family isolation needs a finite threshold for every residual")
    names = [r.residual for r in ts.residuals]
    S = np.array(ts.designed, dtype=int)
    _, sim = _simulator(ts, model)
    if list(sim.model.residuals) != names:
        raise SpecError(f"model residuals {list(sim.model.residuals)} differ from thresholds.yaml's {names}")
    scenarios, families = _family_batch(ts, subproblems, names, S)
    res = sim.model.evaluate(scenarios, th, simulator=sim) if scenarios else None
    return [_hardest_point(fam, scenarios, res, th, S, ts.faults, names) for fam in families if fam.points]


@dataclass(frozen=True, slots=True)
class _FamilyPoints:
    """One family's share of the replay batch of :func:`family_isolation`.

    Attributes
    ----------
    family : str
        Family id.
    entries : ndarray of int, shape (n_residuals,)
        The S-bar column its subproblems imply (:func:`_side_entries`).
    column : int or None
        Its S-bar column (:func:`_family_column`).
    points : tuple of int
        Indices of its distinct witness points in the batch.
    owners : tuple
        ``((residual, side, stored value, label), point indices)`` of every
        subproblem and bound whose witness the family holds.
    """

    family: str
    entries: np.ndarray
    column: int | None
    points: tuple
    owners: tuple


def _family_batch(ts: ThresholdSet, subproblems: list, names: list, S: np.ndarray) -> tuple[list, list]:
    """The scenarios of every family's witness points, under the search's noise seeds, and each family's share.

    Returns
    -------
    scenarios : list of wcopt.model.contract.Scenario
        One batch, the campaign's horizon.
    families : list of _FamilyPoints
        In the order of ``subproblems``.
    """
    from wcopt.model.contract import Scenario

    ref = ts.residuals[0].witness_false.scenario    # one horizon per campaign
    seeds = tuple(ts.provenance.get("search", {}).get("noise_seeds") or (ref.seed,))
    by_family: dict[str, list] = {}
    for s in entries_of(subproblems):
        by_family.setdefault(s.family, []).append(s)
    scenarios: list = []
    families = []
    for fid, subs in by_family.items():
        entries = _side_entries(subs, names)
        points, owners = _family_points(ts, fid, subs, seeds)
        first = len(scenarios)
        scenarios += [Scenario(params, seed, ref.duration_s, window) for (params, seed), window in points.items()]
        index = {key: first + i for i, key in enumerate(points)}
        families.append(_FamilyPoints(fid, entries, _family_column(fid, entries, S), tuple(index.values()),
                                      tuple((o[:4], [index[k] for k in o[4]]) for o in owners)))
    return scenarios, families


def _hardest_point(fam: _FamilyPoints, scenarios: list, res, th, S, faults, names: list) -> FamilyIsolation:
    """A family's isolation row: its hardest point (smallest :func:`_margin_ratio`, the first on ties)."""
    from wcopt.model.evaluate import isolate

    col = fam.column
    expected = "none" if col == -1 else "?" if col is None else faults[col]
    rows = []
    for k in fam.points:
        until = scenarios[k].window_s[1] if col != -1 else math.inf
        mask = _latched(res.first_fire_s[k], until)
        labels = ", ".join(o[3] for o, ks in fam.owners if k in ks)
        rows.append((_margin_ratio(res.sup[k], res.window_min[k], th, fam.entries), mask,
                     isolate(mask, S, faults), labels))
    identical = True
    for (name, side, value, _), ks in fam.owners:   # a subproblem's value: the worst of its noise seeds
        j = names.index(name)
        got = max(res.sup[k, j] for k in ks) if side == Side.FALSE else min(res.window_min[k, j] for k in ks)
        identical &= float(got) == float(value)
    margin, mask, iso, labels = min(rows, key=lambda row: row[0])
    return FamilyIsolation(fam.family, expected, [n for n, f in zip(names, mask) if f], iso, labels, margin,
                           len(rows), sum(row[2] == expected for row in rows), identical)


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
    subs : list of SubproblemEntry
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
        if s.witness is not None and s.window_s is not None:   # older files lack window_s
            params = tuple(sorted((k, float(v)) for k, v in s.witness.items()))
            keys = [(params, int(seed)) for seed in seeds]
            for key in keys:
                points.setdefault(key, tuple(float(w) for w in s.window_s))
            owners.append((s.residual, s.side, s.value, f"{s.residual}:{s.side.value}", keys))
    for name, side, w in _witnesses(ts):
        if w.family == family:
            key = (tuple(sorted((k, float(v)) for k, v in w.scenario.parameters)), int(w.scenario.seed))
            points.setdefault(key, tuple(w.scenario.window_s))
            owners.append((name, side, w.value, f"{side.symbol}({name})", [key]))
    return points, owners
