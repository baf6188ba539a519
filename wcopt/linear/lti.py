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
:func:`minimal_realization` (numerical: balancing, a split of the poles by
magnitude, then orthogonal staircases).

Numerical tolerances are stated where they are used: the rank decisions of
:func:`minimal_realization` use ``rtol * norm([A_k B_k])`` of each part of
the balanced system, with ``rtol = 1e-9`` unless given.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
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


def _pow2(x: float) -> float:
    """The power of two nearest to a positive finite x (scaling by it is exact)."""
    return float(2.0 ** round(np.log2(x)))


def _scale_ports(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Power-of-two scale factors for the inputs (columns of B) and outputs (rows of C).

    Each nonzero column of B and row of C is brought near ``norm(A)`` (near 1
    when A is zero), so that a rank decision does not depend on the units of
    an input or an output. The scaling is undone on the reduced system.
    """
    ref = np.linalg.norm(A) if A.size and np.any(A) else 1.0
    cb = np.linalg.norm(B, axis=0)
    rc = np.linalg.norm(C, axis=1)
    su = np.array([_pow2(ref / v) if v > 0 else 1.0 for v in cb])
    sy = np.array([_pow2(ref / v) if v > 0 else 1.0 for v in rc])
    return su, sy


def _balance_states(A: np.ndarray, B: np.ndarray, C: np.ndarray, sweeps: int = 100) -> np.ndarray:
    """Diagonal power-of-two state scaling d balancing the system matrix [[A, B], [C, 0]].

    For each state i, the 2-norm of row i of ``[A B]`` (off the diagonal) is
    balanced against that of column i of ``[A; C]`` (LAPACK ``gebal``'s
    iteration, applied to the whole system as SLICOT ``TB01ID`` does). The
    scaled system is ``(D^-1 A D, D^-1 B, C D)`` with ``D = diag(d)``.
    """
    n = A.shape[0]
    d = np.ones(n)
    A, B, C = A.copy(), B.copy(), C.copy()
    for _ in range(sweeps):
        changed = False
        for i in range(n):
            off = np.arange(n) != i
            c = np.hypot(np.linalg.norm(A[off, i]), np.linalg.norm(C[:, i]))
            r = np.hypot(np.linalg.norm(A[i, off]), np.linalg.norm(B[i, :]))
            if c == 0.0 or r == 0.0:
                continue
            f = _pow2(np.sqrt(r / c))
            if f == 1.0 or (c * f) ** 2 + (r / f) ** 2 >= 0.95 * (c * c + r * r):
                continue
            A[:, i] *= f
            A[i, :] /= f
            C[:, i] *= f
            B[i, :] /= f
            d[i] *= f
            changed = True
        if not changed:
            break
    return d


def _controllable_staircase(A: np.ndarray, B: np.ndarray, C: np.ndarray,
                            tol: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Controllable part of (A, B, C) by the orthogonal staircase (Varga; SLICOT ``TB01UD``).

    Step j takes the SVD of the block that the previous step's states drive
    (B itself at the first step, then the sub-diagonal block of A), keeps the
    directions whose singular values exceed ``tol`` and rotates them to the
    top of the states not yet reached; it stops when a block has rank 0. The
    discarded couplings are below ``tol``, so the result is the controllable
    part of a system within ``tol`` (2-norm, per block) of the given one.
    """
    n = A.shape[0]
    A, B, C = A.copy(), B.copy(), C.copy()
    k_prev, k = 0, 0
    while k < n:
        Z = B[k:, :] if k == 0 else A[k:, k_prev:k]
        if Z.shape[1] == 0:
            break
        U, sv, _ = np.linalg.svd(Z, full_matrices=True)
        r = int(np.count_nonzero(sv > tol))
        if r == 0:
            break
        A[k:, :] = U.T @ A[k:, :]
        A[:, k:] = A[:, k:] @ U
        B[k:, :] = U.T @ B[k:, :]
        C[:, k:] = C[:, k:] @ U
        k_prev, k = k, k + r
    return A[:k, :k], B[:k, :], C[:, :k]


#: Eigenvalue groups whose magnitudes are separated by this ratio are decoupled and reduced apart.
_GAP = 4.0
#: ... and a group spanning more than this ratio is split at its widest gap if that gap is at least 1.5.
_SPREAD = 10.0


def _modal_groups(A: np.ndarray, B: np.ndarray, C: np.ndarray, kappa: float, out: list) -> None:
    """Split (A, B, C) into subsystems with eigenvalues of separated magnitudes (block diagonalization).

    The real Schur form is reordered so that the eigenvalues below a gap in
    ``|lambda|`` come first, and the coupling block is removed by a Sylvester
    equation; each part is split again while it has a gap. Appends
    ``(A_k, B_k, C_k, kappa_k)`` to ``out``, where the transfer matrix is the
    sum of the parts' and ``kappa_k`` bounds the growth of rounding errors.
    """
    n = A.shape[0]
    if n > 1:
        lam = np.linalg.eigvals(A)
        mag = np.maximum(np.abs(lam), np.finfo(float).tiny)
        floor = np.finfo(float).eps * max(np.linalg.norm(A), np.finfo(float).tiny)
        logm = np.sort(np.log(np.maximum(mag, floor)))
        gaps = np.diff(logm)
        i = int(np.argmax(gaps))
        ratio = np.exp(gaps[i])
        if ratio >= _GAP or (np.exp(logm[-1] - logm[0]) > _SPREAD and ratio >= 1.5):
            thr = float(np.exp(0.5 * (logm[i] + logm[i + 1])))
            T, Z, sdim = scipy.linalg.schur(A, output="real", sort=lambda re, im: np.hypot(re, im) <= thr)
            if 0 < sdim < n:
                T11, T12, T22 = T[:sdim, :sdim], T[:sdim, sdim:], T[sdim:, sdim:]
                X = scipy.linalg.solve_sylvester(T11, -T22, -T12)
                Bz, Cz = Z.T @ B, C @ Z
                k = kappa * (1.0 + np.linalg.norm(X, 2))
                _modal_groups(T11, Bz[:sdim] - X @ Bz[sdim:], Cz[:, :sdim], k, out)
                _modal_groups(T22, Bz[sdim:], Cz[:, :sdim] @ X + Cz[:, sdim:], k, out)
                return
    out.append((A, B, C, kappa))


def minimal_realization(sys: StateSpace, rtol: float = _RANK_RTOL) -> StateSpace:
    """Remove uncontrollable and unobservable states (Kalman decomposition).

    The method keeps every mode that is controllable and observable beyond
    the tolerance, however slow or fast it is and however its state is
    scaled:

    1. inputs and outputs are scaled by powers of two to the norm of A, and
       the states by a diagonal power-of-two similarity that balances the
       system matrix ``[[A, B], [C, 0]]`` (both undone exactly on the result);
    2. the system is split, by an ordered real Schur form and Sylvester
       equations, into decoupled parts whose eigenvalues have separated
       magnitudes (a gap of 4 in ``|lambda|``), so that slow modes are not
       judged against fast ones;
    3. in each part the controllable part is extracted by the orthogonal
       controllability staircase (SVD of B, then of each sub-diagonal block
       of A in turn), then the observable part of that by the same staircase
       on the dual; ranks are decided against ``rtol * norm([A_k B_k])``
       (``rtol * norm([A_k; C_k])``) of the part, and never below the
       rounding level of the decomposition.

    The parts have disjoint spectra, so the order of the result, the sum of
    the parts' orders, is the McMillan degree of the transfer matrix.

    Parameters
    ----------
    sys : StateSpace
        The system to reduce, continuous time; ``A`` [1/s] of shape
        ``(n_states, n_states)``, ``B`` of shape ``(n_states, n_inputs)``,
        ``C`` of shape ``(n_outputs, n_states)``, ``D`` of shape
        ``(n_outputs, n_inputs)``.
    rtol : float
        Relative rank tolerance of the staircase steps (default ``1e-9``).

    Returns
    -------
    StateSpace
        A realization of the same transfer matrix ``C (sI - A)^-1 B + D``
        (same inputs, outputs and units, ``D`` unchanged) with the fewest
        states up to the tolerance: its order is the McMillan degree, and its
        eigenvalues are the poles of the transfer matrix. ``A`` is block
        diagonal, one block per part.
    """
    if sys.n_states == 0:
        return sys
    A, B, C = sys.A, sys.B, sys.C
    su, sy = np.ones(sys.n_inputs), np.ones(sys.n_outputs)
    for _ in range(4):  # the port scales follow norm(A), which the state balancing changes
        fu, fy = _scale_ports(A, B, C)
        B, C, su, sy = B * fu, C * fy[:, None], su * fu, sy * fy
        d = _balance_states(A, B, C)
        A, B, C = A * d / d[:, None], B / d[:, None], C * d
        if np.all(d == 1.0) and np.all(fu == 1.0) and np.all(fy == 1.0):
            break
    eps = np.finfo(float).eps
    n = sys.n_states
    noise_c = 100 * n * eps * np.linalg.norm(np.hstack([A, B]))
    noise_o = 100 * n * eps * np.linalg.norm(np.vstack([A, C]))
    parts: list[tuple] = []      # (A, B, C, conditioning) of each decoupled part
    _modal_groups(A, B, C, 1.0, parts)
    reduced = []
    for Ak, Bk, Ck, kappa in parts:
        tol = max(rtol * np.linalg.norm(np.hstack([Ak, Bk])), kappa * noise_c)
        Ak, Bk, Ck = _controllable_staircase(Ak, Bk, Ck, tol)
        tol = max(rtol * np.linalg.norm(np.vstack([Ak, Ck])), kappa * noise_o)
        At, Ct, Bt = _controllable_staircase(Ak.T, Ck.T, Bk.T, tol)
        if At.shape[0]:
            reduced.append((At.T, Bt.T, Ct.T))
    if not reduced:
        return StateSpace(np.zeros((0, 0)), np.zeros((0, sys.n_inputs)), np.zeros((sys.n_outputs, 0)), sys.D)
    A = scipy.linalg.block_diag(*[r[0] for r in reduced])
    B = np.vstack([r[1] for r in reduced])
    C = np.hstack([r[2] for r in reduced])
    return StateSpace(A, B / su, C / sy[:, None], sys.D)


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
