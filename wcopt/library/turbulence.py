"""Dryden turbulence per MIL-F-8785C: parameters and form filters.

Parameters (:func:`dryden_parameters`), from MIL-F-8785C as summarised in
``model-data.md`` (source S6), with ``h`` the altitude above ground [ft]
and ``W20`` the wind speed at 20 ft (15 / 30 / 45 kt for light / moderate
/ severe):

* low altitude, ``h <= 1000 ft``: ``L_w = h``,
  ``L_u = h / (0.177 + 0.000823 h)^1.2`` [ft]; ``sigma_w = 0.1 W20``,
  ``sigma_u = sigma_w / (0.177 + 0.000823 h)^0.4``. ``h`` is clipped below
  at 10 ft, where the formulas stop making sense (``L_w -> 0``), as JSBSim
  does.
* high altitude, ``h >= 2000 ft``: ``L_u = L_w = 1750 ft``;
  ``sigma_u = sigma_w`` from the probability-of-exceedance table of
  MIL-F-8785C Fig. 7 (light = 1e-2, moderate = 1e-3, severe = 1e-5),
  linearly interpolated in altitude and held beyond its ends. The rows at
  7.5-35 kft are those of ``model-data.md``; the rows at 1750, 3750 ft and
  45-80 kft come from the same table as transcribed in JSBSim's
  ``FGWinds.cpp`` (source S6) and are not in ``model-data.md``.
* medium altitude, ``1000 < h < 2000 ft``: each of sigma_u, sigma_w, L_u,
  L_w is linearly interpolated in ``h`` between its low-altitude value at
  1000 ft and its high-altitude value at 2000 ft.

The MIL-HDBK-1797 forms (``2 L`` in the vertical spectrum) are not used.

Form filters (:func:`dryden_rhs`, :func:`dryden_output`). With ``V`` the
airspeed, the MIL-F-8785C one-sided spectra in circular frequency
``omega`` [rad/s] are

    Phi_u(omega) = sigma_u^2 (2 L_u / (pi V)) / (1 + (L_u omega / V)^2)
    Phi_w(omega) = sigma_w^2 (L_w / (pi V)) (1 + 3 (L_w omega / V)^2)
                   / (1 + (L_w omega / V)^2)^2

each integrating to sigma^2 over ``0 <= omega < inf``. A filter ``H``
driven by unit-intensity white noise ``eta`` (two-sided spectral density
1, ``E[eta(t) eta(s)] = delta(t - s)``) has output variance
``(1/pi) int_0^inf |H|^2 d omega``, so ``|H|^2 = pi Phi``:

    H_u(s) = sigma_u sqrt(2 L_u / V) / (1 + (L_u / V) s)
    H_w(s) = sigma_w sqrt(L_w / V) (1 + sqrt(3) (L_w / V) s) / (1 + (L_w / V) s)^2

The realization, with ``a_u = V / L_u``, ``a_w = V / L_w`` and all three
states in m/s, is

    x_u'  = -a_u x_u  + sigma_u sqrt(2 a_u) eta_u            u_g = x_u
    x_w1' = -a_w x_w1 + sigma_w sqrt(3 a_w) eta_w
    x_w2' = -a_w x_w2 + a_w x_w1                             w_g = x_w1 + (1/sqrt(3) - 1) x_w2

(``H_w = K (sqrt(3)/a_w)/(s + a_w) + K (1 - sqrt(3))/(s + a_w)^2`` with
``K = sigma_w a_w^1.5``, split into two first-order lags in series). The
outputs have no direct feedthrough. When ``V`` varies in time the response
depends on the realization; this is the one used.

Driving it from a discrete sequence: with a fixed step ``dt`` [s] and
i.i.d. ``xi_k ~ N(0, 1)`` per channel, hold ``eta = xi_k / sqrt(dt)`` over
``[t_k, t_k + dt)`` (and over every RK4 stage of that step). The held
input has the intensity of unit white noise at frequencies well below
``1/dt``; the stationary variance at the sample instants is then
``sigma_u^2 (2 / (a_u dt)) tanh(a_u dt / 2) = sigma_u^2 (1 - (a_u dt)^2/12
+ ...)`` for u_g, so ``dt << L / V`` suffices (1 ms or 10 ms for aircraft
speeds). Start the states at 0 and discard a few ``L / V`` of transient, or
draw them from the stationary covariance.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Mapping

import casadi as ca
import numpy as np

from wcopt.errors import SpecError

__all__ = ["INTENSITIES", "W20_KT", "DrydenParameters", "dryden_parameters", "dryden_rhs",
           "dryden_output"]

FT_M = 0.3048
KT_MPS = 1852.0 / 3600.0

INTENSITIES = ("light", "moderate", "severe")
W20_KT = {"light": 15.0, "moderate": 30.0, "severe": 45.0}
"""Wind speed at 20 ft [kt] of each intensity (MIL-F-8785C)."""

_MIN_H_FT = 10.0
_LOW_FT, _HIGH_FT = 1000.0, 2000.0
_L_HIGH_FT = 1750.0
# MIL-F-8785C Fig. 7, sigma [ft/s] vs altitude [ft] (rows 7.5-35 kft: model-data.md; all: JSBSim FGWinds.cpp)
_POE_ALT_FT = np.array([1750.0, 3750.0, 7500.0, 15000.0, 25000.0, 35000.0, 45000.0, 55000.0,
                        65000.0, 75000.0, 80000.0])
_POE_SIGMA_FTPS = {
    "light":    np.array([6.9, 7.4, 6.7, 4.6, 2.7, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0]),
    "moderate": np.array([9.6, 10.6, 10.1, 8.0, 6.6, 5.0, 4.2, 2.7, 0.0, 0.0, 0.0]),
    "severe":   np.array([17.6, 23.0, 23.6, 22.1, 20.0, 16.0, 15.1, 12.1, 7.9, 6.2, 5.1]),
}


@dataclass(frozen=True, slots=True)
class DrydenParameters:
    """Turbulence intensities and scale lengths of the Dryden model.

    Attributes
    ----------
    sigma_u_mps : float
        Standard deviation of the longitudinal gust u_g [m/s].
    sigma_w_mps : float
        Standard deviation of the vertical gust w_g [m/s].
    L_u_m : float
        Scale length of u_g [m].
    L_w_m : float
        Scale length of w_g [m].
    """

    sigma_u_mps: float
    sigma_w_mps: float
    L_u_m: float
    L_w_m: float

    def to_dict(self) -> dict:
        """The fields as a JSON-safe dict."""
        return {k: float(v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: Mapping) -> "DrydenParameters":
        """Inverse of :meth:`to_dict` (rejects unknown or missing keys)."""
        names = {"sigma_u_mps", "sigma_w_mps", "L_u_m", "L_w_m"}
        if set(d) != names:
            raise SpecError(f"Dryden parameters need exactly the keys {sorted(names)}, got {sorted(d)}")
        return cls(**{k: float(d[k]) for k in names})


def _low(h_ft: float, w20_ftps: float) -> tuple[float, float, float, float]:
    """Low-altitude model: (sigma_u, sigma_w [ft/s], L_u, L_w [ft])."""
    c = 0.177 + 0.000823 * h_ft
    sigma_w = 0.1 * w20_ftps
    return sigma_w / c ** 0.4, sigma_w, h_ft / c ** 1.2, h_ft


def _high(h_ft: float, intensity: str) -> tuple[float, float, float, float]:
    """High-altitude model: (sigma_u, sigma_w [ft/s], L_u, L_w [ft])."""
    sigma = float(np.interp(h_ft, _POE_ALT_FT, _POE_SIGMA_FTPS[intensity]))
    return sigma, sigma, _L_HIGH_FT, _L_HIGH_FT


def dryden_parameters(altitude_m: float, intensity: str) -> DrydenParameters:
    """Dryden intensities and scale lengths at an altitude (MIL-F-8785C).

    Parameters
    ----------
    altitude_m : float
        Altitude above ground [m], >= 0 (clipped below at 10 ft).
    intensity : {"light", "moderate", "severe"}
        Turbulence level: W20 = 15 / 30 / 45 kt, and probability of
        exceedance 1e-2 / 1e-3 / 1e-5 above 2000 ft.

    Returns
    -------
    DrydenParameters
        ``sigma_u_mps``, ``sigma_w_mps`` [m/s], ``L_u_m``, ``L_w_m`` [m].

    Raises
    ------
    SpecError
        Unknown intensity, or an altitude that is negative or not finite.

    Examples
    --------
    >>> p = dryden_parameters(15000 * 0.3048, "moderate")
    >>> round(p.sigma_w_mps, 6), round(p.L_w_m, 4)
    (2.4384, 533.4)
    """
    if intensity not in W20_KT:
        raise SpecError(f"unknown turbulence intensity {intensity!r}; use one of {list(INTENSITIES)}")
    h = float(altitude_m)
    if not math.isfinite(h) or h < 0:
        raise SpecError(f"altitude_m = {altitude_m} must be finite and >= 0")
    h_ft = max(h / FT_M, _MIN_H_FT)
    w20_ftps = W20_KT[intensity] * KT_MPS / FT_M
    vals: tuple[float, ...]
    if h_ft <= _LOW_FT:
        vals = _low(h_ft, w20_ftps)
    elif h_ft >= _HIGH_FT:
        vals = _high(h_ft, intensity)
    else:
        s = (h_ft - _LOW_FT) / (_HIGH_FT - _LOW_FT)
        lo, hi = _low(_LOW_FT, w20_ftps), _high(_HIGH_FT, intensity)
        vals = tuple((1 - s) * a + s * b for a, b in zip(lo, hi))
    su, sw, lu, lw = (v * FT_M for v in vals)
    return DrydenParameters(su, sw, lu, lw)


def _unpack(params):
    """(sigma_u, sigma_w, L_u, L_w) from DrydenParameters, a mapping or a 4-vector."""
    if isinstance(params, DrydenParameters):
        return params.sigma_u_mps, params.sigma_w_mps, params.L_u_m, params.L_w_m
    if isinstance(params, Mapping):
        try:
            return tuple(params[k] for k in ("sigma_u_mps", "sigma_w_mps", "L_u_m", "L_w_m"))
        except KeyError as e:
            raise SpecError(f"Dryden parameters lack {e.args[0]!r}") from None
    if isinstance(params, (ca.SX, ca.MX, ca.DM)):
        if params.numel() != 4:
            raise SpecError("Dryden parameter vector must have 4 entries (sigma_u, sigma_w, L_u, L_w)")
        return tuple(params[i] for i in range(4))
    vals = list(np.asarray(params, dtype=object).reshape(-1))
    if len(vals) != 4:
        raise SpecError("Dryden parameter vector must have 4 entries (sigma_u, sigma_w, L_u, L_w)")
    return tuple(vals)


def _entries(x, n: int, what: str):
    if isinstance(x, (ca.SX, ca.MX, ca.DM)):
        if x.numel() != n:
            raise SpecError(f"{what} must have {n} entries, got {x.numel()}")
        return [x[i] for i in range(n)]
    vals = list(np.asarray(x, dtype=object).reshape(-1))
    if len(vals) != n:
        raise SpecError(f"{what} must have {n} entries, got {len(vals)}")
    return vals


def dryden_rhs(xg, white, V_mps, params):
    """State derivative of the Dryden form filters.

    Parameters
    ----------
    xg : casadi column (3, 1) or sequence of 3
        Filter states ``[x_u, x_w1, x_w2]`` [m/s].
    white : casadi column (2, 1) or sequence of 2
        Unit-intensity white noise ``[eta_u, eta_w]`` [s^-1/2] (held
        ``N(0, 1) / sqrt(dt)`` in a discrete simulation).
    V_mps : float or casadi scalar
        Airspeed [m/s], > 0.
    params : DrydenParameters, mapping or 4-vector
        ``sigma_u_mps, sigma_w_mps, L_u_m, L_w_m`` (floats or casadi
        scalars, e.g. from :func:`dryden_parameters`).

    Returns
    -------
    casadi column (3, 1)
        ``xg_dot`` [m/s^2] (see the module docstring for the equations).

    Examples
    --------
    >>> p = DrydenParameters(1.0, 1.0, 100.0, 100.0)
    >>> dryden_rhs([1.0, 0.0, 0.0], [0.0, 0.0], 100.0, p)
    DM([-1, 0, 0])
    """
    x_u, x_w1, x_w2 = _entries(xg, 3, "xg")
    eta_u, eta_w = _entries(white, 2, "white")
    sigma_u, sigma_w, L_u, L_w = _unpack(params)
    a_u, a_w = V_mps / L_u, V_mps / L_w
    return ca.vertcat(-a_u * x_u + sigma_u * ca.sqrt(2.0 * a_u) * eta_u,
                      -a_w * x_w1 + sigma_w * ca.sqrt(3.0 * a_w) * eta_w,
                      -a_w * x_w2 + a_w * x_w1)


def dryden_output(xg, white, V_mps, params):
    """Gust velocities from the Dryden filter states.

    Parameters
    ----------
    xg : casadi column (3, 1) or sequence of 3
        Filter states ``[x_u, x_w1, x_w2]`` [m/s].
    white : casadi column (2, 1) or sequence of 2
        White noise (unused: the filters have no direct feedthrough; kept
        for the ``(x, u, p)`` signature).
    V_mps : float or casadi scalar
        Airspeed [m/s] (unused, same reason).
    params : DrydenParameters, mapping or 4-vector
        As for :func:`dryden_rhs` (unused, same reason).

    Returns
    -------
    tuple of two casadi scalars
        ``(u_g, w_g)`` [m/s]: longitudinal and vertical gust. Their sign
        convention (e.g. ``w_g`` positive down, along body z) is the
        caller's; the process is symmetric.

    Examples
    --------
    >>> u_g, w_g = dryden_output([1.0, 2.0, 0.0], [0.0, 0.0], 100.0, DrydenParameters(1, 1, 1, 1))
    >>> float(u_g), float(w_g)
    (1.0, 2.0)
    """
    x_u, x_w1, x_w2 = _entries(xg, 3, "xg")
    _entries(white, 2, "white")
    return ca.vertcat(x_u)[0], ca.vertcat(x_w1 + (1.0 / math.sqrt(3.0) - 1.0) * x_w2)[0]
