"""Campaign -> families and subproblems, checked against what the model declares.

The discrete factors (operating point, each value of a listed set,
manoeuvre family, fault family and sign) make *families*; their continuous
factors (every ``{min, max}``) are the optimizer's variables. For each
family and residual j the designed S-bar decides the side:

* fault-free families, and faults i with S-bar[j, i] = 0: maximize sup theta_j
  (a J^f subproblem);
* faults i with S-bar[j, i] = 1: minimize the smallest theta_j inside the
  detection window (a J^d subproblem);
* S-bar[j, i] = -1: "don't care", no subproblem.

Names come from the model's :class:`~wcopt.contract.Declaration`; a name it
does not declare, or a value outside its declared bounds, is a
:class:`~wcopt.errors.SpecError` naming the campaign field.
"""

from __future__ import annotations

import enum
import itertools
import math
from dataclasses import dataclass

import numpy as np

from wcopt.errors import ModelError, SpecError
from wcopt.budget import check_families

__all__ = ["Side", "Family", "Subproblem", "expand", "designed_matrix", "point_parameters", "onset_parameter",
           "distinct_numbers"]


class Side(str, enum.Enum):
    """The side of a bound a subproblem searches: J^f or J^d.

    A ``str`` enum: a side compares equal to its value and is written as it
    (in subproblem ids, ``subproblems.json``, messages), so files stay as
    they were.

    Attributes
    ----------
    FALSE
        ``"false"``: J^f, the largest sup theta_j over scenarios that must
        not fire r_j (S-bar entry 0, or fault-free).
    DETECT
        ``"detect"``: J^d, the smallest theta_j in the detection window over
        scenarios whose fault r_j must detect (S-bar entry 1).
    """

    FALSE = "false"
    DETECT = "detect"

    def __str__(self) -> str:
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)

    def __hash__(self) -> int:       # as its value's: a side and its text are the same dict key
        return hash(self.value)

    @property
    def entry(self) -> int:
        """The S-bar entry (0 or 1) of the families whose scenarios bound this side."""
        return 0 if self is Side.FALSE else 1

    @property
    def symbol(self) -> str:
        """``"J^f"`` or ``"J^d"``."""
        return "J^f" if self is Side.FALSE else "J^d"

    @classmethod
    def of_entry(cls, entry: int) -> "Side | None":
        """The side an S-bar entry bounds: 0 -> FALSE, 1 -> DETECT, -1 (don't care) -> None."""
        return {0: cls.FALSE, 1: cls.DETECT}.get(int(entry))


