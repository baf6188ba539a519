"""Campaign expansion against the real models' declarations: families, variables, sides, errors."""

import numpy as np
import pytest

from wcopt.cli import main
from wcopt.errors import SpecError
from wcopt.scenarios import designed_matrix, expand, onset_parameter, point_parameters
from wcopt.spec import FaultFamily, Maneuver, OperatingPointCell, Value, load_campaign, locate_error

from tests.conftest import DATA, ROOT

NL_MODEL = ROOT / "models" / "elevator_nonlinear.py"
EQ13 = np.array([[1, 1, 0, 1], [1, 0, 1, 1], [1, 1, 0, 0], [1, 0, 1, 0], [1, 1, 1, 0], [0, 1, 1, 0],
                 [0, 0, -1, 1]])
RESIDUALS = tuple(f"r{j}" for j in range(1, 8))


@pytest.fixture(scope="module")
def nl_model():
    from wcopt.model import load_model
    return load_model(str(NL_MODEL))


def copy_campaign(tmp_path, source, *replacements, extra="", name="c.yaml"):
    """``source`` (a file in tests/data or campaigns) written into tmp_path with text replaced.

    The model path is made absolute, so the copy runs from anywhere.
    """
    text = source.read_text()
    for old, new in replacements:
        assert old in text, old
        text = text.replace(old, new)
    text = text.replace("../../models/", f"{ROOT / 'models'}/").replace("../models/", f"{ROOT / 'models'}/")
    p = tmp_path / name
    p.write_text(text + extra)
    return p


def sides(subs, families, fam_index):
    """residual -> side of the subproblems of one family."""
    return {RESIDUALS[s.residual]: s.side for s in subs if s.family == fam_index}


# ------------------------------------------------------------------ nonlinear: nl_tiny.yaml
def test_nl_tiny_families_and_subproblems(nl_model):
    families, subs, S = expand(load_campaign(DATA / "nl_tiny.yaml"), nl_model)
    assert [f.id for f in families] == ["approach/m0:doublet/fault-free", "approach/m0:doublet/f0:fs2:bias:+",
                                        "approach/m0:doublet/f1:fa:runaway:+"]
    assert [f.column for f in families] == [-1, 1, 3]
    np.testing.assert_array_equal(S, EQ13)      # the model's S-bar (the campaign gives none)
    assert len(subs) == 21 and len({s.id for s in subs}) == 21
    assert subs[0].id == "approach/m0:doublet/fault-free/r1:false"
    # fault-free: every residual is a J^f subproblem
    assert sides(subs, families, 0) == {r: "false" for r in RESIDUALS}
    # fs2 (column 1 of eq. 13): detect where S-bar is 1, J^f where it is 0
    assert sides(subs, families, 1) == {"r1": "detect", "r2": "false", "r3": "detect", "r4": "false",
                                        "r5": "detect", "r6": "detect", "r7": "false"}
    assert sides(subs, families, 2) == {"r1": "detect", "r2": "detect", "r3": "false", "r4": "false",
                                        "r5": "false", "r6": "false", "r7": "detect"}
    for s in subs:
        assert s.id == f"{families[s.family].id}/{RESIDUALS[s.residual]}:{s.side}"


def test_nl_tiny_variables_fixed_values_and_windows(nl_model):
    families, _, _ = expand(load_campaign(DATA / "nl_tiny.yaml"), nl_model)
    free, bias, runaway = families
    # continuous variables: declared parameters first, then the manoeuvre's, as (kernel, lo, hi, multiplier)
    assert free.variables == (("ka_scale", 0.75, 1.25, 1.0), ("mv_amplitude_rad_s", 0.01, 0.03, 1.0))
    assert bias.variables == runaway.variables == free.variables
    fx = dict(bias.fixed)
    assert (fx["fault_code"], fx["fault_sensor"], fx["fault_amplitude"], fx["fault_onset_s"]) == (1.0, 1.0, 2.85, 4.0)
    assert (fx["maneuver_code"], fx["mv_onset_s"], fx["mv_width_s"]) == (2.0, 1.0, 1.5)
    assert (fx["alpha"], fx["beta"], fx["gamma"], fx["noise_scale"]) == (0.2, 0.2, 0.2, 1.0)
    assert fx["dP_Pa"] == 206.8e5                               # the trim's nominal pressure
    assert "fault_code" not in dict(free.fixed) and free.onset == ""
    rx = dict(runaway.fixed)
    assert rx["fault_i_runaway_mA"] == 2.05 and rx["fault_code"] != fx["fault_code"]   # the declared nominal
    assert list(free.fixed) == sorted(free.fixed)
    # the approach trim: 70 m/s at 300 m
    assert np.hypot(fx["u0_mps"], fx["w0_mps"]) == pytest.approx(70.0, rel=1e-9)
    # a point: the variables set their kernel parameters; the window follows the onset (delay 0.5, length 3)
    p = bias.parameters([1.1, 0.02])
    assert p["ka_scale"] == 1.1 and p["mv_amplitude_rad_s"] == 0.02 and p["fault_amplitude"] == 2.85
    assert bias.onset == "fault_onset_s" and bias.window(p) == (4.5, 7.5)
    assert all(np.isnan(free.window(free.parameters([1.0, 0.02]))))


