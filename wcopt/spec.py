"""Campaign specification: YAML -> frozen, validated pydantic models.

Only this module imports ``yaml`` and ``pydantic``. :func:`load_campaign`
reads with ``yaml.safe_load``, validates with ``extra="forbid"`` and reports
the first problems as ``file:line: field.path: message``. Validators are
pure: the model file named in the campaign is checked later, by the runner.

A *range* field accepts a number (fixed), a list of numbers (a discrete
set) or ``{min, max, points}`` (a continuous interval, sampled on
``points`` equally spaced values and then refined inside the interval).
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Literal, Optional

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from .errors import SpecError

__all__ = [
    "Range",
    "Horizon",
    "Evaluation",
    "CommandFamily",
    "FaultFamily",
    "DetectionWindow",
    "Noise",
    "Search",
    "ThresholdPolicy",
    "Campaign",
    "OperatingPointCell",
    "ManeuverFamily",
    "NonlinearFaultFamily",
    "Turbulence",
    "Optimizer",
    "NonlinearCampaign",
    "load_campaign",
    "campaign_hash",
    "locate_error",
]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Range(_Strict):
    """A fixed value, a discrete set or a continuous interval (unit of the field)."""

    min: float = Field(description="Lower bound (unit of the field).")
    max: float = Field(description="Upper bound (unit of the field).")
    points: int = Field(3, ge=1, le=1000, description="Grid points for the dense sampling of [min, max].")
    values: tuple[float, ...] = Field((), description="Discrete values; when given, min/max are their extremes.")

    @model_validator(mode="before")
    @classmethod
    def _coerce(cls, v):
        if isinstance(v, bool):
            raise ValueError("a range must be a number, a list of numbers or {min, max, points}")
        if isinstance(v, (int, float)):
            return {"min": v, "max": v, "points": 1}
        if isinstance(v, (list, tuple)):
            if len(v) == 0:
                raise ValueError("empty range: the list of values is empty")
            try:
                vals = [float(x) for x in v]
            except (TypeError, ValueError):
                raise ValueError("a list range must hold numbers only") from None
            return {"min": min(vals), "max": max(vals), "points": len(vals), "values": vals}
        return v

    @model_validator(mode="after")
    def _check(self):
        vals = (self.min, self.max) + tuple(self.values)
        if not all(math.isfinite(x) for x in vals):
            raise ValueError("range bounds must be finite")
        if self.min > self.max:
            raise ValueError(f"empty range: min {self.min} > max {self.max}")
        return self

    @property
    def continuous(self) -> bool:
        """True for an interval with min < max (refinement may move inside it)."""
        return not self.values and self.max > self.min

    def grid(self) -> np.ndarray:
        """The sampled values, shape (n,)."""
        if self.values:
            return np.array(sorted(set(self.values)))
        if self.max == self.min:
            return np.array([self.min])
        return np.linspace(self.min, self.max, max(self.points, 2))


class Horizon(_Strict):
    """Simulation horizon and sample time."""

    duration_s: float = Field(20.0, gt=0, le=3600, description="Simulated time per scenario [s].")
    sample_time_s: float = Field(0.01, gt=0, le=1.0, description="Sample time of plant discretization and filter [s].")

    @model_validator(mode="after")
    def _check(self):
        if self.duration_s < 2 * self.sample_time_s:
            raise ValueError("duration_s must span at least two samples")
        return self


class Evaluation(_Strict):
    """Narendra evaluation weights of eq. (16), the same for all residuals."""

    alpha: float = Field(0.2, ge=0, description="Weight of |r| [-].")
    beta: float = Field(0.2, ge=0, description="Weight of the forgetting integral [1/s].")
    gamma: float = Field(0.2, gt=0, description="Forgetting factor [1/s].")


class CommandFamily(_Strict):
    """A family of command inputs (the pilot/servo command u, in the command's unit)."""

    kind: Literal["none", "step", "doublet"] = Field(description="Command shape.")
    amplitude: Range = Field(Range(min=0.0, max=0.0), description="Amplitude, in the command's unit (mm).")
    onset_s: Range = Field(Range(min=1.0, max=1.0), description="Start time [s].")
    width_s: Range = Field(Range(min=1.0, max=1.0), description="Doublet pulse width [s].")

    @model_validator(mode="after")
    def _check(self):
        if self.kind == "doublet" and self.width_s.min <= 0:
            raise ValueError("width_s must be > 0 for a doublet")
        if self.onset_s.min < 0:
            raise ValueError("onset_s must be >= 0")
        return self


class FaultFamily(_Strict):
    """A family of faults on one fault input of the model."""

    name: str = Field(description="Fault input of the model (e.g. fs1, fa).")
    kind: Literal["bias", "step", "ramp", "drift"] = Field(description="Fault shape.")
    amplitude: Range = Field(description="Magnitude, in the fault's unit (ramp: unit/s).")
    signs: tuple[Literal[-1, 1], ...] = Field((1,), min_length=1, description="Signs applied to the amplitude.")
    onset_s: Range = Field(Range(min=5.0, max=5.0), description="Onset time [s].")
    time_constant_s: float = Field(1.0, gt=0, description="Drift time constant [s].")
    limit: float = Field(math.inf, gt=0, description="Ramp cap on |f|, in the fault's unit.")

    @model_validator(mode="after")
    def _check(self):
        if self.amplitude.min < 0:
            raise ValueError("amplitude is a magnitude (>= 0); use signs: [-1, 1] for both directions")
        if self.onset_s.min < 0:
            raise ValueError("onset_s must be >= 0")
        return self


class DetectionWindow(_Strict):
    """Window after the fault onset over which J^d takes the smallest theta."""

    delay_s: float = Field(1.0, ge=0, description="Detection delay after onset [s].")
    length_s: float = Field(10.0, gt=0, description="Window length after the delay [s].")


class Noise(_Strict):
    """Sensor noise: the model's standard deviations times ``scale``, seeded."""

    scale: float = Field(1.0, ge=0, description="Multiplier of the model's noise std [-] (0: off).")
    seed: int = Field(1, ge=0, description="Seed; the same noise is used in every scenario (common random numbers).")


class Search(_Strict):
    """Dense sampling plus local refinement settings."""

    refine: bool = Field(True, description="Refine the best grid point of every bound locally.")
    max_evaluations: int = Field(60, ge=1, le=100000, description="Simulations per local refinement.")
    starts: int = Field(2, ge=1, le=50, description="Best grid points refined per bound.")


class ThresholdPolicy(_Strict):
    """How a threshold is placed in (J^f, J^d]."""

    kind: Literal["midpoint", "safety_factor"] = Field("midpoint", description="Placement rule.")
    factor: float = Field(1.2, gt=1.0, description="safety_factor: J_th = factor * J^f [-].")


class Campaign(_Strict):
    """A threshold campaign on a linear model (schema version 1)."""

    version: Literal[1] = Field(1, description="Campaign schema version.")
    name: str = Field(min_length=1, description="Campaign name.")
    description: str = Field("", description="Free text.")
    model: str = Field(min_length=1, description="Model file, 'path.py[:function]', relative to the campaign file.")
    parameters: dict[str, float] = Field(default_factory=dict, description="Overrides of the model's nominal parameters (model units).")
    horizon: Horizon = Field(default_factory=Horizon, description="Simulation horizon.")
    evaluation: Evaluation = Field(default_factory=Evaluation, description="Narendra weights.")
    designed_matrix: Optional[tuple[tuple[Literal[-1, 0, 1], ...], ...]] = Field(
        None, description="Designed S-bar (rows = residuals, columns = the model's faults); default: the model's.")
    uncertainty: dict[str, Range] = Field(default_factory=dict, description="Scale factors [-] of model parameters, e.g. ka: {min: 0.75, max: 1.25}.")
    commands: tuple[CommandFamily, ...] = Field(min_length=1, description="Command families.")
    faults: tuple[FaultFamily, ...] = Field(min_length=1, description="Fault families.")
    detection_window: DetectionWindow = Field(default_factory=DetectionWindow, description="Detection window.")
    noise: Noise = Field(default_factory=Noise, description="Sensor noise.")
    search: Search = Field(default_factory=Search, description="Search settings.")
    threshold_policy: ThresholdPolicy = Field(default_factory=ThresholdPolicy, description="Threshold placement.")

    @field_validator("uncertainty")
    @classmethod
    def _positive_scales(cls, v):
        for k, r in v.items():
            if r.min <= 0:
                raise ValueError(f"scale factor of {k!r} must be > 0")
        return v

    @field_validator("parameters")
    @classmethod
    def _finite_params(cls, v):
        for k, x in v.items():
            if not math.isfinite(x):
                raise ValueError(f"parameter {k!r} is not finite")
        return v

    @model_validator(mode="after")
    def _check(self):
        if self.designed_matrix is not None:
            widths = {len(r) for r in self.designed_matrix}
            if len(widths) > 1:
                raise ValueError("designed_matrix rows have different lengths")
        return self


_MANEUVERS = Literal["none", "step", "doublet", "3211", "sweep", "pullup", "pushover"]
_NL_FAULTS = Literal["bias", "drift", "stuck", "noise_burst", "ofc_liquid", "ofc_solid", "runaway", "jam"]


class OperatingPointCell(_Strict):
    """One operating-point cell: a trim point, with the hydraulic pressure as a range."""

    name: str = Field(min_length=1, description="Cell name.")
    altitude_m: float = Field(ge=0, le=3000, description="Altitude [m] (RCAM: 0-3000).")
    speed_mps: float = Field(ge=60, le=90, description="True airspeed [m/s] (RCAM: 60-90).")
    mass_kg: float = Field(120000.0, ge=100000, le=150000, description="Mass [kg].")
    x_cg: float = Field(0.23, ge=0.15, le=0.33, description="CG [fraction of mean chord].")
    dP_scale: Range = Field(Range(min=1.0, max=1.0), description="Hydraulic pressure / nominal (206.8 bar) [-].")

    @model_validator(mode="after")
    def _check(self):
        if self.dP_scale.min <= 0:
            raise ValueError("dP_scale must be > 0")
        return self


class ManeuverFamily(_Strict):
    """A pilot manoeuvre (pitch-rate command) with continuous parameter ranges."""

    kind: _MANEUVERS = Field(description="Manoeuvre kind (wcopt.maneuvers).")
    amplitude_rad_s: Range = Field(Range(min=0.02, max=0.02), description="Pitch-rate amplitude [rad/s].")
    onset_s: Range = Field(Range(min=1.0, max=1.0), description="Start [s].")
    width_s: Range = Field(Range(min=1.5, max=1.5), description="Doublet pulse width [s].")
    dt_s: Range = Field(Range(min=0.8, max=0.8), description="3-2-1-1 unit time [s].")
    duration_s: Range = Field(Range(min=5.0, max=5.0), description="Step/sweep/pull-up duration [s].")
    f0_hz: Range = Field(Range(min=0.1, max=0.1), description="Sweep start frequency [Hz].")
    f1_hz: Range = Field(Range(min=3.0, max=3.0), description="Sweep end frequency [Hz].")
    n_z: Range = Field(Range(min=1.5, max=1.5), description="Pull-up/push-over load factor [g].")
    ramp_s: Range = Field(Range(min=1.0, max=1.0), description="Pull-up/push-over entry ramp [s].")


class NonlinearFaultFamily(_Strict):
    """A fault of the nonlinear model (wcopt.faults) with continuous parameter ranges."""

    kind: _NL_FAULTS = Field(description="Fault kind.")
    sensor: Literal[0, 1, 2] = Field(0, description="Sensor for sensor faults: 0 = y1, 1 = y2, 2 = y3.")
    signature: Optional[Literal["fs1", "fs2", "fs3", "fa"]] = Field(
        None, description="Column of S-bar it belongs to (default: fs<sensor+1> for sensor faults, fa otherwise).")
    amplitude: Range = Field(Range(min=0.0, max=0.0), description="Size: sensor unit (mm, deg), unit/s (drift) or mA (OFC).")
    signs: tuple[Literal[-1, 1], ...] = Field((1,), min_length=1, description="Signs applied to the amplitude.")
    onset_s: Range = Field(Range(min=5.0, max=5.0), description="Onset [s].")
    frequency_hz: Range = Field(Range(min=1.0, max=1.0), description="OFC frequency [Hz].")
    value: Range = Field(Range(min=0.0, max=0.0), description="Stuck value, sensor unit.")
    gain: Range = Field(Range(min=1.0, max=1.0), description="Noise-burst gain [-].")
    i_runaway_mA: Range = Field(Range(min=2.05, max=2.05), description="Runaway current [mA].")

    @property
    def column(self) -> str:
        """The S-bar column of this fault family."""
        if self.signature:
            return self.signature
        return f"fs{self.sensor + 1}" if self.kind in ("bias", "drift", "stuck", "noise_burst") else "fa"


class Turbulence(_Strict):
    """Dryden turbulence (MIL-F-8785C)."""

    intensity: Literal["none", "light", "moderate", "severe"] = Field("none", description="Intensity.")


class Optimizer(_Strict):
    """Global optimizer settings for every subproblem."""

    method: Literal["direct-l", "crs2", "mlsl", "isres", "differential_evolution", "dual_annealing",
                    "monte_carlo", "latin_hypercube"] = Field("direct-l", description="Algorithm (wcopt.optimize).")
    budget: int = Field(60, ge=1, le=100000, description="Simulations per subproblem and restart.")
    restarts: int = Field(1, ge=1, le=20, description="Independent runs per subproblem (seeds 0..restarts-1).")
    polish: bool = Field(True, description="Local polish (BOBYQA) of the best point.")


class NonlinearCampaign(_Strict):
    """A worst-case threshold campaign on the nonlinear model (schema version 1)."""

    version: Literal[1] = Field(1, description="Campaign schema version.")
    kind: Literal["nonlinear"] = Field(description="Campaign kind.")
    name: str = Field(min_length=1, description="Campaign name.")
    description: str = Field("", description="Free text.")
    model: str = Field(min_length=1, description="Nonlinear model file, relative to the campaign file.")
    duration_s: float = Field(20.0, gt=1.0, le=600.0, description="Simulated time per scenario [s].")
    evaluation: Evaluation = Field(default_factory=Evaluation, description="Narendra weights.")
    designed_matrix: Optional[tuple[tuple[Literal[-1, 0, 1], ...], ...]] = Field(
        None, description="Designed S-bar (rows residuals, columns fs1, fs2, fs3, fa); default: the model's.")
    operating_points: tuple[OperatingPointCell, ...] = Field(min_length=1, description="Operating-point cells.")
    ka_scale: Range = Field(Range(min=0.75, max=1.25), description="Actuator gain k_ci scale factor [-].")
    maneuvers: tuple[ManeuverFamily, ...] = Field(min_length=1, description="Manoeuvre families.")
    faults: tuple[NonlinearFaultFamily, ...] = Field(min_length=1, description="Fault families.")
    noise: Noise = Field(default_factory=Noise, description="Sensor noise (common random numbers).")
    turbulence: Turbulence = Field(default_factory=Turbulence, description="Turbulence.")
    detection_window: DetectionWindow = Field(default_factory=DetectionWindow, description="Detection window.")
    threshold_policy: ThresholdPolicy = Field(default_factory=ThresholdPolicy, description="Threshold placement.")
    optimizer: Optimizer = Field(default_factory=Optimizer, description="Optimizer settings.")

    @model_validator(mode="after")
    def _check(self):
        if self.ka_scale.min <= 0:
            raise ValueError("ka_scale must be > 0")
        names = [c.name for c in self.operating_points]
        if len(set(names)) != len(names):
            raise ValueError(f"operating point names must be unique: {names}")
        for i, f in enumerate(self.faults):
            if f.onset_s.max + self.detection_window.delay_s >= self.duration_s:
                raise ValueError(f"faults[{i}]: onset {f.onset_s.max} s + detection delay "
                                 f"{self.detection_window.delay_s} s is past the horizon {self.duration_s} s "
                                 "(infeasible detection window)")
        return self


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
        loc = tuple(x for x in err["loc"] if not (isinstance(x, str) and x.startswith(("function-", "Literal"))))
        field = ".".join(str(x) for x in loc) or "(top level)"
        line = _line_of(text, loc)
        where = f"{path}:{line}" if line else f"{path}"
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            msg = "unknown field (check the spelling)"
        lines.append(f"{where}: {field}: {msg}")
    more = len(errors) - 5
    if more > 0:
        lines.append(f"{path}: ... and {more} more errors")
    return "\n".join(lines)


def load_campaign(path) -> "Campaign | NonlinearCampaign":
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
        ``file:line: field: message`` for a missing file, a YAML syntax
        error, an unknown key or an invalid value.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise SpecError(f"{path}: cannot read campaign: {exc.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{path}:{mark.line + 1}" if mark else str(path)
        raise SpecError(f"{where}: invalid YAML: {getattr(exc, 'problem', exc)}") from None
    if not isinstance(data, dict):
        raise SpecError(f"{path}: a campaign must be a YAML mapping")
    try:
        if data.get("kind") == "nonlinear":
            return NonlinearCampaign.model_validate(data)
        return Campaign.model_validate(data)
    except ValidationError as exc:
        raise SpecError(_format_errors(path, text, exc)) from None


def campaign_hash(campaign: Campaign) -> str:
    """SHA-256 of the canonical JSON of a campaign (key order and format free)."""
    canon = json.dumps(campaign.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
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
