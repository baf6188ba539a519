"""Longitudinal RCAM (GARTEUR research civil aircraft) with an elevator, in casadi.

The aircraft whose elevator the servo-actuator moves. Data and equations are
those of ``shared/model-data.md`` section 2 (RCAM, sources S1 = PSim-RCAM and
S2 = DyadControlSystems ``rcam()``), restricted to the longitudinal plane:
v = p = r = phi = psi = 0, beta = 0, both engines at one throttle.

Units: SI and radians everywhere inside (m, s, kg, N, Pa, rad); degrees only in
names that say ``_deg``.

State ``x = [u, w, q, theta]``: body-axis velocity components u, w [m/s]
(inertial, i.e. relative to the ground), pitch rate q [rad/s], pitch angle
theta [rad]. Inputs: the all-moving tail angle ``delta_T`` [rad] and the
throttle ``throttle`` [rad] (RCAM's delta_th; thrust per engine
= throttle * m_nominal * g).

Equations (model-data.md section 2, with beta = p = r = 0)::

    V_air = [u - u_g, w - w_g],  V_A = |V_air|,  alpha = atan2(w_a, u_a)
    Q     = rho V_A^2 / 2
    C_Lwb = 5.5 (alpha + 11.5 deg)                          alpha <= 14.5 deg
          = -768.5 a^3 + 609.2 a^2 - 155.2 a + 15.212        otherwise
    eps   = 0.25 (alpha + 11.5 deg)
    alpha_t = alpha - eps + delta_T + 1.3 q l_t / V_A
    C_L   = C_Lwb + 3.1 (S_t/S) alpha_t
    C_D   = 0.13 + 0.07 (5.5 alpha + 0.654)^2
    C_M   = -0.59 - 3.1 (S_t l_t/(S c)) (alpha - eps)
            - 4.03 (S_t l_t^2/(S c^2)) (c/V_A) q - 3.1 (S_t l_t/(S c)) delta_T
    F_A   = C_bs(alpha) Q S [-C_D, 0, -C_L]
    M_y   = Q S c C_M + (F_A x (r_cg - r_ac))_y + (Z_cg - Z_apt) T
    u'    = (F_Ax + T)/m - g sin(theta) - q w
    w'    = F_Az/m + g cos(theta) + q u
    q'    = M_y / I_yy,     theta' = q

``r_cg = (x_cg c, 0, Z_cg)``, ``r_ac = (X_ac, 0, 0)`` are used exactly as in
S1/S2 (the RCAM reference-frame coordinates inserted into the body-axis cross
product). With g = 9.81 m/s^2 (RCAM's value, not 9.80665) this reproduces the S2
trim at 85 m/s to every printed digit.

Sign conventions
----------------
- ``delta_T`` > 0 raises the tail lift and pitches the nose **down**
  (RCAM's convention; C_M,deltaT < 0).
- ``delta_e`` > 0 is trailing edge **down**, also nose down, so
  ``delta_T = i_h + tau_e * delta_e`` with tau_e = 0.47 and the same sign.
  The rod moves with the surface: positive rod extension = positive delta_e
  (kf = +1.3 deg/mm, lever arm r = 44.1 mm).
- Hinge moment H = eta_t Q S_e c_e C_h is positive when it tends to move the
  surface in the +delta_e (trailing-edge-down) sense. The rod load is
  ``F_aero = -H / r``: **positive F_aero opposes positive rod motion**, which
  is the sign the actuator equation of model-data.md section 1 expects
  (``dP_eff = dP - sgn(i_c)(F_aero + k_d x'|x'|)/S``). With C_h,delta < 0 the
  load resists any deflection away from the float position.
- q > 0 nose up; n_z > 0 is the load factor felt at the CG, about +1 g in
  level flight (n_z = -F_Az / (m g)).

Choices that the sources leave open (documented, not tuned):
- Thrust per engine is ``throttle * M_NOMINAL_KG * g``: RCAM writes
  delta_th m g with m = 120 t; an engine's thrust should not scale with the
  aircraft's mass, so the nominal mass is kept when ``mass_kg`` varies.
- I_yy = 64 m^2 * mass (RCAM gives inertia per unit mass).
- The hinge-moment angle ``alpha_t`` is the *stabiliser* angle of attack,
  alpha - eps + i_h + 1.3 q l_t/V_A, i.e. RCAM's alpha_t without the
  ``tau_e delta_e`` part, which enters through C_h,delta. At delta_e = 0 the
  two coincide.
"""


import math
from dataclasses import asdict, dataclass, fields
from functools import lru_cache
from typing import Any, Mapping

import casadi as ca
import numpy as np

from wcopt.errors import ModelError

__all__ = [
    # constants
    "G_MPS2", "M_NOMINAL_KG", "CBAR_M", "S_M2", "S_T_M2", "L_T_M",
    "X_CG_FRAC", "Z_CG_M", "X_AC_M", "Z_AC_M", "Z_APT_M", "IYY_PER_MASS_M2",
    "DELTA_T_MIN_RAD", "DELTA_T_MAX_RAD", "THROTTLE_MIN_RAD", "THROTTLE_MAX_RAD",
    "DELTA_E_MIN_RAD", "DELTA_E_MAX_RAD", "ALPHA_L0_RAD", "ALPHA_SWITCH_RAD",
    "TAU_E", "S_E_M2", "C_E_M", "ETA_T", "C_H0", "C_HALPHA_PER_RAD",
    "C_HDELTA_PER_RAD", "ROD_LEVER_ARM_M", "DELTA_P_PA", "PISTON_AREA_M2",
    "STALL_LOAD_N", "SPEED_RANGE_MPS", "ALTITUDE_RANGE_M", "CONDITION_NAMES",
    # functions and results
    "isa_density", "speed_of_sound",
    "FlightCondition", "AirData", "Trim", "OperatingPoint", "PitchRateGains",
    "downwash_rad", "tail_alpha_rad", "aero_coefficients", "air_data",
    "longitudinal_derivatives", "derivatives_function", "tail_angle_rad",
    "stabilizer_alpha_rad", "hinge_force_N", "elevator_hinge_force_N",
    "trim", "linearize", "mode", "short_period", "phugoid",
    "pitch_rate_pi_gains", "pitch_law_step", "pitch_loop_poles",
    "cruise_and_approach",
]

