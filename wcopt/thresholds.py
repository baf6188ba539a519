"""Thresholds from worst-case bounds: J^f, J^d, J_th and the margin.

For residual j (eqs. 20-21, with the paper's reversed inequality fixed):

* ``j_false``  J^f_j = sup theta_j over the scenarios that must not fire r_j:
  fault-free ones and those with a fault i where S-bar[j, i] = 0;
* ``j_detect`` J^d_j = inf, over scenarios with a fault i where
  S-bar[j, i] = 1, of the smallest theta_j inside the detection window;
* a ``-1`` entry is "don't care": those scenarios bound neither side;
* a threshold exists iff ``j_false < j_detect``; it is placed in
  ``(j_false, j_detect]`` by the campaign's policy, and
  ``margin = j_detect - j_false``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional, Sequence

from .simulate import Scenario

__all__ = ["Witness", "ResidualThreshold", "ThresholdSet", "place_threshold", "synthesize_thresholds"]


def _num(x: float):
    """JSON/YAML-safe float: finite floats as is, inf as +-inf, nan as None."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return None
    return float(x)


@dataclass(frozen=True, slots=True)
class Witness:
    """A scenario that attains a bound.

    Attributes
    ----------
    family : str
        Family id of the scenario.
    scenario : Scenario or NonlinearScenario
        Every parameter and the seed: replays the bound exactly.
    value : float
        The bound's value, in the residual's unit.
    time_s : float
        When theta attains it [s].
    """

    family: str
    scenario: Scenario
    value: float
    time_s: float

    def to_dict(self) -> dict:
        """JSON/YAML-safe form."""
        return {"family": self.family, "value": float(self.value), "time_s": float(self.time_s),
                "scenario": self.scenario.to_dict()}

    @classmethod
    def from_dict(cls, d: dict) -> "Witness":
        """Inverse of :meth:`to_dict`."""
        sc = d["scenario"]
        if isinstance(sc, dict) and "parameters" in sc:
            from .nonlinear import NonlinearScenario
            scenario = NonlinearScenario.from_dict(sc)
        else:
            scenario = Scenario.from_dict(sc)
        return cls(d["family"], scenario, float(d["value"]), float(d["time_s"]))


@dataclass(frozen=True, slots=True)
class ResidualThreshold:
    """Bounds and threshold of one residual.

    Attributes
    ----------
    residual : str
        Residual name.
    unit : str
        Unit of r and theta.
    j_false : float
        J^f (sup theta over must-not-fire scenarios).
    j_detect : float
        J^d (inf of the window minimum over must-detect scenarios); inf when
        the residual has no fault to detect.
    threshold : float
        Proposed J_th; nan when none exists.
    margin : float
        ``j_detect - j_false``.
    feasible : bool
        True iff ``j_false < j_detect``.
    witness_false : Witness
        Scenario attaining J^f.
    witness_detect : Witness or None
        Scenario attaining J^d (None when there is no fault to detect).
    note : str
        Explanation (why infeasible, or how the threshold was placed).
    """

    residual: str
    unit: str
    j_false: float
    j_detect: float
    threshold: float
    margin: float
    feasible: bool
    witness_false: Witness
    witness_detect: Optional[Witness]
    note: str

    def to_dict(self) -> dict:
        """JSON/YAML-safe form."""
        return {
            "unit": self.unit, "j_false": _num(self.j_false), "j_detect": _num(self.j_detect),
            "threshold": _num(self.threshold), "margin": _num(self.margin), "feasible": self.feasible,
            "note": self.note, "witness_false": self.witness_false.to_dict(),
            "witness_detect": self.witness_detect.to_dict() if self.witness_detect else None,
        }

    @classmethod
    def from_dict(cls, name: str, d: dict) -> "ResidualThreshold":
        """Inverse of :meth:`to_dict`."""
        def f(x):
            return math.nan if x is None else float(x)
        return cls(name, d["unit"], f(d["j_false"]), f(d["j_detect"]), f(d["threshold"]), f(d["margin"]),
                   bool(d["feasible"]), Witness.from_dict(d["witness_false"]),
                   Witness.from_dict(d["witness_detect"]) if d.get("witness_detect") else None, d.get("note", ""))


