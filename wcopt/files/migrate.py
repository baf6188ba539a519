"""Version-1 campaign files -> schema version 2 (``wcopt migrate OLD.yaml``).

Version 1 had two schemas: linear campaigns (``uncertainty`` scale factors,
``commands``, ``horizon``, a grid ``search``) and ``kind: nonlinear`` ones
(plant scales at the top level or per operating point, faults by ``sensor``).
Those become the parameters, options and faults the model declares by
the same names, kinds and order.
Version 2 names what the model declares (:mod:`wcopt.contract`). The
translation is mechanical but for two things, said in the notes it returns:
a linear scale factor becomes an absolute value (nominal times the factor,
read from the model), and the grid search becomes the default global
optimizer.
"""

from __future__ import annotations

import math

import os
from pathlib import Path

import yaml

from wcopt.errors import SpecError

__all__ = ["migrate_campaign", "migrate_thresholds"]

_COMMON = ("name", "description", "model", "evaluation", "designed_matrix", "noise", "detection_window",
           "threshold_policy", "optimizer", "duration_s")


def _value(r, factor: float = 1.0):
    """A v1 range (number, list, {min, max, points}) as a v2 value, times ``factor`` (finite numbers only)."""
    out = _scaled(r, factor)
    if not all(math.isfinite(v) for v in (out.values() if isinstance(out, dict) else
                                         out if isinstance(out, list) else [out])):
        raise ValueError(f"{r!r} is not a finite number or range")
    return out


def _scaled(r, factor: float):
    if isinstance(r, dict):
        lo, hi = float(r["min"]) * factor, float(r["max"]) * factor
        return lo if lo == hi else {"min": lo, "max": hi}
    if isinstance(r, list):
        return [float(v) * factor for v in r]
    return float(r) * factor


def _linear(data: dict, path: Path, notes: list) -> dict:
    from wcopt.model.loader import load_linear_model
    model = load_linear_model(str(data["model"]), base=path.parent)
    out = {k: data[k] for k in _COMMON if k in data}
    horizon = data.get("horizon", {})
    out["duration_s"] = horizon.get("duration_s", 20.0)
    if float(horizon.get("sample_time_s", model.sample_time_s)) != model.sample_time_s:
        notes.append(f"horizon.sample_time_s {horizon['sample_time_s']} dropped: the model samples at "
                     f"{model.sample_time_s} s (LinearModel.sample_time_s)")
    params = {k: float(v) for k, v in data.get("parameters", {}).items()}
    for k, r in data.get("uncertainty", {}).items():
        nominal = params.get(k, model.parameters.get(k))
        if nominal is None:
            raise SpecError(f"{path}: uncertainty.{k}: the model has no parameter {k!r}")
        params[k] = _value(r, nominal)
        notes.append(f"uncertainty.{k} (scale factors) -> parameters.{k} in {model.parameter_units.get(k, '')}, "
                     f"nominal {nominal:g}")
    if params:
        out["parameters"] = params
    mans = []
    for c in data.get("commands", ()):
        if c.get("kind", "none") != "none":
            keys = ("amplitude", "onset_s") + (("width_s",) if c["kind"] == "doublet" else ())
            mans.append({"kind": c["kind"], **{k: _value(c[k]) for k in keys if k in c}})
    if mans:
        out["maneuvers"] = mans
    extra = {"drift": "time_constant_s", "ramp": "limit"}
    out["faults"] = [{"fault": f["name"], "kind": f["kind"], **{k: _value(f[k]) if k != "signs" else f[k]
                                                                 for k in ("amplitude", "signs", "onset_s",
                                                                           extra.get(f["kind"], "-")) if k in f}}
                     for f in data.get("faults", ())]
    if "search" in data:
        notes.append("search (grid + local refinement) -> the default optimizer (direct-l); method: grid is "
                     "the grid")
    return out


def _choice(decl, value: str):
    """The name of the model's operating-point option that takes ``value`` (v1 ``turbulence``)."""
    op = decl.operating_point
    names = [name for name, allowed in (op.choices if op else ()) if value in allowed]
    if len(names) != 1:
        raise SpecError(f"no single operating-point option of the model takes {value!r}")
    return names[0]


def _fault_column(decl, f: dict) -> str:
    """The fault (S-bar column) of a v1 fault: its ``signature``, else the ``sensor``-th fault taking its kind."""
    if f.get("signature"):
        return f["signature"]
    takers = [fi.name for fi in decl.faults if f["kind"] in fi.kinds]
    index = int(f.get("sensor", 0)) if len(takers) > 1 else 0
    if not 0 <= index < len(takers):
        raise SpecError(f"faults: no fault number {index} of kind {f['kind']!r}; the model has {takers}")
    return takers[index]