def test_point_parameters_equal_the_family_point(nl_model):
    families, _, _ = expand(load_campaign(DATA / "nl_tiny.yaml"), nl_model)
    point = point_parameters(
        nl_model, parameters={"ka_scale": Value.model_validate(1.1)},
        maneuver=Maneuver(kind="doublet", amplitude_rad_s=0.02, onset_s=1.0, width_s=1.5),
        fault=FaultFamily(fault="fs2", kind="bias", amplitude=2.85, onset_s=4.0),
        operating_point=OperatingPointCell(name="approach", altitude_m=300, speed_mps=70))
    fam = families[1].parameters([1.1, 0.02])
    shared = {k: v for k, v in fam.items() if k not in ("alpha", "beta", "gamma", "noise_scale")}
    assert {k: point[k] for k in shared} == shared
    minus = point_parameters(nl_model, fault=FaultFamily(fault="fs2", kind="bias", amplitude=2.85, onset_s=5.0), sign=-1.0)
    assert minus["fault_amplitude"] == -2.85 and minus["fault_sensor"] == 1.0
    assert onset_parameter(nl_model, FaultFamily(fault="fa", kind="runaway")) == "fault_onset_s"
    with pytest.raises(SpecError, match=r"parameters.ka_scale: one scenario needs one value"):
        point_parameters(nl_model, parameters={"ka_scale": Value.model_validate({"min": 0.9, "max": 1.1})})


# ------------------------------------------------------------------ nonlinear: paper.yaml
def test_paper_variables_in_declared_order_with_multipliers(nl_model, tmp_path):
    # the campaign names dP_scale before ka_scale and width_s before amplitude: the declaration decides
    p = copy_campaign(tmp_path, ROOT / "campaigns" / "paper.yaml",
                      ("  ka_scale: {min: 0.75, max: 1.25}\n  dP_scale: {min: 0.9, max: 1.0}",
                       "  dP_scale: {min: 0.9, max: 1.0}\n  ka_scale: {min: 0.75, max: 1.25}"),
                      ("amplitude_rad_s: {min: 0.01, max: 0.03}, width_s: {min: 1.0, max: 2.0}",
                       "width_s: {min: 1.0, max: 2.0}, amplitude_rad_s: {min: 0.01, max: 0.03}"))
    for path in (ROOT / "campaigns" / "paper.yaml", p):
        families, subs, S = expand(load_campaign(path), nl_model)
        assert len(families) == 2 * 2 * 8 and len(subs) == 216
        doublet = families[0]
        assert doublet.id == "approach/m0:doublet/fault-free"
        assert doublet.variables == (("ka_scale", 0.75, 1.25, 1.0), ("dP_Pa", 0.9, 1.0, 206.8e5),
                                     ("mv_amplitude_rad_s", 0.01, 0.03, 1.0), ("mv_width_s", 1.0, 2.0, 1.0))
        runaway = next(f for f in families if f.id == "approach/m0:doublet/f3:fa:runaway:+")
        assert runaway.variables == doublet.variables + (("fault_i_runaway_mA", 1.8, 2.2, 1.0),)
        pullup = next(f for f in families if f.id == "cruise/m1:pullup/fault-free")
        assert [v[0] for v in pullup.variables] == ["ka_scale", "dP_Pa", "mv_n_z"]
        # a campaign value of dP_scale is a fraction of 206.8 bar; the kernel gets Pa
        assert doublet.parameters([1.0, 0.95, 0.02, 1.5])["dP_Pa"] == 0.95 * 206.8e5


