"""Tests of models/rcam_aircraft.py against the figures of shared/model-data.md.

Reference values (model-data.md section 2):
- trim at sea level, 85 m/s [S2]: u 84.9905, w 1.2713 m/s, theta 0.01496,
  delta_T -0.1780, throttle 0.08208 rad (S2 uses rho = 1.225);
- trim at 80 m/s [D]: alpha 2.21 deg, delta_T -11.42 deg, throttle 0.0791 rad;
- modes at 80 m/s [D]: short period 1.78 rad/s, zeta 0.48; phugoid 0.144
  rad/s, zeta 0.10;
- pitch-rate PI with a 15 1/s actuator at 80 m/s [D]: poles -1.88 +- 2.02j.

Tolerance: half a unit in the last printed digit. The reference numbers come
from the same equations, so a correct model reproduces them to the digits
printed; anything looser would hide a changed coefficient or sign (e.g. g =
9.80665 instead of RCAM's 9.81 moves w by 0.005 m/s and fails here).
"""

import importlib.util
import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.linalg import expm

MODEL = Path(__file__).resolve().parents[1] / "models" / "rcam_aircraft.py"


@pytest.fixture(scope="module")
def rcam():
    spec = importlib.util.spec_from_file_location("rcam_aircraft_for_tests", MODEL)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def trim80(rcam):
    return rcam.trim(0.0, 80.0, rho_kgm3=1.225)


def half_lsd(printed: str) -> float:
    """Half a unit in the last digit of a printed decimal number."""
    decimals = len(printed.split(".")[1]) if "." in printed else 0
    return 0.5 * 10.0 ** (-decimals)


def close_to_printed(value, printed: str) -> bool:
    return abs(value - float(printed)) <= half_lsd(printed) + 1e-12


# ------------------------------------------------------------------ trims
@pytest.mark.parametrize("rho", [1.225, None], ids=["rho=1.225", "ISA(0 m)"])
def test_trim_sea_level_85_matches_s2(rcam, rho):
    t = rcam.trim(0.0, 85.0, rho_kgm3=rho)
    assert close_to_printed(t.u_mps, "84.9905")
    assert close_to_printed(t.w_mps, "1.2713")
    assert close_to_printed(t.theta_rad, "0.01496")
    assert close_to_printed(t.delta_T_rad, "-0.1780")
    assert close_to_printed(t.throttle_rad, "0.08208")
    assert t.theta_rad == pytest.approx(t.alpha_rad)          # level flight
    assert t.qbar_Pa == pytest.approx(0.5 * 1.225 * 85.0 ** 2, rel=1e-6)


def test_trim_80_matches_model_data(rcam, trim80):
    assert close_to_printed(math.degrees(trim80.alpha_rad), "2.21")
    assert close_to_printed(math.degrees(trim80.delta_T_rad), "-11.42")
    assert close_to_printed(trim80.throttle_rad, "0.0791")


@pytest.mark.parametrize("kw", [
    dict(altitude_m=0.0, speed_mps=85.0),
    dict(altitude_m=1500.0, speed_mps=75.0, gamma_rad=0.05),
    dict(altitude_m=3000.0, speed_mps=90.0, mass_kg=150e3, x_cg=0.31),
    dict(altitude_m=300.0, speed_mps=70.0, mass_kg=100e3, x_cg=0.15, gamma_rad=-0.05),
])
def test_trim_residual_is_zero(rcam, kw):
    t = rcam.trim(**kw)
    xdot = np.array(rcam.longitudinal_derivatives(t.x, t.delta_T_rad, t.throttle_rad,
                                                  t.condition)).ravel()
    assert np.max(np.abs(xdot)) < 1e-9
    assert t.theta_rad - t.alpha_rad == pytest.approx(kw.get("gamma_rad", 0.0), abs=1e-12)
    assert math.hypot(t.u_mps, t.w_mps) == pytest.approx(kw["speed_mps"], rel=1e-12)


def test_trim_climb_needs_more_throttle(rcam):
    level = rcam.trim(0.0, 80.0)
    climb = rcam.trim(0.0, 80.0, gamma_rad=0.05)
    # extra thrust ~ m g sin(gamma), thrust per rad = 2 m_nominal g
    assert climb.throttle_rad - level.throttle_rad == pytest.approx(math.sin(0.05) / 2, rel=0.05)


