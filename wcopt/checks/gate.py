"""CI gate on margins: compare a new ``thresholds.yaml`` against a baseline.

For every residual (matched by name) the margin ``J^d - J^f`` of NEW is
compared with that of OLD, and so is every adaptive threshold (by its column,
``r1~q_rad_s``) and every entry of a scheduled one (``r1@altitude_m=300``). A residual *regresses* when

* its margin shrank by more than the tolerance: ``old - new > tol``
  (absolute, in the residual's unit) or ``old - new > tol * |old|``
  (relative);
* it was feasible in OLD and is infeasible in NEW (whatever the tolerance);
* it is in OLD and missing from NEW;
* with ``require_converged``, the search behind a bound of NEW did not
  converge (``UNCONVERGED``), or NEW records no convergence (schema 1).

The gate fails closed. A margin that is undefined (``null``, NaN) or
non-finite on either side fails, except +inf with no fault to detect
(``j_detect`` inf, ``j_false`` finite); two such infinite margins compare
as equal, and a margin that goes from infinite to finite has shrunk without
bound and regresses (a relative tolerance of an infinite margin is taken as
zero). A margin that grew by more than the tolerance is ``improved``;
otherwise ``ok``.

The files themselves must match (:data:`CHANGES`): the same residuals
(a residual only in NEW, or an empty file, fails), units, campaign (hash,
faults, designed matrix) and model (hash). Each difference fails the gate
unless the user allows that kind of change (``--allow campaign`` ...), in
which case it is a warning; the JUnit XML names each failing check.

Everything here is a pure function of two :class:`ThresholdSet`; only
:func:`load_thresholds` touches the file system.
"""

from __future__ import annotations

import dataclasses
import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Optional


from wcopt.errors import SpecError
from wcopt.files.export import json_number, read_thresholds
from wcopt.checks.times import check_time_tolerance, compare_times
from wcopt.thresholds import ThresholdSet

__all__ = ["STATUSES", "CHANGES", "GateEntry", "GateReport", "compared_bounds", "compare_thresholds", "format_gate",
           "junit_xml",
           "load_thresholds", "check_tolerance", "check_allowed"]

#: Kinds of difference between the two files that fail the gate unless allowed.
CHANGES = ("campaign", "model", "units", "residuals")

#: The status of a residual in a gate report.
STATUSES = ("ok", "REGRESSED", "improved", "new", "missing", "UNCONVERGED")


def _g(x: Optional[float]) -> str:
    if x is None or math.isnan(x):
        return "-"
    return f"{x:.4g}"


@dataclass(frozen=True, slots=True)
class GateEntry:
    """The comparison of one residual.

    Attributes
    ----------
    name : str
        Residual name.
    unit : str
        Its unit (NEW's, or OLD's when missing from NEW).
    old_margin, new_margin : float or None
        Margins ``J^d - J^f``; None when the residual is absent from that file
        (nan when the file has ``margin: null``).
    change : float or None
        ``new_margin - old_margin`` (0 when both are the same infinity);
        None when one side is absent or undefined.
    old_feasible, new_feasible : bool or None
        Feasibility flags; None when absent.
    allowed : float or None
        The shrink allowed, in the residual's unit (the tolerance, or the
        tolerance times ``|old_margin|`` when relative); None when there is
        no old margin.
    status : str
        One of :data:`STATUSES`.
    reason : str
        Why, in words (empty when ``ok`` within tolerance).
    """

    name: str
    unit: str
    old_margin: Optional[float]
    new_margin: Optional[float]
    change: Optional[float]
    old_feasible: Optional[bool]
    new_feasible: Optional[bool]
    allowed: Optional[float]
    status: str
    reason: str

    @property
    def regressed(self) -> bool:
        """True when this residual fails the gate."""
        return self.status in ("REGRESSED", "missing", "UNCONVERGED")

    def to_dict(self) -> dict:
        """Strict-JSON-safe form (infinities as ``"inf"``, undefined as None)."""
        return {"name": self.name, "unit": self.unit, "old_margin": json_number(self.old_margin),
                "new_margin": json_number(self.new_margin), "change": json_number(self.change),
                "old_feasible": self.old_feasible, "new_feasible": self.new_feasible,
                "allowed": json_number(self.allowed), "status": self.status, "regressed": self.regressed,
                "reason": self.reason}


