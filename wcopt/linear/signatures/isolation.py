"""Strong, unidirectional strong and weak isolation of a ternary signature matrix."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from wcopt.errors import ModelError

__all__ = ["IsolationProperties", "isolation_properties"]


@dataclass(frozen=True, slots=True)
class IsolationProperties:
    """Isolation properties of a ternary signature matrix.

    Attributes
    ----------
    faults : tuple of str
        Column names.
    strong : bool
        Every fault i has a row with 1 at i and 0 at every other fault.
    unidirectional_strong : bool
        Every ordered pair (i, k), i != k, is separated by some row.
    weak : bool
        Every unordered pair is separated in at least one direction and
        every fault has a 1 entry somewhere.
    separations : tuple of ((int, int), tuple of int)
        For every ordered pair (i, k) the rows j with ``S[j, i] = 1`` and
        ``S[j, k] = 0`` (-1 never separates: it is "don't care").
    """

    faults: tuple[str, ...]
    strong: bool
    unidirectional_strong: bool
    weak: bool
    separations: tuple

    @property
    def missing_pairs(self) -> tuple[tuple[int, int], ...]:
        """Ordered pairs (i, k) no row separates."""
        return tuple(pair for pair, rows in self.separations if not rows)

    def to_dict(self) -> dict:
        """JSON-safe dictionary."""
        f = self.faults
        return {
            "faults": list(f), "strong": self.strong,
            "unidirectional_strong": self.unidirectional_strong, "weak": self.weak,
            "separations": [{"pair": [f[i], f[k]], "rows": list(r)} for (i, k), r in self.separations],
            "missing_pairs": [[f[i], f[k]] for i, k in self.missing_pairs],
        }


def isolation_properties(S, faults: Sequence[str] | None = None) -> IsolationProperties:
    """Strong, unidirectional strong and weak isolation of a signature matrix.

    Parameters
    ----------
    S : array_like of int, shape (n_residuals, n_faults)
        Ternary matrix, entries in {-1, 0, 1}; rows are residuals.
    faults : sequence of str, optional
        Column names (default ``f1, f2, ...``).

    Returns
    -------
    IsolationProperties
        Fields ``strong``, ``unidirectional_strong``, ``weak``, ``separations``.

    Examples
    --------
    >>> isolation_properties([[1, 0], [0, 1]]).strong
    True
    >>> isolation_properties([[1, 1]]).weak
    False
    """
    S = np.asarray(S, dtype=int)
    if S.ndim != 2 or S.size and not np.isin(S, (-1, 0, 1)).all():
        raise ModelError(f"a signature matrix must be 2-D with entries in {{-1, 0, 1}}, got {S.tolist()}")
    q, m = S.shape
    faults = tuple(faults) if faults is not None else tuple(f"f{i + 1}" for i in range(m))
    if len(faults) != m:
        raise ModelError(f"{len(faults)} fault names for {m} columns")
    seps = tuple(((i, k), tuple(j for j in range(q) if S[j, i] == 1 and S[j, k] == 0))
                 for i in range(m) for k in range(m) if i != k)
    sep = dict(seps)
    uni = all(sep.values())
    weak = all(sep[i, k] or sep[k, i] for i in range(m) for k in range(i + 1, m)) and \
        all((S[:, i] == 1).any() for i in range(m))
    strong = all(any(S[j, i] == 1 and all(S[j, k] == 0 for k in range(m) if k != i) for j in range(q))
                 for i in range(m))
    return IsolationProperties(faults, bool(strong), bool(uni), bool(weak), seps)
