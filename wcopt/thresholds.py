"""Thresholds from worst-case bounds: J^f, J^d, J_th and the margin.

For residual j (eqs. 20-21, with the paper's reversed inequality fixed):

* ``j_false``  J^f_j = sup theta_j over the scenarios that must not fire r_j:
  fault-free ones and those with a fault i where S-bar[j, i] = 0;
* ``j_detect`` J^d_j = inf, over scenarios with a fault i where
  S-bar[j, i] = 1, of the smallest theta_j inside the detection window;
* a ``-1`` entry is "don't care": those scenarios bound neither side;
* a threshold exists iff ``j_false < j_detect``; it is placed in
  ``(j_false, j_detect]`` by the campaign's policy, and
  ``margin = j_detect - j_false``.
"""

from __future__ import annotations

import copy
import html
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Optional, Sequence

from wcopt._package import __version__
from wcopt.errors import SpecError
from wcopt.model.contract import Scenario
from wcopt.evidence import BoundEvidence, optional_float

__all__ = ["SCHEMA_VERSION", "Provenance", "Witness", "ResidualThreshold", "GainCurve", "AdaptiveThreshold", "ScheduleEntry", "ScheduledThreshold", "ISOLATION", "DetectionTime", "ThresholdSet", "place_threshold",
           "synthesize_thresholds"]

#: Version of the ``thresholds.yaml`` schema that :meth:`ThresholdSet.to_dict` writes (2: with the
#: evidence behind each bound; version 1 files, without it, are still read).
SCHEMA_VERSION = 2
#: The schema of a file with adaptive thresholds (schema 2 and an ``adaptive`` list).
ADAPTIVE_SCHEMA_VERSION = 3
_READABLE = (1, 2, 3)

_KIND = "wcopt-thresholds"
_TABLE_COLUMNS = ("unit", "j_false", "j_detect", "threshold", "margin", "feasible", "note")


@dataclass(frozen=True, slots=True)
class Witness:
    """A scenario that attains a bound.

    Attributes
    ----------
    family : str
        Family id of the scenario.
    scenario : wcopt.contract.Scenario
        Every parameter and the seed: replays the bound exactly.
    value : float
        The bound's value, in the residual's unit.
    time_s : float
        When theta attains it [s].
    description : str
        The scenario in words: operating point, manoeuvre and fault by name,
        the searched values with their units, the noise seed.
    """

    family: str
    scenario: Scenario
    value: float
    time_s: float
    description: str = ""

    def to_dict(self) -> dict:
        """JSON/YAML-safe form."""
        return {"family": self.family, "value": float(self.value), "time_s": float(self.time_s),
                "description": self.description, "scenario": self.scenario.to_dict()}

    @classmethod
    def from_dict(cls, d: dict) -> "Witness":
        """Inverse of :meth:`to_dict`."""
        sc = d["scenario"]
        scenario = Scenario.from_dict(sc)
        return cls(d["family"], scenario, float(d["value"]), float(d["time_s"]), str(d.get("description", "")))

    def words(self) -> str:
        """:attr:`description`, or the family id and the scenario's parameters where none was recorded."""
        return self.description or f"{self.family}, {self.scenario.describe()}"