@dataclass(frozen=True, slots=True)
class GateReport:
    """The result of :func:`compare_thresholds`.

    Attributes
    ----------
    entries : tuple of GateEntry
        OLD's residuals in OLD's order, then those only in NEW.
    tolerance : float
        As given.
    relative : bool
        Whether the tolerance is a fraction of ``|old margin|``.
    warnings : tuple of str
        Differences between the files that the user allowed.
    failures : tuple of (str, str)
        ``(kind, text)`` of each difference between the files that fails the
        gate (kind: one of :data:`CHANGES`).
    times : tuple of TimeEntry
        The worst-case detection and isolation times compared
        (:mod:`wcopt.checks.times`; none when NEW has none).
    """

    entries: tuple
    tolerance: float
    relative: bool
    warnings: tuple = ()
    failures: tuple = ()
    times: tuple = ()

    @property
    def regressions(self) -> int:
        """Number of failures: residuals and times that fail the gate, and differences between the files."""
        return sum(e.regressed for e in self.entries) + len(self.failures) + sum(t.regressed for t in self.times)

    @property
    def regressed(self) -> tuple:
        """Names of the residuals and times that fail the gate."""
        return tuple(e.name for e in self.entries if e.regressed) + tuple(t.name for t in self.times if t.regressed)

    @property
    def passed(self) -> bool:
        """True when no residual fails the gate."""
        return self.regressions == 0

    def entry(self, name: str) -> GateEntry:
        """The entry of one residual by name."""
        for e in self.entries:
            if e.name == name:
                return e
        raise KeyError(f"no residual {name!r} in the gate report")

    def to_dict(self) -> dict:
        """Strict-JSON-safe form: ``passed``, ``regressions``, ``warnings``, ``residuals``..."""
        return {"passed": self.passed, "regressions": self.regressions, "regressed": list(self.regressed),
                "tolerance": self.tolerance, "relative": self.relative, "warnings": list(self.warnings),
                "failures": [{"kind": k, "reason": t} for k, t in self.failures],
                "residuals": [e.to_dict() for e in self.entries],
                "detection_times": [t.to_dict() for t in self.times]}


def check_tolerance(tolerance) -> float:
    """The tolerance as a finite float >= 0, or :class:`SpecError`."""
    try:
        tol = float(tolerance)
    except (TypeError, ValueError):
        raise SpecError(f"--tolerance {tolerance!r}: expected a number >= 0") from None
    if not math.isfinite(tol) or tol < 0:
        raise SpecError(f"--tolerance {tolerance!r}: must be a finite number >= 0")
    return tol


def _tol_text(allowed: float, tolerance: float, relative: bool, unit: str) -> str:
    if relative:
        return f"tolerance {tolerance:g} x |old| = {allowed:.4g} {unit}"
    return f"tolerance {allowed:.4g} {unit}"


def _margin_problem(r) -> str:
    """Why a residual's margin cannot be compared ("" when it can): fail closed on anything not finite."""
    m, jf, jd = r.margin, r.j_false, r.j_detect
    if math.isnan(m) or math.isnan(jf) or math.isnan(jd):
        return "is not a number"
    if jf < 0 or jd < 0:
        return "comes from a negative J^f or J^d (theta is never negative)"
    no_fault = r.witness_detect is None      # J^d = inf only when no scenario had a fault to detect
    if math.isinf(m) and not (m > 0 and math.isinf(jd) and jd > 0 and math.isfinite(jf) and no_fault):
        return "is infinite although a fault is to be detected (or J^f is not finite)"
    if not math.isclose(m, jd - jf, rel_tol=1e-9, abs_tol=1e-12) and math.isfinite(m):
        return f"does not equal J^d - J^f = {_g(jd - jf)}"
    if bool(r.feasible) != (jf < jd):
        return f"contradicts feasible: {str(r.feasible).lower()}"
    return ""


def _compare_one(name, old, new, tolerance: float, relative: bool) -> GateEntry:
    if new is None:
        return GateEntry(name, old.unit, old.margin, None, None, old.feasible, None, None, "missing",
                         "in the baseline, missing from the new file")
    if old is None:
        return GateEntry(name, new.unit, None, new.margin, None, None, new.feasible, None, "new",
                         "not in the baseline")
    om, nm, unit = old.margin, new.margin, new.unit
    bad = [f"{which} margin {_g(m) if not math.isnan(m) else 'undefined (null)'} {why}"
           for which, m, r in (("new", nm, new), ("baseline", om, old)) for why in [_margin_problem(r)] if why]
    if bad:
        return GateEntry(name, unit, om, nm, None, old.feasible, new.feasible, None, "REGRESSED", "; ".join(bad))
    if om == nm:  # includes inf == inf: equal, whatever the tolerance
        change = 0.0
    else:
        change = nm - om
    if relative:
        allowed = tolerance * abs(om) if math.isfinite(om) else 0.0
    else:
        allowed = tolerance
    shrink = -change
    tol = _tol_text(allowed, tolerance, relative, unit)
    if old.feasible and not new.feasible:
        status = "REGRESSED"
        reason = f"became infeasible (margin {_g(om)} -> {_g(nm)} {unit})"
    elif shrink > allowed:
        status = "REGRESSED"
        reason = f"margin shrank by {_g(shrink)} {unit} > {tol}"
    elif new.feasible and not old.feasible:
        status, reason = "improved", "became feasible"
    elif change > allowed:
        status, reason = "improved", f"margin grew by {_g(change)} {unit}"
    else:
        status = "ok"
        reason = "" if change == 0 else f"change {_g(change)} {unit} within {tol}"
    return GateEntry(name, unit, om, nm, change, old.feasible, new.feasible, allowed, status, reason)


