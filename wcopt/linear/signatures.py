"""Fault signatures: structure matrices, the achievable set (AFSM), isolation.

Conventions (``shared/paper-notes.md``, "Structure and isolation"):

* Faults are the plant's group ``f`` in its order (paper: fs1, fs2, fs3, fa).
* The structure entry of the transfer function ``R_ji`` from fault i to
  residual j is (eq. 11, with ``S`` for the printed ``M``)::

      1   if R_ji(0) != 0                      (steady-state response)
     -1   if R_ji(0) == 0 but R_ji is not == 0 (transient only: "don't care")
      0   if R_ji == 0 identically             (decoupled)

  An entry with a pole at ``s = 0`` counts as 1 (its step response does not
  settle to zero).

Achievable rows (:func:`achievable_signatures`). A residual generator is a
row filter ``Q = [Q_y, Q_u]`` on ``[y; u]`` with ``Q_u = -Q_y G_u`` (so the
command is decoupled exactly) and ``Q_y G_d = 0``. Its fault row is
``Q_y G_f``. Let ``Z`` be the faults a residual is decoupled from and
``N_Z(s)`` a polynomial basis (``nu`` rows) of the left nullspace of
``[G_d, G_f[:, Z]]``, made irreducible at ``s = 0`` (``N_Z(0)`` has full row
rank). Every admissible ``Q_y`` with that nullspace is ``v(s)^T N_Z(s)`` with
``v`` rational and, because ``N_Z(0)`` has full row rank and ``Q_y`` is
stable, analytic at 0. Hence

* the zero set of a row is always *closed*: ``closure(Z) = {i : N_Z G_f,i == 0}``
  equals ``Z`` (a residual decoupled from ``Z`` is decoupled from ``closure(Z)``);
* with ``w = v(0)`` and ``g_i = N_Z(0) G_f,i(0)``, the -1 entries are
  ``F = {i notin Z : w^T g_i = 0}``; for ``w != 0`` this is a flat of the vector
  configuration ``{g_i}`` of rank ``< nu``, and for ``w = 0`` it is all of
  ``P = faults \\ Z`` (``v = s v'``);
* conversely every such ``(Z, F)`` is attained by ``v(s) = w + w1 s/(s+pole)``
  with ``w`` generic in ``span(g_F)^perp`` and ``w1`` generic (the second
  term keeps entries of ``F`` from vanishing identically), or
  ``v(s) = w s/(s+pole)`` for ``F = P``.

Every listed row is certified by such an explicit generator: its exact
internal form is computed and checked (``u -> r`` and ``d -> r`` identically
zero, structure equal to the row, filter proper and stable). All of this is
exact rational arithmetic in sympy: **no numerical tolerance** is involved,
except in :func:`structure_matrix_numeric`, which states its own.
"""

from __future__ import annotations

import itertools
import math
import zlib
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Sequence

import numpy as np
import sympy as sp
from sympy.polys.matrices import DomainMatrix

from wcopt.errors import ModelError
from wcopt.linear.filters import FilterBank, InternalForm, connect, internal_form
from wcopt.linear.lti import StateSpace, dc_gain, is_identically_zero, markov_parameters, rational, s
from wcopt.linear.plant import Plant

__all__ = [
    "structure_matrix",
    "structure_matrix_numeric",
    "SubsetInfo",
    "AFSM",
    "achievable_signatures",
    "IsolationProperties",
    "isolation_properties",
    "DesignedSelection",
    "select_designed",
    "ReferenceEntry",
    "ReferenceComparison",
    "compare_with_reference",
    "SignatureReport",
    "analyze",
]

_NUMERIC_RTOL = 1e-9
_MAX_ATTEMPTS = 8          # generic vectors tried per row before giving up
_MAX_COMBINATIONS = 2_000_000


# --------------------------------------------------------------------------- exact helpers
def _cancel(e):
    return sp.cancel(sp.together(e))


def _entry_sign(e) -> int:
    """Ternary structure entry of one rational function (see module doc)."""
    e = _cancel(e)
    if e == 0:
        return 0
    num, den = sp.fraction(e)
    if den.subs(s, 0) == 0:
        return 1
    return -1 if num.subs(s, 0) == 0 else 1


