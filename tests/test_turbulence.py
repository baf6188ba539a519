"""Dryden turbulence: MIL-F-8785C parameters, form-filter variance and spectra."""

import math

import casadi as ca
import numpy as np
import pytest
from scipy.linalg import cholesky, solve_continuous_lyapunov

from wcopt.errors import SpecError
from wcopt.turbulence import DrydenParameters, dryden_output, dryden_parameters, dryden_rhs

FT, KT = 0.3048, 1852.0 / 3600.0
W20 = {"light": 15.0, "moderate": 30.0, "severe": 45.0}
# model-data.md, "Dryden": sigma [ft/s] at 7.5, 15, 25, 35 kft
TABLE = {"light": (6.7, 4.6, 2.7, 0.4), "moderate": (10.1, 8.0, 6.6, 5.0),
         "severe": (23.6, 22.1, 20.0, 16.0)}


def linear_model(V, p):
    """(A, B, C) of the form filters, read off the casadi functions with all inputs symbolic."""
    x, eta, v = ca.SX.sym("x", 3), ca.SX.sym("eta", 2), ca.SX.sym("V")
    ps = ca.SX.sym("p", 4)
    y = ca.vertcat(*dryden_output(x, eta, v, ps))
    f = dryden_rhs(x, eta, v, ps)
    lin = ca.Function("lin", [v, ps], [ca.jacobian(f, x), ca.jacobian(f, eta), ca.jacobian(y, x),
                                       ca.jacobian(y, eta)])
    A, B, C, D = (np.asarray(m) for m in lin(V, [p.sigma_u_mps, p.sigma_w_mps, p.L_u_m, p.L_w_m]))
    assert np.all(D == 0.0)
    return A, B, C


CASES = [(30.0, "light", 70.0), (150.0, "moderate", 85.0), (450.0, "severe", 120.0),
         (3000.0, "moderate", 150.0), (11000.0, "severe", 250.0)]


@pytest.mark.parametrize("h_ft", [50.0, 500.0, 999.0])
@pytest.mark.parametrize("intensity", ["light", "moderate", "severe"])
def test_low_altitude_formulas(h_ft, intensity):
    p = dryden_parameters(h_ft * FT, intensity)
    sigma_w = 0.1 * W20[intensity] * KT  # m/s
    c = 0.177 + 0.000823 * h_ft
    assert p.sigma_w_mps == pytest.approx(sigma_w, rel=1e-12)
    assert p.sigma_u_mps == pytest.approx(sigma_w / c ** 0.4, rel=1e-12)
    assert p.L_w_m == pytest.approx(h_ft * FT, rel=1e-12)
    assert p.L_u_m == pytest.approx(h_ft / c ** 1.2 * FT, rel=1e-12)


def test_low_altitude_at_1000_ft_is_isotropic_and_ground_is_clipped_at_10_ft():
    p = dryden_parameters(1000 * FT, "moderate")
    assert p.sigma_u_mps == pytest.approx(p.sigma_w_mps, rel=1e-3)  # 0.177 + 0.823 = 1
    assert p.L_u_m == pytest.approx(1000 * FT, rel=1e-3) and p.L_w_m == pytest.approx(1000 * FT)
    assert dryden_parameters(0.0, "light") == dryden_parameters(10 * FT, "light")


@pytest.mark.parametrize("intensity", ["light", "moderate", "severe"])
def test_high_altitude_table_and_interpolation(intensity):
    for h_kft, s in zip((7.5, 15.0, 25.0, 35.0), TABLE[intensity]):
        p = dryden_parameters(h_kft * 1000 * FT, intensity)
        assert p.sigma_u_mps == pytest.approx(s * FT, rel=1e-12)
        assert p.sigma_w_mps == pytest.approx(s * FT, rel=1e-12)
        assert p.L_u_m == pytest.approx(1750 * FT) and p.L_w_m == pytest.approx(1750 * FT)
    mid = dryden_parameters(20000 * FT, intensity)  # halfway between 15 and 25 kft
    assert mid.sigma_w_mps == pytest.approx(0.5 * (TABLE[intensity][1] + TABLE[intensity][2]) * FT)


def test_medium_altitude_is_a_linear_blend_of_1000_and_2000_ft():
    lo, hi = dryden_parameters(1000 * FT, "severe"), dryden_parameters(2000 * FT, "severe")
    for frac in (0.25, 0.5, 0.9):
        p = dryden_parameters((1000 + 1000 * frac) * FT, "severe")
        for name in ("sigma_u_mps", "sigma_w_mps", "L_u_m", "L_w_m"):
            assert getattr(p, name) == pytest.approx((1 - frac) * getattr(lo, name) + frac * getattr(hi, name))
    assert hi.L_w_m == pytest.approx(1750 * FT) and lo.L_w_m == pytest.approx(1000 * FT)
    # and it joins the high-altitude model continuously
    assert dryden_parameters(2000 * FT - 1e-6, "severe").sigma_w_mps == pytest.approx(hi.sigma_w_mps, rel=1e-6)


