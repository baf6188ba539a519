"""Pitch-rate manoeuvres: casadi expressions against independent numpy formulas."""

import math

import casadi as ca
import numpy as np
import pytest
from scipy.signal import chirp

from wcopt.errors import SpecError
from wcopt.maneuvers import (MANEUVER_KINDS, MANEUVER_PARAMS, ManeuverParams, maneuver_code,
                             pitch_rate_command, pitch_rate_command_function)

G = 9.80665
T = np.round(np.arange(0.0, 20.0 + 1e-9, 0.01), 10)
F = pitch_rate_command_function()
F_GRID = F.map(T.size)
BASE = dict(amplitude_rad_s=0.05, onset_s=2.0, width_s=1.5, dt_s=0.7, duration_s=6.0,
            f0_hz=0.1, f1_hz=4.0, n_z=2.5, v_mps=80.0, ramp_s=1.2)


def q_of(kind, t=T, **over):
    """q_c on the grid from the compiled Function (symbolic code, t and params)."""
    p = {**BASE, **over}
    vec = np.array([p[n] for n in MANEUVER_PARAMS], dtype=float)
    out = F.map(t.size)(np.full((1, t.size), maneuver_code(kind)), t[None, :],
                        np.tile(vec[:, None], (1, t.size)))
    return np.asarray(out).ravel()


def box(t, a, b):
    return ((t >= a) & (t < b)).astype(float)


def test_codes_are_the_indices():
    assert MANEUVER_KINDS == ("none", "step", "doublet", "3211", "sweep", "pullup", "pushover")
    assert [maneuver_code(k) for k in MANEUVER_KINDS] == list(range(7))


def test_none_is_zero_and_step_is_held_for_duration():
    assert np.all(q_of("none") == 0.0)
    q = q_of("step")
    np.testing.assert_array_equal(q, 0.05 * box(T, 2.0, 8.0))
    assert q[T == 2.0] == 0.05 and q[T == 8.0] == 0.0 and q[T == 1.99] == 0.0


def test_doublet_and_3211_edges():
    A, t0, w, dt = 0.05, 2.0, 1.5, 0.7
    np.testing.assert_array_equal(q_of("doublet"), A * box(T, t0, t0 + w) - A * box(T, t0 + w, t0 + 2 * w))
    # 3-2-1-1 from its switching times: +A on [0,3dt), -A on [3dt,5dt), +A on [5dt,6dt), -A on [6dt,7dt)
    edges = t0 + dt * np.array([0.0, 3.0, 5.0, 6.0, 7.0])
    ref = np.zeros_like(T)
    for (a, b), s in zip(zip(edges[:-1], edges[1:]), (1, -1, 1, -1)):
        ref[(T >= a) & (T < b)] = s * A
    q = q_of("3211")
    np.testing.assert_allclose(q, ref, atol=0)
    # net area of a 3-2-1-1 is A (3 - 2 + 1 - 1) dt = A dt
    assert np.sum(q) * 0.01 == pytest.approx(A * dt, abs=2 * A * 0.01)


@pytest.mark.parametrize("f0, f1", [(0.1, 4.0), (5.0, 0.05), (0.5, 0.5)])
def test_sweep_matches_scipy_logarithmic_chirp(f0, f1):
    A, t0, D = 0.05, 2.0, 6.0
    q = q_of("sweep", f0_hz=f0, f1_hz=f1)
    tau = T - t0
    on = (tau >= 0) & (tau < D)
    if f0 == f1:
        ref = A * np.sin(2 * np.pi * f0 * tau)
    else:  # scipy's chirp is cos(phase + phi); phi = -90 deg gives sin(phase)
        ref = A * chirp(tau, f0=f0, t1=D, f1=f1, method="logarithmic", phi=-90.0)
    np.testing.assert_allclose(q[on], ref[on], atol=1e-9 * A + 1e-12)
    assert np.all(q[~on] == 0.0)


