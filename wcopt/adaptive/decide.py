"""The thresholds flight software implements, and the decision (17) and isolation (19) with them.

Per residual, the threshold to fly (:func:`flight_thresholds`): its constant
J_th where one exists, else its best feasible adaptive threshold
``J_0 + c theta_rho(t)``, else none (nan). Scheduled thresholds are reported per entry
(``ThresholdSet.scheduled``); flying them is choosing the entry of the
current cell, which needs no other evaluation.

:func:`decide` simulates scenarios on the *flight model*: one column per
residual, ``theta_j - c_j theta_rho_j`` with c_j = 0 for a constant
threshold (so the column is theta_j itself), and compares each against its
constant part. ``theta_j(t) >= J_0 + c theta_rho(t)`` is then the kernel's
own first-fire test, and the fired pattern isolates the fault by eq. (19).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wcopt.adaptive.model import Adaptation, adapted
from wcopt.model.evaluate import isolate

__all__ = ["FlightThreshold", "flight_thresholds", "flight_model", "decide", "Decision"]


@dataclass(frozen=True, slots=True)
class FlightThreshold:
    """One residual's threshold as flight code implements it: ``j0 + c * theta_signal(t)``.

    Attributes
    ----------
    residual, unit : str
        The residual and its unit.
    kind : str
        ``"constant"``, ``"adaptive"`` or ``"none"`` (no feasible threshold).
    j0 : float
        J_th (constant) or J_0 (adaptive) [unit]; nan for none.
    c : float
        Gain [``c_unit``] (0 for a constant threshold).
    c_unit, signal : str
        The gain's unit and the measured signal (empty for a constant threshold).
    """

    residual: str
    unit: str
    kind: str
    j0: float
    c: float = 0.0
    c_unit: str = ""
    signal: str = ""

    def to_dict(self) -> dict:
        """JSON/YAML-safe form (nan as None)."""
        return {"residual": self.residual, "kind": self.kind, "unit": self.unit,
                "j0": self.j0 if math.isfinite(self.j0) else None, "c": self.c, "c_unit": self.c_unit,
                "signal": self.signal}


def flight_thresholds(ts) -> tuple:
    """Per residual, in bank order: the constant threshold, else the best feasible adaptive one, else none.

    Parameters
    ----------
    ts : ThresholdSet
        Thresholds of a run (constant, adaptive).

    Returns
    -------
    tuple of FlightThreshold
        One per residual.
    """
    out = []
    for r in ts.residuals:
        feasible = [a for a in ts.adaptive if a.residual == r.residual and a.feasible]
        if r.feasible:
            out.append(FlightThreshold(r.residual, r.unit, "constant", r.threshold))
        elif feasible:
            a = max(feasible, key=lambda a: a.bounds.margin)
            out.append(FlightThreshold(r.residual, r.unit, "adaptive", a.bounds.threshold, a.c, a.c_unit, a.signal))
        else:
            out.append(FlightThreshold(r.residual, r.unit, "none", math.nan))
    return tuple(out)


def flight_model(ts, model):
    """The model whose residual j is ``theta_j - c_j theta_rho_j`` (``theta_j`` itself for a constant threshold).

    A model without measured signals, or a set without adaptive thresholds,
    is returned as it is (its residuals are already what flies).
    """
    chosen = flight_thresholds(ts)
    if not any(f.kind == "adaptive" for f in chosen) or not getattr(model, "measured", ()):
        return model
    first = model.measured[0]
    return adapted(model, [Adaptation(f.residual, f.signal or first, f.c if f.kind == "adaptive" else 0.0,
                                      f.residual) for f in chosen])


@dataclass(frozen=True, slots=True)
class Decision:
    """Decision (17) and isolation (19) of one scenario at the flight thresholds.

    Attributes
    ----------
    fired : tuple of str
        Residuals that reached their threshold.
    first_fire_s : tuple of float
        Per residual, the first time [s] it did (nan: never).
    isolated : str
        The isolated fault, ``"none"`` or ``"unknown"``.
    """

    fired: tuple
    first_fire_s: tuple
    isolated: str


def decide(ts, model, scenarios) -> list:
    """Simulate scenarios at the flight thresholds; their fired residuals and isolated faults.

    Parameters
    ----------
    ts : ThresholdSet
        Thresholds (constant, adaptive).
    model : NonlinearModel or model of the contract
        The campaign's model (not adapted).
    scenarios : sequence of Scenario
        What to decide on.

    Returns
    -------
    list of Decision
        One per scenario.
    """
    chosen = flight_thresholds(ts)
    fm = flight_model(ts, model)
    out = fm.evaluate(list(scenarios), np.array([f.j0 for f in chosen], dtype=float))
    S = np.array(ts.designed, dtype=int)
    names = [f.residual for f in chosen]
    result = []
    for b in range(len(scenarios)):
        first = tuple(float(v) for v in out.first_fire_s[b])
        sig = np.array([math.isfinite(v) for v in first])
        result.append(Decision(tuple(n for n, s in zip(names, sig) if s), first, isolate(sig, S, ts.faults)))
    return result
