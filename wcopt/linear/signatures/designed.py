"""Phase 3: the designed selection, the smallest unidirectional strong isolating set of AFSM rows."""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from wcopt.linear.filters import FilterBank
from wcopt.linear.signatures.achievable import AFSM
from wcopt.linear.signatures.algebra import _json_row
from wcopt.linear.signatures.isolation import IsolationProperties, isolation_properties

__all__ = ["DesignedSelection", "select_designed", "MAX_COMBINATIONS"]

#: Cap on the combinations :func:`select_designed` evaluates.
MAX_COMBINATIONS = 2_000_000


@dataclass(frozen=True, slots=True)
class DesignedSelection:
    """Smallest unidirectional strong isolating set of AFSM rows.

    Attributes
    ----------
    found : bool
        Whether such a set exists (within the search cap).
    rows : tuple of tuple of int
        Selected rows, shape (n_selected, n_faults); empty if not found.
    decoupled : tuple of tuple of str
        Zero set of each selected row.
    generator_strings : tuple of str
        Printable generator of each row.
    bank : FilterBank
        The generators stacked, minimal realization; residuals ``r1, ...``
        (zero residuals when not found).
    isolation : IsolationProperties
        Of the selected rows.
    search_complete : bool
        False if the combination cap stopped the search first.
    n_candidates : int
        Distinct AFSM rows searched.
    n_combinations : int
        Combinations evaluated.
    """

    found: bool
    rows: tuple[tuple[int, ...], ...]
    decoupled: tuple[tuple[str, ...], ...]
    generator_strings: tuple[str, ...]
    bank: FilterBank = field(repr=False)
    isolation: IsolationProperties
    search_complete: bool
    n_candidates: int
    n_combinations: int

    def to_dict(self) -> dict:
        """JSON-safe dictionary."""
        return {"found": self.found, "rows": [_json_row(r) for r in self.rows],
                "decoupled": [list(z) for z in self.decoupled],
                "generators": list(self.generator_strings),
                "realization": self.bank.realization, "n_states": self.bank.ss.n_states,
                "isolation": self.isolation.to_dict(), "search_complete": self.search_complete,
                "n_candidates": self.n_candidates, "n_combinations": self.n_combinations}


def select_designed(afsm: AFSM, max_combinations: int = MAX_COMBINATIONS) -> DesignedSelection:
    """Pick the smallest unidirectional strong isolating set of AFSM rows.

    Exhaustive search over combinations of the distinct rows, by increasing
    size. Among the smallest sets prefer, in order: fewest rows with a -1
    entry, fewest -1 entries, most 1 entries, then the lexicographically
    smallest tuple of rows (in AFSM order). Deterministic.

    Parameters
    ----------
    afsm : AFSM
        The achievable rows and their generators.
    max_combinations : int
        Cap on the combinations evaluated; when hit, ``search_complete`` is
        False and the best set found so far (if any, at the size reached) is
        returned.

    Returns
    -------
    DesignedSelection
        Fields ``found``, ``rows``, ``bank``, ``isolation``, ...
    """
    m = len(afsm.faults)
    first: dict[tuple[int, ...], int] = {}        # each distinct row -> its first index
    for idx, r in enumerate(afsm.rows):
        first.setdefault(r, idx)
    cand = sorted(first.values())
    chosen, complete, count = _smallest_cover(afsm, cand, max_combinations)
    rows = tuple(afsm.rows[c] for c in chosen)
    Q = sp.Matrix.vstack(*[afsm.generators[c] for c in chosen]) if chosen else sp.zeros(0, len(afsm.inputs))
    bank = FilterBank.from_transfer(Q, [f"r{j + 1}" for j in range(len(chosen))], afsm.inputs,
                                    realization="minimal")
    iso = isolation_properties(np.array(rows, dtype=int).reshape(len(rows), m), afsm.faults)
    return DesignedSelection(bool(chosen), rows, tuple(afsm.decoupled[c] for c in chosen),
                             tuple(afsm.generator_strings[c] for c in chosen), bank, iso,
                             complete, len(cand), min(count, max_combinations))


def _smallest_cover(afsm: AFSM, cand: list, max_combinations: int) -> tuple[tuple[int, ...], bool, int]:
    """The preferred smallest set of candidate rows that separates every ordered pair of faults.

    Parameters
    ----------
    afsm : AFSM
        The rows.
    cand : list of int
        Indices of the distinct rows in ``afsm.rows``, in AFSM order.
    max_combinations : int
        Cap on the combinations tried.

    Returns
    -------
    chosen : tuple of int
        Indices into ``afsm.rows`` (empty if none found).
    complete : bool
        False if the cap stopped the search.
    count : int
        Combinations tried (one past the cap when it was hit).
    """
    m = len(afsm.faults)
    pairs = [(i, k) for i in range(m) for k in range(m) if i != k]
    full = (1 << len(pairs)) - 1
    masks = [sum(1 << b for b, (i, k) in enumerate(pairs)
                 if afsm.rows[c][i] == 1 and afsm.rows[c][k] == 0) for c in cand]

    def key(combo):
        rs = [afsm.rows[c] for c in combo]
        return (sum(-1 in r for r in rs), sum(r.count(-1) for r in rs), -sum(r.count(1) for r in rs), tuple(rs))

    best, count, complete = None, 0, True
    for size in range(1, len(cand) + 1):
        for combo in itertools.combinations(range(len(cand)), size):
            count += 1
            if count > max_combinations:
                complete = False
                break
            acc = 0
            for c in combo:
                acc |= masks[c]
            if acc == full:
                chosen = tuple(cand[c] for c in combo)
                if best is None or key(chosen) < key(best):
                    best = chosen
        if best is not None or not complete:
            break
    return best or (), complete, count
