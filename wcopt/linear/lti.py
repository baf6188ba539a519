"""Linear time-invariant building blocks: state space and exact transfer matrices.

Two representations live side by side:

* :class:`StateSpace`, numeric ``(A, B, C, D)`` in continuous time, used for
  simulation;
* exact transfer matrices, ``sympy.Matrix`` of rational functions in the
  Laplace variable :data:`s` with rational coefficients, used for the
  fault-signature analysis, where an entry must be decided to be *identically*
  zero without a tolerance.

Conversions: :func:`ss_to_tf` (exact, from the rationalized matrices),
:func:`tf_to_ss` (a realization, entry by entry, then made minimal),
:func:`minimal_realization` (numerical, via orthonormal Krylov bases).

Numerical tolerances are stated where they are used: rank decisions use
``rtol * max(1, norm)`` with ``rtol = 1e-9`` unless given.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from wcopt.errors import ModelError

__all__ = [
    "s",
    "StateSpace",
    "rational",
    "ss_to_tf",
    "tf_to_ss",
    "minimal_realization",
    "dc_gain",
    "markov_parameters",
    "is_identically_zero",
]

#: The Laplace variable of every exact transfer matrix in wcopt.
s = sp.Symbol("s")

_RANK_RTOL = 1e-9


def rational(value) -> sp.Rational:
    """Convert a number to an exact rational, keeping its decimal meaning.

    ``1.3`` becomes ``13/10`` (not the binary value of the double), so a
    parameter typed as a decimal is used exactly in the symbolic analysis.

    Parameters
    ----------
    value : float, int or sympy number
        The value to convert. Must be finite.

    Returns
    -------
    sympy.Rational
        The exact rational number.

    Examples
    --------
    >>> rational(1.3)
    13/10
    """
    if isinstance(value, sp.Basic):
        return sp.nsimplify(value, rational=True) if not value.is_Rational else value
    v = float(value)
    if not np.isfinite(v):
        raise ModelError(f"non-finite value {value!r} cannot be made rational")
    if float(int(v)) == v and abs(v) < 2**53:
        return sp.Integer(int(v))
    return sp.Rational(repr(v))


@dataclass(frozen=True, slots=True)
class StateSpace:
    """Continuous-time state-space system ``x' = A x + B w, z = C x + D w``.

    Parameters
    ----------
    A : ndarray, shape (n_states, n_states)
        State matrix [1/s].
    B : ndarray, shape (n_states, n_inputs)
        Input matrix.
    C : ndarray, shape (n_outputs, n_states)
        Output matrix.
    D : ndarray, shape (n_outputs, n_inputs)
        Feedthrough matrix.

    The constructor checks shapes and finiteness and stores read-only copies.
    A system with no state has ``A`` of shape ``(0, 0)``.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    def __post_init__(self):
        mats = {}
        for name in ("A", "B", "C", "D"):
            try:
                m = np.array(getattr(self, name), dtype=float, copy=True)
            except (TypeError, ValueError) as exc:
                raise ModelError(f"state-space matrix {name} is not numeric: {exc}") from None
            if m.ndim != 2:
                raise ModelError(f"state-space matrix {name} must be 2-D, got shape {m.shape}")
            if not np.all(np.isfinite(m)):
                raise ModelError(f"state-space matrix {name} has non-finite entries")
            m.setflags(write=False)
            mats[name] = m
        A, B, C, D = mats["A"], mats["B"], mats["C"], mats["D"]
        n = A.shape[0]
        if A.shape != (n, n):
            raise ModelError(f"A must be square, got shape {A.shape}")
        if B.shape[0] != n:
            raise ModelError(f"B has {B.shape[0]} rows but A has {n} states")
        if C.shape[1] != n:
            raise ModelError(f"C has {C.shape[1]} columns but A has {n} states")
        if D.shape != (C.shape[0], B.shape[1]):
            raise ModelError(
                f"D has shape {D.shape}, expected (n_outputs, n_inputs) = {(C.shape[0], B.shape[1])}"
            )
        for name, m in mats.items():
            object.__setattr__(self, name, m)

    @property
    def n_states(self) -> int:
        """Number of states."""
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        """Number of inputs."""
        return self.B.shape[1]

    @property
    def n_outputs(self) -> int:
        """Number of outputs."""
        return self.C.shape[0]

    def is_stable(self) -> bool:
        """Return True when every eigenvalue of A has a negative real part."""
        if self.n_states == 0:
            return True
        return bool(np.all(np.linalg.eigvals(self.A).real < 0))

    def select(self, outputs=None, inputs=None) -> "StateSpace":
        """Return the subsystem from the given input to output indices."""
        outputs = slice(None) if outputs is None else list(outputs)
        inputs = slice(None) if inputs is None else list(inputs)
        return StateSpace(self.A, self.B[:, inputs], self.C[outputs, :], self.D[outputs][:, inputs])

    def to_dict(self) -> dict:
        """JSON-safe dictionary of the four matrices."""
        return {k: getattr(self, k).tolist() for k in ("A", "B", "C", "D")}

    @classmethod
    def from_dict(cls, data: dict) -> "StateSpace":
        """Inverse of :meth:`to_dict`."""
        return cls(**{k: np.asarray(data[k], dtype=float).reshape(
            np.shape(data[k]) if np.size(data[k]) else (0, 0)) for k in ("A", "B", "C", "D")})


