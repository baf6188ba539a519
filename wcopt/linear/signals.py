"""Command and fault signals as functions of time, batched over scenarios.

Every generator takes the time grid ``t`` [s], shape ``(n_timepts,)``, and
parameters that may be scalars or arrays of shape ``(n_scenarios,)``; it
returns an array of shape ``(n_scenarios, n_timepts)``. The parameters are
continuous, so a worst-case search can vary them.

Commands (in the command's unit, e.g. mm of rod position):

* ``none``: zero.
* ``step``: ``A`` from ``onset_s`` on.
* ``doublet``: ``+A`` for ``width_s``, then ``-A`` for ``width_s``, then 0.
* ``samples``: a given signal, held (zero-order) between its sample times.

Faults (in the fault input's unit; ``ramp`` in unit/s):

* ``bias`` / ``step``: ``A`` from ``onset_s`` on (for ``duration_s`` if finite).
* ``ramp`` (runaway): ``A (t - onset_s)``, optionally capped at ``limit``.
* ``drift``: ``A (1 - exp(-(t - onset_s)/time_constant_s))``.
"""

from __future__ import annotations

import numpy as np

from wcopt.errors import SpecError

__all__ = ["COMMAND_KINDS", "FAULT_KINDS", "command_signal", "fault_signal"]

COMMAND_KINDS = ("none", "step", "doublet", "samples")
FAULT_KINDS = ("bias", "step", "ramp", "drift")


def _col(v, n: int) -> np.ndarray:
    a = np.asarray(v, dtype=float).reshape(-1, 1)
    if a.shape[0] not in (1, n):
        raise SpecError(f"parameter has {a.shape[0]} values, expected 1 or {n}")
    return np.broadcast_to(a, (n, 1))


def _n_of(*params) -> int:
    return max(np.size(p) for p in params)


def command_signal(kind: str, t, amplitude=1.0, onset_s=0.0, width_s=1.0,
                   samples=None, sample_times_s=None) -> np.ndarray:
    """Command input u(t) for a batch of scenarios.

    Parameters
    ----------
    kind : {"none", "step", "doublet", "samples"}
        Signal shape.
    t : array_like, shape (n_timepts,)
        Time grid [s].
    amplitude : float or array_like, shape (n_scenarios,)
        Step or doublet amplitude, in the command's unit; scales ``samples``
        (default 1).
    onset_s : float or array_like
        Start time [s].
    width_s : float or array_like
        Width of each doublet pulse [s].
    samples, sample_times_s : array_like, optional
        For ``kind="samples"``: values and their times [s] (held between them).

    Returns
    -------
    ndarray, shape (n_scenarios, n_timepts)

    Examples
    --------
    >>> command_signal("doublet", [0.0, 0.5, 1.5, 2.5], amplitude=2.0, onset_s=0.5, width_s=1.0)
    array([[ 0.,  2., -2.,  0.]])
    """
    t = np.asarray(t, dtype=float)
    n = _n_of(amplitude, onset_s, width_s)
    A, t0, w = _col(amplitude, n), _col(onset_s, n), _col(width_s, n)
    tt = t[None, :]
    if kind == "none":
        return np.zeros((n, t.size))
    if kind == "step":
        return A * (tt >= t0)
    if kind == "doublet":
        if np.any(w <= 0):
            raise SpecError("doublet width_s must be > 0")
        return A * ((tt >= t0) & (tt < t0 + w)) - A * ((tt >= t0 + w) & (tt < t0 + 2 * w))
    if kind == "samples":
        if samples is None:
            raise SpecError("a 'samples' command needs its samples")
        vals = np.asarray(samples, dtype=float).ravel()
        times = (np.arange(vals.size) * (t[1] - t[0]) if sample_times_s is None
                 else np.asarray(sample_times_s, dtype=float).ravel())
        if times.size != vals.size or vals.size == 0:
            raise SpecError("'samples' command: samples and sample_times_s differ in length or are empty")
        if not (np.all(np.isfinite(vals)) and np.all(np.diff(times) > 0)):
            raise SpecError("'samples' command: values must be finite and times increasing")
        idx = np.clip(np.searchsorted(times, t, side="right") - 1, 0, None)
        held = np.where(t >= times[0], vals[idx], 0.0)
        return A * held[None, :]
    raise SpecError(f"unknown command kind {kind!r}; use one of {list(COMMAND_KINDS)}")


def fault_signal(kind: str, t, amplitude, onset_s, duration_s=np.inf,
                 time_constant_s=1.0, limit=np.inf) -> np.ndarray:
    """Additive fault f(t) for a batch of scenarios.

    Parameters
    ----------
    kind : {"bias", "step", "ramp", "drift"}
        Fault shape.
    t : array_like, shape (n_timepts,)
        Time grid [s].
    amplitude : float or array_like, shape (n_scenarios,)
        Size in the fault input's unit (``ramp``: unit per second).
    onset_s : float or array_like
        Time the fault appears [s].
    duration_s : float or array_like
        ``bias``/``step`` only: how long it lasts [s] (inf: permanent).
    time_constant_s : float or array_like
        ``drift`` only: time constant of the exponential drift [s].
    limit : float
        ``ramp`` only: cap on |f| in the fault's unit (e.g. a rod stop).

    Returns
    -------
    ndarray, shape (n_scenarios, n_timepts)

    Examples
    --------
    >>> fault_signal("ramp", [0.0, 1.0, 2.0, 3.0], amplitude=2.0, onset_s=1.0)
    array([[0., 0., 2., 4.]])
    """
    t = np.asarray(t, dtype=float)
    n = _n_of(amplitude, onset_s, duration_s, time_constant_s)
    A, t0 = _col(amplitude, n), _col(onset_s, n)
    tt = t[None, :]
    on = tt >= t0
    if kind in ("bias", "step"):
        dur = _col(duration_s, n)
        return A * (on & (tt < t0 + dur))
    if kind == "ramp":
        out = A * np.where(on, tt - t0, 0.0)
        return np.clip(out, -limit, limit) if np.isfinite(limit) else out
    if kind == "drift":
        tc = _col(time_constant_s, n)
        if np.any(tc <= 0):
            raise SpecError("drift time_constant_s must be > 0")
        return A * np.where(on, -np.expm1(-(np.maximum(tt - t0, 0.0)) / tc), 0.0)
    raise SpecError(f"unknown fault kind {kind!r}; use one of {list(FAULT_KINDS)}")
