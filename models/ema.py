"""Electromechanical actuator (EMA) of a control surface, with its own residual bank.

A second model, written only against the model contract (:mod:`wcopt.contract`,
:class:`wcopt.nonlinear.NonlinearModel`): a DC (brushless, current-controlled)
motor drives a ball screw through a gearbox; the screw's nut is the rod that
moves the surface. Units: rod mm, motor angle rad, motor speed rad/s, current A,
torque N m, time s.

Plant (states theta [rad] motor angle, omega [rad/s] motor speed)::

    x        = c theta,               c = lead / (2 pi N)   [mm/rad]  (rigid transmission)
    omega_r  = sat(K_pos (u - y_x), +-omega_max),  K_pos = kpos / c   (position loop on the rod sensor)
    i        = sat(K_w (omega_r - omega), +-i_max)            (speed loop; ideal current loop)
    J omega' = K_t i - T_c tanh(omega / omega_s) - b omega - k_theta theta - T_stop(x) - f_tau
    k_theta  = k_h c^2 / 1000  [N m/rad]                      (hinge load, a spring on the rod)

The current loop (bandwidth ~1 kHz [E], far above the 100 Hz monitor) is ideal:
the drive delivers the saturated demand, measured by the control lane's own
sensor. The *monitor* lane (this FDI) reads a second current sensor y_i (as in
COM/MON EMA electronics), so its bias f_i is a pure output fault. The speed loop
uses the resolver's tracking-loop speed, taken as the motor speed (a constant
resolver offset does not change a speed). Friction: Coulomb, smoothed with tanh
so the casadi graph has no branch, plus viscous. End stops: a stiff spring
beyond the stroke. The command is the trim position plus a manoeuvre, clipped
to the stroke and rate-limited by the ECU at ``rate_max_mm_s`` once per frame;
the position loop (1 kHz, in the substeps) interpolates it linearly from one
frame's value to the next (a causal first-order hold: one frame of delay).

Sensors, sampled every frame (``FRAME_S``): y_i = i + f_i + n_i [A] (monitor
current sensor), y_theta = theta + f_theta + n_theta [rad] (resolver, multi-turn),
y_x = x + f_x + n_x [mm] (LVDT; the same sample closes the position loop).

Residual bank (analytical redundancy, h = a/(s+a), inputs [y_i, y_theta, y_x, u]):

* r1 [mm]   = h (y_x - c y_theta): kinematics of screw lead and gear ratio;
* r2 [A]    = h (y_i - K_w (K_pos (u - y_x) - s y_theta)): replica of the control
  law, the current the drive must deliver given the measured motion;
* r3 [N m]  = h^2 (K_t y_i - (J s^2 + b s + k_theta) y_theta): torque balance of the
  motor-angle dynamics (friction and the hinge-load uncertainty are not modelled);
* r4 [mm]   = h (c y_theta - T(s) u): commanded vs measured motion (the motor angle
  through the screw), T the nominal closed loop from u to the rod.

Every entry of S-bar below is exact (``build_linear`` and ``wcopt.signatures``);
columns f_i [A], f_theta [rad], f_x [mm], f_tau [N m]::

          f_i  f_theta  f_x  f_tau     DC gain
    r1     0      1      1     0       -c, 1
    r2     1     -1      0     0       1 (f_theta: transient only, through s y_theta)
    r3     1      1      0     1       K_t, -k_theta (weak: 0.040 N m/rad), 1
    r4     0      1      1     1       c, -T(0) = -0.962, droop -0.096 mm/(N m) (weak)

The weak entries are physics, not design: a motor-angle bias changes the load
torque the monitor expects only through the hinge spring k_theta, and a torque
fault moves the rod only by the position loop's droop (its stiffness is 25x the
hinge's). ``campaigns/ema.yaml`` therefore treats (r3, f_theta) and (r4, f_tau)
as "don't care" (-1) for threshold synthesis. The same physics makes f_theta and
f_x inseparable at DC: the loop moves the rod until y_x = u, so both show up only
as a disagreement of the two position sensors (r1, r4).

Parameters ([S]/[D]/[E] as in ``shared/model-data.md``; section 3 of that file
names EMA sources but gives no numbers, so the EMA is sized here for the same
surface as section 1):

==================  =============  ====================================================
kinematics          c = 0.0995     lead 5 mm [E] (aerospace ball/roller screws 2-10 mm),
                    mm/rad         gear ratio 8 [E]
stroke              -23.1..13.1 mm [D] section 1 (-30..+17 deg / 1.3 deg/mm)
speed limit         377 rad/s      [D] 37.5 mm/s, section 1's no-load rate (k_ci i_max)
command rate limit  30 mm/s        [E] below the speed limit (rate-limited ECU command)
K_t, i_max          0.5 N m/A, 20 A [D] stall 10 N m = 100 kN at the rod, section 1's
                                   103 kN stall load; K_t of a ~3 kW servo motor [E]
K_t uncertainty     +-5 %          [E] NdFeB -0.12 %/K over +-40 K
J                   6e-4 kg m^2    [E] rotor 5e-4 + gearbox/screw/surface reflected;
                                   a 10 kg m^2 surface adds 10 (kf c pi/180)^2 = 5e-5
b, T_c              2e-4 N m s/rad, [E] T_c = 1 % of stall torque (~1 kN at the rod)
                    0.1 N m
omega_s             1 rad/s        [E] tanh smoothing (0.1 mm/s at the rod)
k_h                 4000 N/mm      [D] section 1 hinge load at approach (q 3 kPa,
                                   S_e 8.5 m^2, c_e 1.3 m, C_h,delta -0.25/rad, r 44.1 mm)
K_w, kpos           0.1 A s/rad,   [E] speed-loop pole K_t K_w / J = 83 rad/s; position
                    20 1/s         loop 20 1/s: closed-loop poles -37.7, -46.0 rad/s
noise               0.02 A, 2e-3   [E] 0.1 % of the 20 A range; resolver ~7 arcmin;
                    rad, 0.015 mm  rod as section 1 (0.015 mm)
filter pole a       10 rad/s       [E]
==================  =============  ====================================================

Monitor (FDI), every frame of ``FRAME_S`` = 2 ms (500 Hz; EMA electronics run
their loops at kHz rates, and the replica r2 needs the motor speed from the
differentiated resolver angle, which a 100 Hz frame gets wrong by amperes during
accelerations): rate-limit the command, sample the sensors and the applied
command, run the bank, exactly discretized for inputs linear between samples
(made causal with xi = x - G1 v, see ``_discrete_bank``), and return the residuals
(wcopt applies the Narendra evaluation, eq. 16) and the measured signals (``MEASURED``: the
command, its rate and the drive current, for adaptive thresholds). The plant is integrated with RK4 at 1 ms
(``FRAME_S / N_SUBSTEPS``).
"""

