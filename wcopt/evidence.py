"""What stands behind each bound: convergence of the search, the noise it covers, a proof.

One :class:`BoundEvidence` per residual and side (J^f, J^d), written into
``thresholds.yaml`` (schema 2) and shown by ``report.html``:

* :class:`Convergence`. A J^f bound is the largest best value of its
  subproblems (J^d the smallest). It is *converged* when the subproblem
  that defines it converged (its best two restarts agree within the
  tolerance) and no other subproblem could still reach it: every other
  one converged, or its best value moved by its own restart spread stays
  on the safe side of the bound.
* :class:`NoiseCoverage`. The search's noise realizations and the
  confirmation with fresh ones (:mod:`wcopt.confirm`), with the statement
  that holds.
* ``proven``: a bound proven for every scenario of the campaign (linear
  models, :mod:`wcopt.l1bound`), or None.
* ``validation``: the figures of ``wcopt validate`` once it has run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Optional

from wcopt.model.contract import Scenario
from wcopt.scenarios import Side

__all__ = ["optional_float", "Convergence", "NoiseCoverage", "BoundEvidence", "convergence", "noise_coverage",
           "with_validation", "BoundValidation", "DIVERGENCE_MEANING", "DivergedFamily", "Divergence", "divergence",
           "with_exclusions"]


def optional_float(x) -> float | None:
    """A float, or None for "none" (None or nan): YAML-safe, and equal to itself after a round trip."""
    return None if x is None or (isinstance(x, float) and math.isnan(x)) else float(x)


@dataclass(frozen=True, slots=True)
class Convergence:
    """Whether the search for one bound converged.

    Attributes
    ----------
    subproblems : int
        Subproblems that bound it.
    evaluations : int
        Points they evaluated over all restarts (each under every search noise seed).
    defining : str
        Id of the subproblem whose best value is the bound.
    restarts : int
        Restarts of that subproblem.
    spread : float or None
        Relative gap between its best two restarts [-] (None with one).
    tolerance : float
        Agreement asked [-].
    converged : bool
        See the module docstring.
    reason : str
        Why not (empty when converged).
    """

    subproblems: int
    evaluations: int
    defining: str
    restarts: int
    spread: Optional[float]
    tolerance: Optional[float]
    converged: bool
    reason: str

    def to_dict(self) -> dict:
        """YAML-safe form."""
        return {"subproblems": self.subproblems, "evaluations": self.evaluations, "defining": self.defining,
                "restarts": self.restarts, "spread": optional_float(self.spread),
                "tolerance": optional_float(self.tolerance), "converged": self.converged, "reason": self.reason}

    @classmethod
    def from_dict(cls, d) -> "Convergence":
        """Inverse of :meth:`to_dict`."""
        return cls(int(d["subproblems"]), int(d["evaluations"]), str(d["defining"]), int(d["restarts"]),
                   optional_float(d["spread"]), optional_float(d["tolerance"]),
                   _strict_bool(d["converged"], "converged"), str(d.get("reason", "")))


def _strict_bool(v, name: str) -> bool:
    if not isinstance(v, bool):
        raise ValueError(f"{name} must be true or false, not {v!r}")
    return v


@dataclass(frozen=True, slots=True)
class NoiseCoverage:
    """The random inputs a bound covers.

    Attributes
    ----------
    realizations : int
        Noise realizations per searched point (common random numbers).
    p, beta : float or None
        Per-scenario exceedance probability covered, and the risk [-] (None: not confirmed).
    confirmations : int
        Fresh realizations at each confirmed point, ``ceil(ln beta / ln(1 - p))``.
    points : int
        Points confirmed (for every residual and side together).
    search_value : float or None
        The bound over the search's realizations only (before confirmation).
    statement : str
        What holds, in words.
    """

    realizations: int
    p: Optional[float]
    beta: Optional[float]
    confirmations: int
    points: int
    search_value: Optional[float]
    statement: str

    def to_dict(self) -> dict:
        """YAML-safe form."""
        return {"realizations": self.realizations, "p": self.p, "beta": self.beta,
                "confirmations": self.confirmations, "points": self.points,
                "search_value": optional_float(self.search_value), "statement": self.statement}

    @classmethod
    def from_dict(cls, d) -> "NoiseCoverage":
        """Inverse of :meth:`to_dict`."""
        return cls(int(d["realizations"]), optional_float(d["p"]), optional_float(d["beta"]), int(d["confirmations"]),
                   int(d["points"]), optional_float(d["search_value"]), str(d["statement"]))


@dataclass(frozen=True, slots=True)
class BoundEvidence:
    """Everything behind one bound (J^f or J^d) of one residual.

    Attributes
    ----------
    convergence : Convergence
    noise : NoiseCoverage
    proven : float or None
        A bound proven for the whole campaign (J^f: from above; J^d: from below), or None.
    proof : str
        What the proof covers and how it was made, or why there is none.
    validation : BoundValidation or None
        ``wcopt validate``'s figures for this bound, once it has run.
    """

    convergence: Convergence
    noise: NoiseCoverage
    proven: Optional[float] = None
    proof: str = "not proven: no proof for this model"
    validation: Optional["BoundValidation"] = None

    def bracket(self, found: float) -> tuple[float, float, float] | None:
        """``(found, proven, relative width)``, or None without a proof."""
        if self.proven is None:
            return None
        lo, hi = sorted((float(found), float(self.proven)))
        return found, self.proven, (hi - lo) / max(abs(hi), abs(lo), 1e-300)

    def to_dict(self) -> dict:
        """YAML-safe form."""
        return {"convergence": self.convergence.to_dict(), "noise": self.noise.to_dict(),
                "proven": optional_float(self.proven), "proof": self.proof,
                "validation": None if self.validation is None else self.validation.to_dict()}

    @classmethod
    def from_dict(cls, d) -> "BoundEvidence":
        """Inverse of :meth:`to_dict`."""
        v = d.get("validation")
        return cls(Convergence.from_dict(d["convergence"]), NoiseCoverage.from_dict(d["noise"]),
                   None if d.get("proven") is None else float(d["proven"]), str(d.get("proof", "")),
                   BoundValidation.from_dict(v) if v is not None else None)


def convergence(results: dict, side: Side) -> Convergence:
    """The convergence record of one bound from its subproblems' results.

    Parameters
    ----------
    results : dict of str to wcopt.search.SubproblemResult
        The subproblems that bound it (by id), all finished.
    side : Side
        J^f (the largest value defines it) or J^d (the smallest).
    """
    sign = 1.0 if side == Side.FALSE else -1.0
    ids = sorted(results, key=lambda s: (-sign * results[s].value, s))
    best = results[ids[0]]
    bound = best.value
    reasons = []
    if not best.converged:
        reasons.append(_why(ids[0], best))
    for sid in ids[1:]:
        r = results[sid]
        reach = r.value * (1 + sign * r.spread) if math.isfinite(r.spread) else sign * math.inf
        if not r.converged and sign * (reach - bound) >= 0:
            reasons.append(_why(sid, r) + " and could reach the bound")
    n_more = max(0, len(reasons) - 3)
    reason = "; ".join(reasons[:3]) + (f"; and {n_more} more" if n_more else "")
    return Convergence(len(results), sum(r.evaluations for r in results.values()), ids[0], len(best.runs),
                       optional_float(best.spread), optional_float(best.tolerance), not reasons, reason)


def _why(sid: str, r) -> str:
    if len(r.runs) < 2:
        return f"{sid}: one restart only, nothing to compare"
    return f"{sid}: best two of {len(r.runs)} restarts differ by {100 * r.spread:.3g} % (> {100 * r.tolerance:g} %)"


def noise_coverage(noise, points: int, search_value: float, side: Side) -> NoiseCoverage:
    """The noise record of one bound for a campaign's ``noise`` block."""
    cov = noise.coverage
    n = cov.realizations
    if noise.scale == 0:
        statement = "no random input (noise scale 0): every scenario is deterministic"
    elif side == Side.FALSE:
        statement = (f"at each of the {points} confirmed points, with confidence 1 - {cov.beta:g}, a fresh noise "
                     f"realization exceeds J^f with probability at most {cov.p:g} ({n} fresh realizations, "
                     f"none above)")
    else:
        statement = (f"at each of the {points} confirmed points, with confidence 1 - {cov.beta:g}, a fresh noise "
                     f"realization stays below J^d in the window with probability at most {cov.p:g} "
                     f"({n} fresh realizations, none below)")
    return NoiseCoverage(noise.realizations, cov.p, cov.beta, n, points, optional_float(search_value), statement)


