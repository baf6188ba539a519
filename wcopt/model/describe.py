"""What a model declares, in one typed description (``wcopt describe``).

:func:`describe_model` reads a model of the contract (linear or nonlinear)
and returns a :class:`ModelDescription`: its parameters with units, nominal
values and bounds; its operating-point fields and choices; its manoeuvre and
fault kinds with their parameters (a nominal of nan is "required": the
campaign must give it); the faults (S-bar columns), the residuals with their
units and reference thresholds, S-bar, the sample time, the measured signals,
the noise channels, and for a linear model whether the L1 proof applies: the
proof's own check (:func:`wcopt.linear.l1bound.multi_affine_reason`) of
whether the plant's matrices are multi-affine in its parameters.
:meth:`ModelDescription.to_text` is what the terminal shows,
:meth:`ModelDescription.to_dict` the JSON form.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from wcopt.linear.adapter import LinearAdapter
from wcopt.model.contract import Declaration, Parameter

__all__ = ["ParameterInfo", "KindInfo", "FaultInfo", "ResidualInfo", "ProofInfo", "ModelDescription",
           "describe_model", "SBAR_LEGEND"]

#: What the entries of S-bar mean.
SBAR_LEGEND = ("1 = must fire (steady-state response), 0 = must not fire, "
               "-1 = don't care (neither: a transient-only response)")

#: The relative half-width of the box, around the nominal, that the affinity check uses for a parameter
#: with an infinite bound [-].
_UNBOUNDED_SPAN = 0.5


@dataclass(frozen=True, slots=True)
class ParameterInfo:
    """A declared parameter.

    Attributes
    ----------
    name : str
        Name in campaign files.
    unit : str
        Its unit.
    nominal : float
        Value when the campaign does not set it (nan: required).
    lower, upper : float
        Admissible bounds (inclusive; may be infinite).
    description : str
        One line.
    """

    name: str
    unit: str
    nominal: float
    lower: float
    upper: float
    description: str

    @property
    def required(self) -> bool:
        """The campaign must give a value (the nominal is nan)."""
        return math.isnan(self.nominal)

    @classmethod
    def of(cls, p: Parameter) -> "ParameterInfo":
        """From a declared :class:`~wcopt.model.contract.Parameter`."""
        return cls(p.name, p.unit, float(p.nominal), float(p.lower), float(p.upper), p.description)

    def to_dict(self) -> dict:
        """JSON form: nominal None when required, bounds as floats (``"inf"`` in strict JSON)."""
        return {"name": self.name, "unit": self.unit, "nominal": None if self.required else self.nominal,
                "required": self.required, "lower": self.lower, "upper": self.upper,
                "description": self.description}

    def cells(self) -> tuple[str, str, str, str, str]:
        """Name, unit, nominal (or "required"), bounds and description, as the table shows them."""
        nominal = "required" if self.required else f"{self.nominal:g}"
        return self.name, self.unit or "-", nominal, _bounds(self.lower, self.upper), self.description


@dataclass(frozen=True, slots=True)
class KindInfo:
    """A manoeuvre or fault kind and its parameters.

    Attributes
    ----------
    name : str
        Name in campaign files (``kind:``).
    description : str
        One line.
    parameters : tuple of ParameterInfo
        Its parameters.
    """

    name: str
    description: str
    parameters: tuple

    def to_dict(self) -> dict:
        """JSON form."""
        return {"name": self.name, "description": self.description,
                "parameters": [p.to_dict() for p in self.parameters]}


@dataclass(frozen=True, slots=True)
class FaultInfo:
    """A fault: one column of S-bar.

    Attributes
    ----------
    name : str
        Column name.
    unit : str
        Unit of its size.
    enters : str
        Where it acts, in words.
    kinds : tuple of str
        The fault kinds it may take.
    """

    name: str
    unit: str
    enters: str
    kinds: tuple

    def to_dict(self) -> dict:
        """JSON form."""
        return {"name": self.name, "unit": self.unit, "enters": self.enters, "kinds": list(self.kinds)}


@dataclass(frozen=True, slots=True)
class ResidualInfo:
    """A residual.

    Attributes
    ----------
    name : str
        Its name.
    unit : str
        Unit of r and theta.
    threshold : float
        The model's reference J_th, in ``unit``.
    """

    name: str
    unit: str
    threshold: float

    def to_dict(self) -> dict:
        """JSON form."""
        return {"name": self.name, "unit": self.unit, "threshold": self.threshold}


@dataclass(frozen=True, slots=True)
class ProofInfo:
    """Whether the L1 proof (linear models) applies to a model's parameters.

    Attributes
    ----------
    affine : tuple of str
        Parameters in which the connected plant and bank matrices are affine
        (each alone, over its box).
    not_affine : tuple of (str, str)
        The others, each with the check's reason.
    joint : str
        The check over the joint box of ``affine``: "" when multi-affine in
        all of them at once, else why not.
    box : tuple of (str, float, float)
        The box checked: each parameter's bounds, or nominal +-50 % where a
        bound is infinite.
    """

    affine: tuple
    not_affine: tuple
    joint: str
    box: tuple

    @property
    def applies(self) -> bool:
        """The proof applies to a campaign that searches any of the parameters."""
        return not self.not_affine and not self.joint

    def to_dict(self) -> dict:
        """JSON form."""
        return {"applies": self.applies, "multi_affine_in": list(self.affine),
                "not_multi_affine_in": {n: why for n, why in self.not_affine}, "joint": self.joint,
                "box": {n: [lo, hi] for n, lo, hi in self.box}}

    def summary(self) -> str:
        """One line for the terminal."""
        if self.applies:
            return (f"applies: the plant's matrices are multi-affine in {', '.join(self.affine) or '(no parameter)'} "
                    f"over their bounds")
        text = []
        if self.not_affine:
            text.append(f"not multi-affine in {', '.join(n for n, _ in self.not_affine)} (a campaign that "
                        f"searches one of them is not proven)")
        if self.affine and not self.joint:
            text.append(f"multi-affine in {', '.join(self.affine)} (searched alone or together: proven)")
        elif self.joint:
            text.append(f"{', '.join(self.affine)} together: {self.joint}")
        return "; ".join(text)


@dataclass(frozen=True, slots=True)
class ModelDescription:
    """Everything a model declares, for the newcomer (``wcopt describe``).

    Attributes
    ----------
    name : str
        The model's label.
    source : str
        Where it was loaded from (``path.py:function``), or "".
    linear : bool
        A :class:`~wcopt.linear.model.LinearModel` (else nonlinear).
    frame_s : float
        Sample time of the residuals [s].
    parameters : tuple of ParameterInfo
        Uncertain parameters (campaign ``parameters:``).
    operating_point : tuple of ParameterInfo or None
        Operating-point fields (None: the model has no operating point).
    choices : tuple of (str, tuple of str)
        Named operating-point options and their values (the first the default).
    maneuvers, fault_kinds : tuple of KindInfo
        Manoeuvre and fault kinds.
    faults : tuple of FaultInfo
        S-bar columns, in order.
    residuals : tuple of ResidualInfo
        S-bar rows, in order.
    designed : tuple of tuple of int
        S-bar, shape (n_residuals, n_faults).
    measured : tuple of (str, str)
        Measured signals and their units (for adaptive thresholds).
    noise : tuple of (str, float)
        Noise channels, with the standard deviation where the model states
        it (nan: the model scales it itself).
    proof : ProofInfo or None
        Linear models: whether the L1 proof applies. None: nonlinear.
    rest_note : str
        Why the model's rest is not a zero residual, if it says so.
    """

    name: str
    source: str
    linear: bool
    frame_s: float
    parameters: tuple
    operating_point: tuple | None
    choices: tuple
    maneuvers: tuple
    fault_kinds: tuple
    faults: tuple
    residuals: tuple
    designed: tuple
    measured: tuple
    noise: tuple
    proof: ProofInfo | None
    rest_note: str

    def to_dict(self) -> dict:
        """JSON form (strict JSON writes infinite bounds as ``"inf"``).

        Returns
        -------
        dict
            Every field, nested objects as dicts; ``designed`` as rows with
            the legend next to it.
        """
        return {
            "name": self.name, "source": self.source, "kind": "linear" if self.linear else "nonlinear",
            "frame_s": self.frame_s, "parameters": [p.to_dict() for p in self.parameters],
            "operating_point": None if self.operating_point is None else {
                "fields": [p.to_dict() for p in self.operating_point],
                "choices": {k: list(v) for k, v in self.choices}},
            "maneuvers": [k.to_dict() for k in self.maneuvers],
            "fault_kinds": [k.to_dict() for k in self.fault_kinds],
            "faults": [f.to_dict() for f in self.faults], "residuals": [r.to_dict() for r in self.residuals],
            "designed": {"residuals": [r.name for r in self.residuals], "faults": [f.name for f in self.faults],
                         "rows": [list(row) for row in self.designed], "legend": SBAR_LEGEND},
            "measured": [{"name": n, "unit": u} for n, u in self.measured],
            "noise": [{"name": n, "std": None if math.isnan(s) else s} for n, s in self.noise],
            "proof": None if self.proof is None else self.proof.to_dict(), "rest_note": self.rest_note,
        }

    def to_text(self) -> str:
        """The description as the terminal shows it.

        Returns
        -------
        str
            Sections: the header, parameters, operating point, manoeuvres,
            fault kinds, faults, residuals, S-bar with its legend, measured
            signals and noise.
        """
        kind = "linear" if self.linear else "nonlinear"
        out = [f"model {self.name}" + (f" ({self.source})" if self.source else "") + f": {kind}, "
               f"sample time {self.frame_s:g} s"]
        if self.proof is not None:
            out.append(f"L1 proof: {self.proof.summary()}")
        else:
            out.append("L1 proof: none (nonlinear: the bounds are found by search, with evidence)")
        if self.rest_note:
            out.append(f"at rest: {self.rest_note}")
        out += ["", "parameters (campaign `parameters:`, a number or {min, max}):"]
        out += _table(self.parameters, "  ", header=True) if self.parameters else ["  none"]
        out += _operating_point_lines(self.operating_point, self.choices)
        out += _kind_lines("maneuvers (campaign `maneuvers:`, kind and its parameters):", self.maneuvers)
        out += _kind_lines("fault kinds (campaign `faults:`, kind and its parameters; \"required\": the "
                           "campaign must give it):", self.fault_kinds)
        out += ["", "faults (S-bar columns, campaign `fault:`):"]
        out += [f"  {f.name:10} {f.unit or '-':8} {f.enters}; kinds: {', '.join(f.kinds)}" for f in self.faults]
        out += ["", "residuals (S-bar rows):"]
        out += [f"  {r.name:10} {r.unit or '-':8} reference J_th {r.threshold:g}" for r in self.residuals]
        out += ["", f"S-bar ({SBAR_LEGEND}):"] + _matrix_lines(self.residuals, self.faults, self.designed)
        out += ["", "measured signals: " + (", ".join(f"{n} [{u}]" for n, u in self.measured) or "none")]
        out.append("noise: " + (", ".join(n if math.isnan(s) else f"{n} (std {s:g})" for n, s in self.noise)
                                or "none") + "; campaign `noise: scale` multiplies it")
        return "\n".join(out)


def describe_model(model, source: str = "") -> ModelDescription:
    """The :class:`ModelDescription` of a model of the contract.

    Parameters
    ----------
    model : wcopt.model.base.Model
        A loaded model (:func:`wcopt.model.loader.load_model`): a
        :class:`~wcopt.linear.adapter.LinearAdapter` or a
        :class:`~wcopt.kernel.nonlinear.NonlinearModel`.
    source : str
        Where it came from, for the header (e.g. ``models/ema.py:build``).

    Returns
    -------
    ModelDescription
        What it declares; for a linear model, with the proof's check.

    Examples
    --------
    >>> import wcopt
    >>> d = describe_model(wcopt.load_model("models/paper_linear.py"))
    >>> d.linear, [f.name for f in d.faults], d.proof.applies
    (True, ['fs1', 'fs2', 'fs3', 'fa'], True)
    """
    decl: Declaration = model.declaration
    linear = model.linear if isinstance(model, LinearAdapter) else None
    note = linear.rest_note if linear is not None else getattr(model, "rest_note", "")
    op = decl.operating_point
    return ModelDescription(
        name=str(model.name), source=source, linear=linear is not None, frame_s=float(model.frame_s),
        parameters=tuple(ParameterInfo.of(p) for p in decl.parameters),
        operating_point=None if op is None else tuple(ParameterInfo.of(p) for p in op.fields),
        choices=() if op is None else tuple((str(k), tuple(str(v) for v in vs)) for k, vs in op.choices),
        maneuvers=tuple(_kind(k) for k in decl.maneuvers), fault_kinds=tuple(_kind(k) for k in decl.fault_kinds),
        faults=tuple(FaultInfo(f.name, f.unit, f.enters, tuple(f.kinds)) for f in decl.faults),
        residuals=tuple(ResidualInfo(n, u, float(t)) for n, u, t in
                        zip(model.residuals, model.residual_units, model.thresholds)),
        designed=tuple(tuple(int(x) for x in row) for row in model.designed),
        measured=tuple(zip(getattr(model, "measured", ()) or (), getattr(model, "measured_units", ()) or ())),
        noise=_noise(model), proof=None if linear is None else _proof(model),
        rest_note=str(note or ""))


def _kind(k) -> KindInfo:
    return KindInfo(k.name, k.description, tuple(ParameterInfo.of(p) for p in k.parameters))


def _noise(model) -> tuple:
    """(channel, std) pairs: a linear model's noise inputs and σ, a nonlinear model's channels of e."""
    if not isinstance(model, LinearAdapter):
        return tuple((str(n), math.nan) for n in getattr(model, "noise_names", ()))
    std = dict(model.linear.noise_std)
    return tuple((n, float(std.get(n, 0.0))) for n in model.linear.plant().inputs["n"])


def _box(p: ParameterInfo) -> tuple[float, float]:
    """The parameter's bounds, or nominal +-50 % (+-0.5 at 0) where one is infinite."""
    span = _UNBOUNDED_SPAN * (abs(p.nominal) or 1.0)
    lo = p.lower if math.isfinite(p.lower) else p.nominal - span
    hi = p.upper if math.isfinite(p.upper) else p.nominal + span
    return float(lo), float(hi)