from __future__ import annotations

import functools
import math

import casadi as ca
import numpy as np
import sympy as sp
from scipy.linalg import expm

from wcopt.contract import Declaration, FaultInput, Kind, Parameter
from wcopt.errors import SpecError
from wcopt.filters import FilterBank
from wcopt.lti import StateSpace, rational, s
from wcopt.model import LinearModel
from wcopt.nonlinear import NonlinearModel
from wcopt.plant import Plant

__all__ = ["PARAMETERS", "PARAM_NAMES", "NOISE_NAMES", "RESIDUALS", "MEASURED", "RESIDUAL_UNITS", "FAULTS", "DESIGNED",
           "THRESHOLDS", "FAULT_KINDS", "MANEUVER_KINDS", "transmission_mm_per_rad", "hinge_Nm_per_rad",
           "equilibrium", "filter_transfer", "filter_bank", "linear_plant", "build_linear", "build_functions",
           "build", "declaration", "validate", "fault_parameters", "maneuver_parameters"]

FRAME_S = 0.002
N_SUBSTEPS = 2

#: (name, default, unit) of every kernel parameter.
PARAMETERS = (
    # motor, transmission, load
    ("J_kgm2", 6e-4, "kg m^2"), ("kt_Nm_per_A", 0.5, "N m/A"), ("kt_scale", 1.0, "-"),
    ("b_Nms_per_rad", 2e-4, "N m s/rad"), ("tc_Nm", 0.1, "N m"), ("friction_scale", 1.0, "-"),
    ("omega_s_rad_s", 1.0, "rad/s"), ("lead_mm", 5.0, "mm"), ("gear_ratio", 8.0, "-"),
    ("hinge_N_per_mm", 4000.0, "N/mm"), ("load_scale", 1.0, "-"), ("i_max_A", 20.0, "A"),
    ("rod_min_mm", -23.1, "mm"), ("rod_max_mm", 13.1, "mm"), ("stop_N_per_mm", 1e5, "N/mm"),
    # ECU: position and speed loops, command shaping
    ("kw_A_s_per_rad", 0.1, "A s/rad"), ("kpos_per_s", 20.0, "1/s"), ("omega_max_rad_s", 377.0, "rad/s"),
    ("rate_max_mm_s", 30.0, "mm/s"), ("trim_mm", 0.0, "mm"),
    # manoeuvre
    ("maneuver_code", 0.0, "-"), ("mv_amplitude_mm", 0.0, "mm"), ("mv_onset_s", 1.0, "s"),
    ("mv_width_s", 1.0, "s"), ("mv_frequency_hz", 0.5, "Hz"),
    # fault
    ("fault_code", 0.0, "-"), ("fault_sensor", 0.0, "-"), ("fault_amplitude", 0.0, "A, rad, mm or N m (drift: /s)"),
    ("fault_onset_s", 5.0, "s"), ("fault_loss", 0.0, "-"), ("jam_tau_s", 0.002, "s"),
    # sensors
    ("noise_scale", 1.0, "-"), ("sigma_i_A", 0.02, "A"), ("sigma_theta_rad", 2e-3, "rad"),
    ("sigma_x_mm", 0.015, "mm"),
    # evaluation (eq. 16)
    ("alpha", 0.2, "-"), ("beta", 0.2, "1/s"), ("gamma", 0.2, "1/s"),
)
PARAM_NAMES = tuple(n for n, _, _ in PARAMETERS)
DEFAULTS = {n: v for n, v, _ in PARAMETERS}
NOISE_NAMES = ("n_i", "n_theta", "n_x")

