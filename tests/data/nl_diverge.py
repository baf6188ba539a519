"""A small nonlinear model whose simulation diverges in part of its box (tests/test_divergence.py).

State x' = c x^2 with x(0) = 1, c = 1 / ESCAPE_S for p > 1 and 0 otherwise: for p <= 1 the state
stays exactly 1; for p > 1 it is 1 / (1 - t / ESCAPE_S), which escapes to infinity at t = ESCAPE_S
= 1.2 s, and the kernel's state becomes non-finite. Residuals (unit mm), u the step command:
r1 = q (x - 1 + u), q u where the state stays (it grows without bound where it escapes), and
r2 = f / x, the sensor bias f from its onset on where the state stays (it tends to 0 where the
state escapes: a diverged run's window minimum is smaller).
"""

import casadi as ca

from wcopt.kernel.nonlinear import NonlinearModel
from wcopt.model.contract import Declaration, FaultInput, Kind, Parameter

FRAME_S, N_SUB = 0.01, 5
ESCAPE_S = 1.2
NAMES = ("p", "q_mm", "u_mm", "fault_mm", "fault_onset_s", "noise_scale")
DEFAULTS = {"p": 0.5, "q_mm": 1.0, "u_mm": 0.0, "fault_mm": 0.0, "fault_onset_s": 1e300, "noise_scale": 1.0}
UNITS = {"p": "-", "q_mm": "mm", "u_mm": "mm", "fault_mm": "mm", "fault_onset_s": "s", "noise_scale": "-"}


def _declaration():
    onset = Parameter("onset_s", "s", float("nan"), 0.0, float("inf"), "onset", kernel="fault_onset_s")
    bias = Kind("bias", (), (Parameter("amplitude", "mm", 0.0, -10.0, 10.0, "size", kernel="fault_mm", signed=True),
                             onset), "sensor bias from onset_s on")
    step = Kind("step", (), (Parameter("amplitude_mm", "mm", 0.0, -5.0, 5.0, "command", kernel="u_mm"),), "step")
    return Declaration(parameters=(Parameter("p", "-", 0.5, 0.0, 2.0, "growth: the state escapes for p > 1"),
                                   Parameter("q", "mm", 1.0, 0.0, 10.0, "residual scale", kernel="q_mm")),
                       maneuvers=(step,), fault_kinds=(bias,),
                       faults=(FaultInput("fy", "mm", "sensor y", ("bias",)),))


def build():
    """The model: two residuals, one fault; r1 must not fire on it, r2 must detect it."""
    p = ca.SX.sym("p", len(NAMES))
    P = dict(zip(NAMES, ca.vertsplit(p)))
    xc, xd, e, t = ca.SX.sym("xc", 1), ca.SX.sym("xd", 1), ca.SX.sym("e", 1), ca.SX.sym("t", 1)
    hold = ca.SX.sym("hold", 1)
    f = ca.if_else(t[0] >= P["fault_onset_s"], P["fault_mm"], 0.0)
    r = ca.vertcat(P["q_mm"] * (xc[0] - 1.0 + P["u_mm"]),
                   f / xc[0] + 0.0 * P["noise_scale"] * e[0])
    init = ca.Function("init", [p], [ca.vertcat(1.0), ca.SX.zeros(1)])
    sample = ca.Function("sample", [xc, xd, e, p, t], [xd, ca.vertcat(P["u_mm"]), r])
    h = FRAME_S / N_SUB
    rate = ca.if_else(P["p"] > 1.0, 1.0 / ESCAPE_S, 0.0)
    g = lambda x: rate * x * x
    k1 = g(xc)
    k2 = g(xc + h / 2 * k1)
    k3 = g(xc + h / 2 * k2)
    k4 = g(xc + h * k3)
    substep = ca.Function("substep", [xc, hold, p, t], [xc + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), ca.SX(0.0)])
    return NonlinearModel(name="escape", init=init, sample=sample, substep=substep, param_names=NAMES,
                          param_defaults=DEFAULTS, param_units=UNITS, noise_names=("e",), frame_s=FRAME_S,
                          n_substeps=N_SUB, residuals=("r1", "r2"), faults=("fy",), designed=((0,), (1,)),
                          thresholds=(2.0, 2.0), residual_units=("mm", "mm"), declaration=_declaration())
