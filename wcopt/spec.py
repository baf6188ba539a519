"""Campaign specification: YAML -> frozen, validated pydantic models.

Only this module imports ``yaml`` and ``pydantic``. :func:`load_campaign`
reads with ``yaml.safe_load``, validates with ``extra="forbid"`` and reports
the first problems as ``file:line: field.path: message``. Validators are
pure: the model file named in the campaign is checked later, by the runner.

One schema for every model (version 2). A value is a number (fixed),
``{min, max}`` (a continuous search variable) or a list of numbers (a
discrete set: one family per value). Parameter, manoeuvre, fault and
operating-point names are the model's own (:mod:`wcopt.contract`); they are
checked against the model when the campaign is expanded
(:func:`wcopt.scenarios.expand`), with the same ``file:line: field`` errors.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Annotated, Literal, Optional, Union, get_args

import yaml
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, field_validator, model_validator

from wcopt.errors import CampaignError

__all__ = ["DetectionSearch", "Tuning", "TUNING_OBJECTIVES", "Value", "Evaluation", "Maneuver", "FaultFamily", "OperatingPointCell", "DetectionWindow", "Coverage", "Distribution", "Noise",
           "ThresholdPolicy", "Optimizer", "Campaign", "load_campaign", "campaign_hash", "locate_error"]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    @field_validator("*", mode="before")
    @classmethod
    def _no_coercion(cls, v, info):
        """A number is a number and a boolean a boolean: no ``true`` for 1.0, no ``'60'`` for 60."""
        field = cls.model_fields.get(info.field_name)
        kinds = set(get_args(field.annotation)) | {field.annotation} if field is not None else set()
        if kinds & {float, int} and bool not in kinds and isinstance(v, (bool, str)):
            raise ValueError(f"expected a number, got {v!r}")
        if kinds & {bool} and not kinds & {float, int, str} and not isinstance(v, bool):
            raise ValueError(f"expected true or false, got {v!r}")
        if str in kinds and isinstance(v, (bytes, bytearray)):     # pydantic would decode them
            raise ValueError("expected text, got bytes")
        return v


class Distribution(_Strict):
    """How ``wcopt validate`` draws a search variable inside its box (the search worst-cases the whole box).

    ``uniform`` (the default without a distribution); ``normal``: a normal
    law of ``mean`` and ``std`` truncated to the box; ``triangular``: peak at
    ``mode``. Units: the parameter's.
    """

    kind: Literal["uniform", "normal", "triangular"] = Field(description="The law.")
    mean: Optional[float] = Field(None, description="normal: mean.")
    std: Optional[float] = Field(None, gt=0, description="normal: standard deviation (> 0).")
    mode: Optional[float] = Field(None, description="triangular: the peak.")

    @model_validator(mode="after")
    def _check(self):
        need = {"uniform": (), "normal": ("mean", "std"), "triangular": ("mode",)}[self.kind]
        for name in ("mean", "std", "mode"):
            v = getattr(self, name)
            if name in need and (v is None or not math.isfinite(v)):
                raise ValueError(f"a {self.kind} distribution needs a finite {name}")
            if name not in need and v is not None:
                raise ValueError(f"a {self.kind} distribution takes no {name}")
        return self

    def ppf(self, u: float, lo: float, hi: float) -> float:
        """The value of quantile ``u`` in [0, 1) of this law on the box [lo, hi]."""
        if self.kind == "uniform" or lo == hi:
            return lo + (hi - lo) * u
        if self.kind == "triangular":
            assert self.mode is not None          # the validator requires it
            c = (self.mode - lo) / (hi - lo)
            return lo + (hi - lo) * (math.sqrt(u * c) if u < c else 1 - math.sqrt((1 - u) * (1 - c)))
        from scipy.stats import truncnorm
        assert self.mean is not None and self.std is not None      # the validator requires them
        a, b = (lo - self.mean) / self.std, (hi - self.mean) / self.std
        return float(min(max(truncnorm.ppf(u, a, b, loc=self.mean, scale=self.std), lo), hi))


def _value_file_schema(schema: dict) -> None:
    """JSON Schema of a value as files write it: a number, a list of numbers or ``{min, max, ...}``."""
    obj = {k: schema.pop(k) for k in list(schema) if k not in ("title", "description")}
    obj["properties"].pop("values", None)       # a set is written as a list, not {values: ...}
    schema["anyOf"] = [{"type": "number"}, {"type": "array", "items": {"type": "number"}, "minItems": 1}, obj]


def _flat_file_schema(fixed: tuple):
    """``json_schema_extra`` of a model whose file form is flat: ``fixed`` keys, the rest are its values."""
    def edit(schema: dict) -> None:
        schema["additionalProperties"] = schema["properties"].pop("values")["additionalProperties"]
        schema["required"] = [k for k in schema.get("required", []) if k in fixed]
    return edit


class Value(_Strict):
    """A number (fixed), ``{min, max}`` (a search variable) or a list (a set: one family per value)."""

    model_config = ConfigDict(extra="forbid", frozen=True, json_schema_extra=_value_file_schema)

    min: float = Field(description="Lower bound (unit of the parameter).")
    max: float = Field(description="Upper bound (unit of the parameter).")
    values: tuple[float, ...] = Field((), description="A discrete set; each value makes its own families.")
    distribution: Optional[Distribution] = Field(None, description="How `wcopt validate` draws it in the box "
                                                                   "(default uniform).")

    @model_validator(mode="before")
    @classmethod
    def _coerce(cls, v):
        if isinstance(v, (bool, str)) or v is None:
            raise ValueError(f"expected a number, a list of numbers or {{min, max}}, got {v!r}")
        if isinstance(v, (int, float)):
            return {"min": v, "max": v}
        if isinstance(v, (list, tuple)):
            if len(v) == 0 or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in v):
                raise ValueError("a list must hold one or more numbers")
            vals = sorted(set(float(x) for x in v))
            return {"min": vals[0], "max": vals[-1], "values": vals if len(vals) > 1 else ()}
        if isinstance(v, dict) and "values" in v:
            raise ValueError("a set is written as a list of numbers, not {values: ...}")
        return v

    @model_validator(mode="after")
    def _check(self):
        if not all(math.isfinite(x) for x in (self.min, self.max) + tuple(self.values)):
            raise ValueError("values must be finite")
        if self.min > self.max:
            raise ValueError(f"empty range: min {self.min} > max {self.max}")
        if not math.isfinite(self.max - self.min):
            raise ValueError(f"range [{self.min:g}, {self.max:g}] is wider than a float can hold")
        d = self.distribution
        if d is not None:
            if self.min == self.max or self.values:
                raise ValueError("a distribution needs a range {min, max}, not a number or a list")
            inside = {"normal": d.mean, "triangular": d.mode}.get(d.kind)
            if inside is not None and not self.min <= inside <= self.max:
                raise ValueError(f"the distribution's {'mean' if d.kind == 'normal' else 'mode'} {inside:g} "
                                 f"is outside the box [{self.min:g}, {self.max:g}]")
        return self

    @property
    def is_fixed(self) -> bool:
        """A single value."""
        return self.min == self.max and not self.values

    @property
    def is_set(self) -> bool:
        """A discrete set (families), not a search variable."""
        return bool(self.values)


class Evaluation(_Strict):
    """Narendra evaluation weights of eq. (16), the same for all residuals."""

    alpha: float = Field(0.2, ge=0, le=1e6, description="Weight of |r| [-].")
    beta: float = Field(0.2, ge=0, le=1e6, description="Weight of the forgetting integral [1/s].")
    gamma: float = Field(0.2, gt=0, le=1e6, description="Forgetting factor [1/s].")


def _gather(data, keep: tuple, into: str = "values"):
    """Move every key of a mapping but ``keep`` under ``into`` (flat YAML, typed model)."""
    if not isinstance(data, dict) or into in data:
        return data
    return {**{k: v for k, v in data.items() if k in keep}, into: {k: v for k, v in data.items() if k not in keep}}


class Maneuver(_Strict):
    """A manoeuvre family: a kind the model declares and values of its parameters."""

    model_config = ConfigDict(extra="forbid", frozen=True,
                              json_schema_extra=_flat_file_schema(("kind",)))

    kind: str = Field(min_length=1, description="Manoeuvre kind, as the model declares it.")
    values: dict[str, Value] = Field(default_factory=dict, description="Its parameters (model units).")

    @model_validator(mode="before")
    @classmethod
    def _flat(cls, d):
        return _gather(d, ("kind",))


class FaultFamily(_Strict):
    """A fault family: a fault (S-bar column), a kind it may take, signs and parameter values."""

    model_config = ConfigDict(extra="forbid", frozen=True, json_schema_extra=_flat_file_schema(
        ("fault", "kind")))

    fault: str = Field(min_length=1, description="Fault (S-bar column), as the model declares it.")
    kind: str = Field(min_length=1, description="Fault kind, as the model declares it.")
    signs: tuple[Literal[-1, 1], ...] = Field((1,), min_length=1, description="Signs of the signed parameters.")
    values: dict[str, Value] = Field(default_factory=dict, description="Its parameters (model units).")

    @model_validator(mode="before")
    @classmethod
    def _flat(cls, d):
        return _gather(d, ("fault", "kind", "signs"))


def _scalar(v):
    """A finite number or a name: an operating-point field or option."""
    if isinstance(v, bool) or not isinstance(v, (int, float, str)):
        raise ValueError(f"expected a number or a name, got {v!r}")
    if isinstance(v, float) and not math.isfinite(v):
        raise ValueError("must be finite")
    return v


_Scalar = Annotated[Union[float, str], BeforeValidator(_scalar)]


class OperatingPointCell(_Strict):
    """An operating point: a name and the fields the model trims on."""

    model_config = ConfigDict(extra="forbid", frozen=True, json_schema_extra=_flat_file_schema(("name",)))

    name: str = Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.+-]+$", description="Cell name.")
    values: dict[str, _Scalar] = Field(default_factory=dict, description="Fields (model units) or named options.")

    @model_validator(mode="before")
    @classmethod
    def _flat(cls, d):
        return _gather(d, ("name",))


class DetectionWindow(_Strict):
    """Window after the fault onset over which J^d takes the smallest theta."""

    delay_s: float = Field(1.0, ge=0, le=3600, description="Detection delay after onset [s].")
    length_s: float = Field(10.0, gt=0, le=3600, description="Window length after the delay [s].")


class Coverage(_Strict):
    """What the bounds cover of the random inputs (noise, turbulence).

    At each point that defines a bound, ``n = ceil(ln beta / ln(1 - p))``
    fresh realizations confirm it: J^f is at least the upper p-quantile of
    sup theta over the noise there (J^d at most the lower one) with
    confidence 1 - beta.
    """

    p: float = Field(0.01, gt=0, lt=1, description="Per-scenario exceedance probability covered [-].")
    beta: float = Field(1e-3, gt=0, lt=1, description="Risk of the confirmation; confidence 1 - beta [-].")
    candidates: int = Field(2, ge=1, le=50, description="Best points confirmed per residual and bound.")

    @property
    def realizations(self) -> int:
        """Fresh realizations per confirmed point, ``ceil(ln beta / ln(1 - p))``."""
        return math.ceil(math.log(self.beta) / math.log1p(-self.p) - 1e-9)


class Noise(_Strict):
    """Random inputs (sensor noise, turbulence): the model's standard deviations times ``scale``.

    The search evaluates each point under ``realizations`` noise seeds,
    ``seed .. seed + realizations - 1``, the same for every point (common
    random numbers: the objective is deterministic) and takes the worst of
    them; ``coverage`` then confirms the points that define the bounds with
    fresh seeds.
    """

    scale: float = Field(1.0, ge=0, le=1e3, description="Multiplier of the model's noise std [-] (0: off).")
    seed: int = Field(1, ge=0, lt=2**62, description="First noise seed of the search.")
    realizations: int = Field(2, ge=1, le=64, description="Noise realizations per searched point (common to all).")
    coverage: Coverage = Field(default_factory=Coverage, description="Confirmation of the bounds with fresh noise.")

    @property
    def search_seeds(self) -> tuple[int, ...]:
        """The search's noise seeds."""
        return tuple(range(self.seed, self.seed + self.realizations))