def _nonlinear(data: dict, path: Path, notes: list) -> dict:
    """A v1 ``kind: nonlinear`` campaign: its plant scales are whatever the model declares by those names."""
    from wcopt.model.loader import load_model
    decl = load_model(str(data["model"]), base=path.parent).declaration
    declared = {p.name for p in decl.parameters}
    out = {k: data[k] for k in _COMMON if k in data}
    cells = [dict(c) for c in data.get("operating_points", ())]
    params = {k: _value(v) for k, v in data.items() if k in declared}
    for key in sorted({k for c in cells for k in c if k in declared}):
        values = {yaml.safe_dump(c.get(key)) for c in cells}
        if len(values) > 1:
            raise SpecError(f"{path}: operating_points: {key} differs between cells; version 2 takes one "
                            f"parameters.{key}: split the campaign into one file per cell")
        params[key] = _value(cells[0][key])
        cells = [{k: v for k, v in c.items() if k != key} for c in cells]
    if params:
        out["parameters"] = params
    options = {k: v for k, v in (data.get("turbulence") or {}).items()}
    if options.get("intensity", "none") != "none":
        name = _choice(decl, options["intensity"])
        cells = [{**c, name: options["intensity"]} for c in cells]
    out["operating_points"] = cells
    known = set(_COMMON) | declared | {"version", "kind", "turbulence", "operating_points", "maneuvers", "faults"}
    notes += [f"{k}: not a parameter the model declares; dropped" for k in data if k not in known]
    out["maneuvers"] = [{k: (v if k == "kind" else _value(v)) for k, v in m.items()} for m in data["maneuvers"]]
    out["faults"] = [{"fault": _fault_column(decl, f), "kind": f["kind"],
                      **{k: (v if k == "signs" else _value(v)) for k, v in f.items()
                         if k not in ("kind", "sensor", "signature")}} for f in data.get("faults", ())]
    return out


def migrate_thresholds(path) -> tuple[str, list[str]]:
    """The schema-3 YAML text of a ``thresholds.yaml`` of schema 1 or 2, and notes.

    Schema 3 is schema 2 with the optional ``adaptive`` and ``scheduled``
    lists (:mod:`wcopt.adaptive`); a file without them is the same
    thresholds, read the same way. The file is read as any thresholds file
    (:func:`wcopt.files.export.read_thresholds`) and written back whole.

    Parameters
    ----------
    path : path
        A thresholds file.

    Returns
    -------
    text : str
        The file in schema 3.
    notes : list of str
        What changed.

    Raises
    ------
    SpecError
        Unreadable file, not a thresholds file, or already schema 3.
    """
    import yaml
    from wcopt.files.export import read_thresholds
    from wcopt.files.untrusted import load_yaml
    data, _ = load_yaml(Path(path), "wcopt thresholds file")
    if isinstance(data, dict) and data.get("schema_version") == 3:
        raise SpecError(f"{path}: already schema 3")
    tree = read_thresholds(path).to_dict()
    notes = [f"schema_version {tree['schema_version']} -> 3: the same thresholds; schema 3 may add adaptive and "
             "scheduled thresholds"]
    tree["schema_version"] = 3
    return yaml.safe_dump(tree, sort_keys=False, default_flow_style=None, width=100), notes


def migrate_campaign(path, out_dir=None) -> tuple[str, list[str]]:
    """The version-2 YAML text of a version-1 campaign file, and notes on what changed in meaning.

    Parameters
    ----------
    path : path
        A version-1 campaign (linear, or ``kind: nonlinear``).
    out_dir : path, optional
        Folder the new file goes to: its ``model`` path is made relative to
        it (default: the old file's folder, the path kept as written).

    Returns
    -------
    text : str
        The campaign in schema version 2 (check it with ``wcopt run``).
    notes : list of str
        Translations that are not one to one.

    Raises
    ------
    SpecError
        Unreadable file, not a version-1 campaign, or a case version 2 cannot say.
    """
    from wcopt.files.untrusted import load_yaml
    path = Path(path)
    data, _ = load_yaml(path, "campaign")
    if not isinstance(data, dict) or data.get("version", 1) != 1:
        raise SpecError(f"{path}: not a version-1 campaign")
    notes: list[str] = []
    try:
        body = _nonlinear(data, path, notes) if data.get("kind") == "nonlinear" else _linear(data, path, notes)
    except (KeyError, TypeError, ValueError, AttributeError, OverflowError) as exc:
        raise SpecError(f"{path}: malformed version-1 campaign: {type(exc).__name__}: {exc}") from None
    if out_dir is not None and "model" in body:
        from wcopt.model.loader import split_model_ref
        ref, func = split_model_ref(body["model"], path.parent)
        target = (path.parent / ref).resolve()
        body["model"] = os.path.relpath(target, Path(out_dir).resolve()) + (f":{func}" if func or str(body["model"]).endswith(":") else "")
    text = yaml.safe_dump({"version": 2, **body}, sort_keys=False, default_flow_style=None, width=110)
    _check_version_2(path, {"version": 2, **body})
    return f"# migrated from {path.name} (version 1) by wcopt migrate\n" + text, notes


def _check_version_2(path: Path, doc: dict) -> None:
    """Refuse a version-1 file whose values version 2 would refuse (``run`` would, later), in one line."""
    from pydantic import ValidationError
    from wcopt.spec import Campaign
    try:
        Campaign.model_validate(doc)
    except ValidationError as exc:
        err = exc.errors()[0]
        field = ".".join(str(x) for x in err["loc"] if not (isinstance(x, str) and (
            x == "values" or x.startswith(("function-", "Literal")))))
        raise SpecError(f"{path}: its version-2 form is invalid: {field}: "
                        f"{err['msg'].removeprefix('Value error, ')}") from None