@pytest.mark.parametrize("speed, words", [
    (150.0, "throttle"),          # needs 11.4 deg of throttle, limit 10 deg
    (55.0, "lift curve"),         # trim alpha 14.7 deg, beyond 14.5 deg
    (40.0, "no trim"),            # Newton finds nothing
])
def test_trim_rejects_impossible_points(rcam, speed, words):
    with pytest.raises(ValueError, match=words):
        rcam.trim(0.0, speed)


def test_trim_round_trips_and_flags_envelope(rcam):
    t = rcam.trim(0.0, 100.0)
    assert not t.in_envelope
    assert rcam.trim(0.0, 80.0).in_envelope
    assert rcam.Trim.from_dict(t.to_dict()) == t
    with pytest.raises(ValueError):
        rcam.Trim.from_dict({**t.to_dict(), "extra": 1.0})


# ---------------------------------------------- independent re-implementation
def numpy_rcam(x, delta_T, throttle, m=120e3, xcg=0.23, rho=1.225, ug=0.0, wg=0.0):
    """model-data.md section 2, written out in numpy with full 3-D vectors."""
    cbar, S, St, lt, g = 6.6, 260.0, 64.0, 24.8, 9.81
    u, w, q, theta = x
    ua, wa = u - ug, w - wg
    VA = math.hypot(ua, wa)
    alpha = math.atan2(wa, ua)
    Q = 0.5 * rho * VA ** 2
    d = math.pi / 180
    if alpha <= 14.5 * d:
        CLwb = 5.5 * (alpha + 11.5 * d)
    else:
        CLwb = -768.5 * alpha ** 3 + 609.2 * alpha ** 2 - 155.2 * alpha + 15.212
    eps = 0.25 * (alpha + 11.5 * d)
    alpha_t = alpha - eps + delta_T + 1.3 * q * lt / VA
    CL = CLwb + 3.1 * (St / S) * alpha_t
    CD = 0.13 + 0.07 * (5.5 * alpha + 0.654) ** 2
    eta = np.array([0.0, -0.59 - 3.1 * (St * lt / (S * cbar)) * (alpha - eps), 0.0])
    Dx = np.array([[-11, 0, 5], [0, -4.03 * St * lt ** 2 / (S * cbar ** 2), 0], [1.7, 0, -11.5]])
    Du = np.array([[-0.6, 0, 0.22], [0, -3.1 * St * lt / (S * cbar), 0], [0, 0, -0.63]])
    omega = np.array([0.0, q, 0.0])
    CM = eta + (cbar / VA) * Dx @ omega + Du @ np.array([0.0, delta_T, 0.0])
    Cbs = np.array([[math.cos(alpha), 0, -math.sin(alpha)], [0, 1, 0],
                    [math.sin(alpha), 0, math.cos(alpha)]])
    FA = Cbs @ (Q * S * np.array([-CD, 0.0, -CL]))
    r_cg = np.array([xcg * cbar, 0.0, 0.10 * cbar])
    r_ac = np.array([0.12 * cbar, 0.0, 0.0])
    M = Q * S * cbar * CM + np.cross(FA, r_cg - r_ac)
    F_E = np.zeros(3)
    for y_apt in (-7.94, 7.94):
        Fi = np.array([throttle * 120e3 * g, 0.0, 0.0])
        mu = np.array([xcg * cbar - 0.0, y_apt - 0.0, 0.10 * cbar - (-1.9)])
        M = M + np.cross(mu, Fi)
        F_E = F_E + Fi
    I = m * np.array([[40.07, 0, -2.0923], [0, 64, 0], [-2.0923, 0, 99.92]])
    V = np.array([u, 0.0, w])
    Fg = m * g * np.array([-math.sin(theta), 0.0, math.cos(theta)])
    Vdot = (FA + F_E + Fg) / m - np.cross(omega, V)
    wdot = np.linalg.solve(I, M - np.cross(omega, I @ omega))
    return (CL, CD, CM[1], alpha_t, Q), np.array([Vdot[0], Vdot[2], wdot[1], q]), wdot