class ThresholdPolicy(_Strict):
    """How a threshold is placed in (J^f, J^d]."""

    kind: Literal["midpoint", "safety_factor"] = Field("midpoint", description="Placement rule.")
    factor: float = Field(1.2, gt=1.0, le=1e6, description="safety_factor: J_th = factor * J^f [-].")


class Optimizer(_Strict):
    """Global optimizer settings for every subproblem."""

    method: Literal["direct-l", "batched-direct-l", "crs2", "mlsl", "isres", "differential_evolution", "dual_annealing",
                    "monte_carlo", "latin_hypercube", "grid"] = Field("direct-l", description="Algorithm (wcopt.optimize).")
    budget: int = Field(60, ge=1, le=100000, description="Points per subproblem and restart.")
    restarts: int = Field(2, ge=1, le=20, description="Independent runs per subproblem, at least (seeds 0, 1, ...).")
    max_restarts: int = Field(4, ge=1, le=50, description="More runs while the best two disagree, up to this many.")
    tolerance: float = Field(0.02, gt=0, le=1, description="Converged: the best two runs agree within this share [-].")
    polish: bool = Field(True, description="Local polish (BOBYQA) of the best point.")

    @model_validator(mode="after")
    def _check(self):
        if self.max_restarts < self.restarts:
            raise ValueError(f"max_restarts ({self.max_restarts}) must be >= restarts ({self.restarts})")
        return self


