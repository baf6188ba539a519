"""A small nonlinear model, right (``build``) and with one mistake each (the other functions).

Plant x' = k (u - x) (a first-order servo, u held per frame), sensor y = x + f + sigma e;
residual r = y - x_hat, x_hat a discrete replica of the plant (exact for the held u).
Each mistake is one a user made (issue 20); loading it must end in one line naming
this file and the mistake.
"""

import math

import casadi as ca

from wcopt.kernel.nonlinear import NonlinearModel
from wcopt.model.contract import Declaration, FaultInput, Kind, Parameter

FRAME_S, N_SUB = 0.01, 5
NAMES = ("k", "u_mm", "fault_mm", "fault_onset_s", "sigma_mm", "noise_scale")
DEFAULTS = {"k": 8.0, "u_mm": 0.0, "fault_mm": 0.0, "fault_onset_s": 1e300, "sigma_mm": 0.01, "noise_scale": 1.0}
UNITS = {"k": "1/s", "u_mm": "mm", "fault_mm": "mm", "fault_onset_s": "s", "sigma_mm": "mm", "noise_scale": "-"}


def _declaration():
    onset = Parameter("onset_s", "s", math.nan, 0.0, math.inf, "onset", kernel="fault_onset_s")
    bias = Kind("bias", (), (Parameter("amplitude", "mm", 0.0, -10.0, 10.0, "size", kernel="fault_mm", signed=True),
                             onset), "sensor bias from onset_s on")
    step = Kind("step", (), (Parameter("amplitude_mm", "mm", 1.0, -5.0, 5.0, "command", kernel="u_mm"),), "step")
    return Declaration(parameters=(Parameter("k", "1/s", 8.0, 4.0, 12.0, "servo bandwidth"),),
                       maneuvers=(step,), fault_kinds=(bias,),
                       faults=(FaultInput("fy", "mm", "sensor y", ("bias",)),))


def _functions(n_xd=1, init_x=0.0, theta=False, dead=False, replica_pole=None, scaled=True):
    p = ca.SX.sym("p", len(NAMES))
    P = dict(zip(NAMES, ca.vertsplit(p)))
    xc, xd, e, t = ca.SX.sym("xc", 1), ca.SX.sym("xd", n_xd), ca.SX.sym("e", 1), ca.SX.sym("t", 1)
    hold = ca.SX.sym("hold", 1)
    w = ca.exp(-P["k"] * FRAME_S) if replica_pole is None else math.exp(replica_pole * FRAME_S)
    y = xc[0] + ca.if_else(t[0] >= P["fault_onset_s"], P["fault_mm"], 0.0) + (P["noise_scale"] if scaled else 1.0) * P["sigma_mm"] * e[0]
    r = ca.SX(0.25) if dead else y - xd[0]
    u = P["u_mm"]
    outs = [ca.vertcat(w * xd[0] + (1 - w) * u, *([0.0] * (n_xd - 1))), ca.vertcat(u), r]
    if theta:
        outs.append(ca.fabs(r))
    init = ca.Function("init", [p], [ca.vertcat(init_x), ca.SX.zeros(1)])
    sample = ca.Function("sample", [xc, xd, e, p, t], outs)
    h = FRAME_S / N_SUB
    f = lambda x: P["k"] * (hold[0] - x)
    k1 = f(xc)
    k2 = f(xc + h / 2 * k1)
    k3 = f(xc + h / 2 * k2)
    k4 = f(xc + h * k3)
    substep = ca.Function("substep", [xc, hold, p, t], [xc + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), ca.SX(0.0)])
    return init, sample, substep


def _model(**mistake):
    init, sample, substep = _functions(**mistake)
    return NonlinearModel(name="servo", init=init, sample=sample, substep=substep, param_names=NAMES,
                          param_defaults=DEFAULTS, param_units=UNITS, noise_names=("e",), frame_s=FRAME_S,
                          n_substeps=N_SUB, residuals=("r",), faults=("fy",), designed=((1,),), thresholds=(0.1,),
                          residual_units=("mm",), declaration=_declaration())


def build():
    """The right model."""
    return _model()


def returns_theta():
    """``sample`` still computes theta itself (the contract before issue 20)."""
    return _model(theta=True)


def state_too_large():
    """The discrete-state symbol has 2 entries, ``init`` returns 1."""
    return _model(n_xd=2)


def dead_residual():
    """The residual depends on no measurement (the analogue of theta = 0)."""
    return _model(dead=True)


def not_at_rest():
    """``init`` starts the plant at 1 mm with a zero command: not a steady state."""
    return _model(init_x=1.0)


def unstable_filter():
    """The replica's pole is +2 1/s, not -k: at rest it stays at 0, but it is unstable."""
    return _model(replica_pole=2.0)


def misspelled_default():
    """``param_defaults`` names ``sigma`` for the kernel parameter ``sigma_mm``."""
    m = _model()
    defaults = {("sigma" if k == "sigma_mm" else k): v for k, v in m.param_defaults.items()}
    import dataclasses
    return dataclasses.replace(m, param_defaults=defaults)


def unscaled_noise():
    """The sensor noise ignores ``noise_scale`` (a campaign's noise scale would do nothing)."""
    return _model(scaled=False)