def test_sweep_zero_crossings_are_at_the_closed_form_times():
    # phase 2 pi f0 D (r^(t/D) - 1) / ln r = k pi  <=>  t_k = D ln(1 + k ln r / (2 f0 D)) / ln r
    f0, f1, D = 0.2, 2.0, 10.0
    t = np.linspace(0.0, D, 400001)
    q = q_of("sweep", t=t, onset_s=0.0, duration_s=D, f0_hz=f0, f1_hz=f1)
    s = np.signbit(q[1:-1])
    i = np.flatnonzero(s[1:] != s[:-1])
    # linear interpolation of each sign change
    ta, tb, qa, qb = t[1:-1][i], t[1:-1][i + 1], q[1:-1][i], q[1:-1][i + 1]
    cross = ta - qa * (tb - ta) / (qb - qa)
    ln_r = np.log(f1 / f0)
    k = np.arange(1, cross.size + 1)
    ref = D * np.log1p(k * ln_r / (2 * f0 * D)) / ln_r
    assert cross.size == int(np.floor(2 * f0 * D * (f1 / f0 - 1) / ln_r))  # 2 (phase(D) / 2 pi) half-cycles
    np.testing.assert_allclose(cross, ref, atol=1e-7)


@pytest.mark.parametrize("kind, n_z", [("pullup", 2.5), ("pushover", 0.0), ("pushover", -1.0)])
def test_pullup_pushover_level_and_cosine_transitions(kind, n_z):
    t0, r, D, V = 2.0, 1.2, 6.0, 80.0
    q_ss = G * (n_z - 1.0) / V
    q = q_of(kind, n_z=n_z)
    tau = T - t0
    ref = np.where(tau < 0, 0.0,
          np.where(tau < r, 0.5 * (1 - np.cos(np.pi * tau / r)),
          np.where(tau < r + D, 1.0,
          np.where(tau < 2 * r + D, 0.5 * (1 + np.cos(np.pi * (tau - r - D) / r)), 0.0)))) * q_ss
    np.testing.assert_allclose(q, ref, rtol=1e-12, atol=1e-15)
    hold = (tau >= r) & (tau < r + D)
    np.testing.assert_allclose(q[hold], q_ss, rtol=1e-14)
    # n_z = 1 + V q / g at the hold; halfway through the entry the command is q_ss / 2
    assert 1 + V * q[hold][0] / G == pytest.approx(n_z)
    assert q[np.isclose(T, t0 + r / 2)][0] == pytest.approx(q_ss / 2)
    # continuous (no jump bigger than the cosine's slope allows) and back to 0
    assert np.max(np.abs(np.diff(q))) <= abs(q_ss) * np.pi / (2 * r) * 0.01 * 1.001
    assert np.all(q[tau >= 2 * r + D] == 0.0)


def test_pullup_with_zero_ramp_is_a_rectangle():
    q = q_of("pullup", ramp_s=0.0, n_z=2.0, v_mps=G)
    np.testing.assert_allclose(q, 1.0 * box(T, 2.0, 8.0), atol=1e-12)


def test_symbolic_code_matches_each_fixed_code_and_unknown_code_is_zero():
    t, code, n_z = ca.SX.sym("t"), ca.SX.sym("code"), ca.SX.sym("n_z")
    sym = ca.Function("sym", [code, t, n_z], [pitch_rate_command(code, t, {**BASE, "n_z": n_z})])
    for k, kind in enumerate(MANEUVER_KINDS):
        nz = 0.0 if kind == "pushover" else 2.5
        fixed = ca.Function("fixed", [t], [pitch_rate_command(kind, t, ManeuverParams(**{**BASE, "n_z": nz}))])
        q_fixed = np.asarray(fixed.map(T.size)(T[None, :])).ravel()
        np.testing.assert_array_equal(np.asarray(sym.map(T.size)(k, T[None, :], nz)).ravel(), q_fixed)
        assert (kind == "none") == (np.max(np.abs(q_fixed)) == 0.0)
    for bad in (7, 2.5, -1):
        assert np.all(np.asarray(sym.map(T.size)(bad, T[None, :], 2.5)) == 0.0)