def ss_to_tf(sys: StateSpace) -> sp.Matrix:
    """Exact transfer matrix ``C (sI - A)^-1 B + D`` of a state-space system.

    The numeric matrices are rationalized with :func:`rational` first, so the
    result is exact for systems whose entries are decimal numbers.

    Parameters
    ----------
    sys : StateSpace
        The system.

    Returns
    -------
    sympy.Matrix, shape (n_outputs, n_inputs)
        Entries are cancelled rational functions of :data:`s`.
    """
    def rat(m):
        return sp.Matrix(m.shape[0], m.shape[1], [rational(v) for v in m.ravel()])

    D = rat(sys.D)
    if sys.n_states == 0:
        return D
    A, B, C = rat(sys.A), rat(sys.B), rat(sys.C)
    resolvent = (s * sp.eye(sys.n_states) - A).inv(method="LU")
    G = C * resolvent * B + D
    return G.applyfunc(lambda e: sp.cancel(sp.together(e)))


def _siso_realization(expr) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Controllable canonical form of one proper rational function of s."""
    num, den = sp.fraction(sp.cancel(sp.together(sp.sympify(expr))))
    num_p, den_p = sp.Poly(num, s), sp.Poly(den, s)
    if num_p.degree() > den_p.degree():
        raise ModelError(f"transfer function {expr} is improper (not realizable)")
    lead = den_p.LC()
    den_c = [float(c / lead) for c in den_p.all_coeffs()]
    n = den_p.degree()
    num_c = [float(c / lead) for c in num_p.all_coeffs()]
    num_c = [0.0] * (n + 1 - len(num_c)) + num_c
    d = num_c[0]
    if n == 0:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), d
    # strictly proper remainder: b(s) - d a(s)
    b = [num_c[i] - d * den_c[i] for i in range(1, n + 1)]
    A = np.zeros((n, n))
    A[0, :] = [-c for c in den_c[1:]]
    A[1:, :-1] = np.eye(n - 1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    C = np.array([b])
    return A, B, C, d


def tf_to_ss(G: sp.Matrix, minimal: bool = True) -> StateSpace:
    """Realize a proper transfer matrix in state space.

    Each nonzero entry gets its controllable canonical form; the blocks are
    stacked and, with ``minimal=True``, reduced by :func:`minimal_realization`.

    Parameters
    ----------
    G : sympy.Matrix, shape (n_outputs, n_inputs)
        Proper rational functions of :data:`s`.
    minimal : bool
        Reduce the stacked realization to a minimal one.

    Returns
    -------
    StateSpace
    """
    G = sp.Matrix(G)
    p, m = G.shape
    blocks = []
    D = np.zeros((p, m))
    for i in range(p):
        for j in range(m):
            if G[i, j] == 0:
                continue
            A, B, C, d = _siso_realization(G[i, j])
            D[i, j] = d
            if A.shape[0]:
                blocks.append((i, j, A, B, C))
    n = sum(b[2].shape[0] for b in blocks)
    A = np.zeros((n, n))
    B = np.zeros((n, m))
    C = np.zeros((p, n))
    k = 0
    for i, j, Ab, Bb, Cb in blocks:
        nb = Ab.shape[0]
        A[k:k + nb, k:k + nb] = Ab
        B[k:k + nb, j] = Bb[:, 0]
        C[i, k:k + nb] = Cb[0]
        k += nb
    sys = StateSpace(A, B, C, D)
    return minimal_realization(sys) if minimal else sys


def _orth_range(M: np.ndarray, rtol: float) -> np.ndarray:
    """Orthonormal basis of the column range of M (SVD, relative tolerance)."""
    if M.size == 0:
        return np.zeros((M.shape[0], 0))
    U, sv, _ = np.linalg.svd(M, full_matrices=False)
    tol = rtol * max(1.0, sv[0] if sv.size else 0.0)
    return U[:, sv > tol]


def minimal_realization(sys: StateSpace, rtol: float = _RANK_RTOL) -> StateSpace:
    """Remove uncontrollable and unobservable states (Kalman decomposition).

    The controllable subspace is spanned by the Krylov sequence
    ``[B, AB, ..., A^(n-1) B]``, orthonormalized by SVD with singular values
    below ``rtol * max(1, s_max)`` dropped; the observable part is found the
    same way on the dual system.

    Parameters
    ----------
    sys : StateSpace
        The system to reduce.
    rtol : float
        Relative rank tolerance.

    Returns
    -------
    StateSpace
        A realization of the same transfer matrix with the fewest states
        (up to the tolerance).
    """
    def controllable_part(A, B, C):
        n = A.shape[0]
        if n == 0:
            return A, B, C
        blocks = [B]
        for _ in range(n - 1):
            blocks.append(A @ blocks[-1])
        T = _orth_range(np.hstack(blocks), rtol)
        return T.T @ A @ T, T.T @ B, C @ T

    A, B, C = controllable_part(sys.A, sys.B, sys.C)
    At, Ct, Bt = controllable_part(A.T, C.T, B.T)
    return StateSpace(At.T, Bt.T, Ct.T, sys.D)


def dc_gain(sys: StateSpace) -> np.ndarray:
    """Steady-state gain ``D - C A^-1 B`` of a stable system.

    Returns
    -------
    ndarray, shape (n_outputs, n_inputs)
    """
    if sys.n_states == 0:
        return sys.D.copy()
    return sys.D - sys.C @ np.linalg.solve(sys.A, sys.B)


def markov_parameters(sys: StateSpace) -> np.ndarray:
    """``D, CB, CAB, ..., CA^(n-1)B`` stacked.

    A transfer matrix entry is identically zero if and only if that entry of
    every Markov parameter is zero (Cayley-Hamilton).

    Returns
    -------
    ndarray, shape (n_states + 1, n_outputs, n_inputs)
    """
    out = [sys.D]
    v = sys.B
    for _ in range(sys.n_states):
        out.append(sys.C @ v)
        v = sys.A @ v
    return np.stack(out)


def is_identically_zero(expr) -> bool:
    """Exact test that a rational function of s is identically zero."""
    return sp.cancel(sp.together(sp.sympify(expr))) == 0