@dataclass(frozen=True, slots=True)
class BoundValidation:
    """What ``wcopt validate`` found for one bound, with fresh noise.

    Attributes
    ----------
    epsilon, beta : float
        The statement's miss probability and confidence level.
    seed : int
        The validation's seed.
    scenarios : int
        Scenarios drawn for this bound.
    worst : float or None
        The largest theta_j (J^f) or smallest window minimum (J^d) they gave [residual unit].
    beyond_bound : int
        Scenarios beyond the bound (above J^f, below J^d).
    beyond_threshold : int
        Scenarios beyond the threshold (false alarms, missed detections).
    """

    epsilon: float
    beta: float
    seed: int
    scenarios: int
    worst: Optional[float]
    beyond_bound: int
    beyond_threshold: int

    def to_dict(self) -> dict:
        """YAML-safe form (the keys thresholds.yaml has held since validation was recorded)."""
        return {"epsilon": self.epsilon, "beta": self.beta, "seed": self.seed, "scenarios": self.scenarios,
                "worst": self.worst, "beyond_bound": self.beyond_bound,
                "beyond_threshold": self.beyond_threshold}

    def __getitem__(self, key: str):
        """The YAML form's field ``key`` (``validation["worst"]``): scripts that read it as a dict still work."""
        return self.to_dict()[key]

    def get(self, key: str, default=None):
        """The YAML form's field ``key``, or ``default``, as for a dict."""
        return self.to_dict().get(key, default)

    @classmethod
    def from_dict(cls, d) -> "BoundValidation":
        """Inverse of :meth:`to_dict`."""
        worst = d.get("worst")
        return cls(float(d["epsilon"]), float(d["beta"]), int(d["seed"]), int(d["scenarios"]),
                   None if worst is None else float(worst), int(d["beyond_bound"]), int(d["beyond_threshold"]))


