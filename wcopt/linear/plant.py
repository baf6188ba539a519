"""Plants as data: an LTI system with named input groups and named outputs.

A :class:`Plant` is ``y = G_u u + G_d d + G_f f + G_n n`` with the groups

* ``u``: known commands (the filter sees them),
* ``d``: unknown disturbances (to be decoupled),
* ``f``: faults (to be detected and isolated),
* ``n``: noise (not decoupled; only attenuated).

Build one with :meth:`Plant.from_state_space`, :meth:`Plant.from_transfer` or,
from a python-control system (optional extra ``wcopt[control]``),
:meth:`Plant.from_control`.
The exact transfer matrix (``sympy``) is kept next to the numeric state
space: the fault-signature analysis needs exact zeros.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import sympy as sp

from wcopt.errors import ModelError
from wcopt.linear.lti import StateSpace, rational, s, ss_to_tf, tf_to_ss

__all__ = ["INPUT_GROUPS", "Plant"]

#: The input groups a plant may have, in the order of its input vector.
INPUT_GROUPS = ("u", "d", "f", "n")


def _normalize_inputs(inputs) -> dict:
    """Input names per group, every group present; unknown groups rejected."""
    unknown = set(inputs) - set(INPUT_GROUPS)
    if unknown:
        raise ModelError(f"unknown input groups {sorted(unknown)}; allowed: {list(INPUT_GROUPS)}")
    return {g: tuple(inputs.get(g, ())) for g in INPUT_GROUPS}


def _check_names(kind: str, names: Sequence[str]) -> tuple[str, ...]:
    names = tuple(names)
    for n in names:
        if not isinstance(n, str) or not n.isidentifier():
            raise ModelError(f"{kind} name {n!r} is not a valid identifier")
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise ModelError(f"duplicate {kind} names: {sorted(dup)}")
    return names


def _control_transfer(sys) -> sp.Matrix:
    """Exact transfer matrix of a ``control.TransferFunction``, coefficients as decimals.

    Coefficients go through :func:`wcopt.lti.rational`, so ``1.3`` is ``13/10``.
    Reads ``num_array``/``den_array`` (python-control >= 0.10) or ``num``/``den``.
    """
    num = getattr(sys, "num_array", None)
    den = getattr(sys, "den_array", None)
    if num is None or den is None:
        num, den = sys.num, sys.den

    def poly(coeffs):  # highest power first, as in python-control
        return sum((rational(c) * s**k for k, c in enumerate(reversed(list(coeffs)))), sp.Integer(0))

    return sp.Matrix(sys.noutputs, sys.ninputs, lambda i, j: poly(num[i][j]) / poly(den[i][j]))


def _control_defaults(sys, outputs, name) -> tuple:
    """Output names and label of a python-control system, when not given.

    python-control's generic names (``y[0]``, ``sys[3]``) are replaced by
    ``y1 .. yp`` and ``"plant"``; names set by the user are kept.
    """
    p = sys.noutputs
    if outputs is None:
        labels = list(getattr(sys, "output_labels", None) or [])
        generic = len(labels) != p or labels == [f"y[{i}]" for i in range(p)]
        outputs = [f"y{i + 1}" for i in range(p)] if generic else labels
    if name is None:
        sys_name = getattr(sys, "name", None) or ""
        name = "plant" if not sys_name or re.fullmatch(r"sys\[\d+\]", sys_name) else sys_name
    return outputs, name


@dataclass(frozen=True, slots=True)
class Plant:
    """An LTI plant with named input groups and outputs.

    Parameters
    ----------
    ss : StateSpace
        Realization with inputs ordered ``u, d, f, n`` as in ``inputs``.
    inputs : mapping of str to tuple of str
        Names of the inputs of each group (``u``, ``d``, ``f``, ``n``);
        missing groups are empty.
    outputs : tuple of str
        Names of the measured outputs.
    units : mapping of str to str
        Unit of every input and output, by name (e.g. ``{"u": "mm"}``).
    tf_exact : sympy.Matrix, optional
        Exact transfer matrix, in the same input order as ``ss``. When not
        given it is computed on first use of :attr:`tf` from the
        rationalized state space (:func:`wcopt.lti.ss_to_tf`), so that
        building a plant for simulation costs no symbolic work.
    name : str
        A label for reports.
    """

    ss: StateSpace
    inputs: Mapping[str, tuple[str, ...]]
    outputs: tuple[str, ...]
    units: Mapping[str, str]
    tf_exact: sp.Matrix | None = field(default=None, repr=False, compare=False)
    name: str = "plant"

    def __post_init__(self):
        unknown = set(self.inputs) - set(INPUT_GROUPS)
        if unknown:
            raise ModelError(f"unknown input groups {sorted(unknown)}; allowed: {list(INPUT_GROUPS)}")
        groups = {g: _check_names(f"input ({g})", self.inputs.get(g, ())) for g in INPUT_GROUPS}
        all_in = _check_names("input", [n for g in INPUT_GROUPS for n in groups[g]])
        outs = _check_names("output", self.outputs)
        clash = set(all_in) & set(outs)
        if clash:
            raise ModelError(f"names used both as input and output: {sorted(clash)}")
        if not outs:
            raise ModelError("a plant needs at least one output")
        if self.ss.n_inputs != len(all_in):
            raise ModelError(
                f"state space has {self.ss.n_inputs} inputs but {len(all_in)} input names are given"
            )
        if self.ss.n_outputs != len(outs):
            raise ModelError(
                f"state space has {self.ss.n_outputs} outputs but {len(outs)} output names are given"
            )
        if self.tf_exact is not None and tuple(self.tf_exact.shape) != (len(outs), len(all_in)):
            raise ModelError(f"transfer matrix has shape {self.tf_exact.shape}, expected {(len(outs), len(all_in))}")
        if not groups["f"]:
            raise ModelError("a plant needs at least one fault input (group 'f')")
        object.__setattr__(self, "inputs", groups)
        object.__setattr__(self, "outputs", outs)
        object.__setattr__(self, "units", dict(self.units))

    # ----------------------------------------------------------- factories
    @classmethod
    def from_state_space(cls, A, B, C, D, inputs, outputs, units=None, name="plant") -> "Plant":
        """Build a plant from numeric state-space matrices.

        Parameters
        ----------
        A, B, C, D : array_like
            Matrices; the columns of ``B`` and ``D`` follow the input groups in
            the order ``u, d, f, n``.
        inputs : mapping of str to sequence of str
            Input names per group.
        outputs : sequence of str
            Output names.
        units : mapping of str to str, optional
            Unit per signal name.
        name : str
            Label.

        Returns
        -------
        Plant
        """
        ss = StateSpace(A, B, C, D)
        inputs = _normalize_inputs(inputs)
        n_in = sum(len(v) for v in inputs.values())
        if ss.n_inputs != n_in:
            raise ModelError(f"B has {ss.n_inputs} columns but {n_in} input names are given")
        return cls(ss, inputs, tuple(outputs), dict(units or {}), None, name)

    @classmethod
    def from_transfer(cls, G, inputs, outputs, units=None, name="plant") -> "Plant":
        """Build a plant from an exact transfer matrix.

        Parameters
        ----------
        G : sympy.Matrix or nested list of expressions in :data:`wcopt.lti.s`
            Transfer matrix, columns ordered by input group ``u, d, f, n``.
        inputs, outputs, units, name
            As in :meth:`from_state_space`.

        Returns
        -------
        Plant
            With a minimal realization of ``G`` as its state space.
        """
        try:
            G = sp.Matrix(G).applyfunc(lambda e: sp.cancel(sp.together(sp.nsimplify(e, rational=True))))
        except (TypeError, ValueError, sp.SympifyError) as exc:
            raise ModelError(f"transfer matrix is not valid: {exc}") from None
        for e in G:
            if e.has(sp.nan, sp.zoo, sp.oo, -sp.oo):
                raise ModelError(f"transfer matrix entry {e} is not finite")
            extra = e.free_symbols - {s}
            if extra:
                raise ModelError(f"transfer matrix entry {e} has free symbols {sorted(map(str, extra))}")
        inputs = _normalize_inputs(inputs)
        n_in = sum(len(v) for v in inputs.values())
        if G.shape[1] != n_in or G.shape[0] != len(outputs):
            raise ModelError(
                f"transfer matrix has shape {G.shape}, expected ({len(outputs)}, {n_in}) from the names"
            )
        return cls(tf_to_ss(G), inputs, tuple(outputs), dict(units or {}), G, name)

    @classmethod
    def from_control(cls, sys, inputs, outputs=None, units=None, name=None) -> "Plant":
        """Build a plant from a continuous-time python-control system.

        Parameters
        ----------
        sys : control.StateSpace or control.TransferFunction
            The system, time in s; its inputs ordered by group ``u, d, f, n``
            as in ``inputs``. Must be continuous time (``sys.dt == 0``).
        inputs : mapping of str to sequence of str
            Input names per group; their total count must be ``sys.ninputs``.
        outputs : sequence of str, optional
            Output names. Default: ``sys.output_labels`` when they were set,
            else ``y1 .. yp`` (python-control's generic ``y[i]`` are not
            valid names).
        units : mapping of str to str, optional
            Unit per signal name (e.g. ``{"u": "mm"}``).
        name : str, optional
            Label. Default: ``sys.name`` unless generic (``sys[k]``), else
            ``"plant"``.

        Returns
        -------
        Plant
            For a StateSpace, via :meth:`from_state_space` with ``sys.A, B,
            C, D``; for a TransferFunction, via :meth:`from_transfer` with the
            exact matrix of its coefficients read as decimals (``1.3 -> 13/10``).

        Raises
        ------
        ModelError
            If python-control is not installed, ``sys`` is of another type,
            is discrete time (``dt != 0``, including unspecified ``None``), or
            the number of input names differs from ``sys.ninputs``.
        """
        try:
            import control
        except ImportError:
            raise ModelError("python-control is not installed: pip install 'wcopt[control]'") from None
        if not isinstance(sys, (control.StateSpace, control.TransferFunction)):
            raise ModelError(
                f"expected a control.StateSpace or control.TransferFunction, got {type(sys).__name__}"
            )
        if sys.dt != 0:
            raise ModelError(f"only continuous-time systems (dt=0) are supported, got dt={sys.dt!r}")
        n_in = sum(len(v) for v in _normalize_inputs(inputs).values())
        if n_in != sys.ninputs:
            raise ModelError(f"the system has {sys.ninputs} inputs but {n_in} input names are given")
        outputs, name = _control_defaults(sys, outputs, name)
        kw = dict(inputs=inputs, outputs=outputs, units=units, name=name)
        if isinstance(sys, control.StateSpace):
            return cls.from_state_space(sys.A, sys.B, sys.C, sys.D, **kw)
        return cls.from_transfer(_control_transfer(sys), **kw)

    # ----------------------------------------------------------- accessors
    @property
    def tf(self) -> sp.Matrix:
        """Exact transfer matrix (computed once, then cached)."""
        if self.tf_exact is None:
            object.__setattr__(self, "tf_exact", ss_to_tf(self.ss))
        return self.tf_exact

    @property
    def input_names(self) -> tuple[str, ...]:
        """All input names in state-space order (``u, d, f, n``)."""
        return tuple(n for g in INPUT_GROUPS for n in self.inputs[g])

    def indices(self, group: str) -> list[int]:
        """Column indices of an input group in ``ss.B`` / ``tf``."""
        start = 0
        for g in INPUT_GROUPS:
            if g == group:
                return list(range(start, start + len(self.inputs[g])))
            start += len(self.inputs[g])
        raise ModelError(f"unknown input group {group!r}")

    def tf_of(self, group: str) -> sp.Matrix:
        """Exact transfer matrix from one input group to the outputs."""
        idx = self.indices(group)
        return self.tf.extract(list(range(self.tf.shape[0])), idx) if idx else sp.zeros(self.tf.shape[0], 0)

    def ss_of(self, group: str) -> StateSpace:
        """State space from one input group to the outputs."""
        return self.ss.select(inputs=self.indices(group))

    def fault_index(self, name: str) -> int:
        """Position of a fault in the fault group, with a clear error."""
        if name not in self.inputs["f"]:
            raise ModelError(f"the model has no fault named {name!r}; its faults are {list(self.inputs['f'])}")
        return self.inputs["f"].index(name)