@dataclass(frozen=True, slots=True)
class ResidualThreshold:
    """Bounds and threshold of one residual.

    Attributes
    ----------
    residual : str
        Residual name.
    unit : str
        Unit of r and theta.
    j_false : float
        J^f (sup theta over must-not-fire scenarios).
    j_detect : float
        J^d (inf of the window minimum over must-detect scenarios); inf when
        the residual has no fault to detect.
    threshold : float
        Proposed J_th; nan when none exists.
    margin : float
        ``j_detect - j_false``.
    feasible : bool
        True iff ``j_false < j_detect``.
    witness_false : Witness
        Scenario attaining J^f.
    witness_detect : Witness or None
        Scenario attaining J^d (None when there is no fault to detect).
    note : str
        Explanation (why infeasible, or how the threshold was placed).
    evidence_false, evidence_detect : wcopt.evidence.BoundEvidence or None
        What stands behind J^f and J^d: convergence, noise coverage, proof,
        validation (None in files of schema 1, and for J^d without a fault).
    """

    residual: str
    unit: str
    j_false: float
    j_detect: float
    threshold: float
    margin: float
    feasible: bool
    witness_false: Witness
    witness_detect: Optional[Witness]
    note: str
    evidence_false: Optional[BoundEvidence] = None
    evidence_detect: Optional[BoundEvidence] = None

    def to_dict(self) -> dict:
        """JSON/YAML-safe form."""
        ev = {k: e.to_dict() for k, e in (("j_false", self.evidence_false), ("j_detect", self.evidence_detect))
              if e is not None}
        return {
            "unit": self.unit, "j_false": optional_float(self.j_false), "j_detect": optional_float(self.j_detect),
            "threshold": optional_float(self.threshold), "margin": optional_float(self.margin),
            "feasible": self.feasible,
            "note": self.note, "witness_false": self.witness_false.to_dict(),
            "witness_detect": self.witness_detect.to_dict() if self.witness_detect else None,
            "evidence": ev,
        }

    @classmethod
    def from_dict(cls, name: str, d: dict) -> "ResidualThreshold":
        """Inverse of :meth:`to_dict`."""
        def f(x):
            return math.nan if x is None else float(x)
        if not isinstance(d["feasible"], bool):
            raise ValueError(f"{name}.feasible must be true or false, not {d['feasible']!r}")
        ev = d.get("evidence") or {}
        return cls(name, d["unit"], f(d["j_false"]), f(d["j_detect"]), f(d["threshold"]), f(d["margin"]),
                   d["feasible"], Witness.from_dict(d["witness_false"]),
                   Witness.from_dict(d["witness_detect"]) if d.get("witness_detect") else None, d.get("note", ""),
                   BoundEvidence.from_dict(ev["j_false"]) if ev.get("j_false") else None,
                   BoundEvidence.from_dict(ev["j_detect"]) if ev.get("j_detect") else None)

    def converged(self) -> bool | None:
        """Whether the searches behind both bounds converged (None: not recorded, schema 1)."""
        evs = [e for e in (self.evidence_false, self.evidence_detect) if e is not None]
        return None if not evs else all(e.convergence.converged for e in evs)


_PROVENANCE_KEYS = ("store_hash", "campaign", "model", "wcopt_version", "python", "dependencies", "evaluation", "horizon",
                    "detection_window", "search", "wall_time_s", "model_kind")


@dataclass(frozen=True)
class Provenance(Mapping):
    """Where a threshold set comes from; reads like the mapping ``thresholds.yaml`` holds.

    Attributes
    ----------
    store_hash : str
        The hash of the run's store (campaign, model files, ``--quick``,
        kernel), which ties ``thresholds.yaml`` to the other files of its
        run folder (:func:`wcopt.runrecord.check_tied`); empty in files
        written before it was recorded.
    campaign : dict
        ``name``, ``file``, ``sha256`` of its canonical JSON, ``quick``.
    model : dict
        ``file``, ``function``, ``sha256`` of the model bundle, ``reference_thresholds``.
    wcopt_version, python : str
        Versions.
    dependencies : dict
        Versions of the numerical dependencies.
    evaluation, horizon, detection_window : dict
        alpha/beta/gamma, ``duration_s``/``sample_time_s`` [s], ``delay_s``/``length_s`` [s].
    search : dict
        Method, budget, restarts, polish, counts of families, subproblems and simulations, backend.
    wall_time_s : float
        Wall time of the run [s] (nan: unknown).
    model_kind : str
        The model's class.
    extra : dict
        Any other entry (e.g. ``rebuilt_from_store``), kept as written.
    """

    store_hash: str = ""
    campaign: dict = field(default_factory=dict)
    model: dict = field(default_factory=dict)
    wcopt_version: str = ""
    python: str = ""
    dependencies: dict = field(default_factory=dict)
    evaluation: dict = field(default_factory=dict)
    horizon: dict = field(default_factory=dict)
    detection_window: dict = field(default_factory=dict)
    search: dict = field(default_factory=dict)
    wall_time_s: float = math.nan
    model_kind: str = ""
    extra: dict = field(default_factory=dict)

    def _items(self) -> dict:
        given = {k: getattr(self, k) for k in _PROVENANCE_KEYS}
        given = {k: v for k, v in given.items() if not (v in ("", {}) or (isinstance(v, float) and math.isnan(v)))}
        return {**given, **self.extra}

    def __getitem__(self, key):
        return self._items()[key]

    def __iter__(self):
        return iter(self._items())

    def __len__(self) -> int:
        return len(self._items())

    def to_dict(self) -> dict:
        """The plain tree written to ``thresholds.yaml`` (a copy)."""
        return copy.deepcopy(self._items())

    @classmethod
    def from_dict(cls, d) -> "Provenance":
        """From a mapping as :meth:`to_dict` writes it (unknown entries go to ``extra``)."""
        d = dict(d or {})
        return cls(**{k: d.pop(k) for k in _PROVENANCE_KEYS if k in d}, extra=d)