@dataclass(frozen=True, slots=True)
class Family:
    """Scenarios sharing their discrete factors.

    Attributes
    ----------
    id : str
        Stable id: operating-point cell, manoeuvre, fault and sign, e.g.
        ``"<cell>/m0:<manoeuvre kind>/f1:<fault>:<fault kind>:-"``.
    column : int
        S-bar column of its fault (-1: fault-free).
    fixed : tuple of (str, float)
        Kernel parameters held fixed, sorted by name.
    variables : tuple of (str, float, float, float)
        (kernel parameter, lower, upper, multiplier) of every continuous
        variable; the kernel value is ``multiplier * x``.
    onset : str
        Kernel parameter of the fault onset ("" when fault-free).
    window_offset_s : tuple of float
        Detection window relative to the fault onset (delay, delay + length) [s].
    labels : tuple of (str, str)
        Each variable as the campaign names it (a parameter ``<name>``, a
        manoeuvre's ``<kind>.<name>``, a fault's ``<fault>.<name>``) and its unit.
    distributions : tuple
        Each variable's distribution for random draws (``wcopt validate``):
        None (uniform over the box) or the campaign's
        :class:`~wcopt.spec.Distribution`.
    """

    id: str
    column: int
    fixed: tuple
    variables: tuple
    onset: str
    window_offset_s: tuple
    labels: tuple = ()
    distributions: tuple = ()

    def describe(self, x) -> str:
        """The family and a point of it in words: ``<cell>, <manoeuvre>, <fault> <kind> (+): <name> <value> <unit>, ...``."""
        head = ", ".join(p.split(":", 1)[-1].replace(":", " ").replace(" +", " (+)").replace(" -", " (-)")
                         for p in self.id.split("/"))
        labels = self.labels or tuple((v[0], "") for v in self.variables)
        vals = ", ".join(f"{name} {float(xi):.4g}{'' if unit in ('', '-') else ' ' + unit}"
                         for (name, unit), xi in zip(labels, x))
        return head + (f": {vals}" if vals else "")

    def parameters(self, x) -> dict:
        """Kernel parameter overrides at a point x."""
        d = dict(self.fixed)
        for (name, _, _, mult), xi in zip(self.variables, x):
            d[name] = mult * float(xi)
        return d

    def entry(self, S, j: int) -> int:
        """S-bar's entry for residual j and this family's fault: 0 must not fire, 1 must, -1 don't care.

        A fault-free family is 0 for every residual.
        """
        return 0 if self.column < 0 else int(S[j, self.column])

    def window(self, params: dict) -> tuple[float, float]:
        """Detection window [s] of a scenario (nan when fault-free)."""
        if self.column < 0:
            return (math.nan, math.nan)
        t0 = params[self.onset]
        return (t0 + self.window_offset_s[0], t0 + self.window_offset_s[1])


@dataclass(frozen=True, slots=True)
class Subproblem:
    """One optimization: a family, a residual and a side.

    Attributes
    ----------
    id : str
        Stable id, ``"<family id>/<residual>:<side>"``.
    family, residual : int
        Indices of the family and of the residual.
    side : Side
        J^f (maximize sup theta_j) or J^d (minimize the window minimum).
    """

    id: str
    family: int
    residual: int
    side: Side


def distinct_numbers(*values: float) -> list[str]:
    """``values`` as short text (``:g``), or exact (``repr``) if two unequal ones would print alike.

    A range just outside a bound must not read as equal to it.

    Parameters
    ----------
    *values : float
        The numbers of one message (e.g. a range and the bounds it leaves).

    Returns
    -------
    list of str
        One text per value, in order.

    Examples
    --------
    >>> distinct_numbers(3.75, 11.25)
    ['3.75', '11.25']
    >>> distinct_numbers(3.7499999999999996, 3.75)
    ['3.7499999999999996', '3.75']
    """
    short = [f"{float(v):g}" for v in values]
    clash = any(a != b and sa == sb for a, sa in zip(values, short) for b, sb in zip(values, short))
    return [repr(float(v)) for v in values] if clash else short


def _outside(where: str, got: tuple, lower: float, upper: float, unit: str) -> SpecError:
    """``where: GOT is outside the model's bounds [lower, upper] unit``, every number distinct."""
    *text, lo, hi = distinct_numbers(*got, lower, upper)
    shown = text[0] if len(text) == 1 else f"[{', '.join(text)}]"
    return SpecError(f"{where}: {shown} is outside the model's bounds [{lo}, {hi}]"
                     + ("" if unit in ("", "-") else f" {unit}"))


def _required(where: str, p) -> SpecError:
    """``where.NAME: required ...``: a parameter without a default (nominal nan) that a campaign omits."""
    return SpecError(f"{where}.{p.name}: required ({p.description or p.name}, in {p.unit or '-'}): the model "
                     f"gives it no default; add {p.name}: VALUE")


#: One way to set a group of parameters: (id label, fixed kernel values, variables).
_Option = tuple


