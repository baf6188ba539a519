"""Campaign -> scenario families with continuous variables and stable ids.

A *family* fixes the discrete factors (command kind, fault input and kind,
sign); its continuous factors (parameter scales, amplitudes, onsets,
widths) are the variables that the search samples and refines. A family
maps a point ``x`` (one value per variable) to a :class:`Scenario`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from .errors import SpecError
from .model import LinearModel
from .simulate import Command, Fault, Scenario
from .spec import Campaign, Range

__all__ = ["Variable", "Family", "expand_families", "designed_matrix"]


@dataclass(frozen=True, slots=True)
class Variable:
    """One factor of a family: its name and its range (unit of the field)."""

    name: str
    range: Range


@dataclass(frozen=True, slots=True)
class Family:
    """A set of scenarios sharing their discrete factors.

    Attributes
    ----------
    id : str
        Stable identifier, e.g. ``"cmd0:step/f0:fs1:bias:+"``.
    command_kind : str
        Command shape.
    fault : str
        Fault input name, or ``""`` for the fault-free family.
    fault_kind : str
        Fault shape (``""`` when fault-free).
    sign : int
        Sign of the fault amplitude (+1 or -1).
    variables : tuple of Variable
        Factors, in the order of ``x``.
    time_constant_s, limit : float
        Fixed fault settings (drift time constant [s], ramp cap).
    noise_seed : int
        Noise seed (common random numbers).
    noise_scale : float
        Noise multiplier.
    """

    id: str
    command_kind: str
    fault: str
    fault_kind: str
    sign: int
    variables: tuple
    time_constant_s: float
    limit: float
    noise_seed: int
    noise_scale: float

    def grid(self) -> np.ndarray:
        """Dense sample of the family, shape (n_points, n_variables)."""
        axes = [v.range.grid() for v in self.variables]
        if not axes:
            return np.zeros((1, 0))
        return np.array(list(itertools.product(*axes)), dtype=float).reshape(-1, len(axes))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds of every variable, shape (n_variables,) each."""
        return (np.array([v.range.min for v in self.variables]),
                np.array([v.range.max for v in self.variables]))

    def continuous(self) -> np.ndarray:
        """Mask of the variables that refinement may move, shape (n_variables,)."""
        return np.array([v.range.continuous for v in self.variables], dtype=bool)

    def scenario(self, x) -> Scenario:
        """The scenario at point ``x`` (one value per variable)."""
        vals = {v.name: float(xi) for v, xi in zip(self.variables, x)}
        scales = tuple(sorted((k[len("scale."):], v) for k, v in vals.items() if k.startswith("scale.")))
        cmd = Command(self.command_kind, vals.get("command.amplitude", 0.0),
                      vals.get("command.onset_s", 0.0), vals.get("command.width_s", 1.0))
        faults = ()
        if self.fault:
            faults = (Fault(self.fault, self.fault_kind, self.sign * vals["fault.amplitude"],
                            vals["fault.onset_s"], time_constant_s=self.time_constant_s, limit=self.limit),)
        return Scenario(scales, cmd, faults, self.noise_seed, self.noise_scale)


def designed_matrix(campaign: Campaign, model: LinearModel, n_residuals: int, n_faults: int) -> np.ndarray:
    """The campaign's S-bar (or the model's), checked against the model's shape."""
    S = np.array(campaign.designed_matrix if campaign.designed_matrix is not None else model.designed, dtype=int)
    if S.shape != (n_residuals, n_faults):
        raise SpecError(f"designed_matrix: shape {S.shape} does not match the model's "
                        f"{n_residuals} residuals x {n_faults} faults")
    return S


def expand_families(campaign: Campaign, model: LinearModel, fault_names) -> list[Family]:
    """All scenario families of a campaign: fault-free ones first, then faulty.

    Raises
    ------
    SpecError
        Naming the field, for a scaled parameter or a fault the model lacks,
        or a detection window that ends after the horizon.
    """
    for k in campaign.uncertainty:
        if k not in model.parameters:
            raise SpecError(f"uncertainty.{k}: the model has no parameter {k!r}; it has {sorted(model.parameters)}")
    for k in campaign.parameters:
        if k not in model.parameters:
            raise SpecError(f"parameters.{k}: the model has no parameter {k!r}; it has {sorted(model.parameters)}")
    scale_vars = [Variable(f"scale.{k}", r) for k, r in sorted(campaign.uncertainty.items())]
    T = campaign.horizon.duration_s
    win = campaign.detection_window
    families = []
    for ic, cmd in enumerate(campaign.commands):
        cvars = [] if cmd.kind == "none" else [Variable("command.amplitude", cmd.amplitude),
                                                 Variable("command.onset_s", cmd.onset_s)]
        if cmd.kind == "doublet":
            cvars.append(Variable("command.width_s", cmd.width_s))
        base = dict(command_kind=cmd.kind, time_constant_s=1.0, limit=np.inf,
                    noise_seed=campaign.noise.seed, noise_scale=campaign.noise.scale)
        families.append(Family(id=f"cmd{ic}:{cmd.kind}/fault-free", fault="", fault_kind="", sign=1,
                               variables=tuple(scale_vars + cvars), **base))
        for jf, flt in enumerate(campaign.faults):
            if flt.name not in fault_names:
                raise SpecError(f"faults.{jf}.name: the model has no fault named {flt.name!r}; "
                                f"its faults are {list(fault_names)}")
            if flt.onset_s.max + win.delay_s >= T:
                raise SpecError(f"faults.{jf}.onset_s: onset {flt.onset_s.max} s plus detection delay "
                                f"{win.delay_s} s is past the horizon {T} s")
            fvars = [Variable("fault.amplitude", flt.amplitude), Variable("fault.onset_s", flt.onset_s)]
            for sign in flt.signs:
                families.append(Family(
                    id=f"cmd{ic}:{cmd.kind}/f{jf}:{flt.name}:{flt.kind}:{'+' if sign > 0 else '-'}",
                    fault=flt.name, fault_kind=flt.kind, sign=int(sign),
                    variables=tuple(scale_vars + cvars + fvars),
                    **{**base, "time_constant_s": flt.time_constant_s, "limit": flt.limit}))
    return families