@dataclass(frozen=True, slots=True)
class GainCurve:
    """Estimated bounds of one residual adapted on one signal, over a grid of gains.

    Attributes
    ----------
    residual, signal : str
        The residual and the measured signal.
    unit : str
        The gain's unit (residual unit / signal unit).
    c_ref : float
        Gain that cancels the constant J^f witness's peak (nan: theta_rho is 0 there).
    gains : tuple of float
        The grid [unit].
    j_false, j_detect : tuple of float
        Estimates of J^f(c) and J^d(c) on the evaluated points, per gain
        [residual unit]: a lower estimate of the sup and an upper one of
        the inf (the points were searched for the constant bounds).
    points : int
        Points the estimates are taken over.
    chosen : float
        The gain with the largest estimated margin (nan without a grid).
    """

    residual: str
    signal: str
    unit: str
    c_ref: float
    gains: tuple
    j_false: tuple
    j_detect: tuple
    points: int
    chosen: float

    @property
    def margins(self) -> tuple:
        """Estimated J^d(c) - J^f(c) per gain [residual unit]."""
        return tuple(d - f for f, d in zip(self.j_false, self.j_detect))

    def to_dict(self) -> dict:
        """JSON-safe form (non-finite values as None)."""
        def g(v):
            return float(v) if math.isfinite(v) else None
        return {"residual": self.residual, "signal": self.signal, "unit": self.unit, "c_ref": g(self.c_ref),
                "gains": [g(c) for c in self.gains], "j_false": [g(v) for v in self.j_false],
                "j_detect": [g(v) for v in self.j_detect], "points": self.points, "chosen": g(self.chosen)}


@dataclass(frozen=True, slots=True)
class AdaptiveThreshold:
    """``J_th,j(t) = J_0 + c theta_rho(t)`` for one residual and one measured signal.

    Attributes
    ----------
    residual, signal : str
        The residual r_j and the measured signal rho.
    c : float
        The gain [``c_unit``].
    c_unit : str
        Residual unit / signal unit.
    bounds : ResidualThreshold
        The bounds of ``theta_j - c theta_rho`` (residual ``"r1~u_mm"``):
        ``j_false`` = J^f(c), ``j_detect`` = J^d(c), ``threshold`` = J_0,
        the margin, the witnesses and the evidence of both bounds.
    curve : GainCurve
        The estimates the gain was chosen from.
    """

    residual: str
    signal: str
    c: float
    c_unit: str
    bounds: ResidualThreshold
    curve: GainCurve

    @property
    def feasible(self) -> bool:
        """J^f(c) < J^d(c): the adaptive threshold separates the scenarios."""
        return self.bounds.feasible

    def formula(self) -> str:
        """The threshold as flight code implements it.

        Returns
        -------
        str
            E.g. ``"J_th(t) = 0.0449 mm + 0.5 mm/mm * theta_s_mm(t)"``.
        """
        return (f"J_th(t) = {self.bounds.threshold:.4g} {self.bounds.unit} + {self.c:.4g} {self.c_unit} * "
                f"theta_{self.signal}(t)")

    def to_dict(self) -> dict:
        """JSON/YAML-safe form.

        Returns
        -------
        dict
            ``residual``, ``signal``, ``c``, ``c_unit``, ``j0``, ``feasible``,
            ``bounds`` (:meth:`ResidualThreshold.to_dict`) and ``choice``
            (:meth:`GainCurve.to_dict`).
        """
        return {"residual": self.residual, "signal": self.signal, "c": float(self.c), "c_unit": self.c_unit,
                "j0": self.bounds.to_dict()["threshold"], "feasible": self.feasible,
                "bounds": self.bounds.to_dict(), "choice": self.curve.to_dict()}

    @classmethod
    def from_dict(cls, d: dict) -> "AdaptiveThreshold":
        """Inverse of :meth:`to_dict`.

        Parameters
        ----------
        d : dict
            As :meth:`to_dict` writes it.

        Returns
        -------
        AdaptiveThreshold
        """
        ch = d["choice"]

        def f(v):
            return math.nan if v is None else float(v)
        curve = GainCurve(ch["residual"], ch["signal"], ch["unit"], f(ch["c_ref"]), tuple(map(f, ch["gains"])),
                          tuple(map(f, ch["j_false"])), tuple(map(f, ch["j_detect"])), int(ch["points"]),
                          f(ch["chosen"]))
        return cls(d["residual"], d["signal"], float(d["c"]), d["c_unit"],
                   ResidualThreshold.from_dict(f"{d['residual']}~{d['signal']}", d["bounds"]), curve)


