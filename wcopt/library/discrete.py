"""Residual filters for casadi model files: exact zero-order-hold discretization of a state-space filter.

A nonlinear model (:class:`wcopt.kernel.nonlinear.NonlinearModel`) runs its
residual filter in ``sample``, once per frame of ``T`` seconds, on the vector
``v`` of what the flight computer knows at that frame (sensor samples,
commands, or nonlinear functions of them). Designed in continuous time as

    x' = A x + B v,        r = C x + D v,

and fed with ``v`` held over each frame (zero-order hold), it is exactly

    x[k+1] = Ad x[k] + Bd v[k],    r[k] = C x[k] + D v[k],
    [[Ad, Bd], [0, I]] = expm([[A, B], [0, 0]] T).

:func:`zoh_filter` computes ``Ad`` and ``Bd`` once, numerically (scipy
``expm``), when the model is built; ``A`` and ``B`` must therefore be numbers
(design the filter at the nominal plant, as a real flight computer does).
``C`` and ``D`` may be casadi expressions (e.g. of the model's parameters
``p``). The result gives the casadi expressions of ``sample``
(:meth:`DiscreteFilter.x_next`, :meth:`DiscreteFilter.r`) and the filter's
steady state for ``init`` (:meth:`DiscreteFilter.steady_state`).

Example, a first-order residual ``r = a/(s + a) (y - u)`` at 100 Hz::

    filt = zoh_filter([[-a]], [[a, -a]], [[1.0]], [[0.0, 0.0]], 0.01)
    v = ca.vertcat(y, u)
    xd_next = filt.x_next(xd[0:1], v)          # in sample
    r = filt.r(xd[0:1], v)
    xf0 = filt.steady_state(v0)                # in init: v0 the trim's filter input
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from scipy.linalg import expm

from wcopt.errors import ModelError

__all__ = ["DiscreteFilter", "zoh_filter", "STABILITY_MARGIN"]

#: A discrete filter is refused when an eigenvalue of Ad has modulus above 1 - this [-].
STABILITY_MARGIN = 1e-9


@dataclass(frozen=True, slots=True, eq=False)
class DiscreteFilter:
    """A residual filter discretized for one frame: ``x[k+1] = Ad x + Bd v``, ``r = C x + D v``.

    Attributes
    ----------
    Ad : ndarray, shape (n_states, n_states)
        State transition over one frame [-].
    Bd : ndarray, shape (n_states, n_inputs)
        Input matrix over one frame (the input held).
    C : ndarray or casadi.SX, shape (n_residuals, n_states)
        Output matrix, as given.
    D : ndarray or casadi.SX, shape (n_residuals, n_inputs)
        Feedthrough, as given.
    sample_time_s : float
        The frame T [s].
    """

    Ad: np.ndarray
    Bd: np.ndarray
    C: Any
    D: Any
    sample_time_s: float

    @property
    def n_states(self) -> int:
        """Number of filter states (rows of ``Ad``)."""
        return int(self.Ad.shape[0])

    @property
    def n_inputs(self) -> int:
        """Length of the input vector ``v`` (columns of ``Bd``)."""
        return int(self.Bd.shape[1])

    @property
    def n_residuals(self) -> int:
        """Number of residuals (rows of ``C``)."""
        return int(self.C.shape[0])

    def x_next(self, x, v):
        """The filter state at the next frame, ``Ad x + Bd v``.

        Parameters
        ----------
        x : casadi.SX, shape (n_states, 1)
            Filter state at this frame (a slice of the model's ``xd``).
        v : casadi.SX, shape (n_inputs, 1)
            Filter input at this frame, held until the next.

        Returns
        -------
        casadi.SX, shape (n_states, 1)
            The state at the next frame.
        """
        return ca.mtimes(_dm(self.Ad), x) + ca.mtimes(_dm(self.Bd), v)

    def r(self, x, v):
        """The residuals at this frame, ``C x + D v``.

        Parameters
        ----------
        x : casadi.SX, shape (n_states, 1)
            Filter state at this frame.
        v : casadi.SX, shape (n_inputs, 1)
            Filter input at this frame.

        Returns
        -------
        casadi.SX, shape (n_residuals, 1)
            The residuals, in their units.
        """
        return ca.mtimes(_matrix(self.C), x) + ca.mtimes(_matrix(self.D), v)

    def steady_state(self, v):
        """The state the filter rests in under a constant input: ``x = (I - Ad)^-1 Bd v``.

        Parameters
        ----------
        v : casadi.SX or array_like, shape (n_inputs,)
            The constant filter input (at the trim, for ``init``).

        Returns
        -------
        casadi.SX, shape (n_states, 1)
            The filter state that ``x_next`` maps to itself.
        """
        M = np.linalg.solve(np.eye(self.n_states) - self.Ad, self.Bd)
        return ca.mtimes(_dm(M), ca.vertcat(*[v[i] for i in range(self.n_inputs)]))


def zoh_filter(A, B, C, D, T: float) -> DiscreteFilter:
    """Discretize ``x' = A x + B v, r = C x + D v`` exactly for an input held over frames of T.

    Parameters
    ----------
    A : array_like of float, shape (n_states, n_states)
        Continuous state matrix [1/s]; numbers (the exponential is taken
        now). Every eigenvalue must have a negative real part.
    B : array_like of float, shape (n_states, n_inputs)
        Continuous input matrix.
    C : array_like or casadi.SX, shape (n_residuals, n_states)
        Output matrix (numbers or casadi expressions).
    D : array_like or casadi.SX, shape (n_residuals, n_inputs)
        Feedthrough (numbers or casadi expressions).
    T : float
        Frame, the model's ``frame_s`` [s].

    Returns
    -------
    DiscreteFilter
        ``Ad``, ``Bd`` from ``expm([[A, B], [0, 0]] T)``; ``C``, ``D`` as given.

    Raises
    ------
    ModelError
        Matrices that are not numbers or do not fit, a frame that is not a
        positive number, or a filter that is not stable (an eigenvalue of
        ``Ad`` of modulus above ``1 - STABILITY_MARGIN``).

    Examples
    --------
    >>> f = zoh_filter([[-2.0]], [[2.0]], [[1.0]], [[0.0]], 0.1)
    >>> round(float(f.Ad[0, 0]), 6), round(float(f.Bd[0, 0]), 6)     # exp(-0.2), 1 - exp(-0.2)
    (0.818731, 0.181269)
    """
    A_, B_ = _numeric("A", A), _numeric("B", B)
    if isinstance(T, bool) or not isinstance(T, (int, float)) or not 0 < T < np.inf:
        raise ModelError(f"zoh_filter: the frame T must be a finite number > 0 [s], got {T!r}")
    n = A_.shape[0]
    if A_.shape != (n, n) or B_.shape[0] != n:
        raise ModelError(f"zoh_filter: A has shape {A_.shape} and B {B_.shape}: need (n, n) and (n, m)")
    m = B_.shape[1]
    for label, X, cols in (("C", C, n), ("D", D, m)):
        shape = tuple(X.shape) if hasattr(X, "shape") else np.asarray(X, dtype=float).shape
        if len(shape) != 2 or shape[1] != cols:
            raise ModelError(f"zoh_filter: {label} has shape {shape}, expected (n_residuals, {cols})")
    if _rows(C) != _rows(D):
        raise ModelError(f"zoh_filter: C has {_rows(C)} rows and D {_rows(D)}: one per residual")
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A_ * T, B_ * T
    E = expm(M)
    Ad, Bd = E[:n, :n], E[:n, n:]
    radius = float(np.abs(np.linalg.eigvals(Ad)).max(initial=0.0))
    if radius > 1.0 - STABILITY_MARGIN:
        raise ModelError(f"zoh_filter: the residual filter is not stable: an eigenvalue of its discrete state "
                         f"matrix has modulus {radius:.6g} >= 1 (eigenvalues of A: "
                         f"{np.round(np.linalg.eigvals(A_), 6).tolist()})")
    return DiscreteFilter(Ad, Bd, _maybe_numeric(C), _maybe_numeric(D), float(T))


def _numeric(label: str, X) -> np.ndarray:
    """``X`` as a 2-D float array, or one line saying it must be numbers."""
    if isinstance(X, (ca.SX, ca.MX)):
        if isinstance(X, ca.SX) and X.is_constant():
            return np.array(ca.DM(X), dtype=float)
        raise ModelError(f"zoh_filter: {label} must be numbers (its exponential is computed when the model is "
                         f"built); design the filter at the nominal plant")
    try:
        out = np.array(X, dtype=float)
    except (TypeError, ValueError):
        raise ModelError(f"zoh_filter: {label} must be a matrix of numbers") from None
    if out.ndim != 2 or not np.all(np.isfinite(out)):
        raise ModelError(f"zoh_filter: {label} must be a 2-D matrix of finite numbers, got shape {out.shape}")
    return out


def _maybe_numeric(X):
    """A casadi expression as it is; anything else as a 2-D float array."""
    return X if isinstance(X, (ca.SX, ca.MX, ca.DM)) else np.atleast_2d(np.array(X, dtype=float))


def _rows(X) -> int:
    return int(X.shape[0]) if hasattr(X, "shape") else int(np.asarray(X, dtype=float).shape[0])


def _dm(M) -> ca.DM:
    """A constant matrix with its exact zeros structural (no operations on them)."""
    return ca.sparsify(ca.DM(np.asarray(M, dtype=float)))


def _matrix(X):
    """A casadi operand: a constant made structural, an expression as it is."""
    return X if isinstance(X, (ca.SX, ca.MX)) else _dm(X)
