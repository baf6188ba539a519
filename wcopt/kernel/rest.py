"""The at-rest check of a nonlinear model: left alone, its residuals stay at zero.

A nominal, noise-free, fault-free, command-free run from ``init`` must
leave every residual at zero: ``init`` is a steady state of the loop and the
residual filter is consistent with the plant there. A model whose ``init``
is not a steady state (or whose bank does not decouple its own trim) shows
it here, at load, instead of as a J^f that is an artefact of its start.

The run uses the model's own casadi functions (no kernel is compiled):
kernel parameter defaults, the operating point's trim at its nominal fields
and first choices, ``noise_scale = 0`` and zero noise, for
:data:`REST_DURATION_S` (at least :data:`REST_MIN_FRAMES` frames). A
residual counts as zero when ``|r_j| <= rest_tolerance[j]`` (the model's),
by default :data:`REST_RELATIVE` times its reference threshold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["REST_DURATION_S", "REST_MIN_FRAMES", "REST_RELATIVE", "REST_ABSOLUTE", "RestRun", "rest_run",
           "rest_problems"]

#: Horizon of the at-rest run [s].
REST_DURATION_S = 2.0
#: Fewest frames of the at-rest run.
REST_MIN_FRAMES = 50
#: Default tolerance: this fraction of the residual's reference threshold.
REST_RELATIVE = 1e-6
#: Default tolerance when the reference threshold is not a positive number [residual unit].
REST_ABSOLUTE = 1e-9


@dataclass(frozen=True, slots=True)
class RestRun:
    """What the at-rest run saw.

    Attributes
    ----------
    peak : ndarray, shape (n_residuals,)
        Largest ``|r_j|`` over the run (inf once the state is not finite).
    peak_time_s : ndarray, shape (n_residuals,)
        When it was reached [s].
    tolerance : ndarray, shape (n_residuals,)
        What counts as zero, per residual, in its unit.
    duration_s : float
        Horizon [s].
    diverged_at_s : float
        First time the state was not finite [s] (nan: it stayed finite).
    """

    peak: np.ndarray
    peak_time_s: np.ndarray
    tolerance: np.ndarray
    duration_s: float
    diverged_at_s: float


def _nominal_parameters(model) -> np.ndarray:
    """Kernel defaults, trimmed at the nominal operating point, without noise."""
    values = {n: float(model.param_defaults[n]) for n in model.param_names}
    op = model.declaration.operating_point
    if op is not None and op.trim is not None:
        kw = {p.name: p.nominal for p in op.fields}
        kw.update({name: allowed[0] for name, allowed in op.choices})
        values.update({k: float(v) for k, v in dict(op.trim(**kw)).items()})
    values["noise_scale"] = 0.0
    return np.array([values[n] for n in model.param_names])


def _tolerance(model) -> np.ndarray:
    if model.rest_tolerance is not None:
        return np.asarray(model.rest_tolerance, dtype=float)
    ref = np.asarray(model.thresholds, dtype=float)
    return np.where(np.isfinite(ref) & (ref > 0), REST_RELATIVE * np.abs(ref), REST_ABSOLUTE)


def rest_run(model) -> RestRun:
    """Run a nonlinear model at rest and record its largest residuals.

    Parameters
    ----------
    model : wcopt.kernel.nonlinear.NonlinearModel
        The model (its own ``init``, ``sample``, ``substep``).

    Returns
    -------
    RestRun
    """
    p = _nominal_parameters(model)[:model.sample.size1_in(3)]
    dt, n_sub = float(model.frame_s), int(model.n_substeps)
    n_frames = max(REST_MIN_FRAMES, int(round(REST_DURATION_S / dt)) + 1)
    xc, xd = (np.asarray(x, dtype=float).ravel() for x in model.init(p))
    e = np.zeros(model.sample.size1_in(2))
    nr = len(model.residuals)
    peak, peak_t, diverged = np.zeros(nr), np.zeros(nr), math.nan
    with np.errstate(all="ignore"):
        for k in range(n_frames):
            out = model.sample(xc, xd, e, p, k * dt)
            r = np.abs(np.asarray(out[2], dtype=float).ravel())
            r = np.where(np.isfinite(r), r, np.inf)
            higher = r > peak
            peak, peak_t = np.where(higher, r, peak), np.where(higher, k * dt, peak_t)
            xd, hold = np.asarray(out[0], dtype=float).ravel(), out[1]
            for i in range(n_sub):
                xc = np.asarray(model.substep(xc, hold, p, k * dt + i * dt / n_sub)[0], dtype=float).ravel()
            if not (np.all(np.isfinite(xc)) and np.all(np.isfinite(xd))):
                diverged = (k + 1) * dt
                break
    return RestRun(peak, peak_t, _tolerance(model), (n_frames - 1) * dt, diverged)


def rest_problems(model) -> list[str]:
    """Why ``model`` is not at rest when left alone (empty list: it is, or it says why not).

    Parameters
    ----------
    model : wcopt.kernel.nonlinear.NonlinearModel
        The model; a non-empty ``rest_note`` skips the check.

    Returns
    -------
    list of str
        One phrase per problem.
    """
    if model.rest_note:
        return []
    tol = _tolerance(model)
    if tol.shape != (len(model.residuals),) or not np.all(tol >= 0):
        return [f"rest_tolerance must give one number >= 0 per residual ({len(model.residuals)}), "
                f"got {model.rest_tolerance!r}"]
    run = rest_run(model)
    where = ("a nominal, noise-free, fault-free, command-free run from init")
    if math.isfinite(run.diverged_at_s):
        return [f"{where} diverges at t = {run.diverged_at_s:g} s (is init a steady state of the loop?)"]
    bad = [j for j in range(len(model.residuals)) if not run.peak[j] <= run.tolerance[j]]
    return [f"{where} leaves residual {model.residuals[j]!r} at |r| = {run.peak[j]:.3g} {model.residual_units[j]} "
            f"(t = {run.peak_time_s[j]:g} s; zero is <= {run.tolerance[j]:.3g}): init must return a steady state, "
            f"or the model states why not in rest_note (or its rest_tolerance)" for j in bad[:3]]
