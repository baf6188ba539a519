"""A nonlinear model with adapted residuals: ``theta_j - c theta_rho`` as more columns.

An adaptive threshold ``J_th,j(t) = J_0 + c theta_rho(t)`` fires where
``theta_j(t) - c theta_rho(t) >= J_0``: a constant threshold on the column
``theta_j - c theta_rho``. :func:`adapted` returns the model whose
residuals are these columns, one per :class:`Adaptation` (named
``"r1~u_mm"``), the gain held by a kernel parameter whose default is ``c``
(:data:`wcopt.kernel.evaluation.ADAPTIVE_PREFIX`). Their S-bar rows,
reference thresholds and units are the residual's: the engine (search,
confirmation, evidence, witnesses, validation) then treats an adapted
model as any other.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from wcopt.errors import SpecError
from wcopt.kernel.evaluation import ADAPTIVE_PREFIX, AdaptiveSlot

__all__ = ["Adaptation", "adapted", "adapt_for", "check_adaptive", "column_name"]


@dataclass(frozen=True, slots=True)
class Adaptation:
    """One adapted residual asked of a model.

    Attributes
    ----------
    residual : str
        The model's residual ``r_j``.
    signal : str
        The measured signal ``rho`` (one of the model's ``measured``).
    c : float
        Gain >= 0 [residual unit / signal unit].
    name : str
        The column's residual name (default :func:`column_name`).
    """

    residual: str
    signal: str
    c: float
    name: str = ""

    def column(self) -> str:
        """The adapted residual's name."""
        return self.name or column_name(self.residual, self.signal)


def column_name(residual: str, signal: str) -> str:
    """``"r1~u_mm"``: the name of residual ``r1`` adapted on signal ``u_mm``."""
    return f"{residual}~{signal}"


def _check(model, adaptations) -> None:
    """One line for a model without measured signals, an unknown name or a bad gain."""
    measured = tuple(getattr(model, "measured", ()))
    if not measured:
        raise SpecError(f"model {model.name!r} declares no measured signals: an adaptive threshold needs one "
                        "(a nonlinear model's `measured=` names and the 4th output m of sample)")
    for a in adaptations:
        if a.residual not in model.residuals:
            raise SpecError(f"adaptive: {a.residual!r} is not a residual of model {model.name!r} "
                            f"(it has {', '.join(model.residuals)})")
        if a.signal not in measured:
            raise SpecError(f"adaptive: {a.signal!r} is not a measured signal of model {model.name!r} "
                            f"(it declares {', '.join(measured)})")
        if not (math.isfinite(a.c) and a.c >= 0):
            raise SpecError(f"adaptive: the gain c of {a.column()} must be finite and >= 0 (got {a.c!r})")
    names = [a.column() for a in adaptations]
    if len(set(names)) != len(names):
        raise SpecError(f"adaptive: column names must be new and distinct (got {', '.join(names)})")


def adapted(model, adaptations):
    """The model with one adapted residual per adaptation, after its own.

    Parameters
    ----------
    model : NonlinearModel
        A model of the contract with measured signals, not adapted yet.
    adaptations : sequence of Adaptation
        What to add.

    Returns
    -------
    NonlinearModel
        A copy whose ``residuals`` are the adapted columns (with their
        ``residual_units``, ``thresholds`` and ``designed`` rows: the
        residual's), one gain parameter per column
        (``adapt_c_0``, ... with the gains as defaults and units
        ``residual unit / signal unit``) and :attr:`adaptive` set.

    Raises
    ------
    SpecError
        A model without measured signals, an unknown residual or signal, a
        negative or non-finite gain, a name used twice.
    """
    adaptations = tuple(adaptations)
    if getattr(model, "adaptive", ()):
        raise SpecError(f"model {model.name!r} is adapted already")
    _check(model, adaptations)
    if not adaptations:
        return model
    measured, units = tuple(model.measured), tuple(model.measured_units)
    names, defaults, punits = list(model.param_names), dict(model.param_defaults), dict(model.param_units)
    slots, rows, thr, runits = [], [], [], []
    for k, a in enumerate(adaptations):
        j, i = model.residuals.index(a.residual), measured.index(a.signal)
        param = f"{ADAPTIVE_PREFIX}{k}"
        names.append(param)
        defaults[param] = float(a.c)
        punits[param] = f"{model.residual_units[j]}/{units[i]}"
        slots.append(AdaptiveSlot(j, i, param))
        rows.append(tuple(model.designed[j]))
        thr.append(model.thresholds[j])
        runits.append(model.residual_units[j])
    return dataclasses.replace(
        model, residuals=tuple(a.column() for a in adaptations), residual_units=tuple(runits),
        thresholds=tuple(thr), designed=tuple(rows), param_names=tuple(names), param_defaults=defaults,
        param_units=punits, adaptive=tuple(slots), base_residuals=tuple(model.residuals),
        rest_tolerance=None)


def check_adaptive(campaign, model) -> None:
    """Refuse, before anything runs, an ``adaptive`` section that names what the model does not declare.

    Raises
    ------
    SpecError
        ``adaptive.signals.N: ...`` or ``adaptive.residuals.N: ...`` (the
        campaign's loader adds the file and line).
    """
    spec = getattr(campaign, "adaptive", None)
    if spec is None:
        return
    measured = tuple(getattr(model, "measured", ()))
    for n, s in enumerate(spec.signals):
        if s not in measured:
            raise SpecError(f"adaptive.signals.{n}: {s!r} is not a measured signal of model {model.name!r} "
                            + (f"(it declares {', '.join(measured)})" if measured else
                               "(it declares none: a nonlinear model's `measured=` names and the 4th output m "
                               "of sample; linear models have none yet)"))
    base = getattr(model, "base_residuals", ()) or model.residuals
    for n, r in enumerate(spec.residuals):
        if r not in base:
            raise SpecError(f"adaptive.residuals.{n}: {r!r} is not a residual of model {model.name!r} "
                            f"(it has {', '.join(base)})")
    if len(set(spec.signals)) != len(spec.signals):
        raise SpecError("adaptive.signals: a signal is named twice")


def adapt_for(campaign, model):
    """The model a campaign runs on: adapted with its ``adaptive.gains`` (else the model as it is).

    Parameters
    ----------
    campaign : Campaign
        A validated campaign.
    model : Model
        Its model, as loaded.

    Returns
    -------
    Model
        :func:`adapted` with one column per gain, or ``model``.
    """
    adaptive = getattr(campaign, "adaptive", None)
    if adaptive is None or not adaptive.gains:
        return model
    return adapted(model, [Adaptation(g.residual, g.signal, g.c) for g in adaptive.gains])