class AdaptiveGain(_Strict):
    """One adapted residual at a given gain: J_th(t) = J_0 + c theta_rho(t) (written by wcopt's choice)."""

    residual: str = Field(min_length=1, description="The residual r_j.")
    signal: str = Field(min_length=1, description="The measured signal rho (declared by the model).")
    c: float = Field(ge=0.0, le=1e12, description="Gain c >= 0 [residual unit / signal unit].")


class Adaptive(_Strict):
    """Adaptive thresholds J_th,j(t) = J_0,j + c_j theta_rho(t) where no constant threshold exists (issue 22).

    After the constant campaign, wcopt tries each signal on each residual
    named (default: those without a constant threshold): it chooses the
    gain c >= 0 with the largest margin J^d(c) - J^f(c) over ``points``
    gains, on every point the constant search evaluated, then searches the
    worst cases of theta_j - c theta_rho at that gain as it searches any bound.
    """

    signals: tuple[str, ...] = Field(min_length=1, description="Measured signals to try (the model's `measured`).")
    residuals: tuple[str, ...] = Field((), description="Residuals to adapt; empty: those with no constant threshold.")
    points: int = Field(13, ge=3, le=65, description="Gains tried per residual and signal, 0 to twice the gain "
                        "that cancels the constant J^f witness [-].")
    gains: tuple[AdaptiveGain, ...] = Field((), description="The gains to bound (written by wcopt for the "
                                            "adapted run; empty: choose them).")


