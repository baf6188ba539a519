"""Phase 4: reference signature rows (the bank's, a paper's) compared with the AFSM."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wcopt.errors import ModelError
from wcopt.linear.signatures.achievable import AFSM
from wcopt.linear.signatures.algebra import _fmt, _json_row

__all__ = ["ReferenceEntry", "ReferenceComparison", "compare_with_reference"]


@dataclass(frozen=True, slots=True)
class ReferenceEntry:
    """Status of one reference row against the AFSM.

    Attributes
    ----------
    row : tuple of int
        The reference row.
    status : str
        ``"strongest"``, ``"weakening"`` or ``"not achievable"``.
    strongest : tuple of int
        The strongest achievable row with the same zero set (``()`` if the
        zero set is not achievable).
    reason : str
        One-line explanation.
    generator : str
        A certified generator attaining the row (``""`` if not achievable).
    """

    row: tuple[int, ...]
    status: str
    strongest: tuple[int, ...]
    reason: str
    generator: str

    def to_dict(self) -> dict:
        """JSON-safe dictionary."""
        return {"row": _json_row(self.row), "status": self.status, "strongest": _json_row(self.strongest),
                "reason": self.reason, "generator": self.generator}


@dataclass(frozen=True, slots=True)
class ReferenceComparison:
    """A reference signature matrix compared with the computed AFSM.

    Attributes
    ----------
    label : str
        Name of the reference, e.g. ``"eq. (12)"``.
    entries : tuple of ReferenceEntry
        One per reference row, in order.
    missing_strongest : tuple of tuple of int
        Strongest AFSM rows the reference does not contain.
    """

    label: str
    entries: tuple[ReferenceEntry, ...]
    missing_strongest: tuple[tuple[int, ...], ...]

    def to_dict(self) -> dict:
        """JSON-safe dictionary."""
        return {"label": self.label, "entries": [e.to_dict() for e in self.entries],
                "missing_strongest": [_json_row(r) for r in self.missing_strongest]}


def compare_with_reference(afsm: AFSM, reference_rows, label: str = "reference") -> ReferenceComparison:
    """Classify reference rows as strongest, weakening or not achievable.

    Parameters
    ----------
    afsm : AFSM
        The computed, certified AFSM.
    reference_rows : array_like of int, shape (n_rows, n_faults)
        Rows to check, columns in ``afsm.faults`` order.
    label : str
        Name of the reference for reports.

    Returns
    -------
    ReferenceComparison
        Per row: ``"strongest"`` (it is the strongest row of its zero set),
        ``"weakening"`` (achievable, weaker than the named strongest row) or
        ``"not achievable"`` (with the reason); plus the strongest AFSM rows
        the reference misses.
    """
    f = afsm.faults
    arr = np.asarray(reference_rows, dtype=int)
    if arr.ndim != 2 or arr.shape[1] != len(f) or not np.isin(arr, (-1, 0, 1)).all():
        raise ModelError(f"{label}: reference rows must have {len(f)} entries in {{-1, 0, 1}} "
                         f"(faults {list(f)}), got shape {arr.shape}")
    ref = [tuple(int(v) for v in r) for r in arr]
    index = {r: k for k, r in reversed(list(enumerate(afsm.rows)))}
    entries = tuple(_classify(afsm, r, index) for r in ref)
    missing = tuple(r for r in afsm.strongest_rows() if r not in ref)
    return ReferenceComparison(label, entries, missing)


def _classify(afsm: AFSM, r: tuple[int, ...], index: dict) -> ReferenceEntry:
    """One reference row against the AFSM (``index``: row -> its first position in ``afsm.rows``)."""
    f = afsm.faults
    Z = tuple(f[i] for i in range(len(f)) if r[i] == 0)
    best = afsm.strongest_for(Z)
    if r not in index:
        return ReferenceEntry(r, "not achievable", best, _why_not_achievable(afsm, r, Z, best), "")
    k = index[r]
    if afsm.strongest[k]:
        status, reason = "strongest", f"strongest row decoupling {{{', '.join(Z)}}}"
    else:
        weaker = [f[i] for i in range(len(f)) if r[i] == -1 and best[i] == 1]
        status = "weakening"
        reason = (f"achievable but weaker than {_fmt(best)} (same zero set): t (transient only) instead of 1 at "
                  f"{', '.join(weaker)}")
    return ReferenceEntry(r, status, best, reason, afsm.generator_strings[k])


def _why_not_achievable(afsm: AFSM, r: tuple[int, ...], Z: tuple[str, ...], best: tuple[int, ...]) -> str:
    """Why no AFSM row equals ``r`` (zero set ``Z``, strongest row ``best`` of that zero set)."""
    f = afsm.faults
    sub = afsm.subset(Z)
    if all(v == 0 for v in r):
        return "a row with no nonzero entry detects nothing (not listed)"
    if sub.nu == 0:
        return f"no residual can be decoupled from {{{', '.join(Z)}}}: the left nullspace is empty"
    if not sub.closed:
        extra = [x for x in sub.closure if x not in Z]
        return (f"its zero set {{{', '.join(Z)}}} is not closed: every residual decoupled from it "
                f"is also decoupled from {{{', '.join(extra)}}}")
    F = [f[i] for i in range(len(f)) if r[i] == -1]
    return (f"its transient-only set {{{', '.join(F)}}} is not attainable for this zero set "
            f"(not a flat of the DC directions); strongest row here is {_fmt(best)}")