def _hash(ts: ThresholdSet, what: str):
    return (ts.provenance.get(what) or {}).get("sha256")


def _differences(new: ThresholdSet, old: ThresholdSet) -> list:
    """``(kind, text)`` of every difference between the two files (kinds: :data:`CHANGES`)."""
    out = []
    for what in ("campaign", "model"):
        hn, ho = _hash(new, what), _hash(old, what)
        if hn is None or ho is None:       # nothing to compare is not a match: fail closed
            out.append((what, f"no {what} hash in {'the new file' if hn is None else 'the baseline'}: "
                              f"cannot tell whether the margins come from the same {what}"))
        elif hn != ho:
            out.append((what, f"{what} hashes differ (baseline {str(ho)[:12] if ho else 'none'}, "
                              f"new {str(hn)[:12] if hn else 'none'}): margins come from different {what}s"))
    if tuple(new.faults) != tuple(old.faults):
        out.append(("campaign", f"fault lists differ (baseline {list(old.faults)}, new {list(new.faults)})"))
    dn, do = tuple(tuple(r) for r in new.designed), tuple(tuple(r) for r in old.designed)
    names_n, names_o = [r.residual for r in new.residuals], [r.residual for r in old.residuals]
    if dn != do:
        rows = ([names_n[i] for i in range(len(dn)) if dn[i] != do[i]]
                if len(dn) == len(do) == len(names_n) and names_n == names_o else [])
        out.append(("campaign", "designed matrices differ" + (f" (rows {', '.join(rows)})" if rows else "")))
    if not names_n or not names_o:
        out.append(("residuals", f"{'the new file' if not names_n else 'the baseline'} has no residual"))
    elif set(names_n) != set(names_o):
        out.append(("residuals", f"residual sets differ (baseline {names_o}, new {names_n})"))
    by_new = {r.residual: r for r in new.residuals}
    for r in old.residuals:
        if r.residual in by_new and by_new[r.residual].unit != r.unit:
            out.append(("units", f"{r.residual}: unit changed from {r.unit!r} to {by_new[r.residual].unit!r}"))
    return out


def _unconverged(entry: GateEntry, r) -> GateEntry:
    """``entry`` failed as UNCONVERGED when a bound of the new residual ``r`` did not converge."""
    if r is None or entry.regressed:
        return entry
    state = r.converged()
    if state is True:
        return entry
    if state is None:
        why = "no convergence record (a schema-1 file)"
    else:
        why = "; ".join(f"{side} not converged: {e.convergence.reason}" for side, e in
                        (("J^f", r.evidence_false), ("J^d", r.evidence_detect))
                        if e is not None and not e.convergence.converged)
    return dataclasses.replace(entry, status="UNCONVERGED", reason=why)


def check_allowed(allow) -> frozenset:
    """The kinds of change a user allows, checked against :data:`CHANGES`."""
    allowed = frozenset(a.strip() for item in (allow or ()) for a in str(item).split(",") if a.strip())
    unknown = sorted(allowed - set(CHANGES))
    if unknown:
        raise SpecError(f"--allow {', '.join(unknown)}: use one of {', '.join(CHANGES)}")
    return allowed


def compared_bounds(ts: ThresholdSet) -> dict:
    """Every bound pair the gate compares, by name: the residuals, then their adaptive and scheduled thresholds.

    An adaptive threshold is named by its column (``"r1~q_rad_s"``, the
    bounds of theta_j - c theta_rho at its gain), a schedule's entry by its
    residual and key (``"r1@altitude_m=300"``).
    """
    out = {r.residual: r for r in ts.residuals}
    out.update({a.bounds.residual: a.bounds for a in ts.adaptive})
    out.update({f"{t.residual}@{','.join(f'{k}={v}' for k, v in e.key)}": e.bounds for t in ts.scheduled
                for e in t.entries})
    return out


