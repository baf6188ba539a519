"""Load checks of a linear model: what its author can get wrong and wcopt can see.

:func:`wcopt.model.loader.load_model` builds a :class:`LinearModel` once at
its nominal parameters and runs these checks on the plant and the bank; each
returns a list of one-line problems (empty: the check passed). The numerical
tolerances are stated here:

* :data:`STABILITY_MARGIN`: every eigenvalue ``z`` of the bank's realization,
  discretized at the model's ``sample_time_s`` (zero-order hold, as it is
  simulated), must have ``|z| < 1 - STABILITY_MARGIN``;
* :data:`RESPONSE_RTOL`: the realization's frequency response
  ``C (jwI - A)^-1 B + D`` must equal the exact ``Q(jw)`` within
  ``RESPONSE_RTOL`` times the largest ``|Q|`` over the grid in that entry's
  row or column;
* :data:`REST_RTOL`: at nominal parameters the residuals must decouple the
  commands, ``Q_y(jw) G_u(jw) + Q_u(jw) = 0`` within ``REST_RTOL`` times
  ``|Q_y(jw)| |G_u(jw)| + |Q_u(jw)|`` (the size of the terms that cancel),
  so that a fault-free, noise-free run with any command leaves every residual
  at zero; a model whose residuals do not says why in ``rest_note``.

The frequencies (:func:`frequency_grid`) are log-spaced from a tenth of the
slowest pole's magnitude to ten times the fastest one's, plus 0.
"""

from __future__ import annotations

import difflib
import math

import numpy as np
import sympy as sp

from wcopt.linear.filters import FilterBank, _pole_text
from wcopt.linear.lti import StateSpace, minimal_realization, s
from wcopt.linear.model import LinearModel
from wcopt.linear.plant import Plant
from wcopt.linear.simulate import discretize
from wcopt.model.contract import designed_problems

__all__ = ["STABILITY_MARGIN", "RESPONSE_RTOL", "REST_RTOL", "linear_problems", "name_problems",
           "stability_problems", "response_problems", "decoupling_problems", "frequency_grid", "frequency_response",
           "exact_response"]

#: A discrete eigenvalue of the bank must have ``|z| < 1 - STABILITY_MARGIN`` [-].
STABILITY_MARGIN = 1e-9
#: Relative tolerance of the realized bank's response against the exact Q(s) [-].
RESPONSE_RTOL = 1e-6
#: Relative tolerance of the command decoupling ``Q_y G_u + Q_u = 0`` at nominal [-].
REST_RTOL = 1e-6


def linear_problems(model: LinearModel, plant: Plant, bank: FilterBank) -> list[str]:
    """Every load check of a linear model, in order; the first failing check's problems.

    Parameters
    ----------
    model : LinearModel
        The model (its names, noise, sample time, ``rest_note``).
    plant : Plant
        Its plant at the nominal parameters.
    bank : FilterBank
        Its bank at the nominal parameters.

    Returns
    -------
    list of str
        One line each, without the model file's name; empty: all passed.
        A later check assumes the earlier ones (a stable bank, for example)
        and is not run when one fails.
    """
    for problems in (lambda: name_problems(model, plant, bank),
                     lambda: stability_problems(bank, float(model.sample_time_s)),
                     lambda: response_problems(bank),
                     lambda: decoupling_problems(model, plant, bank)):
        found = problems()
        if found:
            return found
    return []


