"""Minimum detectable fault amplitudes on any model: bisection on the amplitude of worst-case J^d searches.

For each fault family of a campaign and each residual j with S-bar[j, i] = 1
that has a threshold J_th,j, the smallest amplitude a >= 0 of the fault for
which the worst case

    J^d_j(a) = inf over the fault's scenarios (every cell, manoeuvre,
               parameter and sign of that fault family) of the smallest
               theta_j in the detection window

is at least J_th,j. J^d_j(a) is exactly what the campaign's J^d subproblems
of that fault search (:mod:`wcopt.search`: the same Evaluator, restarts,
noise seeds and settings), with the fault's amplitude parameter held at a
(replaced in :attr:`~wcopt.scenarios.Family.fixed`, or taken out of its
variables when the campaign searches it over a range).

The amplitude parameter of a fault kind is its signed parameter as the model
declares it (the one the family's sign multiplies); a kind without one uses
its only parameter besides ``onset_s`` (a runaway's current); a kind with
neither (a jam) has no amplitude and is reported so.

Steps: the campaign amplitude A (the smallest magnitude the campaign asks
for) first; not detected there, the amplitude doubles (at most
:data:`DOUBLINGS` times, and not beyond the model's bound); then a = 0, an
optional scan of ``scan`` amplitudes in (0, A), and bisection until the
bracket [lo, hi] is narrower than ``rtol * hi``. Each step first evaluates
the scenarios that were witnesses at earlier steps at the new amplitude: one
below J_th proves "not detected" at no search cost. At the end, every witness
is evaluated at every amplitude called detected; one below J_th there turns
that step into "not detected" (a concrete scenario beats a search estimate)
and the bisection resumes.

What is reported, honestly: at ``bracket_lo`` a concrete scenario (its
family, point and noise seed) whose window minimum is below J_th (a proof of
non-detection, replayable); at ``bracket_hi`` the search's J^d >= J_th (an
estimate, as every J^d). Detected at some a1 and not detected at a2 > a1
among all the steps is "not monotone", with both amplitudes; the amplitude
reported is then the smallest one above every non-detected step.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping, Optional

import numpy as np

from wcopt.errors import SpecError
from wcopt.scenarios import Family, Side, Subproblem
from wcopt.search import Evaluator, bound_view, lock_step, settings, solve

__all__ = ["DOUBLINGS", "AmplitudeWitness", "AmplitudeStep", "MinimumAmplitude", "AmplitudeTable",
           "AmplitudeTarget", "amplitude_targets", "monotonicity", "minimum_amplitudes", "format_table"]

#: Doublings of the campaign amplitude tried when it is not detected (x 64 at most).
DOUBLINGS = 6

#: Times the final witness check may send a bisection back (a concrete scenario overturned a search).
_MAX_CHECKS = 3


@dataclass(frozen=True, slots=True)
class AmplitudeWitness:
    """A concrete scenario of a fault at one amplitude: its window minimum of theta_j.

    Attributes
    ----------
    family : str
        The campaign family's id (:attr:`wcopt.scenarios.Family.id`).
    x : tuple of float
        The point in the family's variables without the amplitude (their units).
    seed : int
        Its noise seed.
    amplitude : float
        The fault amplitude [fault unit], >= 0 (the family's sign applies).
    value : float
        Smallest theta_j in the detection window [residual unit].
    description : str
        The scenario in words.
    """

    family: str
    x: tuple
    seed: int
    amplitude: float
    value: float
    description: str = ""

    def to_dict(self) -> dict:
        """JSON-safe form."""
        return {"family": self.family, "x": [float(v) for v in self.x], "seed": int(self.seed),
                "amplitude": float(self.amplitude), "value": float(self.value), "description": self.description}

    @classmethod
    def from_dict(cls, d: Mapping) -> "AmplitudeWitness":
        """Inverse of :meth:`to_dict`."""
        return cls(str(d["family"]), tuple(float(v) for v in d["x"]), int(d["seed"]), _num(d["amplitude"]),
                   _num(d["value"]), str(d.get("description", "")))


@dataclass(frozen=True, slots=True)
class AmplitudeStep:
    """One amplitude tried.

    Attributes
    ----------
    amplitude : float
        The amplitude [fault unit].
    detected : bool
        J^d_j(a) >= J_th,j (by search), False when a concrete scenario is below J_th.
    value : float
        The search's J^d_j(a), or the rejecting witness's window minimum [residual unit].
    how : str
        ``"search"``, ``"witness"`` (an earlier witness was below J_th: no search) or
        ``"check"`` (the final check turned a detected step into not detected).
    evaluations : int
        Points evaluated for this step, each under every noise seed of the search.
    """

    amplitude: float
    detected: bool
    value: float
    how: str
    evaluations: int

    def to_dict(self) -> dict:
        """JSON-safe form."""
        return {"amplitude": float(self.amplitude), "detected": self.detected, "value": float(self.value),
                "how": self.how, "evaluations": int(self.evaluations)}

    @classmethod
    def from_dict(cls, d: Mapping) -> "AmplitudeStep":
        """Inverse of :meth:`to_dict`."""
        return cls(_num(d["amplitude"]), bool(d["detected"]), _num(d["value"]), str(d["how"]), int(d["evaluations"]))


@dataclass(frozen=True, slots=True)
class MinimumAmplitude:
    """The minimum detectable amplitude of one fault family on one residual.

    Attributes
    ----------
    fault, kind : str
        The fault (S-bar column) and its kind.
    family_index : int
        Index of the fault family in the campaign's ``faults``.
    sign : str
        ``"+"`` or ``"-"``: the sign of the witness at ``bracket_lo`` (the harder sign), "" if none.
    residual : str
        The residual.
    parameter : str
        The fault kind's amplitude parameter, as the campaign names it.
    unit : str
        Unit of the amplitude.
    residual_unit : str
        Unit of theta_j.
    threshold : float
        J_th,j [residual unit].
    amplitude : float
        The minimum detectable amplitude: ``bracket_hi`` (inf: not detected up to ``bracket_lo``;
        nan: not computed, see ``note``).
    bracket_lo, bracket_hi : float
        Not detected at lo (a witness proves it), detected at hi (the search's J^d estimate).
    campaign_amplitude : float
        The smallest amplitude the campaign asks the residual to detect.
    detected_at_campaign_amplitude : bool
        Whether J^d_j >= J_th,j there.
    monotone : bool
        No step was detected below one that was not.
    note : str
        What else to know (non-monotone amplitudes, the cap, why nothing was computed).
    witness : AmplitudeWitness or None
        The scenario below J_th at ``bracket_lo``.
    detect_witness : AmplitudeWitness or None
        The search's worst scenario at ``bracket_hi`` (window minimum >= J_th).
    steps : tuple of AmplitudeStep
        Every amplitude tried, in order.
    evaluations : int
        Points evaluated for this entry (each under every search noise seed).
    """

    fault: str
    kind: str
    family_index: int
    sign: str
    residual: str
    parameter: str
    unit: str
    residual_unit: str
    threshold: float
    amplitude: float
    bracket_lo: float
    bracket_hi: float
    campaign_amplitude: float
    detected_at_campaign_amplitude: bool
    monotone: bool
    note: str
    witness: Optional[AmplitudeWitness]
    detect_witness: Optional[AmplitudeWitness]
    steps: tuple
    evaluations: int

    def to_dict(self) -> dict:
        """JSON-safe form (floats raw: :func:`wcopt.files.export.strict_json` before writing)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["witness"] = self.witness.to_dict() if self.witness else None
        d["detect_witness"] = self.detect_witness.to_dict() if self.detect_witness else None
        d["steps"] = [s.to_dict() for s in self.steps]
        return d

    @classmethod
    def from_dict(cls, d: Mapping) -> "MinimumAmplitude":
        """Inverse of :meth:`to_dict` (also of its strict-JSON form)."""
        kw = dict(d)
        for name in ("threshold", "amplitude", "bracket_lo", "bracket_hi", "campaign_amplitude"):
            kw[name] = _num(kw[name])
        kw["witness"] = AmplitudeWitness.from_dict(d["witness"]) if d.get("witness") else None
        kw["detect_witness"] = AmplitudeWitness.from_dict(d["detect_witness"]) if d.get("detect_witness") else None
        kw["steps"] = tuple(AmplitudeStep.from_dict(s) for s in d["steps"])
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in kw.items() if k in names})