# ---------------------------------------------------------------- RCAM data
#: Gravity used by RCAM (S1/S2) [m/s^2]; the S2 trim needs 9.81, not 9.80665.
G_MPS2 = 9.81
#: Nominal mass [kg]; also the thrust scale (thrust/engine = throttle*M*g).
M_NOMINAL_KG = 120_000.0
#: Mean aerodynamic chord c-bar [m].
CBAR_M = 6.6
#: Wing area S [m^2].
S_M2 = 260.0
#: Tailplane area S_t [m^2].
S_T_M2 = 64.0
#: Tail arm l_t [m].
L_T_M = 24.8
#: Nominal CG x position [fraction of c-bar].
X_CG_FRAC = 0.23
#: CG z position Z_cg = 0.10 c-bar [m].
Z_CG_M = 0.10 * CBAR_M
#: Aerodynamic centre X_ac = 0.12 c-bar [m].
X_AC_M = 0.12 * CBAR_M
#: Aerodynamic centre z [m].
Z_AC_M = 0.0
#: Engine thrust application point z, both engines [m].
Z_APT_M = -1.9
#: Pitch inertia per unit mass I_yy/m [m^2].
IYY_PER_MASS_M2 = 64.0
#: Tail-angle limits [rad] (-25/+10 deg).
DELTA_T_MIN_RAD = math.radians(-25.0)
DELTA_T_MAX_RAD = math.radians(10.0)
#: Throttle limits [rad] (0.5..10 deg, RCAM's delta_th).
THROTTLE_MIN_RAD = math.radians(0.5)
THROTTLE_MAX_RAD = math.radians(10.0)
#: Elevator limits [rad] (-30/+17 deg, positive trailing edge down).
DELTA_E_MIN_RAD = math.radians(-30.0)
DELTA_E_MAX_RAD = math.radians(17.0)
#: Zero-lift angle of attack [rad] (-11.5 deg).
ALPHA_L0_RAD = math.radians(-11.5)
#: End of the linear lift curve [rad] (14.5 deg).
ALPHA_SWITCH_RAD = math.radians(14.5)

# --------------------------------------------------------- elevator, hinge
#: Elevator-to-tail effectiveness ratio tau_e [-]: delta_T = i_h + tau_e delta_e.
TAU_E = 0.47
#: Elevator area per side S_e [m^2].
S_E_M2 = 8.5
#: Elevator chord c_e [m].
C_E_M = 1.3
#: Tail dynamic-pressure ratio eta_t [-].
ETA_T = 0.95
#: Hinge-moment coefficient at zero angle [-].
C_H0 = 0.0
#: Hinge-moment slope with stabiliser angle of attack [1/rad].
C_HALPHA_PER_RAD = -0.10
#: Hinge-moment slope with elevator deflection [1/rad].
C_HDELTA_PER_RAD = -0.25
#: Rod lever arm r [m] (= (180/pi)/kf mm with kf = 1.3 deg/mm).
ROD_LEVER_ARM_M = 0.0441
#: Supply pressure Delta P [Pa] (206.8 bar).
DELTA_P_PA = 206.8e5
#: Piston area [m^2] (50 cm^2).
PISTON_AREA_M2 = 50e-4
#: Actuator stall load Delta P * S_piston [N] (about 103 kN).
STALL_LOAD_N = DELTA_P_PA * PISTON_AREA_M2

#: Range where RCAM's approach-configuration data are meant to be used.
SPEED_RANGE_MPS = (60.0, 90.0)
ALTITUDE_RANGE_M = (0.0, 3000.0)

#: Order of the flight-condition vector ``p`` of :func:`derivatives_function`.
CONDITION_NAMES = ("mass_kg", "x_cg", "rho_kgm3", "u_g_mps", "w_g_mps")

# ISA troposphere constants
_T0_K = 288.15
_P0_PA = 101_325.0
_LAPSE_K_PER_M = 0.0065
_R_J_PER_KGK = 287.05287
_G0_MPS2 = 9.80665
_GAMMA_AIR = 1.4
_TROPOPAUSE_M = 11_000.0

_K_TAIL = 3.1 * S_T_M2 * L_T_M / (S_M2 * CBAR_M)           # C_M per rad of tail angle
_K_Q = 4.03 * S_T_M2 * L_T_M ** 2 / (S_M2 * CBAR_M ** 2)    # C_M q-damping, per rad
_K_LT = 3.1 * S_T_M2 / S_M2                                  # C_L per rad of alpha_t


# ---------------------------------------------------------------- atmosphere
def isa_density(altitude_m):
    """Air density of the ISA troposphere.

    Parameters
    ----------
    altitude_m : float or casadi.SX
        Geopotential altitude [m], valid 0..11 000 m (not clipped).

    Returns
    -------
    float or casadi.SX
        Density rho [kg/m^3]; 1.225 at 0 m.

    Examples
    --------
    >>> round(float(isa_density(0.0)), 4)
    1.225
    """
    theta_T = 1.0 - _LAPSE_K_PER_M * altitude_m / _T0_K
    exponent = _G0_MPS2 / (_R_J_PER_KGK * _LAPSE_K_PER_M) - 1.0
    return _P0_PA / (_R_J_PER_KGK * _T0_K) * theta_T ** exponent


