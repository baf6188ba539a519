"""Phase 1: the ternary structure matrix of a fault-to-residual transfer matrix (exact and numeric)."""

from __future__ import annotations

import numpy as np
import sympy as sp

from wcopt.errors import ModelError
from wcopt.linear.filters import InternalForm
from wcopt.linear.lti import StateSpace, dc_gain, markov_parameters, s  # noqa: F401  (s: the doctest's)
from wcopt.linear.signatures.algebra import _entry_sign

__all__ = ["structure_matrix", "structure_matrix_numeric", "NUMERIC_RTOL"]

#: Relative tolerance of :func:`structure_matrix_numeric` (dimensionless); the exact phases use none.
NUMERIC_RTOL = 1e-9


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


def structure_matrix_numeric(sys: StateSpace, rtol: float = NUMERIC_RTOL) -> np.ndarray:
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