@dataclass(frozen=True, slots=True)
class ScheduleEntry:
    """One row of a scheduled threshold: a value of the schedule's fields and its bounds.

    Attributes
    ----------
    key : tuple of (str, object)
        ``(field, value)`` of the schedule's fields, e.g. ``(("altitude_m", 300),)``.
    cells : tuple of str
        The operating-point cells with that value.
    bounds : ResidualThreshold
        J^f, J^d, J_th, margin and witnesses over those cells' families.
    """

    key: tuple
    cells: tuple
    bounds: ResidualThreshold

    def to_dict(self) -> dict:
        """JSON/YAML-safe form."""
        return {"key": {k: v for k, v in self.key}, "cells": list(self.cells), "bounds": self.bounds.to_dict()}

    @classmethod
    def from_dict(cls, name: str, d: dict) -> "ScheduleEntry":
        """Inverse of :meth:`to_dict`."""
        return cls(tuple(d["key"].items()), tuple(d["cells"]), ResidualThreshold.from_dict(name, d["bounds"]))


@dataclass(frozen=True, slots=True)
class ScheduledThreshold:
    """A residual's threshold scheduled over operating-point fields: one constant J_th per entry.

    Attributes
    ----------
    residual, unit : str
        The residual and its unit.
    over : tuple of str
        The fields the schedule is indexed by.
    entries : tuple of ScheduleEntry
        One per value of those fields.
    """

    residual: str
    unit: str
    over: tuple
    entries: tuple

    @property
    def feasible(self) -> bool:
        """Every entry has J^f < J^d."""
        return all(e.bounds.feasible for e in self.entries)

    def to_dict(self) -> dict:
        """JSON/YAML-safe form.

        Returns
        -------
        dict
            ``residual``, ``unit``, ``over``, ``feasible`` and ``entries``.
        """
        return {"residual": self.residual, "unit": self.unit, "over": list(self.over), "feasible": self.feasible,
                "entries": [e.to_dict() for e in self.entries]}

    @classmethod
    def from_dict(cls, d: dict) -> "ScheduledThreshold":
        """Inverse of :meth:`to_dict`.

        Parameters
        ----------
        d : dict
            As :meth:`to_dict` writes it.

        Returns
        -------
        ScheduledThreshold
        """
        return cls(d["residual"], d["unit"], tuple(d["over"]),
                   tuple(ScheduleEntry.from_dict(d["residual"], e) for e in d["entries"]))


#: The ``residual`` of an isolation time (eq. 19 names the fault).
ISOLATION = "isolation"


@dataclass(frozen=True, slots=True)
class DetectionTime:
    """The worst-case detection (or isolation) time of one fault, at the thresholds.

    Attributes
    ----------
    fault : str
        The fault (S-bar column).
    residual : str
        The residual that must detect it, or :data:`ISOLATION`.
    time_s : float
        Sup over the fault's searched scenarios of the time from the onset to
        the first ``theta_j >= J_th,j`` (to eq. 19 naming the fault) [s];
        ``inf``: a scenario does not detect (isolate) within the horizon.
    threshold : float
        J_th,j used, in the residual's unit (nan for an isolation time).
    witness : Witness
        The scenario attaining it (``value``: the time from the onset [s];
        ``time_s``: the first crossing's time in the run [s], nan if none).
    families : int
        Families of the fault searched.
    evaluations : int
        Points evaluated over all families and restarts (each under every
        search noise realization).
    converged : bool
        The best two restarts of every family agreed within the tolerance.
    spread : float
        Largest relative gap between the best two restarts of a family [-].
    early : int
        Crossings before the onset (false alarms at J_th), over the searched
        scenarios and the residuals that must detect the fault.
    method : str
        How it was found.
    note : str
        Why a time is what it is, where that is not plain (e.g. a residual
        the signature needs has no threshold, so eq. 19 never names the fault).
    """

    fault: str
    residual: str
    time_s: float
    threshold: float
    witness: Witness
    families: int
    evaluations: int
    converged: bool
    spread: float
    early: int
    method: str
    note: str = ""

    @property
    def detected(self) -> bool:
        """Every searched scenario detects (isolates) the fault within the horizon."""
        return math.isfinite(self.time_s)

    def words(self) -> str:
        """Say the time in one line, with its evidence and witness.

        Returns
        -------
        str
            ``fs1 by r1: at most 0.42 s after the onset (...)``, or ``... NOT within the horizon``.
        """
        what = "isolated" if self.residual == ISOLATION else f"by {self.residual}"
        head = (f"{self.fault} {what}: at most {self.time_s:.4g} s after the onset" if self.detected
                else f"{self.fault} {what}: NOT within the horizon")
        conv = "restarts agree" if self.converged else f"not converged (spread {self.spread:.2g})"
        early = f"; {self.early} crossings before the onset in the searched scenarios" if self.early else ""
        note = f"; {self.note}" if self.note else ""
        return f"{head} ({self.evaluations} points, {conv}{early}{note}); witness: {self.witness.words()}"

    def to_dict(self) -> dict:
        """Give the YAML/JSON-safe form.

        Returns
        -------
        dict
            ``fault``, ``residual``, ``time_s`` (inf when not detected), ``detected``,
            ``threshold``, ``covers``, ``evidence`` and ``witness``.
        """
        return {"fault": self.fault, "residual": self.residual, "time_s": float(self.time_s),
                "detected": self.detected, "threshold": float(self.threshold),
                "covers": "the searched points of the fault's families under the search's noise realizations",
                "evidence": {"method": self.method, "families": self.families, "evaluations": self.evaluations,
                             "converged": self.converged, "spread": float(self.spread),
                             "fired_before_onset": self.early},
                "witness": self.witness.to_dict(), **({"note": self.note} if self.note else {})}

    @classmethod
    def from_dict(cls, d: dict) -> "DetectionTime":
        """Rebuild a time from :meth:`to_dict`'s form.

        Parameters
        ----------
        d : dict
            As :meth:`to_dict` writes it.

        Returns
        -------
        DetectionTime
        """
        ev = d["evidence"]
        return cls(str(d["fault"]), str(d["residual"]), float(d["time_s"]), float(d["threshold"]),
                   Witness.from_dict(d["witness"]), int(ev["families"]), int(ev["evaluations"]),
                   bool(ev["converged"]), float(ev["spread"]), int(ev["fired_before_onset"]), str(ev["method"]),
                   str(d.get("note", "")))


