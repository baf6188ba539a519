"""Nonlinear elevator servo-actuator in the loop of a longitudinal RCAM aircraft.

Written once in casadi (``SX``); :mod:`wcopt.nonlinear` generates the
batched kernel from it. Units: rod mm, surface deg, current mA, time s;
aircraft SI and rad (see ``models/rcam_aircraft.py``).

Plant, multirate: the actuator is integrated with RK4 at ``frame_s / n_substeps``
(1 ms by default); the aircraft (short period ~1.8 rad/s) and the gust filters
with one RK4 step per frame (10 ms), the elevator held at its sampled
deflection and the hinge-load inputs (stabilizer angle of attack, dynamic
pressure) held over the frame. This keeps the aircraft's cost out of the
1 ms loop (measured: 3x fewer operations per frame than all at 1 ms):

* servo-actuator of eq. (1) with the loop closed on the rod sensor y1::

      i_c  = sat(kp (u - y1), +-i_max) [+ fault current]
      g    = (dP - sgn(i_c) F_aero / S) / dP_ref
      v    = k_ci i_c sqrt(max(g, 0) / (1 + (k_ci i_c)^2 k_d 1e-6 / (S dP_ref)))

  The damping term k_d v|v| makes eq. (1) implicit in v; with sgn(v) =
  sgn(i_c) it is solved exactly (v^2 (1 + c^2 h) = c^2 g), so no iteration.
  When g <= 0 with i_c != 0 the hinge load exceeds what the pressure can
  hold: the actuator stalls (v = 0) and the substep is counted, never a NaN.
  Rod travel stops at -23.1/+13.1 mm; a jam forces v = 0.
* aircraft: RCAM longitudinal, the all-moving tail delta_T = i_h + tau_e delta_e
  with delta_e = kf x (deg), the THS i_h and the throttle held at trim,
  Dryden gusts u_g, w_g.

Flight computer, every frame (10 ms):

* sensors y1, y2 = kf x, y3 with noise (counter-based, seeded),
  quantization and sensor faults; pitch rate q with noise;
* residual filter bank of eq. (14) in its 7-state first-order form
  (A = -a I, C = I), discretized exactly for a first-order hold of the
  sensor samples and a zero-order hold of the command (the actuator holds
  it): x[k+1] = w x[k] + M0 B v[k] + M1 B_y (v_y[k+1] - v_y[k]) with
  w = e^(-aT), M0 = (1 - w)/a, M1 = M0 - (1 - (1 + aT) w)/(a^2 T), made causal
  with xi = x - M1 B_y v_y. Its ka may be
  scheduled (``schedule = 1``) on the measured hydraulic pressure,
  ka(dP) = ka sqrt(dP / dP_ref): B(ka), D(ka) are exact expressions in ka
  derived from Q(s) (this is the realization that is scheduled);
* the residuals r; wcopt applies the Narendra evaluation (eq. 16) itself;
* the measured signals m (``MEASURED``): the rod command u, its rate, the load
  factor n_z, the measured pitch rate and a hinge-load estimate, for adaptive
  thresholds;
* pitch-rate PI law turning the manoeuvre's q_c into the rod command u,
  applied one frame later (``delay_frames = 1``); a direct rod command
  ``u_step_mm`` can be added (used for the linear comparison).
"""

from __future__ import annotations

import functools
import importlib.util
import math
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import sympy as sp

from wcopt.errors import SpecError
from wcopt.filters import first_order_form_symbolic
from wcopt.maneuvers import MANEUVER_KINDS, ManeuverParams, pitch_rate_command
from wcopt.contract import Declaration, FaultInput, Kind, OperatingPoint, Parameter
from wcopt.nonlinear import NonlinearModel
from wcopt.turbulence import dryden_output, dryden_parameters, dryden_rhs