@dataclass(frozen=True, slots=True)
class ThresholdSet:
    """Thresholds of a whole filter bank with their provenance.

    Attributes
    ----------
    residuals : tuple of ResidualThreshold
        One per residual, in bank order.
    faults : tuple of str
        Fault names (columns of ``designed``).
    designed : tuple of tuple of int
        The designed S-bar used.
    provenance : dict
        Campaign, model, versions, settings, evaluations, wall time.
    """

    residuals: tuple
    faults: tuple
    designed: tuple
    provenance: dict = field(default_factory=dict)

    @property
    def thresholds(self) -> tuple:
        """J_th per residual (nan where none exists)."""
        return tuple(r.threshold for r in self.residuals)

    def residual(self, name: str) -> ResidualThreshold:
        """The entry of one residual by name."""
        for r in self.residuals:
            if r.residual == name:
                return r
        raise KeyError(f"no residual {name!r}; residuals are {[r.residual for r in self.residuals]}")

    @property
    def all_feasible(self) -> bool:
        """True when every residual has a threshold."""
        return all(r.feasible for r in self.residuals)


def place_threshold(j_false: float, j_detect: float, policy: str = "midpoint",
                    factor: float = 1.2) -> tuple[float, str]:
    """Place J_th in ``(j_false, j_detect]``.

    Parameters
    ----------
    j_false, j_detect : float
        The bounds (``j_detect`` may be inf).
    policy : {"midpoint", "safety_factor"}
        ``midpoint``: ``(j_false + j_detect)/2``; ``safety_factor``:
        ``factor * j_false``, capped at ``j_detect``. With ``j_detect = inf``
        both use the safety factor.
    factor : float
        Safety factor (> 1).

    Returns
    -------
    threshold : float
        nan when ``j_detect <= j_false``.
    note : str
        How it was placed.

    Examples
    --------
    >>> place_threshold(0.2, 1.0)
    (0.6, 'midpoint of (J^f, J^d]')
    """
    if not j_false < j_detect:
        return math.nan, "infeasible: J^d <= J^f, no threshold separates them"
    if math.isinf(j_detect):
        th = factor * j_false if j_false > 0 else 1e-12
        return th, f"no fault to detect: J_th = {factor:g} x J^f"
    if policy == "midpoint":
        return 0.5 * (j_false + j_detect), "midpoint of (J^f, J^d]"
    th = factor * j_false
    if not th > j_false:  # J^f <= 0: a factor cannot lift it, use the midpoint
        return 0.5 * (j_false + j_detect), "J^f <= 0: midpoint of (J^f, J^d]"
    if th > j_detect:
        return j_detect, f"{factor:g} x J^f exceeds J^d: capped at J^d"
    return th, f"J_th = {factor:g} x J^f"


def synthesize_thresholds(residuals: Sequence[str], units: Sequence[str], false_bounds, detect_bounds,
                          faults, designed, policy: str = "midpoint", factor: float = 1.2,
                          provenance: dict | None = None) -> ThresholdSet:
    """Assemble a :class:`ThresholdSet` from bounds and their witnesses.

    Parameters
    ----------
    residuals, units : sequence of str
        Residual names and units.
    false_bounds : sequence of Witness
        The J^f witness of each residual (its ``value`` is J^f).
    detect_bounds : sequence of Witness or None
        The J^d witness of each residual (None: no fault to detect).
    faults : sequence of str
        Fault names.
    designed : array_like
        S-bar.
    policy, factor
        See :func:`place_threshold`.
    provenance : dict, optional
        Stored as is.

    Returns
    -------
    ThresholdSet
    """
    out = []
    for name, unit, wf, wd in zip(residuals, units, false_bounds, detect_bounds):
        jf = wf.value
        jd = wd.value if wd is not None else math.inf
        th, note = place_threshold(jf, jd, policy, factor)
        feasible = jf < jd
        if not feasible:
            note = (f"infeasible: J^d = {jd:.4g} ({wd.family}, {wd.scenario.describe()}) <= "
                    f"J^f = {jf:.4g} ({wf.family}, {wf.scenario.describe()})")
        out.append(ResidualThreshold(name, unit, jf, jd, th, jd - jf, feasible, wf, wd, note))
    return ThresholdSet(tuple(out), tuple(faults), tuple(tuple(int(v) for v in row) for row in designed),
                        dict(provenance or {}))