def test_round_trip_and_errors():
    p = dryden_parameters(300.0, "light")
    assert DrydenParameters.from_dict(p.to_dict()) == p
    with pytest.raises(SpecError, match="unknown turbulence intensity"):
        dryden_parameters(300.0, "extreme")
    with pytest.raises(SpecError, match="altitude_m"):
        dryden_parameters(-1.0, "light")
    with pytest.raises(SpecError, match="exactly the keys"):
        DrydenParameters.from_dict({"sigma_u_mps": 1.0})
    with pytest.raises(SpecError, match="4 entries"):
        dryden_rhs([0, 0, 0], [0, 0], 80.0, [1.0, 1.0, 1.0])


@pytest.mark.parametrize("h, intensity, V", CASES)
def test_stationary_variance_from_lyapunov_equals_sigma_squared(h, intensity, V):
    p = dryden_parameters(h, intensity)
    A, B, C = linear_model(V, p)
    assert np.all(np.linalg.eigvals(A).real < 0)
    P = solve_continuous_lyapunov(A, -B @ B.T)  # unit-intensity white noise
    var = np.diag(C @ P @ C.T)
    assert var[0] == pytest.approx(p.sigma_u_mps ** 2, rel=1e-9, abs=1e-6)
    assert var[1] == pytest.approx(p.sigma_w_mps ** 2, rel=1e-9, abs=1e-6)
    assert (C @ P @ C.T)[0, 1] == pytest.approx(0.0, abs=1e-12)  # u_g and w_g independent


@pytest.mark.parametrize("h, intensity, V", CASES[:3])
def test_frequency_response_matches_the_mil_f_8785c_spectra(h, intensity, V):
    # |H(j omega)|^2 = pi Phi(omega) for unit two-sided white noise, Phi one-sided
    p = dryden_parameters(h, intensity)
    A, B, C = linear_model(V, p)
    su, sw, Lu, Lw = p.sigma_u_mps, p.sigma_w_mps, p.L_u_m, p.L_w_m
    for omega in np.logspace(-3, 2, 11) * V / Lw:
        H = C @ np.linalg.solve(1j * omega * np.eye(3) - A, B)
        phi_u = su ** 2 * (2 * Lu / (np.pi * V)) / (1 + (Lu * omega / V) ** 2)
        phi_w = sw ** 2 * (Lw / (np.pi * V)) * (1 + 3 * (Lw * omega / V) ** 2) / (1 + (Lw * omega / V) ** 2) ** 2
        assert abs(H[0, 0]) ** 2 == pytest.approx(np.pi * phi_u, rel=1e-9)
        assert abs(H[1, 1]) ** 2 == pytest.approx(np.pi * phi_w, rel=1e-9)
        assert H[0, 1] == 0 and H[1, 0] == 0


def test_rhs_is_affine_in_state_and_noise():
    p = dryden_parameters(200.0, "moderate")
    A, B, _ = linear_model(90.0, p)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x, eta = rng.normal(size=3), rng.normal(size=2)
        np.testing.assert_allclose(np.asarray(dryden_rhs(x, eta, 90.0, p)).ravel(), A @ x + B @ eta,
                                   rtol=1e-13, atol=1e-13)


def test_long_realization_driven_by_held_normal_numbers_has_the_right_variance():
    """RK4 of dryden_rhs, eta = xi_k / sqrt(dt) held over each step, many seeded runs."""
    h, intensity, V = 100.0, "severe", 100.0
    p = dryden_parameters(h, intensity)
    dt, n_steps, n_runs = 0.02, 2500, 400
    x, xi, v = ca.SX.sym("x", 3), ca.SX.sym("xi", 2), ca.SX.sym("V")
    eta = xi / math.sqrt(dt)

    def f(z):
        return dryden_rhs(z, eta, v, p)
    k1 = f(x)
    k2 = f(x + dt / 2 * k1)
    k3 = f(x + dt / 2 * k2)
    k4 = f(x + dt * k3)
    x_next = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    u_g, w_g = dryden_output(x_next, eta, v, p)
    step = ca.Function("step", [x, xi, v], [x_next, ca.vertcat(u_g, w_g)])
    run = step.mapaccum("run", n_steps).map(n_runs)
    # start from the stationary distribution, so there is no transient
    A, B, C = linear_model(V, p)
    P = solve_continuous_lyapunov(A, -B @ B.T)
    rng = np.random.default_rng(20240601)
    x0 = cholesky(P + 1e-15 * np.eye(3), lower=True) @ rng.normal(size=(3, n_runs))
    noise = rng.normal(size=(2, n_steps * n_runs))
    _, y = run(x0, noise, V)
    y = np.asarray(y)
    var_u, var_w = np.mean(y[0] ** 2), np.mean(y[1] ** 2)
    # ZOH input: sample variance is sigma^2 (2 / (a dt)) tanh(a dt / 2) for u_g, within 1e-4 here
    assert V * dt / p.L_u_m < 0.05 and V * dt / p.L_w_m < 0.1
    assert var_u == pytest.approx(p.sigma_u_mps ** 2, rel=0.03)
    assert var_w == pytest.approx(p.sigma_w_mps ** 2, rel=0.03)
    assert abs(np.mean(y[0] * y[1])) < 0.03 * p.sigma_u_mps * p.sigma_w_mps
    # the correlation time of u_g is L_u / V: lag-one autocorrelation exp(-V dt / L_u)
    r1 = np.mean(y[0].reshape(n_runs, n_steps)[:, 1:] * y[0].reshape(n_runs, n_steps)[:, :-1]) / var_u
    assert r1 == pytest.approx(math.exp(-V * dt / p.L_u_m), abs=3e-3)
