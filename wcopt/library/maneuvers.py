"""Pilot manoeuvres as a pitch-rate command q_c(t), in casadi.

The pitch-rate PI law turns q_c [rad/s] into the elevator command. Every
expression here is built from casadi operations only and has no Python
branch on a symbolic value, so time, every continuous parameter and even
the manoeuvre code may be casadi ``SX`` symbols: a batched simulation kernel
compiles it once and a worst-case search varies the parameters.

Kinds (the code of a kind is its index in :data:`MANEUVER_KINDS`), with
``A = amplitude_rad_s``, ``t0 = onset_s`` and ``tau = t - t0``:

* ``none`` (0): zero.
* ``step`` (1): ``A`` for ``0 <= tau < duration_s``, then 0.
* ``doublet`` (2): ``+A`` for ``width_s``, ``-A`` for ``width_s``, then 0.
* ``3211`` (3): ``+A`` for ``3 dt_s``, ``-A`` for ``2 dt_s``, ``+A`` for
  ``dt_s``, ``-A`` for ``dt_s``, then 0 (7 ``dt_s`` in all).
* ``sweep`` (4): logarithmic sweep ``A sin(phi(tau))`` for
  ``0 <= tau < duration_s``, 0 outside, with instantaneous frequency
  ``f(tau) = f0 (f1/f0)^(tau/T)`` [Hz], ``T = duration_s``, hence
  ``phi(tau) = 2 pi f0 T ((f1/f0)^(tau/T) - 1) / ln(f1/f0)``. It starts
  at 0 with rising slope; it ends wherever the last cycle is (no taper).
* ``pullup`` (5) / ``pushover`` (6): the steady pitch rate of a symmetric
  pull-up (push-over) at load factor ``n_z`` [g] through wings-level
  flight, ``q_ss = g (n_z - 1) / v_mps`` (from ``n_z = 1 + V q / g`` with
  the flight path near horizontal; ``g = 9.80665 m/s^2``). The command
  enters with a half-cosine of ``ramp_s``, is held for ``duration_s``, and
  leaves with a mirrored half-cosine of ``ramp_s`` (so it lasts
  ``duration_s + 2 ramp_s``). Both kinds use the same formula; a
  push-over has ``n_z < 1`` (0 g gives ``q_ss = -g/V``). With a numeric
  code, a numeric ``n_z`` on the wrong side of 1 is rejected.

All intervals are closed on the left and open on the right, as in
:mod:`wcopt.signals`. The discrete kind must be one of the codes: a numeric
code outside them raises :class:`~wcopt.errors.SpecError`; a symbolic code
that is not one of them selects no kind, so q_c = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any, Mapping

import casadi as ca

from wcopt.errors import SpecError
from wcopt.library.symbolic import kind_code, numeric_value

__all__ = ["MANEUVER_KINDS", "MANEUVER_PARAMS", "G0_MPS2", "ManeuverParams", "maneuver_code",
           "pitch_rate_command", "pitch_rate_command_function"]

MANEUVER_KINDS = ("none", "step", "doublet", "3211", "sweep", "pullup", "pushover")

G0_MPS2 = 9.80665
"""Standard gravity [m/s^2] used for the pull-up / push-over pitch rate."""

# below this |ln(f1/f0) tau/T| the sweep phase uses the series of expm1(z)/z
_SERIES_EPS = 1e-6
# guards the division by ramp_s in the branch not taken when ramp_s = 0
_MIN_RAMP_S = 1e-9


@dataclass(frozen=True, slots=True)
class ManeuverParams:
    """Continuous parameters of a manoeuvre (any casadi-compatible value).

    Each field may be a float or a casadi scalar expression (``SX``/``MX``).
    A kind reads only the fields it needs (listed after each field).

    Attributes
    ----------
    amplitude_rad_s : float or casadi scalar
        Command amplitude ``A`` [rad/s]: step, doublet, 3211, sweep.
    onset_s : float or casadi scalar
        Start time ``t0`` [s]: all kinds.
    width_s : float or casadi scalar
        Width of each doublet pulse [s], >= 0.
    dt_s : float or casadi scalar
        Unit time of the 3-2-1-1 [s], >= 0.
    duration_s : float or casadi scalar
        Hold time [s] of step and pull-up/push-over, length of the sweep;
        >= 0 (``inf`` allowed for a step).
    f0_hz, f1_hz : float or casadi scalar
        Start and end frequency of the sweep [Hz], > 0 (f1 < f0 sweeps down).
    n_z : float or casadi scalar
        Load factor of the pull-up (>= 1) or push-over (<= 1) [g].
    v_mps : float or casadi scalar
        True airspeed [m/s], > 0: pull-up/push-over.
    ramp_s : float or casadi scalar
        Half-cosine entry and exit time of pull-up/push-over [s], >= 0.
    """

    amplitude_rad_s: Any = 0.02
    onset_s: Any = 1.0
    width_s: Any = 1.5
    dt_s: Any = 0.8
    duration_s: Any = 5.0
    f0_hz: Any = 0.05
    f1_hz: Any = 5.0
    n_z: Any = 2.5
    v_mps: Any = 80.0
    ramp_s: Any = 1.0


MANEUVER_PARAMS = tuple(f.name for f in fields(ManeuverParams))
"""Field names of :class:`ManeuverParams`, the order of ``p`` in
:func:`pitch_rate_command_function`."""

# (lower bound, strict) of each parameter when it is a number
_DOMAIN = {"width_s": (0.0, False), "dt_s": (0.0, False), "duration_s": (0.0, False),
           "f0_hz": (0.0, True), "f1_hz": (0.0, True), "v_mps": (0.0, True),
           "ramp_s": (0.0, False)}


def maneuver_code(kind) -> int:
    """Code of a manoeuvre kind.

    Parameters
    ----------
    kind : str or int
        A name in :data:`MANEUVER_KINDS`, or already a code.

    Returns
    -------
    int
        Index of the kind in :data:`MANEUVER_KINDS`.

    Examples
    --------
    >>> maneuver_code("3211")
    3
    """
    return kind_code(kind, MANEUVER_KINDS, "maneuver")

def _params(params) -> ManeuverParams:
    if params is None:
        return ManeuverParams()
    if isinstance(params, ManeuverParams):
        return params
    if isinstance(params, Mapping):
        unknown = set(params) - set(MANEUVER_PARAMS)
        if unknown:
            raise SpecError(f"unknown maneuver parameter(s) {sorted(unknown)}; "
                            f"use {list(MANEUVER_PARAMS)}")
        return replace(ManeuverParams(), **dict(params))
    raise SpecError(f"maneuver params must be a mapping or ManeuverParams, not {type(params).__name__}")


def _check(p: ManeuverParams, code) -> None:
    """Reject numeric parameter values outside their domain."""
    for name in MANEUVER_PARAMS:
        v = numeric_value(getattr(p, name))
        if v is None:
            continue
        if math.isnan(v):
            raise SpecError(f"maneuver parameter {name} is NaN")
        if not math.isfinite(v) and name != "duration_s":
            raise SpecError(f"maneuver parameter {name} = {v} must be finite")
        if name in _DOMAIN:
            lo, strict = _DOMAIN[name]
            if v < lo or (strict and v == lo):
                raise SpecError(f"maneuver parameter {name} = {v} must be {'>' if strict else '>='} {lo}")
    if isinstance(code, int):
        n_z = numeric_value(p.n_z)
        if n_z is not None and MANEUVER_KINDS[code] == "pullup" and n_z < 1.0:
            raise SpecError(f"a pullup needs n_z >= 1, got {n_z} (use pushover)")
        if n_z is not None and MANEUVER_KINDS[code] == "pushover" and n_z > 1.0:
            raise SpecError(f"a pushover needs n_z <= 1, got {n_z} (use pullup)")


def _box(t, a, b):
    """1 on ``a <= t < b``, 0 elsewhere."""
    return ca.if_else(t >= a, ca.if_else(t < b, 1.0, 0.0), 0.0)


def _expm1_over(z):
    """``expm1(z) / z``, continued by its series at ``z = 0``."""
    safe = ca.if_else(ca.fabs(z) < _SERIES_EPS, 1.0, z)
    return ca.if_else(ca.fabs(z) < _SERIES_EPS, 1.0 + z / 2.0 + z * z / 6.0, ca.expm1(safe) / safe)


def _half_cosine(x):
    """0 -> 1 smoothly as ``x`` goes 0 -> 1 (clipped outside)."""
    s = ca.fmin(ca.fmax(x, 0.0), 1.0)
    return 0.5 * (1.0 - ca.cos(math.pi * s))


def _shapes(t, p: ManeuverParams) -> dict:
    """q_c [rad/s] of every kind, each an expression of ``t`` and ``p``."""
    A, t0 = p.amplitude_rad_s, p.onset_s
    tau = t - t0
    w, dt = p.width_s, p.dt_s
    doublet = A * (_box(tau, 0.0, w) - _box(tau, w, 2 * w))
    r3211 = A * (_box(tau, 0.0, 3 * dt) - _box(tau, 3 * dt, 5 * dt)
                 + _box(tau, 5 * dt, 6 * dt) - _box(tau, 6 * dt, 7 * dt))
    T = p.duration_s
    # phi = 2 pi f0 tau * expm1(L tau / T) / (L tau / T), L = ln(f1/f0): exact and
    # finite for f1 = f0 (constant frequency); T = 0 is an empty window.
    x = tau / ca.if_else(T > 0, T, 1.0)
    L = ca.log(p.f1_hz / p.f0_hz)
    phase = 2.0 * math.pi * p.f0_hz * tau * _expm1_over(L * x)
    sweep = ca.if_else(_box(tau, 0.0, T) > 0, A * ca.sin(phase), 0.0)
    ramp = ca.fmax(p.ramp_s, _MIN_RAMP_S)
    q_ss = G0_MPS2 * (p.n_z - 1.0) / p.v_mps
    # ramp_s = 0: a rectangle, closed on the left like the other kinds
    envelope = ca.if_else(p.ramp_s > 0,
                          _half_cosine(tau / ramp) - _half_cosine((tau - p.ramp_s - T) / ramp),
                          _box(tau, 0.0, T))
    load = q_ss * envelope
    return {"none": 0.0, "step": A * _box(tau, 0.0, T), "doublet": doublet, "3211": r3211,
            "sweep": sweep, "pullup": load, "pushover": load}


def pitch_rate_command(code, t, params=None):
    """Pitch-rate command q_c(t) of a manoeuvre, as a casadi expression.

    Parameters
    ----------
    code : int, str or casadi scalar
        Manoeuvre kind: a code (index in :data:`MANEUVER_KINDS`), possibly
        an ``SX`` symbol, or a kind name.
    t : float or casadi scalar
        Time [s].
    params : ManeuverParams or mapping, optional
        Continuous parameters (fields of :class:`ManeuverParams`, each a
        float or a casadi scalar); missing fields take their defaults.

    Returns
    -------
    casadi scalar (SX, MX or DM)
        q_c [rad/s]. Kinds are selected by a one-hot sum
        ``sum_k if_else(code == k, q_k, 0)``, so a non-finite value in a
        kind that is not selected does not leak into the result.

    Raises
    ------
    SpecError
        Unknown kind name, numeric code out of range, unknown parameter
        name, or a numeric parameter outside its domain.

    Examples
    --------
    >>> q = pitch_rate_command("doublet", 2.0, {"amplitude_rad_s": 0.1, "onset_s": 1.0, "width_s": 1.5})
    >>> float(q)
    0.1
    >>> round(float(pitch_rate_command("pullup", 3.0, {"n_z": 2.0, "v_mps": 98.0665, "onset_s": 0.0})), 12)
    0.1
    """
    if isinstance(code, str) or numeric_value(code) is not None:
        code = maneuver_code(code)
    p = _params(params)
    _check(p, code)
    shapes = _shapes(t, p)
    if isinstance(code, int):  # a fixed kind: no selection needed
        return ca.if_else(True, shapes[MANEUVER_KINDS[code]], 0.0)
    q = 0.0
    for k, kind in enumerate(MANEUVER_KINDS[1:], start=1):
        q = q + ca.if_else(code == k, shapes[kind], 0.0)
    return q


def pitch_rate_command_function(name: str = "pitch_rate_command") -> ca.Function:
    """Compile q_c into a casadi ``Function`` of (code, t, p).

    Parameters
    ----------
    name : str
        Name of the Function.

    Returns
    -------
    casadi.Function
        Inputs ``code`` (1), ``t`` [s] (1), ``p`` (``len(MANEUVER_PARAMS)``,
        in the order of :data:`MANEUVER_PARAMS`); output ``q_c`` [rad/s].
        Use ``.map(n)`` to evaluate it on a time grid.

    Examples
    --------
    >>> f = pitch_rate_command_function()
    >>> p = [0.1, 1.0, 1.5, 0.8, 5.0, 0.05, 5.0, 2.5, 80.0, 1.0]
    >>> float(f(1, 3.0, p))
    0.1
    """
    code, t = ca.SX.sym("code"), ca.SX.sym("t")
    p = ca.SX.sym("p", len(MANEUVER_PARAMS))
    q_c = pitch_rate_command(code, t, dict(zip(MANEUVER_PARAMS, ca.vertsplit(p))))
    return ca.Function(name, [code, t, p], [q_c], ["code", "t", "p"], ["q_c"])
