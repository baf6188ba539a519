"""wcopt's evaluation (eq. 16) around a nonlinear model's casadi functions, and their structural checks.

A nonlinear model returns its residuals ``r``; it does not evaluate them.
:func:`kernel_functions` builds the three functions the kernels run from
the model's own ``init``, ``sample`` and ``substep``:

* ``init``: the model's states, then one Narendra integral state per
  residual, zero at t = 0;
* ``sample``: the model's ``(xd_next, hold, r[, m])`` and, from ``r`` and
  the campaign's ``alpha``, ``beta``, ``gamma``,
  ``theta = alpha |r| + beta z``, ``z_next = w z + c |r|``
  (:func:`wcopt.model.evaluate.narendra_step`, the arithmetic the linear
  models use);
* ``substep``: the model's, on the longer parameter vector.

The model's parameter vector ``p`` is a prefix of the kernel's: the
contract's evaluation parameters a model does not declare are appended
(:data:`EVALUATION_PARAMETERS`), and so are the gains of adaptive
thresholds. An adapted model's outputs are its columns, one per
:class:`AdaptiveSlot`: ``theta_j - c theta_rho``, with ``theta_rho`` the evaluation (eq. 16, the
same alpha, beta, gamma) of a measured signal ``m_rho`` (one more Narendra
state per signal used). ``theta_j >= J_0 + c theta_rho`` (an adaptive
threshold) is then ``theta_j - c theta_rho >= J_0``: a constant threshold on
that column, so the whole engine (search, confirmation, evidence) serves it
unchanged. :func:`structure_problems` lists, in
words, every way the three functions disagree with each other and with the
model's names (state, hold, noise, residual and measured-signal sizes,
residuals that depend on no measurement).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from wcopt.errors import SpecError
from wcopt.model.evaluate import narendra_step

__all__ = ["EVALUATION_PARAMETERS", "ADAPTIVE_PREFIX", "AdaptiveSlot", "KernelFunctions", "kernel_functions", "structure_problems",
           "check_weights", "sx_form"]

#: The contract's evaluation parameters (eq. 16): name, default, unit. A model that does not
#: declare them gets them, appended to its parameters.
EVALUATION_PARAMETERS = (("alpha", 0.2, "-"), ("beta", 0.2, "1/s"), ("gamma", 0.2, "1/s"))

#: Names of the kernel parameters that hold adaptive-threshold gains (``adapt_c_0``, ...).
ADAPTIVE_PREFIX = "adapt_c_"


@dataclass(frozen=True, slots=True)
class AdaptiveSlot:
    """One adapted residual: the column ``theta_j - c theta_rho`` of the kernel's output.

    Attributes
    ----------
    residual : int
        Index ``j`` of the model's residual.
    signal : int
        Index ``rho`` of the model's measured signal.
    param : str
        The kernel parameter holding the gain ``c`` [residual unit / signal unit].
    """

    residual: int
    signal: int
    param: str


@dataclass(frozen=True, slots=True)
class KernelFunctions:
    """The functions the kernels run: a model's, with wcopt's evaluation around them.

    Attributes
    ----------
    init : casadi.Function
        ``init(p) -> (xc0, xd0)``, ``xd0`` ending with ``n_residuals`` zeros.
    sample : casadi.Function
        ``sample(xc, xd, e, p, t) -> (xd_next, hold, r, theta)``.
    substep : casadi.Function
        ``substep(xc, hold, p, t) -> (xc_next, stall)``.
    n_model_states : int
        Discrete states of the model; the Narendra states follow them.
    """

    init: ca.Function
    sample: ca.Function
    substep: ca.Function
    n_model_states: int


def sx_form(fn: ca.Function) -> ca.Function:
    """An SX form of ``fn`` (the code generators read SX graphs)."""
    return fn if fn.is_a("SXFunction") else fn.expand()


def kernel_functions(init: ca.Function, sample: ca.Function, substep: ca.Function, param_names,
                     frame_s: float, adaptive=()) -> KernelFunctions:
    """The model's functions with the evaluation of eq. (16) added.

    Parameters
    ----------
    init, sample, substep : casadi.Function
        The model's functions (:class:`wcopt.kernel.nonlinear.NonlinearModel`);
        their ``p`` is the first ``sample.size1_in(3)`` kernel parameters.
    param_names : sequence of str
        Every kernel parameter, ``alpha``, ``beta`` and ``gamma`` among them.
    frame_s : float
        Frame (sample time of the residuals) [s].
    adaptive : sequence of AdaptiveSlot
        Adapted residuals: the outputs are then these columns, in order,
        instead of the model's residuals (none: the kernel of constant
        thresholds, unchanged).

    Returns
    -------
    KernelFunctions
    """
    init, sample, substep = sx_form(init), sx_form(sample), sx_form(substep)
    names = list(param_names)
    nc, nd, ne, nr = sample.size1_in(0), sample.size1_in(1), sample.size1_in(2), sample.size1_out(2)
    used = sorted({slot.signal for slot in adaptive})        # measured signals with a Narendra state
    p = ca.SX.sym("p", len(names))
    pm = p[:sample.size1_in(3)]
    xc, xd = ca.SX.sym("xc", nc), ca.SX.sym("xd", nd + nr + len(used))
    e, t = ca.SX.sym("e", ne), ca.SX.sym("t", 1)
    hold = ca.SX.sym("hold", sample.size1_out(1))
    xc0, xd0 = init(pm)
    out = sample(xc, xd[:nd], e, pm, t)
    xd_next, hold_out, r = out[0], out[1], out[2]
    a, b, g = (p[names.index(n)] for n, _, _ in EVALUATION_PARAMETERS)
    theta, z_next = narendra_step(ca.fabs(r), xd[nd:nd + nr], a, b, g, float(frame_s), ca)
    if adaptive:
        r, theta, z_next = _adapted(out[3], r, theta, z_next, xd[nd + nr:], used, adaptive, p, names,
                                    (a, b, g), float(frame_s))
    xc_next, stall = substep(xc, hold, pm, t)
    dense = ca.densify       # a structural zero is written as 0.0 (the kernels fill every entry)
    return KernelFunctions(
        init=ca.Function("init", [p], [dense(xc0), dense(ca.vertcat(xd0, ca.SX.zeros(nr + len(used))))]),
        sample=ca.Function("sample", [xc, xd, e, p, t], [dense(ca.vertcat(xd_next, z_next)), dense(hold_out),
                                                        dense(r), dense(theta)]),
        substep=ca.Function("substep", [xc, hold, p, t], [dense(xc_next), dense(stall)]),
        n_model_states=nd)


def _adapted(m, r, theta, z_next, zm, used, adaptive, p, names, weights, frame_s: float):
    """``(r, theta, z_next)`` of an adapted model: its columns only, and every Narendra state.

    Column ``theta_j - c theta_rho`` per slot, with ``theta_rho`` the
    evaluation of ``m_rho`` (its state ``zm``); its ``r`` entry is
    ``|r_j| - c |m_rho|``, the signal that column evaluates (eq. 16 is
    linear in ``|r|``).
    """
    m_used = ca.vertcat(*[m[i] for i in used])
    a, b, g = weights
    theta_m, zm_next = narendra_step(ca.fabs(m_used), zm, a, b, g, frame_s, ca)
    cols_r, cols_theta = [], []
    for slot in adaptive:
        c, k = p[names.index(slot.param)], used.index(slot.signal)
        cols_r.append(ca.fabs(r[slot.residual]) - c * ca.fabs(m_used[k]))
        cols_theta.append(theta[slot.residual] - c * theta_m[k])
    return ca.vertcat(*cols_r), ca.vertcat(*cols_theta), ca.vertcat(z_next, zm_next)


def _io_problems(init: ca.Function, sample: ca.Function, substep: ca.Function, n_measured: int) -> list[str]:
    """Numbers of inputs and outputs of the three functions."""
    want = 3 + (1 if n_measured else 0)
    problems = []
    if init.n_in() != 1 or init.n_out() != 2:
        problems.append(f"init must be init(p) -> (xc0, xd0), it has {init.n_in()} inputs and {init.n_out()} outputs")
    if sample.n_in() != 5:
        problems.append(f"sample must take (xc, xd, e, p, t), it has {sample.n_in()} inputs")
    if sample.n_out() != want:
        if sample.n_out() == 4 and not n_measured:
            problems.append("sample returns 4 outputs and the model declares no measured signals: sample returns "
                            "(xd_next, hold, r); wcopt evaluates theta (eq. 16) itself, so drop the model's theta "
                            "and its integral states (or declare `measured=` names for a 4th output m)")
        else:
            problems.append(f"sample must return (xd_next, hold, r{', m' if n_measured else ''}), "
                            f"it returns {sample.n_out()} outputs")
    if substep.n_in() != 4 or substep.n_out() != 2:
        problems.append(f"substep must be substep(xc, hold, p, t) -> (xc_next, stall), it has {substep.n_in()} "
                        f"inputs and {substep.n_out()} outputs")
    return problems


def _size_problems(init, sample, substep, param_names, n_noise: int, n_residuals: int,
                   n_measured: int) -> list[str]:
    """Sizes that must agree between the functions and with the model's names."""
    nc, nd, ne, npar, nt = (sample.size1_in(i) for i in range(5))
    pairs = [("xc0 from init", init.size1_out(0), "xc of sample", nc),
             ("xd0 from init", init.size1_out(1), "xd of sample", nd),
             ("xd_next from sample", sample.size1_out(0), "xd of sample", nd),
             ("xc of substep", substep.size1_in(0), "xc of sample", nc),
             ("xc_next from substep", substep.size1_out(0), "xc of substep", substep.size1_in(0)),
             ("hold from sample", sample.size1_out(1), "hold of substep", substep.size1_in(1)),
             ("p of init", init.size1_in(0), "p of sample", npar),
             ("p of substep", substep.size1_in(2), "p of sample", npar),
             ("e of sample", ne, "noise_names", n_noise),
             ("r from sample", sample.size1_out(2), "residuals", n_residuals),
             ("t of sample", nt, "one time", 1), ("t of substep", substep.size1_in(3), "one time", 1),
             ("stall from substep", substep.size1_out(1), "one count", 1)]
    if n_measured:
        pairs.append(("m from sample", sample.size1_out(3), "measured", n_measured))
    problems = [f"{a} has {na} entries but {b} has {nb}" for a, na, b, nb in pairs if na != nb]
    if npar > len(param_names):
        problems.append(f"p of sample has {npar} entries but the model names {len(param_names)} parameters")
    unused = [n for n in list(param_names)[npar:] if n not in {e[0] for e in EVALUATION_PARAMETERS}
              and not n.startswith(ADAPTIVE_PREFIX)]
    if unused:
        problems.append(f"p of sample has {npar} entries, so the model never sees its parameter(s) "
                        f"{', '.join(map(repr, unused))}")
    for fn in (init, sample, substep):
        cols = [fn.size2_in(i) for i in range(fn.n_in())] + [fn.size2_out(i) for i in range(fn.n_out())]
        if any(c != 1 for c in cols):
            problems.append(f"{fn.name()}: every input and output must be a column vector")
    return problems