def _is_hurwitz(den) -> bool:
    """Exact test that all roots of a polynomial in s have negative real part.

    Hurwitz criterion: with a0 > 0, every leading principal minor of the
    Hurwitz matrix ``H[i, j] = a_{2j - i}`` (1-based) is positive.
    """
    coeffs = sp.Poly(den, s).all_coeffs()
    if coeffs[0] < 0:
        coeffs = [-c for c in coeffs]
    n = len(coeffs) - 1
    if n == 0:
        return True

    def a(k):
        return coeffs[k] if 0 <= k <= n else 0

    H = sp.Matrix(n, n, lambda i, j: a(2 * (j + 1) - (i + 1)))
    return all(H[:k, :k].det() > 0 for k in range(1, n + 1))


def _degree(e) -> int:
    """Relative degree excess deg(num) - deg(den) (-inf for zero)."""
    e = _cancel(e)
    if e == 0:
        return -10**9
    num, den = sp.fraction(e)
    return sp.degree(num, s) - sp.degree(den, s)


def _content_scale(values) -> sp.Rational:
    """Positive rational c such that c * values are coprime integers."""
    vals = [sp.Rational(v) for v in values]
    return sp.Rational(math.lcm(*[int(v.q) for v in vals]), math.gcd(*[int(v.p) for v in vals]))


def _primitive_row(entries) -> list:
    """Scale a nonzero row of rational functions to primitive integer polynomials."""
    entries = [_cancel(e) for e in entries]
    den = sp.lcm_list([sp.fraction(e)[1] for e in entries])
    polys = [sp.expand(_cancel(e * den)) for e in entries]
    g = sp.gcd_list([p for p in polys if p != 0])
    polys = [sp.expand(sp.quo(p, g, s)) if p != 0 else sp.Integer(0) for p in polys]
    coeffs = [c for p in polys if p != 0 for c in sp.Poly(p, s).coeffs()]
    scale = _content_scale(coeffs)
    lead = next(sp.Poly(p, s).LC() for p in polys if p != 0)
    scale = scale if lead > 0 else -scale
    return [sp.expand(p * scale) for p in polys]


def _integer_vector(v: sp.Matrix) -> sp.Matrix:
    """Scale a nonzero rational vector to coprime integers, first nonzero > 0."""
    vals = [sp.Rational(x) for x in v]
    nz = [x for x in vals if x != 0]
    scale = _content_scale(nz)
    scale = scale if nz[0] > 0 else -scale
    return sp.Matrix([x * scale for x in vals])


@lru_cache(maxsize=256)
def _left_nullspace(M: sp.ImmutableMatrix) -> sp.ImmutableMatrix:
    """Polynomial basis (rows) of the left nullspace of M, irreducible at s = 0.

    The rational nullspace of ``M^T`` is computed over the field QQ(s)
    (``DomainMatrix``); each vector is scaled to primitive integer
    polynomials. While ``N(0)`` is row-rank deficient, a row with
    ``c_i != 0`` (the one of highest degree) of a left null vector ``c`` of
    ``N(0)`` is replaced by ``c^T N(s) / s`` (exact division).
    """
    p = M.shape[0]
    if M.shape[1] == 0:
        return sp.ImmutableMatrix(sp.eye(p))
    dm = DomainMatrix.from_Matrix(sp.Matrix(M.T)).to_field()
    basis = dm.nullspace().to_Matrix()
    if basis.shape[0] == 0 or basis.shape[1] == 0:
        return sp.ImmutableMatrix(sp.zeros(0, p))
    N = sp.Matrix([_primitive_row(list(basis.row(i))) for i in range(basis.shape[0])])
    while N.subs(s, 0).rank() < N.shape[0]:
        c = N.subs(s, 0).T.nullspace()[0]
        degrees = [max(sp.degree(e, s) for e in N.row(i)) for i in range(N.shape[0])]
        i = max((i for i in range(N.shape[0]) if c[i] != 0), key=lambda i: (degrees[i], -i))
        combo = [sp.expand(e) for e in (c.T * N)]
        reduced = []
        for e in combo:
            q, r = sp.div(e, s, s)
            if r != 0:  # cannot happen: c^T N(0) = 0
                raise AssertionError("non-exact division by s in nullspace reduction")
            reduced.append(q)
        N[i, :] = sp.Matrix([_primitive_row(reduced)])
    return sp.ImmutableMatrix(N)


def _generic_ints(key: str, n: int) -> list[int]:
    """Deterministic pseudo-random small integers in [-3, 3] (seeded by key)."""
    rng = np.random.default_rng(zlib.crc32(key.encode()))
    return [int(x) for x in rng.integers(-3, 4, size=n)]