@dataclass(frozen=True, slots=True)
class ThresholdSet:
    """Thresholds of a whole filter bank with their provenance.

    Attributes
    ----------
    residuals : tuple of ResidualThreshold
        One per residual, in bank order.
    faults : tuple of str
        Fault names (columns of ``designed``).
    designed : tuple of tuple of int
        The designed S-bar used.
    provenance : Provenance
        Campaign, model, versions, settings, evaluations, wall time.
    adaptive : tuple of AdaptiveThreshold
        Adaptive thresholds ``J_0 + c theta_rho(t)`` where the campaign
        asked for them (:mod:`wcopt.adaptive`), per residual and signal.
    scheduled : tuple of ScheduledThreshold
        Thresholds scheduled over operating-point fields, per residual
        (:mod:`wcopt.adaptive.schedule`), where the campaign asked for them.
    detection : tuple of DetectionTime
        Worst-case detection and isolation times at the constant thresholds
        (:mod:`wcopt.tuning.detection`), where the campaign asked for them.
    """

    residuals: tuple
    faults: tuple
    designed: tuple
    provenance: Provenance = field(default_factory=Provenance)
    adaptive: tuple = ()
    scheduled: tuple = ()
    detection: tuple = ()

    @property
    def thresholds(self) -> tuple:
        """J_th per residual (nan where none exists)."""
        return tuple(r.threshold for r in self.residuals)

    def residual(self, name: str) -> ResidualThreshold:
        """The entry of one residual by name.

        Parameters
        ----------
        name : str
            The residual's name, as the model declares it.

        Returns
        -------
        ResidualThreshold
            Its J^f, J^d, J_th, margin and witnesses.

        Raises
        ------
        KeyError
            No residual of that name.
        """
        for r in self.residuals:
            if r.residual == name:
                return r
        raise KeyError(f"no residual {name!r}; residuals are {[r.residual for r in self.residuals]}")

    @property
    def divergence(self):
        """Where the envelope diverged (:class:`wcopt.evidence.Divergence`; None in files written before)."""
        from wcopt.evidence import Divergence
        d = self.provenance.get("divergence") if isinstance(self.provenance, Mapping) else None
        return None if d is None else Divergence.from_dict(d)

    def verdict(self, residual: str) -> str:
        """In words: whether a constant, scheduled or adaptive threshold exists for a residual.

        Parameters
        ----------
        residual : str
            The residual's name.

        Returns
        -------
        str
            One line: the constant threshold, or what restores one where
            none exists (scheduling, adaptation on which signal, both or
            neither), with the witness that defeats the best adaptive try.
        """
        r = self.residual(residual)
        tried = [a for a in self.adaptive if a.residual == residual]
        sched = next((t for t in self.scheduled if t.residual == residual), None)
        if r.feasible:
            head = f"{residual}: constant threshold {r.threshold:.4g} {r.unit} (margin {r.margin:.4g})"
        else:
            head = f"{residual}: no constant threshold (J^f {r.j_false:.4g} >= J^d {r.j_detect:.4g} {r.unit})"
        parts = [head]
        if sched is not None:
            parts.append(self._schedule_words(sched))
        if tried:
            parts.append(self._adaptive_words(tried, r.unit))
        if not r.feasible and (sched is not None or tried):
            ways = [w for w, ok in (("scheduling", sched is not None and sched.feasible),
                                    ("adaptation", any(a.feasible for a in tried))) if ok]
            parts.append("restored by " + " and by ".join(ways) if ways else "neither restores it")
        return "; ".join(parts)

    @staticmethod
    def _schedule_words(sched) -> str:
        """What the schedule gives a residual, in words."""
        over = ", ".join(sched.over)
        if sched.feasible:
            worst = min(sched.entries, key=lambda e: e.bounds.margin)
            return (f"scheduled over {over}: every entry has a threshold (smallest margin {worst.bounds.margin:.4g} "
                    f"{sched.unit} at {', '.join(f'{k} {v}' for k, v in worst.key)})")
        bad = [e for e in sched.entries if not e.bounds.feasible]
        return (f"scheduled over {over}: no threshold at " + ", ".join(
            f"{'/'.join(map(str, (v for _, v in e.key)))} (J^f {e.bounds.j_false:.4g} >= J^d {e.bounds.j_detect:.4g})"
            for e in bad))

    @staticmethod
    def _adaptive_words(tried, unit: str) -> str:
        """What the best adaptive try gives a residual, in words."""
        best = max(tried, key=lambda a: a.bounds.margin)
        if best.feasible:
            return (f"adaptive on {best.signal}: {best.formula()}, J^f(c) {best.bounds.j_false:.4g}, "
                    f"J^d(c) {best.bounds.j_detect:.4g}, margin {best.bounds.margin:.4g} {unit}")
        w = best.bounds.witness_detect or best.bounds.witness_false
        return (f"adaptive: none of {', '.join(a.signal for a in tried)} suffices (the best, {best.signal} at "
                f"c = {best.c:.4g} {best.c_unit}, leaves margin {best.bounds.margin:.4g} {unit}; defeated by "
                f"{w.description})")

    @property
    def treated(self) -> tuple:
        """Names of the residuals with a scheduled or an adaptive threshold, in bank order (each once)."""
        names = {a.residual for a in self.adaptive} | {t.residual for t in self.scheduled}
        return tuple(r.residual for r in self.residuals if r.residual in names)

    @property
    def all_covered(self) -> bool:
        """True when every residual has a threshold: constant, or a feasible scheduled or adaptive one."""
        covered = {a.residual for a in self.adaptive if a.feasible} | {t.residual for t in self.scheduled
                                                                        if t.feasible}
        return all(r.feasible or r.residual in covered for r in self.residuals)

    @property
    def all_feasible(self) -> bool:
        """True when every residual has a threshold."""
        return all(r.feasible for r in self.residuals)

    def __repr__(self) -> str:
        campaign = self.provenance.get("campaign") if isinstance(self.provenance, Mapping) else None
        name = campaign.get("name") if isinstance(campaign, dict) else None
        names = ", ".join(r.residual for r in self.residuals)
        n_ok = sum(r.feasible for r in self.residuals)
        return (f"<ThresholdSet{f' {name!r}' if name else ''}: {len(self.residuals)} residuals ({names}), "
                f"{len(self.faults)} faults, {n_ok}/{len(self.residuals)} feasible>")

    def to_dict(self) -> dict:
        """The ``thresholds.yaml`` document of this set, as plain data.

        Infinite bounds stay ``float('inf')`` (YAML ``.inf``); pass the tree
        through :func:`wcopt.export.strict_json` for ``allow_nan=False`` JSON.

        Returns
        -------
        dict
            ``schema_version`` (:data:`SCHEMA_VERSION`), ``kind``
            (``"wcopt-thresholds"``), ``wcopt_version``, ``provenance`` (a
            copy), ``faults`` (list of str), ``designed_matrix`` (list of
            lists of int, shape ``(n_residuals, n_faults)``) and
            ``residuals`` (residual name -> :meth:`ResidualThreshold.to_dict`,
            in bank order).

        Examples
        --------
        >>> w = Witness("nominal", Scenario((), 1, 20.0, (5.0, 15.0)), 0.5, 1.0)
        >>> ts = synthesize_thresholds(["r1"], ["mm"], [w], [None], ["f1"], [[0]])
        >>> tree = ts.to_dict()
        >>> tree["kind"], tree["designed_matrix"], tree["residuals"]["r1"]["j_false"]
        ('wcopt-thresholds', [[0]], 0.5)
        >>> ThresholdSet.from_dict(tree) == ts
        True
        """
        return {
            "schema_version": ADAPTIVE_SCHEMA_VERSION if self.adaptive or self.scheduled else SCHEMA_VERSION,
            "kind": _KIND,
            "wcopt_version": __version__,
            "provenance": Provenance.from_dict(self.provenance).to_dict(),
            "faults": list(self.faults),
            "designed_matrix": [list(r) for r in self.designed],
            "residuals": {r.residual: r.to_dict() for r in self.residuals},
            **({"adaptive": [a.to_dict() for a in self.adaptive]} if self.adaptive else {}),
            **({"scheduled": [t.to_dict() for t in self.scheduled]} if self.scheduled else {}),
            **({"detection_time": [t.to_dict() for t in self.detection]} if self.detection else {}),
        }

    @classmethod
    def from_dict(cls, d: dict, source: str = "thresholds") -> "ThresholdSet":
        """Rebuild a set from :meth:`to_dict` output or a YAML file.

        Parameters
        ----------
        d : dict
            A tree as written by :meth:`to_dict` (e.g. ``yaml.safe_load`` of
            a ``thresholds.yaml``).
        source : str, optional
            Name of where ``d`` came from, used in error messages.

        Returns
        -------
        ThresholdSet
            With ``residuals``, ``faults``, ``designed`` and ``provenance``
            as written.

        Raises
        ------
        SpecError
            If ``d`` is not a wcopt thresholds tree, has another
            ``schema_version`` or a malformed entry.
        """
        if not isinstance(d, dict) or d.get("kind") != _KIND:
            raise SpecError(f"{source}: not a wcopt thresholds file (kind: {_KIND} missing)")
        if d.get("schema_version") not in _READABLE:
            raise SpecError(f"{source}: schema_version {d.get('schema_version')!r} is not supported "
                            f"(this wcopt reads {', '.join(map(str, _READABLE))})")
        try:
            res = tuple(ResidualThreshold.from_dict(k, v) for k, v in d["residuals"].items())
            adaptive = tuple(AdaptiveThreshold.from_dict(a) for a in d.get("adaptive") or ())
            sched = tuple(ScheduledThreshold.from_dict(t) for t in d.get("scheduled") or ())
            times = tuple(DetectionTime.from_dict(t) for t in d.get("detection_time") or ())
            return cls(res, tuple(d["faults"]), tuple(tuple(r) for r in d["designed_matrix"]),
                       Provenance.from_dict(d.get("provenance") or {}), adaptive, sched, times)
        except (KeyError, TypeError, ValueError) as exc:
            raise SpecError(f"{source}: malformed thresholds file: {type(exc).__name__}: {exc}") from None

    def to_dataframe(self):
        """One row per residual as a pandas DataFrame.

        Requires pandas (``pip install pandas``); wcopt does not depend on it.

        Returns
        -------
        pandas.DataFrame
            Index ``residual`` (bank order); columns ``unit`` (str),
            ``j_false``, ``j_detect``, ``threshold``, ``margin`` (float, in
            the residual's unit; ``j_detect`` inf without a fault to detect,
            ``threshold`` nan when none exists), ``feasible`` (bool) and
            ``note`` (str).

        Raises
        ------
        ImportError
            If pandas is not installed.
        """
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("ThresholdSet.to_dataframe needs pandas: pip install pandas") from None
        rows = [(r.unit, float(r.j_false), float(r.j_detect), float(r.threshold), float(r.margin),
                 bool(r.feasible), r.note) for r in self.residuals]
        index = pd.Index([r.residual for r in self.residuals], name="residual")
        return pd.DataFrame(rows, index=index, columns=list(_TABLE_COLUMNS))

    def _repr_html_(self) -> str:
        """Small self-contained HTML table for Jupyter."""
        e = html.escape

        def g(x) -> str:
            return "-" if x is None or math.isnan(x) else f"{x:.4g}"

        cell = 'style="border:1px solid #ccc;padding:.2em .5em;text-align:{}"'
        left, right = cell.format("left"), cell.format("right")
        head = "".join(f"<th {left if i < 2 else right}>{e(h)}</th>"
                       for i, h in enumerate(("residual", "unit", "J^f", "J^d", "J_th", "margin", "feasible")))
        body = []
        for r in self.residuals:
            ok = ('<span style="color:#070">yes</span>' if r.feasible
                  else '<span style="color:#b00;font-weight:bold">NO</span>')
            nums = "".join(f"<td {right}>{e(g(v))}</td>" for v in (r.j_false, r.j_detect, r.threshold, r.margin))
            body.append(f"<tr><td {left}>{e(r.residual)}</td><td {left}>{e(r.unit)}</td>{nums}"
                        f"<td {right}>{ok}</td></tr>")
        n_ok = sum(r.feasible for r in self.residuals)
        caption = (f"ThresholdSet: {len(self.residuals)} residuals, {len(self.faults)} faults, "
                   f"{n_ok}/{len(self.residuals)} feasible")
        return (f'<table style="border-collapse:collapse"><caption style="text-align:left">{e(caption)}'
                f"</caption><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>")