RESIDUALS = ("r1", "r2", "r3", "r4")
#: (name, unit) of the signals the ECU measures, the 4th output of ``sample`` (for adaptive
#: thresholds), each the value it has at the frame: the rate-limited rod command it sends this frame,
#: its backward difference over the frame, and the motor current the drive delivers at the sample
#: (the control lane's own current sensor, not the monitor's y_i: its fault f_i is not in it).
MEASURED = (("u_mm", "mm"), ("u_rate_mm_s", "mm/s"), ("i_A", "A"))
RESIDUAL_UNITS = ("mm", "A", "N m", "mm")
FAULTS = ("f_i", "f_theta", "f_x", "f_tau")
FILTER_INPUTS = ("y_i", "y_theta", "y_x", "u")
#: Designed S-bar: the exact structure of the bank on the linear plant (see the module docstring).
DESIGNED = ((0, 1, 1, 0),
            (1, -1, 0, 0),
            (1, 1, 0, 1),
            (0, 1, 1, 1))
#: Reference thresholds J_th [residual units]: those of ``campaigns/ema.yaml`` (rounded).
THRESHOLDS = (0.13, 0.52, 0.32, 0.13)
#: Filter pole a [1/s].
A_FILTER = 10.0

FAULT_KINDS = ("none", "bias", "drift", "offset", "torque_loss", "jam")
MANEUVER_KINDS = ("none", "step", "doublet", "sine")


# ------------------------------------------------------------------ physics shared by both models
def transmission_mm_per_rad(lead_mm, gear_ratio):
    """Rod travel per motor radian c = lead / (2 pi N) [mm/rad]."""
    return lead_mm / (2.0 * math.pi * gear_ratio)


def hinge_Nm_per_rad(hinge_N_per_mm, c_mm_per_rad):
    """Hinge spring seen at the motor, k_theta = k_h c^2 / 1000 [N m/rad] (F x' = T omega)."""
    return hinge_N_per_mm * c_mm_per_rad ** 2 / 1000.0


def equilibrium(P: dict, u_mm: float) -> float:
    """Motor angle [rad] at rest under the command ``u_mm``, from the torque balance.

    K_t K_w K_pos (u - c theta) = k_theta theta (no friction at rest, no saturation).
    """
    c = transmission_mm_per_rad(P["lead_mm"], P["gear_ratio"])
    gain = P["kt_Nm_per_A"] * P["kt_scale"] * P["kw_A_s_per_rad"] * P["kpos_per_s"] / c
    k_th = P["load_scale"] * hinge_Nm_per_rad(P["hinge_N_per_mm"], c)
    return gain * u_mm / (gain * c + k_th)


def _exact(P: dict) -> dict:
    """Exact rationals of the linear model's numbers (decimal meaning of each float)."""
    c = rational(transmission_mm_per_rad(float(P["lead_mm"]), float(P["gear_ratio"])))
    out = {k: rational(float(v)) for k, v in P.items()}
    out["c"] = c
    out["k_theta"] = out["hinge_N_per_mm"] * c ** 2 / 1000
    out["K_pos"] = out["kpos_per_s"] / c
    return out


def _linear_matrices(P: dict):
    """Exact (A, B, C, D) of the closed loop, states [theta, omega].

    Inputs u | f_i f_theta f_x f_tau | n_i n_theta n_x; outputs y_i, y_theta, y_x.
    """
    E = _exact(P)
    J, Kt, b, Kw, Kp, c, k = (E["J_kgm2"], E["kt_Nm_per_A"], E["b_Nms_per_rad"], E["kw_A_s_per_rad"], E["K_pos"],
                              E["c"], E["k_theta"])
    A1 = Kt * Kw
    A = sp.Matrix([[0, 1], [-(A1 * Kp * c + k) / J, -(A1 + b) / J]])
    B = sp.Matrix([[0] * 8, [A1 * Kp / J, 0, 0, -A1 * Kp / J, -1 / J, 0, 0, -A1 * Kp / J]])
    C = sp.Matrix([[-Kw * Kp * c, -Kw], [1, 0], [c, 0]])
    D = sp.Matrix([[Kw * Kp, 1, 0, -Kw * Kp, 0, 1, 0, -Kw * Kp],
                   [0, 0, 1, 0, 0, 0, 1, 0],
                   [0, 0, 0, 1, 0, 0, 0, 1]])
    return A, B, C, D


_D = DEFAULTS


