"""The files people and CI exchange, as typed models: validation on read, and their JSON Schemas.

:class:`ThresholdsDoc` is what ``thresholds.yaml`` must look like before
:meth:`wcopt.thresholds.ThresholdSet.from_dict` reads it: strict booleans,
integer seeds, finite scenario parameters (a witness must replay), bounded
sizes and no unknown key. Bounds and margins stay plain floats (``.inf``
for "no fault to detect", ``null`` for "none"), so that an odd margin
reaches the gate, which fails it (:mod:`wcopt.gate`).

:func:`json_schemas` gives the JSON Schemas of the campaign and thresholds
files, generated from the pydantic models; the shipped copies in
``schemas/`` are checked to be current by ``tests/test_schemas.py``
(``python -m wcopt.files.schemas schemas/`` rewrites them).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Union, Annotated, Literal, Optional

from pydantic import BaseModel, ConfigDict, Field, StrictBool, StrictInt, ValidationError, field_validator

from wcopt.errors import SpecError

__all__ = ["ThresholdsDoc", "check_thresholds_doc", "json_schemas", "write_schemas"]

Finite = Annotated[float, Field(allow_inf_nan=False)]
Text = Annotated[str, Field(max_length=20000)]
Name = Annotated[str, Field(min_length=1, max_length=200)]


class _Doc(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class ScenarioDoc(_Doc):
    """A witness scenario: every kernel parameter, the seed, the horizon and the window."""

    parameters: dict[Name, Finite] = Field(max_length=10000)
    seed: StrictInt = Field(ge=0, lt=2**63)
    duration_s: Finite = Field(gt=0)
    window_s: tuple[float, float]

    @field_validator("window_s")
    @classmethod
    def _ordered(cls, w):
        if not (math.isnan(w[0]) and math.isnan(w[1])) and not (0 <= w[0] <= w[1] and math.isfinite(w[1])):
            raise ValueError(f"must be [start, end] with 0 <= start <= end (or both NaN: no window), got {list(w)}")
        return w


class WitnessDoc(_Doc):
    """A scenario attaining a bound."""

    family: Name
    value: float
    time_s: float
    description: Text = ""
    scenario: ScenarioDoc


class ConvergenceDoc(_Doc):
    """:class:`wcopt.evidence.Convergence`."""

    subproblems: StrictInt = Field(ge=0)
    evaluations: StrictInt = Field(ge=0)
    defining: Text
    restarts: StrictInt = Field(ge=0)
    spread: Optional[float]
    tolerance: Optional[float]
    converged: StrictBool
    reason: Text = ""


class NoiseDoc(_Doc):
    """:class:`wcopt.evidence.NoiseCoverage`."""

    realizations: StrictInt = Field(ge=1)
    p: Optional[Finite]
    beta: Optional[Finite]
    confirmations: StrictInt = Field(ge=0)
    points: StrictInt = Field(ge=0)
    search_value: Optional[float]
    statement: Text


class EvidenceDoc(_Doc):
    """:class:`wcopt.evidence.BoundEvidence`."""

    convergence: ConvergenceDoc
    noise: NoiseDoc
    proven: Optional[float] = None
    proof: Text = ""
    validation: Optional[dict] = None


class ResidualDoc(_Doc):
    """One residual's bounds, threshold, witnesses and evidence."""

    unit: Annotated[str, Field(max_length=100)]
    j_false: Optional[float]
    j_detect: Optional[float]
    threshold: Optional[float]
    margin: Optional[float]
    feasible: StrictBool
    note: Text = ""
    witness_false: WitnessDoc
    witness_detect: Optional[WitnessDoc] = None
    evidence: dict[Literal["j_false", "j_detect"], EvidenceDoc] = Field(default_factory=dict)


class IdentityDoc(BaseModel):
    """What a run was made from (its campaign or its model): a digest, among other entries."""

    model_config = ConfigDict(extra="allow", frozen=True)
    sha256: Optional[Annotated[str, Field(max_length=200)]] = None


class ProvenanceDoc(BaseModel):
    """Where a thresholds file came from; ``campaign`` and ``model`` are what the gate compares."""

    model_config = ConfigDict(extra="allow", frozen=True)
    campaign: Optional[IdentityDoc] = None
    model: Optional[IdentityDoc] = None