def test_paper_signs_and_dont_care(nl_model):
    families, subs, S = expand(load_campaign(ROOT / "campaigns" / "paper.yaml"), nl_model)
    np.testing.assert_array_equal(S, EQ13)
    ids = [f.id for f in families]
    plus, minus = (families[ids.index(f"approach/m0:doublet/f1:fs2:bias:{s}")] for s in "+-")
    assert dict(plus.fixed)["fault_amplitude"] == 2.85 and dict(minus.fixed)["fault_amplitude"] == -2.85
    assert ids.index("approach/m0:doublet/f1:fs2:bias:-") == ids.index("approach/m0:doublet/f1:fs2:bias:+") + 1
    assert not any(f.id.endswith("f3:fa:runaway:-") for f in families)     # signs default to [1]
    # S-bar[r7, fs3] = -1: no r7 subproblem for fs3 families; every other residual has one
    for i, fam in enumerate(families):
        got = sides(subs, families, i)
        if fam.column == 2:
            assert set(got) == set(RESIDUALS) - {"r7"}
        else:
            assert set(got) == set(RESIDUALS)
        if fam.column >= 0:
            assert got == {r: ("detect" if S[j, fam.column] == 1 else "false")
                           for j, r in enumerate(RESIDUALS) if S[j, fam.column] != -1}


def test_a_list_makes_one_family_per_value(nl_model, tmp_path):
    p = copy_campaign(tmp_path, DATA / "nl_tiny.yaml",
                      ("ka_scale: {min: 0.75, max: 1.25}", "ka_scale: [1.25, 0.75]"),
                      ("amplitude: 2.85,", "amplitude: [2.0, 2.85], signs: [1, -1],"))
    families, subs, _ = expand(load_campaign(p), nl_model)
    head = ("approach/ka_scale=0.75/m0:doublet", "approach/ka_scale=1.25/m0:doublet")
    assert [f.id for f in families] == [
        f"{h}/{tail}" for h in head for tail in
        ("fault-free", "f0:fs2:bias,amplitude=2:+", "f0:fs2:bias,amplitude=2.85:+",
         "f0:fs2:bias,amplitude=2:-", "f0:fs2:bias,amplitude=2.85:-", "f1:fa:runaway:+")]
    assert len(subs) == 12 * 7
    for f in families:          # a set is not a search variable: only the manoeuvre amplitude is searched
        assert f.variables == (("mv_amplitude_rad_s", 0.01, 0.03, 1.0),)
        assert dict(f.fixed)["ka_scale"] == (0.75 if "ka_scale=0.75" in f.id else 1.25)
    amps = [dict(f.fixed).get("fault_amplitude") for f in families[:6]]
    assert amps == [None, 2.0, 2.85, -2.0, -2.85, None]


# ------------------------------------------------------------------ linear: tiny.yaml
def test_tiny_families_through_the_linear_adapter(paper_adapter):
    families, subs, S = expand(load_campaign(DATA / "tiny.yaml"), paper_adapter)
    assert [f.id for f in families] == ["m0:step/fault-free", "m0:step/f0:fs2:bias:+", "m0:step/f0:fs2:bias:-",
                                        "m0:step/f1:fa:ramp:+"]
    assert [f.column for f in families] == [-1, 1, 1, 3]
    np.testing.assert_array_equal(S, EQ13)
    assert len(subs) == 4 * 7
    free, plus, minus, ramp = families
    assert free.variables == (("ka", 5.625, 9.375, 1.0), ("command_amplitude", -5.0, 5.0, 1.0))
    # the signed fault amplitude: the - family's multiplier is -1, so its kernel amplitude is negative
    assert plus.variables == free.variables + (("fault_amplitude", 2.0, 4.0, 1.0),)
    assert minus.variables == free.variables + (("fault_amplitude", 2.0, 4.0, -1.0),)
    assert minus.parameters([7.5, 1.0, 3.0])["fault_amplitude"] == -3.0
    assert plus.parameters([7.5, 1.0, 3.0])["fault_amplitude"] == 3.0
    assert ramp.variables == free.variables and dict(ramp.fixed)["fault_amplitude"] == 31.0
    fx = dict(minus.fixed)
    assert (fx["command_code"], fx["command_onset_s"], fx["fault_input"], fx["fault_code"], fx["fault_onset_s"]) \
        == (1.0, 1.0, 1.0, 1.0, 5.0)
    assert dict(ramp.fixed)["fault_input"] == 3.0 and dict(ramp.fixed)["fault_code"] == 3.0
    assert fx["noise_scale"] == 0.0
    assert minus.window(minus.parameters([7.5, 1.0, 3.0])) == (6.0, 11.0)
    assert sides(subs, families, 0) == {r: "false" for r in RESIDUALS}
    assert sides(subs, families, 3) == {"r1": "detect", "r2": "detect", "r3": "false", "r4": "false",
                                        "r5": "false", "r6": "false", "r7": "detect"}