def _format_row(row: sp.Matrix, names: Sequence[str]) -> str:
    """``r = (q1)*y1 + (q2)*y2 + ...`` with factored entries; zero entries omitted."""
    terms = [f"({sp.sstr(sp.factor(e))})*{n}" for e, n in zip(row, names) if e != 0]
    return "r = " + (" + ".join(terms) if terms else "0")


def _names(faults: Sequence[str], idx) -> tuple[str, ...]:
    return tuple(faults[i] for i in idx)


# --------------------------------------------------------------------------- structure matrices
def structure_matrix(form_or_Rf) -> np.ndarray:
    """Exact ternary fault-signature matrix of a fault-to-residual transfer matrix.

    Parameters
    ----------
    form_or_Rf : InternalForm or sympy.Matrix, shape (n_residuals, n_faults)
        An internal form (its ``Rf`` is used) or the transfer matrix from the
        faults to the residuals itself, entries rational functions of s.

    Returns
    -------
    ndarray of int, shape (n_residuals, n_faults)
        Entries 1 (``R(0) != 0``, or a pole at 0), -1 (``R(0) = 0`` but
        ``R`` not identically zero), 0 (``R`` identically zero). Decided in
        exact rational arithmetic: no tolerance.

    Examples
    --------
    >>> import sympy as sp
    >>> structure_matrix(sp.Matrix([[1/(s + 1), s/(s + 1), 0]])).tolist()
    [[1, -1, 0]]
    """
    Rf = form_or_Rf.Rf if isinstance(form_or_Rf, InternalForm) else sp.Matrix(form_or_Rf)
    out = np.zeros(Rf.shape, dtype=int)
    for j in range(Rf.shape[0]):
        for i in range(Rf.shape[1]):
            out[j, i] = _entry_sign(Rf[j, i])
    return out


def structure_matrix_numeric(sys: StateSpace, rtol: float = _NUMERIC_RTOL) -> np.ndarray:
    """Ternary fault-signature matrix of a numeric internal form.

    Parameters
    ----------
    sys : StateSpace
        Stable system from the fault inputs to the residuals (for example
        :func:`wcopt.filters.connect` of plant and bank, with the residual
        outputs and the fault inputs selected).
    rtol : float
        Relative tolerance (dimensionless).

    Returns
    -------
    ndarray of int, shape (n_outputs, n_inputs)
        Entry ``(j, i)`` is 0 (identically zero) iff for every Markov
        parameter ``M_k`` in ``D, CB, ..., CA^(n-1)B`` (:func:`markov_parameters`)
        ``|M_k[j, i]| <= rtol * ||M_k||_2`` (spectral norm of that Markov
        parameter matrix); otherwise -1 if its DC gain (:func:`dc_gain`)
        satisfies ``|R(0)[j, i]| <= rtol * max(1, max |R(0)|)``, else 1.

    Raises
    ------
    ModelError
        If ``sys`` is not stable (its DC gain would be meaningless).
    """
    if sys.n_states and not sys.is_stable():
        raise ModelError("structure_matrix_numeric needs a stable system (DC gain)")
    M = markov_parameters(sys)
    zero = np.ones(M.shape[1:], dtype=bool)
    for Mk in M:
        zero &= np.abs(Mk) <= rtol * (np.linalg.norm(Mk, 2) if Mk.size else 0.0)
    G0 = dc_gain(sys)
    dc_zero = np.abs(G0) <= rtol * max(1.0, float(np.max(np.abs(G0))) if G0.size else 1.0)
    return np.where(zero, 0, np.where(dc_zero, -1, 1)).astype(int)