def _proof(model) -> ProofInfo:
    """The proof's multi-affinity check, per parameter and jointly over the affine ones."""
    from wcopt.linear.l1bound import multi_affine_reason
    box = {p.name: _box(ParameterInfo.of(p)) for p in model.declaration.parameters}
    reasons = {n: multi_affine_reason(model, {n: b}) for n, b in box.items()}
    affine = tuple(n for n, why in reasons.items() if not why)
    joint = multi_affine_reason(model, {n: box[n] for n in affine}) if len(affine) > 1 else ""
    return ProofInfo(affine, tuple((n, why) for n, why in reasons.items() if why), joint,
                     tuple((n, lo, hi) for n, (lo, hi) in box.items()))


def _bounds(lo: float, hi: float) -> str:
    """``[lo, hi]``, an infinite end open, the smallest positive float as "(0" (> 0)."""
    if lo == -math.inf and hi == math.inf:
        return "any"
    left = "(-inf" if lo == -math.inf else "(0" if lo == math.ulp(0.0) else f"[{lo:g}"
    right = "inf)" if hi == math.inf else f"{hi:g}]"
    return f"{left}, {right}"


def _operating_point_lines(fields, choices) -> list:
    if fields is None:
        return ["", "operating point: none (a campaign gives no `operating_points:`)"]
    out = ["", "operating point (campaign `operating_points:`, cells of these fields):"]
    out += _table(fields, "  ", header=True)
    out += [f"  {k}: one of {', '.join(v)} (default {v[0]})" for k, v in choices if v]
    return out