def speed_of_sound(altitude_m):
    """Speed of sound of the ISA troposphere.

    Parameters
    ----------
    altitude_m : float or casadi.SX
        Geopotential altitude [m], valid 0..11 000 m.

    Returns
    -------
    float or casadi.SX
        Speed of sound a [m/s]; 340.3 at 0 m.

    Examples
    --------
    >>> round(float(speed_of_sound(0.0)), 1)
    340.3
    """
    temperature_K = _T0_K - _LAPSE_K_PER_M * altitude_m
    return (_GAMMA_AIR * _R_J_PER_KGK * temperature_K) ** 0.5


# ---------------------------------------------------------- flight condition
@dataclass(frozen=True, slots=True)
class FlightCondition:
    """Mass, CG, density and gust seen by the aircraft.

    Every field may be a float or a casadi symbol.

    Parameters
    ----------
    mass_kg : float or casadi.SX
        Aircraft mass [kg] (RCAM robustness range 100 000..150 000).
    x_cg : float or casadi.SX
        CG x position [fraction of c-bar] (range 0.15..0.31).
    rho_kgm3 : float or casadi.SX
        Air density [kg/m^3].
    u_g_mps, w_g_mps : float or casadi.SX
        Gust velocity along body x and z [m/s]; the air-relative velocity is
        V - V_gust, so a positive w_g_mps (air moving along +z_b, i.e. down)
        lowers alpha.
    """

    mass_kg: Any = M_NOMINAL_KG
    x_cg: Any = X_CG_FRAC
    rho_kgm3: Any = 1.225
    u_g_mps: Any = 0.0
    w_g_mps: Any = 0.0

    @classmethod
    def at_altitude(cls, altitude_m, mass_kg=M_NOMINAL_KG, x_cg=X_CG_FRAC,
                    u_g_mps=0.0, w_g_mps=0.0) -> "FlightCondition":
        """Condition with the ISA density at ``altitude_m`` [m]."""
        return cls(mass_kg, x_cg, isa_density(altitude_m), u_g_mps, w_g_mps)

    @classmethod
    def from_vector(cls, p) -> "FlightCondition":
        """Condition from a length-5 vector ordered as :data:`CONDITION_NAMES`."""
        return cls(*(p[i] for i in range(len(CONDITION_NAMES))))

    def vector(self) -> list:
        """The fields as a list ordered as :data:`CONDITION_NAMES`."""
        return [getattr(self, n) for n in CONDITION_NAMES]


_OP_ALIASES = {"u_g": "u_g_mps", "w_g": "w_g_mps"}


def _condition(op) -> FlightCondition:
    """Normalize ``op`` (FlightCondition or mapping) into a FlightCondition.

    A mapping has keys ``mass_kg``, ``x_cg``, either ``rho_kgm3`` or
    ``altitude_m``, and optionally ``u_g_mps``/``w_g_mps`` (aliases ``u_g``,
    ``w_g``). Unknown keys raise :class:`ModelError`.
    """
    if isinstance(op, FlightCondition):
        return op
    if not isinstance(op, Mapping):
        raise ModelError(f"op must be a FlightCondition or a mapping, not {type(op).__name__}")
    kw = {_OP_ALIASES.get(k, k): v for k, v in op.items()}
    known = set(CONDITION_NAMES) | {"altitude_m"}
    unknown = sorted(set(kw) - known)
    if unknown:
        raise ModelError(f"unknown flight-condition keys {unknown}; known: {sorted(known)}")
    if "altitude_m" in kw:
        if "rho_kgm3" in kw:
            raise ModelError("give either rho_kgm3 or altitude_m, not both")
        kw["rho_kgm3"] = isa_density(kw.pop("altitude_m"))
    return FlightCondition(**kw)


# ------------------------------------------------------------- aerodynamics
def downwash_rad(alpha_rad):
    """Downwash angle at the tail, eps = 0.25 (alpha - alpha_L0).

    Parameters
    ----------
    alpha_rad : float or casadi.SX
        Wing-body angle of attack [rad].

    Returns
    -------
    float or casadi.SX
        Downwash eps [rad].
    """
    return 0.25 * (alpha_rad - ALPHA_L0_RAD)


def tail_alpha_rad(alpha_rad, q_rad_s, V_air_mps, delta_T_rad):
    """RCAM tail angle of attack.

    alpha_t = alpha - eps + delta_T + 1.3 q l_t / V.

    Parameters
    ----------
    alpha_rad : float or casadi.SX
        Angle of attack [rad].
    q_rad_s : float or casadi.SX
        Pitch rate [rad/s].
    V_air_mps : float or casadi.SX
        Airspeed [m/s], > 0.
    delta_T_rad : float or casadi.SX
        Total tail angle delta_T = i_h + tau_e delta_e [rad].

    Returns
    -------
    float or casadi.SX
        alpha_t [rad].
    """
    return alpha_rad - downwash_rad(alpha_rad) + delta_T_rad + 1.3 * q_rad_s * L_T_M / V_air_mps


def aero_coefficients(alpha_rad, q_rad_s, V_air_mps, delta_T_rad):
    """Lift, drag and pitching-moment coefficients of RCAM (beta = 0).

    Parameters
    ----------
    alpha_rad : float or casadi.SX
        Angle of attack [rad].
    q_rad_s : float or casadi.SX
        Pitch rate [rad/s].
    V_air_mps : float or casadi.SX
        Airspeed [m/s], > 0.
    delta_T_rad : float or casadi.SX
        Tail angle [rad], positive nose down.

    Returns
    -------
    C_L, C_D, C_M : float or casadi.SX
        Lift and drag coefficients (stability axes) and the pitching-moment
        coefficient about the aerodynamic centre (positive nose up) [-].
    """
    C_Lwb = ca.if_else(
        alpha_rad <= ALPHA_SWITCH_RAD,
        5.5 * (alpha_rad - ALPHA_L0_RAD),
        -768.5 * alpha_rad ** 3 + 609.2 * alpha_rad ** 2 - 155.2 * alpha_rad + 15.212,
    )
    eps = downwash_rad(alpha_rad)
    alpha_t = tail_alpha_rad(alpha_rad, q_rad_s, V_air_mps, delta_T_rad)
    C_L = C_Lwb + _K_LT * alpha_t
    C_D = 0.13 + 0.07 * (5.5 * alpha_rad + 0.654) ** 2
    C_M = (-0.59 - _K_TAIL * (alpha_rad - eps)
           - _K_Q * (CBAR_M / V_air_mps) * q_rad_s
           - _K_TAIL * delta_T_rad)
    return C_L, C_D, C_M