@dataclass(frozen=True, slots=True)
class AmplitudeTable:
    """Minimum detectable amplitudes of a campaign's faults per residual.

    Attributes
    ----------
    entries : tuple of MinimumAmplitude
        One per (fault family, residual with S-bar = 1), in campaign then bank order.
    campaign : str
        The campaign's name.
    thresholds : str
        Where J_th came from (a file, or "given").
    rtol : float
        Relative bracket width asked [-].
    simulations : int
        Scenarios simulated in all.
    wall_time_s : float
        Wall time [s].
    """

    entries: tuple
    campaign: str
    thresholds: str
    rtol: float
    simulations: int
    wall_time_s: float

    def entry(self, fault: str, residual: str) -> MinimumAmplitude:
        """The first entry of ``fault`` on ``residual`` (KeyError if none)."""
        for e in self.entries:
            if e.fault == fault and e.residual == residual:
                return e
        raise KeyError(f"no entry for fault {fault!r} on residual {residual!r}")

    def to_dict(self) -> dict:
        """JSON-safe form (``kind: wcopt-detectability``)."""
        return {"kind": "wcopt-detectability", "schema_version": 1, "campaign": self.campaign,
                "thresholds": self.thresholds, "rtol": self.rtol, "simulations": self.simulations,
                "wall_time_s": self.wall_time_s, "entries": [e.to_dict() for e in self.entries]}

    @classmethod
    def from_dict(cls, d: Mapping) -> "AmplitudeTable":
        """Inverse of :meth:`to_dict` (raises SpecError for another kind of file)."""
        if not isinstance(d, Mapping) or d.get("kind") != "wcopt-detectability":
            raise SpecError("not a wcopt detectability file (kind: wcopt-detectability)")
        try:
            return cls(tuple(MinimumAmplitude.from_dict(e) for e in d["entries"]), str(d["campaign"]),
                       str(d["thresholds"]), float(d["rtol"]), int(d["simulations"]), float(d["wall_time_s"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise SpecError(f"malformed detectability file: {type(exc).__name__}: {exc}") from None


def _num(x) -> float:
    """A float from its strict-JSON form (``"inf"``, ``"-inf"``, None for nan)."""
    return math.nan if x is None else float(x)


# ------------------------------------------------------------------ what the amplitude is

@dataclass(frozen=True, slots=True)
class AmplitudeTarget:
    """One fault family of a campaign and its amplitude parameter.

    Attributes
    ----------
    index : int
        Index in the campaign's ``faults``.
    fault, kind : str
        The fault and its kind.
    column : int
        Its S-bar column.
    parameter : str
        The amplitude parameter as the campaign names it ("" when the kind has none).
    kernel : str
        Its kernel parameter.
    unit : str
        Its unit.
    scale : float
        Kernel value per unit amplitude, before the family's sign (the
        declared factor, times -1 when the campaign gives negative values).
    signed : bool
        The family's sign multiplies it.
    campaign_amplitude : float
        The smallest amplitude the campaign includes (>= 0).
    cap : float
        The largest amplitude tried.
    families : tuple of int
        Indices of its campaign families.
    note : str
        Why it has no amplitude ("" otherwise).
    """

    index: int
    fault: str
    kind: str
    column: int
    parameter: str
    kernel: str
    unit: str
    scale: float
    signed: bool
    campaign_amplitude: float
    cap: float
    families: tuple
    note: str = ""

    def at(self, fam: Family, a: float) -> Family:
        """Family ``fam`` with the amplitude held at ``a`` (its id tagged with it)."""
        sign = -1.0 if fam.id.endswith(":-") and self.signed else 1.0
        keep = [k for k, v in enumerate(fam.variables) if v[0] != self.kernel]
        fixed = {**dict(fam.fixed), self.kernel: self.scale * sign * float(a)}
        return dataclasses.replace(
            fam, id=f"{fam.id}@{self.parameter}={float(a)!r}", fixed=tuple(sorted(fixed.items())),
            variables=tuple(fam.variables[k] for k in keep),
            labels=tuple(fam.labels[k] for k in keep) if fam.labels else (),
            distributions=tuple(fam.distributions[k] for k in keep) if fam.distributions else ())


def _amplitude_parameter(kind):
    """The amplitude parameter of a fault kind: its signed one, else its only one besides onset_s, else None."""
    signed = [p for p in kind.parameters if p.signed]
    if len(signed) == 1:
        return signed[0]
    others = [p for p in kind.parameters if p.name != "onset_s"]
    return others[0] if not signed and len(others) == 1 else None


def amplitude_targets(campaign, model, families) -> list[AmplitudeTarget]:
    """The fault families of a campaign with their amplitude parameters.

    Parameters
    ----------
    campaign : wcopt.spec.Campaign
        The campaign.
    model : a model of the contract
        Its model (the declaration names the amplitude parameters).
    families : sequence of Family
        The campaign's families (:func:`wcopt.scenarios.expand`).

    Returns
    -------
    list of AmplitudeTarget
        One per campaign fault family, in order.
    """
    decl = model.declaration
    out = []
    for jf, flt in enumerate(campaign.faults):
        fams = tuple(k for k, f in enumerate(families) if f.id.rsplit("/", 1)[-1].startswith(f"f{jf}:"))
        fault, kind = decl.fault(flt.fault), decl.fault_kind(flt.kind)
        column = [f.name for f in decl.faults].index(flt.fault)
        p = _amplitude_parameter(kind)
        if p is None:
            out.append(AmplitudeTarget(jf, flt.fault, flt.kind, column, "", "", "", 1.0, False, math.nan, math.nan,
                                       fams, f"fault kind {flt.kind!r} has no single amplitude parameter"))
            continue
        v = flt.values.get(p.name)
        vals = (p.nominal,) if v is None else (tuple(v.values) or (v.min, v.max))
        direction = -1.0 if max(vals, key=abs) < 0 else 1.0
        smallest = max(0.0, min(direction * x for x in vals))
        a0 = smallest if smallest > 0 else max(abs(x) for x in vals)
        bound = p.upper if direction > 0 else -p.lower
        unit = p.unit if p.unit and not any(w in p.unit for w in (",", " or ", "fault unit")) else fault.unit
        note = "" if a0 > 0 else f"the campaign's {p.name} is 0: no amplitude to start from"
        out.append(AmplitudeTarget(jf, flt.fault, flt.kind, column, p.name, p.target, unit, p.factor * direction,
                                   p.signed, a0, min(a0 * 2 ** DOUBLINGS, bound) if a0 > 0 else math.nan, fams,
                                   note))
    return out


# ------------------------------------------------------------------ monotonicity

def monotonicity(steps) -> tuple[bool, str]:
    """Whether detection is monotone in the amplitude over the steps, and the contradiction in words.

    Parameters
    ----------
    steps : iterable of AmplitudeStep
        Amplitudes tried.

    Returns
    -------
    monotone : bool
        No step detected below one not detected.
    text : str
        ``"not monotone: detected at a1 but not at a2 > a1"`` (the widest such pair), or "".
    """
    by_a = sorted(steps, key=lambda s: s.amplitude)
    det = [s.amplitude for s in by_a if s.detected]
    miss = [s.amplitude for s in by_a if not s.detected]
    if not det or not miss or min(det) >= max(miss):
        return True, ""
    return False, f"not monotone: detected at {min(det):.6g} but not at {max(miss):.6g}"


# ------------------------------------------------------------------ one (fault, residual) bisection

class _Pair:
    """The state of one (fault family, residual) bisection: the steps so far and the next amplitude."""

    def __init__(self, target: AmplitudeTarget, j: int, residual: str, threshold: float, rtol: float, scan: int):
        self.target, self.j, self.residual, self.threshold = target, j, residual, threshold
        self.rtol, self.scan = rtol, scan
        self.steps: dict = {}            # amplitude -> AmplitudeStep
        self.proofs: dict = {}           # amplitude -> AmplitudeWitness below J_th (not detected)
        self.best: dict = {}             # amplitude -> the search's worst witness (detected)
        self.points: list = []           # (campaign family index, x): scenarios that were witnesses
        self.checks = 0
        self.last_check: tuple = ()
        self.evaluations = 0

    def signature(self) -> tuple:
        """The steps' outcomes, to tell whether anything changed since the last final check."""
        return tuple(sorted((a, s.detected) for a, s in self.steps.items()))

    def check_due(self) -> bool:
        """Whether the final witness check is to run: the bisection is done and changed since the last one."""
        lo, hi = self.bracket()
        return (self.next() is None and lo is not None and hi is not None and self.checks < _MAX_CHECKS
                and self.last_check != self.signature())

    def bracket(self) -> tuple[float | None, float | None]:
        """(largest amplitude not detected, smallest detected above it); None where there is none."""
        miss = [a for a, s in self.steps.items() if not s.detected]
        lo = max(miss) if miss else None
        det = [a for a, s in self.steps.items() if s.detected and (lo is None or a > lo)]
        return lo, (min(det) if det else None)

    def next(self) -> float | None:
        """The next amplitude to try, or None when the bracket is narrow enough (or nothing is left)."""
        t = self.target
        if t.campaign_amplitude not in self.steps:
            return t.campaign_amplitude
        lo, hi = self.bracket()
        if hi is None:
            top = max(self.steps)
            return min(2 * top, t.cap) if top < t.cap else None
        if 0.0 not in self.steps:
            return 0.0
        for k in range(1, self.scan + 1):
            a = t.campaign_amplitude * k / (self.scan + 1)
            if a not in self.steps:
                return a
        if lo is None or hi - lo <= self.rtol * hi:
            return None
        return 0.5 * (lo + hi)

    def add_point(self, family: int, x) -> None:
        key = (family, tuple(float(v) for v in x))
        if key not in self.points:
            self.points.append(key)

    def result(self, wall_note: str = "") -> MinimumAmplitude:
        """The entry, from the steps."""
        t = self.target
        lo, hi = self.bracket()
        steps = tuple(sorted(self.steps.values(), key=lambda s: s.amplitude))
        mono, text = monotonicity(steps)
        notes = [text] if text else []
        at_a = self.steps.get(t.campaign_amplitude)
        if hi is None:
            amplitude, lo_v, hi_v = math.inf, (lo if lo is not None else math.nan), math.inf
            notes.append(f"not detected up to {lo_v:.6g} {t.unit} (the campaign amplitude x 2^{DOUBLINGS} "
                         f"or the model's bound, whichever is smaller)")
        elif lo is None:
            amplitude, lo_v, hi_v = 0.0, 0.0, 0.0
            notes.append("detected at amplitude 0: the fault kind acts without amplitude")
        else:
            amplitude, lo_v, hi_v = hi, lo, hi
            if at_a is not None and not at_a.detected:
                notes.append(f"not detected at the campaign amplitude {t.campaign_amplitude:.6g} {t.unit}: "
                             f"searched above it by doubling")
        witness = self.proofs.get(lo) if lo is not None else None
        return MinimumAmplitude(t.fault, t.kind, t.index, _sign_of(witness), self.residual, t.parameter, t.unit,
                                "", self.threshold, amplitude, lo_v, hi_v, t.campaign_amplitude,
                                bool(at_a.detected) if at_a is not None else False, mono,
                                "; ".join(n for n in notes + [wall_note] if n), witness,
                                self.best.get(hi) if hi is not None else None, steps, self.evaluations)


def _sign_of(w: AmplitudeWitness | None) -> str:
    if w is None:
        return ""
    return "-" if w.family.endswith(":-") else "+"


# ------------------------------------------------------------------ the driver

class _Round:
    """The families and subproblems of one round (amplitudes differ per pair), with its in-memory store."""

    def __init__(self, plan) -> None:
        self.plan = plan
        self.families: list = []
        self.index: dict = {}
        self.mem: dict = {}

    def family(self, target: AmplitudeTarget, k: int, a: float) -> int:
        """Index of campaign family ``k`` at amplitude ``a`` in this round's families."""
        key = (target.index, k, float(a))
        if key not in self.index:
            self.index[key] = len(self.families)
            self.families.append(target.at(self.plan.families[k], a))
        return self.index[key]

    def lookup(self, fid, x, seed):
        return self.mem.get((fid, tuple(float(v) for v in x), int(seed)))

    def sink(self, rows) -> None:
        for r in rows:
            self.mem[(r.family_id, r.x, r.seed)] = r.values


def _subs(rnd: _Round, pair: _Pair, a: float) -> list:
    """The J^d subproblems of a pair at amplitude ``a`` (families that become identical once a is fixed: one)."""
    seen, out = set(), []
    for k in pair.target.families:
        i = rnd.family(pair.target, k, a)
        f = rnd.families[i]
        key = (f.fixed, f.variables, f.onset, f.window_offset_s)
        if key in seen:
            continue
        seen.add(key)
        out.append((k, Subproblem(f"{f.id}/{pair.residual}:detect", i, pair.j, Side.DETECT)))
    return out


def _concrete(rnd: _Round, fam_i: int, x, seeds, j: int, policy: str) -> tuple[float, int]:
    """(smallest window minimum of theta_j over the seeds, its seed) of one evaluated point."""
    fid = rnd.families[fam_i].id
    vals = [(bound_view(rnd.mem[(fid, tuple(float(v) for v in x), int(s))], policy).window_min[j], int(s))
            for s in seeds]
    return min(vals, key=lambda v: (v[0] if not math.isnan(v[0]) else math.inf))


def _witness(rnd: _Round, plan, pair: _Pair, k: int, x, seed: int, a: float, value: float) -> AmplitudeWitness:
    fam = dataclasses.replace(rnd.families[rnd.family(pair.target, k, a)], id=plan.families[k].id)
    t = pair.target
    desc = (fam.describe(x) + f"; {t.fault}.{t.parameter} {'-' if _sign_of_id(fam.id, t) else ''}{a:.6g} "
            f"{t.unit}; noise seed {seed}")
    return AmplitudeWitness(plan.families[k].id, tuple(float(v) for v in x), int(seed), float(a), float(value), desc)


def _sign_of_id(fid: str, t: AmplitudeTarget) -> bool:
    """Whether the family's sign makes the kernel value negative (for the description)."""
    neg = fid.endswith(":-") and t.signed
    return neg != (t.scale < 0)


class _Driver:
    """Runs every pair's steps round by round: cheap witness checks batched, then the searches in lock step."""

    def __init__(self, plan, campaign, cfg, progress) -> None:
        self.plan, self.campaign, self.cfg, self.progress = plan, campaign, cfg, progress
        self.sim = plan.model.simulator()
        self.policy = getattr(campaign, "on_divergence", "exclude")
        self.simulations = 0

    def evaluator(self, rnd: _Round) -> Evaluator:
        return Evaluator(self.sim, self.campaign, rnd.families, rnd.lookup, rnd.sink, self.cfg.seeds)

    def run(self, pairs: list) -> None:
        active = list(pairs)
        n_round = 0
        while active:
            n_round += 1
            stepping = [(p, a) for p in active if (a := p.next()) is not None]
            checking = [p for p in active if p.check_due()]
            self.progress(f"detectability: round {n_round}: {len(stepping)} amplitude step(s), "
                          f"{len(checking)} final check(s)")
            rnd = _Round(self.plan)
            for p in checking:
                p.checks += 1
                p.last_check = p.signature()
            rejected = self._cheap(rnd, stepping, checking)
            self._search(rnd, [(p, a) for p, a in stepping if p not in rejected])
            self.simulations += len(rnd.mem)
            active = [p for p in active if p.next() is not None or p.check_due()]

    def _cheap(self, rnd: _Round, stepping, checking) -> set:
        """Evaluate the pairs' earlier witnesses at their new amplitudes (and, for the final check, at
        every detected one); mark the steps they decide. Returns the pairs whose step needs no search."""
        asks = [(p, a, k, x) for p, a in stepping for k, x in p.points]
        asks += [(p, a, k, x) for p in checking for a, s in sorted(p.steps.items()) if s.detected
                 for k, x in p.points]
        if not asks:
            return set()
        requests = [(Subproblem("check", rnd.family(p.target, k, a), p.j, Side.DETECT),
                     np.array(x, dtype=float).reshape(1, -1)) for p, a, k, x in asks]
        self.evaluator(rnd).many(requests)
        lowest: dict = {}          # (pair, amplitude) -> (value, k, x, seed), the lowest witness below J_th
        for p, a, k, x in asks:
            p.evaluations += len(self.cfg.seeds)
            value, seed = _concrete(rnd, rnd.family(p.target, k, a), x, self.cfg.seeds, p.j, self.policy)
            key = (id(p), a)
            if value < p.threshold and (key not in lowest or value < lowest[key][1]):
                lowest[key] = (p, value, k, x, seed)
        rejected: set = set()
        for (_, a), (p, value, k, x, seed) in lowest.items():
            step = p.steps.get(a)          # None: a new step; detected: the check overturns a search
            p.steps[a] = AmplitudeStep(a, False, value, "witness" if step is None else "check",
                                       0 if step is None else step.evaluations)
            p.proofs[a] = _witness(rnd, self.plan, p, k, x, seed, a, value)
            p.best.pop(a, None)
            rejected.add(p)
        return rejected

    def _search(self, rnd: _Round, todo) -> None:
        """The worst-case J^d searches of the pairs' steps, all in lock step."""
        if not todo:
            return
        jobs = [(p, a, _subs(rnd, p, a)) for p, a in todo]
        flat = [(p, a, k, sub) for p, a, subs in jobs for k, sub in subs]
        searches = [functools.partial(solve, sub, rnd.families[sub.family], opt=self.campaign.optimizer, cfg=self.cfg)
                    for _, _, _, sub in flat]
        results = lock_step(self.evaluator(rnd), searches)
        n_seeds = len(self.cfg.seeds)
        per: dict = {}
        for (p, a, k, sub), res in zip(flat, results):
            per.setdefault(id(p), (p, a, []))[2].append((k, sub, res))
        for p, a, items in per.values():
            evals = sum(res.evaluations for _, _, res in items) * n_seeds
            p.evaluations += evals
            k, sub, res = min(items, key=lambda it: it[2].fun)
            value, seed = _concrete(rnd, sub.family, res.x, self.cfg.seeds, p.j, self.policy)
            for kk, _, r in items:
                p.add_point(kk, r.x)
            w = _witness(rnd, self.plan, p, k, res.x, seed, a, value)
            detected = bool(res.fun >= p.threshold)
            p.steps[a] = AmplitudeStep(a, detected, float(res.fun), "search", evals)
            (p.best if detected else p.proofs)[a] = w


# ------------------------------------------------------------------ the API

def _thresholds(thresholds, residuals, units=None, evaluation=None) -> tuple[dict, str]:
    """J_th by residual name from a ThresholdSet, a thresholds.yaml path or a mapping; and where they came from.

    A set (or file) must be of the model's residuals and units and, where its
    provenance records them, of the campaign's weights (eq. 16): J_th of
    another theta is no threshold of this one.
    """
    from wcopt.thresholds import ThresholdSet
    if isinstance(thresholds, (str, Path)):
        from wcopt.files.export import read_thresholds
        path = Path(thresholds)
        if not path.is_file():
            raise SpecError(f"{path}: no such thresholds file (give the thresholds.yaml of a finished `wcopt run`)")
        try:
            return _thresholds(read_thresholds(path), residuals, units, evaluation)[0], str(path)
        except SpecError as exc:
            text = str(exc)
            raise SpecError(text if str(path) in text else f"{path}: {text}") from None
    if isinstance(thresholds, ThresholdSet):
        given = {r.residual: float(r.threshold) for r in thresholds.residuals}
        source = "thresholds set"
        if not set(given) - set(residuals):
            _check_set(thresholds, units, evaluation)
    elif isinstance(thresholds, Mapping):
        given, source = {str(k): float(v) for k, v in thresholds.items()}, "given"
    else:
        raise SpecError(f"thresholds: expected a ThresholdSet, a thresholds.yaml path or a mapping, "
                        f"got {type(thresholds).__name__}")
    unknown = sorted(set(given) - set(residuals))
    if unknown:
        raise SpecError(f"thresholds: residual(s) {', '.join(unknown)} not in the model (it has "
                        f"{', '.join(residuals)})")
    return given, source


def _check_set(ts, units, evaluation) -> None:
    """Refuse a set of other residual units, or placed at other weights alpha, beta, gamma than ``evaluation``."""
    for r in ts.residuals:
        want = (units or {}).get(r.residual)
        if want is not None and r.unit and want and r.unit != want:
            raise SpecError(f"thresholds: residual {r.residual} is in {r.unit}, the model's in {want}: the "
                            "thresholds of another model")
    placed = (getattr(ts.provenance, "evaluation", None) or {}) if evaluation is not None else {}
    names = ("alpha", "beta", "gamma")
    if all(isinstance(placed.get(n), (int, float)) for n in names):
        theirs = tuple(float(placed[n]) for n in names)
        ours = tuple(float(getattr(evaluation, n)) for n in names)
        if theirs != ours:
            raise SpecError(f"thresholds: placed at alpha, beta, gamma = {', '.join(f'{v:g}' for v in theirs)}, "
                            f"but the campaign evaluates theta (eq. 16) at {', '.join(f'{v:g}' for v in ours)}: "
                            "J_th of another theta; give the thresholds.yaml of a run with the campaign's weights")


def _check_args(campaign, faults, rtol: float, scan: int) -> None:
    if not (isinstance(rtol, (int, float)) and math.isfinite(rtol) and 0 < rtol < 1):
        raise SpecError(f"rtol: must be a number in (0, 1), got {rtol!r}")
    if not isinstance(scan, int) or scan < 0:
        raise SpecError(f"scan: must be an integer >= 0, got {scan!r}")
    names = [f.fault for f in campaign.faults]
    for f in faults or ():
        if f not in names:
            raise SpecError(f"faults: the campaign has no fault {f!r}; it has {', '.join(names) or 'none'}")


def minimum_amplitudes(campaign, campaign_path, thresholds, *, faults=None, rtol: float = 0.005,
                       progress: Callable[[str], None] | None = None, quick: bool = False,
                       scan: int = 0) -> AmplitudeTable:
    """The minimum detectable amplitude of each fault of a campaign on each residual that must detect it.

    Parameters
    ----------
    campaign : wcopt.spec.Campaign or path
        The campaign (a path is loaded).
    campaign_path : path or None
        Its file (the model path is relative to its folder); None: ``campaign`` is the path.
    thresholds : ThresholdSet, path or mapping of str to float
        J_th per residual [residual unit]: a finished run's thresholds, its
        ``thresholds.yaml``, or ``{residual: J_th}``. Residuals without a
        (finite) threshold are skipped with a note.
    faults : sequence of str, optional
        Only these faults (default: every fault family of the campaign).
    rtol : float
        Stop when the bracket is narrower than ``rtol * hi`` [-], in (0, 1).
    progress : callable, optional
        ``progress(message)``, once per round.
    quick : bool
        Quick search settings (:func:`wcopt.search.settings`): a smoke test.
    scan : int
        Amplitudes ``A k / (scan + 1)``, k = 1..scan, also tried (worst-case
        steps) before the bisection: a check of monotonicity below the
        campaign amplitude A.

    Returns
    -------
    AmplitudeTable
        One entry per fault family and residual with S-bar = 1.

    Raises
    ------
    SpecError
        A fault the campaign does not have, ``rtol`` outside (0, 1), a
        missing or malformed thresholds file, thresholds of residuals the
        model does not have.
    """
    from wcopt.spec import Campaign, load_campaign
    from wcopt.worstcase import plan_campaign
    t0 = time.perf_counter()
    if not isinstance(campaign, Campaign):
        campaign_path = Path(campaign if campaign_path is None else campaign_path)
        campaign = load_campaign(campaign_path)
    _check_args(campaign, faults, rtol, scan)
    say = progress or (lambda message: None)
    plan = plan_campaign(campaign, Path(campaign_path), quick)
    residuals = tuple(plan.model.residuals)
    units = dict(zip(residuals, getattr(plan.model, "residual_units", ("",) * len(residuals))))
    th, source = _thresholds(thresholds, residuals, units, campaign.evaluation)
    pairs, skipped = [], []
    for t in amplitude_targets(campaign, plan.model, plan.families):
        if faults and t.fault not in faults:
            continue
        for j, r in enumerate(residuals):
            if int(plan.S[j, t.column]) != 1:
                continue
            thr = th.get(r, math.nan)
            why = t.note or ("" if math.isfinite(thr) and thr > 0 else f"residual {r} has no threshold")
            if why:
                skipped.append((t, r, thr, why))
            else:
                pairs.append(_Pair(t, j, r, thr, rtol, scan))
    driver = _Driver(plan, campaign, settings(campaign, quick), say)
    driver.run(pairs)
    entries = {(p.target.index, p.residual): dataclasses.replace(p.result(), residual_unit=units.get(p.residual, ""))
               for p in pairs}
    for t, r, thr, why in skipped:
        entries[(t.index, r)] = MinimumAmplitude(t.fault, t.kind, t.index, "", r, t.parameter, t.unit,
                                                 units.get(r, ""), thr, math.nan, math.nan, math.nan,
                                                 t.campaign_amplitude, False, True, why, None, None, (), 0)
    order = {r: j for j, r in enumerate(residuals)}
    ordered = tuple(entries[k] for k in sorted(entries, key=lambda k: (k[0], order[k[1]])))
    return AmplitudeTable(ordered, campaign.name, source, float(rtol), driver.simulations,
                          time.perf_counter() - t0)


def format_table(table: AmplitudeTable) -> str:
    """The table as text: per fault and residual, the amplitude, its bracket and the notes.

    Parameters
    ----------
    table : AmplitudeTable
        The result of :func:`minimum_amplitudes`.

    Returns
    -------
    str
        One line per entry, a header and a closing line with the cost.
    """
    lines = [f"minimum detectable amplitude (J^d_j(a) >= J_th,j over the campaign's scenarios; bracket "
             f"[not detected: a witness, detected: the search's J^d]), campaign {table.campaign}",
             f"{'fault':8} {'kind':9} {'residual':8} {'amplitude':>11} {'bracket':>25} {'campaign':>10} "
             f"{'unit':6} {'evals':>7}  note"]
    for e in table.entries:
        br = f"[{e.bracket_lo:.5g}, {e.bracket_hi:.5g}]"
        lines.append(f"{e.fault:8} {e.kind:9} {e.residual:8} {e.amplitude:>11.5g} {br:>25} "
                     f"{e.campaign_amplitude:>10.4g} {e.unit:6} {e.evaluations:>7}  {e.note}")
    lines.append(f"{table.simulations} simulations, {table.wall_time_s:.1f} s, rtol {table.rtol:g}")
    return "\n".join(lines) + "\n"