def _kind_lines(title: str, kinds) -> list:
    out = ["", title]
    widths = _widths([p for k in kinds for p in k.parameters])
    for k in kinds:
        out.append(f"  {k.name}: {k.description}" if k.description else f"  {k.name}")
        out += _table(k.parameters, "    ", widths=widths)
    return out if kinds else out + ["  none"]


def _widths(params) -> tuple:
    """Column widths of name, unit, nominal and bounds over ``params`` (at least the headers')."""
    cells = [p.cells() for p in params] + [("name", "unit", "nominal", "bounds", "")]
    return tuple(max(len(c[i]) for c in cells) for i in range(4))


def _table(params, indent: str, header: bool = False, widths=None) -> list:
    """One aligned line per parameter: name, unit, nominal (right-aligned), bounds, description."""
    w = widths or _widths(params)
    rows = ([("name", "unit", "nominal", "bounds", "description")] if header else []) + [p.cells() for p in params]
    return [f"{indent}{a:{w[0]}}  {b:{w[1]}}  {c:>{w[2]}}  {d:{w[3]}}  {e}".rstrip() for a, b, c, d, e in rows]


def _matrix_lines(residuals, faults, designed) -> list:
    width = max([len(f.name) for f in faults] + [3])
    left = max([len(r.name) for r in residuals] + [1])
    out = ["  " + " " * left + "".join(f" {f.name:>{width}}" for f in faults)]
    out += ["  " + f"{r.name:{left}}" + "".join(f" {v:>{width}d}" for v in row) for r, row in zip(residuals, designed)]
    return out
