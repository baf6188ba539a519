"""The at-rest checks of a nonlinear model: left alone, its residuals stay at zero, and nothing grows.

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

At the same point, the frame map (``sample`` then ``n_substeps`` of
``substep``) is linearized exactly (casadi Jacobians, chained frame by
substep): a mode that grows, ``|lambda| > 1 +`` :data:`GROWTH_MARGIN` per
frame, and reaches a residual (its share of the residual's sensitivity above
:data:`REACH_MIN`) is an unstable residual filter or an unstable loop, and is
refused. Marginal modes (an integrator, an attitude the law holds) pass: a
nonlinear model's filter states are not told apart from its plant's, and a
quantizer's zero derivative can make a plant mode look as if it reached a
residual.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from wcopt.kernel.evaluation import sx_form

__all__ = ["REST_DURATION_S", "REST_MIN_FRAMES", "REST_RELATIVE", "REST_ABSOLUTE", "GROWTH_MARGIN", "REACH_MIN",
           "RestRun", "rest_run", "Linearization", "frame_jacobian", "growth_problems", "rest_problems"]

#: Horizon of the at-rest run [s].
REST_DURATION_S = 2.0
#: Fewest frames of the at-rest run.
REST_MIN_FRAMES = 50
#: Default tolerance: this fraction of the residual's reference threshold.
REST_RELATIVE = 1e-6
#: Default tolerance when the reference threshold is not a positive number [residual unit].
REST_ABSOLUTE = 1e-9
#: A mode grows when its eigenvalue of the frame map exceeds 1 by this much (per frame).
GROWTH_MARGIN = 1e-6
#: A mode reaches a residual when |R v| exceeds this share of |R_j| |v|.
REACH_MIN = 1e-6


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


@dataclass(frozen=True, slots=True)
class Linearization:
    """A nonlinear model's frame map linearized at rest (:func:`frame_jacobian`).

    Attributes
    ----------
    J : ndarray, shape (n_xc + n_xd, n_xc + n_xd)
        d[xc, xd](k+1) / d[xc, xd](k) at t = 0.
    R : ndarray, shape (n_residuals, n_xc + n_xd)
        dr(k) / d[xc, xd](k).
    noise_gain : float
        Largest |d(xd_next, hold, r) / de| with ``noise_scale = 0`` (0 when the
        model scales its noise by ``noise_scale``, as the contract asks).
    """

    J: np.ndarray
    R: np.ndarray
    noise_gain: float


def frame_jacobian(model) -> Linearization:
    """The frame map linearized at rest, the residuals' sensitivity to the state, and the noise left at scale 0.

    Parameters
    ----------
    model : wcopt.kernel.nonlinear.NonlinearModel
        The model (its own functions, at :func:`rest_run`'s point).

    Returns
    -------
    Linearization
    """
    p = _nominal_parameters(model)[:model.sample.size1_in(3)]
    xc0, xd0 = (np.asarray(x, dtype=float).ravel() for x in model.init(p))
    nc, nd = xc0.size, xd0.size
    sample, substep = sx_form(model.sample), sx_form(model.substep)
    sym = [ca.SX.sym(n, sample.size1_in(i)) for i, n in enumerate(("xc", "xd", "e", "p", "t"))]
    out = sample(*sym)
    x = ca.vertcat(sym[0], sym[1])
    jac_s = ca.Function("jac_sample", sym, [ca.jacobian(out[0], x), ca.jacobian(out[1], x), ca.jacobian(out[2], x),
                                            out[1], ca.jacobian(ca.vertcat(out[0], out[1], out[2]), sym[2])])
    hold = ca.SX.sym("hold", substep.size1_in(1))
    nxt = substep(sym[0], hold, sym[3], sym[4])[0]
    jac_u = ca.Function("jac_substep", [sym[0], hold, sym[3], sym[4]],
                        [ca.jacobian(nxt, sym[0]), ca.jacobian(nxt, hold), nxt])
    Jxd, Jh, R, h, E = (np.asarray(a, dtype=float) for a in jac_s(xc0, xd0, np.zeros(sym[2].numel()), p, 0.0))
    M, xc = np.hstack([np.eye(nc), np.zeros((nc, nd))]), xc0
    step = float(model.frame_s) / int(model.n_substeps)
    for i in range(int(model.n_substeps)):
        A, B, xn = (np.asarray(a, dtype=float) for a in jac_u(xc, h.ravel(), p, i * step))
        M, xc = A @ M + B @ Jh, xn.ravel()
    return Linearization(np.vstack([M, Jxd]), R, float(np.max(np.abs(E), initial=0.0)))


def growth_problems(model) -> list[str]:
    """Modes of the loop linearized at rest that grow and reach a residual, and noise that ignores noise_scale.

    Parameters
    ----------
    model : wcopt.kernel.nonlinear.NonlinearModel
        The model.

    Returns
    -------
    list of str
        One phrase per growing mode (at most three).
    """
    lin = frame_jacobian(model)
    J, R = lin.J, lin.R
    if not (np.all(np.isfinite(J)) and np.all(np.isfinite(R))):
        return ["the loop linearized at rest is not finite (a derivative of sample or substep is inf or nan)"]
    problems = [] if lin.noise_gain == 0 else [
        f"with noise_scale = 0 the noise still reaches the model's outputs (gain {lin.noise_gain:.3g}): scale every "
        f"noise channel by the kernel parameter noise_scale, as the contract asks"]
    lam, V = np.linalg.eig(J)
    norms = np.linalg.norm(R, axis=1)
    for i in np.argsort(-np.abs(lam)):
        if not abs(lam[i]) > 1 + GROWTH_MARGIN:
            break
        v = V[:, i]
        reach = np.abs(R @ v) / np.maximum(norms * np.linalg.norm(v), 1e-300)
        hit = [model.residuals[j] for j in np.flatnonzero(reach > REACH_MIN)]
        rate = math.log(abs(lam[i])) / float(model.frame_s)
        if hit and not any(f"{rate:.3g} 1/s" in q for q in problems):      # a complex pair once
            problems.append(f"the loop linearized at rest has a mode growing as exp({rate:.3g} 1/s * t) "
                            f"(|lambda| = {abs(lam[i]):.6g} per frame) that reaches residual(s) {', '.join(hit)}: "
                            f"an unstable residual filter?")
    return problems[:3]


def rest_problems(model) -> list[str]:
    """Why ``model`` is not at rest when left alone (empty list: it is, or it says why not).

    Checks that no mode grows (:func:`growth_problems`), then that the
    at-rest run leaves the residuals at zero (:func:`rest_run`).

    Parameters
    ----------
    model : wcopt.kernel.nonlinear.NonlinearModel
        The model; a non-empty ``rest_note`` skips the at-rest run (not the
        growth check).

    Returns
    -------
    list of str
        One phrase per problem.
    """
    growing = growth_problems(model)
    if growing or model.rest_note:
        return growing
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