def _load(name):
    path = Path(__file__).with_name(f"{name}.py")
    spec = importlib.util.spec_from_file_location(f"wcopt_models_{name}", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod   # before it runs: dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


rcam = _load("rcam_aircraft")
elevator_faults = _load("elevator_faults")
FAULT_KINDS = elevator_faults.FAULT_KINDS
apply_fault_to_current = elevator_faults.apply_fault_to_current
apply_fault_to_sensors = elevator_faults.apply_fault_to_sensors
fault_effect = elevator_faults.fault_effect
paper = _load("paper_linear")

FRAME_S = 0.01
N_SUBSTEPS = 10

#: (name, default, unit) of every parameter of the kernel.
PARAMETERS = (
    # actuator (model-data.md section 1)
    ("kp_mA_per_mm", 2.0, "mA/mm"), ("kci_mm_per_s_mA", 7.5, "mm/s/mA"), ("ka_scale", 1.0, "-"),
    ("dP_Pa", 206.8e5, "Pa"), ("dP_ref_Pa", 206.8e5, "Pa"), ("piston_area_m2", 50e-4, "m^2"),
    ("kd_Ns2_per_m2", 7e6, "N s^2/m^2"), ("i_max_mA", 5.0, "mA"), ("rod_min_mm", -23.1, "mm"),
    ("rod_max_mm", 13.1, "mm"), ("kf_deg_per_mm", 1.3, "deg/mm"), ("load_scale", 1.0, "-"),
    # aircraft trim (set by operating_point_parameters)
    ("mass_kg", rcam.M_NOMINAL_KG, "kg"), ("x_cg", rcam.X_CG_FRAC, "c-bar"), ("rho_kgm3", 1.225, "kg/m^3"),
    ("u0_mps", 80.0, "m/s"), ("w0_mps", 0.0, "m/s"), ("theta0_rad", 0.0, "rad"), ("i_h_rad", 0.0, "rad"),
    ("throttle_rad", 0.08, "rad"), ("aircraft_on", 1.0, "-"),
    # flight control
    ("law_on", 1.0, "-"), ("Kq_s", 0.8, "s"), ("Ki", 1.2, "-"), ("tau_e", rcam.TAU_E, "-"),
    ("delay_frames", 1.0, "-"), ("u_step_mm", 0.0, "mm"), ("u_step_onset_s", 1.0, "s"),
    # manoeuvre (wcopt.maneuvers)
    ("maneuver_code", 0.0, "-"), ("mv_amplitude_rad_s", 0.02, "rad/s"), ("mv_onset_s", 1.0, "s"),
    ("mv_width_s", 1.5, "s"), ("mv_dt_s", 0.8, "s"), ("mv_duration_s", 5.0, "s"), ("mv_f0_hz", 0.05, "Hz"),
    ("mv_f1_hz", 5.0, "Hz"), ("mv_n_z", 1.5, "g"), ("mv_ramp_s", 1.0, "s"),
    # fault (elevator_faults.py)
    ("fault_code", 0.0, "-"), ("fault_sensor", 0.0, "-"), ("fault_amplitude", 0.0, "sensor unit, unit/s or mA"),
    ("fault_onset_s", 5.0, "s"), ("fault_duration_s", 1e9, "s"), ("fault_frequency_hz", 1.0, "Hz"),
    ("fault_value", 0.0, "sensor unit"), ("fault_gain", 1.0, "-"), ("fault_i_runaway_mA", 2.05, "mA"),
    # sensors
    ("noise_scale", 1.0, "-"), ("sigma_rod_mm", 0.015, "mm"), ("lsb_rod_mm", 0.005, "mm"),
    ("sigma_surf_deg", 0.03, "deg"), ("lsb_surf_deg", 0.0, "deg"), ("sigma_q_rad_s", math.radians(0.05), "rad/s"),
    # turbulence (wcopt.turbulence)
    ("turb_on", 0.0, "-"), ("sigma_u_mps", 0.0, "m/s"), ("sigma_w_mps", 0.0, "m/s"), ("L_u_m", 533.4, "m"),
    ("L_w_m", 533.4, "m"),
    # residual filter (eq. 14) and evaluation (eq. 16)
    ("a_filter", 5.0, "1/s"), ("kp_filter", 2.0, "mA/mm"), ("ka_filter", 7.5, "mm/s/mA"), ("kf_filter", 1.3, "deg/mm"),
    ("schedule", 0.0, "-"), ("alpha", 0.2, "-"), ("beta", 0.2, "1/s"), ("gamma", 0.2, "1/s"),
)
PARAM_NAMES = tuple(n for n, _, _ in PARAMETERS)
NOISE_NAMES = ("n_y1", "n_y2", "n_y3", "n_q", "n_gust_u", "n_gust_w")
#: (name, unit) of the signals the flight software measures, the 4th output of ``sample`` (for
#: adaptive thresholds), each the value the FCC has at the frame: the rod command the law sends at
#: this frame (about trim: the THS holds the trim, so 0 in trim; the servo applies it one frame
#: later), its backward difference over the frame, the load factor at the CG (-F_Az / (m g) of
#: the sampled state, gusts included: an ideal accelerometer, no noise; about 1 g in level trim)
#: and the pitch rate the law uses (with its sensor noise); last, a hinge-load estimate: the rod
#: load of the sampled air data and rod position with the nominal hinge coefficients (load_scale,
#: an uncertainty, is not known to the FCC), positive opposing rod extension.
MEASURED = (("u_mm", "mm"), ("u_rate_mm_s", "mm/s"), ("n_z_g", "g"), ("q_rad_s", "rad/s"), ("hinge_kN", "kN"))


@functools.lru_cache(maxsize=1)
def _filter_matrices():
    """Exact B(a, kp, ka, kf), D(...) of the first-order form of eq. (14), as a casadi Function."""
    a, kp, ka, kf = sp.symbols("a kp ka kf", positive=True)
    B, D = first_order_form_symbolic(paper.filter_transfer(a, kp, ka, kf), a)
    sa, skp, ska, skf = (ca.SX.sym(n) for n in ("a", "kp", "ka", "kf"))
    fB = sp.lambdify((a, kp, ka, kf), B.tolist(), modules="math")
    fD = sp.lambdify((a, kp, ka, kf), D.tolist(), modules="math")
    Bc = ca.vertcat(*[ca.horzcat(*[ca.SX(v) if not isinstance(v, ca.SX) else v for v in row])
                      for row in fB(sa, skp, ska, skf)])
    Dc = ca.vertcat(*[ca.horzcat(*[ca.SX(v) if not isinstance(v, ca.SX) else v for v in row])
                      for row in fD(sa, skp, ska, skf)])
    return ca.Function("filter_BD", [sa, skp, ska, skf], [Bc, Dc])


def _params(p):
    return {n: p[i] for i, n in enumerate(PARAM_NAMES)}


def _sat(x, lo, hi):
    return ca.fmin(ca.fmax(x, lo), hi)


def _fault(P, t):
    return fault_effect(P["fault_code"], P["fault_sensor"], t, {
        "amplitude": P["fault_amplitude"], "onset_s": P["fault_onset_s"], "duration_s": P["fault_duration_s"],
        "frequency_hz": P["fault_frequency_hz"], "value": P["fault_value"], "gain": P["fault_gain"],
        "i_runaway_mA": P["fault_i_runaway_mA"]})


def rod_rate(x_mm, i_c_mA, F_N, P):
    """Rod rate [mm/s] of eq. (1) and the stall flag, branch-free.

    Parameters
    ----------
    x_mm : SX
        Rod position [mm] (for the travel stops).
    i_c_mA : SX
        Servo-valve current [mA], after saturation and faults.
    F_N : SX
        Hinge load on the rod [N], positive opposing positive motion.
    P : dict
        Parameters by name.

    Returns
    -------
    v_mm_s, stall : SX
    """
    c = P["kci_mm_per_s_mA"] * P["ka_scale"] * i_c_mA                   # no-load rate [mm/s]
    g = (P["dP_Pa"] - ca.sign(i_c_mA) * F_N / P["piston_area_m2"]) / P["dP_ref_Pa"]
    h = P["kd_Ns2_per_m2"] * 1e-6 / (P["piston_area_m2"] * P["dP_ref_Pa"])  # (mm/s)^-2
    v = c * ca.sqrt(ca.fmax(g, 0.0) / (1.0 + c * c * h))
    stall = ca.if_else((g <= 0) * (i_c_mA != 0), 1.0, 0.0)
    v = ca.if_else((x_mm >= P["rod_max_mm"]) * (v > 0), 0.0, v)
    v = ca.if_else((x_mm <= P["rod_min_mm"]) * (v < 0), 0.0, v)
    return v, stall


def _actuator_rhs(xc, hold, P, eff):
    """Rod rate and stall flag; hinge inputs held per frame, fault effect per substep."""
    x_rod = xc[0]
    u_applied, n_y1, alpha_s, qbar = hold[0], hold[1], hold[2], hold[3]
    # the servo loop sees the rod sensor y1 (with its fault and the held noise sample)
    y1 = apply_fault_to_sensors(ca.vertcat(x_rod, 0, 0), ca.vertcat(n_y1, 0, 0), eff)[0]
    i_c = apply_fault_to_current(_sat(P["kp_mA_per_mm"] * (u_applied - y1), -P["i_max_mA"], P["i_max_mA"]), eff)
    delta_e = P["kf_deg_per_mm"] * x_rod * (math.pi / 180.0)
    F = P["load_scale"] * rcam.hinge_force_N(alpha_s, delta_e, qbar)
    v, stall = rod_rate(x_rod, i_c, F, P)
    return ca.vertcat(v * eff.rod_rate_gain), stall


def _aircraft_rhs(xs, white, delta_e, P):
    """Aircraft [u, w, q, theta] and Dryden states, at the frame rate."""
    xa, xg = xs[0:4], xs[4:7]
    V0 = ca.sqrt(P["u0_mps"] ** 2 + P["w0_mps"] ** 2)
    dry = [P["sigma_u_mps"], P["sigma_w_mps"], P["L_u_m"], P["L_w_m"]]
    u_g, w_g = dryden_output(xg, white, V0, dry)
    op = rcam.FlightCondition(P["mass_kg"], P["x_cg"], P["rho_kgm3"], P["turb_on"] * u_g, P["turb_on"] * w_g)
    delta_T = rcam.tail_angle_rad(P["i_h_rad"], delta_e)
    xa_dot = P["aircraft_on"] * rcam.longitudinal_derivatives(xa, delta_T, P["throttle_rad"], op)
    return ca.vertcat(xa_dot, dryden_rhs(xg, white, V0, dry)), rcam.air_data(xa, delta_T, op)


def _rk4(f, x, h):
    k1 = f(x)
    k2 = f(x + h / 2 * k1)
    k3 = f(x + h / 2 * k2)
    k4 = f(x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _quantize(y, lsb):
    step = ca.if_else(lsb > 0, lsb, 1.0)
    return ca.if_else(lsb > 0, ca.floor(y / step + 0.5) * step, y)


@functools.lru_cache(maxsize=2)
def build_functions(frame_s: float = FRAME_S, n_substeps: int = N_SUBSTEPS):
    """The three SX functions ``init``, ``sample``, ``substep`` and the rhs."""
    p = ca.SX.sym("p", len(PARAM_NAMES))
    P = _params(p)
    xc = ca.SX.sym("xc", 1)         # rod position [mm]
    xd = ca.SX.sym("xd", 16)        # aircraft (4), gusts (3), filter (7), PI integrator, last command
    e = ca.SX.sym("e", len(NOISE_NAMES))
    t = ca.SX.sym("t", 1)
    hold = ca.SX.sym("hold", 4)     # u applied [mm], y1 noise [mm], stabilizer alpha [rad], qbar [Pa]

    xd0 = ca.vertcat(P["u0_mps"], P["w0_mps"], 0.0, P["theta0_rad"], ca.SX.zeros(12))
    init = ca.Function("init", [p], [ca.SX.zeros(1), xd0])

    # ---- flight computer at t
    T = frame_s
    eff = _fault(P, t[0])
    x_rod = xc[0]
    xa, xs = xd[0:4], xd[0:7]
    ns = P["noise_scale"]
    noise = ca.vertcat(ns * P["sigma_rod_mm"] * e[0], ns * P["sigma_surf_deg"] * e[1], ns * P["sigma_rod_mm"] * e[2])
    y = apply_fault_to_sensors(ca.vertcat(x_rod, P["kf_deg_per_mm"] * x_rod, x_rod), noise, eff)
    y = ca.vertcat(_quantize(y[0], P["lsb_rod_mm"]), _quantize(y[1], P["lsb_surf_deg"]), _quantize(y[2], P["lsb_rod_mm"]))
    q_meas = xa[2] + ns * P["sigma_q_rad_s"] * e[3]
    # pitch-rate law and the rod command
    V0 = ca.sqrt(P["u0_mps"] ** 2 + P["w0_mps"] ** 2)
    mv = ManeuverParams(P["mv_amplitude_rad_s"], P["mv_onset_s"], P["mv_width_s"], P["mv_dt_s"], P["mv_duration_s"],
                        P["mv_f0_hz"], P["mv_f1_hz"], P["mv_n_z"], V0, P["mv_ramp_s"])
    q_c = pitch_rate_command(P["maneuver_code"], t[0], mv)
    gains = rcam.PitchRateGains(P["Kq_s"], P["Ki"], P["tau_e"])
    integ_next, de_cmd = rcam.pitch_law_step(xd[14], q_meas, q_c, T, gains)
    u_cmd = P["law_on"] * (de_cmd * 180.0 / math.pi) / P["kf_filter"] \
        + ca.if_else(t[0] >= P["u_step_onset_s"], P["u_step_mm"], 0.0)
    u_cmd = _sat(u_cmd, P["rod_min_mm"], P["rod_max_mm"])
    u_applied = P["delay_frames"] * xd[15] + (1 - P["delay_frames"]) * u_cmd
    # residual filter, first-order form, scheduled ka
    ka_f = ca.if_else(P["schedule"] > 0, P["ka_filter"] * ca.sqrt(P["dP_Pa"] / P["dP_ref_Pa"]), P["ka_filter"])
    Bf, Df = _filter_matrices()(P["a_filter"], P["kp_filter"], ka_f, P["kf_filter"])
    # exact discretization of x' = -a x + B v: first-order hold on the sensors (smooth
    # signals, interpolated between samples), zero-order hold on the command (held by
    # the actuator); causal form xi = x - M1 B_y v (see the module docstring)
    af = P["a_filter"]
    wf = ca.exp(-af * T)
    m0 = (1 - wf) / af
    m1 = m0 - (1 - (1 + af * T) * wf) / (af * af * T)
    B1 = ca.horzcat(Bf[:, 0:3] * m1, ca.SX.zeros(7, 1))
    v_in = ca.vertcat(y, u_applied)
    xf = xd[7:14]
    r = xf + ca.mtimes(B1 + Df, v_in)
    xf_next = wf * xf + ca.mtimes(m0 * Bf + (wf - 1) * B1, v_in)
    # aircraft and gusts: one RK4 step of the frame, elevator held at its sampled deflection
    white = ca.vertcat(e[4], e[5]) / math.sqrt(T)
    delta_e = P["kf_deg_per_mm"] * x_rod * (math.pi / 180.0)
    _, ad = _aircraft_rhs(xs, white, delta_e, P)
    xs_next = _rk4(lambda x: _aircraft_rhs(x, white, delta_e, P)[0], xs, T)
    alpha_s = rcam.stabilizer_alpha_rad(ad.alpha_t_rad, delta_e)
    xd_next = ca.vertcat(xs_next, xf_next, integ_next, u_cmd)
    hold_out = ca.vertcat(u_applied, noise[0] * eff.sensor_noise_gain[0], alpha_s, ad.qbar_Pa)
    # measured signals (MEASURED): what the FCC has at this frame, no future values
    hinge_est = rcam.hinge_force_N(alpha_s, delta_e, ad.qbar_Pa) / 1000.0     # nominal coefficients [kN]
    m = ca.vertcat(u_cmd, (u_cmd - xd[15]) / T, ad.n_z_g, q_meas, hinge_est)
    sample = ca.Function("sample", [xc, xd, e, p, t], [xd_next, hold_out, r, m])

    # ---- actuator substep: RK4 at h with the holds
    h = frame_s / n_substeps
    eff_sub = _fault(P, t[0])      # fault signals held over the 1 ms substep
    f = lambda x: _actuator_rhs(x, hold, P, eff_sub)
    k1, stall = f(xc)
    k2, _ = f(xc + h / 2 * k1)
    k3, _ = f(xc + h / 2 * k2)
    k4, _ = f(xc + h * k3)
    substep = ca.Function("substep", [xc, hold, p, t], [xc + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), stall])
    rhs = ca.Function("rhs", [xc, hold, p, t], [f(xc)[0]])
    return init, sample, substep, rhs


def build(frame_s: float = FRAME_S, n_substeps: int = N_SUBSTEPS) -> NonlinearModel:
    """The nonlinear model (defaults: approach-like trim at 80 m/s, sea level)."""
    init, sample, substep, _ = build_functions(frame_s, n_substeps)
    defaults = {n: v for n, v, _ in PARAMETERS}
    defaults.update(operating_point_parameters(0.0, 80.0))
    return NonlinearModel(
        name="elevator_nonlinear", init=init, sample=sample, substep=substep, param_names=PARAM_NAMES,
        param_defaults=defaults, param_units={n: u for n, _, u in PARAMETERS}, noise_names=NOISE_NAMES,
        frame_s=frame_s, n_substeps=n_substeps, residuals=tuple(f"r{j}" for j in range(1, 8)),
        faults=("fs1", "fs2", "fs3", "fa"), designed=paper.DESIGNED, thresholds=paper.THRESHOLDS,
        residual_units=("mm", "mm", "deg", "mm", "mm", "deg", "mm/s"), declaration=declaration(),
        validate=validate, measured=tuple(n for n, _ in MEASURED), measured_units=tuple(u for _, u in MEASURED))


def _p(name, unit, nominal, lower, upper, description, prefix="", signed=False):
    return Parameter(name, unit, nominal, lower, upper, description, kernel=prefix + name, signed=signed)


_MV = {  # manoeuvre parameters: (unit, nominal, lower, upper, description)
    "amplitude_rad_s": ("rad/s", 0.02, -0.5, 0.5, "pitch-rate amplitude"),
    "onset_s": ("s", 1.0, 0.0, 600.0, "start"),
    "width_s": ("s", 1.5, 0.05, 30.0, "doublet pulse width"),
    "dt_s": ("s", 0.8, 0.05, 10.0, "3-2-1-1 unit time"),
    "duration_s": ("s", 5.0, 0.0, 600.0, "step, sweep or pull-up hold duration"),
    "f0_hz": ("Hz", 0.1, 0.001, 50.0, "sweep start frequency"),
    "f1_hz": ("Hz", 3.0, 0.001, 50.0, "sweep end frequency"),
    "n_z": ("g", 1.5, -1.0, 3.0, "pull-up / push-over load factor"),
    "ramp_s": ("s", 1.0, 0.0, 10.0, "pull-up / push-over entry ramp"),
}
_MV_KINDS = {"none": (), "step": ("amplitude_rad_s", "onset_s", "duration_s"),
             "doublet": ("amplitude_rad_s", "onset_s", "width_s"), "3211": ("amplitude_rad_s", "onset_s", "dt_s"),
             "sweep": ("amplitude_rad_s", "onset_s", "duration_s", "f0_hz", "f1_hz"),
             "pullup": ("onset_s", "duration_s", "n_z", "ramp_s"), "pushover": ("onset_s", "duration_s", "n_z", "ramp_s")}
_FAULT = {  # fault-kind parameters: (unit, nominal, lower, upper, description)
    "amplitude": ("mm, deg (drift: per s) or mA (OFC)", 0.0, -1e3, 1e3, "size, times the family's sign"),
    "onset_s": ("s", math.nan, 0.0, 600.0, "onset (required)"),
    "frequency_hz": ("Hz", 1.0, 0.0, 100.0, "OFC frequency"),
    "value": ("mm or deg", 0.0, -1e3, 1e3, "stuck value"),
    "gain": ("-", 1.0, 0.0, 1e3, "noise-burst gain"),
    "i_runaway_mA": ("mA", 2.05, -10.0, 10.0, "runaway current"),
}
_FAULT_KINDS = {"bias": ("amplitude", "onset_s"), "drift": ("amplitude", "onset_s"), "stuck": ("onset_s", "value"),
                "noise_burst": ("onset_s", "gain"), "ofc_liquid": ("amplitude", "onset_s", "frequency_hz"),
                "ofc_solid": ("amplitude", "onset_s", "frequency_hz"), "runaway": ("onset_s", "i_runaway_mA"),
                "jam": ("onset_s",)}


def _trim(altitude_m, speed_mps, mass_kg, x_cg, turbulence):
    return operating_point_parameters(float(altitude_m), float(speed_mps), float(mass_kg), float(x_cg), 1.0,
                                      None if turbulence == "none" else turbulence)


def declaration() -> Declaration:
    """What a campaign may name: ka and pressure, the RCAM trim, the manoeuvre and fault libraries."""
    mv = tuple(Kind(k, (("maneuver_code", float(MANEUVER_KINDS.index(k))),),
                    tuple(_p(n, *_MV[n], prefix="mv_") for n in names)) for k, names in _MV_KINDS.items())
    fk = tuple(Kind(k, (("fault_code", float(FAULT_KINDS.index(k))),),
                    tuple(_p(n, *_FAULT[n], prefix="fault_", signed=(n == "amplitude")) for n in names))
               for k, names in _FAULT_KINDS.items())
    sensor_kinds = ("bias", "drift", "stuck", "noise_burst")
    faults = tuple(FaultInput(f"fs{i + 1}", unit, f"sensor y{i + 1}", sensor_kinds, (("fault_sensor", float(i)),))
                   for i, unit in enumerate(("mm", "deg", "mm")))
    faults += (FaultInput("fa", "mA", "servo-valve current", ("ofc_liquid", "ofc_solid", "runaway", "jam")),)
    op = OperatingPoint((Parameter("altitude_m", "m", 0.0, 0.0, 3000.0, "altitude (RCAM: 0-3000 m)"),
                         Parameter("speed_mps", "m/s", 80.0, 60.0, 90.0, "true airspeed (RCAM: 60-90 m/s)"),
                         Parameter("mass_kg", "kg", rcam.M_NOMINAL_KG, 100000.0, 150000.0, "mass"),
                         Parameter("x_cg", "c-bar", rcam.X_CG_FRAC, 0.15, 0.33, "centre of gravity")),
                        (("turbulence", ("none", "light", "moderate", "severe")),), _trim)
    params = (Parameter("ka_scale", "-", 1.0, 0.5, 1.5, "actuator gain k_ci / nominal"),
              Parameter("dP_scale", "-", 1.0, 0.3, 1.2, "hydraulic pressure / nominal (206.8 bar)",
                        kernel="dP_Pa", factor=206.8e5),
              Parameter("load_scale", "-", 1.0, 0.0, 2.0, "hinge load / nominal"))
    return Declaration(params, mv, fk, faults, op)


def validate(P, names, duration_s) -> None:
    """Reject scenarios the model cannot run, naming the scenario and the parameter."""
    col = {n: i for i, n in enumerate(names)}
    checks = (
        ("dP_Pa", P[:, col["dP_Pa"]] <= 0, "hydraulic pressure must be > 0 Pa"),
        ("dP_ref_Pa", P[:, col["dP_ref_Pa"]] <= 0, "reference pressure must be > 0 Pa"),
        ("piston_area_m2", P[:, col["piston_area_m2"]] <= 0, "piston area must be > 0"),
        ("fault_onset_s", (P[:, col["fault_code"]] > 0) & (P[:, col["fault_onset_s"]] >= duration_s),
         f"fault onset is at or after the horizon ({duration_s} s)"),
        ("fault_code", (P[:, col["fault_code"]] < 0) | (P[:, col["fault_code"]] >= len(FAULT_KINDS))
         | (P[:, col["fault_code"]] != np.round(P[:, col["fault_code"]])), "unknown fault code"),
        ("maneuver_code", (P[:, col["maneuver_code"]] < 0) | (P[:, col["maneuver_code"]] >= len(MANEUVER_KINDS))
         | (P[:, col["maneuver_code"]] != np.round(P[:, col["maneuver_code"]])), "unknown manoeuvre code"),
        ("gamma", P[:, col["gamma"]] <= 0, "gamma must be > 0"),
        ("a_filter", P[:, col["a_filter"]] <= 0, "the filter pole a must be > 0"),
    )
    for name, bad, msg in checks:
        if bad.any():
            b = int(np.flatnonzero(bad)[0])
            raise SpecError(f"scenario {b}: {name} = {P[b, col[name]]:g}: {msg}")


@functools.lru_cache(maxsize=256)
def operating_point_parameters(altitude_m: float, speed_mps: float, mass_kg: float = rcam.M_NOMINAL_KG,
                               x_cg: float = rcam.X_CG_FRAC, dP_scale: float = 1.0,
                               turbulence: str | None = None) -> dict:
    """Kernel parameters of an operating point: trim, density, pressure, gusts.

    Parameters
    ----------
    altitude_m, speed_mps, mass_kg, x_cg : float
        Operating point (RCAM: 0-3 km, 60-90 m/s).
    dP_scale : float
        Hydraulic pressure as a fraction of nominal (206.8 bar).
    turbulence : {None, "light", "moderate", "severe"}
        Dryden intensity.

    Returns
    -------
    dict of str to float
    """
    if not dP_scale > 0:
        raise SpecError(f"dP_scale = {dP_scale}: the hydraulic pressure must be > 0")
    tr = rcam.trim(altitude_m, speed_mps, mass_kg, x_cg)
    out = {"mass_kg": mass_kg, "x_cg": x_cg, "rho_kgm3": float(tr.rho_kgm3), "u0_mps": float(tr.u_mps),
           "w0_mps": float(tr.w_mps), "theta0_rad": float(tr.theta_rad), "i_h_rad": float(tr.i_h_rad),
           "throttle_rad": float(tr.throttle_rad), "dP_Pa": 206.8e5 * dP_scale, "mv_v_mps": speed_mps}
    out.pop("mv_v_mps")
    if turbulence:
        d = dryden_parameters(altitude_m, turbulence)
        out.update(turb_on=1.0, sigma_u_mps=d.sigma_u_mps, sigma_w_mps=d.sigma_w_mps, L_u_m=d.L_u_m, L_w_m=d.L_w_m)
    return out


#: Named operating points used by the validation (RCAM's range; see rcam_aircraft.cruise_and_approach).
OPERATING_POINTS = {"approach": (300.0, 70.0), "cruise": (3000.0, 90.0)}


#: The manoeuvre library at nominal amplitudes (used by the validation: no residual may fire).
#: Stronger ones exist and matter: at approach a 2 g pull-up stalls the actuator for 0.6 s and
#: fires r1, r2 and r7 against the paper's thresholds, a 0.05 rad/s doublet takes r7 to 80 %.
NOMINAL_MANEUVERS = {
    "none": {},
    "step": dict(amplitude_rad_s=0.03, onset_s=1.0, duration_s=5.0),
    "doublet": dict(amplitude_rad_s=0.03, onset_s=1.0, width_s=1.5),
    "3211": dict(amplitude_rad_s=0.03, onset_s=1.0, dt_s=0.8),
    "sweep": dict(amplitude_rad_s=0.02, onset_s=1.0, duration_s=15.0, f0_hz=0.1, f1_hz=3.0),
    "pullup": dict(n_z=1.5, onset_s=1.0, duration_s=3.0, ramp_s=1.0),
    "pushover": dict(n_z=0.5, onset_s=1.0, duration_s=3.0, ramp_s=1.0),
}


def fault_parameters(kind: str, sensor: int = 0, **kw) -> dict:
    """Kernel parameters of a fault of ``elevator_faults.FAULT_KINDS``."""
    out = {"fault_code": float(FAULT_KINDS.index(kind)), "fault_sensor": float(sensor)}
    out.update({f"fault_{k}": float(v) for k, v in kw.items()})
    return out


def maneuver_parameters(kind: str, **kw) -> dict:
    """Kernel parameters of a manoeuvre of ``wcopt.maneuvers.MANEUVER_KINDS``."""
    out = {"maneuver_code": float(MANEUVER_KINDS.index(kind))}
    out.update({f"mv_{k}": float(v) for k, v in kw.items()})
    return out