def with_validation(ev: BoundEvidence | None, figures: BoundValidation) -> BoundEvidence | None:
    """``ev`` with ``wcopt validate``'s figures for it."""
    return None if ev is None else replace(ev, validation=figures)


# ------------------------------------------------------------------------ where the envelope diverged

#: What each ``on_divergence`` policy means for the bounds, in words (report, run.log, thresholds.yaml).
DIVERGENCE_MEANING = {
    "fail": "a diverged scenario stops the run (on_divergence: fail)",
    "exclude": ("diverged scenarios are part of neither bound (on_divergence: exclude, the default: the model "
                "left its valid domain or the aircraft was lost, outside the envelope in which the FDI must "
                "work); each bound says how many of its scenarios it excludes"),
    "worst": ("a diverged scenario counts as an unbounded theta (on_divergence: worst): J^f = inf for every "
              "residual that must not fire on its family, a detection for every residual that must fire"),
}

#: Replayable scenarios kept per diverged family.
DIVERGED_WITNESSES = 3


@dataclass(frozen=True, slots=True)
class DivergedFamily:
    """The diverged scenarios of one family.

    Attributes
    ----------
    family : str
        Family id.
    diverged : int
        Its diverged scenarios (point and noise seed) in the store.
    simulated : int
        All its scenarios in the store.
    region : tuple of (str, str, float, float)
        ``(variable as the campaign names it, unit, min, max)`` over the
        diverged points, per continuous variable of the family.
    witnesses : tuple of dict
        Up to :data:`DIVERGED_WITNESSES` diverged scenarios, ``{"family",
        "description", "scenario"}`` (the scenario as a witness's: every
        kernel parameter, the seed, the horizon, the window): the first,
        middle and last in canonical (point, seed) order; each replays to a
        divergence.
    """

    family: str
    diverged: int
    simulated: int
    region: tuple
    witnesses: tuple

    def to_dict(self) -> dict:
        """YAML-safe form."""
        return {"family": self.family, "diverged": self.diverged, "simulated": self.simulated,
                "region": {name: {"unit": unit, "min": lo, "max": hi} for name, unit, lo, hi in self.region},
                "witnesses": [dict(w) for w in self.witnesses]}

    @classmethod
    def from_dict(cls, d) -> "DivergedFamily":
        """Inverse of :meth:`to_dict`."""
        region = tuple((str(k), str(v["unit"]), float(v["min"]), float(v["max"])) for k, v in d["region"].items())
        return cls(str(d["family"]), int(d["diverged"]), int(d["simulated"]), region,
                   tuple(dict(w) for w in d.get("witnesses", ())))

    def words(self) -> str:
        """``"<family>: 3 of 40 scenarios, p 1.2 .. 2 -"``: one line for the report and run.log."""
        box = ", ".join(f"{name} {lo:.4g} .. {hi:.4g} {unit}".rstrip() for name, unit, lo, hi in self.region)
        return f"{self.family}: {self.diverged} of {self.simulated} scenarios" + (f", {box}" if box else "")