def compare_thresholds(new: ThresholdSet, old: ThresholdSet, tolerance: float = 0.0,
                       relative: bool = False, require_converged: bool = False, allow=(),
                       time_tolerance: float = 0.0) -> GateReport:
    """Compare the margins of NEW against the baseline OLD, per residual name.

    Parameters
    ----------
    new, old : ThresholdSet
        The candidate and the baseline.
    tolerance : float
        Allowed shrink of a margin: in the residual's unit, or (``relative``)
        as a fraction of ``|old margin|``. Finite and >= 0.
    relative : bool
        Interpret ``tolerance`` as a fraction.
    require_converged : bool
        Fail a residual of NEW whose J^f or J^d search did not converge.
    allow : iterable of str
        Kinds of difference between the files (:data:`CHANGES`) that only warn.
    time_tolerance : float
        Growth allowed of a worst-case detection or isolation time [s]
        (:func:`wcopt.checks.times.compare_times`).

    Returns
    -------
    GateReport
        One comparison per residual, the differences between the files,
        and whether the gate passes.

    Raises
    ------
    SpecError
        On a negative or non-finite tolerance.
    """
    tol = check_tolerance(tolerance)
    if relative and tol >= 1:
        raise SpecError(f"--tolerance {tolerance!r} --relative: must be < 1 (a margin may not shrink to nothing)")
    by_new, by_old = compared_bounds(new), compared_bounds(old)
    entries = [_compare_one(name, r, by_new.get(name), tol, bool(relative)) for name, r in by_old.items()]
    entries += [_compare_one(name, None, r, tol, bool(relative)) for name, r in by_new.items() if name not in by_old]
    if require_converged:
        entries = [_unconverged(e, by_new.get(e.name)) for e in entries]
    allowed = check_allowed(allow)
    diffs = _differences(new, old)
    warnings = tuple(f"{text} (allowed: --allow {kind})" for kind, text in diffs if kind in allowed)
    failures = tuple((kind, text) for kind, text in diffs if kind not in allowed)
    if "residuals" in allowed:      # an allowed new residual is reported, not failed
        entries = [dataclasses.replace(e, reason=e.reason + " (allowed)") if e.status == "new" else e
                   for e in entries]
    times = compare_times(new, old, check_time_tolerance(time_tolerance))
    return GateReport(tuple(entries), tol, bool(relative), warnings, failures, times)


def _verdict(report: GateReport) -> str:
    n = len(report.entries)
    if report.passed:
        return f"gate: PASSED, {n} residual(s) compared, no margin regression"
    what = list(report.regressed) + [f"{k} changed" for k, _ in report.failures]
    return f"gate: FAILED, {report.regressions} failure(s) in {n} residual(s): {', '.join(what)}"


def format_gate(report: GateReport) -> str:
    """Warnings, a table per residual and a verdict line, as text."""
    lines = [f"warning: {w}" for w in report.warnings]
    lines += [f"FAILED: {t} (pass --allow {k} if this change is intended)" for k, t in report.failures]
    tol = (f"tolerance {report.tolerance:g} x |old margin|" if report.relative
           else f"tolerance {report.tolerance:g} (residual's unit)")
    lines.append(f"margins J^d - J^f, new vs baseline, {tol}")
    lines.append(f"{'residual':8} {'unit':5} {'old margin':>11} {'new margin':>11} {'change':>11}  status")
    for e in report.entries:
        change = "-" if e.change is None else f"{e.change:+.4g}"
        line = (f"{e.name:8} {e.unit:5} {_g(e.old_margin):>11} {_g(e.new_margin):>11} {change:>11}  {e.status}")
        if e.reason:
            line += f"  ({e.reason})"
        lines.append(line)
    lines += _time_lines(report)
    lines.append(_verdict(report))
    return "\n".join(lines) + "\n"


def _time_lines(report: GateReport) -> list[str]:
    """The table of worst-case times (none: nothing)."""
    if not report.times:
        return []
    lines = [f"worst-case detection times [s], new vs baseline, tolerance {report.times[0].allowed_s:g} s",
             f"{'time':22} {'old':>8} {'new':>8}  status"]
    for t in report.times:
        lines.append(f"{t.name:22} {_g(t.old_s):>8} {_g(t.new_s):>8}  {t.status}" + (f"  ({t.reason})" if t.reason else ""))
    return lines


_XML_BAD = re.compile("[^\u0009\u000a\u000d\u0020-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")


def _x(s: str) -> str:
    """Drop characters XML 1.0 cannot carry (ElementTree would write them as is)."""
    return _XML_BAD.sub("?", str(s))