@dataclass(frozen=True, slots=True)
class AirData:
    """Air data and aerodynamic loads at one state.

    With casadi SX inputs every field is an SX expression; with numbers each
    is a float or a 1x1 casadi DM (``float(field)`` converts either).

    Attributes
    ----------
    V_air_mps : Airspeed |V - V_gust| [m/s].
    alpha_rad : Angle of attack of the air-relative velocity [rad].
    qbar_Pa : Dynamic pressure rho V_air^2 / 2 [Pa].
    alpha_t_rad : RCAM tail angle of attack (includes tau_e delta_e) [rad].
    epsilon_rad : Downwash at the tail [rad].
    C_L, C_D, C_M : Aerodynamic coefficients (C_M about the a.c.) [-].
    F_Ax_N, F_Az_N : Aerodynamic force along body x and z [N].
    M_A_Nm : Aerodynamic pitching moment about the CG [N m], nose up.
    n_z_g : Load factor at the CG, -F_Az/(m g) [g]; +1 in level flight.
    """

    V_air_mps: Any
    alpha_rad: Any
    qbar_Pa: Any
    alpha_t_rad: Any
    epsilon_rad: Any
    C_L: Any
    C_D: Any
    C_M: Any
    F_Ax_N: Any
    F_Az_N: Any
    M_A_Nm: Any
    n_z_g: Any


def air_data(x, delta_T_rad, op) -> AirData:
    """Airspeed, angles, dynamic pressure, loads and n_z at one state.

    Parameters
    ----------
    x : sequence or casadi.SX, length 4
        State [u (m/s), w (m/s), q (rad/s), theta (rad)].
    delta_T_rad : float or casadi.SX
        Tail angle [rad], positive nose down.
    op : FlightCondition or mapping
        Mass, CG, density (or altitude) and gust; see :class:`FlightCondition`.

    Returns
    -------
    AirData
        Fields ``V_air_mps, alpha_rad, qbar_Pa, alpha_t_rad, epsilon_rad,
        C_L, C_D, C_M, F_Ax_N, F_Az_N, M_A_Nm, n_z_g``.

    Examples
    --------
    >>> ad = air_data([85.0, 0.0, 0.0, 0.0], -0.178, FlightCondition())
    >>> round(float(ad.qbar_Pa), 1)
    4425.3
    """
    c = _condition(op)
    u, w, q = x[0], x[1], x[2]
    u_a = u - c.u_g_mps
    w_a = w - c.w_g_mps
    V_A = ca.sqrt(u_a ** 2 + w_a ** 2)
    alpha = ca.atan2(w_a, u_a)
    Q = 0.5 * c.rho_kgm3 * V_A ** 2
    C_L, C_D, C_M = aero_coefficients(alpha, q, V_A, delta_T_rad)
    ca_, sa_ = ca.cos(alpha), ca.sin(alpha)
    F_Ax = Q * S_M2 * (-C_D * ca_ + C_L * sa_)
    F_Az = Q * S_M2 * (-C_D * sa_ - C_L * ca_)
    dx = c.x_cg * CBAR_M - X_AC_M            # (r_cg - r_ac)_x, as in S1/S2
    dz = Z_CG_M - Z_AC_M                     # (r_cg - r_ac)_z
    M_A = Q * S_M2 * CBAR_M * C_M + (F_Az * dx - F_Ax * dz)
    return AirData(
        V_air_mps=V_A, alpha_rad=alpha, qbar_Pa=Q,
        alpha_t_rad=tail_alpha_rad(alpha, q, V_A, delta_T_rad),
        epsilon_rad=downwash_rad(alpha), C_L=C_L, C_D=C_D, C_M=C_M,
        F_Ax_N=F_Ax, F_Az_N=F_Az, M_A_Nm=M_A,
        n_z_g=-F_Az / (c.mass_kg * G_MPS2),
    )


def longitudinal_derivatives(x, delta_T_rad, throttle_rad, op):
    """Time derivative of the longitudinal RCAM state.

    Parameters
    ----------
    x : sequence or casadi.SX, length 4
        State [u (m/s), w (m/s), q (rad/s), theta (rad)], body axes,
        velocity relative to the ground.
    delta_T_rad : float or casadi.SX
        Tail angle delta_T = i_h + tau_e delta_e [rad], positive nose down.
    throttle_rad : float or casadi.SX
        Throttle of each engine (RCAM delta_th) [rad]; thrust per engine
        = throttle * M_NOMINAL_KG * g [N].
    op : FlightCondition or mapping
        Mass, CG, density (or altitude) and body-axis gust.

    Returns
    -------
    casadi.SX or casadi.DM, shape (4, 1)
        [u' (m/s^2), w' (m/s^2), q' (rad/s^2), theta' (rad/s)].

    Examples
    --------
    >>> xdot = longitudinal_derivatives([84.9905, 1.2713, 0.0, 0.01496],
    ...                                 -0.1780, 0.08208, FlightCondition())
    >>> bool(np.all(np.abs(np.array(xdot)) < 1e-2))
    True
    """
    c = _condition(op)
    u, w, q, theta = x[0], x[1], x[2], x[3]
    ad = air_data(x, delta_T_rad, c)
    thrust = 2.0 * throttle_rad * M_NOMINAL_KG * G_MPS2
    M_y = ad.M_A_Nm + (Z_CG_M - Z_APT_M) * thrust
    u_dot = (ad.F_Ax_N + thrust) / c.mass_kg - G_MPS2 * ca.sin(theta) - q * w
    w_dot = ad.F_Az_N / c.mass_kg + G_MPS2 * ca.cos(theta) + q * u
    q_dot = M_y / (IYY_PER_MASS_M2 * c.mass_kg)
    return ca.vertcat(u_dot, w_dot, q_dot, q)


