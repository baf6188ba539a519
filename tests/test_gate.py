"""`wcopt gate`: margin regressions against a baseline, exit codes, table, JSON and JUnit XML."""

import copy
import dataclasses
import json
import math
import xml.etree.ElementTree as ET

import pytest
import yaml

import wcopt
from wcopt.cli import main
from wcopt.errors import SpecError
from wcopt.export import read_thresholds, write_thresholds
from wcopt.gate import compare_thresholds, format_gate, junit_xml

from tests.conftest import DATA

STANDARD_JUNIT_TAGS = {"testsuites", "testsuite", "properties", "property", "testcase", "failure", "system-out"}


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """The tiny campaign's thresholds.yaml (run once) and its YAML document."""
    ts = wcopt.run(DATA / "tiny.yaml")
    path = write_thresholds(ts, tmp_path_factory.mktemp("gate") / "base.yaml")
    doc = yaml.safe_load(path.read_text())
    # what the tests below rely on: r4 has no fault to detect, the others a finite positive margin
    assert math.isinf(doc["residuals"]["r4"]["margin"])
    assert all(0 < doc["residuals"][r]["margin"] < math.inf and doc["residuals"][r]["feasible"]
               for r in ("r1", "r3", "r5"))
    return path, doc


def variant(base, tmp_path, name, **margins):
    """Write a copy of the base document with some residuals' margins replaced (j_detect kept consistent).

    ``margins``: residual -> new margin; None removes the residual.
    """
    doc = copy.deepcopy(base[1])
    for res, m in margins.items():
        if m is None:
            del doc["residuals"][res]
            continue
        r = doc["residuals"][res]
        r["margin"] = m
        if m >= 0 or not math.isfinite(r["j_detect"]):
            r["j_detect"] = r["j_false"] + m
        else:                      # infeasible: J^f rises above J^d (theta, and so J^d, is never negative)
            r["j_false"] = r["j_detect"] - m
        r["feasible"] = r["j_false"] < r["j_detect"]
    p = tmp_path / f"{name}.yaml"
    p.write_text(yaml.safe_dump(doc, sort_keys=False))
    return p


def write_doc(tmp_path, name, doc):
    p = tmp_path / f"{name}.yaml"
    p.write_text(yaml.safe_dump(doc, sort_keys=False))
    return p


def gate(capsys, *argv):
    code = main(["gate", *map(str, argv)])
    out, err = capsys.readouterr()
    return code, out, err


def status_of(out: str) -> dict:
    """residual -> status from the printed table."""
    rows = {}
    for line in out.splitlines():
        parts = line.split()
        if parts and parts[0].startswith("r") and parts[0][1:].isdigit():
            rows[parts[0]] = parts[5]
    return rows


def junit(path):
    root = ET.parse(path).getroot()
    suites = root.findall("testsuite") if root.tag == "testsuites" else [root]
    assert len(suites) == 1
    return root, suites[0]


# ------------------------------------------------------------------ pass / fail
def test_gate_against_itself_passes(capsys, base, tmp_path):
    path, doc = base
    xml = tmp_path / "self.xml"
    code, out, err = gate(capsys, path, "--baseline", path, "--junit", xml)
    assert code == 0, err
    assert status_of(out) == {r: "ok" for r in doc["residuals"]}
    assert "gate: PASSED" in out.splitlines()[-1]
    root, suite = junit(xml)
    assert suite.get("name") == "wcopt.gate"
    assert (suite.get("tests"), suite.get("failures"), suite.get("errors")) == (str(len(doc["residuals"])), "0", "0")
    assert float(suite.get("time")) >= 0
    assert sorted(c.get("name") for c in suite.iter("testcase")) == sorted(f"margin.{r}" for r in doc["residuals"])
    assert not list(root.iter("failure"))


def test_one_shrunk_margin_fails_and_junit_names_it(capsys, base, tmp_path):
    path, doc = base
    old = doc["residuals"]["r3"]["margin"]
    new = variant(base, tmp_path, "shrunk", r3=old - 0.1)
    xml = tmp_path / "shrunk.xml"
    code, out, err = gate(capsys, new, "--baseline", path, "--tolerance", 0.05, "--junit", xml)
    assert code == 1, err
    st = status_of(out)
    assert st.pop("r3") == "REGRESSED" and set(st.values()) == {"ok"}
    assert "gate: FAILED" in out.splitlines()[-1] and "r3" in out.splitlines()[-1]

    root, suite = junit(xml)
    assert {e.tag for e in root.iter()} <= STANDARD_JUNIT_TAGS
    assert suite.get("failures") == "1" and suite.get("tests") == str(len(doc["residuals"]))
    failed = [c for c in suite.iter("testcase") if c.find("failure") is not None]
    assert [(c.get("classname"), c.get("name")) for c in failed] == [("wcopt.gate", "margin.r3")]
    msg = failed[0].find("failure").get("message")
    assert f"{old:.4g}" in msg and f"{old - 0.1:.4g}" in msg and "tolerance 0.05" in msg


