"""Residual filter banks Q(s) and their internal form R = Q [G_u G_d G_f G_n; I 0 0 0].

A :class:`FilterBank` keeps the exact ``Q(s)`` (for analysis) and one numeric
realization (for simulation). Two realizations are offered:

* ``"first_order"``: when every entry of Q has its only pole at the same
  ``-a``, ``Q(s) = D + B/(s + a)`` with ``A = -a I_q`` and ``C = I_q``: the
  paper's eq. (15) form, one state per residual. ``B`` and ``D`` are unique
  and are derived here from Q (partial fractions), not copied from the paper,
  whose printed B has three wrong entries (see ``paper-notes.md``).
* ``"minimal"``: a minimal realization (McMillan degree of Q).

Under time-varying (LPV) parameters the two realizations respond differently;
:attr:`FilterBank.realization` says which one a bank uses.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import sympy as sp

from wcopt.errors import ModelError
from wcopt.linear.lti import StateSpace, minimal_realization, s, ss_to_tf, tf_to_ss
from wcopt.linear.plant import INPUT_GROUPS, Plant, _control_transfer

__all__ = [
    "FilterBank",
    "InternalForm",
    "first_order_form",
    "first_order_form_symbolic",
    "unstable_entries",
    "internal_form",
    "connect",
]


def first_order_form(Q: sp.Matrix, residuals: Sequence[str] | None = None,
                     inputs: Sequence[str] | None = None) -> StateSpace:
    """Realize ``Q(s) = D + B/(s+a)`` with ``A = -a I`` and ``C = I``.

    Parameters
    ----------
    Q : sympy.Matrix, shape (n_residuals, n_filter_inputs)
        Every entry must be a constant or a proper first-order rational
        function with the same pole ``-a`` (``a > 0``).
    residuals, inputs : sequence of str, optional
        Row and column names, for the messages (default: indices).

    Returns
    -------
    StateSpace
        ``A = -a I``, ``B[j, k] = lim_{s->-a} (s+a) Q[j, k]``,
        ``C = I``, ``D[j, k] = lim_{s->oo} Q[j, k]``.

    Raises
    ------
    ModelError
        If the entries do not share a single real pole.
    """
    Q = sp.Matrix(Q)
    rows = list(residuals) if residuals is not None else [str(j) for j in range(Q.shape[0])]
    cols = list(inputs) if inputs is not None else [str(k) for k in range(Q.shape[1])]
    poles = set()
    for j in range(Q.shape[0]):
        for k in range(Q.shape[1]):
            den = sp.fraction(sp.cancel(sp.together(Q[j, k])))[1]
            dp = sp.Poly(den, s)
            if dp.degree() > 1:
                raise ModelError(f"Q[{rows[j]}, {cols[k]}] = {Q[j, k]} has {dp.degree()} poles, and "
                                 "realization='first_order' needs one pole shared by every entry: use "
                                 "realization='minimal' (it keeps every pole)")
            if dp.degree() == 1:
                c0, c1 = dp.all_coeffs()[1], dp.all_coeffs()[0]
                poles.add(sp.nsimplify(c0 / c1))
    if len(poles) > 1:
        raise ModelError(f"entries of Q have different poles {sorted(map(str, (-p for p in poles)))} [1/s], and "
                         "realization='first_order' needs one shared pole: use realization='minimal'")
    a = poles.pop() if poles else sp.Integer(1)
    q, m = Q.shape
    Dm = np.zeros((q, m))
    Bm = np.zeros((q, m))
    for j in range(q):
        for k in range(m):
            e = sp.cancel(sp.together(Q[j, k]))
            d = sp.limit(e, s, sp.oo)
            if not d.is_finite:
                raise ModelError(f"Q[{rows[j]}, {cols[k]}] = {e} is improper")
            b = sp.cancel((e - d) * (s + a))
            if b.free_symbols:
                raise ModelError(f"Q[{rows[j]}, {cols[k]}] = {e} is not of the form d + b/(s+a)")
            Dm[j, k] = float(d)
            Bm[j, k] = float(b)
    return StateSpace(-float(a) * np.eye(q), Bm, np.eye(q), Dm)


def first_order_form_symbolic(Q: sp.Matrix, a) -> tuple[sp.Matrix, sp.Matrix]:
    """``B(theta)`` and ``D(theta)`` of ``Q = D + B/(s + a)`` for a parametric Q.

    The LPV form of the bank: with the parameters of Q left as sympy symbols
    (for example an actuator gain), B and D are exact expressions in them, so the filter
    can be scheduled on a measured variable. ``A = -a I`` and ``C = I`` stay
    constant, which is what makes this realization the scheduled one.

    Parameters
    ----------
    Q : sympy.Matrix
        Entries ``(n1 s + n0)/(s + a)`` or constants, with symbolic parameters.
    a : sympy expression
        The common pole (> 0).

    Returns
    -------
    B, D : sympy.Matrix
        Same shape as Q.
    """
    Q = sp.Matrix(Q)
    B = sp.zeros(*Q.shape)
    D = sp.zeros(*Q.shape)
    for j in range(Q.shape[0]):
        for k in range(Q.shape[1]):
            e = sp.cancel(sp.together(Q[j, k]))
            d = sp.limit(e, s, sp.oo)
            b = sp.cancel((e - d) * (s + a))
            if s in b.free_symbols:
                raise ModelError(f"entry Q[{j},{k}] = {e} is not of the form d + b/(s+a)")
            B[j, k], D[j, k] = sp.simplify(b), sp.simplify(d)
    return B, D


def unstable_entries(Q: sp.Matrix, residuals: Sequence[str], inputs: Sequence[str]) -> list[str]:
    """The entries of an exact Q with a pole of real part >= 0, one text each.

    Parameters
    ----------
    Q : sympy.Matrix, shape (n_residuals, n_filter_inputs)
        Rational functions of :data:`wcopt.linear.lti.s` with numeric coefficients.
    residuals, inputs : sequence of str
        Row and column names.

    Returns
    -------
    list of str
        ``"residual r3 has the pole 1 1/s (from input y1)"`` for each
        residual with such poles (the inputs that bring them named); empty
        when every pole has a negative real part.
    """
    out = []
    for j, name in enumerate(residuals):
        found: dict = {}
        for k, col in enumerate(inputs):
            den = sp.fraction(sp.cancel(sp.together(Q[j, k])))[1]
            if s not in den.free_symbols or den.free_symbols - {s}:
                continue
            coeffs = [complex(c) for c in sp.Poly(den, s).all_coeffs()]
            for p in np.roots(coeffs):
                if p.real >= 0:
                    found.setdefault(_pole_text(p), []).append(col)
        for pole, cols in found.items():
            out.append(f"residual {name} has the pole {pole} 1/s (from input{'s' if len(cols) > 1 else ''} "
                       f"{', '.join(dict.fromkeys(cols))})")
    return out


def _pole_text(p: complex) -> str:
    """A pole [1/s] as short text: ``1``, ``-0.5+2j``."""
    p = complex(p)
    scale = max(abs(p), 1e-300)
    re = p.real if abs(p.real) > 1e-12 * scale else 0.0
    im = p.imag if abs(p.imag) > 1e-12 * scale else 0.0
    return f"{re:.6g}" if im == 0 else f"{re:.6g}{im:+.6g}j"


def _control_labels(sys, kind: str, names: Sequence[str] | None, prefix: str | None) -> tuple[str, ...]:
    """Residual (``kind="output"``) or filter input names of a python-control bank.

    Given names must be one per signal; otherwise the system's labels, when
    they were set (python-control's generic ``y[i]``/``u[i]`` are not valid
    names): replaced by ``prefix1 ..`` when ``prefix`` is given, refused when not.
    """
    count = sys.noutputs if kind == "output" else sys.ninputs
    what = "residual" if kind == "output" else "filter input"
    if names is not None:
        names = tuple(names)
        if len(names) != count:
            raise ModelError(f"the bank has {count} {kind}s but {len(names)} {what} names are given")
        return names
    labels = list(getattr(sys, f"{kind}_labels", None) or [])
    letter = "y" if kind == "output" else "u"
    if len(labels) == count and labels != [f"{letter}[{i}]" for i in range(count)]:
        return tuple(labels)
    if prefix is None:
        raise ModelError(f"the bank's {kind}s have no names: give {kind}s=[...] (the plant's outputs, then its "
                         "commands) or set the system's labels")
    return tuple(f"{prefix}{i + 1}" for i in range(count))


@dataclass(frozen=True, slots=True)
class FilterBank:
    """A bank of residual filters ``r = Q(s) [y; u]``.

    Parameters
    ----------
    Q : sympy.Matrix, shape (n_residuals, n_outputs + n_commands)
        Exact transfer matrix, columns in the order of ``inputs``.
    residuals : tuple of str
        Residual names, e.g. ``("r1", ..., "r7")``.
    inputs : tuple of str
        Filter input names: the plant's outputs then its commands.
    ss : StateSpace
        The numeric realization used for simulation.
    realization : str
        ``"first_order"`` or ``"minimal"``: which realization ``ss`` is.
    """

    Q: sp.Matrix = field(repr=False)
    residuals: tuple[str, ...]
    inputs: tuple[str, ...]
    ss: StateSpace
    realization: str

    @classmethod
    def from_transfer(cls, Q, residuals: Sequence[str], inputs: Sequence[str],
                      realization: str = "first_order") -> "FilterBank":
        """Build a bank from its exact transfer matrix.

        Parameters
        ----------
        Q : sympy.Matrix or nested list
            Entries are proper stable rational functions of :data:`wcopt.lti.s`.
        residuals : sequence of str
            Residual names (one per row).
        inputs : sequence of str
            Filter input names (one per column): plant outputs, then commands.
        realization : {"first_order", "minimal"}
            Which state-space form to use for simulation.

        Returns
        -------
        FilterBank
        """
        Q = sp.Matrix(Q).applyfunc(lambda e: sp.cancel(sp.together(e)))
        residuals, inputs = tuple(residuals), tuple(inputs)
        if Q.shape != (len(residuals), len(inputs)):
            raise ModelError(f"Q has shape {Q.shape}, expected ({len(residuals)}, {len(inputs)}) from the names")
        if len(set(residuals)) != len(residuals):
            raise ModelError("duplicate residual names")
        unstable = unstable_entries(Q, residuals, inputs)
        if unstable:
            raise ModelError(f"the filter bank is not stable: {'; '.join(unstable)} (every pole of Q must have "
                             "a negative real part)")
        if realization == "first_order":
            ss = first_order_form(Q, residuals, inputs)
        elif realization == "minimal":
            ss = tf_to_ss(Q, minimal=True)
        else:
            raise ModelError(f"unknown realization {realization!r}; use 'first_order' or 'minimal'")
        if not ss.is_stable():
            raise ModelError("the filter bank's realization is not stable although Q(s) is")
        return cls(Q, residuals, inputs, ss, realization)

    @classmethod
    def from_control(cls, sys, residuals: Sequence[str] | None = None, inputs: Sequence[str] | None = None,
                     realization: str = "minimal") -> "FilterBank":
        """Build a bank from a continuous-time python-control system.

        Parameters
        ----------
        sys : control.StateSpace or control.TransferFunction
            The bank ``r = Q(s) [y; u]``, time in s, one output per residual
            and one input per filter input. Must be continuous time
            (``sys.dt == 0``).
        residuals : sequence of str, optional
            Residual names. Default: ``sys.output_labels`` when they were
            set, else ``r1 .. rq``.
        inputs : sequence of str, optional
            Filter input names: the plant's outputs, then its commands.
            Default: ``sys.input_labels`` when they were set (python-control's
            generic ``u[i]`` are refused: name them).
        realization : {"minimal", "first_order"}
            As in :meth:`from_transfer`.

        Returns
        -------
        FilterBank
            Via :meth:`from_transfer`, with ``Q`` exact: for a
            TransferFunction its coefficients read as decimals
            (``1.3 -> 13/10``), for a StateSpace the transfer matrix of its
            rationalized ``A, B, C, D`` (:func:`wcopt.linear.lti.ss_to_tf`).

        Raises
        ------
        ModelError
            If python-control is not installed, ``sys`` is of another type or
            discrete time, a name list has the wrong length, or the bank is
            not stable.
        """
        try:
            import control
        except ImportError:
            raise ModelError("python-control is not installed: pip install 'wcopt[control]'") from None
        if not isinstance(sys, (control.StateSpace, control.TransferFunction)):
            raise ModelError(f"expected a control.StateSpace or control.TransferFunction, got {type(sys).__name__}")
        if sys.dt != 0:
            raise ModelError(f"only continuous-time banks (dt=0) are supported, got dt={sys.dt!r}")
        residuals = _control_labels(sys, "output", residuals, "r")
        inputs = _control_labels(sys, "input", inputs, None)
        if isinstance(sys, control.StateSpace):
            Q = ss_to_tf(StateSpace(sys.A, sys.B, sys.C, sys.D))
        else:
            Q = _control_transfer(sys)
        return cls.from_transfer(Q, residuals, inputs, realization)

    @property
    def n_residuals(self) -> int:
        """Number of residuals."""
        return len(self.residuals)

    def minimal(self) -> StateSpace:
        """A minimal realization of the bank (numerical, tolerance 1e-9)."""
        return minimal_realization(self.ss)

    def check_against(self, plant: Plant) -> tuple[list[int], list[int]]:
        """Check that the filter inputs are the plant's outputs and commands.

        Returns
        -------
        y_cols, u_cols : list of int
            Columns of Q that take each plant output, each plant command.
        """
        expected = plant.outputs + plant.inputs["u"]
        if set(self.inputs) != set(expected) or len(self.inputs) != len(expected):
            raise ModelError(
                f"filter inputs {list(self.inputs)} do not match the plant's outputs and commands {list(expected)}"
            )
        return ([self.inputs.index(n) for n in plant.outputs], [self.inputs.index(n) for n in plant.inputs["u"]])


@dataclass(frozen=True, slots=True)
class InternalForm:
    """Exact internal form of a filter bank on a plant.

    Attributes
    ----------
    R : dict of str to sympy.Matrix
        Transfer matrix from each input group (``u``, ``d``, ``f``, ``n``) to
        the residuals, shape ``(n_residuals, n_group_inputs)``.
    residuals : tuple of str
        Residual names.
    inputs : dict of str to tuple of str
        Input names per group, as in the plant.
    """

    R: dict = field(repr=False)
    residuals: tuple[str, ...]
    inputs: dict

    @property
    def Rf(self) -> sp.Matrix:
        """Fault-to-residual transfer matrix, shape (n_residuals, n_faults)."""
        return self.R["f"]


def internal_form(plant: Plant, bank: FilterBank) -> InternalForm:
    """Exact internal form ``R = Q [G; E_u]`` of a bank on a plant.

    Parameters
    ----------
    plant : Plant
        The plant (its exact transfer matrix is used).
    bank : FilterBank
        The filter bank.

    Returns
    -------
    InternalForm
        ``R["u"]`` is identically zero for a bank that decouples the command.
    """
    y_cols, u_cols = bank.check_against(plant)
    Qy = bank.Q.extract(list(range(bank.n_residuals)), y_cols)
    Qu = bank.Q.extract(list(range(bank.n_residuals)), u_cols) if u_cols else sp.zeros(bank.n_residuals, 0)
    R = {}
    for g in INPUT_GROUPS:
        G = plant.tf_of(g)
        if G.shape[1] == 0:
            R[g] = sp.zeros(bank.n_residuals, 0)
            continue
        Rg = Qy * G
        if g == "u":
            Rg = Rg + Qu
        R[g] = Rg.applyfunc(lambda e: sp.cancel(sp.together(e)))
    return InternalForm(R, bank.residuals, dict(plant.inputs))


def connect(plant_ss: StateSpace, filter_ss: StateSpace, y_cols: Sequence[int],
            u_cols: Sequence[int], u_inputs: Sequence[int]) -> StateSpace:
    """Series connection from all plant inputs to the residuals.

    The plant and the filter may be built at different parameter values (the
    filter at nominal, the plant perturbed): this is the simulated system.

    Parameters
    ----------
    plant_ss : StateSpace
        Plant, inputs ``w`` (all groups), outputs ``y``.
    filter_ss : StateSpace
        Filter, inputs ``[y; u]`` in its own column order.
    y_cols, u_cols : sequence of int
        Filter columns fed by each plant output and each command.
    u_inputs : sequence of int
        Plant input indices of the commands.

    Returns
    -------
    StateSpace
        States ``[x_plant; x_filter]``, inputs ``w``, outputs ``[r; y]``.
    """
    Ap, Bp, Cp, Dp = plant_ss.A, plant_ss.B, plant_ss.C, plant_ss.D
    Aq, Bq, Cq, Dq = filter_ss.A, filter_ss.B, filter_ss.C, filter_ss.D
    Bqy, Bqu = Bq[:, list(y_cols)], Bq[:, list(u_cols)]
    Dqy, Dqu = Dq[:, list(y_cols)], Dq[:, list(u_cols)]
    Su = np.zeros((len(u_inputs), plant_ss.n_inputs))
    for k, i in enumerate(u_inputs):
        Su[k, i] = 1.0
    n_p, n_q = plant_ss.n_states, filter_ss.n_states
    A = np.block([[Ap, np.zeros((n_p, n_q))], [Bqy @ Cp, Aq]])
    B = np.vstack([Bp, Bqy @ Dp + Bqu @ Su])
    C = np.vstack([np.hstack([Dqy @ Cp, Cq]), np.hstack([Cp, np.zeros((Cp.shape[0], n_q))])])
    D = np.vstack([Dqy @ Dp + Dqu @ Su, Dp])
    return StateSpace(A, B, C, D)