def _assign(values: dict, declared, where: str, sign: float = 1.0, nominal: bool = False,
            prefix: str = "") -> list[_Option]:
    """The options of a group of declared parameters given campaign values (sets branch).

    A variable is ``(kernel name, lower, upper, multiplier, (label, unit), distribution)``;
    :func:`_family` splits it into the family's fields.
    """
    known = {p.name: p for p in declared}
    for name in values:
        if name not in known:
            raise SpecError(f"{where}.{name}: not a parameter the model declares here; it has "
                            f"{', '.join(known) or 'none'}")
    options: list[_Option] = [("", {}, [])]
    for p in declared:
        if p.name not in values:
            if nominal and math.isnan(p.nominal):
                raise _required(where, p)
            if nominal:
                options = [(lab, {**fx, p.target: p.factor * p.nominal * (sign if p.signed else 1.0)}, vs)
                           for lab, fx, vs in options]
            continue
        v = values[p.name]
        if v.min < p.lower or v.max > p.upper:
            raise _outside(f"{where}.{p.name}", (v.min,) if v.is_fixed else (v.min, v.max), p.lower, p.upper,
                           p.unit)
        mult = p.factor * (sign if p.signed else 1.0)
        if v.is_set:
            options = [(f"{lab},{p.name}={x:g}", {**fx, p.target: mult * x}, vs)
                       for lab, fx, vs in options for x in v.values]
        elif v.is_fixed:
            options = [(lab, {**fx, p.target: mult * v.min}, vs) for lab, fx, vs in options]
        else:
            var = (p.target, v.min, v.max, mult, (prefix + p.name, p.unit), v.distribution)
            options = [(lab, fx, vs + [var]) for lab, fx, vs in options]
    return options


def _cells(cells, decl) -> list[_Option]:
    """Operating points as (name, trimmed kernel parameters, no variables)."""
    if not cells:
        return [("", {}, [])]
    op = decl.operating_point
    if op is None:
        raise SpecError("operating_points: the model has no operating point")
    out: list[_Option] = []
    for i, cell in enumerate(cells):
        where = f"operating_points.{i}"
        kw = {p.name: p.nominal for p in op.fields}
        kw.update({name: allowed[0] for name, allowed in op.choices})
        choices = dict(op.choices)
        for name, v in cell.values.items():
            p = next((f for f in op.fields if f.name == name), None)
            if name in choices:
                if v not in choices[name]:
                    raise SpecError(f"{where}.{name}: {v!r} is not one of {', '.join(choices[name])}")
            elif p is None:
                raise SpecError(f"{where}.{name}: not an operating-point field of the model; it has "
                                f"{', '.join([f.name for f in op.fields] + list(choices))}")
            elif isinstance(v, str):
                raise SpecError(f"{where}.{name}: expected a number in {p.unit}, got {v!r}")
            elif not p.lower <= v <= p.upper:
                raise _outside(f"{where}.{name}", (v,), p.lower, p.upper, p.unit)
            kw[name] = v
        try:
            trimmed = {k: float(x) for k, x in dict(op.trim(**kw)).items()}
        except (ValueError, ArithmeticError, SpecError, ModelError) as exc:
            raise SpecError(f"{where}: cell {cell.name!r}: {exc}") from None
        out.append((cell.name, trimmed, []))
    return out


def designed_matrix(campaign, model) -> np.ndarray:
    """The campaign's S-bar (or the model's), checked against the model's shape."""
    S = np.array(campaign.designed_matrix if campaign.designed_matrix is not None else model.designed, dtype=int)
    adaptive = getattr(model, "adaptive", ())
    if adaptive and campaign.designed_matrix is not None and S.shape[0] == len(model.base_residuals):
        S = np.array([S[slot.residual] for slot in adaptive], dtype=int).reshape(len(adaptive), -1)  # its residual's
    if S.shape != (len(model.residuals), len(model.faults)):
        raise SpecError(f"designed_matrix: shape {S.shape}, expected ({len(model.residuals)}, {len(model.faults)})")
    return S


