"""The measured signals of the nonlinear elevator and the EMA models (the 4th output m of ``sample``).

Each signal is checked against what it claims to be, derived independently of the model's own
expression: the command against a direct rod step and against the pitch-rate PI law written out
from its definition, the load factor against the closed form of level trim and the kinematic
identity n_z = (g cos(theta) + q u - w') / g, the pitch rate against the state plus its seeded
sensor noise, the hinge-load estimate against the pressure force at which the actuator stalls.
Adding m must not move any other output: the model with m and the same model with m cut off give
bit-identical residuals, theta and summaries, and the same generated kernel.
"""

import math

import casadi as ca
import numpy as np
import pytest

from wcopt.kernel.codegen import compile_function
from wcopt.kernel.evaluation import sx_form
from wcopt.kernel.nonlinear import NonlinearModel, kernel_identity
from wcopt.kernel.rng import normal_array
from wcopt.model import import_model_file, load_model
from wcopt.nonlinear import BatchSimulator

from tests.conftest import ROOT

ELEVATOR = ROOT / "models" / "elevator_nonlinear.py"
EMA = ROOT / "models" / "ema.py"
G = 9.80665          # RCAM's g [m/s^2] (models/rcam_aircraft.py G_MPS2)


@pytest.fixture(scope="module")
def en():
    return import_model_file(ELEVATOR)


@pytest.fixture(scope="module")
def model():
    return load_model(str(ELEVATOR))


def _replay(model, P, seeds, duration_s):
    """Run the model's own functions frame by frame (numpy), keeping r, m, xd, xc, hold and stall per frame."""
    fi, fs, fu = (compile_function(sx_form(f), "numpy") for f in (model.init, model.sample, model.substep))
    s = sx_form(model.sample)
    N = P.shape[0]
    PT = np.ascontiguousarray(P[:, :s.size1_in(3)].T)
    nc, nd, ne, nh, nr, nm = (s.size1_in(0), s.size1_in(1), s.size1_in(2), s.size1_out(1), s.size1_out(2),
                              s.size1_out(3))
    xc, xd = np.zeros((nc, N)), np.zeros((nd, N))
    fi(PT, xc, xd)
    xd2, hold, r, m = np.zeros((nd, N)), np.zeros((nh, N)), np.zeros((nr, N)), np.zeros((nm, N))
    xc2, st = np.zeros((nc, N)), np.zeros((1, N))
    dt = model.frame_s
    h = dt / model.n_substeps
    n = int(round(duration_s / dt)) + 1
    chan = np.arange(ne, dtype=np.uint64)[:, None]
    seeds = np.asarray(seeds, dtype=np.uint64)
    out = {k: np.zeros((N, size, n)) for k, size in (("r", nr), ("m", nm), ("xd", nd), ("xc", nc), ("hold", nh),
                                                      ("e", ne))}
    out["stall"] = np.zeros((N, n))
    for k in range(n):
        e = normal_array(seeds[None, :], k, chan)
        out["xd"][:, :, k], out["xc"][:, :, k], out["e"][:, :, k] = xd.T, xc.T, e.T
        fs(xc, xd, e, PT, np.full((1, N), k * dt), xd2, hold, r, m)
        out["r"][:, :, k], out["m"][:, :, k], out["hold"][:, :, k] = r.T, m.T, hold.T
        xd, xd2 = xd2.copy(), xd
        for i in range(model.n_substeps):
            fu(xc, hold, PT, np.full((1, N), k * dt + i * h), xc2, st)
            out["stall"][:, k] += st[0]
            xc, xc2 = xc2.copy(), xc
    out["t"] = np.arange(n) * dt
    return out


def _without_m(model) -> NonlinearModel:
    """The same model with sample's 4th output cut off and no measured signals."""
    s = sx_form(model.sample)
    args = [ca.SX.sym(s.name_in(i), s.size1_in(i)) for i in range(s.n_in())]
    outs = s(*args)
    sample3 = ca.Function("sample", args, list(outs[:3]))
    fields = {f: getattr(model, f) for f in ("name", "init", "substep", "param_names", "param_defaults",
                                              "param_units", "noise_names", "frame_s", "n_substeps", "residuals",
                                              "faults", "designed", "thresholds", "residual_units", "declaration",
                                              "validate")}
    return NonlinearModel(sample=sample3, **fields)


@pytest.fixture(scope="module")
def runs(en, model):
    """Approach: trim; a direct 2 mm rod step (law off); turbulence, no manoeuvre; a 2 g pull-up at cruise; a
    2.5 g pull-up at approach (it stalls the actuator)."""
    app = en.operating_point_parameters(*en.OPERATING_POINTS["approach"])
    cru = en.operating_point_parameters(*en.OPERATING_POINTS["cruise"])
    turb = en.operating_point_parameters(*en.OPERATING_POINTS["approach"], turbulence="moderate")
    pull = en.maneuver_parameters("pullup", n_z=2.0, onset_s=1.0, duration_s=3.0, ramp_s=1.0)
    hard = en.maneuver_parameters("pullup", n_z=2.5, onset_s=1.0, duration_s=2.5, ramp_s=1.0)
    rows = [dict(app, noise_scale=0.0), {**app, "law_on": 0.0, "u_step_mm": 2.0, "u_step_onset_s": 1.0},
            dict(turb), {**cru, **pull, "noise_scale": 0.0}, {**app, **hard}]
    return en, _replay(model, model.parameters(rows), [3] * len(rows), 8.0)