def place_threshold(j_false: float, j_detect: float, policy: str = "midpoint",
                    factor: float = 1.2) -> tuple[float, str]:
    """Place J_th in ``(j_false, j_detect]``.

    Parameters
    ----------
    j_false, j_detect : float
        The bounds (``j_detect`` may be inf).
    policy : {"midpoint", "safety_factor"}
        ``midpoint``: ``(j_false + j_detect)/2``; ``safety_factor``:
        ``factor * j_false``, capped at ``j_detect``. With ``j_detect = inf``
        both use the safety factor.
    factor : float
        Safety factor (> 1).

    Returns
    -------
    threshold : float
        nan when ``j_detect <= j_false``.
    note : str
        How it was placed.

    Examples
    --------
    >>> place_threshold(0.2, 1.0)
    (0.6, 'midpoint of (J^f, J^d]')
    """
    if not j_false < j_detect:
        return math.nan, "infeasible: J^d <= J^f, no threshold separates them"
    if math.isinf(j_detect):
        th = factor * j_false if j_false > 0 else 1e-12
        return th, f"no fault to detect: J_th = {factor:g} x J^f"
    if policy == "midpoint":
        return 0.5 * (j_false + j_detect), "midpoint of (J^f, J^d]"
    th = factor * j_false
    if not th > j_false:  # J^f <= 0: a factor cannot lift it, use the midpoint
        return 0.5 * (j_false + j_detect), "J^f <= 0: midpoint of (J^f, J^d]"
    if th > j_detect:
        return j_detect, f"{factor:g} x J^f exceeds J^d: capped at J^d"
    return th, f"J_th = {factor:g} x J^f"