@dataclass(frozen=True, slots=True)
class Divergence:
    """Where a campaign's envelope diverged, and what that means for its bounds.

    Attributes
    ----------
    policy : str
        The campaign's ``on_divergence``: ``fail``, ``exclude`` or ``worst``.
    meaning : str
        What the policy means for the bounds (:data:`DIVERGENCE_MEANING`).
    scenarios : int
        Diverged scenarios in the store, over every family.
    families : tuple of DivergedFamily
        The families with a diverged scenario, in campaign order.
    """

    policy: str
    meaning: str
    scenarios: int
    families: tuple = ()

    def to_dict(self) -> dict:
        """YAML-safe form (``provenance.divergence`` of ``thresholds.yaml``)."""
        return {"policy": self.policy, "meaning": self.meaning, "scenarios": self.scenarios,
                "families": [f.to_dict() for f in self.families]}

    @classmethod
    def from_dict(cls, d) -> "Divergence":
        """Inverse of :meth:`to_dict`."""
        return cls(str(d["policy"]), str(d["meaning"]), int(d["scenarios"]),
                   tuple(DivergedFamily.from_dict(f) for f in d.get("families", ())))

    def count(self, family_ids) -> int:
        """Diverged scenarios of the given families."""
        ids = set(family_ids)
        return sum(f.diverged for f in self.families if f.family in ids)

    def words(self) -> str:
        """One line: how many scenarios diverged, in how many families, and what that means."""
        if not self.scenarios:
            return f"no scenario diverged (on_divergence: {self.policy})"
        return (f"{self.scenarios} scenario(s) diverged in {len(self.families)} famil"
                f"{'y' if len(self.families) == 1 else 'ies'}: {self.meaning}")


def divergence(rows, families, policy: str, duration_s: float) -> Divergence:
    """The :class:`Divergence` of a campaign's stored rows.

    Parameters
    ----------
    rows : sequence of EvaluationRecord
        Every stored row, values as :class:`wcopt.search.Evaluation`.
    families : sequence of Family
        The campaign's families (:func:`wcopt.scenarios.expand`).
    policy : str
        Its ``on_divergence``.
    duration_s : float
        Its horizon [s] (the witnesses' scenarios).

    Returns
    -------
    Divergence
    """
    by_family: dict = {}
    for r in rows:
        by_family.setdefault(r.family_id, []).append(r)
    out = []
    for fam in families:
        mine = by_family.get(fam.id, [])
        bad = sorted(((tuple(r.x), r.seed) for r in mine if r.values.diverged))
        if not bad:
            continue
        labels = fam.labels or tuple((name, "") for name, *_ in fam.variables)
        region = tuple((lab, unit, min(x[i] for x, _ in bad), max(x[i] for x, _ in bad))
                       for i, (lab, unit) in enumerate(labels))
        witnesses = []
        picks = sorted({round(i * (len(bad) - 1) / max(1, DIVERGED_WITNESSES - 1)) for i in range(DIVERGED_WITNESSES)})
        for x, seed in (bad[i] for i in picks):
            p = fam.parameters(x)
            sc = Scenario(tuple(sorted(p.items())), int(seed), float(duration_s), tuple(float(w) for w in fam.window(p)))
            witnesses.append({"family": fam.id, "description": f"{fam.describe(x)}; noise seed {int(seed)}",
                              "scenario": sc.to_dict()})
        out.append(DivergedFamily(fam.id, len(bad), len(mine), region, tuple(witnesses)))
    return Divergence(policy, DIVERGENCE_MEANING[policy], sum(f.diverged for f in out), tuple(out))


def with_exclusions(ev: BoundEvidence | None, excluded: int) -> BoundEvidence | None:
    """``ev`` whose noise statement says it excludes ``excluded`` diverged scenarios (none: ``ev`` itself)."""
    if ev is None or not excluded:
        return ev
    noise = replace(ev.noise, statement=f"{ev.noise.statement}; excluding {excluded} diverged scenario"
                                        f"{'s' if excluded != 1 else ''} (on_divergence: exclude)")
    return replace(ev, noise=noise)