def test_measured_signals_are_declared_in_order(model):
    assert model.measured == ("u_mm", "u_rate_mm_s", "n_z_g", "q_rad_s", "hinge_kN")
    assert model.measured_units == ("mm", "mm/s", "g", "rad/s", "kN")
    ema = load_model(str(EMA))
    assert ema.measured == ("u_mm", "u_rate_mm_s", "i_A") and ema.measured_units == ("mm", "mm/s", "A")


def test_u_is_the_rod_command_the_servo_gets_one_frame_later(runs):
    """A direct 2 mm step at 1 s (law off): u_mm is 0 then 2, its rate 200 mm/s in the step's frame only, and
    the actuator holds it from the next frame (delay_frames = 1): hold[0] at k is u_mm at k - 1."""
    _, o = runs
    u, rate, applied, t = o["m"][1, 0], o["m"][1, 1], o["hold"][1, 0], o["t"]
    k1 = int(np.flatnonzero(t >= 1.0 - 1e-9)[0])
    assert np.all(u[:k1] == 0.0) and np.all(u[k1:] == 2.0)
    assert rate[k1] == pytest.approx(200.0) and np.all(np.delete(rate, k1) == 0.0)
    assert applied[0] == 0.0 and np.array_equal(applied[1:], u[:-1])