@lru_cache(maxsize=None)
def derivatives_function() -> ca.Function:
    """casadi Function ``derivatives(x, delta_T, throttle, p)``.

    Returns
    -------
    casadi.Function
        Inputs ``x`` (4), ``delta_T`` [rad], ``throttle`` [rad], ``p`` (5,
        ordered as :data:`CONDITION_NAMES`); output ``xdot`` (4). Built once
        per process.
    """
    x = ca.SX.sym("x", 4)
    dT = ca.SX.sym("delta_T")
    th = ca.SX.sym("throttle")
    p = ca.SX.sym("p", len(CONDITION_NAMES))
    xdot = longitudinal_derivatives(x, dT, th, FlightCondition.from_vector(p))
    return ca.Function("derivatives", [x, dT, th, p], [xdot],
                       ["x", "delta_T", "throttle", "p"], ["xdot"])


# ---------------------------------------------------------------- elevator
def tail_angle_rad(i_h_rad, delta_e_rad):
    """Total tail angle delta_T = i_h + tau_e delta_e.

    Parameters
    ----------
    i_h_rad : float or casadi.SX
        Stabiliser (THS) incidence [rad], positive nose down.
    delta_e_rad : float or casadi.SX
        Elevator deflection [rad], positive trailing edge down (nose down).

    Returns
    -------
    float or casadi.SX
        delta_T [rad].
    """
    return i_h_rad + TAU_E * delta_e_rad


def stabilizer_alpha_rad(alpha_t_rad, delta_e_rad):
    """Stabiliser angle of attack for the hinge moment.

    alpha_s = alpha_t - tau_e delta_e.

    Parameters
    ----------
    alpha_t_rad : float or casadi.SX
        RCAM tail angle of attack (as in :class:`AirData`) [rad].
    delta_e_rad : float or casadi.SX
        Elevator deflection [rad], positive trailing edge down.

    Returns
    -------
    float or casadi.SX
        alpha - eps + i_h + 1.3 q l_t / V [rad].
    """
    return alpha_t_rad - TAU_E * delta_e_rad


def hinge_force_N(alpha_t, delta_e_rad, qbar_Pa):
    """Rod load from the elevator hinge moment.

    F = -eta_t qbar S_e c_e (C_h0 + C_halpha alpha_t + C_hdelta delta_e) / r.

    Parameters
    ----------
    alpha_t : float or casadi.SX
        Stabiliser angle of attack at the elevator hinge, without the
        elevator's own tau_e delta_e [rad] (see :func:`stabilizer_alpha_rad`).
    delta_e_rad : float or casadi.SX
        Elevator deflection [rad], positive trailing edge down.
    qbar_Pa : float or casadi.SX
        Free-stream dynamic pressure [Pa] (eta_t scales it to the tail).

    Returns
    -------
    float or casadi.SX
        Rod load [N]; positive opposes positive (extending, TE-down) rod motion.

    Examples
    --------
    >>> round(float(hinge_force_N(0.0, math.radians(5.0), 18e3)))
    93478
    """
    C_h = C_H0 + C_HALPHA_PER_RAD * alpha_t + C_HDELTA_PER_RAD * delta_e_rad
    return -ETA_T * qbar_Pa * S_E_M2 * C_E_M * C_h / ROD_LEVER_ARM_M


def elevator_hinge_force_N(x, i_h_rad, delta_e_rad, op):
    """Rod load at one aircraft state, with consistent angles.

    Parameters
    ----------
    x : sequence or casadi.SX, length 4
        State [u, w, q, theta] (m/s, m/s, rad/s, rad).
    i_h_rad : float or casadi.SX
        Stabiliser incidence [rad].
    delta_e_rad : float or casadi.SX
        Elevator deflection [rad], positive trailing edge down.
    op : FlightCondition or mapping
        Flight condition.

    Returns
    -------
    float or casadi.SX
        Rod load [N]; positive opposes positive rod motion.
    """
    ad = air_data(x, tail_angle_rad(i_h_rad, delta_e_rad), op)
    return hinge_force_N(stabilizer_alpha_rad(ad.alpha_t_rad, delta_e_rad), delta_e_rad, ad.qbar_Pa)


# --------------------------------------------------------------------- trim
@dataclass(frozen=True, slots=True)
class Trim:
    """Steady straight flight at constant flight-path angle, q = 0.

    Attributes
    ----------
    altitude_m, speed_mps, mass_kg, x_cg, gamma_rad, rho_kgm3 : float
        The inputs: altitude [m], airspeed [m/s], mass [kg], CG [fraction of
        c-bar], flight-path angle [rad], density used [kg/m^3].
    u_mps, w_mps, theta_rad, alpha_rad : float
        Trimmed state (q = 0) and angle of attack.
    delta_T_rad : float
        Tail angle, equal to the THS incidence i_h at delta_e = 0 [rad].
    throttle_rad : float
        Throttle of each engine [rad].
    qbar_Pa : float
        Dynamic pressure [Pa].
    alpha_t_rad : float
        Tail angle of attack [rad] (RCAM's; equals the stabiliser angle
        since delta_e = 0).
    hinge_force_N : float
        Rod load at delta_e = 0 [N]; positive opposes positive rod motion.
    n_z_g : float
        Load factor [g].
    in_envelope : bool
        True if speed and altitude are inside RCAM's 60..90 m/s, 0..3 km.
    """

    altitude_m: float
    speed_mps: float
    mass_kg: float
    x_cg: float
    gamma_rad: float
    rho_kgm3: float
    u_mps: float
    w_mps: float
    theta_rad: float
    alpha_rad: float
    delta_T_rad: float
    throttle_rad: float
    qbar_Pa: float
    alpha_t_rad: float
    hinge_force_N: float
    n_z_g: float
    in_envelope: bool

    @property
    def x(self) -> np.ndarray:
        """Trim state [u, w, q, theta], shape (4,)."""
        return np.array([self.u_mps, self.w_mps, 0.0, self.theta_rad])

    @property
    def condition(self) -> FlightCondition:
        """The flight condition of this trim (no gust)."""
        return FlightCondition(self.mass_kg, self.x_cg, self.rho_kgm3, 0.0, 0.0)

    @property
    def i_h_rad(self) -> float:
        """THS incidence that holds the trim with delta_e = 0 [rad]."""
        return self.delta_T_rad

    def to_dict(self) -> dict:
        """JSON-safe dict of all fields."""
        return {k: (bool(v) if isinstance(v, (bool, np.bool_)) else float(v))
                for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: Mapping) -> "Trim":
        """Inverse of :meth:`to_dict`; rejects unknown or missing keys."""
        names = {f.name for f in fields(cls)}
        if set(d) != names:
            raise ModelError(f"Trim fields differ: extra {sorted(set(d) - names)}, "
                             f"missing {sorted(names - set(d))}")
        return cls(**{k: (bool(v) if k == "in_envelope" else float(v)) for k, v in d.items()})