def _fault_kind(decl, flt, where: str):
    """(fault input, fault kind) of a fault family, checked against the declaration."""
    fault = decl.fault(flt.fault)
    if fault is None:
        raise SpecError(f"{where}.fault: the model has no fault {flt.fault!r}; it has "
                        f"{', '.join(f.name for f in decl.faults)}")
    kind = decl.fault_kind(flt.kind)
    if kind is None or flt.kind not in fault.kinds:
        raise SpecError(f"{where}.kind: {flt.fault} ({fault.enters}) takes kinds {', '.join(fault.kinds)}, "
                        f"not {flt.kind!r}")
    return fault, kind


def _fault_options(campaign, decl, jf: int, flt) -> list[tuple]:
    """(column, label, sign, onset kernel name, options) for each sign of one fault family."""
    where = f"faults.{jf}"
    fault, kind = _fault_kind(decl, flt, where)
    onset = next(p for p in kind.parameters if p.name == "onset_s")
    latest = flt.values["onset_s"].max if "onset_s" in flt.values else onset.nominal
    if math.isnan(latest):
        raise _required(where, onset)
    if latest + campaign.detection_window.delay_s >= campaign.duration_s:
        raise SpecError(f"{where}.onset_s: onset {latest} s plus detection delay {campaign.detection_window.delay_s}"
                        f" s is past the horizon {campaign.duration_s} s (infeasible detection window)")
    column = [f.name for f in decl.faults].index(flt.fault)
    out = []
    for sign in flt.signs:
        opts = _assign(flt.values, kind.parameters, where, float(sign), nominal=True, prefix=f"{flt.fault}.")
        opts = [(lab, {**dict(fault.fixed), **dict(kind.fixed), **fx}, vs) for lab, fx, vs in opts]
        out.append((column, f"f{jf}:{flt.fault}:{flt.kind}", "+" if sign > 0 else "-", onset.target, opts))
    return out


def _maneuver_kind(decl, mv, where: str):
    kind = decl.maneuver(mv.kind)
    if kind is None:
        raise SpecError(f"{where}.kind: the model has no manoeuvre {mv.kind!r}; it has "
                        f"{', '.join(k.name for k in decl.maneuvers) or 'none'}")
    return kind


def _maneuver_options(campaign, decl) -> list[tuple[str, list[_Option]]]:
    """(label, options) of each manoeuvre family; none given: the model's defaults."""
    if not campaign.maneuvers:
        return [("m0:default", [("", {}, [])])]
    out = []
    for im, mv in enumerate(campaign.maneuvers):
        kind = _maneuver_kind(decl, mv, f"maneuvers.{im}")
        opts = _assign(mv.values, kind.parameters, f"maneuvers.{im}", nominal=True, prefix=f"{mv.kind}.")
        out.append((f"m{im}:{mv.kind}", [(lab, {**dict(kind.fixed), **fx}, vs) for lab, fx, vs in opts]))
    return out


def _families(campaign, model) -> list[Family]:
    decl = model.declaration
    ev = campaign.evaluation
    base = {"alpha": ev.alpha, "beta": ev.beta, "gamma": ev.gamma, "noise_scale": campaign.noise.scale}
    win = campaign.detection_window
    offs = (win.delay_s, win.delay_s + win.length_s)
    params = _assign(campaign.parameters, decl.parameters, "parameters")
    maneuvers = _maneuver_options(campaign, decl)
    faults = [fo for jf, flt in enumerate(campaign.faults) for fo in _fault_options(campaign, decl, jf, flt)]
    cells = _cells(campaign.operating_points, decl)
    check_families(len(cells) * len(params) * sum(len(mopts) for _, mopts in maneuvers)
                   * (1 + sum(len(fo[4]) for fo in faults)))      # before enumerating them
    families = []

    def name(*parts):
        return "/".join(p.lstrip(",") for p in parts if p)

    for (cell, cfix, _), (plab, pfix, pvars) in itertools.product(cells, params):
        for mlab, mopts in maneuvers:
            for mset, mfix, mvars in mopts:
                fixed = {**cfix, **base, **pfix, **mfix}
                head = (cell, plab, mlab + mset)
                families.append(_family(name(*head, "fault-free"), -1, fixed, pvars + mvars, "", offs))
                for column, flab, sign, onset, fopts in faults:
                    for fset, ffix, fvars in fopts:
                        families.append(_family(name(*head, f"{flab}{fset}:{sign}"), column, {**fixed, **ffix},
                                                pvars + mvars + fvars, onset, offs))
    return families