def linear_plant(J_kgm2=_D["J_kgm2"], kt_Nm_per_A=_D["kt_Nm_per_A"], b_Nms_per_rad=_D["b_Nms_per_rad"],
                 hinge_N_per_mm=_D["hinge_N_per_mm"], lead_mm=_D["lead_mm"], gear_ratio=_D["gear_ratio"],
                 kw_A_s_per_rad=_D["kw_A_s_per_rad"], kpos_per_s=_D["kpos_per_s"], a_filter=A_FILTER) -> Plant:
    """The EMA linearized: no saturation, no Coulomb friction, no end stops.

    Parameters
    ----------
    J_kgm2 : float
        Inertia at the motor [kg m^2].
    kt_Nm_per_A : float
        Torque constant [N m/A].
    b_Nms_per_rad : float
        Viscous friction at the motor [N m s/rad].
    hinge_N_per_mm : float
        Hinge-load spring at the rod [N/mm].
    lead_mm, gear_ratio : float
        Screw lead [mm] and gear ratio [-].
    kw_A_s_per_rad : float
        Speed-loop gain [A s/rad].
    kpos_per_s : float
        Position-loop gain [1/s] (rod speed per rod error).
    a_filter : float
        Filter pole [1/s] (unused by the plant; one signature for both).

    Returns
    -------
    Plant
        States [theta rad, omega rad/s]; inputs u [mm]; faults f_i [A],
        f_theta [rad], f_x [mm], f_tau [N m]; noise n_i [A], n_theta [rad],
        n_x [mm]; outputs y_i [A], y_theta [rad], y_x [mm]. Its exact
        transfer matrix comes from the exact matrices (the state space is
        the physical one, not a reduced one).
    """
    P = dict(J_kgm2=J_kgm2, kt_Nm_per_A=kt_Nm_per_A, b_Nms_per_rad=b_Nms_per_rad, hinge_N_per_mm=hinge_N_per_mm,
             lead_mm=lead_mm, gear_ratio=gear_ratio, kw_A_s_per_rad=kw_A_s_per_rad, kpos_per_s=kpos_per_s)
    A, B, C, D = _linear_matrices(P)
    G = (C * (s * sp.eye(2) - A).inv() * B + D).applyfunc(lambda e: sp.cancel(sp.together(e)))
    num = [np.array(M.evalf(), dtype=float) for M in (A, B, C, D)]
    units = {"u": "mm", "f_i": "A", "f_theta": "rad", "f_x": "mm", "f_tau": "N m", "n_i": "A", "n_theta": "rad",
             "n_x": "mm", "y_i": "A", "y_theta": "rad", "y_x": "mm"}
    return Plant(StateSpace(*num), {"u": ("u",), "f": FAULTS, "n": NOISE_NAMES}, ("y_i", "y_theta", "y_x"), units,
                 G, "EMA, linearized (loop on the rod sensor)")


def filter_transfer(J_kgm2=_D["J_kgm2"], kt_Nm_per_A=_D["kt_Nm_per_A"], b_Nms_per_rad=_D["b_Nms_per_rad"],
                    hinge_N_per_mm=_D["hinge_N_per_mm"], lead_mm=_D["lead_mm"], gear_ratio=_D["gear_ratio"],
                    kw_A_s_per_rad=_D["kw_A_s_per_rad"], kpos_per_s=_D["kpos_per_s"],
                    a_filter=A_FILTER) -> sp.Matrix:
    """Q(s) of the bank, shape (4, 4), columns [y_i, y_theta, y_x, u] (module docstring)."""
    E = _exact(dict(J_kgm2=J_kgm2, kt_Nm_per_A=kt_Nm_per_A, b_Nms_per_rad=b_Nms_per_rad,
                    hinge_N_per_mm=hinge_N_per_mm, lead_mm=lead_mm, gear_ratio=gear_ratio,
                    kw_A_s_per_rad=kw_A_s_per_rad, kpos_per_s=kpos_per_s, a_filter=a_filter))
    J, Kt, b, Kw, Kp, c, k, a = (E["J_kgm2"], E["kt_Nm_per_A"], E["b_Nms_per_rad"], E["kw_A_s_per_rad"],
                                 E["K_pos"], E["c"], E["k_theta"], E["a_filter"])
    h = a / (s + a)
    A1 = Kt * Kw
    T = A1 * Kp * c / (J * s ** 2 + (A1 + b) * s + A1 * Kp * c + k)
    return sp.Matrix([
        [0, -c * h, h, 0],
        [h, Kw * s * h, Kw * Kp * h, -Kw * Kp * h],
        [Kt * h ** 2, -(J * s ** 2 + b * s + k) * h ** 2, 0, 0],
        [0, c * h, 0, -T * h],
    ])


def _row_realization(row) -> tuple:
    """Observable canonical form of one row [N_1 ... N_m] / d(s), d = lcm of the denominators.

    Minimal for every row here (d coprime with the numerators' gcd); returns
    float (A, B, C, D) with one output.
    """
    row = [sp.cancel(sp.together(e)) for e in row]
    den = sp.Integer(1)
    for e in row:
        den = sp.lcm(den, sp.fraction(e)[1])
    dpoly = sp.Poly(den, s)
    lead = dpoly.LC()
    dc = [c / lead for c in dpoly.all_coeffs()]          # monic, highest first
    n = dpoly.degree()
    Bc, Dc = np.zeros((n, len(row))), np.zeros((1, len(row)))
    for k, e in enumerate(row):
        num = sp.Poly(sp.cancel(e * den / lead), s)      # e = num / (monic d)
        q, r = sp.div(num, sp.Poly(den / lead, s))
        Dc[0, k] = float(q.as_expr())
        coeffs = [] if r.is_zero else r.all_coeffs()
        coeffs = [0] * (n - len(coeffs)) + list(coeffs)
        Bc[:, k] = [float(v) for v in coeffs]             # s^(n-1) ... s^0
    Ac = np.zeros((n, n))
    Ac[:, 0] = [-float(v) for v in dc[1:]]
    Ac[:-1, 1:] = np.eye(n - 1)
    Cc = np.zeros((1, n))
    Cc[0, 0] = 1.0
    return Ac, Bc, Cc, Dc


