"""A toy nonlinear model with a closed-form worst-case J^d(a), for tests/test_amplitude.py.

One residual r = kappa phi(y), y a sensor's bias f one frame late, f of amplitude a from onset_s on, kappa in
[0.5, 1.5] (an uncertain gain) and no noise. With alpha = 1, beta = 0 (amp_toy.yaml) theta = |r|,
so the smallest theta in the detection window over kappa is J^d(a) = 0.5 |phi(a)|:

* shape 0: phi(f) = f + f^3, monotone: a_min solves 0.5 (a + a^3) = J_th;
* shape 1: phi(f) = f ((|f| - 1)^2 + 0.05), not monotone: it dips to 0.05 at |f| = 1.
"""

import math

import casadi as ca

from wcopt.kernel.nonlinear import NonlinearModel
from wcopt.model.contract import Declaration, FaultInput, Kind, Parameter

FRAME_S = 0.01
NAMES = ("kappa", "shape", "fault_mm", "fault_onset_s", "noise_scale")
DEFAULTS = {"kappa": 1.0, "shape": 0.0, "fault_mm": 0.0, "fault_onset_s": 1e300, "noise_scale": 0.0}
UNITS = {"kappa": "-", "shape": "-", "fault_mm": "mm", "fault_onset_s": "s", "noise_scale": "-"}


def phi(f: float, shape: int) -> float:
    """The residual's response to the bias f [mm] (the closed form the tests check against)."""
    return f + f ** 3 if shape == 0 else f * ((abs(f) - 1) ** 2 + 0.05)


def _declaration():
    onset = Parameter("onset_s", "s", math.nan, 0.0, math.inf, "onset", kernel="fault_onset_s")
    bias = Kind("bias", (), (Parameter("amplitude", "mm", 0.0, -10.0, 10.0, "size", kernel="fault_mm", signed=True),
                             onset), "sensor bias from onset_s on")
    return Declaration(parameters=(Parameter("kappa", "-", 1.0, 0.1, 2.0, "gain of r"),
                                   Parameter("shape", "-", 0.0, 0.0, 1.0, "0: f + f^3; 1: a dip at 1 mm")),
                       maneuvers=(), fault_kinds=(bias,), faults=(FaultInput("fy", "mm", "sensor y", ("bias",)),))


def _functions():
    p = ca.SX.sym("p", len(NAMES))
    P = dict(zip(NAMES, ca.vertsplit(p)))
    xc, xd, e, t = ca.SX.sym("xc", 1), ca.SX.sym("xd", 1), ca.SX.sym("e", 1), ca.SX.sym("t", 1)
    hold = ca.SX.sym("hold", 1)
    f = ca.if_else(t[0] >= P["fault_onset_s"] - 1e-9, P["fault_mm"], 0.0)
    y = xd[0]      # the sensor's bias, one frame late (a state: the contract wants r to depend on one)
    resp = ca.if_else(P["shape"] > 0.5, y * ((ca.fabs(y) - 1) ** 2 + 0.05), y + y ** 3)
    r = P["kappa"] * resp + 0.0 * P["noise_scale"] * e[0]
    init = ca.Function("init", [p], [ca.SX.zeros(1), ca.SX.zeros(1)])
    sample = ca.Function("sample", [xc, xd, e, p, t], [ca.vertcat(f), ca.vertcat(0.0), ca.vertcat(r),
                                                      ca.vertcat(y)])
    substep = ca.Function("substep", [xc, hold, p, t], [xc, ca.SX(0.0)])
    return init, sample, substep


def build():
    """The model (one residual ``r`` [mm], one fault ``fy``)."""
    init, sample, substep = _functions()
    return NonlinearModel(name="amp-toy", init=init, sample=sample, substep=substep, param_names=NAMES,
                          param_defaults=DEFAULTS, param_units=UNITS, noise_names=("e",), frame_s=FRAME_S,
                          n_substeps=1, residuals=("r",), faults=("fy",), designed=((1,),), thresholds=(0.3,),
                          residual_units=("mm",), declaration=_declaration(), measured=("f_mm",),
                          measured_units=("mm",))