def _family(fid: str, column: int, fixed: dict, variables: list, onset: str, offsets: tuple) -> Family:
    """A :class:`Family` from :func:`_assign`'s variables."""
    return Family(fid, column, tuple(sorted(fixed.items())), tuple(v[:4] for v in variables), onset, offsets,
                  tuple(v[4] for v in variables), tuple(v[5] for v in variables))


def expand(campaign, model) -> tuple[list[Family], list[Subproblem], np.ndarray]:
    """Families and subproblems of a campaign, and the designed S-bar used.

    Parameters
    ----------
    campaign : wcopt.spec.Campaign
        The validated campaign.
    model : a model of the contract (:mod:`wcopt.contract`)
        What the campaign is checked against.

    Returns
    -------
    families : list of Family
    subproblems : list of Subproblem
    S : ndarray of int, shape (n_residuals, n_faults)

    Raises
    ------
    SpecError
        ``field.path: message`` for a name or value the model does not declare.
    """
    S = designed_matrix(campaign, model)
    families = _families(campaign, model)
    subs = []
    for i, fam in enumerate(families):
        for j, res in enumerate(model.residuals):
            side = Side.of_entry(fam.entry(S, j))
            if side is not None:
                subs.append(Subproblem(f"{fam.id}/{res}:{side.value}", i, j, side))
    return families, subs, S


def point_parameters(model, parameters=None, maneuver=None, fault=None, operating_point=None,
                     sign: float = 1.0) -> dict:
    """Kernel overrides of one scenario given as a campaign would name it (all values fixed).

    Parameters
    ----------
    model : a model of the contract
        What the names are checked against.
    parameters : mapping of str to Value, optional
        Declared uncertain parameters.
    maneuver : wcopt.spec.Maneuver, optional
        A manoeuvre kind and its parameter values.
    fault : wcopt.spec.FaultFamily, optional
        A fault, its kind and parameter values.
    operating_point : wcopt.spec.OperatingPointCell, optional
        Operating-point fields.
    sign : float
        Sign of the fault's signed parameters.

    Returns
    -------
    dict of str to float
    """
    decl = model.declaration
    out = dict(_cells((operating_point,) if operating_point else (), decl)[0][1])
    #: (campaign values, declared parameters, field name, nominal, fixed kernel values)
    groups: list[tuple[dict, tuple, str, bool, dict]] = [(parameters or {}, decl.parameters, "parameters", False, {})]
    if maneuver is not None:
        kind = _maneuver_kind(decl, maneuver, "maneuver")
        groups.append((maneuver.values, kind.parameters, "maneuver", True, dict(kind.fixed)))
    if fault is not None:
        finput, kind = _fault_kind(decl, fault, "fault")
        groups.append((fault.values, kind.parameters, "fault", True, {**dict(finput.fixed), **dict(kind.fixed)}))
    for values, declared, where, nominal, fixed in groups:
        for name, v in values.items():
            if not v.is_fixed:
                raise SpecError(f"{where}.{name}: one scenario needs one value, not a range or a set")
        out.update(fixed)
        out.update(_assign(values, declared, where, sign, nominal)[0][1])
    return out


def onset_parameter(model, fault) -> str:
    """Kernel parameter of a fault family's onset."""
    _, kind = _fault_kind(model.declaration, fault, "fault")
    return next(p.target for p in kind.parameters if p.name == "onset_s")