class GainCurveDoc(_Doc):
    """:class:`wcopt.thresholds.GainCurve`: the estimates an adaptive gain was chosen from."""

    residual: Name
    signal: Name
    unit: Annotated[str, Field(max_length=200)]
    c_ref: Optional[float]
    gains: list[Optional[float]] = Field(max_length=1000)
    j_false: list[Optional[float]] = Field(max_length=1000)
    j_detect: list[Optional[float]] = Field(max_length=1000)
    points: StrictInt = Field(ge=0)
    chosen: Optional[float]


class AdaptiveDoc(_Doc):
    """:class:`wcopt.thresholds.AdaptiveThreshold`: J_th(t) = j0 + c theta_signal(t) (schema 3)."""

    residual: Name
    signal: Name
    c: Finite = Field(ge=0)
    c_unit: Annotated[str, Field(max_length=200)]
    j0: Optional[float]
    feasible: StrictBool
    bounds: ResidualDoc
    choice: GainCurveDoc


class ScheduleEntryDoc(_Doc):
    """:class:`wcopt.thresholds.ScheduleEntry`."""

    key: dict[Name, Union[Finite, Annotated[str, Field(max_length=200)]]] = Field(max_length=100)
    cells: list[Name] = Field(max_length=10000)
    bounds: ResidualDoc


class ScheduledDoc(_Doc):
    """:class:`wcopt.thresholds.ScheduledThreshold` (schema 3)."""

    residual: Name
    unit: Annotated[str, Field(max_length=100)]
    over: list[Name] = Field(max_length=100)
    feasible: StrictBool
    entries: list[ScheduleEntryDoc] = Field(max_length=10000)


class DetectionEvidenceDoc(_Doc):
    """How a worst-case detection time was found."""

    method: Text
    families: int = Field(ge=0)
    evaluations: int = Field(ge=0)
    converged: StrictBool
    spread: float
    fired_before_onset: int = Field(ge=0)


class DetectionTimeDoc(_Doc):
    """:class:`wcopt.thresholds.DetectionTime`: a worst-case detection or isolation time."""

    fault: Name
    residual: Name
    time_s: float = Field(ge=0)
    detected: StrictBool
    threshold: float
    covers: Text
    evidence: DetectionEvidenceDoc
    witness: WitnessDoc
    note: Text = ""


class ThresholdsDoc(_Doc):
    """A ``thresholds.yaml`` (schema 1, 2, or 3: 2 with adaptive thresholds)."""

    schema_version: Literal[1, 2, 3]
    kind: Literal["wcopt-thresholds"]
    wcopt_version: Annotated[str, Field(max_length=100)]
    provenance: ProvenanceDoc = Field(default_factory=ProvenanceDoc)
    faults: list[Name] = Field(max_length=1000)
    designed_matrix: list[list[Literal[-1, 0, 1]]] = Field(max_length=10000)
    residuals: dict[Name, ResidualDoc] = Field(max_length=10000)
    adaptive: list[AdaptiveDoc] = Field(default_factory=list, max_length=10000)
    scheduled: list[ScheduledDoc] = Field(default_factory=list, max_length=10000)
    detection_time: list[DetectionTimeDoc] = Field(default_factory=list, max_length=100000)


def check_thresholds_doc(data, source: str) -> None:
    """Validate a parsed thresholds file; the first problem as one SpecError line naming the field."""
    try:
        ThresholdsDoc.model_validate(data)
    except ValidationError as exc:
        e = exc.errors()[0]
        where = ".".join(str(x) for x in e["loc"])
        raise SpecError(f"{source}: {where or 'file'}: {e['msg']} (got {e.get('input')!r:.60})") from None


def json_schemas() -> dict:
    """``{file name: JSON Schema}`` of the campaign and thresholds files."""
    from wcopt.spec import Campaign
    return {"campaign.schema.json": Campaign.model_json_schema(),
            "thresholds.schema.json": ThresholdsDoc.model_json_schema()}


def write_schemas(folder) -> list[Path]:
    """Write :func:`json_schemas` into ``folder``; returns the paths.

    Each file is written whole (:func:`wcopt.export.write_text_atomic`).
    """
    from wcopt.files.outdir import write_text_atomic
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for name, schema in json_schemas().items():
        path = folder / name
        write_text_atomic(path, json.dumps(schema, indent=1, sort_keys=True) + "\n")
        out.append(path)
    return out


if __name__ == "__main__":   # pragma: no cover
    for p in write_schemas(sys.argv[1] if len(sys.argv) > 1 else "schemas"):
        print(p)