def junit_xml(report: GateReport, time_s: float = 0.0) -> str:
    """JUnit XML of a gate report: one ``<testsuite name="wcopt.gate">``.

    One ``<testcase classname="wcopt.gate" name="margin.<residual>">`` per
    residual; a failing one carries ``<failure message=... type=...>`` with
    the old and new margins and the tolerance. Warnings go to the suite's
    ``<system-out>``. Only the standard elements and attributes are used,
    wrapped in ``<testsuites>``.

    Parameters
    ----------
    report : GateReport
    time_s : float
        Wall time to record [s] (the gate's own; testcases get 0).
    """
    n, f = len(report.entries) + len(report.failures) + len(report.times), report.regressions
    t = f"{max(float(time_s), 0.0):.3f}"
    root = ET.Element("testsuites", {"name": "wcopt", "tests": str(n), "failures": str(f), "errors": "0",
                                     "time": t})
    suite = ET.SubElement(root, "testsuite", {"name": "wcopt.gate", "tests": str(n), "failures": str(f),
                                              "errors": "0", "skipped": "0", "time": t})
    props = ET.SubElement(suite, "properties")
    ET.SubElement(props, "property", {"name": "tolerance", "value": repr(report.tolerance)})
    ET.SubElement(props, "property", {"name": "relative", "value": str(report.relative).lower()})
    for e in report.entries:
        case = ET.SubElement(suite, "testcase", {"classname": "wcopt.gate", "name": _x(f"margin.{e.name}"),
                                                 "time": "0.000"})
        if e.regressed:
            kind = "wcopt.Unconverged" if e.status == "UNCONVERGED" else "wcopt.MarginRegression"
            if e.status == "missing":
                msg = f"{e.name}: missing from the new file (old margin {_g(e.old_margin)} {e.unit})"
            elif e.status == "UNCONVERGED":
                msg = f"{e.name}: {e.reason}"
            else:
                msg = f"{e.name}: margin {_g(e.old_margin)} -> {_g(e.new_margin)} {e.unit}"
                if e.change is not None:
                    msg += f" (change {e.change:+.4g})"
                if e.allowed is not None:
                    msg += f", {_tol_text(e.allowed, report.tolerance, report.relative, e.unit)}"
                if e.old_feasible and not e.new_feasible:
                    msg += "; became infeasible"
                elif e.change is None:
                    msg += f"; {e.reason}"
            fail = ET.SubElement(case, "failure", {"message": _x(msg), "type": kind})
            fail.text = _x(f"residual {e.name} [{e.unit}]\n"
                           f"old margin: {e.old_margin!r} (feasible: {e.old_feasible})\n"
                           f"new margin: {e.new_margin!r} (feasible: {e.new_feasible})\n"
                           f"allowed shrink: {e.allowed!r}\nstatus: {e.status}\n")
        elif e.reason:
            ET.SubElement(case, "system-out").text = _x(f"{e.status}: {e.reason}")
    for tm in report.times:
        case = ET.SubElement(suite, "testcase", {"classname": "wcopt.gate", "name": _x(f"time.{tm.name}"),
                                                 "time": "0.000"})
        if tm.regressed:
            ET.SubElement(case, "failure", {"message": _x(f"{tm.name}: {_g(tm.old_s)} -> {_g(tm.new_s)} s "
                                                          f"({tm.reason})"), "type": "wcopt.TimeRegression"})
    for kind, text in report.failures:     # differences between the files, one testcase each
        case = ET.SubElement(suite, "testcase", {"classname": "wcopt.gate", "name": f"files.{kind}",
                                                 "time": "0.000"})
        fail = ET.SubElement(case, "failure", {"message": _x(text), "type": "wcopt.FilesDiffer"})
        fail.text = _x(f"{text}\npass --allow {kind} to the gate if this change is intended\n")
    out = [f"warning: {w}" for w in report.warnings] + [_verdict(report)]
    ET.SubElement(suite, "system-out").text = _x("\n".join(out))
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"


def load_thresholds(path) -> ThresholdSet:
    """Read a ``thresholds.yaml`` for the gate (see :func:`wcopt.export.read_thresholds`).

    The ``thresholds.yaml`` of a run folder (a store or a ``run.json``
    beside it, a CI artefact) must belong to that folder's run
    (:func:`wcopt.runrecord.check_in_folder`): a file copied in from another
    run, or edited, would otherwise pass the gate as this run's result.
    """
    from wcopt.files.runrecord import check_in_folder
    check_in_folder(path)
    return read_thresholds(path)