def _dead_residuals(sample: ca.Function, residuals) -> list[str]:
    """Residuals that depend on no state and no noise (so on no measurement)."""
    sample = sx_form(sample)
    args = [ca.SX.sym(f"a{i}", sample.size1_in(i)) for i in range(sample.n_in())]
    r = sample(*args)[2]
    seen = ca.vertcat(args[0], args[1], args[2])
    return [f"residual {name!r} depends on no state and no measurement (it is {r[j]} whatever the sensors say)"
            for j, name in enumerate(residuals) if not ca.depends_on(r[j], seen)]


def structure_problems(init: ca.Function, sample: ca.Function, substep: ca.Function, param_names, noise_names,
                       residuals, measured=()) -> list[str]:
    """Every disagreement of a nonlinear model's functions with each other and with its names (empty: none).

    Parameters
    ----------
    init, sample, substep : casadi.Function
        The model's functions.
    param_names, noise_names, residuals, measured : sequence of str
        The model's kernel parameters, noise channels, residuals and
        measured signals.

    Returns
    -------
    list of str
        One phrase per problem.
    """
    problems = _io_problems(init, sample, substep, len(measured))
    if problems:
        return problems
    problems = _size_problems(init, sample, substep, param_names, len(noise_names), len(residuals),
                              len(measured))
    if problems:
        return problems
    return _dead_residuals(sample, residuals)


def check_weights(P: np.ndarray, param_names) -> None:
    """Refuse evaluation weights eq. (16) cannot use: alpha or beta < 0, gamma <= 0 (naming the scenario).

    Parameters
    ----------
    P : ndarray, shape (n_scenarios, n_params)
        Kernel parameters (finite).
    param_names : sequence of str
        Their names.

    Raises
    ------
    SpecError
        ``scenario B: gamma = -1 must be > 0 [1/s]`` (the first bad one).
    """
    col = {n: i for i, n in enumerate(param_names)}
    for name, ok, rule in (("alpha", lambda v: v >= 0, ">= 0 [-]"), ("beta", lambda v: v >= 0, ">= 0 [1/s]"),
                           ("gamma", lambda v: v > 0, "> 0 [1/s]")):
        bad = np.flatnonzero(~ok(P[:, col[name]]))
        if bad.size:
            b = int(bad[0])
            raise SpecError(f"scenario {b}: {name} = {P[b, col[name]]:g} must be {rule}")