#: The default of ``on_divergence``: a diverged scenario is outside the envelope the thresholds cover.
ON_DIVERGENCE_DEFAULT: Literal["fail", "exclude", "worst"] = "exclude"


class Schedule(_Strict):
    """Scheduled thresholds: a constant J_th per value of the fields the flight software schedules on.

    The campaign's operating-point cells are grouped by their values of
    ``over``; each group's bounds are those of its cells' families (taken
    from the constant search, no more simulation).
    """

    over: tuple[str, ...] = Field(min_length=1, description="Operating-point fields the schedule is indexed by "
                                  "(each must take at least two values over the cells).")


class DetectionSearch(_Strict):
    """The search of the worst-case detection times (issue 23), after the bounds, at the thresholds placed.

    Per fault family and residual that must detect its fault (S-bar = 1),
    and for the fault's isolation (eq. 19): the sup over the family's box
    of the time from the onset to the first theta_j >= J_th,j, searched as
    any bound (the campaign's method, seeded restarts) under the search's
    noise realizations. Not part of the store's identity: it changes no
    row of the bounds.
    """

    budget: int = Field(40, ge=1, le=100000, description="Points per search and restart.")
    restarts: int = Field(2, ge=1, le=20, description="Independent runs per search, at least.")
    max_restarts: int = Field(3, ge=1, le=50, description="More runs while the best two disagree, up to this many.")

    @model_validator(mode="after")
    def _check(self):
        if self.max_restarts < self.restarts:
            raise ValueError(f"max_restarts ({self.max_restarts}) must be >= restarts ({self.restarts})")
        return self