def test_shrink_within_tolerance_passes(capsys, base, tmp_path):
    path, doc = base
    new = variant(base, tmp_path, "slightly", r3=doc["residuals"]["r3"]["margin"] - 0.01)
    code, out, err = gate(capsys, new, "--baseline", path, "--tolerance", 0.05)
    assert code == 0, err
    assert status_of(out)["r3"] == "ok"
    code, out, _ = gate(capsys, new, "--baseline", path)        # default tolerance 0: the same shrink fails
    assert code == 1 and status_of(out)["r3"] == "REGRESSED"


# ------------------------------------------------------------------ tolerance boundary
@pytest.mark.parametrize("tolerance,relative,expected", [
    (0.25, False, 0),          # shrink 0.5 -> 0.25 equals the tolerance: not "more than"
    (0.2499, False, 1),
    (0.5, True, 0),            # 0.5 x |0.5| = 0.25: on the boundary
    (0.49, True, 1),
    (0.25, True, 1),           # the same number read as a fraction allows only 0.125
])
def test_tolerance_boundary(capsys, base, tmp_path, tolerance, relative, expected):
    old = variant(base, tmp_path, "old", r1=0.5)
    new = variant(base, tmp_path, "new", r1=0.25)
    code, out, err = gate(capsys, new, "--baseline", old, "--tolerance", tolerance, *(["--relative"] if relative else []))
    assert code == expected, out + err
    assert status_of(out)["r1"] == ("REGRESSED" if expected else "ok")


def test_relative_tolerance_scales_with_each_old_margin(base):
    ts = read_thresholds(base[0])
    # shrink every finite margin by 5 % of itself: passes at 10 %, fails at 4 %
    shrunk = dataclasses.replace(ts, residuals=tuple(
        dataclasses.replace(r, margin=r.margin * 0.95, j_detect=r.j_false + r.margin * 0.95)
        if math.isfinite(r.margin) else r for r in ts.residuals))
    assert compare_thresholds(shrunk, ts, 0.1, relative=True).passed
    assert not compare_thresholds(shrunk, ts, 0.1, relative=False).passed     # r7's 2.4 mm/s > 0.1
    rep = compare_thresholds(shrunk, ts, 0.04, relative=True)
    assert set(rep.regressed) == {r.residual for r in ts.residuals if math.isfinite(r.margin) and r.margin > 0}


# ------------------------------------------------------------------ infinite margins
def test_infinite_margins(capsys, base, tmp_path):
    path, doc = base
    # both infinite: equal, even with a relative tolerance of 0
    rep = compare_thresholds(read_thresholds(path), read_thresholds(path), 0.0, relative=True)
    e = rep.entry("r4")
    assert e.status == "ok" and e.change == 0.0 and math.isinf(e.old_margin)
    # infinite -> finite: a regression that no tolerance covers
    finite = variant(base, tmp_path, "finite", r4=5.0)
    for extra in (["--tolerance", 1e9], ["--tolerance", 0.99, "--relative"]):
        code, out, _ = gate(capsys, finite, "--baseline", path, *extra)
        assert code == 1 and status_of(out)["r4"] == "REGRESSED"
    # finite -> infinite: improved, passes
    code, out, _ = gate(capsys, path, "--baseline", finite)
    assert code == 0 and status_of(out)["r4"] == "improved"


# ------------------------------------------------------------------ feasibility, missing, new
def test_feasible_to_infeasible_regresses_whatever_the_tolerance(capsys, base, tmp_path):
    path, doc = base
    bad = variant(base, tmp_path, "infeasible", r5=-0.01)
    assert yaml.safe_load(bad.read_text())["residuals"]["r5"]["feasible"] is False
    code, out, _ = gate(capsys, bad, "--baseline", path, "--tolerance", 1e3)
    assert code == 1
    line = next(x for x in out.splitlines() if x.startswith("r5 "))
    assert "REGRESSED" in line and "infeasible" in line
    # infeasible in both, same margin: ok; infeasible -> feasible: improved
    code, out, _ = gate(capsys, bad, "--baseline", bad)
    assert code == 0 and status_of(out)["r5"] == "ok"
    code, out, _ = gate(capsys, path, "--baseline", bad)
    assert code == 0 and status_of(out)["r5"] == "improved"


