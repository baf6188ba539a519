"""Phase 2: the achievable fault-signature rows (AFSM), each with a certified generator.

The theory is in :mod:`wcopt.linear.signatures`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import sympy as sp

from wcopt.errors import ModelError
from wcopt.linear.lti import is_identically_zero, rational, s
from wcopt.linear.plant import Plant
from wcopt.linear.signatures.algebra import (_cancel, _degree, _format_row, _generic_ints, _integer_vector,
                                             _is_hurwitz, _json_row, _left_nullspace, _names)
from wcopt.linear.signatures.structure import structure_matrix

__all__ = ["SubsetInfo", "AFSM", "achievable_signatures"]

_MAX_ATTEMPTS = 8          # generic vectors tried per row before giving up


@dataclass(frozen=True, slots=True)
class SubsetInfo:
    """Left-nullspace data of one fault subset Z.

    Attributes
    ----------
    subset : tuple of str
        The faults to decouple, Z.
    closure : tuple of str
        Faults every residual decoupled from Z is decoupled from (all
        faults if the nullspace is empty).
    nu : int
        Dimension of the left nullspace of ``[G_d, G_f[:, Z]]`` (over the
        rational functions).
    basis : sympy.Matrix, shape (nu, n_outputs)
        Polynomial basis N_Z(s), irreducible at s = 0.
    """

    subset: tuple[str, ...]
    closure: tuple[str, ...]
    nu: int
    basis: sp.Matrix = field(repr=False)

    @property
    def closed(self) -> bool:
        """True when Z equals its closure and the nullspace is not empty."""
        return self.nu > 0 and set(self.closure) == set(self.subset)

    def to_dict(self) -> dict:
        """JSON-safe dictionary (basis as strings)."""
        return {"subset": list(self.subset), "closure": list(self.closure), "nu": self.nu,
                "closed": self.closed,
                "basis": [[sp.sstr(e) for e in self.basis.row(i)] for i in range(self.basis.shape[0])]}


@dataclass(frozen=True, slots=True)
class AFSM:
    """Achievable fault-signature matrix of a plant, every row certified.

    Attributes
    ----------
    faults : tuple of str
        Fault names, the column order of every row.
    inputs : tuple of str
        Filter input names (plant outputs, then commands): the columns of
        every generator.
    pole : float
        Pole [1/s] of the stable factors ``pole/(s+pole)`` used in generators.
    rows : tuple of tuple of int
        Achievable ternary rows, shape (n_rows, n_faults).
    generators : tuple of sympy.Matrix
        One exact 1 x n_inputs filter per row that attains it.
    generator_strings : tuple of str
        Printable form of each generator.
    decoupled : tuple of tuple of str
        The zero set Z of each row.
    strongest : tuple of bool
        True for the strongest row of its zero set (fewest -1 entries).
    subsets : tuple of SubsetInfo
        Nullspace data of every fault subset.
    uncertified : tuple of tuple of int
        Rows predicted by the theory whose generator failed certification
        (never listed in ``rows``; empty when the theory and the algebra agree).
    """

    faults: tuple[str, ...]
    inputs: tuple[str, ...]
    pole: float
    rows: tuple[tuple[int, ...], ...]
    generators: tuple = field(repr=False)
    generator_strings: tuple[str, ...] = field(repr=False)
    decoupled: tuple[tuple[str, ...], ...]
    strongest: tuple[bool, ...]
    subsets: tuple[SubsetInfo, ...] = field(repr=False)
    uncertified: tuple[tuple[int, ...], ...]

    def matrix(self) -> np.ndarray:
        """The rows as an int array, shape (n_rows, n_faults)."""
        return np.array(self.rows, dtype=int).reshape(len(self.rows), len(self.faults))

    def strongest_rows(self) -> tuple[tuple[int, ...], ...]:
        """The strongest row of every closed zero set."""
        return tuple(r for r, st in zip(self.rows, self.strongest) if st)

    def subset(self, zero_set: Sequence[str]) -> SubsetInfo:
        """Nullspace data of a fault subset given by names."""
        key = set(zero_set)
        return next(sub for sub in self.subsets if set(sub.subset) == key)

    def strongest_for(self, zero_set: Sequence[str]) -> tuple[int, ...]:
        """Strongest row decoupling exactly ``zero_set``; ``()`` if none."""
        key = set(zero_set)
        return next((r for r, z, st in zip(self.rows, self.decoupled, self.strongest)
                     if st and set(z) == key), ())

    def to_dict(self) -> list:
        """JSON-safe list, one object per row.

        Returns
        -------
        list of dict
            ``{"row", "generator", "decoupled", "strongest"}`` per row.
        """
        return [{"row": _json_row(r), "generator": g, "decoupled": list(z), "strongest": st}
                for r, g, z, st in zip(self.rows, self.generator_strings, self.decoupled, self.strongest)]


def _check_stable_gu(Gu: sp.Matrix, names: Sequence[str]) -> None:
    for j in range(Gu.shape[0]):
        for k in range(Gu.shape[1]):
            if not _is_hurwitz(sp.fraction(_cancel(Gu[j, k]))[1]):
                raise ModelError(
                    f"G_u from command {names[k]!r} to output {j} is not stable ({Gu[j, k]}): "
                    "Q_u = -Q_y G_u would be unstable"
                )


def _flats(g: dict, nu: int) -> list[tuple[int, ...]]:
    """Flats of the configuration {g_i} with rank < nu, smallest first."""
    P = sorted(g)

    def rank(idx):
        return sp.Matrix.hstack(*[g[i] for i in idx]).rank() if idx else 0

    flats = set()
    for k in range(len(P) + 1):
        for S in itertools.combinations(P, k):
            r = rank(S)
            if r < nu:
                flats.add(tuple(i for i in P if rank(S + (i,)) == r))
    return sorted(flats, key=lambda F: (len(F), F))


def _certify(Q: sp.Matrix, plant: Plant, row: tuple[int, ...]) -> bool:
    """Exact check: proper, stable, decouples u and d, attains ``row``."""
    p = len(plant.outputs)
    for e in Q:
        num, den = sp.fraction(_cancel(e))
        if sp.degree(num, s) > sp.degree(den, s) or not _is_hurwitz(den):
            return False
    Qy, Qu = Q[:, :p], Q[:, p:]
    Ru = (Qy * plant.tf_of("u") + Qu) if Qu.shape[1] else sp.zeros(1, 0)
    Rd = Qy * plant.tf_of("d")
    if not all(is_identically_zero(e) for e in list(Ru) + list(Rd)):
        return False
    return tuple(structure_matrix(Qy * plant.tf_of("f"))[0]) == row


def achievable_signatures(plant: Plant, pole: float = 1.0) -> AFSM:
    """All achievable ternary fault-signature rows, each with a certified filter.

    Parameters
    ----------
    plant : Plant
        The plant; its exact transfer matrix is used. ``G_u`` must be stable.
    pole : float
        Pole [1/s] (> 0) of the factors ``pole/(s+pole)`` that make the
        generators proper and of the weakening factor ``s/(s+pole)``.

    Returns
    -------
    AFSM
        Rows grouped by zero set (subsets by size, then index order); within
        a zero set the strongest row first, then weakenings by growing -1 set.
        Rows with no nonzero entry (a residual blind to every fault) are not
        listed. Everything is exact: no tolerance.

    Raises
    ------
    ModelError
        If ``G_u`` is not stable, ``pole <= 0``, or some ``N_Z G_f,i`` has a
        pole at s = 0 (its DC gain is undefined).
    """
    if not (np.isfinite(pole) and pole > 0):
        raise ModelError(f"pole must be a positive number [1/s], got {pole!r}")
    faults, outputs = plant.inputs["f"], plant.outputs
    Gu, Gd, Gf = plant.tf_of("u"), plant.tf_of("d"), plant.tf_of("f")
    _check_stable_gu(Gu, plant.inputs["u"])
    m, p = len(faults), len(outputs)
    inputs = tuple(outputs) + tuple(plant.inputs["u"])
    E = sp.Matrix.hstack(sp.eye(p), -Gu) if Gu.shape[1] else sp.eye(p)   # Q = Q_y [I, -G_u]

    subsets, rows, gens, dec, strong, bad = [], [], [], [], [], []
    for size in range(m + 1):
        for Z in itertools.combinations(range(m), size):
            N, h, closure = _decoupled_from(Gd, Gf, Z)
            subsets.append(SubsetInfo(_names(faults, Z), _names(faults, closure), N.shape[0], N))
            if closure != Z or len(closure) == m:       # only closed zero sets give rows
                continue
            for row, Q, st in _rows_of(plant, E, Z, N, h, pole):
                if Q is None:
                    bad.append(row)
                    continue
                rows.append(row)
                gens.append(Q)
                dec.append(_names(faults, Z))
                strong.append(st)
    return AFSM(tuple(faults), inputs, float(pole), tuple(rows), tuple(gens),
                tuple(_format_row(Q, inputs) for Q in gens), tuple(dec), tuple(strong),
                tuple(subsets), tuple(bad))


def _decoupled_from(Gd: sp.Matrix, Gf: sp.Matrix, Z: tuple[int, ...]) -> tuple[sp.Matrix, dict, tuple[int, ...]]:
    """The left nullspace N_Z of ``[G_d, G_f[:, Z]]``, ``h_i = N_Z G_f,i`` and the closure of Z.

    Returns
    -------
    N : sympy.Matrix, shape (nu, n_outputs)
        Polynomial basis, irreducible at s = 0 (:func:`_left_nullspace`).
    h : dict
        Fault index -> ``N_Z G_f,i`` (empty when ``nu == 0``).
    closure : tuple of int
        Faults every residual decoupled from Z is decoupled from (all when ``nu == 0``).
    """
    p, m = Gf.shape
    M = sp.Matrix.hstack(Gd, Gf[:, list(Z)]) if (Gd.shape[1] or Z) else sp.zeros(p, 0)
    N = sp.Matrix(_left_nullspace(sp.ImmutableMatrix(M)))
    nu = N.shape[0]
    h = {i: (N * Gf[:, i]).applyfunc(_cancel) for i in range(m)} if nu else {}
    return N, h, tuple(i for i in range(m) if not nu or all(e == 0 for e in h[i]))


def _rows_of(plant: Plant, E, Z: tuple[int, ...], N: sp.Matrix, h: dict, pole: float) -> list:
    """Every row of the closed zero set Z: ``(row, certified generator or None, strongest)``.

    Its -1 sets are the flats of the DC directions ``g_i = h_i(0)`` of rank
    below ``nu``, and all of ``P`` (the faults outside Z).
    """
    faults = plant.inputs["f"]
    m = len(faults)
    P = tuple(i for i in range(m) if i not in Z)
    h = {i: h[i] for i in P}
    for i in P:
        if any(sp.fraction(e)[1].subs(s, 0) == 0 for e in h[i]):
            raise ModelError(f"N_Z G_f has a pole at s = 0 for fault {faults[i]!r}: no DC gain")
    g = {i: h[i].subs(s, 0) for i in P}
    flats = _flats(g, N.shape[0])
    out = []
    for F in flats + ([P] if P not in flats else []):
        row = tuple(0 if i in Z else (-1 if i in F else 1) for i in range(m))
        Q = _generator(plant, E, N, h, g, F if F in flats else None, pole, f"{Z}|{F}", row)
        out.append((row, Q, F == flats[0]))
    return out


def _generator(plant, E, N, h, g, F, pole, key, row):
    """A certified row filter attaining ``row``, or None after the retries.

    ``F`` is the flat of -1 entries, or None for "all of P" (then
    ``v = w s/(s+pole)``). Otherwise ``v = w`` with ``w`` generic in
    ``span(g_F)^perp``, plus ``w1 s/(s+pole)`` when ``w`` alone would make an
    entry of F vanish identically. The result is ``v^T N [I, -G_u]`` times
    ``(pole/(s+pole))^d``, d the smallest making it proper.
    """
    nu = N.shape[0]
    a = rational(pole)
    lag, wash = a / (s + a), s / (s + a)
    zero = sp.zeros(nu, 1)
    if F is not None:
        gF = [g[i] for i in F if g[i] != zero]
        comp = sp.Matrix.hstack(*gF).T.nullspace() if gF else [sp.eye(nu)[:, k] for k in range(nu)]
    for attempt in range(_MAX_ATTEMPTS):
        seed = f"{key}|{attempt}"
        if F is None:
            w = sp.Matrix(_generic_ints(seed, nu))
            if w == zero:
                continue
            v = _integer_vector(w) * wash
        else:
            coef = _generic_ints(seed, len(comp))
            w = sum((c * x for c, x in zip(comp, coef)), zero)
            if w == zero or any((w.T * g[i])[0] == 0 for i in g if i not in F):
                continue
            v = _integer_vector(w)
            if any(_cancel((v.T * h[i])[0]) == 0 for i in F):
                v = v + sp.Matrix(_generic_ints(seed + "|w1", nu)) * wash
        Q = (v.T * N * E).applyfunc(_cancel)
        d = max(0, max(_degree(e) for e in Q))
        Q = (Q * lag**d).applyfunc(_cancel)
        if _certify(Q, plant, row):
            return Q
    return None