def _bank_realization(Q: sp.Matrix) -> StateSpace:
    """Block-diagonal realization, one minimal block per residual (7 states here)."""
    blocks = [_row_realization(list(Q.row(j))) for j in range(Q.shape[0])]
    n = sum(b[0].shape[0] for b in blocks)
    A, B, C = np.zeros((n, n)), np.zeros((n, Q.shape[1])), np.zeros((Q.shape[0], n))
    D = np.zeros((Q.shape[0], Q.shape[1]))
    k = 0
    for j, (Ab, Bb, Cb, Db) in enumerate(blocks):
        m = Ab.shape[0]
        A[k:k + m, k:k + m], B[k:k + m], C[j, k:k + m], D[j] = Ab, Bb, Cb[0], Db[0]
        k += m
    return StateSpace(A, B, C, D)


def filter_bank(**parameters) -> FilterBank:
    """The bank at the given (nominal) parameters, in its block realization.

    Built with the :class:`FilterBank` constructor, not ``from_transfer``: the
    realizations it offers are ``first_order`` (one common pole; here the
    poles are -a and those of T) and ``minimal``. Until issue 20 the
    ``minimal`` reduction (unscaled Krylov blocks B, AB, ..., A^13 B) dropped
    real states of this bank; ``wcopt.lti.minimal_realization`` now balances,
    decouples the poles by magnitude and reduces each part by orthogonal
    staircases, and keeps them. The block realization stays: its blocks are
    minimal by construction, one per residual, and ``tests/test_ema.py``
    checks them against Q(s).
    """
    Q = filter_transfer(**parameters).applyfunc(lambda e: sp.cancel(sp.together(e)))
    return FilterBank(Q, RESIDUALS, FILTER_INPUTS, _bank_realization(Q), "block (one minimal block per residual)")


#: Parameters of the linear model: the plant's (the kernel defaults) and the filter pole.
_LINEAR_NOMINAL = {**{k: DEFAULTS[k] for k in ("J_kgm2", "kt_Nm_per_A", "b_Nms_per_rad", "hinge_N_per_mm",
                                               "lead_mm", "gear_ratio", "kw_A_s_per_rad", "kpos_per_s")},
                   "a_filter": A_FILTER}
_LINEAR_UNITS = {"J_kgm2": "kg m^2", "kt_Nm_per_A": "N m/A", "b_Nms_per_rad": "N m s/rad", "hinge_N_per_mm": "N/mm",
                 "lead_mm": "mm", "gear_ratio": "-", "kw_A_s_per_rad": "A s/rad", "kpos_per_s": "1/s",
                 "a_filter": "1/s"}


def build_linear() -> LinearModel:
    """The EMA without saturation, Coulomb friction and stops, with the same bank and S-bar."""
    return LinearModel(
        name="ema_linear", parameters=dict(_LINEAR_NOMINAL), parameter_units=dict(_LINEAR_UNITS),
        make_plant=linear_plant, make_filter=filter_bank, designed=DESIGNED, alpha=0.2, beta=0.2, gamma=0.2,
        thresholds=THRESHOLDS, noise_std={n: DEFAULTS[k] for n, k in zip(NOISE_NAMES, ("sigma_i_A", "sigma_theta_rad",
                                                                                   "sigma_x_mm"))},
        residual_units=RESIDUAL_UNITS,
        parameter_bounds={"kt_Nm_per_A": (0.25, 1.0), "hinge_N_per_mm": (0.0, 8000.0), "J_kgm2": (3e-4, 1.2e-3)},
        sample_time_s=FRAME_S)


# ------------------------------------------------------------------ the nonlinear model
@functools.lru_cache(maxsize=4)
def _discrete_bank(frame_s: float):
    """Exact discretization of the bank for inputs linear between samples (first-order hold).

    The sensors are smooth and the command is applied as the ECU interpolates
    it, linearly between frames, so every input is treated as linear between
    samples: x' = A x + B v gives x[k+1] = Phi x[k] + G0 v[k] + G1 (v[k+1] - v[k]); causal state
    xi = x - G1 v gives xi[k+1] = Phi xi[k] + (Phi G1 + G0 - G1) v[k] and
    r[k] = C xi[k] + (C G1 + D) v[k]. Also the steady state xi = M_ss v for a
    constant v. Returns numpy arrays (Phi, Gxi, C, Dr, M_ss).
    """
    ss = filter_bank(**_LINEAR_NOMINAL).ss
    n, m = ss.n_states, ss.n_inputs
    T = float(frame_s)
    M = np.zeros((n + 2 * m, n + 2 * m))
    M[:n, :n], M[:n, n:n + m], M[n:n + m, n + m:] = ss.A * T, ss.B * T, np.eye(m)
    E = expm(M)
    Phi, G0, G1 = E[:n, :n], E[:n, n:n + m], E[:n, n + m:]
    Gxi = Phi @ G1 + G0 - G1
    Dr = ss.C @ G1 + ss.D
    M_ss = np.linalg.solve(np.eye(n) - Phi, Gxi)
    return Phi, Gxi, ss.C, Dr, M_ss


def _dm(M) -> ca.DM:
    """A constant matrix with its exact zeros structural (no operations on them)."""
    return ca.sparsify(ca.DM(np.asarray(M, dtype=float)))


def _params(p):
    return {n: p[i] for i, n in enumerate(PARAM_NAMES)}


def _sat(x, lim):
    return ca.fmin(ca.fmax(x, -lim), lim)


def _code(P, name, k):
    return P[name] == float(k)