def test_designed_matrix_override_and_shape(paper_adapter, tmp_path):
    p = copy_campaign(tmp_path, DATA / "tiny.yaml",
                      extra="designed_matrix: [[1,1,0,1],[1,0,1,1],[1,1,0,0],[1,0,1,0],[1,-1,1,0],[0,1,1,0],"
                            "[0,0,-1,1]]\n")
    families, subs, S = expand(load_campaign(p), paper_adapter)
    assert S[4, 1] == -1
    assert "r5" not in sides(subs, families, 1) and len(subs) == 4 * 7 - 2     # both fs2 families
    p = copy_campaign(tmp_path, DATA / "tiny.yaml", extra="designed_matrix: [[1, 0], [0, 1]]\n")
    with pytest.raises(SpecError, match=r"designed_matrix: shape \(2, 2\), expected \(7, 4\)"):
        designed_matrix(load_campaign(p), paper_adapter)


# ------------------------------------------------------------------ bad campaigns
NL_BAD = {
    "undeclared parameter": (("  ka_scale: {min", "  kq_scale: {min"), "parameters.kq_scale",
                             "not a parameter the model declares"),
    "undeclared maneuver kind": (("kind: doublet", "kind: loop"), "maneuvers.0.kind", "no manoeuvre 'loop'"),
    "undeclared maneuver parameter": (("width_s: 1.5", "width_s: 1.5, n_z: 1.2"), "maneuvers.0.n_z",
                                      "not a parameter the model declares"),
    "undeclared fault": (("fault: fs2", "fault: fs9"), "faults.0.fault", "no fault 'fs9'"),
    "kind the fault does not take": (("fault: fs2, kind: bias, amplitude: 2.85", "fault: fs1, kind: runaway"),
                                     "faults.0.kind", "not 'runaway'"),
    "undeclared fault kind": (("kind: runaway", "kind: meltdown"), "faults.1.kind", "not 'meltdown'"),
    "undeclared operating-point field": (("altitude_m: 300", "altitude_ft: 1000"), "operating_points.0.altitude_ft",
                                         "not an operating-point field"),
    "parameter out of bounds": (("ka_scale: {min: 0.75, max: 1.25}", "ka_scale: 3.0"), "parameters.ka_scale",
                                "outside the model's bounds [0.5, 1.5]"),
    "set partly out of bounds": (("ka_scale: {min: 0.75, max: 1.25}", "ka_scale: [0.75, 3.0]"),
                                 "parameters.ka_scale", "outside the model's bounds [0.5, 1.5]"),
    "negative onset": (("amplitude: 2.85, onset_s: 4.0", "amplitude: 2.85, onset_s: -1.0"), "faults.0.onset_s",
                       "outside the model's bounds [0, 600]"),
    "range partly out of bounds": (("ka_scale: {min: 0.75, max: 1.25}", "ka_scale: {min: 0.2, max: 1.25}"),
                                   "parameters.ka_scale", "outside the model's bounds"),
    "operating point out of bounds": (("speed_mps: 70", "speed_mps: 200"), "operating_points.0.speed_mps",
                                      "outside the model's bounds [60, 90]"),
    "unknown choice": (("speed_mps: 70", "speed_mps: 70, turbulence: hurricane"), "operating_points.0.turbulence",
                       "not one of none, light, moderate, severe"),
    "onset past the horizon": (("amplitude: 2.85, onset_s: 4.0", "amplitude: 2.85, onset_s: 7.8"),
                               "faults.0.onset_s", "past the horizon"),
}
LINEAR_BAD = {
    "operating points on a linear model": (("faults:", "operating_points:\n  - {name: approach, altitude_m: 300}\n"
                                                        "faults:"), "operating_points",
                                           "the model has no operating point"),
    "linear parameter out of bounds": (("ka: {min: 5.625, max: 9.375}", "ka: {min: 1.0, max: 9.375}"),
                                       "parameters.ka", "outside the model's bounds [3.75, 11.25]"),
    "linear range outside by one ulp": (("ka: {min: 5.625, max: 9.375}", "ka: {min: 3.7499999999999996, max: 11.25}"),
                                        "parameters.ka", "[3.7499999999999996, 11.25] is outside the model's bounds "
                                                         "[3.75, 11.25] mm/s/mA"),
    "linear value outside by one ulp": (("ka: {min: 5.625, max: 9.375}", "ka: 11.250000000000002"),
                                        "parameters.ka", "11.250000000000002 is outside the model's bounds "
                                                         "[3.75, 11.25] mm/s/mA"),
    "linear undeclared parameter": (("  ka: {min", "  kq: {min"), "parameters.kq", "it has a, kp, ka, kf"),
    "linear undeclared command kind": (("kind: step", "kind: sweep"), "maneuvers.0.kind", "no manoeuvre 'sweep'"),
    "linear fault kind": (("kind: ramp", "kind: jam"), "faults.1.kind", "not 'jam'"),
}
CASES = [(DATA / "nl_tiny.yaml", k, *v) for k, v in NL_BAD.items()] + \
        [(DATA / "tiny.yaml", k, *v) for k, v in LINEAR_BAD.items()]


