"""The command line: exit codes, one-line errors, JSON keys, isolation of the Sec. VI faults."""

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from wcopt.cli import main

from tests.conftest import DATA, PAPER_MODEL, ROOT

FAULTS = ["fs1", "fs2", "fs3", "fa"]
THRESHOLDS = [0.5] * 6 + [5.0]

# Steady-state gains f_i -> r_j derived by hand from eq. (14) and the plant with the loop on y1
# (a = 5, kp = 2, ka = 7.5, kf = 1.3); see tests/test_filters.py for the transfer functions.
KF, KP, KA = 1.3, 2.0, 7.5
DC = {
    "fs1": [1, 1, KF, 1, -1, 0, 0],
    "fs2": [-1 / KF, 0, -1, 0, 2 / KF, 1, 0],
    "fs3": [0, -1, 0, -1, -1, -KF, 0],      # r7 responds transiently only (a s/(s+a))
}
TRANSIENT = {"fs3": {"r7"}}


def run_cli(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def expected_fired_bias(fault, amplitude, t_after):
    """Residuals whose theta at the end exceeds J_th, from the hand-derived DC gains."""
    gain = 0.2 + 0.2 * (1 - np.exp(-0.2 * t_after)) / 0.2      # alpha + beta (1 - e^-gamma t)/gamma
    return {f"r{j + 1}" for j, g in enumerate(DC[fault]) if gain * abs(g * amplitude) > 1.05 * THRESHOLDS[j]}


#: The old default scenario of `wcopt simulate`, by the model's declared names: a 1 mm step command at 1 s.
STEP = ("--maneuver", "kind=step,amplitude=1,onset_s=1")


@pytest.mark.parametrize("fault,amp", [("fs1", 5.0), ("fs2", 2.85), ("fs3", 5.0)])
def test_simulate_isolates_sensor_biases(capsys, fault, amp):
    code, out, err = run_cli(capsys, "simulate", PAPER_MODEL, *STEP,
                             "--fault", f"fault={fault},kind=bias,amplitude={amp},onset_s=5",
                             "--noise-scale", 1, "--json")
    assert code == 0, err
    d = json.loads(out)
    must = expected_fired_bias(fault, amp, 15.0)
    may = must | TRANSIENT.get(fault, set())
    assert must <= set(d["fired"]) <= may
    assert d["isolated"] == fault
    assert 5.0 <= d["detection_time_s"] < 5.5
    assert set(d) >= {"fired", "isolated", "detection_time_s", "theta_final", "theta_max", "r_final", "r_max_abs",
                      "theta_window_min", "scenario", "thresholds"}
    assert len(d["theta_max"]) == 7
    # the scenario is echoed in the kernel's own parameters, and the window follows the onset (default 1,10)
    sc = d["scenario"]
    assert sc["parameters"]["fault_amplitude"] == amp and sc["parameters"]["fault_onset_s"] == 5.0
    assert sc["window_s"] == [6.0, 16.0] and sc["seed"] == 1 and sc["parameters"]["noise_scale"] == 1.0


def test_simulate_fs1_bias_of_5_mm_is_isolated_as_fs1(capsys):
    """The acceptance case: nominal plant, no command, no noise, 5 mm on the rod sensor y1 from 5 s."""
    code, out, err = run_cli(capsys, "simulate", PAPER_MODEL, "--fault", "fault=fs1,kind=bias,amplitude=5,onset_s=5",
                             "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["isolated"] == "fs1" and set(d["fired"]) == expected_fired_bias("fs1", 5.0, 15.0)
    # before the onset nothing responds: r = 0, theta < J_th
    assert 5.0 <= d["detection_time_s"] < 5.5
    # r at the end is the DC gain of fs1 (hand-derived) times 5 mm
    for j, g in enumerate(DC["fs1"]):
        assert d["r_final"][f"r{j + 1}"] == pytest.approx(5.0 * g, abs=1e-3)


def test_simulate_negative_sign_flips_the_fault(capsys):
    _, out_p, _ = run_cli(capsys, "simulate", PAPER_MODEL, "--fault", "fault=fs1,kind=bias,amplitude=5,onset_s=5",
                          "--json")
    _, out_m, _ = run_cli(capsys, "simulate", PAPER_MODEL, "--fault",
                          "fault=fs1,kind=bias,amplitude=5,onset_s=5,sign=-1", "--json")
    p, m = json.loads(out_p), json.loads(out_m)
    assert m["scenario"]["parameters"]["fault_amplitude"] == -5.0
    assert m["r_final"] == {k: -v for k, v in p["r_final"].items()}
    assert m["isolated"] == "fs1" and m["fired"] == p["fired"]


def test_simulate_isolates_runaway(capsys):
    # about 20 deg/s: fa ramp of kp * (20 / kf) = 30.8 mA/s in the linear model; r1 = r2 = -fa/kp, r7 = a ka/(s+a) fa
    code, out, err = run_cli(capsys, "simulate", PAPER_MODEL, *STEP,
                             "--fault", "fault=fa,kind=ramp,amplitude=31,onset_s=5", "--json")
    assert code == 0, err
    d = json.loads(out)
    assert set(d["fired"]) == {"r1", "r2", "r7"} and d["isolated"] == "fa"
    # r1 after 15 s of ramp: |fa|/kp minus the filter lag 1/a: 31 (15 - 1/5)/2
    assert d["r_final"]["r1"] == pytest.approx(-31 * (15 - 0.2) / KP, rel=1e-3)


def test_simulate_command_only_reports_responding_residuals(capsys):
    # ka at 0.75 of nominal (absolute 5.625 mm/s/mA): the mismatched filter leaks u into r1, r2, r7 only
    code, out, err = run_cli(capsys, "simulate", PAPER_MODEL, "--parameter", f"ka={0.75 * KA}", *STEP, "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["scenario"]["parameters"]["ka"] == 0.75 * KA
    responding = {k for k, v in d["r_max_abs"].items() if v > 1e-9}
    assert responding == {"r1", "r2", "r7"} and d["isolated"] == "none"
    # a fault-free step command at nominal: r ~ 0 on every residual (exact decoupling, to rounding)
    code, out, err = run_cli(capsys, "simulate", PAPER_MODEL, "--maneuver", "kind=step,amplitude=5,onset_s=1",
                             "--json")
    assert code == 0, err
    d = json.loads(out)
    assert len(d["r_max_abs"]) == 7 and max(d["r_max_abs"].values()) <= 1e-9 * 5
    assert d["fired"] == [] and d["isolated"] == "none" and d["detection_time_s"] is None
    # the same with a doublet, and with the plant set to its nominal values by name
    code, out, err = run_cli(capsys, "simulate", PAPER_MODEL, "--parameter", f"ka={KA}", "--parameter",
                             f"kp={KP},kf={KF}", "--maneuver", "kind=doublet,amplitude=3,onset_s=1,width_s=1.5",
                             "--json")
    assert code == 0, err
    assert max(json.loads(out)["r_max_abs"].values()) <= 1e-9 * 3


def test_simulate_text_output(capsys):
    code, out, err = run_cli(capsys, "simulate", PAPER_MODEL, "--fault", "fault=fs2,kind=bias,amplitude=2.85,onset_s=5")
    assert code == 0, err
    assert "isolated: fs2" in out and out.count("fired") >= 2


def test_simulate_nonlinear_model_by_declared_names(capsys):
    """The same flags on the elevator model: an operating point, a doublet, the Sec. VI fs1 bias."""
    code, out, err = run_cli(capsys, "simulate", ROOT / "models" / "elevator_nonlinear.py",
                             "--operating-point", "altitude_m=300,speed_mps=70",
                             "--maneuver", "kind=doublet,amplitude_rad_s=0.03,onset_s=1,width_s=1.5",
                             "--fault", "fault=fs1,kind=bias,amplitude=5,onset_s=5", "--noise-scale", 1, "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["isolated"] == "fs1" and {"r1", "r2", "r3", "r4", "r5"} <= set(d["fired"])
    assert 5.0 <= d["detection_time_s"] <= 6.0 and d["stall_count"] == 0 and not d["diverged"]
    # the trim of the operating point is in the scenario
    assert d["scenario"]["parameters"]["u0_mps"] == pytest.approx(70, rel=0.01)


def test_simulate_plot(capsys, tmp_path):
    png = tmp_path / "s.png"
    code, _, err = run_cli(capsys, "simulate", PAPER_MODEL, "--fault", "fault=fs1,kind=bias,amplitude=5,onset_s=5",
                           "--plot", png)
    assert code == 0, err
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_signatures_json(capsys):
    code, out, err = run_cli(capsys, "signatures", PAPER_MODEL, "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["faults"] == FAULTS and d["residuals"] == [f"r{j}" for j in range(1, 8)]
    assert d["structure_matrix"] == [[1, 1, 0, 1], [1, 0, 1, 1], [1, 1, 0, 0], [1, 0, 1, 0],
                                     [1, 1, 1, 0], [0, 1, 1, 0], [0, 0, "t", 1]]     # t: transient only
    assert d["isolation"]["unidirectional_strong"] is True and d["isolation"]["strong"] is False
    assert all({"row", "generator"} <= set(e) for e in d["afsm"])
    assert d["designed"]


def test_signatures_text_says_where_eq12_is_not_strongest(capsys):
    code, out, _ = run_cli(capsys, "signatures", PAPER_MODEL)
    assert code == 0
    assert "eq. (12) is not the strongest" in out


def test_run_writes_outputs(capsys, tmp_path):
    code, out, err = run_cli(capsys, "run", DATA / "tiny.yaml", "--out", tmp_path, "--json")
    assert code == 0, err
    d = json.loads(out)
    assert (tmp_path / "thresholds.yaml").exists() and (tmp_path / "report.md").exists()
    assert (tmp_path / "margins.png").exists()
    assert set(d["residuals"]) == {f"r{j}" for j in range(1, 8)}


def test_witness_replay_cli(capsys, tmp_path):
    run_cli(capsys, "run", DATA / "tiny.yaml", "--out", tmp_path, "--quiet")
    code, out, err = run_cli(capsys, "simulate", PAPER_MODEL, "--witness", f"{tmp_path / 'thresholds.yaml'}:r7:false",
                             "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["theta_max"]["r7"] == d["witness"]["value"] == d["witness"]["replayed"]
    assert d["witness"]["identical"] is True
    # every witness of the run, both sides, replays bit for bit through the CLI
    from wcopt.export import read_thresholds, write_thresholds
    ts = read_thresholds(tmp_path / "thresholds.yaml")
    for r in ts.residuals:
        for side in ("false", "detect") if r.witness_detect is not None else ("false",):
            code, out, err = run_cli(capsys, "simulate", PAPER_MODEL, "--witness",
                                     f"{tmp_path / 'thresholds.yaml'}:{r.residual}:{side}", "--json")
            assert code == 0, (r.residual, side, err)
            d = json.loads(out)
            got = d["theta_max" if side == "false" else "theta_window_min"][r.residual]
            assert got == d["witness"]["value"] == (r.j_false if side == "false" else r.j_detect)
    # a witness whose stored value is not what the scenario gives: exit 1, and the text says DIFFERENT
    import dataclasses
    r7 = ts.residual("r7")
    wrong = dataclasses.replace(r7, witness_false=dataclasses.replace(r7.witness_false,
                                                                      value=r7.witness_false.value * 1.5))
    bad = tmp_path / "wrong.yaml"
    write_thresholds(dataclasses.replace(ts, residuals=tuple(wrong if r.residual == "r7" else r
                                                             for r in ts.residuals)), bad)
    code, out, err = run_cli(capsys, "simulate", PAPER_MODEL, "--witness", f"{bad}:r7:false", "--json")
    assert code == 1, err
    assert json.loads(out)["witness"]["identical"] is False
    code, out, err = run_cli(capsys, "simulate", PAPER_MODEL, "--witness", f"{bad}:r7:false")
    assert code == 1 and "DIFFERENT" in out


FAULT = "fault=fs1,kind=bias,amplitude=1,onset_s=5"


@pytest.mark.parametrize("argv,needle", [
    (["simulate", "models/nope.py"], "model file not found"),
    (["simulate", str(DATA / "bad_dims_model.py")], "2 columns but 3 input names"),
    (["simulate", str(DATA / "nan_param_model.py")], "'ka' = nan is not finite"),
    (["simulate", str(PAPER_MODEL), "--fault", "fault=fs9,kind=bias,amplitude=1"], "the model has no fault 'fs9'"),
    (["simulate", str(PAPER_MODEL), "--fault", "fault=fs1,kind=runaway"], "takes kinds bias, step, ramp, drift"),
    (["simulate", str(PAPER_MODEL), "--fault", "fault=fs1,kind=bias,width_s=2"], "fault.width_s: not a parameter"),
    (["simulate", str(PAPER_MODEL), "--fault", "fault=fs1,kind=bias,amplitude=1,onset_s=30"], "after the horizon"),
    (["simulate", str(PAPER_MODEL), "--fault", "fs1"], "--fault 'fs1': expected NAME=VALUE"),
    (["simulate", str(PAPER_MODEL), "--maneuver", "kind=loop"], "the model has no manoeuvre 'loop'"),
    (["simulate", str(PAPER_MODEL), "--maneuver", "kind=step,amp=1"], "maneuver.amp: not a parameter"),
    (["simulate", str(PAPER_MODEL), "--parameter", "kx=1"], "parameters.kx: not a parameter the model declares"),
    (["simulate", str(PAPER_MODEL), "--parameter", "ka=100"], "outside the model's bounds"),
    (["simulate", str(PAPER_MODEL), "--parameter", "ka=nan"], "--parameter ka=nan: must be finite"),
    (["simulate", str(PAPER_MODEL), "--parameter", "ka=abc"], "--parameter ka"),
    (["simulate", str(PAPER_MODEL), "--maneuver", "amplitude=1"], "kind"),
    (["simulate", str(PAPER_MODEL), "--operating-point", "altitude_m=300"], "the model has no operating point"),
    (["simulate", str(ROOT / "models" / "elevator_nonlinear.py"), "--operating-point", "altitude_m=9000"],
     "altitude_m"),
    (["simulate", str(PAPER_MODEL), "--fault", FAULT, "--window", "1"], "--window"),
    (["simulate", str(PAPER_MODEL), "--fault", FAULT, "--window", "a,b"], "--window"),
    (["simulate", str(PAPER_MODEL), "--fault", FAULT + ",sign=abc"], "sign"),
    (["simulate", str(PAPER_MODEL), "--fault", FAULT + ",sign=2"], "sign"),      # campaigns allow 1 and -1 only
    (["simulate", str(PAPER_MODEL), "--noise-scale", "-1"], "noise_scale"),
    (["simulate", str(PAPER_MODEL), "--seed", "-1"], "seed"),
    (["simulate", str(PAPER_MODEL), "--duration", "-1"], "duration"),
    (["simulate", str(PAPER_MODEL), "--witness", "nofile.yaml:r1"], "--witness 'nofile.yaml:r1'"),
    (["signatures", str(PAPER_MODEL) + ":nosuch"], "has no function 'nosuch'"),
    (["simulate", str(PAPER_MODEL), "--thresholds", "1,2"], "need 7 finite positive values"),
    (["simulate", str(PAPER_MODEL), "--fault", "fault=fs2,kind=bias,amplitude=1,amplitude=2,onset_s=5"],
     "amplitude is given twice"),
    (["simulate", str(PAPER_MODEL), "--fault="], "--fault ''"),
    (["simulate", str(PAPER_MODEL), "--window", "abc,def"], "--window 'abc,def'"),
    (["detectability", str(PAPER_MODEL), "--scale", "ka=1e308"],
     "--scale ka=1e+308: ka = inf (nominal 7.5 x 1e+308) is not a finite number"),
    (["simulate", str(PAPER_MODEL), "--parameter", "ka=1_0"], "ka='1_0'"),
])
def test_bad_input_is_one_line_and_exit_2(capsys, argv, needle):
    code, out, err = run_cli(capsys, *argv)
    assert code == 2
    assert needle in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("flag", [["--ka-scale", "0.75"], ["--scale", "ka=0.75"], ["--command", "step"],
                                  ["--amplitude", "1"], ["--fault-kind", "ramp"], ["--fault-amplitude", "5"],
                                  ["--sample-time", "0.01"]])
def test_removed_simulate_flags_are_usage_errors(capsys, flag):
    """The linear-only flags are gone: declared names (--parameter, --maneuver, --fault) replace them."""
    with pytest.raises(SystemExit) as e:
        main(["simulate", str(PAPER_MODEL), *flag])
    assert e.value.code == 2
    assert "unrecognized arguments" in capsys.readouterr().err


def test_a_second_fault_is_a_usage_error_not_a_silent_replacement(capsys):
    with pytest.raises(SystemExit) as e:
        main(["simulate", str(PAPER_MODEL), "--fault", "fault=fs2,kind=bias,amplitude=1,onset_s=5", "--fault",
              "fault=fs1,kind=bias,amplitude=1,onset_s=5"])
    err = capsys.readouterr().err.strip().splitlines()
    assert e.value.code == 2 and len(err) == 1 and "--fault given twice" in err[0]


@pytest.mark.parametrize("command", ["signatures", "detectability"])
def test_linear_only_commands_refuse_a_nonlinear_model(capsys, command):
    code, out, err = run_cli(capsys, command, ROOT / "models" / "elevator_nonlinear.py")
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "needs a linear model" in lines[0] and f"wcopt {command}" in lines[0], lines


@pytest.mark.parametrize("edit,needle", [
    (("noise:", "colour: red\nnoise:"), "colour: unknown field"),
    (("amplitude: 31.0", "amplitude: 31.0, colour: 3"), "faults.1.colour: not a parameter the model declares"),
    (("{min: 2.0, max: 4.0}", "{min: 4.0, max: 2.0}"), "faults.0.amplitude: empty range"),
    (("fault: fs2", "fault: fs7"), "faults.0.fault: the model has no fault 'fs7'"),
    (("kind: ramp", "kind: runaway"), "faults.1.kind: fa (input fa) takes kinds"),
    (("kind: step", "kind: ramp"), "maneuvers.0.kind: the model has no manoeuvre 'ramp'"),
    (("ka: {min: 5.625, max: 9.375}", "ka: .nan"), "parameters.ka: values must be finite"),
    (("ka: {min: 5.625, max: 9.375}", "ka: {min: 1.0, max: 9.375}"),
     "parameters.ka: [1, 9.375] is outside the model's bounds [3.75, 11.25] mm/s/mA"),
    (("ka: {min: 5.625", "kx: {min: 5.625"), "parameters.kx: not a parameter the model declares"),
    (("model: ../../models/paper_linear.py", "model: ../../models/missing.py"), "model file not found"),
])
def test_bad_campaign_is_one_clear_line(capsys, tmp_path, edit, needle):
    text = (DATA / "tiny.yaml").read_text()
    assert edit[0] in text
    (tmp_path / "data").mkdir()
    p = tmp_path / "data" / "c.yaml"
    p.write_text(text.replace(edit[0], edit[1], 1).replace("../../models/", str(ROOT / "models") + "/"))
    code, out, err = run_cli(capsys, "run", p, "--out", tmp_path / "o", "--quiet")
    assert code == 2, err
    assert needle in err and "Traceback" not in err
    assert str(p) in err or "missing.py" in err


def test_help_and_usage_errors(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    with pytest.raises(SystemExit) as e:
        main(["frobnicate"])
    assert e.value.code == 2


def test_a_usage_error_is_one_wcopt_error_line(capsys):
    with pytest.raises(SystemExit) as e:
        main(["run", "x.yaml", "--workers", "two"])
    err = capsys.readouterr().err.strip().splitlines()
    assert e.value.code == 2 and len(err) == 1
    assert err[0].startswith("wcopt: error: wcopt run: argument --workers: invalid int value: 'two'")


@pytest.mark.parametrize("argv,rest", [(["model"], "argument COMMAND: invalid choice: 'model'"),
                                       ([], "the following arguments are required: COMMAND")])
def test_a_top_level_usage_error_says_wcopt_once(capsys, argv, rest):
    with pytest.raises(SystemExit) as e:
        main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert e.value.code == 2 and len(err) == 1, err
    assert err[0].startswith(f"wcopt: error: {rest}") and err[0].count("wcopt:") == 1, err


def test_an_error_message_that_already_says_wcopt_is_not_prefixed_twice(capsys, monkeypatch):
    from wcopt.cli import commands
    from wcopt.errors import SpecError

    def boom(args):
        raise SpecError("wcopt: error: wcopt: something the user can fix")
    monkeypatch.setattr(commands, "_cmd_signatures", boom)     # the parser dispatches to commands' function
    code, _, err = run_cli(capsys, "signatures", PAPER_MODEL)
    assert code == 2 and err.splitlines() == ["wcopt: error: something the user can fix"], err


VALVE = DATA / "own_model" / "valve.py"


def _wrapped_valve(tmp_path, body: str):
    """A model file that builds the valve model and then misbehaves as ``body`` says."""
    p = tmp_path / "bad_valve.py"
    p.write_text(f"import importlib.util\n"
                 f"spec = importlib.util.spec_from_file_location('valve_base', {str(VALVE)!r})\n"
                 f"base = importlib.util.module_from_spec(spec)\nspec.loader.exec_module(base)\n\n"
                 f"def build():\n{body}\n")
    return p


@pytest.mark.parametrize("body,needle", [
    ("    class Boom(BaseException):\n        pass\n    raise Boom('own base exception')", "Boom: own base exception"),
    ("    raise GeneratorExit('x')", "GeneratorExit: x"),
    ("    raise KeyboardInterrupt", "KeyboardInterrupt"),
])
def test_whatever_a_model_raises_is_one_line(capsys, tmp_path, body, needle):
    code = main(["signatures", str(_wrapped_valve(tmp_path, body)), "--json"])
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, err
    assert err.startswith("wcopt: error:") and needle in err and "bad_valve.py" in err


def test_a_model_that_prints_later_cannot_break_json(capsys, tmp_path):
    """Its plant prints on every call: the JSON on stdout still parses, the text goes to stderr."""
    body = ("    m = base.build()\n    plant = m.make_plant\n"
            "    def noisy(*a, **k):\n        print('plant says hi')\n        return plant(*a, **k)\n"
            "    import dataclasses\n    return dataclasses.replace(m, make_plant=noisy)")
    p = _wrapped_valve(tmp_path, body)
    code = main(["signatures", str(p), "--json"])
    out, err = capsys.readouterr()
    assert code == 2 and "must not print" in err      # at load, printing is refused outright
    assert out == ""


def test_an_exception_no_check_foresaw_is_one_line(capsys, monkeypatch):
    import wcopt.cli as cli
    from wcopt.cli import commands

    def broken(args):            # wcopt's own code raises: an internal error, not the model's
        from wcopt.codec import decode_float
        return decode_float("not hex")
    monkeypatch.setattr(commands, "_cmd_signatures", broken)
    code = cli.main(["signatures", str(VALVE)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert err[0].startswith("wcopt: error: internal error ValueError: invalid hexadecimal floating-point string")
    monkeypatch.setenv("WCOPT_TRACEBACK", "1")
    with pytest.raises(ValueError):
        cli.main(["signatures", str(VALVE)])


def test_several_problems_still_make_one_line(capsys, tmp_path):
    import yaml
    c = yaml.safe_load((DATA / "tiny.yaml").read_text())
    c["evaluation"] = {"alpha": "a", "beta": "b", "gamma": "c"}
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(c))
    code = main(["run", str(tmp_path / "c.yaml"), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "evaluation.alpha" in err[0] and "evaluation.gamma" in err[0]


def _run_and_signal(tmp_path, sig, ignore=None):
    """A `wcopt run` of tiny.yaml, sent ``sig`` once its store exists (``ignore``: a signal ignored from the start)."""
    import signal
    import subprocess
    import sys
    import time
    out = tmp_path / "out"

    def setup():
        if ignore is not None:
            signal.signal(ignore, signal.SIG_IGN)
    p = subprocess.Popen([sys.executable, "-m", "wcopt.cli", "run", str(DATA / "tiny.yaml"), "--out", str(out),
                          "--quiet", "--no-report"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         cwd=ROOT, preexec_fn=setup)
    deadline = time.monotonic() + 120
    while not (out / "store.sqlite").exists() and p.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    p.send_signal(sig)
    try:
        stdout, stderr = p.communicate(timeout=600)
    except subprocess.TimeoutExpired:
        p.kill()
        p.communicate()
        raise
    if p.returncode == -sig and (out / "thresholds.yaml").is_file():
        return 0, stderr       # it landed after main() had returned (its handlers put back): the run had finished
    return p.returncode, stderr


@pytest.mark.parametrize("name", ["SIGTERM", "SIGHUP"])
def test_a_kill_signal_is_one_line_and_its_exit_code(tmp_path, name):
    import signal
    sig = getattr(signal, name)
    rc, stderr = _run_and_signal(tmp_path, sig)
    if rc == 0:
        pytest.skip("the run finished before the signal")
    lines = stderr.strip().splitlines()
    assert rc == 128 + sig and len(lines) == 1 and lines[0].startswith(f"wcopt: stopped by {name}"), stderr


def test_an_ignored_sighup_stays_ignored(tmp_path):
    """Under nohup, SIGHUP is ignored: wcopt does not take it back."""
    import signal
    rc, stderr = _run_and_signal(tmp_path, signal.SIGHUP, ignore=signal.SIGHUP)
    assert rc == 0, stderr


def test_an_output_path_too_long_for_the_system_is_one_line(tmp_path, capsys):
    out = tmp_path / ("a" * 300) / "x"
    assert main(["run", str(DATA / "tiny.yaml"), "--out", str(out), "--quick"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "File name too long" in lines[0] and "internal error" not in lines[0], lines


@pytest.mark.parametrize("how", ["closed", "full"])
def test_a_closed_or_full_stdout_is_one_line_or_silence(tmp_path, how):
    """`wcopt ... >&-` runs with nothing to print to; `>/dev/full` is one line, never an internal error."""
    import os
    import subprocess
    import sys
    if how == "full" and not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full")
    argv = [sys.executable, "-m", "wcopt.cli", "signatures", str(PAPER_MODEL)]
    if how == "closed":
        p = subprocess.run(argv, stderr=subprocess.PIPE, text=True, cwd=ROOT, timeout=600,
                           preexec_fn=lambda: os.close(1))
        assert p.returncode == 0 and p.stderr == "", p.stderr
        for close in (2, 1):       # bad input with stderr (then both) closed: still exit 2, not 1
            p = subprocess.run([sys.executable, "-m", "wcopt.cli", "gate", str(tmp_path / "missing.yaml"),
                                "--baseline", str(tmp_path / "missing.yaml")], cwd=ROOT, timeout=600,
                               preexec_fn=lambda: [os.close(fd) for fd in range(close, 3)])
            assert p.returncode == 2
    else:
        with open("/dev/full", "w") as full:
            p = subprocess.run(argv, stdout=full, stderr=subprocess.PIPE, text=True, cwd=ROOT, timeout=600)
        lines = p.stderr.strip().splitlines()
        assert p.returncode == 2 and len(lines) == 1 and "No space left" in lines[0], p.stderr
        assert "internal error" not in lines[0]


GOLDEN = ROOT / "tests" / "regression" / "paper_thresholds.yaml"


def test_an_output_path_that_is_a_fifo_or_the_compared_file_is_refused(tmp_path, capsys):
    """An atomic write swaps what is at the path: a FIFO or a device is refused, never replaced; --junit
    onto a compared thresholds file is refused before it would overwrite it."""
    import os
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    code, _, err = run_cli(capsys, "simulate", PAPER_MODEL, "--plot", fifo)
    assert code == 2 and "not a regular file" in err and fifo.is_fifo()
    new = tmp_path / "new.yaml"
    new.write_bytes(GOLDEN.read_bytes())
    code, _, err = run_cli(capsys, "gate", new, "--baseline", GOLDEN, "--junit", new)
    assert code == 2 and "--junit" in err and new.read_bytes() == GOLDEN.read_bytes()


@pytest.mark.parametrize("edit,field", [(("seed", 2**63), "scenario.seed"), (("window_s", [11.0, 6.0]), "window_s")])
def test_a_witness_that_cannot_replay_is_refused_at_load(tmp_path, capsys, edit, field):
    import yaml
    d = yaml.safe_load(GOLDEN.read_text())
    res = next(iter(d["residuals"].values()))
    res["witness_detect"]["scenario"][edit[0]] = edit[1]
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(d))
    name = next(iter(d["residuals"]))
    code, _, err = run_cli(capsys, "simulate", ROOT / "models" / "elevator_nonlinear.py", "--witness",
                           f"{bad}:{name}:detect")
    assert code == 2 and f"bad.yaml: residuals.{name}.witness_detect.scenario" in err and field in err, err


@pytest.mark.parametrize("argv,needle", [(("--thresholds=-1,1,1,1,1,1,1",), "finite positive"),
                                         (("--thresholds", "0,0,0,0,0,0,0"), "finite positive"),
                                         (("--seed", str(2**63), "--noise-scale", "1"), "--seed")])
def test_simulate_refuses_what_cannot_be_simulated(capsys, argv, needle):
    code, _, err = run_cli(capsys, "simulate", PAPER_MODEL, *argv)
    assert code == 2 and needle in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize("value", ["nan", "inf", "-1", "0"])
def test_max_simulations_must_be_a_finite_positive_number(tmp_path, capsys, value):
    """NaN compares false with everything: it would have switched the budget off."""
    code, _, err = run_cli(capsys, "run", DATA / "tiny.yaml", "--quick", "--out", tmp_path / "o",
                           "--max-simulations", value)
    assert code == 2 and "--max-simulations" in err and not (tmp_path / "o").exists(), err


def _wcopt_process(*argv, timeout=90):
    """``python -m wcopt.cli ARGV`` in a subprocess; a hang fails at ``timeout`` seconds instead of forever."""
    import os
    import subprocess
    import sys
    return subprocess.run([sys.executable, "-m", "wcopt.cli", *map(str, argv)], capture_output=True, text=True,
                          cwd=ROOT, timeout=timeout, env={**os.environ, "WCOPT_MODEL_TIMEOUT": "30"})


def test_a_model_that_writes_to_descriptor_1_cannot_break_json(tmp_path):
    """os.write(1, ...) and C's printf at import, in build() and in its plant (called later): all to stderr."""
    body = ("    os.write(1, b'build says hi\\n')\n    libc.printf(b'printf in build\\n')\n"
            "    m = base.build()\n    plant = m.make_plant\n"
            "    def noisy(*a, **k):\n        os.write(1, b'plant says hi\\n')\n        return plant(*a, **k)\n"
            "    import dataclasses\n    return dataclasses.replace(m, make_plant=noisy)")
    p = _wrapped_valve(tmp_path, body)
    p.write_text("import ctypes, os\nlibc = ctypes.CDLL(None)\nos.write(1, b'import says hi\\n')\n" + p.read_text())
    res = _wcopt_process("signatures", p, "--json")
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["residuals"]
    for text in ("import says hi", "build says hi", "printf in build", "plant says hi"):
        assert text in res.stderr and text not in res.stdout


@pytest.mark.parametrize("where", ["build", "import"])
def test_a_thread_the_model_leaves_running_does_not_keep_wcopt_alive(tmp_path, where):
    """A non-daemon thread sleeping 10 min: the results are printed, exit 0, and a warning names the thread."""
    start = "threading.Thread(target=time.sleep, args=(600,), name='lingerer', daemon=False).start()"
    p = _wrapped_valve(tmp_path, f"    {start if where == 'build' else ''}\n    return base.build()")
    p.write_text(f"import threading, time\n{start if where == 'import' else ''}\n" + p.read_text())
    res = _wcopt_process("signatures", p, "--json")
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["residuals"]
    assert res.stderr.strip().splitlines() == ["wcopt: warning: the model's code left 1 thread(s) running "
                                               "(lingerer); wcopt does not wait for them"]


@pytest.mark.parametrize("handler,stderr", [
    ("lambda: print('bye')", "bye"),
    ("lambda: os.write(1, b'bye')", "bye"),
    ("lambda: 1 / 0", "wcopt: warning: exception ignored in atexit callback <lambda> raised ZeroDivisionError: "
                      "division by zero at {model}:4 (ignored)"),
])
def test_exit_handlers_of_the_model_write_to_stderr_not_after_json(tmp_path, handler, stderr):
    """An atexit handler that printed wrote after the JSON document ('Extra data'), or a traceback (issue 18 hunt)."""
    p = _wrapped_valve(tmp_path, "    return base.build()")
    p.write_text(f"import atexit, os\n\n\natexit.register({handler})\n" + p.read_text())
    res = _wcopt_process("signatures", p, "--json")
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["residuals"]
    assert res.stderr.strip() == stderr.format(model=p), res.stderr


def test_an_exit_handler_of_the_model_that_hangs_does_not_keep_wcopt_alive(tmp_path):
    p = _wrapped_valve(tmp_path, "    atexit.register(time.sleep, 600)\n    return base.build()")
    p.write_text("import atexit, time\n" + p.read_text())
    res = _wcopt_process("signatures", p, "--json", timeout=120)
    assert res.returncode == 0 and json.loads(res.stdout)["residuals"]
    assert res.stderr.strip().splitlines() == ["wcopt: warning: exit handlers that the model's code registered did "
                                               "not finish in 10 s; wcopt ended the process"], res.stderr


@pytest.mark.parametrize("top,needle", [
    ("threading.Thread(target=lambda: 1 / 0, name='bad').start()",
     "wcopt: warning: thread bad raised ZeroDivisionError: division by zero at {model}:2 (ignored)"),
    ("class D:\n    def __del__(self):\n        raise RuntimeError('in del')\nkept = D()",
     "wcopt: warning: exception ignored in D.__del__ raised RuntimeError: in del at {model}:4 (ignored)"),
    ("class D:\n    def __del__(self):\n        raise RuntimeError('in del')\nD()",
     "wcopt: warning: exception ignored in D.__del__ raised RuntimeError: in del at {model}:4 (ignored)"),
])
def test_an_exception_python_ignores_in_model_code_is_one_warning(tmp_path, top, needle):
    """In a thread, or in ``__del__`` (at import or at exit): Python printed a traceback on stderr (issue 18 hunt)."""
    p = _wrapped_valve(tmp_path, "    return base.build()")
    p.write_text(f"import threading\n{top}\n" + p.read_text())
    res = _wcopt_process("signatures", p, "--json")
    assert res.returncode == 0 and json.loads(res.stdout)["residuals"]
    assert res.stderr.strip().splitlines() == [needle.format(model=p)], res.stderr


def test_a_failing_model_that_leaves_a_thread_is_still_one_line_and_exit_2(tmp_path):
    body = ("    threading.Thread(target=time.sleep, args=(600,), daemon=False).start()\n"
            "    raise ValueError('broken')")
    p = _wrapped_valve(tmp_path, body)
    p.write_text("import threading, time\n" + p.read_text())
    res = _wcopt_process("signatures", p, "--json")
    assert res.returncode == 2 and res.stdout == ""
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "bad_valve.py:build: failed: ValueError: broken" in lines[0], res.stderr


#: A fault-free scenario of the paper's linear model, in its kernel's names (what `wcopt run tiny.yaml` records).
LINEAR_WITNESS = {"parameters": {"alpha": 0.2, "beta": 0.2, "command_amplitude": -5.0, "command_code": 1.0,
                                 "command_onset_s": 1.0, "gamma": 0.2, "ka": 5.625, "noise_scale": 0.0},
                  "seed": 1, "duration_s": 12.0, "window_s": [float("nan"), float("nan")]}


def _linear_witness_file(tmp_path, name="w.yaml", keep_hash=False, **edit):
    """The golden thresholds file with r1's J^f witness made a paper_linear scenario (edited by ``edit``), and
    no model hash (so that the linear model may replay it)."""
    import yaml
    d = yaml.safe_load(GOLDEN.read_text())
    if not keep_hash:
        del d["provenance"]["model"]["sha256"]
    scenario = {**LINEAR_WITNESS, "parameters": dict(LINEAR_WITNESS["parameters"])}
    for key, value in edit.items():
        if key in scenario:
            scenario[key] = value
        elif value is None:
            del scenario["parameters"][key]
        else:
            scenario["parameters"][key] = value
    d["residuals"]["r1"]["witness_false"]["scenario"] = scenario
    d["residuals"]["r2"]["witness_detect"] = None
    p = tmp_path / name
    p.write_text(yaml.safe_dump(d, sort_keys=False))
    return p


def test_a_linear_witness_file_replays(tmp_path, capsys):
    p = _linear_witness_file(tmp_path)
    code, out, err = run_cli(capsys, "simulate", PAPER_MODEL, "--witness", f"{p}:r1:false")
    assert code == 1 and "DIFFERENT" in out and not err, err     # a replay (of another value): not an error


@pytest.mark.parametrize("edit,side,message", [
    ({"bogus": 1.0}, "r1:false", "witness_false.scenario: unknown model parameter 'bogus'"),
    ({"command_code": 7.0}, "r1:false", "witness_false.scenario: command_code = 7: unknown command code"),
    ({"duration_s": 1e12}, "r1:false", "witness_false.scenario: duration_s 1e+12 s: 100,000,000,000,001 frames"),
    ({"duration_s": 0.001}, "r1:false", "witness_false.scenario: duration_s 0.001 must be finite and span"),
    ({"ka": 1e300}, "r1:false", "witness_false.scenario: the simulation diverged"),
    ({}, "r2:detect", "residuals.r2.witness_detect: none (no fault to detect)"),
])
def test_a_witness_error_names_its_file_and_field(tmp_path, capsys, edit, side, message):
    p = _linear_witness_file(tmp_path, **edit)
    code, out, err = run_cli(capsys, "simulate", PAPER_MODEL, "--witness", f"{p}:{side}")
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and str(p) in lines[0] and message in lines[0], lines
    if side.startswith("r1"):
        assert lines[0].startswith(f"wcopt: error: {p}: residuals.r1.witness_false.scenario: ")


def test_an_unknown_witness_residual_or_another_model_names_the_thresholds_file(tmp_path, capsys):
    p = _linear_witness_file(tmp_path)
    code, _, err = run_cli(capsys, "simulate", PAPER_MODEL, "--witness", f"{p}:r9:false")
    assert code == 2 and err.strip().splitlines() == [f"wcopt: error: --witness '{p}:r9:false': {p}: no residual "
                                                      f"'r9'; residuals are {['r' + str(j) for j in range(1, 8)]}"]
    code, _, err = run_cli(capsys, "simulate", VALVE, "--witness", f"{p}:r1:false")    # residuals rA, rB, rC
    assert code == 2 and err.strip().splitlines() == [f"wcopt: error: {p}: residuals.r1.witness_false: not a "
                                                      f"residual of {VALVE} (it has rA, rB, rC)"]
    p = _linear_witness_file(tmp_path, "hashed.yaml", keep_hash=True)
    code, _, err = run_cli(capsys, "simulate", PAPER_MODEL, "--witness", f"{p}:r1:false")
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "not the model of this witness" in lines[0] and str(p) in lines[0]


def test_a_witness_from_a_run_folders_thresholds_file_of_another_run_is_refused(capsys, tmp_path):
    """simulate --witness OUT/thresholds.yaml:...: the file must be the folder's run's, like for report and gate."""
    from wcopt.runrecord import write_record
    write_record(tmp_path, DATA / "tiny.yaml", False, "f" * 64)
    (tmp_path / "thresholds.yaml").write_text((DATA / "thresholds_schema1.yaml").read_text())
    code, out, err = run_cli(capsys, "simulate", PAPER_MODEL, "--witness", f"{tmp_path / 'thresholds.yaml'}:r1:false")
    lines = err.strip().splitlines()
    assert code == 2 and out == "" and len(lines) == 1, err
    assert lines[0].startswith(f"wcopt: error: {tmp_path / 'thresholds.yaml'}: ") and "belong" in lines[0]


def test_a_ctrl_c_swallowed_on_its_way_still_ends_as_interrupted():
    """A SIGINT whose KeyboardInterrupt a finalizer or a library swallows is honoured when the command returns.

    In a child whose SIGINT is at Python's default (a test runner in the background inherits it ignored)."""
    code = textwrap.dedent("""
        import os, signal, sys
        signal.signal(signal.SIGINT, signal.default_int_handler)
        import wcopt.cli as cli

        def swallowing(args):
            try:
                os.kill(os.getpid(), signal.SIGINT)
                for _ in range(100_000):     # the handler runs at a next bytecode: inside this try
                    pass
            except KeyboardInterrupt:
                pass
            return 0
        cli.commands._cmd_gate = swallowing
        sys.exit(cli.main(["gate", "a.yaml", "--baseline", "b.yaml"]))
    """)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert res.returncode == 130 and res.stderr.strip().splitlines() == ["wcopt: interrupted"], res