def test_u_is_the_pitch_rate_law_of_the_measured_q(runs):
    """In turbulence: u_k = (K_q q_k + K_i T sum_{i<k} q_i) / tau_e, in mm (kf 1.3 deg/mm), from m's own q;
    the rate is u's backward difference over the 10 ms frame (q_c = 0: no manoeuvre)."""
    en, o = runs
    q, u, rate = o["m"][2, 3], o["m"][2, 0], o["m"][2, 1]
    Kq, Ki, tau_e, T = 0.8, 1.2, en.rcam.TAU_E, 0.01
    integ = np.concatenate([[0.0], np.cumsum(T * q)[:-1]])
    want = (Kq * q + Ki * integ) / tau_e * 180.0 / math.pi / 1.3
    np.testing.assert_allclose(u, want, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(rate[1:], np.diff(u) / T, rtol=1e-9, atol=1e-9)
    assert rate[0] == pytest.approx(u[0] / T)
    assert np.ptp(u) > 0.1          # turbulence moves it: the check is not of zeros


def test_q_is_the_pitch_rate_state_with_its_sensor_noise(runs):
    """q_rad_s = q + sigma_q e[n_q] (sigma_q = 0.05 deg/s, the seeded normal of channel 3); exact without noise."""
    _, o = runs
    assert np.array_equal(o["m"][3, 3], o["xd"][3, 2])                       # pull-up, noise_scale 0
    np.testing.assert_allclose(o["m"][2, 3] - o["xd"][2, 2], math.radians(0.05) * o["e"][2, 3], rtol=0, atol=1e-15)


def test_load_factor_is_one_g_in_trim_and_follows_the_pull_up(runs):
    """Level trim (w' = q = 0): n_z = cos(theta_0) exactly. In a 2 g pull-up at cruise, n_z agrees with the body
    kinematics (g cos(theta) + q u - w') / g (w' by central differences of the states); the pitch-rate law lags
    the manoeuvre's q_c = (n_z - 1) g / V, so the 3-s hold reaches about 1.5 g, not the 2 g asked."""
    en, o = runs
    theta0 = en.operating_point_parameters(*en.OPERATING_POINTS["approach"])["theta0_rad"]
    np.testing.assert_allclose(o["m"][0, 2], math.cos(theta0), rtol=0, atol=1e-6)
    assert abs(math.cos(theta0) - 1.0) < 0.01
    xd, nz = o["xd"][3], o["m"][3, 2]
    u, w, q, th = xd[0], xd[1], xd[2], xd[3]
    w_dot = (w[2:] - w[:-2]) / 0.02
    kin = (G * np.cos(th[1:-1]) + q[1:-1] * u[1:-1] - w_dot) / G
    np.testing.assert_allclose(nz[1:-1], kin, rtol=0, atol=0.01)
    assert 1.4 < nz.max() < 2.0


def test_hinge_load_estimate_is_the_stall_load(runs):
    """The actuator stalls when the hinge load reaches the pressure force dP S = 206.8 bar x 50 cm^2 = 103.4 kN
    (eq. 1): a hard pull-up at approach stalls, and in its stalled frames |hinge_kN| is there (the load is held per
    frame; within a frame the rod moves, hence the 3 % slack); the cruise one, below it throughout, does not."""
    # the approach pull-up of 2.5 g (a 2 g one does not stall within 8 s)
    _, o = runs
    limit = 206.8e5 * 50e-4 / 1000.0
    stalled = o["stall"][4] > 0
    assert stalled.sum() > 10 and o["stall"][3].sum() == 0
    assert np.all(np.abs(o["m"][4, 4, stalled]) > 0.97 * limit)
    assert np.abs(o["m"][3, 4]).max() < limit
    assert o["m"][0, 4, 0] < 0 and abs(o["m"][0, 4, 0]) < 0.3 * limit      # trim: a modest load


def test_the_measured_output_changes_no_other_output(en, model):
    """Residuals, theta and every summary are bit-identical with and without m, and the kernel is the same code."""
    bare = _without_m(model)
    assert kernel_identity(bare, "lanes") == kernel_identity(model, "lanes")
    turb = en.operating_point_parameters(*en.OPERATING_POINTS["approach"], turbulence="moderate")
    rows = [dict(turb), {**turb, **en.maneuver_parameters("pullup", n_z=2.0, onset_s=1.0, duration_s=3.0,
                                                          ramp_s=1.0)},
            {**turb, **en.fault_parameters("bias", 0, amplitude=5.0, onset_s=1.0)}]
    outs = [BatchSimulator(m, "numpy").run(m.parameters(rows), [1, 2, 3], 3.0, traces=True) for m in (model, bare)]
    for name in ("r", "theta", "sup", "sup_time_s", "window_min", "window_end", "stall_count", "diverged"):
        assert np.array_equal(getattr(outs[0], name), getattr(outs[1], name), equal_nan=True), name
    assert np.ptp(outs[0].r) > 0


def test_the_model_outputs_before_m_are_unchanged_expressions(model):
    """sample's xd_next, hold and r, evaluated at random inputs, equal those of the model with m cut off."""
    s, b = sx_form(model.sample), sx_form(_without_m(model).sample)
    rng = np.random.default_rng(0)
    p = np.array([float(model.param_defaults[n]) for n in model.param_names[:s.size1_in(3)]])
    args = [rng.normal(size=s.size1_in(i)) for i in range(3)] + [p, 1.5]
    for a, c in zip(s(*args)[:3], b(*args)):
        assert np.array_equal(np.array(a), np.array(c))


def test_ema_command_rate_and_current():
    """EMA: u_mm is the rate-limited command (30 mm/s: a 2 mm step ramps at 0.06 mm per 2 ms frame), its
    rate the backward difference, and i_A the drive current, written out from the module docstring's speed loop
    omega_r = sat(K_pos (u - y_x)), i = sat(K_w (omega_r - omega)) at the frame's states (no noise, no fault)."""
    ema_mod = import_model_file(EMA)
    ema = load_model(str(EMA))
    rows = [{**ema_mod.maneuver_parameters("step", amplitude_mm=2.0, onset_s=0.1), "noise_scale": 0.0}]
    o = _replay(ema, ema.parameters(rows), [1], 0.3)
    u, rate, i = o["m"][0, 0], o["m"][0, 1], o["m"][0, 2]
    T = ema.frame_s
    assert u[0] == 0.0 and u[-1] == pytest.approx(2.0)
    assert rate.max() == pytest.approx(30.0) and np.all(rate >= -1e-12)
    np.testing.assert_allclose(rate[1:], np.diff(u) / T, rtol=1e-9, atol=1e-9)
    # hold[1] is this frame's command (the loop ramps to it): the signal is what the ECU sends now
    assert np.array_equal(o["hold"][0, 1], u)
    # the current: with no noise and no fault, the monitor's sensor y_i reads the drive's current
    np.testing.assert_allclose(i, _drive_current_by_hand(ema, o), rtol=0, atol=1e-12)
    assert np.abs(i).max() > 1.0


def _drive_current_by_hand(ema, o):
    """The drive current [A] per frame from the states and the applied command, in numpy."""
    ema_mod = import_model_file(EMA)
    P = dict(zip(ema_mod.PARAM_NAMES, [float(ema.param_defaults[n]) for n in ema_mod.PARAM_NAMES]))
    P["noise_scale"] = 0.0
    c = ema_mod.transmission_mm_per_rad(P["lead_mm"], P["gear_ratio"])
    out = []
    for k in range(o["t"].size):
        theta, omega = o["xc"][0, :, k]
        u_prev = o["hold"][0, 0, k]
        omega_r = np.clip(P["kpos_per_s"] / c * (u_prev - c * theta), -P["omega_max_rad_s"], P["omega_max_rad_s"])
        out.append(np.clip(P["kw_A_s_per_rad"] * (omega_r - omega), -P["i_max_A"], P["i_max_A"]))
    return np.array(out)