def field_line(path, field) -> int:
    """1-based line of the campaign text where the replaced field is written."""
    key = field.split(".")[-1]
    key = {"kind": "kind:", "fault": "fault:"}.get(key, key)
    lines = path.read_text().splitlines()
    if field == "operating_points":
        return next(i for i, l in enumerate(lines, 1) if l.startswith("operating_points:"))
    if field.startswith("faults.") or field.startswith("maneuvers."):
        top, index = field.split(".")[:2]
        start = next(i for i, l in enumerate(lines) if l.startswith(f"{top}:"))
        items = [i for i, l in enumerate(lines) if i > start and l.startswith("  - ")]
        return items[int(index)] + 1
    return next(i for i, l in enumerate(lines, 1) if f"{key}:" in l and not l.lstrip().startswith("#"))


@pytest.mark.parametrize("source,case,replacement,field,message", CASES, ids=[c[1] for c in CASES])
def test_bad_campaign_names_file_line_and_field(nl_model, paper_adapter, tmp_path, capsys, source, case,
                                                replacement, field, message):
    p = copy_campaign(tmp_path, source, replacement)
    model = nl_model if source.name == "nl_tiny.yaml" else paper_adapter
    campaign = load_campaign(p)         # valid against the schema: the model is what refuses it
    with pytest.raises(SpecError) as e:
        expand(campaign, model)
    raw = str(e.value)
    assert raw.startswith(f"{field}: ") and message in raw, raw
    line = field_line(p, field)
    located = locate_error(p, raw)
    assert located == f"{p}:{line}: {raw}"
    # the CLI: exit 2, one line on stderr naming file:line and the field, nothing written
    out = tmp_path / "out"
    code = main(["run", str(p), "--out", str(out)])
    stdout, stderr = capsys.readouterr()
    assert code == 2
    assert stderr.splitlines() == [f"wcopt: error: {located}"], stderr
    assert not out.exists()


def test_a_set_cannot_slip_past_the_declared_bounds(nl_model, tmp_path):
    p = copy_campaign(tmp_path, DATA / "nl_tiny.yaml",
                      ("ka_scale: {min: 0.75, max: 1.25}", "ka_scale: {min: 0.8, max: 1.2, values: [3.0]}"))
    with pytest.raises(SpecError, match=r"parameters\.ka_scale"):
        expand(load_campaign(p), nl_model)


def test_the_elevator_s_fault_onset_is_required(nl_model):
    with pytest.raises(SpecError, match=r"fault.onset_s: required"):
        point_parameters(nl_model, fault=FaultFamily(fault="fs2", kind="bias", amplitude=2.85))
