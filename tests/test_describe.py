"""``wcopt describe``: what a model declares, checked against the models' own declarations."""

import json
import math

import pytest

from wcopt.cli import main
from wcopt.model.contract import Parameter
from wcopt.model.describe import ParameterInfo, describe_model

from tests.conftest import DATA, PAPER_MODEL, ROOT

EMA = ROOT / "models" / "ema.py"
ELEVATOR = ROOT / "models" / "elevator_nonlinear.py"


def run_cli(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_paper_linear_text_states_its_declarations(capsys):
    code, out, err = run_cli(capsys, "describe", PAPER_MODEL)
    assert code == 0, err
    assert out.startswith("model paper_linear (") and "linear, sample time 0.01 s" in out.splitlines()[0]
    lines = out.splitlines()
    # parameters as models/paper_linear.py declares them: NOMINAL, UNITS, parameter_bounds
    for name, unit, nominal, bounds in (("a", "1/s", "5", "[0.1, 100]"), ("kp", "mA/mm", "2", "[0.1, 20]"),
                                        ("ka", "mm/s/mA", "7.5", "[3.75, 11.25]"), ("kf", "deg/mm", "1.3", "[0.5, 3]")):
        row = next(ln.split() for ln in lines if ln.split()[:1] == [name])
        assert row[1:4] == [unit, nominal, bounds.split()[0]] and row[4] == bounds.split()[1]
    # S-bar, eq. (13), row by row under the fault names, with the legend of -1
    i = next(k for k, ln in enumerate(lines) if ln.startswith("S-bar ("))
    assert "-1 = don't care" in lines[i]
    assert lines[i + 1].split() == ["fs1", "fs2", "fs3", "fa"]
    eq13 = ((1, 1, 0, 1), (1, 0, 1, 1), (1, 1, 0, 0), (1, 0, 1, 0), (1, 1, 1, 0), (0, 1, 1, 0), (0, 0, -1, 1))
    for j, row in enumerate(eq13):
        assert lines[i + 2 + j].split() == [f"r{j + 1}"] + [str(v) for v in row]
    # residual units and the paper's thresholds (Sec. VI)
    units = ("mm", "mm", "deg", "mm", "mm", "deg", "mm/s")
    for j, (u, th) in enumerate(zip(units, (0.5,) * 6 + (5.0,))):
        assert f"  r{j + 1}         {u:8} reference J_th {th:g}" in lines
    assert "noise: n1 (std 0.015), n2 (std 0.03), n3 (std 0.015)" in out
    assert "operating point: none" in out and "measured signals: none" in out


def test_paper_linear_is_multi_affine_so_the_proof_applies():
    # A = -kp ka, B = [kp ka, -kp ka, ka, ...], C = [1, kf, 1]: affine in each of kp, ka, kf (a is unused)
    d = describe_model(__import__("wcopt").load_model(str(PAPER_MODEL)))
    assert d.linear and d.proof.applies
    assert set(d.proof.affine) == {"a", "kp", "ka", "kf"} and d.proof.not_affine == () and d.proof.joint == ""
    assert dict((n, (lo, hi)) for n, lo, hi in d.proof.box)["ka"] == (3.75, 11.25)


def test_the_proof_check_finds_a_reciprocal_parameter(tmp_path, capsys):
    """The linear template's plant has R/L, (Ke + kp)/L, kp/L, 1/L and Kt/J, b/J: not affine in L or J only."""
    assert run_cli(capsys, "new", "motor", "--linear", "--out", tmp_path)[0] == 0
    code, out, err = run_cli(capsys, "describe", tmp_path / "motor.py", "--json")
    assert code == 0, err
    proof = json.loads(out)["proof"]
    assert proof["applies"] is False
    assert set(proof["not_multi_affine_in"]) == {"L", "J"}
    assert set(proof["multi_affine_in"]) == {"R", "Kt", "Ke", "b", "kp", "a"} and proof["joint"] == ""
    assert all(why.startswith("not proven: the plant's matrices are not multi-affine") for why in
               proof["not_multi_affine_in"].values())


def test_ema_fault_kinds_faults_and_sbar(capsys):
    code, out, err = run_cli(capsys, "describe", EMA, "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["kind"] == "nonlinear" and d["proof"] is None and d["frame_s"] == 0.002
    kinds = {k["name"]: k for k in d["fault_kinds"]}
    assert list(kinds) == ["bias", "drift", "offset", "torque_loss", "jam"]
    assert [p["name"] for p in kinds["jam"]["parameters"]] == ["onset_s"]
    loss = kinds["torque_loss"]["parameters"][1]
    assert (loss["name"], loss["unit"], loss["nominal"], loss["lower"], loss["upper"]) == ("loss", "-", 0.5, 0.0, 1.0)
    faults = {f["name"]: f for f in d["faults"]}
    assert faults["f_tau"] == {"name": "f_tau", "unit": "N m", "enters": "motor shaft torque",
                               "kinds": ["offset", "torque_loss", "jam"]}
    assert d["designed"]["rows"] == [[0, 1, 1, 0], [1, -1, 0, 0], [1, 1, 0, 1], [0, 1, 1, 1]]
    assert "-1 = don't care" in d["designed"]["legend"]
    assert [(r["name"], r["unit"]) for r in d["residuals"]] == [("r1", "mm"), ("r2", "A"), ("r3", "N m"), ("r4", "mm")]
    assert [n["name"] for n in d["noise"]] == ["n_i", "n_theta", "n_x"]
    params = {p["name"]: p for p in d["parameters"]}
    assert (params["trim_mm"]["unit"], params["trim_mm"]["lower"], params["trim_mm"]["upper"]) == ("mm", -20.0, 12.0)


def test_elevator_operating_point_and_manoeuvres(capsys):
    code, out, err = run_cli(capsys, "describe", ELEVATOR)
    assert code == 0, err
    assert "nonlinear, sample time 0.01 s" in out.splitlines()[0]
    assert "L1 proof: none" in out
    row = next(ln.split() for ln in out.splitlines() if ln.split()[:1] == ["altitude_m"])
    assert row[:5] == ["altitude_m", "m", "0", "[0,", "3000]"]
    assert "turbulence: one of none, light, moderate, severe (default none)" in out
    for kind in ("doublet", "3211", "sweep", "pullup", "pushover", "step"):
        assert f"\n  {kind}" in out
    assert "  fa         mA       servo-valve current; kinds: ofc_liquid, ofc_solid, runaway, jam" in out


def test_a_required_parameter_is_said_so():
    p = ParameterInfo.of(Parameter("onset_s", "s", math.nan, 0.0, math.inf, "fault onset"))
    assert p.required and p.cells()[2] == "required" and p.cells()[3] == "[0, inf)"
    assert p.to_dict()["nominal"] is None and p.to_dict()["required"] is True
    assert ParameterInfo.of(Parameter("x", "s", 1.0, math.ulp(0.0))).cells()[3] == "(0, inf)"


@pytest.mark.parametrize("ref, words", [("no/such/model.py", "model file not found"),
                                        (str(DATA / "bad_dims_model.py"), "B has 2 columns")])
def test_a_bad_model_is_one_line_and_exit_2(capsys, ref, words):
    code, out, err = run_cli(capsys, "describe", ref)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and words in err and err.startswith("wcopt: error:")