def test_numeric_evaluation_without_symbols():
    q = pitch_rate_command(3, 2.0 + 3.5 * 0.7, ManeuverParams(**BASE))  # in the "-A for 2 dt" pulse
    assert float(q) == -0.05
    assert float(pitch_rate_command("none", 5.0)) == 0.0


def test_every_parameter_may_be_symbolic_and_differentiable():
    syms = {n: ca.SX.sym(n) for n in MANEUVER_PARAMS}
    t, code = ca.SX.sym("t"), ca.SX.sym("code")
    q = pitch_rate_command(code, t, syms)
    pvec = ca.vertcat(*syms.values())
    dq = ca.Function("dq", [code, t, pvec], [q, ca.jacobian(q, pvec)])
    vec = np.array([BASE[n] for n in MANEUVER_PARAMS])
    i = {n: j for j, n in enumerate(MANEUVER_PARAMS)}
    # pull-up at the hold: dq/dn_z = g / V, dq/dV = -g (n_z - 1) / V^2
    val, jac = (np.asarray(v) for v in dq(5, 5.0, vec))
    assert val.item() == pytest.approx(G * 1.5 / 80.0)
    assert jac[0, i["n_z"]] == pytest.approx(G / 80.0)
    assert jac[0, i["v_mps"]] == pytest.approx(-G * 1.5 / 80.0 ** 2)
    # sweep: AD derivative wrt f1 equals a central difference, also at f1 = f0 (series branch)
    for f1 in (4.0, 0.1):
        v = vec.copy()
        v[i["f1_hz"]] = f1
        _, jac = dq(4, 6.3, v)
        h = 1e-6
        vp, vm = v.copy(), v.copy()
        vp[i["f1_hz"]] += h
        vm[i["f1_hz"]] -= h
        fd = (float(dq(4, 6.3, vp)[0]) - float(dq(4, 6.3, vm)[0])) / (2 * h)
        assert np.isfinite(np.asarray(jac)).all()
        assert float(jac[0, i["f1_hz"]]) == pytest.approx(fd, rel=1e-5, abs=1e-9)


def test_unselected_invalid_kind_does_not_leak():
    # f0 = 0 makes the sweep's log infinite; a symbolic step must stay exact
    vec = np.array([{**BASE, "f0_hz": 0.0}[n] for n in MANEUVER_PARAMS])
    assert float(F(1, 3.0, vec)) == 0.05
    assert float(F(0, 3.0, vec)) == 0.0


@pytest.mark.parametrize("call, match", [
    (lambda: pitch_rate_command("loop", 0.0), "unknown maneuver kind"),
    (lambda: pitch_rate_command(7, 0.0), "not one of 0..6"),
    (lambda: pitch_rate_command(1.5, 0.0), "not one of 0..6"),
    (lambda: pitch_rate_command("step", 0.0, {"amplitude": 1.0}), "unknown maneuver parameter"),
    (lambda: pitch_rate_command("sweep", 0.0, {"f0_hz": 0.0}), "f0_hz = 0.0 must be > 0"),
    (lambda: pitch_rate_command("doublet", 0.0, {"width_s": -1.0}), "width_s"),
    (lambda: pitch_rate_command("pullup", 0.0, {"n_z": 0.5}), "pullup needs n_z >= 1"),
    (lambda: pitch_rate_command("pushover", 0.0, {"n_z": 2.0}), "pushover needs n_z <= 1"),
    (lambda: pitch_rate_command("step", 0.0, {"onset_s": math.nan}), "NaN"),
    (lambda: pitch_rate_command("step", 0.0, [1.0]), "mapping or ManeuverParams"),
])
def test_bad_input_is_a_spec_error(call, match):
    with pytest.raises(SpecError, match=match):
        call()