#: What ``wcopt tune`` can optimize: the normalized margin (maximized) and a worst-case time (minimized).
TUNING_OBJECTIVES = ("normalized_margin", "detection_time", "isolation_time")


class Tuning(_Strict):
    """Co-tuning of the evaluation weights (eq. 16) and the detection delay (``wcopt tune``, issue 23).

    Each of ``alpha``, ``beta``, ``gamma`` and ``delay_s`` is a range
    ``{min, max}`` searched, a number held fixed, or absent (the campaign's
    own value). The weights are the bank's (one alpha, beta, gamma for every
    residual, as the kernel evaluates them). The two objectives are the
    smallest normalized margin (J^d - J^f) / J^d over the residuals, to
    maximize, and the worst-case detection (or isolation) time, to minimize.
    """

    alpha: Optional[Value] = Field(None, description="Range of alpha [-] (absent: the campaign's).")
    beta: Optional[Value] = Field(None, description="Range of beta [1/s] (absent: the campaign's).")
    gamma: Optional[Value] = Field(None, description="Range of gamma [1/s], > 0 (absent: the campaign's).")
    delay_s: Optional[Value] = Field(None, description="Range of the detection delay [s] (absent: the campaign's).")
    objectives: tuple[Literal["normalized_margin", "detection_time", "isolation_time"], ...] = Field(
        ("normalized_margin", "detection_time"), description="normalized_margin and one worst-case time.")
    points: int = Field(20, ge=2, le=500, description="Points of the front verified by a worst-case campaign each.")
    population: int = Field(48, ge=4, le=2000, description="Screening: NSGA-II population.")
    generations: int = Field(40, ge=1, le=2000, description="Screening: NSGA-II generations.")
    pool: int = Field(8, ge=1, le=1000, description="Screening: best points per subproblem replayed [-].")
    seed: int = Field(1, ge=0, lt=2**31, description="Seed of the screening.")

    @model_validator(mode="after")
    def _check(self):
        for name, low, strict, high in (("alpha", 0.0, False, 1e6), ("beta", 0.0, False, 1e6),
                                        ("gamma", 0.0, True, 1e6), ("delay_s", 0.0, False, 3600.0)):
            v = getattr(self, name)           # high: as evaluation.* and detection_window.delay_s allow
            if v is None:
                continue
            if v.values:
                raise ValueError(f"{name}: a range {{min, max}} or a number, not a list")
            if v.min < low or (strict and v.min <= low):
                raise ValueError(f"{name}: min {v.min:g} must be {'>' if strict else '>='} {low:g}"
                                 + (" (gamma is a forgetting rate [1/s])" if name == "gamma" else ""))
            if v.max > high:
                raise ValueError(f"{name}: max {v.max:g} must be <= {high:g} (as "
                                 f"{'detection_window' if name == 'delay_s' else 'evaluation'}.{name})")
        obj = self.objectives
        if len(obj) != 2 or len(set(obj)) != 2 or "normalized_margin" not in obj:
            raise ValueError(f"objectives: normalized_margin and one of detection_time, isolation_time "
                             f"(got {list(obj)})")
        if all(getattr(self, n) is None or getattr(self, n).is_fixed for n in ("alpha", "beta", "gamma", "delay_s")):
            raise ValueError("nothing to tune: give a range {min, max} for at least one of alpha, beta, gamma, "
                             "delay_s")
        return self

    @property
    def time_objective(self) -> str:
        """The time objective: ``detection_time`` or ``isolation_time``."""
        return next(o for o in self.objectives if o != "normalized_margin")