def test_missing_residual_fails_and_new_residual_does_not(capsys, base, tmp_path):
    path, doc = base
    fewer = variant(base, tmp_path, "fewer", r5=None)
    xml = tmp_path / "missing.xml"
    code, out, _ = gate(capsys, fewer, "--baseline", path, "--tolerance", 1e3, "--junit", xml)
    assert code == 1 and status_of(out)["r5"] == "missing"
    _, suite = junit(xml)
    assert [c.get("name") for c in suite.iter("testcase") if c.find("failure") is not None] == [
        "margin.r5", "files.residuals"]
    code, out, _ = gate(capsys, path, "--baseline", fewer)     # a new residual fails closed ...
    assert code == 1 and status_of(out)["r5"] == "new" and "residual sets differ" in out
    code, out, _ = gate(capsys, path, "--baseline", fewer, "--allow", "residuals")   # ... unless allowed
    assert code == 0 and status_of(out)["r5"] == "new" and "gate: PASSED" in out


# ------------------------------------------------------------------ the files must match, unless allowed
def test_a_different_campaign_fails_unless_allowed(capsys, base, tmp_path):
    path, doc = base
    d = copy.deepcopy(doc)
    d["provenance"]["campaign"]["sha256"] = "0" * 64
    d["designed_matrix"][2] = [1, 1, 1, 0]
    other = write_doc(tmp_path, "other", d)
    xml = tmp_path / "c.xml"
    code, out, err = gate(capsys, other, "--baseline", path, "--junit", xml)
    assert code == 1 and "campaign hashes differ" in out and "designed matrices differ (rows r3)" in out
    failed = [c for c in junit(xml)[1].iter("testcase") if c.find("failure") is not None]
    assert [c.get("name") for c in failed] == ["files.campaign", "files.campaign"]
    assert {c.find("failure").get("type") for c in failed} == {"wcopt.FilesDiffer"}
    code, out, err = gate(capsys, other, "--baseline", path, "--allow", "campaign")
    assert code == 0, err
    warnings = [x for x in out.splitlines() if x.startswith("warning:")]
    assert len(warnings) == 2 and "000000000000" in warnings[0] and "(allowed: --allow campaign)" in warnings[1]
    code, out, _ = gate(capsys, other, "--baseline", path, "--json", "--allow", "campaign")
    assert len(json.loads(out)["warnings"]) == 2
    code, out, _ = gate(capsys, path, "--baseline", path)
    assert "warning" not in out


@pytest.mark.parametrize("edit,kind", [
    (lambda d: d["provenance"]["model"].update(sha256="f" * 64), "model"),
    (lambda d: d["residuals"]["r3"].update(unit="in"), "units"),
    (lambda d: d.update(residuals={}), "residuals"),
])
def test_other_model_units_or_no_residuals_fail_unless_allowed(capsys, base, tmp_path, edit, kind):
    d = copy.deepcopy(base[1])
    edit(d)
    other = write_doc(tmp_path, kind, d)
    code, out, _ = gate(capsys, other, "--baseline", base[0])
    assert code == 1 and f"--allow {kind}" in out
    # allowed, the difference only warns; an empty new file still fails: every residual is missing
    assert gate(capsys, other, "--baseline", base[0], "--allow", kind)[0] == (1 if kind == "residuals" else 0)
    if kind == "residuals":      # an empty baseline against a full file: every residual is new
        assert gate(capsys, base[0], "--baseline", other)[0] == 1
        assert gate(capsys, base[0], "--baseline", other, "--allow", kind)[0] == 0


@pytest.mark.parametrize("field,value,needle", [
    ("margin", float("nan"), "not a number"), ("margin", None, "not a number"),
    ("j_false", float("nan"), "not a number"), ("margin", float("inf"), "infinite although a fault"),
    ("margin", 123.0, "does not equal J^d - J^f"), ("feasible", False, "contradicts feasible"),
])
def test_a_margin_that_cannot_be_compared_fails_closed(capsys, base, tmp_path, field, value, needle):
    """On either side: a NaN baseline margin used to pass."""
    d = copy.deepcopy(base[1])
    d["residuals"]["r3"][field] = value
    odd = write_doc(tmp_path, "odd", d)
    for argv in ((odd, "--baseline", base[0]), (base[0], "--baseline", odd)):
        code, out, _ = gate(capsys, *argv)
        assert code == 1 and status_of(out)["r3"] == "REGRESSED" and needle in out, out


