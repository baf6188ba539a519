"""A small nonlinear model whose residual has no constant threshold, and the signal that adapts it.

A step command u (amplitude a from onset t_u) drives a replica x_hat of a first-order servo
(pole k_hat, exact per frame); the servo error s = u - x_hat is what the flight software measures
(``s_mm``), with the command itself (``u_mm``). The residual carries an unknown share kappa of
that error, a sensor bias f from t_f on, and noise:

    r = leak kappa s + f [t >= t_f] + noise_scale sigma e,   kappa in [-0.5, 0.5],

leak an operating point (1 unless a campaign's cells set it: scheduled thresholds).

A command's transient makes theta_r reach 0.5 theta_s, more than a small bias reaches in the
detection window: no constant threshold. theta_r - 0.5 theta_s is at most 0 without a fault
(|kappa s| <= 0.5 |s| at every frame and eq. 16 is linear and positive in its input), and the
bias keeps it above 0 once the transient is over: J_th(t) = J_0 + 0.5 theta_s(t) separates them.
The command u does not (theta_u keeps growing while u is held). tests/test_adaptive.py checks this.
"""

import math

import casadi as ca

from wcopt.kernel.nonlinear import NonlinearModel
from wcopt.model.contract import Declaration, FaultInput, Kind, OperatingPoint, Parameter

FRAME_S, N_SUB = 0.01, 1
NAMES = ("kappa", "k_hat", "u_mm", "u_onset_s", "fault_mm", "fault_onset_s", "sigma_mm", "noise_scale", "leak")
DEFAULTS = {"kappa": 0.0, "k_hat": 8.0, "u_mm": 0.0, "u_onset_s": 1.0, "fault_mm": 0.0, "fault_onset_s": 1e300,
            "sigma_mm": 0.002, "noise_scale": 1.0, "leak": 1.0}
UNITS = {"kappa": "-", "k_hat": "1/s", "u_mm": "mm", "u_onset_s": "s", "fault_mm": "mm", "fault_onset_s": "s",
         "sigma_mm": "mm", "noise_scale": "-", "leak": "-"}


def _declaration():
    onset = Parameter("onset_s", "s", math.nan, 0.0, math.inf, "onset", kernel="fault_onset_s")
    bias = Kind("bias", (), (Parameter("amplitude", "mm", 0.0, -10.0, 10.0, "size", kernel="fault_mm", signed=True),
                             onset), "sensor bias from onset_s on")
    step = Kind("step", (), (Parameter("amplitude", "mm", 1.0, -10.0, 10.0, "command", kernel="u_mm"),
                             Parameter("onset_s", "s", 1.0, 0.0, math.inf, "onset", kernel="u_onset_s")), "step")
    op = OperatingPoint((Parameter("leak", "-", 1.0, 0.1, 2.0, "scale of the share (an operating point)"),),
                        trim=lambda leak: {"leak": leak})
    return Declaration(parameters=(Parameter("kappa", "-", 0.0, -0.5, 0.5, "share of the servo error in r"),),
                       maneuvers=(step,), fault_kinds=(bias,),
                       faults=(FaultInput("fy", "mm", "sensor y", ("bias",)),), operating_point=op)


def _functions():
    p = ca.SX.sym("p", len(NAMES))
    P = dict(zip(NAMES, ca.vertsplit(p)))
    xc, xd, e, t = ca.SX.sym("xc", 1), ca.SX.sym("xd", 1), ca.SX.sym("e", 1), ca.SX.sym("t", 1)
    hold = ca.SX.sym("hold", 1)
    w = ca.exp(-P["k_hat"] * FRAME_S)
    u = ca.if_else(t[0] >= P["u_onset_s"] - 1e-9, P["u_mm"], 0.0)
    s = u - xd[0]
    r = P["leak"] * P["kappa"] * s + ca.if_else(t[0] >= P["fault_onset_s"] - 1e-9, P["fault_mm"], 0.0) \
        + P["noise_scale"] * P["sigma_mm"] * e[0]
    init = ca.Function("init", [p], [ca.SX.zeros(1), ca.SX.zeros(1)])
    sample = ca.Function("sample", [xc, xd, e, p, t], [ca.vertcat(w * xd[0] + (1 - w) * u), ca.vertcat(0.0),
                                                      ca.vertcat(r), ca.vertcat(s, u)])
    substep = ca.Function("substep", [xc, hold, p, t], [xc, ca.SX(0.0)])
    return init, sample, substep


def build():
    """The model (one residual ``r``, measured signals ``s_mm`` and ``u_mm``)."""
    init, sample, substep = _functions()
    return NonlinearModel(name="adaptive-servo", init=init, sample=sample, substep=substep, param_names=NAMES,
                          param_defaults=DEFAULTS, param_units=UNITS, noise_names=("e",), frame_s=FRAME_S,
                          n_substeps=N_SUB, residuals=("r",), faults=("fy",), designed=((1,),), thresholds=(0.1,),
                          residual_units=("mm",), declaration=_declaration(), measured=("s_mm", "u_mm"),
                          measured_units=("mm", "mm"))
