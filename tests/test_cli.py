"""The command line: exit codes, one-line errors, JSON keys, isolation of the Sec. VI faults."""

import json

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


@pytest.mark.parametrize("fault,amp", [("fs1", 5.0), ("fs2", 2.85), ("fs3", 5.0)])
def test_simulate_isolates_sensor_biases(capsys, fault, amp):
    code, out, err = run_cli(capsys, "simulate", PAPER_MODEL, "--fault", fault, "--fault-amplitude", amp,
                             "--noise-scale", 1, "--json")
    assert code == 0, err
    d = json.loads(out)
    must = expected_fired_bias(fault, amp, 15.0)
    may = must | TRANSIENT.get(fault, set())
    assert must <= set(d["fired"]) <= may
    assert d["isolated"] == fault
    assert 5.0 <= d["detection_time_s"] < 5.5
    assert set(d) >= {"fired", "isolated", "detection_time_s", "theta_final", "theta_max", "r_final", "r_max_abs"}
    assert len(d["theta_max"]) == 7


def test_simulate_isolates_runaway(capsys):
    # about 20 deg/s: fa ramp of kp * (20 / kf) = 30.8 mA/s in the linear model; r1 = r2 = -fa/kp, r7 = a ka/(s+a) fa
    code, out, err = run_cli(capsys, "simulate", PAPER_MODEL, "--fault", "fa", "--fault-kind", "ramp",
                             "--fault-amplitude", 31, "--json")
    assert code == 0, err
    d = json.loads(out)
    assert set(d["fired"]) == {"r1", "r2", "r7"} and d["isolated"] == "fa"
    # r1 after 15 s of ramp: |fa|/kp minus the filter lag 1/a: 31 (15 - 1/5)/2
    assert d["r_final"]["r1"] == pytest.approx(-31 * (15 - 0.2) / KP, rel=1e-3)


def test_simulate_command_only_reports_responding_residuals(capsys):
    code, out, _ = run_cli(capsys, "simulate", PAPER_MODEL, "--ka-scale", 0.75, "--amplitude", 1, "--json")
    d = json.loads(out)
    responding = {k for k, v in d["r_max_abs"].items() if v > 1e-9}
    assert responding == {"r1", "r2", "r7"} and d["isolated"] == "none"
    code, out, _ = run_cli(capsys, "simulate", PAPER_MODEL, "--amplitude", 5, "--json")
    assert max(json.loads(out)["r_max_abs"].values()) <= 1e-9 * 5


def test_simulate_plot(capsys, tmp_path):
    png = tmp_path / "s.png"
    code, _, err = run_cli(capsys, "simulate", PAPER_MODEL, "--fault", "fs1", "--fault-amplitude", 5, "--plot", png)
    assert code == 0, err
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_signatures_json(capsys):
    code, out, err = run_cli(capsys, "signatures", PAPER_MODEL, "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["faults"] == FAULTS and d["residuals"] == [f"r{j}" for j in range(1, 8)]
    assert d["structure_matrix"] == [[1, 1, 0, 1], [1, 0, 1, 1], [1, 1, 0, 0], [1, 0, 1, 0],
                                     [1, 1, 1, 0], [0, 1, 1, 0], [0, 0, -1, 1]]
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
    assert d["theta_max"]["r7"] == d["witness"]["value"]


@pytest.mark.parametrize("argv,needle", [
    (["simulate", "models/nope.py"], "model file not found"),
    (["simulate", str(DATA / "bad_dims_model.py")], "2 columns but 3 input names"),
    (["simulate", str(DATA / "nan_param_model.py")], "'ka' = nan is not finite"),
    (["simulate", str(PAPER_MODEL), "--fault", "fs9", "--fault-amplitude", "1"], "no fault named 'fs9'"),
    (["signatures", str(PAPER_MODEL) + ":nosuch"], "has no function 'nosuch'"),
    (["simulate", str(PAPER_MODEL), "--scale", "ka=abc"], "--scale 'ka=abc'"),
    (["simulate", str(PAPER_MODEL), "--thresholds", "1,2"], "need 7 finite values"),
])
def test_bad_input_is_one_line_and_exit_2(capsys, argv, needle):
    code, out, err = run_cli(capsys, *argv)
    assert code == 2
    assert needle in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("edit,needle", [
    (("amplitude: 31.0", "amplitude: 31.0, colour: red"), "faults.1.colour: unknown field"),
    (("{min: 2.0, max: 4.0, points: 3}", "{min: 4.0, max: 2.0}"), "faults.0.amplitude: Value error, empty range"),
    (("name: fs2", "name: fs7"), "faults.0.name: the model has no fault named 'fs7'"),
    (("noise:", "parameters: {ka: .nan}\nnoise:"), "parameters"),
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