def synthesize_thresholds(residuals: Sequence[str], units: Sequence[str], false_bounds, detect_bounds,
                          faults, designed, policy: str = "midpoint", factor: float = 1.2,
                          provenance: Mapping | None = None, evidence=None) -> ThresholdSet:
    """Assemble a :class:`ThresholdSet` from bounds and their witnesses.

    Parameters
    ----------
    residuals, units : sequence of str
        Residual names and units.
    false_bounds : sequence of Witness
        The J^f witness of each residual (its ``value`` is J^f).
    detect_bounds : sequence of Witness or None
        The J^d witness of each residual (None: no fault to detect).
    faults : sequence of str
        Fault names.
    designed : array_like
        S-bar.
    policy, factor
        See :func:`place_threshold`.
    provenance : Provenance or mapping, optional
        Stored as is.
    evidence : sequence of (BoundEvidence, BoundEvidence or None), optional
        What stands behind J^f and J^d of each residual.

    Returns
    -------
    ThresholdSet
    """
    out = []
    evidence = evidence if evidence is not None else [(None, None)] * len(residuals)
    for name, unit, wf, wd, (ef, ed) in zip(residuals, units, false_bounds, detect_bounds, evidence):
        jf = wf.value
        jd = wd.value if wd is not None else math.inf
        th, note = place_threshold(jf, jd, policy, factor)
        feasible = jf < jd
        if not feasible:
            note = (f"infeasible: J^d = {jd:.4g} ({wd.words() if wd else 'no fault to detect'}) <= "
                    f"J^f = {jf:.4g} ({wf.words()})")
        out.append(ResidualThreshold(name, unit, jf, jd, th, jd - jf, feasible, wf, wd, note, ef,
                                     ed if wd is not None else None))
    return ThresholdSet(tuple(out), tuple(faults), tuple(tuple(int(v) for v in row) for row in designed),
                        Provenance.from_dict(provenance or {}))