@pytest.mark.parametrize("alpha_deg", [3.0, 16.0], ids=["linear lift", "post-stall polynomial"])
def test_coefficients_match_numpy_reimplementation(rcam, alpha_deg):
    V, q, dT = 82.0, 0.04, -0.12
    alpha = math.radians(alpha_deg)
    (CL, CD, CM, alpha_t, _), _, _ = numpy_rcam(
        [V * math.cos(alpha), V * math.sin(alpha), q, 0.0], dT, 0.08)
    got = [float(v) for v in rcam.aero_coefficients(alpha, q, V, dT)]
    np.testing.assert_allclose(got, [CL, CD, CM], rtol=1e-13, atol=1e-15)
    assert float(rcam.tail_alpha_rad(alpha, q, V, dT)) == pytest.approx(alpha_t, rel=1e-13)


def test_derivatives_match_numpy_reimplementation(rcam):
    x = [83.0, 4.0, 0.05, 0.07]
    op = dict(mass_kg=135e3, x_cg=0.28, rho_kgm3=1.1, u_g=-3.0, w_g=1.5)
    (_, _, _, alpha_t, Q), xdot_ref, wdot3 = numpy_rcam(
        x, -0.2, 0.09, m=135e3, xcg=0.28, rho=1.1, ug=-3.0, wg=1.5)
    got = np.array(rcam.longitudinal_derivatives(x, -0.2, 0.09, op)).ravel()
    np.testing.assert_allclose(got, xdot_ref, rtol=1e-12, atol=1e-12)
    # the longitudinal restriction drops nothing: roll and yaw accelerations vanish
    assert abs(wdot3[0]) < 1e-12 and abs(wdot3[2]) < 1e-12
    ad = rcam.air_data(x, -0.2, op)
    assert float(ad.qbar_Pa) == pytest.approx(Q, rel=1e-13)
    assert float(ad.alpha_t_rad) == pytest.approx(alpha_t, rel=1e-13)


def test_sx_and_float_evaluate_identically(rcam):
    x, dT, th = [84.0, 2.5, 0.03, 0.05], -0.19, 0.085
    p = [125e3, 0.25, 1.15, 0.7, -1.2]
    direct = np.array(rcam.longitudinal_derivatives(
        x, dT, th, rcam.FlightCondition.from_vector(p))).ravel()
    f = rcam.derivatives_function()
    assert f.name() == "derivatives" and f.name_in() == ["x", "delta_T", "throttle", "p"]
    via_function = np.array(f(x, dT, th, p)).ravel()
    # same expression graph; casadi's SX may reassociate a sum, so 1 ulp is allowed
    np.testing.assert_allclose(via_function, direct, rtol=4e-16, atol=0)
    # a symbol evaluated later through its own Function gives the same numbers
    xs, ps = ca.SX.sym("x", 4), ca.SX.sym("p", 5)
    ad = rcam.air_data(xs, dT, rcam.FlightCondition.from_vector(ps))
    g = ca.Function("g", [xs, ps], [ca.vertcat(ad.alpha_rad, ad.qbar_Pa, ad.n_z_g, ad.alpha_t_rad)])
    adf = rcam.air_data(x, dT, rcam.FlightCondition.from_vector(p))
    np.testing.assert_allclose(np.array(g(x, p)).ravel(),
                               [float(v) for v in (adf.alpha_rad, adf.qbar_Pa, adf.n_z_g,
                                                   adf.alpha_t_rad)],
                               rtol=4e-16, atol=0)


def test_flight_condition_forms_agree(rcam):
    x = [80.0, 3.0, 0.0, 0.04]
    a = rcam.longitudinal_derivatives(x, -0.2, 0.08, {"mass_kg": 120e3, "x_cg": 0.23,
                                                      "altitude_m": 2000.0})
    b = rcam.longitudinal_derivatives(x, -0.2, 0.08, rcam.FlightCondition.at_altitude(2000.0))
    assert np.array_equal(np.array(a), np.array(b))
    with pytest.raises(ValueError, match="unknown"):
        rcam.longitudinal_derivatives(x, -0.2, 0.08, {"mass_kg": 1.0, "x_cg": 0.2, "rho": 1.0})


