"""The gate on worst-case detection and isolation times: a time that grew beyond a tolerance fails.

Both files' ``detection_time`` entries are matched by (fault, residual or
``isolation``). A time longer than OLD's by more than the tolerance [s] is a
regression, and so is a fault NEW no longer detects (isolates) within the
horizon or an entry NEW lacks while it has times of its own. When NEW has no
times at all (its campaign did not ask for them) nothing is compared, and
:func:`wcopt.checks.gate.format_gate` says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

from wcopt.files.export import json_number

__all__ = ["TimeEntry", "compare_times", "check_time_tolerance"]


@dataclass(frozen=True, slots=True)
class TimeEntry:
    """The comparison of one worst-case time.

    Attributes
    ----------
    name : str
        ``"<fault> by <residual>"`` or ``"<fault> isolated"``.
    old_s, new_s : float or None
        The times [s] (inf: not within the horizon); None when absent from that file.
    allowed_s : float
        The growth allowed [s].
    status : str
        ``ok``, ``REGRESSED``, ``missing`` (in OLD, not in NEW) or ``new``.
    reason : str
        Why, in words (empty when ok).
    """

    name: str
    old_s: Optional[float]
    new_s: Optional[float]
    allowed_s: float
    status: str
    reason: str

    @property
    def regressed(self) -> bool:
        """True when this time fails the gate."""
        return self.status in ("REGRESSED", "missing")

    def to_dict(self) -> dict:
        """Strict-JSON-safe form (infinities as ``"inf"``)."""
        return {"name": self.name, "old_s": json_number(self.old_s), "new_s": json_number(self.new_s),
                "allowed_s": self.allowed_s, "status": self.status, "regressed": self.regressed,
                "reason": self.reason}


def check_time_tolerance(tolerance) -> float:
    """The time tolerance as a finite float >= 0 [s], or :class:`~wcopt.errors.SpecError`."""
    from wcopt.errors import SpecError
    try:
        tol = float(tolerance)
    except (TypeError, ValueError):
        raise SpecError(f"--time-tolerance {tolerance!r}: not a number (seconds)") from None
    if not (math.isfinite(tol) and tol >= 0):
        raise SpecError(f"--time-tolerance {tolerance!r}: must be finite and >= 0 [s]")
    return tol


def _name(t) -> str:
    return f"{t.fault} isolated" if t.residual == "isolation" else f"{t.fault} by {t.residual}"


def _compare(name: str, old, new, tol: float) -> TimeEntry:
    if new is None:
        return TimeEntry(name, old, None, tol, "missing", "no longer in the new file")
    if old is None:
        return TimeEntry(name, None, new, tol, "new", "not in the baseline")
    if math.isinf(new) and not math.isinf(old):
        return TimeEntry(name, old, new, tol, "REGRESSED", "no longer within the horizon")
    if new > old + tol:
        return TimeEntry(name, old, new, tol, "REGRESSED", f"{new - old:+.4g} s, more than the {tol:g} s allowed")
    return TimeEntry(name, old, new, tol, "ok", "")


def compare_times(new, old, tolerance_s: float = 0.0) -> tuple:
    """Compare NEW's worst-case times against OLD's (none when NEW has none).

    Parameters
    ----------
    new, old : ThresholdSet
        The candidate and the baseline.
    tolerance_s : float
        Growth allowed per time [s].

    Returns
    -------
    tuple of TimeEntry
        OLD's entries in OLD's order, then those only in NEW.
    """
    if not new.detection:
        return ()
    by_old = {_name(t): t.time_s for t in old.detection}
    by_new = {_name(t): t.time_s for t in new.detection}
    out = [_compare(n, v, by_new.get(n), tolerance_s) for n, v in by_old.items()]
    return tuple(out + [_compare(n, None, v, tolerance_s) for n, v in by_new.items() if n not in by_old])