def _maneuver(P, t):
    """Command offset from the trim [mm]: none, step, doublet or sine."""
    A, t0, w, f = P["mv_amplitude_mm"], P["mv_onset_s"], P["mv_width_s"], P["mv_frequency_hz"]
    on = t >= t0
    step = ca.if_else(on, A, 0.0)
    doublet = ca.if_else(on * (t < t0 + w), A, ca.if_else((t >= t0 + w) * (t < t0 + 2 * w), -A, 0.0))
    sine = ca.if_else(on, A * ca.sin(2 * math.pi * f * (t - t0)), 0.0)
    return ca.if_else(_code(P, "maneuver_code", 1), step, ca.if_else(
        _code(P, "maneuver_code", 2), doublet, ca.if_else(_code(P, "maneuver_code", 3), sine, 0.0)))


def _fault(P, t):
    """(sensor offsets [y_i A, y_theta rad, y_x mm], torque fault [N m], torque loss [-], jam [0/1]) at t."""
    on = t >= P["fault_onset_s"]
    A = P["fault_amplitude"]
    size = ca.if_else(_code(P, "fault_code", 1), A, ca.if_else(_code(P, "fault_code", 2),
                                                               A * (t - P["fault_onset_s"]), 0.0))
    size = ca.if_else(on, size, 0.0)
    sensors = ca.vertcat(*[ca.if_else(_code(P, "fault_sensor", j), size, 0.0) for j in range(3)])
    torque = ca.if_else(on * _code(P, "fault_code", 3), A, 0.0)
    loss = ca.if_else(on * _code(P, "fault_code", 4), P["fault_loss"], 0.0)
    jam = ca.if_else(on * _code(P, "fault_code", 5), 1.0, 0.0)
    return sensors, torque, loss, jam


def _drive(P, theta, omega, u, y_x):
    """ECU and drive: (current [A], saturated [0/1]) for the motion and the measured rod position."""
    c = transmission_mm_per_rad(P["lead_mm"], P["gear_ratio"])
    omega_r = _sat(P["kpos_per_s"] / c * (u - y_x), P["omega_max_rad_s"])
    i_ref = P["kw_A_s_per_rad"] * (omega_r - omega)
    return _sat(i_ref, P["i_max_A"]), ca.if_else(ca.fabs(i_ref) > P["i_max_A"], 1.0, 0.0)


def _command(hold, t, frame_s):
    """The command the position loop sees at t [mm]: linear from u[k-1] to u[k] over frame k."""
    return hold[0] + (hold[1] - hold[0]) * (t - hold[3]) / frame_s


def _rhs(xc, u, n_x, P, flt):
    """[theta', omega'] and the saturation flag, for the command u and the held y_x noise."""
    theta, omega = xc[0], xc[1]
    sensors, torque_fault, loss, jam = flt
    c = transmission_mm_per_rad(P["lead_mm"], P["gear_ratio"])
    x = c * theta
    i, sat = _drive(P, theta, omega, u, x + sensors[2] + n_x)
    k_th = P["load_scale"] * hinge_Nm_per_rad(P["hinge_N_per_mm"], c)
    stop = P["stop_N_per_mm"] * (ca.fmax(x - P["rod_max_mm"], 0.0) + ca.fmin(x - P["rod_min_mm"], 0.0)) * c / 1000.0
    friction = P["friction_scale"] * P["tc_Nm"] * ca.tanh(omega / P["omega_s_rad_s"]) + P["b_Nms_per_rad"] * omega
    torque = P["kt_Nm_per_A"] * P["kt_scale"] * (1.0 - loss) * i - friction - k_th * theta - stop - torque_fault
    omega_dot = (1.0 - jam) * torque / P["J_kgm2"] - jam * omega / P["jam_tau_s"]
    return ca.vertcat(omega, omega_dot), sat