class Campaign(_Strict):
    """A worst-case threshold campaign on any model (schema version 2).

    Parameters, manoeuvre and fault kinds and operating-point fields are
    named as the model declares them (:mod:`wcopt.contract`) and checked
    against it when the campaign is expanded.
    """

    version: Literal[2] = Field(description="Campaign schema version.")
    name: str = Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$",
                      description="Campaign name (letters, digits, _ . + -; the default output folder).")
    description: str = Field("", max_length=10000, description="Free text.")
    model: str = Field(min_length=1, description="Model file, 'path.py[:function]', relative to the campaign file.")
    duration_s: float = Field(20.0, gt=0, le=3600.0, description="Simulated time per scenario [s].")
    evaluation: Evaluation = Field(default_factory=Evaluation, description="Narendra weights.")
    designed_matrix: Optional[tuple[tuple[Literal[-1, 0, 1], ...], ...]] = Field(
        None, description="Designed S-bar (rows residuals, columns the model's faults); default: the model's.")
    operating_points: tuple[OperatingPointCell, ...] = Field((), description="Operating points (if the model has them).")
    parameters: dict[str, Value] = Field(default_factory=dict, description="Uncertain model parameters.")
    maneuvers: tuple[Maneuver, ...] = Field((), description="Manoeuvre (command) families; none: the model's defaults.")
    faults: tuple[FaultFamily, ...] = Field(min_length=1, description="Fault families.")
    noise: Noise = Field(default_factory=Noise, description="Random inputs and what the bounds cover of them.")
    detection_window: DetectionWindow = Field(default_factory=DetectionWindow, description="Detection window.")
    threshold_policy: ThresholdPolicy = Field(default_factory=ThresholdPolicy, description="Threshold placement.")
    optimizer: Optimizer = Field(default_factory=Optimizer, description="Optimizer settings.")
    on_divergence: Literal["fail", "exclude", "worst"] = Field(ON_DIVERGENCE_DEFAULT, description=(
        "What a scenario whose simulation diverges (non-finite state: the model left its valid domain, or the "
        "aircraft was lost) means for the bounds. 'fail': the run stops at the first one (exit 2; what was "
        "simulated stays in the store). 'exclude' (the default): it is part of neither bound, every bound says "
        "how many it excludes, and the run reports where the envelope diverged; the thresholds cover the "
        "envelope in which the FDI must work, and a diverged scenario lies outside it. 'worst': it counts as an "
        "unbounded theta: J^f = inf (no constant threshold) for every residual that must not fire on its "
        "family, a detection for every residual that must fire."))
    adaptive: Optional[Adaptive] = Field(None, description="Adaptive thresholds where no constant one exists.")
    schedule: Optional[Schedule] = Field(None, description="Thresholds scheduled over operating-point fields.")
    detection_time: Optional[DetectionSearch] = Field(None, description="Worst-case detection and isolation "
                                                      "times at the thresholds (not part of the store's identity).")
    tuning: Optional[Tuning] = Field(None, description="Ranges and objectives of `wcopt tune` (not part of the "
                                     "store's identity).")

    @model_validator(mode="after")
    def _check(self):
        names = [c.name for c in self.operating_points]
        if len(set(names)) != len(names):
            raise ValueError(f"operating point names must be unique: {names}")
        if self.designed_matrix is not None and len({len(r) for r in self.designed_matrix}) > 1:
            raise ValueError("designed_matrix rows have different lengths")
        return self


#: Keys that only a version-1 campaign has, and what replaces them.
_V1_KEYS = {"kind": "drop it (one schema for every model; plant scales go under parameters:)",
            "uncertainty": "name the model's parameters under parameters:", "commands": "call them maneuvers:",
            "horizon": "use duration_s (the sample time is the model's)", "search": "use optimizer:",
            "turbulence": "give it per operating point (turbulence: light)"}


def _old_style(data: dict) -> str | None:
    """What to change in a version-1 campaign (None for another version)."""
    if data.get("version") == 2 or (data.get("version") != 1 and not any(k in data for k in _V1_KEYS)):
        return None
    hints = [f"{k}: {v}" for k, v in _V1_KEYS.items() if k in data]
    return ("this is a version-1 campaign; write version: 2 (one schema for every model: faults as "
            "{fault: fs1, kind: bias, ...}, a number fixed, {min, max} searched, a list one family per value"
            + ("; " + "; ".join(hints) if hints else "") + "; `wcopt migrate FILE` rewrites it)")