# ------------------------------------------------------------------ names
def _unknown(what: str, key, kind: str, known) -> str:
    """``"noise_std key 'n_2' is not a noise input of the plant (['n1', 'n2']); did you mean 'n2'?"``."""
    known = list(known)
    close = difflib.get_close_matches(str(key), [str(k) for k in known], n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return f"{what} {key!r} is not {kind} ({known or 'there are none'}){hint}"


def name_problems(model: LinearModel, plant: Plant, bank: FilterBank) -> list[str]:
    """Keys that name nothing, names without a value, and matrices of the wrong shape.

    Every key of ``noise_std`` must be a noise input of the plant and every
    noise input must have one (0.0 for none: a missing entry is not taken as
    0); every key of ``parameter_bounds`` and ``parameter_units`` a declared
    parameter, and every parameter a unit; one residual unit per residual;
    each reference signature matrix one column per fault (any number of
    rows: an AFSM's candidate rows or an S-bar), entries in {-1, 0, 1};
    ``rest_note`` a text.

    Returns
    -------
    list of str
        One line per problem.
    """
    noise, params = plant.inputs["n"], list(model.parameters)
    out = [_unknown("noise_std key", k, "a noise input of the plant", noise) for k in model.noise_std if k not in noise]
    out += [f"noise input {n!r} of the plant has no noise_std entry (give {n!r}: 0.0 for a noise-free sensor)"
            for n in noise if n not in model.noise_std]
    for field in ("parameter_bounds", "parameter_units"):
        out += [_unknown(f"{field} key", k, "a declared parameter", params)
                for k in getattr(model, field) if k not in model.parameters]
    out += [f"parameter {p!r} has no unit in parameter_units (give '-' for a dimensionless one)"
            for p in params if p not in model.parameter_units]
    if len(model.residual_units) != bank.n_residuals:
        out.append(f"{len(model.residual_units)} residual_units for {bank.n_residuals} residuals")
    n_faults = len(plant.inputs["f"])
    for label, matrix in dict(model.references).items():
        try:
            m = np.asarray(matrix, dtype=object)
        except ValueError:
            m = np.asarray([None], dtype=object)
        bad = designed_problems(m) if m.ndim == 2 else ["must be a matrix (a tuple of equal rows)"]
        if bad:
            out.append(f"reference {label!r}: {bad[0].replace('designed matrix entries', 'entries')}")
        elif m.shape[1] != n_faults:      # rows: any number (an AFSM's candidate rows, or an S-bar's)
            out.append(f"reference {label!r} has {m.shape[1]} columns, expected {n_faults}, one per fault "
                       f"{list(plant.inputs['f'])}")
    if not isinstance(model.rest_note, str):
        out.append(f"rest_note must be a text, got {type(model.rest_note).__name__}")
    return out


# ------------------------------------------------------------------ stability
def _reaching(ss: StateSpace, pole: complex, names) -> list[str]:
    """The residuals whose own minimal realization has ``pole`` [1/s] (within 1e-6 relative)."""
    out = []
    for j, name in enumerate(names):
        row = minimal_realization(ss.select(outputs=[j]))
        lam = np.linalg.eigvals(row.A) if row.n_states else np.zeros(0)
        if np.any(np.abs(lam - pole) <= 1e-6 * max(1.0, abs(pole))):
            out.append(name)
    return out


def stability_problems(bank: FilterBank, sample_time_s: float) -> list[str]:
    """Discrete eigenvalues of the bank on or outside ``|z| = 1 - STABILITY_MARGIN``.

    Parameters
    ----------
    bank : FilterBank
        The bank; its realization ``ss`` is discretized
        (:func:`wcopt.linear.simulate.discretize`).
    sample_time_s : float
        The model's sample time [s].

    Returns
    -------
    list of str
        One line per offending pole: as a continuous pole [1/s], its ``|z|``
        and the residuals it reaches (or "no residual": a hidden mode, which
        rounding still excites).
    """
    ss = bank.ss
    if ss.n_states == 0:
        return []
    Ad, _ = discretize(ss, sample_time_s)
    z = np.linalg.eigvals(Ad)
    lam = np.linalg.eigvals(ss.A)
    out: list[str] = []
    seen: list[complex] = []
    for zi in z[np.abs(z) >= 1.0 - STABILITY_MARGIN]:
        pole = complex(lam[np.argmin(np.abs(np.exp(lam * sample_time_s) - zi))])
        if pole.imag < -1e-12 * max(1.0, abs(pole)) or any(abs(pole - p) <= 1e-6 * max(1.0, abs(p)) for p in seen):
            continue                                 # a conjugate, or a repeated pole: named once
        seen.append(pole)
        names = _reaching(ss, pole, bank.residuals)
        where = f"residual{'s' if len(names) > 1 else ''} {', '.join(names)}" if names else "no residual (hidden)"
        out.append(f"the residual filter is not stable: pole {_pole_text(pole)} 1/s reaches {where} "
                   f"(|z| = {abs(zi):.9g} at sample_time_s = {sample_time_s:g} s; stable needs "
                   f"|z| < 1 - {STABILITY_MARGIN:g})")
    return out


# ------------------------------------------------------------------ frequency responses
def frequency_grid(poles, per_decade: int = 8) -> np.ndarray:
    """Frequencies [rad/s] that cover a set of poles: 0, then log-spaced.

    Parameters
    ----------
    poles : array_like of complex
        Poles [1/s]; those of magnitude 0 are left out of the range (and
        then 0 is left out of the grid).
    per_decade : int
        Points per decade.

    Returns
    -------
    ndarray, shape (n_freqs,)
        From ``min|p| / 10`` to ``10 max|p|`` (1 rad/s either way when no
        pole), ascending, 0 first unless a pole is at 0.
    """
    mag = np.abs(np.asarray(poles, dtype=complex).ravel())
    at_zero = bool(np.any(mag <= 1e-12 * max(1.0, mag.max(initial=0.0))))
    mag = mag[mag > 1e-12 * max(1.0, mag.max(initial=0.0))]
    lo, hi = (mag.min() / 10, mag.max() * 10) if mag.size else (0.1, 10.0)
    n = max(2, int(math.ceil(per_decade * math.log10(hi / lo))) + 1)
    w = np.logspace(math.log10(lo), math.log10(hi), n)
    return w if at_zero else np.concatenate([[0.0], w])


def frequency_response(ss: StateSpace, omega: np.ndarray) -> np.ndarray:
    """``C (jwI - A)^-1 B + D`` of a realization.

    Returns
    -------
    ndarray of complex, shape (n_freqs, n_outputs, n_inputs)
    """
    out = np.empty((len(omega), ss.n_outputs, ss.n_inputs), dtype=complex)
    eye = np.eye(ss.n_states)
    for i, w in enumerate(omega):
        out[i] = ss.D + (ss.C @ np.linalg.solve(1j * w * eye - ss.A, ss.B) if ss.n_states else 0.0)
    return out


def exact_response(Q: sp.Matrix, omega: np.ndarray) -> np.ndarray:
    """``Q(jw)`` of an exact transfer matrix, each entry from its numerator and denominator.

    Returns
    -------
    ndarray of complex, shape (n_freqs, n_rows, n_cols)
    """
    jw = 1j * np.asarray(omega, dtype=float)
    out = np.empty((len(jw), Q.shape[0], Q.shape[1]), dtype=complex)
    for j in range(Q.shape[0]):
        for k in range(Q.shape[1]):
            num, den = sp.fraction(sp.cancel(sp.together(Q[j, k])))
            nc = [complex(c) for c in sp.Poly(num, s).all_coeffs()]
            dc = [complex(c) for c in sp.Poly(den, s).all_coeffs()]
            out[:, j, k] = np.polyval(nc, jw) / np.polyval(dc, jw)
    return out


def _poles(Q: sp.Matrix) -> list[complex]:
    """Roots of the denominators of Q's entries [1/s]."""
    out: list[complex] = []
    for e in Q:
        den = sp.fraction(sp.cancel(sp.together(e)))[1]
        if s in den.free_symbols:
            out.extend(np.roots([complex(c) for c in sp.Poly(den, s).all_coeffs()]))
    return out


def response_problems(bank: FilterBank) -> list[str]:
    """Entries where the realization ``bank.ss`` does not have the response of ``bank.Q``.

    Entry (j, k) fails at a frequency w when ``|H_jk(jw) - Q_jk(jw)|`` exceeds
    :data:`RESPONSE_RTOL` times the largest ``|Q|`` over the grid in row j
    or column k (the scale of the residual and of the input).

    Returns
    -------
    list of str
        One line per failing entry, at its worst frequency.
    """
    Q = sp.Matrix(bank.Q)
    if Q.shape != (bank.ss.n_outputs, bank.ss.n_inputs):
        return [f"the realization has {bank.ss.n_outputs} outputs and {bank.ss.n_inputs} inputs, Q has shape "
                f"{Q.shape}"]
    extra = sorted({str(x) for e in Q for x in sp.sympify(e).free_symbols} - {str(s)})
    if extra:
        return [f"Q has symbols other than s: {extra}"]
    poles = np.concatenate([np.linalg.eigvals(bank.ss.A) if bank.ss.n_states else np.zeros(0), _poles(Q)])
    omega = frequency_grid(poles)
    exact, real = exact_response(Q, omega), frequency_response(bank.ss, omega)
    peak = np.abs(exact).max(axis=0)                 # (n_rows, n_cols)
    scale = np.maximum(peak.max(axis=1, initial=0.0)[:, None], peak.max(axis=0, initial=0.0)[None, :])
    err = np.abs(real - exact) / np.where(scale > 0, scale, 1.0)
    out = []
    for j, k in zip(*np.nonzero(err.max(axis=0) > RESPONSE_RTOL)):
        i = int(np.argmax(err[:, j, k]))
        out.append(f"the realization of residual {bank.residuals[j]} from input {bank.inputs[k]} differs from Q(s) "
                   f"at {omega[i]:.6g} rad/s: {_complex_text(real[i, j, k])} instead of "
                   f"{_complex_text(exact[i, j, k])} (error {err[i, j, k]:.3g} of the largest |Q| in its row or "
                   f"column, tolerance {RESPONSE_RTOL:g})")
    return out


def _complex_text(v: complex) -> str:
    return f"{v.real:.6g}" if abs(v.imag) <= 1e-12 * max(abs(v), 1e-300) else f"{v.real:.6g}{v.imag:+.6g}j"


# ------------------------------------------------------------------ rest: the command decoupled at nominal
def decoupling_problems(model: LinearModel, plant: Plant, bank: FilterBank) -> list[str]:
    """Residuals that a command moves at nominal parameters (skipped when ``model.rest_note`` says why).

    The frequency-domain form of "a nominal, noise-free, fault-free run with a
    unit step on each command leaves every residual at zero":
    ``R_u(jw) = Q_y(jw) G_u(jw) + Q_u(jw) = 0`` at the grid of
    :func:`frequency_grid` over the plant's and the bank's poles, within
    :data:`REST_RTOL` of ``|Q_y| |G_u| + |Q_u|``.

    Returns
    -------
    list of str
        One line per (residual, command) pair that is not decoupled, with
        its steady value after a unit step when the plant has no pole at 0.
    """
    commands = plant.inputs["u"]
    if model.rest_note or not commands:
        return []
    y_cols, u_cols = bank.check_against(plant)
    Gu = plant.ss_of("u")
    poles = np.concatenate([np.linalg.eigvals(M) for M in (Gu.A, bank.ss.A) if M.shape[0]] or [np.zeros(0)])
    omega = frequency_grid(poles)
    omega = omega[[not np.any(np.abs(1j * w - poles) <= 1e-9 * max(1.0, w)) for w in omega]]
    H, G = frequency_response(bank.ss, omega), frequency_response(Gu, omega)
    Qy, Qu = H[:, :, y_cols], H[:, :, u_cols]
    R = Qy @ G + Qu
    size = np.abs(Qy) @ np.abs(G) + np.abs(Qu)
    err = np.abs(R) / np.where(size > 0, size, 1.0)
    out = []
    for j, k in zip(*np.nonzero(err.max(axis=0) > REST_RTOL)):
        i = int(np.argmax(err[:, j, k]))
        steady = (f"; a unit step on it leaves {bank.residuals[j]} at {R[0, j, k].real:.6g} in steady state"
                  if omega[0] == 0.0 and err[0, j, k] > REST_RTOL else "")
        out.append(f"residual {bank.residuals[j]} does not decouple the command {commands[k]} at nominal "
                   f"parameters: |R_u| = {abs(R[i, j, k]):.3g} at {omega[i]:.6g} rad/s, {err[i, j, k]:.3g} of the "
                   f"terms that should cancel (tolerance {REST_RTOL:g}){steady}; if that is intended, say why in "
                   "LinearModel(rest_note=...)")
    return out