def test_unknown_allow_is_bad_input(capsys, base):
    code, _, err = gate(capsys, base[0], "--baseline", base[0], "--allow", "everything")
    assert code == 2 and "--allow everything: use one of campaign, model, units, residuals" in err


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize("case", ["missing new", "missing baseline", "campaign file", "schema 4", "bad yaml",
                                  "residuals list", "negative tolerance", "nan tolerance"])
def test_bad_input_exit_2_one_line(capsys, base, tmp_path, case):
    path, doc = base
    d = copy.deepcopy(doc)
    named = None
    if case == "missing new":
        argv, named = [tmp_path / "nope.yaml", "--baseline", path], "nope.yaml"
    elif case == "missing baseline":
        argv, named = [path, "--baseline", tmp_path / "nope.yaml"], "nope.yaml"
    elif case == "campaign file":
        argv, named = [DATA / "tiny.yaml", "--baseline", path], "tiny.yaml"
    elif case == "schema 4":
        d["schema_version"] = 4      # 3 (adaptive, scheduled) is readable
        argv, named = [write_doc(tmp_path, "v2", d), "--baseline", path], "v2.yaml"
    elif case == "bad yaml":
        p = tmp_path / "broken.yaml"
        p.write_text("kind: wcopt-thresholds\nresiduals: [r1: {\n")
        argv, named = [path, "--baseline", p], "broken.yaml"
    elif case == "residuals list":
        d["residuals"] = list(d["residuals"])
        argv, named = [write_doc(tmp_path, "listy", d), "--baseline", path], "listy.yaml"
    elif case == "negative tolerance":
        argv, named = [path, "--baseline", path, "--tolerance", -0.1], "--tolerance"
    else:
        argv, named = [path, "--baseline", path, "--tolerance", "nan"], "--tolerance"
    xml = tmp_path / "never.xml"
    code, out, err = gate(capsys, *argv, "--junit", xml)
    assert code == 2
    assert out == "" and not xml.exists()
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("wcopt: error: ") and named in lines[0], err


def test_negative_tolerance_in_the_api():
    with pytest.raises(SpecError, match="tolerance"):
        compare_thresholds(None, None, -1.0)


# ------------------------------------------------------------------ JSON and API
def test_json_output(capsys, base, tmp_path):
    path, doc = base
    new = variant(base, tmp_path, "json", r3=doc["residuals"]["r3"]["margin"] - 0.1)
    code, out, _ = gate(capsys, new, "--baseline", path, "--json")
    assert code == 1

    def no_constants(name):
        raise AssertionError(f"not strict JSON: {name}")
    d = json.loads(out, parse_constant=no_constants)
    assert {"passed", "regressions", "residuals", "warnings", "tolerance", "relative"} <= set(d)
    assert d["passed"] is False and d["regressions"] == 1
    res = {r["name"]: r for r in d["residuals"]}
    assert set(res) == set(doc["residuals"])
    for r in res.values():
        assert {"name", "unit", "old_margin", "new_margin", "change", "status"} <= set(r)
    assert res["r3"]["status"] == "REGRESSED" and res["r3"]["change"] == pytest.approx(-0.1)
    assert res["r3"]["unit"] == doc["residuals"]["r3"]["unit"]
    assert res["r4"]["old_margin"] == "inf" and res["r4"]["status"] == "ok"
    code, out, _ = gate(capsys, path, "--baseline", path, "--json")
    assert code == 0 and json.loads(out)["passed"] is True and json.loads(out)["regressions"] == 0