# --------------------------------------------------------------------------- AFSM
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
        return [{"row": list(r), "generator": g, "decoupled": list(z), "strongest": st}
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
            M = sp.Matrix.hstack(Gd, Gf[:, list(Z)]) if (Gd.shape[1] or Z) else sp.zeros(p, 0)
            N = sp.Matrix(_left_nullspace(sp.ImmutableMatrix(M)))
            nu = N.shape[0]
            h = {i: (N * Gf[:, i]).applyfunc(_cancel) for i in range(m)} if nu else {}
            closure = tuple(i for i in range(m) if not nu or all(e == 0 for e in h[i]))
            subsets.append(SubsetInfo(_names(faults, Z), _names(faults, closure), nu, N))
            P = tuple(i for i in range(m) if i not in closure)
            if closure != Z or not P:       # only closed zero sets give rows
                continue
            h = {i: h[i] for i in P}
            for i in P:
                if any(sp.fraction(e)[1].subs(s, 0) == 0 for e in h[i]):
                    raise ModelError(f"N_Z G_f has a pole at s = 0 for fault {faults[i]!r}: no DC gain")
            g = {i: h[i].subs(s, 0) for i in P}
            flats = _flats(g, nu)
            for F in flats + ([P] if P not in flats else []):
                row = tuple(0 if i in Z else (-1 if i in F else 1) for i in range(m))
                Q = _generator(plant, E, N, h, g, F if F in flats else None, pole, f"{Z}|{F}", row)
                if Q is None:
                    bad.append(row)
                    continue
                rows.append(row)
                gens.append(Q)
                dec.append(_names(faults, Z))
                strong.append(F == flats[0])
    return AFSM(tuple(faults), inputs, float(pole), tuple(rows), tuple(gens),
                tuple(_format_row(Q, inputs) for Q in gens), tuple(dec), tuple(strong),
                tuple(subsets), tuple(bad))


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


# --------------------------------------------------------------------------- isolation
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


# --------------------------------------------------------------------------- designed selection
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
        return {"found": self.found, "rows": [list(r) for r in self.rows],
                "decoupled": [list(z) for z in self.decoupled],
                "generators": list(self.generator_strings),
                "realization": self.bank.realization, "n_states": self.bank.ss.n_states,
                "isolation": self.isolation.to_dict(), "search_complete": self.search_complete,
                "n_candidates": self.n_candidates, "n_combinations": self.n_combinations}


def select_designed(afsm: AFSM, max_combinations: int = _MAX_COMBINATIONS) -> DesignedSelection:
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
    first = {}
    for idx, r in enumerate(afsm.rows):
        first.setdefault(r, idx)
    cand = sorted(first.values())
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
    chosen = best or ()
    rows = tuple(afsm.rows[c] for c in chosen)
    Q = sp.Matrix.vstack(*[afsm.generators[c] for c in chosen]) if chosen else sp.zeros(0, len(afsm.inputs))
    bank = FilterBank.from_transfer(Q, [f"r{j + 1}" for j in range(len(chosen))], afsm.inputs,
                                    realization="minimal")
    iso = isolation_properties(np.array(rows, dtype=int).reshape(len(rows), m), afsm.faults)
    return DesignedSelection(bool(chosen), rows, tuple(afsm.decoupled[c] for c in chosen),
                             tuple(afsm.generator_strings[c] for c in chosen), bank, iso,
                             complete, len(cand), min(count, max_combinations))


# --------------------------------------------------------------------------- comparison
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
        return {"row": list(self.row), "status": self.status, "strongest": list(self.strongest),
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
                "missing_strongest": [list(r) for r in self.missing_strongest]}


def _fmt(row) -> str:
    return "[" + " ".join(f"{v:2d}" for v in row) + "]"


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
    entries = []
    for r in ref:
        Z = tuple(f[i] for i in range(len(f)) if r[i] == 0)
        best = afsm.strongest_for(Z)
        sub = afsm.subset(Z)
        if r in index:
            k = index[r]
            if afsm.strongest[k]:
                status, reason = "strongest", f"strongest row decoupling {{{', '.join(Z)}}}"
            else:
                weaker = [f[i] for i in range(len(f)) if r[i] == -1 and best[i] == 1]
                status = "weakening"
                reason = (f"achievable but weaker than {_fmt(best)} (same zero set): -1 instead of 1 at "
                          f"{', '.join(weaker)}")
            gen = afsm.generator_strings[k]
        else:
            status, gen = "not achievable", ""
            if all(v == 0 for v in r):
                reason = "a row with no nonzero entry detects nothing (not listed)"
            elif sub.nu == 0:
                reason = f"no residual can be decoupled from {{{', '.join(Z)}}}: the left nullspace is empty"
            elif not sub.closed:
                extra = [x for x in sub.closure if x not in Z]
                reason = (f"its zero set {{{', '.join(Z)}}} is not closed: every residual decoupled from it "
                          f"is also decoupled from {{{', '.join(extra)}}}")
            else:
                F = [f[i] for i in range(len(f)) if r[i] == -1]
                reason = (f"its -1 set {{{', '.join(F)}}} is not attainable for this zero set "
                          f"(not a flat of the DC directions); strongest row here is {_fmt(best)}")
        entries.append(ReferenceEntry(r, status, best, reason, gen))
    missing = tuple(r for r in afsm.strongest_rows() if r not in ref)
    return ReferenceComparison(label, tuple(entries), missing)


# --------------------------------------------------------------------------- report
@dataclass(frozen=True, slots=True)
class SignatureReport:
    """Fault-signature analysis of a model's plant and filter bank.

    Attributes
    ----------
    model : str
        Model name.
    faults, residuals : tuple of str
        Column and row names of the structure matrix.
    structure_matrix : tuple of tuple of int
        Exact structure of the model's bank, shape (n_residuals, n_faults).
    structure_matrix_numeric : tuple of tuple of int
        Same, from the numeric realization (:func:`structure_matrix_numeric`).
    u_decoupled : bool
        The bank's ``u -> r`` (and ``d -> r``) is identically zero.
    afsm : AFSM
        Achievable rows with certified generators.
    isolation : IsolationProperties
        Of the structure matrix.
    selection : DesignedSelection
        Smallest unidirectional strong isolating set of AFSM rows.
    comparisons : tuple of ReferenceComparison
        The bank's rows vs the AFSM, then each of the model's references.
    model_designed : tuple of tuple of int
        The model's declared S-bar.
    matches_designed : bool
        ``structure_matrix == model_designed``.
    tolerances : dict
        Tolerances used, by name.
    """

    model: str
    faults: tuple[str, ...]
    residuals: tuple[str, ...]
    structure_matrix: tuple[tuple[int, ...], ...]
    structure_matrix_numeric: tuple[tuple[int, ...], ...]
    u_decoupled: bool
    afsm: AFSM
    isolation: IsolationProperties
    selection: DesignedSelection
    comparisons: tuple[ReferenceComparison, ...]
    model_designed: tuple[tuple[int, ...], ...]
    matches_designed: bool
    tolerances: dict

    def to_dict(self) -> dict:
        """One JSON-safe object with keys ``faults``, ``residuals``,
        ``structure_matrix``, ``afsm``, ``isolation``, ``designed``, ..."""
        return {
            "model": self.model,
            "faults": list(self.faults),
            "residuals": list(self.residuals),
            "structure_matrix": [list(r) for r in self.structure_matrix],
            "structure_matrix_numeric": [list(r) for r in self.structure_matrix_numeric],
            "numeric_agrees": self.structure_matrix == self.structure_matrix_numeric,
            "u_decoupled": self.u_decoupled,
            "model_designed": [list(r) for r in self.model_designed],
            "matches_model_designed": self.matches_designed,
            "afsm": self.afsm.to_dict(),
            "afsm_pole_per_s": self.afsm.pole,
            "afsm_uncertified": [list(r) for r in self.afsm.uncertified],
            "isolation": self.isolation.to_dict(),
            "designed": [list(r) for r in self.selection.rows],
            "designed_selection": self.selection.to_dict(),
            "comparison": {c.label: c.to_dict() for c in self.comparisons},
            "tolerances": dict(self.tolerances),
        }

    def format_text(self) -> str:
        """Human-readable multi-line report."""
        f = self.faults
        w = max(4, *(len(x) for x in f))

        def table(rows, names):
            nw = max([3] + [len(n) for n in names])
            head = " " * (nw + 2) + " ".join(x.rjust(w) for x in f)
            return [head] + [f"{n:<{nw}}  " + " ".join(str(v).rjust(w) for v in r) for n, r in zip(names, rows)]

        yes = {True: "yes", False: "no"}
        out = [f"Fault signatures of model {self.model!r}", "",
               "Structure matrix of the filter bank (exact; 1 steady, -1 transient only, 0 decoupled):"]
        out += ["  " + line for line in table(self.structure_matrix, self.residuals)]
        out.append(f"  numeric structure (rtol {self.tolerances['numeric_rtol']:g}) agrees: "
                   f"{yes[self.structure_matrix == self.structure_matrix_numeric]}")
        out.append(f"  u -> r identically zero: {yes[self.u_decoupled]}")
        out.append(f"  equals the model's designed S-bar: {yes[self.matches_designed]}")
        for r, d, name in zip(self.structure_matrix, self.model_designed, self.residuals):
            if tuple(r) != tuple(d):
                out.append(f"    {name}: computed {_fmt(r)}, designed {_fmt(d)}")
        iso = self.isolation
        out += ["", "Isolation of the structure matrix: "
                f"strong {yes[iso.strong]}, unidirectional strong {yes[iso.unidirectional_strong]}, "
                f"weak {yes[iso.weak]}"]
        if iso.missing_pairs:
            out.append("  unseparated ordered pairs: " + ", ".join(f"({f[i]}, {f[k]})" for i, k in iso.missing_pairs))
        a = self.afsm
        out += ["", f"AFSM: {len(a.rows)} certified rows ({sum(a.strongest)} strongest, marked *), "
                f"generator poles at -{a.pole:g} 1/s, exact arithmetic:"]
        out.append("   " + " ".join(x.rjust(w) for x in f) + "   decoupled")
        for r, st, z, g in zip(a.rows, a.strongest, a.decoupled, a.generator_strings):
            out.append(("*  " if st else "   ") + " ".join(str(v).rjust(w) for v in r)
                       + f"   {{{', '.join(z)}}}   {g}")
        if a.uncertified:
            out.append("  NOT listed (generator failed certification): " + ", ".join(map(_fmt, a.uncertified)))
        sel = self.selection
        out += [""]
        if sel.found:
            out.append(f"Designed selection: {len(sel.rows)} rows, unidirectional strong isolating"
                       f"{'' if sel.search_complete else ' (search cap reached: may not be smallest)'}:")
            out += ["  " + line for line in table(sel.rows, sel.bank.residuals)]
            out += [f"  {n}: {g}" for n, g in zip(sel.bank.residuals, sel.generator_strings)]
            out.append(f"  bank: minimal realization, {sel.bank.ss.n_states} states")
        else:
            out.append("Designed selection: no set of achievable rows is unidirectional strong isolating"
                       + ("" if sel.search_complete else " (search cap reached)"))
        for c in self.comparisons:
            out += ["", f"Comparison of {c.label} with the AFSM:"]
            for k, e in enumerate(c.entries, 1):
                out.append(f"  row {k:2d} {_fmt(e.row)}: {e.status}" + ("" if e.status == "strongest" else f": {e.reason}"))
            bad = [k for k, e in enumerate(c.entries, 1) if e.status != "strongest"]
            if bad:
                out.append(f"  {c.label} is not the strongest at row(s) {', '.join(map(str, bad))}")
            for r in c.missing_strongest:
                out.append(f"  {c.label} misses the achievable strongest row {_fmt(r)}")
        return "\n".join(out)


def analyze(model, pole: float = 1.0) -> SignatureReport:
    """Structure, AFSM, isolation and designed selection of a linear model.

    Parameters
    ----------
    model : wcopt.model.LinearModel
        Used at its nominal parameters.
    pole : float
        Pole [1/s] (> 0) of the AFSM generators' stable factors.

    Returns
    -------
    SignatureReport
        Exact analysis; only :attr:`SignatureReport.structure_matrix_numeric`
        uses a tolerance (``rtol = 1e-9``, see :func:`structure_matrix_numeric`).
        The model's ``references`` (e.g. a paper's printed matrices) are
        compared with the AFSM too.
    """
    plant, bank = model.plant(), model.filter_bank()
    form = internal_form(plant, bank)
    S = structure_matrix(form)
    y_cols, u_cols = bank.check_against(plant)
    q = bank.n_residuals
    full = connect(plant.ss, bank.ss, y_cols, u_cols, plant.indices("u"))
    Sn = structure_matrix_numeric(full.select(outputs=range(q), inputs=plant.indices("f")))
    u_dec = all(is_identically_zero(e) for g in ("u", "d") for e in form.R[g])
    afsm = achievable_signatures(plant, pole)
    faults = afsm.faults
    comps = [compare_with_reference(afsm, S, "filter bank")]
    comps += [compare_with_reference(afsm, rows, label) for label, rows in dict(model.references).items()]
    designed = tuple(tuple(int(v) for v in r) for r in model.designed)
    as_tuple = tuple(tuple(int(v) for v in r) for r in S)
    return SignatureReport(
        model.name, faults, bank.residuals, as_tuple, tuple(tuple(int(v) for v in r) for r in Sn),
        bool(u_dec), afsm, isolation_properties(S, faults), select_designed(afsm), tuple(comps),
        designed, as_tuple == designed,
        {"exact": "structure, AFSM, certification: exact rational arithmetic, no tolerance",
         "numeric_rtol": _NUMERIC_RTOL, "max_combinations": _MAX_COMBINATIONS},
    )