@functools.lru_cache(maxsize=4)
def build_functions(frame_s: float = FRAME_S, n_substeps: int = N_SUBSTEPS):
    """The SX functions ``init``, ``sample``, ``substep`` of the contract, and ``rhs``."""
    Phi, Gxi, Cf, Dr, M_ss = _discrete_bank(frame_s)
    nf = Phi.shape[0]
    p = ca.SX.sym("p", len(PARAM_NAMES))
    P = _params(p)
    xc = ca.SX.sym("xc", 2)                 # theta [rad], omega [rad/s]
    xd = ca.SX.sym("xd", 1 + nf)            # rate-limited command [mm], filter xi
    e = ca.SX.sym("e", len(NOISE_NAMES))
    t = ca.SX.sym("t", 1)
    hold = ca.SX.sym("hold", 4)             # command u[k-1], u[k] [mm], rod-sensor noise [mm], frame start [s]
    c = transmission_mm_per_rad(P["lead_mm"], P["gear_ratio"])

    def measure(theta, omega, u, noise, sensors):
        """Sensor samples [y_i, y_theta, y_x] with the current the drive delivers under u."""
        y_x = c * theta + sensors[2] + noise[2]
        i, _ = _drive(P, theta, omega, u, y_x)
        return ca.vertcat(i + sensors[0] + noise[0], theta + sensors[1] + noise[1], y_x)

    def residuals(xi, v):
        return ca.mtimes(_dm(Cf), xi) + ca.mtimes(_dm(Dr), v)

    # ---- init: at rest at the trim, the filter in its steady state
    u0 = ca.fmin(ca.fmax(P["trim_mm"], P["rod_min_mm"]), P["rod_max_mm"])
    theta0 = equilibrium(P, u0)
    v0 = ca.vertcat(measure(theta0, 0.0, u0, ca.SX.zeros(3), ca.SX.zeros(3)), u0)
    xi0 = ca.mtimes(_dm(M_ss), v0)
    init = ca.Function("init", [p], [ca.densify(ca.vertcat(theta0, 0.0)), ca.densify(ca.vertcat(u0, xi0))],
                       ["p"], ["xc0", "xd0"])

    # ---- flight computer at t
    T = frame_s
    flt = _fault(P, t[0])
    ns = P["noise_scale"]
    noise = ca.vertcat(ns * P["sigma_i_A"] * e[0], ns * P["sigma_theta_rad"] * e[1], ns * P["sigma_x_mm"] * e[2])
    u_cmd = ca.fmin(ca.fmax(P["trim_mm"] + _maneuver(P, t[0]), P["rod_min_mm"]), P["rod_max_mm"])
    u_prev = xd[0]                          # applied at t: the loop ramps from it to u over the frame
    u = u_prev + _sat(u_cmd - u_prev, P["rate_max_mm_s"] * T)
    v = ca.vertcat(measure(xc[0], xc[1], u_prev, noise, flt[0]), u_prev)
    xi = xd[1:1 + nf]
    r = residuals(xi, v)
    xi_next = ca.mtimes(_dm(Phi), xi) + ca.mtimes(_dm(Gxi), v)
    # measured signals (MEASURED): the command sent this frame, its rate, the control lane's current
    i_drive, _ = _drive(P, xc[0], xc[1], u_prev, c * xc[0] + flt[0][2] + noise[2])
    m = ca.vertcat(u, (u - u_prev) / T, i_drive)
    outputs = [ca.vertcat(u, xi_next), ca.vertcat(u_prev, u, noise[2], t[0]), r, m]
    sample = ca.Function("sample", [xc, xd, e, p, t], [ca.densify(o) for o in outputs],
                         ["xc", "xd", "e", "p", "t"], ["xd_next", "hold", "r", "m"])

    # ---- plant substep: RK4, fault signals held over the substep
    h = frame_s / n_substeps
    flt_sub = _fault(P, t[0])
    def f(x, tau):
        return _rhs(x, _command(hold, t[0] + tau, frame_s), hold[2], P, flt_sub)

    k1, sat = f(xc, 0.0)
    k2, _ = f(xc + h / 2 * k1, h / 2)
    k3, _ = f(xc + h / 2 * k2, h / 2)
    k4, _ = f(xc + h * k3, h)
    substep = ca.Function("substep", [xc, hold, p, t], [xc + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), sat],
                          ["xc", "hold", "p", "t"], ["xc_next", "stall"])
    rhs = ca.Function("rhs", [xc, hold, p, t], [f(xc, 0.0)[0]], ["xc", "hold", "p", "t"], ["xc_dot"])
    return init, sample, substep, rhs


def build(frame_s: float = FRAME_S, n_substeps: int = N_SUBSTEPS) -> NonlinearModel:
    """The nonlinear EMA model of the contract (module docstring)."""
    init, sample, substep, _ = build_functions(frame_s, n_substeps)
    return NonlinearModel(
        name="ema", init=init, sample=sample, substep=substep, param_names=PARAM_NAMES,
        param_defaults=dict(DEFAULTS), param_units={n: u for n, _, u in PARAMETERS}, noise_names=NOISE_NAMES,
        frame_s=frame_s, n_substeps=n_substeps, residuals=RESIDUALS, faults=FAULTS, designed=DESIGNED,
        thresholds=THRESHOLDS, residual_units=RESIDUAL_UNITS, declaration=declaration(), validate=validate,
        measured=tuple(n for n, _ in MEASURED), measured_units=tuple(u for _, u in MEASURED))


def _p(name, unit, nominal, lower, upper, description, kernel, signed=False):
    return Parameter(name, unit, nominal, lower, upper, description, kernel=kernel, signed=signed)