def test_api_report_is_frozen_and_pure(base):
    ts = read_thresholds(base[0])
    worse = dataclasses.replace(ts, residuals=tuple(
        dataclasses.replace(r, margin=r.margin - 1.0, j_detect=r.j_detect - 1.0) if r.residual == "r7" else r
        for r in ts.residuals))
    rep = compare_thresholds(worse, ts, tolerance=0.5)
    assert not rep.passed and rep.regressions == 1 and rep.regressed == ("r7",)
    assert rep.entry("r7").allowed == 0.5 and rep.entry("r7").change == pytest.approx(-1.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        rep.tolerance = 2.0
    assert rep.to_dict()["passed"] is False and rep.to_dict()["regressions"] == 1
    text = format_gate(rep)
    assert text.splitlines()[-1].startswith("gate: FAILED")
    x1, x2 = junit_xml(rep), junit_xml(rep)
    assert x1 == x2
    root = ET.fromstring(x1.encode())
    assert [c.get("name") for c in root.iter("testcase") if c.find("failure") is not None] == ["margin.r7"]


# ------------------------------------------------------------------ --require-converged
def test_require_converged_fails_an_unconverged_bound(capsys, base, tmp_path):
    doc = copy.deepcopy(base[1])
    for r in doc["residuals"].values():
        for ev in r["evidence"].values():
            ev["convergence"].update(converged=True, reason="")
    good = write_doc(tmp_path, "good", doc)
    doc["residuals"]["r3"]["evidence"]["j_false"]["convergence"].update(
        converged=False, reason="m0:step/fault-free/r3:false: best two of 4 restarts differ by 9 % (> 2 %)")
    bad = write_doc(tmp_path, "bad", doc)
    assert gate(capsys, good, "--baseline", good, "--require-converged")[0] == 0
    assert gate(capsys, bad, "--baseline", good)[0] == 0          # without the flag: margins only
    xml = tmp_path / "u.xml"
    code, out, _ = gate(capsys, bad, "--baseline", good, "--require-converged", "--junit", xml)
    assert code == 1 and status_of(out)["r3"] == "UNCONVERGED" and "differ by 9 %" in out
    assert {k: v for k, v in status_of(out).items() if k != "r3"} == {r: "ok" for r in doc["residuals"] if r != "r3"}
    (fail,) = junit(xml)[1].iter("failure")
    assert fail.get("type") == "wcopt.Unconverged" and "J^f not converged" in fail.get("message")


def test_require_converged_fails_a_file_without_a_convergence_record(capsys, tmp_path):
    old = DATA / "thresholds_schema1.yaml"          # schema 1: still read, but it records no convergence
    assert read_thresholds(old).residuals[0].converged() is None
    assert gate(capsys, old, "--baseline", old)[0] == 0
    code, out, _ = gate(capsys, old, "--baseline", old, "--require-converged")
    assert code == 1 and set(status_of(out).values()) == {"UNCONVERGED"} and "no convergence record" in out


def test_what_the_hunt_found_the_gate_passing(capsys, base, tmp_path):
    """An infinite J^d where a fault was detected, a negative J^f, no hashes at all: each fails."""
    path, doc = base
    cases = {}
    d = copy.deepcopy(doc)
    d["residuals"]["r1"]["j_detect"] = d["residuals"]["r1"]["margin"] = math.inf
    cases["inf-detect"] = (d, "margin inf is infinite although a fault is to be detected")
    d = copy.deepcopy(doc)
    r1 = d["residuals"]["r1"]
    r1["j_false"], r1["margin"] = -5.0, r1["j_detect"] + 5.0
    cases["negative"] = (d, "negative J^f or J^d")
    for name, (d, needle) in cases.items():
        p = tmp_path / f"{name}.yaml"
        p.write_text(yaml.safe_dump(d))
        code, out, _ = gate(capsys, p, "--baseline", path)
        assert code == 1 and status_of(out)["r1"] == "REGRESSED" and needle in out, (name, out)
    d = copy.deepcopy(doc)
    d["provenance"] = {}
    (tmp_path / "bare.yaml").write_text(yaml.safe_dump(d))
    code, out, _ = gate(capsys, tmp_path / "bare.yaml", "--baseline", tmp_path / "bare.yaml")
    assert code == 1 and "no campaign hash in the new file" in out and "no model hash" in out
    code, out, _ = gate(capsys, tmp_path / "bare.yaml", "--baseline", tmp_path / "bare.yaml",
                        "--allow", "campaign", "--allow", "model")
    assert code == 0, out
    code, _, err = gate(capsys, path, "--baseline", path, "--tolerance", 1, "--relative")
    assert code == 2 and "must be < 1" in err


def test_the_thresholds_file_of_a_run_folder_must_belong_to_its_run(capsys, base, tmp_path):
    """A CI artefact's thresholds.yaml swapped for another run's (or edited) does not pass the gate as this run's."""
    from wcopt.runrecord import write_record
    path, doc = base
    out = tmp_path / "run"
    out.mkdir()
    write_record(out, DATA / "tiny.yaml", False, doc["provenance"]["store_hash"])
    (out / "thresholds.yaml").write_text(path.read_text())
    code, stdout, err = gate(capsys, out / "thresholds.yaml", "--baseline", path)
    assert code == 0, err                                       # the folder's own file: gated as before
    write_record(out, DATA / "tiny.yaml", False, "f" * 64)      # the folder is another run's
    code, stdout, err = gate(capsys, out / "thresholds.yaml", "--baseline", path)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and stdout == "", err
    assert lines[0].startswith("wcopt: error: ") and str(out / "thresholds.yaml") in lines[0]
    assert "belongs to another run" in lines[0]
    code, stdout, err = gate(capsys, path, "--baseline", out / "thresholds.yaml")     # as the baseline too
    assert code == 2 and "belongs to another run" in err
