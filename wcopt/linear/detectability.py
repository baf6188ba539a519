"""Minimum detectable and isolable amplitudes of constant faults (linear models).

For a linear model with no command and no noise, theta_j (eq. 16) of a
constant fault of amplitude a is exactly ``|a|`` times theta_j of the unit
fault: the residual is linear in a, and the Narendra evaluation is
positively homogeneous. So residual j fires on fault i, at some time of the
horizon, if and only if

    |a| >= a_min[j, i] = J_th,j / sup_t theta_j(t; unit fault i),

and the sup includes any transient overshoot, not only the steady state
``(alpha + beta / gamma) |R_ji(0)|``. A fault is isolated as itself
(eqs. 17-19) once every residual with S-bar = 1 has fired and before any
residual with S-bar = 0 fires: for
``max_{j: S=1} a_min <= |a| < min_{j: S=0} a_min``. Between the smallest
and the largest a_min of the must-fire residuals only part of the
signature appears (paper-notes: a constant fa fires r7 first, and r1 and
r2 only at a larger amplitude).

With plant parameters off their nominal values the filter is mismatched,
but, with no command, the fault response stays linear: each variant is
simulated and the worst (largest) a_min over the scales given is kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from wcopt.errors import SpecError
from wcopt.model.evaluate import isolate, narendra
from wcopt.linear.model import LinearModel
from wcopt.scenarios import distinct_numbers
from wcopt.linear.simulate import Fault, Scenario, Simulator, time_grid

__all__ = ["Detectability", "detectability"]

#: Below this fraction of the largest sup theta of the same fault, an entry is rounding, not response.
_LEAK_RTOL = 1e-9


@dataclass(frozen=True, slots=True)
class Detectability:
    """Minimum amplitudes of constant faults per residual, and the isolation range per fault.

    Attributes
    ----------
    residuals, faults : tuple of str
        Names.
    fault_units : tuple of str
        Unit of each fault's amplitude.
    thresholds : tuple of float
        J_th per residual, in the residual's unit.
    variants : tuple of tuple of (str, float)
        The plant-parameter scale sets simulated, e.g. ``(("k", 0.75),)``
        (the worst case is kept; ``()`` is the nominal plant).
    gain : ndarray, shape (n_residuals, n_faults)
        sup_t theta_j of the unit fault at the worst variant [residual unit per fault unit].
    min_amplitude : ndarray, shape (n_residuals, n_faults)
        J_th,j / gain: the smallest |a| that fires residual j (inf: never). The
        worst variant is the one that fires latest where S-bar = 1 (detection), and
        earliest elsewhere (a false or don't-care firing).
    isolation_range : tuple of (float, float)
        Per fault, ``[low, high)``: the lowest amplitude interval in which the
        fired pattern isolates it as itself (eq. 19, with the -1 entries as
        don't care and a pattern that matches several faults as "unknown") at
        every variant; ``(inf, inf)``: never.
    isolation_note : tuple of str
        Per fault, why it is never isolated, or that it is isolated in more
        intervals than the first ("" otherwise).
    duration_s, onset_s : float
        Horizon and fault onset of the simulations [s].
    """

    residuals: tuple
    faults: tuple
    fault_units: tuple
    thresholds: tuple
    variants: tuple
    gain: np.ndarray
    min_amplitude: np.ndarray
    isolation_range: tuple
    isolation_note: tuple
    duration_s: float
    onset_s: float

    def to_dict(self) -> dict:
        """JSON-like form (inf as ``float('inf')``; see :func:`wcopt.export.strict_json`)."""
        return {
            "thresholds": dict(zip(self.residuals, map(float, self.thresholds))),
            "variants": [_variant(v) for v in self.variants], "duration_s": self.duration_s, "onset_s": self.onset_s,
            "faults": {f: {"unit": u, "min_amplitude": {r: float(self.min_amplitude[j, i])
                                                        for j, r in enumerate(self.residuals)},
                           "isolated_from": float(lo), "isolated_below": float(hi),
                           "note": note}
                       for i, (f, u, (lo, hi), note) in enumerate(zip(self.faults, self.fault_units,
                                                                      self.isolation_range, self.isolation_note))},
        }

    def format(self) -> str:
        """A table: minimum amplitude per fault (rows) and residual (columns), then isolation ranges."""
        cells = [[_g(self.min_amplitude[j, i]) for j in range(len(self.residuals))] for i in range(len(self.faults))]
        # a column is at least 10 wide and always one space wider than its widest entry: never run together
        widths = [max(10, 1 + len(r), *(1 + len(row[j]) for row in cells)) for j, r in enumerate(self.residuals)]
        fw, uw = max(6, *map(len, self.faults)), max(5, *map(len, self.fault_units))
        lines = [f"minimum constant-fault amplitude that fires each residual (J_th / sup theta of the unit "
                 f"fault; over {', '.join(_variant(v) for v in self.variants)}: the latest where "
                 f"S-bar = 1, the "
                 f"earliest elsewhere)",
                 f"{'fault':{fw}} {'unit':{uw}}" + "".join(f"{r:>{w}}" for r, w in zip(self.residuals, widths))]
        for f, u, row in zip(self.faults, self.fault_units, cells):
            lines.append(f"{f:{fw}} {u:{uw}}" + "".join(f"{c:>{w}}" for c, w in zip(row, widths)))
        lines.append("")
        lines.append("isolated as itself (eqs. 17-19) for |amplitude| in:")
        for f, u, (lo, hi), note in zip(self.faults, self.fault_units, self.isolation_range, self.isolation_note):
            rng = f"[{_g(lo)}, {_g(hi)}) {u}" if lo < hi else ""
            lines.append(f"  {f:6} {rng}" + (f"{'; ' if rng else ''}{note}" if note else ""))
        return "\n".join(lines) + "\n"


def _variant(scales) -> str:
    return " ".join(f"{k}x{v:g}" for k, v in scales) or "nominal"


def _g(x: float) -> str:
    return "inf" if math.isinf(x) else f"{x:.4g}"


def detectability(model: LinearModel, thresholds: Sequence[float] | None = None,
                  variants: Sequence = ((),), duration_s: float = 40.0, onset_s: float = 1.0,
                  sample_time_s: float = 0.01) -> Detectability:
    """Minimum detectable amplitude of every constant fault on every residual.

    Parameters
    ----------
    model : LinearModel
        The model (its designed S-bar and evaluation weights are used).
    thresholds : sequence of float, optional
        J_th per residual (default: the model's reference thresholds).
    variants : sequence of sequence of (str, float)
        Plant-parameter scale sets to cover, e.g. ``[(("k", 0.75),),
        (("k", 1.25),)]`` (the worst is kept; default: nominal only).
    duration_s : float
        Horizon [s]; long enough for theta to settle (several 1/gamma).
    onset_s : float
        Fault onset [s].
    sample_time_s : float
        Sample time [s].

    Returns
    -------
    Detectability
        The minimum detectable amplitude per (residual, fault) and the
        isolation range per fault.
    """
    plant = model.plant()
    faults = plant.inputs["f"]
    residuals = tuple(model.filter_bank().residuals)
    th = np.asarray(model.thresholds if thresholds is None else thresholds, dtype=float)
    if th.shape != (len(residuals),) or not np.all(np.isfinite(th)) or np.any(th <= 0):
        raise SpecError(f"thresholds: need {len(residuals)} finite positive values, got {th.tolist()}")
    variants = tuple(tuple(sorted((str(k), float(v)) for k, v in dict(var).items())) for var in variants)
    for var in variants:
        for k, v in var:
            if k not in model.parameters:
                raise SpecError(f"--scale {k}: the model has no parameter {k!r}; it has {sorted(model.parameters)}")
            if not math.isfinite(v) or v <= 0:
                raise SpecError(f"--scale {k}={v}: a scale factor must be finite and > 0")
            _check_scaled(model, k, v)
    if not variants:
        raise SpecError("need at least one parameter variant")
    if not (0 <= onset_s < duration_s) or not math.isfinite(duration_s):
        raise SpecError(f"need 0 <= onset_s < duration_s, got onset {onset_s} s, horizon {duration_s} s")
    scenarios = [Scenario(scales=var, faults=(Fault(f, "bias", 1.0, onset_s),)) for var in variants for f in faults]
    r, _ = Simulator(model, sample_time_s).run(scenarios, time_grid(duration_s, sample_time_s))
    theta = narendra(r, model.alpha, model.beta, model.gamma, sample_time_s)
    sup = theta.max(axis=-1).reshape(len(variants), len(faults), len(residuals))   # (variant, fault, residual)
    # a structurally zero entry leaks rounding (about 1e-15 of the others): it never fires
    sup = np.where(sup > _LEAK_RTOL * sup.max(axis=-1, keepdims=True), sup, 0.0)
    with np.errstate(divide="ignore"):
        per_var = np.where(sup > 0, th[None, None, :] / sup, np.inf)                   # (variant, fault, residual)
    S = np.asarray(model.designed)
    # the worst variant for each entry: the latest firing for a residual that must fire, the earliest otherwise
    a_min = np.where(S == 1, per_var.max(axis=0).T, per_var.min(axis=0).T)
    gain = np.where(S == 1, sup.min(axis=0).T, sup.max(axis=0).T)
    ranges, notes = [], []
    for i, name in enumerate(faults):
        spans = [(0.0, math.inf)]
        for k in range(len(variants)):   # isolated at every variant: intersect
            spans = _intersect(spans, _isolated_spans(per_var[k, i], S, faults, name))
        ranges.append(spans[0] if spans else (math.inf, math.inf))
        if spans:
            notes.append("" if len(spans) == 1 else f"also isolated in {len(spans) - 1} more interval(s)")
        elif not np.isfinite(per_var[:, i, S[:, i] == 1]).all() or not (S[:, i] == 1).any():
            notes.append("never: a residual that must fire does not respond to it")
        else:
            notes.append("never: a residual that must not fire fires first, or the pattern matches several faults")
    units = tuple(plant.units.get(f, "-") for f in faults)
    return Detectability(residuals, tuple(faults), units, tuple(float(x) for x in th), variants, gain, a_min,
                         tuple(ranges), tuple(notes), float(duration_s), float(onset_s))


def _check_scaled(model: LinearModel, name: str, factor: float) -> None:
    """Refuse a scale factor that moves a parameter outside the model's bounds, as ``simulate`` refuses it.

    Raises
    ------
    SpecError
        Naming ``--scale``, the scaled value and the bounds.
    """
    nominal = float(model.parameters[name])
    lower, upper = model.parameter_bounds.get(name, (-math.inf, math.inf))
    value = nominal * factor
    if math.isfinite(value) and lower <= value <= upper:
        return
    unit = model.parameter_units.get(name, "")
    shown_factor, shown, lo, hi = distinct_numbers(factor, value, lower, upper)
    where = f"--scale {name}={shown_factor}: {name} = {shown} (nominal {nominal:g} x {shown_factor})"
    if not math.isfinite(value):
        raise SpecError(f"{where} is not a finite number")
    raise SpecError(f"{where} is outside the model's bounds [{lo}, {hi}]" + ("" if unit in ("", "-") else f" {unit}"))


def _isolated_spans(a_min, S, faults, name) -> list:
    """Amplitude intervals ``[lo, hi)`` in which the fired pattern isolates ``name`` (eq. 19).

    Residual j fires for ``|a| >= a_min[j]``, so the pattern is constant between consecutive finite
    ``a_min`` values; each interval is judged by :func:`wcopt.evaluate.isolate`.
    """
    cuts = sorted({0.0, *(float(v) for v in a_min if math.isfinite(v))}) + [math.inf]
    spans: list[tuple[float, float]] = []
    for lo, hi in zip(cuts[:-1], cuts[1:]):
        if isolate(np.asarray(a_min) <= lo, S, faults) == name:
            if spans and spans[-1][1] == lo:
                spans[-1] = (spans[-1][0], hi)
            else:
                spans.append((lo, hi))
    return spans


def _intersect(a: list, b: list) -> list:
    """Intersection of two sorted lists of disjoint ``[lo, hi)`` intervals."""
    out = []
    for lo1, hi1 in a:
        for lo2, hi2 in b:
            lo, hi = max(lo1, lo2), min(hi1, hi2)
            if lo < hi:
                out.append((lo, hi))
    return sorted(out)