def _line_of(text: str, loc: tuple) -> int | None:
    """1-based line of the YAML node at ``loc`` (or of its deepest existing parent)."""
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError:
        return None
    line = None
    for key in loc:
        if node is None:
            break
        line = node.start_mark.line + 1
        if isinstance(node, yaml.MappingNode):
            nxt = None
            for k, v in node.value:
                if k.value == str(key):
                    nxt = v
                    line = k.start_mark.line + 1
                    break
            node = nxt
        elif isinstance(node, yaml.SequenceNode) and isinstance(key, int) and key < len(node.value):
            node = node.value[key]
        else:
            break
    if node is not None:
        line = node.start_mark.line + 1 if line is None else line
    return line


def _format_errors(path: Path, text: str, exc: ValidationError) -> str:
    lines = []
    errors = exc.errors()
    locs = [tuple(e["loc"]) for e in errors]
    # drop follow-on errors of a container whose own item already failed
    errors = [e for e, l in zip(errors, locs)
              if not any(o != l and o[:len(l)] == l for o in locs)]
    for err in errors[:5]:
        loc = tuple(x for x in err["loc"] if not (isinstance(x, str) and (x == "values" or x.startswith(
            ("function-", "Literal")))))
        field = ".".join(str(x) for x in loc) or "(top level)"
        line = _line_of(text, loc)
        where = f"{path}:{line}" if line else f"{path}"
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            hint = _V1_KEYS.get(str(loc[-1])) if len(loc) == 1 else None
            msg = f"unknown field (a version-1 key: {hint})" if hint else "unknown field (check the spelling)"
        lines.append(f"{where}: {field}: {msg}")
    more = len(errors) - 5
    if more > 0:
        lines.append(f"{path}: ... and {more} more errors")
    return "\n".join(lines)


def load_campaign(path) -> Campaign:
    """Read and validate a campaign YAML file.

    Parameters
    ----------
    path : str or Path
        The campaign file.

    Returns
    -------
    Campaign
        Frozen and validated.

    Raises
    ------
    SpecError
        ``file:line: message`` for a missing file, a file that is not UTF-8
        text, too large or too deep, a YAML syntax error or a repeated key
        (:mod:`wcopt.untrusted`).
    CampaignError
        ``file:line: field: message`` (a SpecError too) for a file that is
        not a mapping, a version-1 campaign, an unknown key or an invalid
        value.
    """
    from wcopt.files.untrusted import load_yaml
    path = Path(path)
    data, text = load_yaml(path, "campaign")
    if not isinstance(data, dict):
        raise CampaignError(f"{path}: a campaign must be a YAML mapping")
    old = _old_style(data)
    if old:
        key = "version" if "version" in data else next(k for k in _V1_KEYS if k in data)
        raise CampaignError(f"{path}:{_line_of(text, (key,)) or 1}: {key}: {old}")
    try:
        return Campaign.model_validate(data)
    except ValidationError as exc:
        raise CampaignError(_format_errors(path, text, exc)) from None


#: Campaign fields added after stores existed (issue 22): not hashed while None.
_LATER_FIELDS = ("adaptive", "schedule")

#: Campaign fields that change no row of the store (what comes after the bounds): never hashed.
_AFTER_THE_BOUNDS = ("detection_time", "tuning")


def campaign_hash(campaign: Campaign) -> str:
    """SHA-256 of the canonical JSON of a campaign (key order and format free)."""
    unset = {name for name in _LATER_FIELDS if getattr(campaign, name) is None} | set(_AFTER_THE_BOUNDS)
    tree = campaign.model_dump(mode="json", exclude=unset)     # fields added later, unset: the hash of before
    if tree.get("on_divergence") == ON_DIVERGENCE_DEFAULT:     # the hash of a campaign written before it existed
        del tree["on_divergence"]
    canon = json.dumps(tree, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canon.encode()).hexdigest()


def locate_error(path, message: str) -> str:
    """Prefix ``field.path: message`` with ``file:line`` of that field in a campaign.

    Used for errors found after validation (a fault the model lacks, a shape
    that does not fit the model), so that they read like validation errors.
    """
    path = Path(path)
    field, sep, _ = message.partition(": ")
    if str(path) in message:
        return message
    try:
        text = path.read_text()
    except OSError:
        return f"{path}: {message}"
    if sep and " " not in field:
        loc = tuple(int(x) if x.isdigit() else x for x in field.split("."))
        line = _line_of(text, loc)
        if line:
            return f"{path}:{line}: {message}"
    return f"{path}: {message}"