def test_gust_enters_air_relative_velocity_only(rcam):
    # with q = 0 the kinematic terms vanish, so a gust equals shifting the state
    x = np.array([80.0, 3.0, 0.0, 0.04])
    gust = np.array([-4.0, 2.0])
    with_gust = rcam.longitudinal_derivatives(
        x, -0.2, 0.08, rcam.FlightCondition(u_g_mps=gust[0], w_g_mps=gust[1]))
    shifted = rcam.longitudinal_derivatives(
        x - np.r_[gust, 0.0, 0.0], -0.2, 0.08, rcam.FlightCondition())
    np.testing.assert_allclose(np.array(with_gust), np.array(shifted), rtol=1e-13)
    # an upward gust (w_g < 0) raises alpha and the load factor
    base = rcam.air_data(x, -0.2, rcam.FlightCondition())
    up = rcam.air_data(x, -0.2, rcam.FlightCondition(w_g_mps=-5.0))
    assert float(up.alpha_rad) > float(base.alpha_rad) and float(up.n_z_g) > float(base.n_z_g)


def test_isa(rcam):
    assert float(rcam.isa_density(0.0)) == pytest.approx(1.225, abs=1e-6)
    assert float(rcam.isa_density(11000.0)) == pytest.approx(0.36392, abs=5e-5)
    assert float(rcam.speed_of_sound(0.0)) == pytest.approx(340.29, abs=0.01)
    assert float(rcam.speed_of_sound(11000.0)) == pytest.approx(295.07, abs=0.01)


# ------------------------------------------------------------------ modes
def test_modes_80_match_model_data(rcam, trim80):
    wn, zeta = rcam.short_period(trim80)
    assert close_to_printed(wn, "1.78") and close_to_printed(zeta, "0.48")
    wn, zeta = rcam.phugoid(trim80)
    assert close_to_printed(wn, "0.144") and close_to_printed(zeta, "0.10")


def test_linearize_matches_finite_differences(rcam, trim80):
    A, B = rcam.linearize(trim80)
    assert A.shape == (4, 4) and B.shape == (4, 1)
    f = rcam.derivatives_function()
    p = trim80.condition.vector()
    h = 1e-6
    for j in range(4):
        dx = np.zeros(4)
        dx[j] = h
        col = (np.array(f(trim80.x + dx, trim80.delta_T_rad, trim80.throttle_rad, p))
               - np.array(f(trim80.x - dx, trim80.delta_T_rad, trim80.throttle_rad, p))) / (2 * h)
        np.testing.assert_allclose(A[:, j], col.ravel(), rtol=1e-5, atol=1e-8)
    assert B[2, 0] < 0          # positive delta_T pitches the nose down


# ------------------------------------------------------------- pitch law
def test_pitch_law_gains(rcam):
    g = rcam.pitch_rate_pi_gains()
    assert (g.K_q_s, g.K_i, g.tau_e) == (0.8, 1.2, 0.47)
    assert g.K_q_elevator_s == pytest.approx(0.8 / 0.47)


def test_pitch_loop_poles_80(rcam, trim80):
    poles = rcam.pitch_loop_poles(trim80)
    pair = poles[np.argmin(np.abs(poles - (-1.88 + 2.02j)))]
    assert close_to_printed(pair.real, "-1.88") and close_to_printed(abs(pair.imag), "2.02")
    assert np.all(poles.real < 1e-9)


