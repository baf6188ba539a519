"""Residual evaluation (eq. 16), decision (eq. 17) and isolation (eq. 19).

Narendra evaluation, discretized exactly for a zero-order hold of ``|r|``
over each sample interval ``T``::

    z[k+1]     = w z[k] + (1 - w)/gamma |r[k]|,     w = exp(-gamma T)
    theta[k]   = alpha |r[k]| + beta z[k]

so the integral term has DC gain exactly ``1/gamma`` and, for a constant
``|r|``, ``theta -> (alpha + beta/gamma) |r|``.

Decision: ``varsigma_j = 1`` when ``theta_j >= J_th,j`` (eq. 17; the paper's
threshold interval is printed reversed, the right one is J^f < J_th <= J^d).

Isolation: the latched signature (which residuals ever fired) is compared
with each column of S-bar; ``-1`` entries are "don't care" (the residual may
fire transiently), so a column matches when it agrees on every 0/1 entry.
Exactly one match isolates that fault; none or several give ``"unknown"``;
an all-zero signature gives ``"none"`` (no fault detected).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.signal import lfilter

from wcopt.errors import SpecError

__all__ = ["narendra", "narendra_step", "narendra_weights", "decide", "match_columns", "isolate", "Evaluation", "evaluate"]


def _check_weights(alpha: float, beta: float, gamma: float, sample_time_s: float) -> None:
    if not (alpha >= 0 and beta >= 0 and math.isfinite(alpha) and math.isfinite(beta)):
        raise SpecError(f"alpha and beta must be finite and >= 0 (got {alpha}, {beta})")
    if not (gamma > 0 and math.isfinite(gamma)):
        raise SpecError(f"gamma must be finite and > 0 (got {gamma})")
    if not (sample_time_s > 0 and math.isfinite(sample_time_s)):
        raise SpecError(f"sample_time_s must be > 0 (got {sample_time_s})")


def narendra_weights(gamma, sample_time_s: float, lib=math):
    """Coefficients ``(w, c)`` of the exact discretization: ``w = exp(-gamma T)``, ``c = (1 - w)/gamma``.

    ``c`` is computed as ``-expm1(-gamma T)/gamma``, accurate for small ``gamma T``.

    Parameters
    ----------
    gamma : float or casadi.SX
        Forgetting factor [1/s].
    sample_time_s : float
        Sample time T [s].
    lib : module
        Where ``exp`` and ``expm1`` come from: :mod:`math` (default),
        :mod:`numpy` or :mod:`casadi` (a symbolic graph for the kernels).

    Returns
    -------
    w : same type as ``gamma``
        Decay of the integral state per sample (-).
    c : same type as ``gamma``
        Weight of ``|r|`` in the integral state [s].
    """
    return lib.exp(-gamma * sample_time_s), -lib.expm1(-gamma * sample_time_s) / gamma


def narendra_step(abs_r, z, alpha, beta, gamma, sample_time_s: float, lib=math):
    """One sample of eq. (16): ``theta[k]`` and the next integral state ``z[k+1]``.

    The same arithmetic as :func:`narendra` (which filters a whole record);
    the nonlinear kernels are generated from this step, applied by wcopt to
    the residuals a model returns.

    Parameters
    ----------
    abs_r : float, ndarray or casadi.SX
        ``|r[k]|``, in the residual's unit.
    z : same type as ``abs_r``
        Integral state ``z[k]`` (0 at t = 0) [unit s].
    alpha, beta, gamma : float or casadi.SX
        Weights (alpha [-], beta and gamma [1/s]).
    sample_time_s : float
        Sample time T [s].
    lib : module
        :mod:`math`, :mod:`numpy` or :mod:`casadi` (see :func:`narendra_weights`).

    Returns
    -------
    theta : same type as ``abs_r``
        ``alpha |r[k]| + beta z[k]``, in the residual's unit.
    z_next : same type as ``abs_r``
        ``w z[k] + c |r[k]|``.
    """
    w, c = narendra_weights(gamma, sample_time_s, lib)
    return alpha * abs_r + beta * z, w * z + c * abs_r


def narendra(r, alpha: float, beta: float, gamma: float, sample_time_s: float) -> np.ndarray:
    """Narendra evaluation theta of residuals, exact for held samples.

    Parameters
    ----------
    r : array_like, shape (..., n_timepts)
        Residual samples, time along the last axis, starting at t = 0 with
        a zero integral state.
    alpha : float
        Weight of the instantaneous term (>= 0).
    beta : float
        Weight of the forgetting integral (>= 0).
    gamma : float
        Forgetting factor [1/s] (> 0).
    sample_time_s : float
        Sample time T [s].

    Returns
    -------
    ndarray, same shape as ``r``
        theta in the residual's unit.

    Examples
    --------
    >>> th = narendra([[1.0] * 2001], 0.2, 0.2, 0.2, 0.01)
    >>> round(float(th[0, -1]), 4)   # 0.2 + 0.2/0.2 * (1 - exp(-4)) = 1.1817
    1.1817
    """
    _check_weights(alpha, beta, gamma, sample_time_s)
    ar = np.abs(np.asarray(r, dtype=float))
    w, c = narendra_weights(gamma, sample_time_s)         # c = (1 - w)/gamma, accurate for small gamma T
    z = lfilter([0.0, c], [1.0, -w], ar, axis=-1)         # z[k] = w z[k-1] + c |r[k-1]|, z[0] = 0
    return alpha * ar + beta * z


def decide(theta, thresholds) -> np.ndarray:
    """Fault signature varsigma(t) of eq. (17): ``theta >= J_th``.

    Parameters
    ----------
    theta : array_like, shape (..., n_residuals, n_timepts)
        Evaluated residuals.
    thresholds : array_like, shape (n_residuals,)
        Thresholds J_th, in each residual's unit.

    Returns
    -------
    ndarray of bool, same shape as ``theta``
    """
    th = np.asarray(thresholds, dtype=float)
    theta = np.asarray(theta, dtype=float)
    if th.ndim != 1 or theta.shape[-2] != th.size:
        raise SpecError(f"{th.size} thresholds for {theta.shape[-2]} residuals")
    return theta >= th[:, None]


def match_columns(signature, S) -> list[int]:
    """Columns of S that a 0/1 signature matches, with -1 as "don't care".

    Parameters
    ----------
    signature : array_like of bool, shape (n_residuals,)
        Which residuals fired.
    S : array_like of int, shape (n_residuals, n_faults)
        Designed fault-signature matrix with entries in {-1, 0, 1}.

    Returns
    -------
    list of int
        Indices of the matching columns.

    Examples
    --------
    >>> match_columns([1, 0, 1], [[1, 1], [0, 1], [-1, 1]])
    [0]
    """
    sig = np.asarray(signature, dtype=bool).astype(int)
    S = np.asarray(S, dtype=int)
    if S.shape[0] != sig.size:
        raise SpecError(f"signature has {sig.size} entries, S has {S.shape[0]} rows")
    care = S != -1
    ok = np.all((S == sig[:, None]) | ~care, axis=0)
    return [int(i) for i in np.flatnonzero(ok)]


def isolate(signature, S, faults: Sequence[str]) -> str:
    """Isolated fault name of eq. (19): ``"none"``, a fault, or ``"unknown"``."""
    sig = np.asarray(signature, dtype=bool)
    if not sig.any():
        return "none"
    hits = match_columns(sig, S)
    return faults[hits[0]] if len(hits) == 1 else "unknown"


@dataclass(frozen=True, slots=True)
class Evaluation:
    """Evaluation of one scenario.

    Attributes
    ----------
    theta : ndarray, shape (n_residuals, n_timepts)
        Evaluated residuals.
    fired : tuple of str
        Residuals that reached their threshold at some time (latched).
    first_fire_s : tuple of float
        Per residual, the first time [s] theta >= J_th (nan if never).
    detection_time_s : float
        First time [s] any residual fired (nan if none did).
    isolated : str
        The isolated fault, ``"none"`` or ``"unknown"``.
    theta_max : tuple of float
        Per residual, max theta over the run.
    theta_final : tuple of float
        Per residual, theta at the last sample.
    """

    theta: np.ndarray
    fired: tuple
    first_fire_s: tuple
    detection_time_s: float
    isolated: str
    theta_max: tuple
    theta_final: tuple

    def to_dict(self) -> dict:
        """JSON-safe summary (nan becomes None; theta(t) is left out)."""
        def f(x):
            return None if not math.isfinite(x) else float(x)
        return {
            "fired": list(self.fired),
            "first_fire_s": [f(x) for x in self.first_fire_s],
            "detection_time_s": f(self.detection_time_s),
            "isolated": self.isolated,
            "theta_max": [float(x) for x in self.theta_max],
            "theta_final": [float(x) for x in self.theta_final],
        }


def evaluate(r, t, alpha: float, beta: float, gamma: float, thresholds, S,
             residuals: Sequence[str], faults: Sequence[str]) -> Evaluation:
    """Evaluate, decide and isolate one scenario.

    Parameters
    ----------
    r : array_like, shape (n_residuals, n_timepts)
        Residuals.
    t : array_like, shape (n_timepts,)
        Uniform time grid [s].
    alpha, beta, gamma : float
        Narendra weights (gamma in 1/s).
    thresholds : array_like, shape (n_residuals,)
        J_th per residual.
    S : array_like, shape (n_residuals, n_faults)
        Designed fault-signature matrix.
    residuals, faults : sequence of str
        Names.

    Returns
    -------
    Evaluation
    """
    t = np.asarray(t, dtype=float)
    r = np.asarray(r, dtype=float)
    dt = float(t[1] - t[0])
    theta = narendra(r, alpha, beta, gamma, dt)
    sig_t = decide(theta, thresholds)
    ever = np.asarray(sig_t.any(axis=1), dtype=bool)       # one per residual (numpy types .any as maybe-scalar)
    first = tuple(float(t[np.argmax(row)]) if row.any() else math.nan for row in sig_t)
    det = min((x for x in first if math.isfinite(x)), default=math.nan)
    return Evaluation(
        theta=theta,
        fired=tuple(name for name, e in zip(residuals, ever) if e),
        first_fire_s=first,
        detection_time_s=det,
        isolated=isolate(ever, S, faults),
        theta_max=tuple(float(x) for x in theta.max(axis=1)),
        theta_final=tuple(float(x) for x in theta[:, -1]),
    )
