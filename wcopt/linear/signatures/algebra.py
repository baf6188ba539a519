"""Exact rational helpers of the signature analysis: cancellation, Hurwitz test, nullspaces, rows.

Everything here is exact arithmetic in sympy over ``s``
(:data:`wcopt.linear.lti.s`): no numerical tolerance.
"""

from __future__ import annotations

import math
import zlib
from functools import lru_cache
from typing import Sequence

import numpy as np
import sympy as sp
from sympy.polys.matrices import DomainMatrix

from wcopt.linear.lti import s

__all__: list[str] = []     # private helpers of the phases of :mod:`wcopt.linear.signatures`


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


#: How ``wcopt signatures`` writes a transient-only entry (-1 inside the analysis), in its text and its JSON,
#: so that -1 in wcopt's output means only S-bar's "don't care".
TRANSIENT = "t"


def _entry(v) -> int | str:
    """A ternary entry as output shows it: 1, 0, or :data:`TRANSIENT` for -1 (transient only)."""
    return TRANSIENT if int(v) == -1 else int(v)


def _json_row(row) -> list:
    """A ternary row for JSON: ``[1, 0, "t"]``."""
    return [_entry(v) for v in row]


def _fmt(row, sbar: bool = False) -> str:
    """A ternary row as ``[ 1  0  t]``, or as an S-bar row ``[ 1  0 -1]`` (``sbar``: -1 is "don't care")."""
    return "[" + " ".join(f"{v:2d}" if sbar else f"{_entry(v)!s:>2}" for v in row) + "]"