#: Newton starts [alpha, delta_T, throttle] (rad).
_TRIM_GUESSES = ((0.03, -0.15, 0.08), (0.15, -0.30, 0.10), (-0.05, -0.05, 0.10))


@lru_cache(maxsize=None)
def _trim_solver():
    """Newton rootfinder z = [alpha, delta_T, throttle] for given (V, gamma, p)."""
    z = ca.SX.sym("z", 3)
    par = ca.SX.sym("par", 2 + len(CONDITION_NAMES))       # V, gamma, p
    V, gamma = par[0], par[1]
    alpha, dT, th = z[0], z[1], z[2]
    x = ca.vertcat(V * ca.cos(alpha), V * ca.sin(alpha), 0.0, alpha + gamma)
    cond = FlightCondition.from_vector(par[2:])
    xdot = longitudinal_derivatives(x, dT, th, cond)
    # scale the moment equation so the three residuals are of similar size
    res = ca.vertcat(xdot[0], xdot[1], xdot[2] * 10.0)
    g = ca.Function("trim_residual", [z, par], [res], ["z", "par"], ["res"])
    return ca.rootfinder("trim_newton", "newton", g,
                         {"abstol": 1e-12, "max_iter": 50, "error_on_fail": True})


def trim(altitude_m, speed_mps, mass_kg=M_NOMINAL_KG, x_cg=X_CG_FRAC, gamma_rad=0.0,
         rho_kgm3=None) -> Trim:
    """Trim RCAM in straight flight at flight-path angle gamma, q = 0.

    Unknowns alpha, delta_T (with delta_e = 0, so delta_T = i_h) and
    throttle solve u' = w' = q' = 0 by casadi's Newton rootfinder.

    Parameters
    ----------
    altitude_m : float
        Altitude [m]; sets the ISA density unless ``rho_kgm3`` is given.
    speed_mps : float
        Airspeed [m/s] (no wind).
    mass_kg : float, optional
        Mass [kg].
    x_cg : float, optional
        CG position [fraction of c-bar].
    gamma_rad : float, optional
        Flight-path angle [rad], positive climbing.
    rho_kgm3 : float, optional
        Density override [kg/m^3] (S1/S2 use a constant 1.225).

    Returns
    -------
    Trim

    Raises
    ------
    ModelError (a ValueError)
        If Newton fails, the trim lies beyond the linear lift curve
        (alpha > 14.5 deg), or delta_T or the throttle is outside its limits.

    Examples
    --------
    >>> t = trim(0.0, 85.0)
    >>> round(t.u_mps, 4), round(t.w_mps, 4), round(t.delta_T_rad, 4)
    (84.9905, 1.2713, -0.178)
    """
    for name, v in (("altitude_m", altitude_m), ("speed_mps", speed_mps), ("mass_kg", mass_kg),
                    ("x_cg", x_cg), ("gamma_rad", gamma_rad)):
        if not math.isfinite(float(v)):
            raise ModelError(f"trim: {name} = {v!r} is not finite")
    if speed_mps <= 0 or mass_kg <= 0:
        raise ModelError(f"trim: speed_mps ({speed_mps}) and mass_kg ({mass_kg}) must be > 0")
    rho = float(isa_density(float(altitude_m))) if rho_kgm3 is None else float(rho_kgm3)
    if not (rho > 0 and math.isfinite(rho)):
        raise ModelError(f"trim: density {rho} kg/m^3 at {altitude_m} m is not usable")
    cond = FlightCondition(float(mass_kg), float(x_cg), rho, 0.0, 0.0)
    par = [float(speed_mps), float(gamma_rad)] + cond.vector()
    where = (f"h = {altitude_m} m, V = {speed_mps} m/s, m = {mass_kg} kg, "
             f"x_cg = {x_cg}, gamma = {gamma_rad} rad")
    z = None
    for guess in _TRIM_GUESSES:            # Newton from a few starts; first to converge wins
        try:
            z = np.array(_trim_solver()(ca.DM(guess), par), dtype=float).ravel()
            break
        except RuntimeError:
            continue
    if z is None:
        raise ModelError(f"trim: no trim found at {where} (Newton did not converge from "
                         f"{len(_TRIM_GUESSES)} starts; likely beyond the stall or the limits)")
    alpha, dT, th = (float(v) for v in z)
    if not np.all(np.isfinite(z)):
        raise ModelError(f"trim: no trim found at {where} (non-finite solution)")
    if alpha > ALPHA_SWITCH_RAD or alpha < ALPHA_L0_RAD:
        raise ModelError(f"trim: alpha = {math.degrees(alpha):.2f} deg at {where} is outside "
                         f"the linear lift curve (-11.5..14.5 deg); no usable trim")
    if not DELTA_T_MIN_RAD <= dT <= DELTA_T_MAX_RAD:
        raise ModelError(f"trim: delta_T = {math.degrees(dT):.2f} deg at {where} is outside "
                         f"the tail limits -25..+10 deg")
    if not THROTTLE_MIN_RAD <= th <= THROTTLE_MAX_RAD:
        raise ModelError(f"trim: throttle = {th:.4f} rad ({math.degrees(th):.2f} deg) at {where} "
                         f"is outside 0.5..10 deg")
    V = float(speed_mps)
    x = np.array([V * math.cos(alpha), V * math.sin(alpha), 0.0, alpha + gamma_rad])
    ad = air_data(x, dT, cond)
    qbar = float(ad.qbar_Pa)
    alpha_t = float(ad.alpha_t_rad)
    in_env = (SPEED_RANGE_MPS[0] <= V <= SPEED_RANGE_MPS[1]
              and ALTITUDE_RANGE_M[0] <= float(altitude_m) <= ALTITUDE_RANGE_M[1])
    return Trim(
        altitude_m=float(altitude_m), speed_mps=V, mass_kg=float(mass_kg), x_cg=float(x_cg),
        gamma_rad=float(gamma_rad), rho_kgm3=rho,
        u_mps=float(x[0]), w_mps=float(x[1]), theta_rad=float(x[3]), alpha_rad=alpha,
        delta_T_rad=dT, throttle_rad=th, qbar_Pa=qbar, alpha_t_rad=alpha_t,
        hinge_force_N=float(hinge_force_N(alpha_t, 0.0, qbar)),
        n_z_g=float(ad.n_z_g), in_envelope=bool(in_env),
    )