def test_pitch_law_step_in_discrete_loop(rcam, trim80):
    """The 10 ms forward-Euler law closes the loop with the continuous poles."""
    gains, dt, a = rcam.pitch_rate_pi_gains(), 0.01, 15.0
    A, B = rcam.linearize(trim80)
    # plant + actuator, input delta_e_cmd, zero-order hold over one frame
    Ac = np.zeros((5, 5))
    Ac[:4, :4], Ac[:4, 4], Ac[4, 4] = A, B[:, 0] * gains.tau_e, -a
    Bc = np.zeros((5, 1))
    Bc[4, 0] = a
    M = expm(np.block([[Ac, Bc], [np.zeros((1, 6))]]) * dt)
    Ad, Bd = M[:5, :5], M[:5, 5:]
    # the law is linear in (I, q): read its matrix off pitch_law_step itself
    Ix = ca.SX.sym("I")
    qx = ca.SX.sym("q")
    I_next, de = rcam.pitch_law_step(Ix, qx, 0.0, dt, gains)
    J = np.array(ca.Function("law", [Ix, qx], [ca.jacobian(ca.vertcat(I_next, de),
                                                            ca.vertcat(Ix, qx))])(0, 0))
    Acl = np.zeros((6, 6))
    Acl[:5, :5] = Ad + Bd * J[1, 1] * np.eye(5)[2]     # delta_e_cmd from q ...
    Acl[:5, 5] = Bd[:, 0] * J[1, 0]                   # ... and from I
    Acl[5, 2], Acl[5, 5] = J[0, 1], J[0, 0]
    s = np.log(np.linalg.eigvals(Acl).astype(complex)) / dt
    pair = s[np.argmin(np.abs(s - (-1.88 + 2.02j)))]
    assert abs(pair - (-1.88 + 2.02j)) < 0.1            # 10 ms frame: small shift only
    assert np.all(np.abs(np.linalg.eigvals(Acl)) < 1 + 1e-9)
    # float evaluation gives the same numbers as the symbolic law
    I1, de1 = rcam.pitch_law_step(0.002, 0.03, 0.01, dt, gains)
    assert I1 == pytest.approx(0.002 + dt * 0.02)
    assert de1 == pytest.approx((0.8 * 0.02 + 1.2 * 0.002) / 0.47)


# ---------------------------------------------------------- hinge load
def test_hinge_force_value_and_sign(rcam):
    qbar, d5 = 18e3, math.radians(5.0)
    # by hand: 0.95 * 18e3 * 8.5 * 1.3 * 0.25 * 0.0872665 / 0.0441 = 93 478 N
    assert float(rcam.hinge_force_N(0.0, d5, qbar)) == pytest.approx(93478.0, abs=1.0)
    # model-data calibration: ~0.8..0.95 of the 103 kN stall load at VMO, 5 deg
    assert 0.8 <= float(rcam.hinge_force_N(0.0, d5, qbar)) / rcam.STALL_LOAD_N <= 0.95
    assert rcam.STALL_LOAD_N == pytest.approx(103.4e3)
    # positive deflection (TE down, rod extended) -> positive load opposing it
    assert float(rcam.hinge_force_N(0.0, d5, qbar)) > 0
    assert float(rcam.hinge_force_N(0.0, -d5, qbar)) < 0
    # positive stabiliser angle of attack pushes the TE up: load along -rod
    assert float(rcam.hinge_force_N(math.radians(2.0), 0.0, qbar)) > 0


def test_elevator_hinge_force_uses_stabiliser_angle(rcam, trim80):
    de = math.radians(4.0)
    ih = trim80.i_h_rad
    F = float(rcam.elevator_hinge_force_N(trim80.x, ih, de, trim80.condition))
    ad = rcam.air_data(trim80.x, ih, trim80.condition)        # delta_e = 0 angles
    assert F == pytest.approx(float(rcam.hinge_force_N(ad.alpha_t_rad, de, ad.qbar_Pa)), rel=1e-12)
    assert trim80.hinge_force_N == pytest.approx(
        float(rcam.hinge_force_N(trim80.alpha_t_rad, 0.0, trim80.qbar_Pa)), rel=1e-12)


def test_cruise_and_approach(rcam):
    ops = rcam.cruise_and_approach()
    assert set(ops) == {"approach", "cruise"}
    app, cru = ops["approach"], ops["cruise"]
    assert (app.trim.altitude_m, app.trim.speed_mps) == (300.0, 70.0)
    assert (cru.trim.altitude_m, cru.trim.speed_mps) == (3000.0, 90.0)
    for op in ops.values():
        assert op.trim.in_envelope
        assert op.stall_load_ratio == pytest.approx(abs(op.hinge_force_N) / 103.4e3)
        assert 0 < op.stall_load_ratio < op.stall_load_ratio_5deg < 1
    # higher dynamic pressure at the "cruise" point -> larger hinge load
    assert cru.trim.qbar_Pa > app.trim.qbar_Pa
    assert abs(cru.hinge_force_N) > abs(app.hinge_force_N)
    # slower approach needs more nose-up tail and more alpha
    assert app.trim.delta_T_rad < cru.trim.delta_T_rad and app.trim.alpha_rad > cru.trim.alpha_rad
