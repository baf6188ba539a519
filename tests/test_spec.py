"""Campaign schema version 2: value syntax, file:line errors, version-1 files, names, hash."""

import numpy as np
import pytest

from wcopt.errors import SpecError
from wcopt.spec import Campaign, FaultFamily, Maneuver, Value, campaign_hash, load_campaign

from tests.conftest import DATA, ROOT


def write(tmp_path, text, name="c.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def error_of(path) -> str:
    with pytest.raises(SpecError) as e:
        load_campaign(path)
    return str(e.value)


# line numbers below refer to this text
BASE = """\
version: 2
name: t
model: m.py
parameters:
  ka_scale: {min: 0.8, max: 1.2}
maneuvers:
  - {kind: doublet, amplitude_rad_s: 0.02, width_s: [1.0, 2.0]}
faults:
  - fault: fs1
    kind: bias
    amplitude: 5.0
    signs: [1, -1]
"""


# ------------------------------------------------------------------ the shipped campaigns
def test_shipped_campaigns_load():
    c = load_campaign(ROOT / "campaigns" / "paper.yaml")
    assert isinstance(c, Campaign) and c.version == 2 and c.name == "paper"
    assert c.evaluation.alpha == c.evaluation.beta == c.evaluation.gamma == 0.2
    assert (c.parameters["ka_scale"].min, c.parameters["ka_scale"].max) == (0.75, 1.25)
    assert [(f.fault, f.kind) for f in c.faults] == [("fs1", "bias"), ("fs2", "bias"), ("fs3", "bias"),
                                                     ("fa", "runaway")]
    assert c.faults[0].signs == (1, -1) and c.faults[3].signs == (1,)
    assert c.designed_matrix[6] == (0, 0, -1, 1)
    assert [op.name for op in c.operating_points] == ["approach", "cruise"]
    assert c.operating_points[1].values == {"altitude_m": 3000.0, "speed_mps": 90.0}
    lin = load_campaign(ROOT / "campaigns" / "paper_linear.yaml")
    assert (lin.parameters["ka"].min, lin.parameters["ka"].max) == (5.625, 9.375)
    assert [m.kind for m in lin.maneuvers] == ["step", "doublet"]
    assert lin.operating_points == ()
    for name in ("tiny.yaml", "nl_tiny.yaml", "interior.yaml"):
        assert load_campaign(DATA / name).version == 2


# ------------------------------------------------------------------ value syntax
def test_value_forms():
    fixed = Value.model_validate(2.0)
    assert fixed.is_fixed and not fixed.is_set and (fixed.min, fixed.max, fixed.values) == (2.0, 2.0, ())
    assert Value.model_validate(3).is_fixed and Value.model_validate(3).min == 3.0
    rng = Value.model_validate({"min": 0, "max": 1})
    assert not rng.is_fixed and not rng.is_set and (rng.min, rng.max) == (0.0, 1.0)
    s = Value.model_validate([3, 1, 2, 1])          # sorted, duplicates dropped
    assert s.is_set and not s.is_fixed and s.values == (1.0, 2.0, 3.0) and (s.min, s.max) == (1.0, 3.0)
    for one in ([2.5], [2.5, 2.5]):                 # a one-element set is a fixed value
        v = Value.model_validate(one)
        assert v.is_fixed and not v.is_set and (v.min, v.max) == (2.5, 2.5)
    degenerate = Value.model_validate({"min": 1, "max": 1})
    assert degenerate.is_fixed


def test_values_in_a_campaign(tmp_path):
    c = load_campaign(write(tmp_path, BASE))
    mv = c.maneuvers[0]
    assert isinstance(mv, Maneuver) and mv.kind == "doublet"
    assert mv.values["amplitude_rad_s"].is_fixed and mv.values["amplitude_rad_s"].min == 0.02
    assert mv.values["width_s"].values == (1.0, 2.0)
    f = c.faults[0]
    assert isinstance(f, FaultFamily) and (f.fault, f.kind, f.signs) == ("fs1", "bias", (1, -1))
    assert set(f.values) == {"amplitude"} and f.values["amplitude"].min == 5.0
    assert not c.parameters["ka_scale"].is_fixed


@pytest.mark.parametrize("old,new,line,field,message", [
    ("amplitude: 5.0", "amplitude: true", 11, "faults.0.amplitude", "expected a number"),
    ("amplitude: 5.0", "amplitude: []", 11, "faults.0.amplitude", "one or more numbers"),
    ("amplitude: 5.0", "amplitude: [1, true]", 11, "faults.0.amplitude", "one or more numbers"),
    ("amplitude: 5.0", "amplitude: .nan", 11, "faults.0.amplitude", "finite"),
    ("amplitude: 5.0", "amplitude: [1, .nan]", 11, "faults.0.amplitude", "finite"),
    ("amplitude: 5.0", "amplitude: -.inf", 11, "faults.0.amplitude", "finite"),
    ("{min: 0.8, max: 1.2}", "{min: 1.2, max: 0.8}", 5, "parameters.ka_scale", "empty range: min 1.2 > max 0.8"),
    ("{min: 0.8, max: 1.2}", "{min: 0.8, max: .nan}", 5, "parameters.ka_scale", "finite"),
    ("{min: 0.8, max: 1.2}", "{min: 0.8}", 5, "parameters.ka_scale.max", "Field required"),
    ("{min: 0.8, max: 1.2}", "{min: 0.8, max: 1.2, points: 3}", 5, "parameters.ka_scale.points",
     "unknown field"),
    ("width_s: [1.0, 2.0]", "width_s: [1.0, false]", 7, "maneuvers.0.width_s", "one or more numbers"),
    ("signs: [1, -1]", "signs: [1, 2]", 12, "faults.0.signs.1", "-1 or 1"),
    # distributions for `wcopt validate` must fit their boxes
    ("{min: 0.8, max: 1.2}", "{min: 0.8, max: 1.2, distribution: {kind: normal, mean: 1.5, std: 0.1}}", 5,
     "parameters.ka_scale", "mean 1.5 is outside the box [0.8, 1.2]"),
    ("{min: 0.8, max: 1.2}", "{min: 0.8, max: 1.2, distribution: {kind: triangular, mode: 0.7}}", 5,
     "parameters.ka_scale", "mode 0.7 is outside the box"),
    ("{min: 0.8, max: 1.2}", "{min: 0.8, max: 1.2, distribution: {kind: normal, mean: 1.0, std: 0}}", 5,
     "parameters.ka_scale.distribution.std", "greater than 0"),
    ("{min: 0.8, max: 1.2}", "{min: 0.8, max: 1.2, distribution: {kind: normal, mean: 1.0}}", 5,
     "parameters.ka_scale.distribution", "needs a finite std"),
    ("{min: 0.8, max: 1.2}", "{min: 0.8, max: 1.2, distribution: {kind: uniform, mode: 1.0}}", 5,
     "parameters.ka_scale.distribution", "takes no mode"),
    ("{min: 0.8, max: 1.2}", "{min: 1.0, max: 1.0, distribution: {kind: uniform}}", 5,
     "parameters.ka_scale", "needs a range"),
    # what the bounds cover of the noise, and the restarts
    ("signs: [1, -1]", "signs: [1, -1]\nnoise: {coverage: {p: 1.5}}", 13, "noise.coverage.p", "less than 1"),
    ("signs: [1, -1]", "signs: [1, -1]\nnoise: {realizations: 0}", 13, "noise.realizations", "greater than"),
    ("signs: [1, -1]", "signs: [1, -1]\noptimizer: {restarts: 3, max_restarts: 2}", 13, "optimizer",
     "max_restarts (2) must be >= restarts (3)"),
    # a number is a number and a boolean a boolean: no coercion
    ("signs: [1, -1]", "signs: [1, -1]\nevaluation: {alpha: true}", 13, "evaluation.alpha", "expected a number"),
    ("signs: [1, -1]", "signs: [1, -1]\noptimizer: {budget: '60'}", 13, "optimizer.budget", "expected a number"),
    ("signs: [1, -1]", "signs: [1, -1]\noptimizer: {polish: 'yes'}", 13, "optimizer.polish", "true or false"),
    ("signs: [1, -1]", "signs: [1, -1]\noptimizer: {polish: 1}", 13, "optimizer.polish", "true or false"),
    ("{min: 0.8, max: 1.2}", "{min: -1.0e308, max: 1.0e308}", 5, "parameters.ka_scale", "wider than a float"),
])
def test_bad_values_name_file_line_and_field(tmp_path, old, new, line, field, message):
    assert old in BASE
    p = write(tmp_path, BASE.replace(old, new))
    msg = error_of(p)
    assert msg.startswith(f"{p}:{line}: {field}: "), msg
    assert message in msg and len(msg.splitlines()) == 1


def test_operating_point_field_of_the_wrong_type_is_one_line(tmp_path):
    p = write(tmp_path, BASE + "operating_points:\n  - {name: a, altitude_m: [300, 3000]}\n")
    msg = error_of(p)
    assert len(msg.splitlines()) == 1
    assert msg.startswith(f"{p}:14: operating_points.0.altitude_m: "), msg


def test_unknown_top_level_field(tmp_path):
    p = write(tmp_path, BASE + "turbulance: light\n")
    assert error_of(p) == f"{p}:13: turbulance: unknown field (check the spelling)"
    p = write(tmp_path, BASE.replace("version: 2\n", "version: 2\nopt1mizer: {budget: 3}\n"))
    assert error_of(p).startswith(f"{p}:2: opt1mizer: unknown field")


def test_missing_required_fields(tmp_path):
    assert error_of(write(tmp_path, BASE.split("faults:")[0])).startswith(f"{tmp_path / 'c.yaml'}:1: faults: ")
    p = write(tmp_path, BASE.replace("model: m.py\n", ""))
    assert "model: Field required" in error_of(p)


def test_yaml_syntax_error_names_the_line(tmp_path):
    p = write(tmp_path, BASE.replace("- {kind: doublet,", "- {kind: [doublet,"))
    msg = error_of(p)
    assert msg.startswith(f"{p}:7: invalid YAML: ") and len(msg.splitlines()) == 1
    with pytest.raises(SpecError, match="no such campaign"):
        load_campaign(tmp_path / "nope.yaml")
    with pytest.raises(SpecError, match="must be a YAML mapping"):
        load_campaign(write(tmp_path, "- a list\n"))


def test_yaml_is_loaded_safely(tmp_path):
    p = write(tmp_path, BASE + "description: !!python/object/apply:os.system ['echo hacked']\n")
    assert "invalid YAML" in error_of(p)


# ------------------------------------------------------------------ version-1 files
# the version-1 tests/data files, as they were before schema 2
V1_LINEAR = """\
# Small campaign for tests: closed-form checkable (no noise, one command family).
version: 1
name: tiny
model: ../../models/paper_linear.py
horizon: {duration_s: 12.0, sample_time_s: 0.01}
evaluation: {alpha: 0.2, beta: 0.2, gamma: 0.2}
uncertainty:
  ka: {min: 0.75, max: 1.25, points: 3}
commands:
  - kind: step
    amplitude: {min: -5.0, max: 5.0, points: 3}
    onset_s: 1.0
faults:
  - {name: fs2, kind: bias, amplitude: {min: 2.0, max: 4.0, points: 3}, signs: [1, -1], onset_s: 5.0}
search: {refine: true, max_evaluations: 40, starts: 1}
"""
V1_NONLINEAR = """\
# Tiny nonlinear campaign for tests: one cell, one manoeuvre, two faults.
version: 1
kind: nonlinear
name: nl-tiny
model: ../../models/elevator_nonlinear.py
duration_s: 8.0
ka_scale: {min: 0.75, max: 1.25}
faults:
  - {kind: bias, sensor: 1, amplitude: 2.85, onset_s: 4.0}
"""


@pytest.mark.parametrize("text,keys", [(V1_LINEAR, ("horizon", "uncertainty", "commands", "search")),
                                       (V1_NONLINEAR, ("kind",))])
def test_version_1_file_gets_one_line(tmp_path, text, keys):
    p = write(tmp_path, text)
    msg = error_of(p)
    assert len(msg.splitlines()) == 1
    assert msg.startswith(f"{p}:2: version: this is a version-1 campaign; write version: 2"), msg
    for key in keys:                    # what to change, for each old key the file has
        assert f"; {key}: " in msg, key


@pytest.mark.parametrize("key", ["kind", "uncertainty", "commands", "horizon", "search", "turbulence"])
def test_version_1_key_without_version_names_the_key(tmp_path, key):
    # no `version:`, one version-1 key: the message points at that key's line and says what to write
    p = write(tmp_path, f"name: old\nmodel: m.py\n{key}: x\nfaults:\n  - {{fault: fs1, kind: bias}}\n")
    msg = error_of(p)
    assert len(msg.splitlines()) == 1
    assert msg.startswith(f"{p}:3: {key}: this is a version-1 campaign; write version: 2"), msg
    assert f"; {key}: " in msg          # the hint for that key


def test_leftover_version_1_key_in_a_version_2_file(tmp_path):
    p = write(tmp_path, BASE + "horizon: {duration_s: 10.0}\n")
    msg = error_of(p)
    assert len(msg.splitlines()) == 1
    assert msg.startswith(f"{p}:13: horizon: "), msg


def test_other_versions(tmp_path):
    assert error_of(write(tmp_path, BASE.replace("version: 2", "version: 3"))).startswith(
        f"{tmp_path / 'c.yaml'}:1: version: Input should be 2")
    assert "version: Field required" in error_of(write(tmp_path, BASE.replace("version: 2\n", "")))


# ------------------------------------------------------------------ names are safe as folder names
@pytest.mark.parametrize("name", ["../x", "/abs", "a/b", "..", ".hidden", "a\\\\b", "-x", "''", "x y"])
def test_unsafe_campaign_names_are_rejected(tmp_path, name):
    p = write(tmp_path, BASE.replace("name: t", f"name: {name}"))
    msg = error_of(p)
    assert msg.startswith(f"{p}:2: name: "), msg


@pytest.mark.parametrize("old,new,line,field,kind", [
    ("name: t", "name: !!binary dGlueQ==", 2, "name", "!!binary value (bytes)"),
    ("name: t", "name: 2024-01-01", 2, "name", "!!timestamp value (a date or time; quote it to make it text)"),
    ("name: t", "name: !!set {a, b}", 2, "name", "!!set value (a set)"),
    ("model: m.py", "model: !!binary bS5weQ==", 3, "model", "!!binary value (bytes)"),
    ("model: m.py", "model: m.py\ndescription: !!timestamp 2024-01-01 12:00:00", 4, "description",
     "!!timestamp value (a date or time; quote it to make it text)"),
    ("kind: doublet", "kind: !!binary ZG91YmxldA==", 7, "maneuvers.0.kind", "!!binary value (bytes)"),
    ("  - fault: fs1", "  - fault: !!binary ZnMx", 9, "faults.0.fault", "!!binary value (bytes)"),
    ("  ka_scale: {min", "  ? !!binary a2Ffc2NhbGU=\n  : {min", 5, "parameters", "!!binary key (bytes)"),
])
def test_a_value_that_is_not_text_where_text_is_expected_is_one_line(tmp_path, capsys, old, new, line, field,
                                                                      kind):
    """bytes (which pydantic would decode into a name), dates and sets are refused by the reader, by field."""
    from wcopt.cli import main
    assert old in BASE
    p = write(tmp_path, BASE.replace(old, new, 1))
    assert error_of(p) == f"{p}:{line}: {field}: a {kind}: a campaign holds text, numbers, lists and mappings only"
    out = tmp_path / "out"
    assert main(["run", str(p), "--out", str(out)]) == 2
    assert capsys.readouterr().err.splitlines() == [f"wcopt: error: {error_of(p)}"]
    assert not out.exists()


@pytest.mark.parametrize("field", ["name", "model", "description"])
def test_bytes_given_to_the_python_api_are_not_text(field):
    from pydantic import ValidationError
    import yaml
    data = yaml.safe_load(BASE)
    data[field] = b"t"
    with pytest.raises(ValidationError, match=f"{field}\n.*expected text, got bytes"):
        Campaign.model_validate(data)


@pytest.mark.parametrize("name", ["paper", "paper-linear", "nl_tiny.v2", "a+b", "X1"])
def test_safe_campaign_names(tmp_path, name):
    assert load_campaign(write(tmp_path, BASE.replace("name: t", f"name: {name}"))).name == name


# ------------------------------------------------------------------ hash, frozen
REORDERED = """\
# the same campaign, keys and flow mappings in another order, other number spellings
faults:
  - signs: [1, -1]
    amplitude: 5
    kind: bias
    fault: fs1
maneuvers:
  - {width_s: [2, 1.0], amplitude_rad_s: 2.0e-2, kind: doublet}
parameters:
  ka_scale: {max: 1.2, min: 0.8}
model: m.py
name: t
version: 2
"""


def test_hash_is_stable_under_key_order_and_formatting(tmp_path):
    a = load_campaign(write(tmp_path, BASE, "a.yaml"))
    b = load_campaign(write(tmp_path, REORDERED, "b.yaml"))
    assert a == b
    assert campaign_hash(a) == campaign_hash(b)
    assert len(campaign_hash(a)) == 64 and int(campaign_hash(a), 16) >= 0
    for old, new in (("amplitude: 5.0", "amplitude: 6"), ("signs: [1, -1]", "signs: [1]"),
                     ("width_s: [1.0, 2.0]", "width_s: [1.0, 3.0]"), ("max: 1.2", "max: 1.25")):
        c = load_campaign(write(tmp_path, BASE.replace(old, new), "c.yaml"))
        assert campaign_hash(c) != campaign_hash(a), (old, new)


def test_campaign_is_frozen():
    c = load_campaign(DATA / "tiny.yaml")
    with pytest.raises(Exception):
        c.name = "x"
    with pytest.raises(Exception):
        c.faults[0].kind = "ramp"


def test_distributions_draw_inside_their_boxes_by_their_laws():
    from scipy.stats import kstest, triang, truncnorm
    u = (np.arange(4000) + 0.5) / 4000
    normal = Value.model_validate({"min": 0.8, "max": 1.2, "distribution": {"kind": "normal", "mean": 1.1, "std": 0.1}})
    x = np.array([normal.distribution.ppf(v, 0.8, 1.2) for v in u])
    assert 0.8 <= x.min() and x.max() <= 1.2
    assert kstest(x, truncnorm(-3, 1, loc=1.1, scale=0.1).cdf).statistic < 0.01
    tri = Value.model_validate({"min": 0.0, "max": 2.0, "distribution": {"kind": "triangular", "mode": 0.5}})
    x = np.array([tri.distribution.ppf(v, 0.0, 2.0) for v in u])
    assert kstest(x, triang(0.25, loc=0.0, scale=2.0).cdf).statistic < 0.01


def test_yaml_1_2_exponents_are_numbers_and_quoted_numbers_are_not(tmp_path):
    """PyYAML reads 1e3 and 5.0e2 as strings (YAML 1.1); wcopt reads them as the numbers they mean."""
    p = write(tmp_path, BASE.replace("amplitude: 5.0", "amplitude: 5.0e0").replace(
        "{min: 0.8, max: 1.2}", "{min: 8e-1, max: 12e-1}"))
    c = load_campaign(p)
    assert c.parameters["ka_scale"].min == 0.8 and c.parameters["ka_scale"].max == 1.2
    assert c.faults[0].values["amplitude"].min == 5.0
    p = write(tmp_path, BASE.replace("amplitude: 5.0", "amplitude: '5.0'"))
    assert "expected a number" in error_of(p) or "number" in error_of(p)