def declaration() -> Declaration:
    """What a campaign may name: four uncertain parameters, four manoeuvres, five fault kinds."""
    params = (Parameter("kt_scale", "-", 1.0, 0.5, 1.5, "torque constant / nominal (0.5 N m/A)"),
              Parameter("friction_scale", "-", 1.0, 0.0, 5.0, "Coulomb friction / nominal (0.1 N m)"),
              Parameter("load_scale", "-", 1.0, 0.0, 2.0, "hinge stiffness / nominal (4000 N/mm)"),
              Parameter("trim_mm", "mm", 0.0, -20.0, 12.0, "trim rod position (start and command offset)"))
    amp = _p("amplitude_mm", "mm", 1.0, -20.0, 20.0, "command amplitude about the trim", "mv_amplitude_mm")
    onset = _p("onset_s", "s", 1.0, 0.0, 600.0, "manoeuvre start", "mv_onset_s")
    maneuvers = (Kind("none", (("maneuver_code", 0.0),), (), "hold the trim"),
                 Kind("step", (("maneuver_code", 1.0),), (amp, onset), "rod position step (rate-limited)"),
                 Kind("doublet", (("maneuver_code", 2.0),),
                      (amp, onset, _p("width_s", "s", 1.0, 0.05, 30.0, "pulse width", "mv_width_s")),
                      "+A for width_s, then -A for width_s"),
                 Kind("sine", (("maneuver_code", 3.0),),
                      (amp, onset, _p("frequency_hz", "Hz", 0.5, 0.01, 10.0, "frequency", "mv_frequency_hz")),
                      "A sin(2 pi f (t - onset))"))
    f_onset = _p("onset_s", "s", math.nan, 0.0, 600.0, "fault onset (required)", "fault_onset_s")
    f_amp = _p("amplitude", "A, rad, mm or N m", 0.0, -1e3, 1e3, "size, times the family's sign",
               "fault_amplitude", signed=True)
    f_rate = _p("amplitude", "A/s, rad/s, mm/s", 0.0, -1e3, 1e3, "drift rate, times the family's sign",
                "fault_amplitude", signed=True)
    kinds = (Kind("bias", (("fault_code", 1.0),), (f_amp, f_onset), "sensor offset from onset"),
             Kind("drift", (("fault_code", 2.0),), (f_rate, f_onset), "sensor offset growing linearly"),
             Kind("offset", (("fault_code", 3.0),), (f_amp, f_onset),
                  "constant extra torque on the motor shaft (e.g. a control-lane current-sensor offset)"),
             Kind("torque_loss", (("fault_code", 4.0),),
                  (f_onset, _p("loss", "-", 0.5, 0.0, 1.0, "fraction of K_t lost (demagnetization, open phase)",
                               "fault_loss")), "motor torque constant reduced"),
             Kind("jam", (("fault_code", 5.0),), (f_onset,), "the transmission locks (motor stops in ~2 ms)"))
    faults = (FaultInput("f_i", "A", "monitor current sensor y_i", ("bias", "drift"), (("fault_sensor", 0.0),)),
              FaultInput("f_theta", "rad", "motor-angle sensor y_theta (resolver)", ("bias", "drift"),
                         (("fault_sensor", 1.0),)),
              FaultInput("f_x", "mm", "rod-position sensor y_x (closes the position loop)", ("bias", "drift"),
                         (("fault_sensor", 2.0),)),
              FaultInput("f_tau", "N m", "motor shaft torque", ("offset", "torque_loss", "jam")))
    return Declaration(params, maneuvers, kinds, faults, None)


def validate(P, names, duration_s) -> None:
    """Reject scenarios the model cannot run, naming the scenario and the parameter."""
    col = {n: i for i, n in enumerate(names)}

    def bad_code(name, n):
        v = P[:, col[name]]
        return (v < 0) | (v >= n) | (v != np.round(v))

    checks = (
        ("fault_code", bad_code("fault_code", len(FAULT_KINDS)), "unknown fault code"),
        ("fault_sensor", bad_code("fault_sensor", 3), "unknown sensor (0 y_i, 1 y_theta, 2 y_x)"),
        ("maneuver_code", bad_code("maneuver_code", len(MANEUVER_KINDS)), "unknown manoeuvre code"),
        ("fault_onset_s", (P[:, col["fault_code"]] > 0) & (P[:, col["fault_onset_s"]] >= duration_s),
         f"fault onset is at or after the horizon ({duration_s} s)"),
        ("fault_loss", (P[:, col["fault_loss"]] < 0) | (P[:, col["fault_loss"]] > 1), "loss must be in [0, 1]"),
        ("gamma", P[:, col["gamma"]] <= 0, "gamma must be > 0"),
        ("J_kgm2", P[:, col["J_kgm2"]] <= 0, "inertia must be > 0"),
        ("lead_mm", P[:, col["lead_mm"]] <= 0, "screw lead must be > 0"),
        ("gear_ratio", P[:, col["gear_ratio"]] <= 0, "gear ratio must be > 0"),
        ("omega_s_rad_s", P[:, col["omega_s_rad_s"]] <= 0, "friction smoothing speed must be > 0"),
        ("jam_tau_s", P[:, col["jam_tau_s"]] <= 0, "jam time constant must be > 0"),
        ("i_max_A", P[:, col["i_max_A"]] <= 0, "current limit must be > 0"),
    )
    for name, bad, msg in checks:
        if bad.any():
            b = int(np.flatnonzero(bad)[0])
            raise SpecError(f"scenario {b}: {name} = {P[b, col[name]]:g}: {msg}")


def fault_parameters(kind: str, fault: str = "f_tau", **kw) -> dict:
    """Kernel parameters of a fault: ``kind`` of FAULT_KINDS on column ``fault``.

    Keyword arguments are the kind's parameters without the ``fault_`` prefix
    (``amplitude``, ``onset_s``, ``loss``).
    """
    out = {"fault_code": float(FAULT_KINDS.index(kind))}
    if fault in FAULTS[:3]:
        out["fault_sensor"] = float(FAULTS.index(fault))
    out.update({f"fault_{k}": float(v) for k, v in kw.items()})
    return out


def maneuver_parameters(kind: str, **kw) -> dict:
    """Kernel parameters of a manoeuvre of MANEUVER_KINDS (``amplitude_mm``, ``onset_s``, ...)."""
    out = {"maneuver_code": float(MANEUVER_KINDS.index(kind))}
    out.update({f"mv_{k}": float(v) for k, v in kw.items()})
    return out
