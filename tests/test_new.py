"""``wcopt new``: a model and a campaign that run as they are, for both kinds of model."""

import ast
import importlib.util
import json
import math
import tomllib
from importlib import resources

import numpy as np
import pytest
import yaml

from wcopt.cli import main

from tests.conftest import ROOT


def run_cli(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _import(path):
    spec = importlib.util.spec_from_file_location(f"generated_{path.stem}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("kind", ["linear", "nonlinear"])
def test_new_writes_a_model_and_a_campaign_named_for_it(tmp_path, capsys, kind):
    code, out, err = run_cli(capsys, "new", "my_plant", f"--{kind}", "--out", tmp_path / "sub")
    assert code == 0, err
    model, campaign = tmp_path / "sub" / "my_plant.py", tmp_path / "sub" / "my_plant.yaml"
    assert f"wrote {model}" in out and f"wcopt run {campaign}" in out
    text = model.read_text()
    ast.parse(text)                                    # valid Python
    assert "{{" not in text and "{{" not in campaign.read_text()
    assert 'name="my_plant"' in text
    import yaml
    spec = yaml.safe_load(campaign.read_text())
    assert spec["model"] == "my_plant.py" and spec["name"] == "my_plant" and spec["duration_s"] <= 10


def test_new_refuses_an_existing_file_unless_forced(tmp_path, capsys):
    assert run_cli(capsys, "new", "m", "--linear", "--out", tmp_path)[0] == 0
    (tmp_path / "m.py").write_text("# mine\n")
    code, out, err = run_cli(capsys, "new", "m", "--nonlinear", "--out", tmp_path)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "m.py and" in err and "--force" in err
    assert (tmp_path / "m.py").read_text() == "# mine\n"        # untouched
    assert run_cli(capsys, "new", "m", "--nonlinear", "--out", tmp_path, "--force")[0] == 0
    assert "NonlinearModel" in (tmp_path / "m.py").read_text()


@pytest.mark.parametrize("name", ["2fast", "class", "my-plant", "x.y"])
def test_new_refuses_a_name_that_is_not_an_identifier(tmp_path, capsys, name):
    code, out, err = run_cli(capsys, "new", name, "--linear", "--out", tmp_path)
    assert code == 2 and "must be a Python identifier" in err and len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("flags, words", [([], "one of the arguments --linear --nonlinear is required"),
                                          (["--linear", "--nonlinear"], "not allowed with")])
def test_new_needs_exactly_one_kind(tmp_path, capsys, flags, words):
    with pytest.raises(SystemExit) as exc:      # a usage error: argparse's exit, one line
        main(["new", "ok", *flags, "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and words in err and len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_the_templates_are_package_data():
    files = {p.name for p in resources.files("wcopt").joinpath("templates").iterdir()}
    assert {"linear.py.tmpl", "linear.yaml.tmpl", "nonlinear.py.tmpl", "nonlinear.yaml.tmpl"} <= files
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "templates/*.tmpl" in cfg["tool"]["setuptools"]["package-data"]["wcopt"]


def _simulate(capsys, model, *flags):
    code, out, err = run_cli(capsys, "simulate", model, "--duration", 10, "--json", *flags)
    assert code == 0, err
    return json.loads(out)


def test_the_linear_template_has_the_dc_gains_derived_by_hand(tmp_path, capsys):
    """r1 = h[(Js+b) f_w - Kt f_i], r2 = h[f_v + (Ls+R) f_i + Ke f_w], r3 = h (1 - T(s)) f_w + ...: DC gains."""
    run_cli(capsys, "new", "motor", "--linear", "--out", tmp_path)
    model = tmp_path / "motor.py"
    R, Kt, Ke, b, kp = 1.0, 0.1, 0.1, 0.05, 2.0
    T0 = kp * Kt / (R * b + Kt * Ke + kp * Kt)          # closed loop u -> w at s = 0 (= 10/13)
    rest = _simulate(capsys, model)
    assert max(rest["r_max_abs"].values()) < 1e-12       # no command, fault or noise: every residual is 0
    fw = _simulate(capsys, model, "--fault", "fault=f_w,kind=bias,amplitude=1,onset_s=1")["r_final"]
    assert fw["r1"] == pytest.approx(b, rel=1e-6) and fw["r2"] == pytest.approx(Ke, rel=1e-6)
    assert fw["r3"] == pytest.approx(1 - T0, rel=1e-6)
    fi = _simulate(capsys, model, "--fault", "fault=f_i,kind=bias,amplitude=1,onset_s=1")
    assert fi["r_final"]["r1"] == pytest.approx(-Kt, rel=1e-6) and fi["r_final"]["r2"] == pytest.approx(R, rel=1e-6)
    assert fi["r_max_abs"]["r3"] < 1e-12                 # the current sensor is not in the loop: r3 is blind to it
    fv = _simulate(capsys, model, "--fault", "fault=f_v,kind=bias,amplitude=1,onset_s=1")
    assert fv["r_max_abs"]["r1"] < 1e-12 and fv["r_final"]["r2"] == pytest.approx(1.0, rel=1e-6)


def _end_to_end(tmp_path, capsys, kind):
    """new -> run -> simulate --witness -> report -> validate, each exit 0; (thresholds.yaml, validation JSON)."""
    assert run_cli(capsys, "new", "plant", f"--{kind}", "--out", tmp_path)[0] == 0
    out = tmp_path / "out"
    code, text, err = run_cli(capsys, "run", tmp_path / "plant.yaml", "--out", out, "--quiet", "--no-report", "--json")
    assert code == 0, err
    summary = json.loads(text)
    assert summary["all_feasible"] is True, summary       # the template's campaign has a threshold for every residual
    for residual in summary["residuals"]:
        for side in ("false", "detect"):
            code, text, err = run_cli(capsys, "simulate", tmp_path / "plant.py", "--witness",
                                      f"{out / 'thresholds.yaml'}:{residual}:{side}")
            assert code == 0, err
            assert "(identical" in text
    code, text, err = run_cli(capsys, "report", out)
    assert code == 0, err
    assert (out / "report.html").stat().st_size > 10_000
    code, text, err = run_cli(capsys, "validate", out, "--epsilon", 0.05, "--beta", 0.01, "--quiet", "--json")
    assert code == 0, err
    validation = json.loads(text)
    assert validation["n_scenarios"] == math.ceil(math.log(1 / 0.01) / math.log(1 / 0.95))
    return yaml.safe_load((out / "thresholds.yaml").read_text()), validation


def _check_thresholds_hold(thresholds, validation, residuals):
    """Each residual of the template: J^f < J_th <= J^d, and the fresh-noise draws of validate agree with J_th."""
    assert list(thresholds["residuals"]) == residuals
    for name, r in thresholds["residuals"].items():
        assert r["j_false"] < r["threshold"] <= r["j_detect"], (name, r)
    assert validation["crossings"] == 0
    for v in validation["residuals"]:
        th = thresholds["residuals"][v["residual"]]["threshold"]
        assert v["n_false"] + v["n_detect"] > 0
        assert v["max_false"] < th and v["false_alarms"] == 0, v       # no fresh draw fires a must-not-fire residual
        assert v["missed"] == 0 and (v["n_detect"] == 0 or v["min_detect"] >= th), v


def test_the_linear_template_runs_end_to_end(tmp_path, capsys):
    _check_thresholds_hold(*_end_to_end(tmp_path, capsys, "linear"), ["r1", "r2", "r3"])


def _tank_run(mod, overrides, duration_s=8.0):
    """The tank's casadi functions in a plain loop (frames of sample, N_SUBSTEPS substeps): r, shape (frames, 2)."""
    init, sample, substep = mod.build_functions()
    p = dict(mod.DEFAULTS, noise_scale=0.0, **overrides)
    pv = np.array([p[n] for n in mod.PARAM_NAMES])
    xc, xd = (np.array(a).ravel() for a in init(pv))
    out = []
    for k in range(int(round(duration_s / mod.FRAME_S)) + 1):
        t = k * mod.FRAME_S
        xd_next, hold, r = (np.array(a).ravel() for a in sample(xc, xd, np.zeros(2), pv, t))
        out.append(r)
        for j in range(mod.N_SUBSTEPS):
            xc = np.array(substep(xc, hold, pv, t + j * mod.FRAME_S / mod.N_SUBSTEPS)[0]).ravel()
        xd = xd_next
    return np.array(out)


def test_the_nonlinear_template_rests_and_its_residuals_follow_the_hand_derivation(tmp_path, capsys):
    """Independent of wcopt's kernel: at the trim r = 0; an f_q bias F gives r1 = -F(1 - e^-a(t-t0)) = -r2."""
    run_cli(capsys, "new", "tank", "--nonlinear", "--out", tmp_path)
    mod = _import(tmp_path / "tank.py")
    assert np.abs(_tank_run(mod, {})).max() < 1e-9
    r = _tank_run(mod, {"fault_code": 1.0, "fault_input": 1.0, "fault_amplitude": 10.0, "fault_onset_s": 3.0})
    t = np.arange(r.shape[0]) * mod.FRAME_S
    after = t >= 3.0 + mod.FRAME_S
    want = 10.0 * -np.expm1(-mod.A_FILTER * (t[after] - 3.0 - mod.FRAME_S) - mod.A_FILTER * mod.FRAME_S)
    np.testing.assert_allclose(r[after, 1], want, rtol=1e-6, atol=1e-9)     # the filter sees it one frame on
    np.testing.assert_allclose(r[after, 0], -want, rtol=1e-3, atol=1e-3)
    # a pump loss: the flow meter sees the true flow, so the mass balance r1 holds; r2 -> -10 (loop compensates)
    r = _tank_run(mod, {"fault_code": 1.0, "fault_input": 2.0, "fault_amplitude": -10.0, "fault_onset_s": 3.0})
    assert abs(r[-1, 1] + 10.0) < 0.1 and np.abs(r[:, 0]).max() < 0.1
    # a level-sensor bias B: the loop holds y_h at the reference, so h = 25 - B and r1 -> c (sqrt(25) - sqrt(25 - B))
    r = _tank_run(mod, {"fault_code": 1.0, "fault_input": 0.0, "fault_amplitude": 3.0, "fault_onset_s": 1.0}, 30.0)
    assert r[-1, 0] == pytest.approx(10.0 * (5.0 - math.sqrt(22.0)), rel=1e-3) and abs(r[-1, 1]) < 1e-6


@pytest.mark.slow       # compiles the tank's kernel once (40-60 s), then cached
def test_the_nonlinear_template_runs_end_to_end(tmp_path, capsys):
    _check_thresholds_hold(*_end_to_end(tmp_path, capsys, "nonlinear"), ["r1", "r2"])


def _readme_blocks() -> dict:
    """The ```python and ```yaml blocks of the README's "A linear model, complete"."""
    text = (ROOT / "README.md").read_text()
    section = text[text.index("### A linear model, complete"):text.index("### A nonlinear model")]
    blocks = {}
    for lang in ("python", "yaml"):
        body = section[section.index(f"```{lang}\n") + len(lang) + 4:]
        blocks[lang] = body[:body.index("```")]
    return blocks


def test_the_readme_linear_example_loads_runs_and_has_the_gains_derived_by_hand(tmp_path, capsys):
    """heater: r1 = h (f1 - f2), r2 = h (f1 + G f_u), r3 = h (f2 + G f_u), G(0) = K = 0.5 K/W."""
    blocks = _readme_blocks()
    (tmp_path / "heater.py").write_text(blocks["python"])
    (tmp_path / "heater.yaml").write_text(blocks["yaml"])
    model = tmp_path / "heater.py"
    assert max(_simulate(capsys, model)["r_max_abs"].values()) < 1e-12
    f1 = _simulate(capsys, model, "--fault", "fault=f1,kind=bias,amplitude=1,onset_s=1")["r_final"]
    assert [f1[r] for r in ("r1", "r2", "r3")] == pytest.approx([1.0, 1.0, 0.0], abs=1e-6)
    fu = _simulate(capsys, model, "--fault", "fault=f_u,kind=bias,amplitude=2,onset_s=1", "--duration", 40)
    assert [fu["r_final"][r] for r in ("r1", "r2", "r3")] == pytest.approx([0.0, 1.0, 1.0], abs=1e-6)
    code, out, err = run_cli(capsys, "describe", model, "--json")
    proof = json.loads(out)["proof"]
    assert set(proof["multi_affine_in"]) == {"K", "a"} and set(proof["not_multi_affine_in"]) == {"tau"}
    code, out, err = run_cli(capsys, "run", tmp_path / "heater.yaml", "--out", tmp_path / "out", "--quiet",
                             "--no-report", "--json")
    assert code == 0, err
    assert json.loads(out)["all_feasible"] is True