# -------------------------------------------------------- linear analysis
@lru_cache(maxsize=None)
def _jacobian_function() -> ca.Function:
    f = derivatives_function()
    x = ca.SX.sym("x", 4)
    dT = ca.SX.sym("delta_T")
    th = ca.SX.sym("throttle")
    p = ca.SX.sym("p", len(CONDITION_NAMES))
    xdot = f(x, dT, th, p)
    return ca.Function("jacobians", [x, dT, th, p],
                       [ca.jacobian(xdot, x), ca.jacobian(xdot, dT)],
                       ["x", "delta_T", "throttle", "p"], ["A", "B"])


def linearize(trim_point: Trim) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians of the longitudinal dynamics at a trim.

    Parameters
    ----------
    trim_point : Trim
        Operating point from :func:`trim`.

    Returns
    -------
    A : numpy.ndarray, shape (4, 4)
        d xdot / d x, states [u, w, q, theta] (SI, rad).
    B : numpy.ndarray, shape (4, 1)
        d xdot / d delta_T [per rad].
    """
    A, B = _jacobian_function()(trim_point.x, trim_point.delta_T_rad, trim_point.throttle_rad,
                                trim_point.condition.vector())
    return np.array(A, dtype=float), np.array(B, dtype=float).reshape(4, 1)


def mode(eigenvalues) -> tuple[float, float]:
    """Natural frequency and damping of a pair of eigenvalues.

    Parameters
    ----------
    eigenvalues : sequence of 2 complex
        A complex-conjugate pair (or two real roots).

    Returns
    -------
    omega_n : float
        sqrt(l1 l2) [rad/s].
    zeta : float
        -(l1 + l2) / (2 omega_n) [-]; > 1 for two stable real roots.
    """
    l1, l2 = eigenvalues
    prod = (l1 * l2).real
    omega_n = math.sqrt(abs(prod))
    return omega_n, float(-(l1 + l2).real / (2.0 * omega_n))


def _mode_pairs(trim_point: Trim):
    A, _ = linearize(trim_point)
    eig = np.linalg.eigvals(A)
    eig = eig[np.argsort(np.abs(eig))]
    return eig[:2], eig[2:]


def short_period(trim_point: Trim) -> tuple[float, float]:
    """Short-period mode: the two largest-magnitude eigenvalues of A.

    Parameters
    ----------
    trim_point : Trim
        Operating point.

    Returns
    -------
    omega_n : float
        Natural frequency [rad/s].
    zeta : float
        Damping ratio [-].
    """
    return mode(_mode_pairs(trim_point)[1])


def phugoid(trim_point: Trim) -> tuple[float, float]:
    """Phugoid mode: the two smallest-magnitude eigenvalues of A.

    Parameters
    ----------
    trim_point : Trim
        Operating point.

    Returns
    -------
    omega_n : float
        Natural frequency [rad/s].
    zeta : float
        Damping ratio [-].
    """
    return mode(_mode_pairs(trim_point)[0])


# ---------------------------------------------------------------- pitch law
@dataclass(frozen=True, slots=True)
class PitchRateGains:
    """Pitch-rate PI gains of delta_T = K_q e + K_i int(e), e = q - q_c.

    Attributes
    ----------
    K_q_s : float
        Proportional gain on the tail angle [rad per rad/s = s].
    K_i : float
        Integral gain on the tail angle [rad per rad = -] (acts on the
        integral of q - q_c, in rad).
    tau_e : float
        Elevator effectiveness ratio [-]; elevator gains are K / tau_e.
    """

    K_q_s: float = 0.8
    K_i: float = 1.2
    tau_e: float = TAU_E

    @property
    def K_q_elevator_s(self) -> float:
        """Proportional gain for the elevator path, K_q / tau_e [s]."""
        return self.K_q_s / self.tau_e

    @property
    def K_i_elevator(self) -> float:
        """Integral gain for the elevator path, K_i / tau_e [-]."""
        return self.K_i / self.tau_e


def pitch_rate_pi_gains() -> PitchRateGains:
    """Pitch-rate PI gains of model-data.md (K_q = 0.8 s, K_i = 1.2).

    Returns
    -------
    PitchRateGains
        ``K_q_s = 0.8``, ``K_i = 1.2``, ``tau_e = 0.47``.
    """
    return PitchRateGains()


def pitch_law_step(integrator, q_rad_s, q_cmd_rad_s, dt_s, gains: PitchRateGains):
    """One FCC frame of the pitch-rate PI law (forward Euler).

    e_k = q_k - q_cmd,k;  delta_T_cmd,k = K_q e_k + K_i I_k;
    I_{k+1} = I_k + dt e_k;  delta_e_cmd,k = delta_T_cmd,k / tau_e.

    The command is the elevator deflection about the trim (i_h holds the
    trim), unsaturated: the actuator's stroke (-30/+17 deg) limits it.
    Positive q error gives positive (nose-down) delta_e: negative feedback.

    Parameters
    ----------
    integrator : float or casadi.SX
        I_k, integral of q - q_cmd [rad].
    q_rad_s : float or casadi.SX
        Measured pitch rate [rad/s].
    q_cmd_rad_s : float or casadi.SX
        Commanded pitch rate [rad/s].
    dt_s : float or casadi.SX
        FCC frame time [s] (e.g. 0.01).
    gains : PitchRateGains
        Gains on delta_T (see :func:`pitch_rate_pi_gains`).

    Returns
    -------
    integrator_next : float or casadi.SX
        I_{k+1} [rad].
    delta_e_cmd_rad : float or casadi.SX
        Elevator command [rad], positive trailing edge down.

    Examples
    --------
    >>> pitch_law_step(0.0, 0.01, 0.0, 0.01, pitch_rate_pi_gains())[0]
    0.0001
    """
    e = q_rad_s - q_cmd_rad_s
    delta_T_cmd = gains.K_q_s * e + gains.K_i * integrator
    return integrator + dt_s * e, delta_T_cmd / gains.tau_e


def pitch_loop_poles(trim_point: Trim, gains: PitchRateGains | None = None,
                     actuator_bandwidth_1_s: float = 15.0) -> np.ndarray:
    """Closed-loop poles: linear aircraft, 1st-order actuator, PI law.

    States [u, w, q, theta, delta_e, I]: delta_e' = a (delta_e_cmd - delta_e),
    delta_T = i_h + tau_e delta_e, I' = q (q_c = 0), continuous-time law.

    Parameters
    ----------
    trim_point : Trim
        Operating point.
    gains : PitchRateGains, optional
        Defaults to :func:`pitch_rate_pi_gains`.
    actuator_bandwidth_1_s : float, optional
        Actuator pole a [1/s].

    Returns
    -------
    numpy.ndarray, shape (6,)
        Closed-loop eigenvalues [1/s], sorted by decreasing real part.
    """
    gains = gains or pitch_rate_pi_gains()
    A, B = linearize(trim_point)
    a = actuator_bandwidth_1_s
    Acl = np.zeros((6, 6))
    Acl[:4, :4] = A
    Acl[:4, 4] = B[:, 0] * gains.tau_e
    Acl[4, 2] = a * gains.K_q_elevator_s
    Acl[4, 5] = a * gains.K_i_elevator
    Acl[4, 4] = -a
    Acl[5, 2] = 1.0
    eig = np.linalg.eigvals(Acl)
    return eig[np.argsort(-eig.real, kind="stable")]


# ------------------------------------------------------- operating points
@dataclass(frozen=True, slots=True)
class OperatingPoint:
    """A named RCAM flight condition with its trim and hinge loads.

    Attributes
    ----------
    name : str
        "approach" or "cruise".
    trim : Trim
        Trim at delta_e = 0.
    hinge_force_N : float
        Rod load at trim [N]; positive opposes positive rod motion.
    stall_load_ratio : float
        |hinge_force_N| / STALL_LOAD_N [-].
    stall_load_ratio_5deg : float
        Largest |F| / STALL_LOAD_N for delta_e = +-5 deg at the trim
        stabiliser angle (quasi-static, alpha not yet changed) [-].
    """

    name: str
    trim: Trim
    hinge_force_N: float
    stall_load_ratio: float
    stall_load_ratio_5deg: float

    def to_dict(self) -> dict:
        """JSON-safe dict."""
        return {"name": self.name, "trim": self.trim.to_dict(),
                "hinge_force_N": self.hinge_force_N, "stall_load_ratio": self.stall_load_ratio,
                "stall_load_ratio_5deg": self.stall_load_ratio_5deg}


def _operating_point(name, altitude_m, speed_mps) -> OperatingPoint:
    t = trim(altitude_m, speed_mps)
    d5 = math.radians(5.0)
    f5 = max(abs(float(hinge_force_N(t.alpha_t_rad, s * d5, t.qbar_Pa))) for s in (-1.0, 1.0))
    return OperatingPoint(name=name, trim=t, hinge_force_N=t.hinge_force_N,
                          stall_load_ratio=abs(t.hinge_force_N) / STALL_LOAD_N,
                          stall_load_ratio_5deg=f5 / STALL_LOAD_N)


def cruise_and_approach() -> dict[str, OperatingPoint]:
    """Approach and stand-in cruise operating points of RCAM.

    RCAM's aerodynamic data are for the approach configuration only (C_D0 =
    0.13, alpha_L0 = -11.5 deg, no Mach effects) and are meant for 60..90 m/s
    and 0..3 km. A true cruise (Mach 0.65..0.9 at 6..12 km) is outside that
    range and needs other data (the B747 sets, S5, of model-data.md). So
    "cruise" here is the fastest and highest point RCAM can fly: 3000 m,
    90 m/s (qbar about 3.7 kPa, far below the 18 kPa of VMO, so the hinge
    loads are small compared with a real cruise).

    Returns
    -------
    dict of str to OperatingPoint
        ``{"approach": 300 m, 70 m/s; "cruise": 3000 m, 90 m/s}``, default
        mass and CG, ISA density, level flight.
    """
    return {
        "approach": _operating_point("approach", 300.0, 70.0),
        "cruise": _operating_point("cruise", 3000.0, 90.0),
    }
