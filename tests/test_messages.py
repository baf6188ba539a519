"""Messages that say what to do (issue 20, item 5) and required fault-kind parameters.

Each CLI message is checked through :func:`wcopt.cli.main` (or a subprocess where a fresh process
matters): its exit code, and that an error is one line naming the file, the field or the argument.
"""

import dataclasses
import json
import math
import os
import re
import subprocess
import sys

import numpy as np
import pytest
import yaml

from wcopt.cli import main

from tests.conftest import DATA, ROOT

VALVE = DATA / "own_model" / "valve.py"
VALVE_CAMPAIGN = DATA / "own_model" / "valve.yaml"


def run_cli(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


# ----------------------------------------------------------------- a. the proof's reason on the terminal
def test_run_prints_why_a_bound_is_not_proven(capsys, tmp_path):
    """x' = (u - x)/tau searched in tau: 1/tau is not affine, so neither bound of r1 is proven, and the
    terminal says why in one line for both (not only thresholds.yaml)."""
    code, out, err = run_cli(capsys, "run", DATA / "not_multi_affine.yaml", "--out", tmp_path, "--no-report",
                             "--quiet")
    assert code == 0, err
    lines = [ln for ln in out.splitlines() if "not proven" in ln]
    assert lines == ["r1 J^f, r1 J^d: not proven: the plant's matrices are not multi-affine in tau over the box "
                     "(the perturbation bound needs it)"], out
    ts = yaml.safe_load((tmp_path / "thresholds.yaml").read_text())
    assert "multi-affine in tau" in ts["residuals"]["r1"]["evidence"]["j_detect"]["proof"]


def test_a_quick_run_does_not_list_its_unproven_bounds(capsys, tmp_path):
    """A quick run proves nothing by design: no "not proven" line per bound."""
    code, out, err = run_cli(capsys, "run", DATA / "not_multi_affine.yaml", "--out", tmp_path, "--no-report",
                             "--quiet", "--quick")
    assert code == 0, err
    assert "not proven" not in out


def _valve_campaign(tmp_path, **edit):
    d = yaml.safe_load(VALVE_CAMPAIGN.read_text())
    d["model"] = str(VALVE)
    d.update(edit)
    p = tmp_path / "valve.yaml"
    p.write_text(yaml.safe_dump(d, sort_keys=False))
    return p


def _proofs(campaign_path, model_path, **options):
    import wcopt
    from wcopt.scenarios import expand
    c = wcopt.load_campaign(campaign_path)
    m = wcopt.load_model(str(model_path))
    fams, _, S = expand(c, m)
    return {b.residual: b for b in m.prove(c, fams, S, **options)}


def test_an_infinite_bound_names_the_box_parameter_that_makes_it_so(tmp_path):
    """g in [1, 10] (the valve's pole) with two sub-boxes: the small-gain bound e_A G >= 1 is infinite; k
    (in C only, no e_A) is not to blame, so only g is named."""
    p = _valve_campaign(tmp_path, parameters={"g": {"min": 1.0, "max": 10.0}, "k": {"min": 1.5, "max": 2.5}})
    b = _proofs(p, VALVE, max_boxes=2)["rB"]
    assert b.j_false_upper is None
    assert b.j_false_reason.startswith("not proven: the bound is not finite: the plant box g in [1, 10], "
                                       "k in [1.5, 2.5] is too wide for the perturbation bound")
    assert b.j_false_reason.endswith(": narrow g (or shorten duration_s)"), b.j_false_reason


def test_an_infinite_bound_names_the_amplitude_that_overflows(tmp_path):
    """A command amplitude of 1.7e308 mm: r7's bound K A L (L = sum |h| of u -> r7, 10 here: its steady
    gain alone is 7.5, > 1) overflows a float; r1, whose gain is below 1, keeps a finite bound."""
    d = yaml.safe_load((DATA / "tiny.yaml").read_text())
    d["model"] = str(ROOT / "models" / "paper_linear.py")
    d["maneuvers"][0]["amplitude"] = {"min": 0.0, "max": 1.7e308}
    p = tmp_path / "tiny.yaml"
    p.write_text(yaml.safe_dump(d, sort_keys=False))
    b = _proofs(p, d["model"])
    assert b["r7"].j_false_upper is None
    assert "the bound is not finite: the command amplitude |u| <= 1.7e+308 of family m0:step/" \
           in b["r7"].j_false_reason and b["r7"].j_false_reason.endswith("overflows the bound: lower it")
    assert b["r1"].j_false_upper is not None and math.isfinite(b["r1"].j_false_upper)


# ----------------------------------------------------------------- b. simulate --witness and --thresholds
@pytest.fixture(scope="module")
def valve_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("valve") / "out"
    assert main(["run", str(VALVE_CAMPAIGN), "--out", str(out), "--quick", "--quiet", "--no-report"]) == 0
    return out / "thresholds.yaml"


def test_witness_replay_honours_thresholds(capsys, valve_run):
    """rA's J^d witness (f1 bias, +1 mm): theta_rA peaks far above its J_th, so it fires; with
    --thresholds 100,100,100 nothing fires, and the JSON shows the J_th given."""
    ref = f"{valve_run}:rA:detect"
    code, out, err = run_cli(capsys, "simulate", VALVE, "--witness", ref, "--json")
    assert code == 0, err
    d = json.loads(out)
    assert "rA" in d["fired"] and d["witness"]["identical"]
    code, out, err = run_cli(capsys, "simulate", VALVE, "--witness", ref, "--thresholds", "100,100,100", "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["thresholds"] == {"rA": 100.0, "rB": 100.0, "rC": 100.0}
    assert d["fired"] == [] and d["isolated"] == "none" and d["witness"]["identical"]


def _with_nan_threshold(path, out, residual="rA"):
    from wcopt.files.export import read_thresholds, write_thresholds
    ts = read_thresholds(path)
    res = tuple(dataclasses.replace(r, threshold=math.nan, feasible=False, note="infeasible: no J_th")
                if r.residual == residual else r for r in ts.residuals)
    write_thresholds(dataclasses.replace(ts, residuals=res), out)
    return out


def test_witness_replay_with_a_run_threshold_that_is_nan(capsys, valve_run, tmp_path):
    """The run's J_th of rA is NaN (no constant threshold): the replay runs, rA is not decided, and the
    isolation treats it as "don't care". By hand: f1 enters rA and rB (S-bar column [1, 1, 0]);
    theta_rB peaks above its J_th, theta_rC stays near 0, so [*, 1, 0] isolates f1 (with rA read as
    "not fired", [0, 1, 0] would match no column: "unknown")."""
    nan_file = _with_nan_threshold(valve_run, tmp_path / "nan.yaml")
    ref = f"{nan_file}:rA:detect"
    code, out, err = run_cli(capsys, "simulate", VALVE, "--witness", ref, "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["no_threshold"] == ["rA"] and d["thresholds"]["rA"] is None
    assert d["fired"] == ["rB"] and d["isolated"] == "f1" and d["witness"]["identical"]
    code, out, err = run_cli(capsys, "simulate", VALVE, "--witness", ref)
    assert code == 0 and not err, err
    row = next(ln for ln in out.splitlines() if ln.startswith("rA "))
    assert row.split()[-3:] == ["none", "no", "threshold"]
    assert "no threshold for rA" in out
    # the same file given as --thresholds: the same answer
    code, out, err = run_cli(capsys, "simulate", VALVE, "--witness", ref, "--thresholds", nan_file, "--json")
    assert code == 0 and json.loads(out)["no_threshold"] == ["rA"], err


def test_thresholds_of_another_evaluation_are_refused_with_a_witness(capsys, valve_run, tmp_path):
    """J_th computed for other alpha, beta, gamma do not apply to the witness's theta: one line."""
    from wcopt.files.export import read_thresholds, write_thresholds
    ts = read_thresholds(valve_run)
    prov = dataclasses.replace(ts.provenance, evaluation={**ts.provenance.evaluation, "alpha": 0.9})
    other = tmp_path / "other.yaml"
    write_thresholds(dataclasses.replace(ts, provenance=prov), other)
    code, _, err = run_cli(capsys, "simulate", VALVE, "--witness", f"{valve_run}:rA:detect", "--thresholds", other)
    assert code == 2 and "computed for alpha, beta, gamma = 0.9, 0.5, 0.5" in one_error_line(err)


# ----------------------------------------------------------------- c. the compile progress line
@pytest.mark.slow
def test_a_first_compile_says_so_on_stderr_and_keeps_json_clean(tmp_path):
    """A fresh kernel cache: `simulate --json` of the EMA model announces each compile (64 and 8 lanes)
    with its expected duration and then its actual one, on stderr; the second run loads the cache
    silently. stdout is one JSON object both times."""
    env = {**os.environ, "WCOPT_CACHE": str(tmp_path / "cache")}
    argv = [sys.executable, "-m", "wcopt.cli", "simulate", str(ROOT / "models" / "ema.py"), "--json"]
    first = subprocess.run(argv, capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)
    assert first.returncode == 0, first.stderr
    json.loads(first.stdout)
    lines = first.stderr.strip().splitlines()
    assert len(lines) == 4, lines
    for lanes, (start, end) in zip((64, 8), (lines[0:2], lines[2:4])):
        assert start.startswith(f"wcopt: compiling the {lanes}-lane kernel of model 'ema' (once; about ")
        assert start.endswith(" s) ...") or start.endswith(" s on this machine) ...")
        assert end.startswith("wcopt: ... done in ") and end.endswith(" s")
    assert "on this machine" in lines[2]          # measured by the first compile
    second = subprocess.run(argv, capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)
    assert second.returncode == 0 and "compiling" not in second.stderr, second.stderr
    json.loads(second.stdout)


# ----------------------------------------------------------------- d. check_batch names the argument
@pytest.mark.parametrize("kwargs,message", [
    ({"thresholds": [0.3, 0.3]},
     "thresholds: expected shape (3,) (one per residual) or (2, 3) (n_scenarios, n_residuals), got (2,)"),
    ({"thresholds": [[0.3, 0.3, 0.3]] * 3},
     "thresholds: expected shape (3,) (one per residual) or (2, 3) (n_scenarios, n_residuals), got (3, 3)"),
    ({"window_s": [1.0, 2.0]}, "window_s: expected shape (2, 2) (n_scenarios, [start, end] in s), got (2,)"),
    ({"window_s": [[1.0, 2.0, 3.0]] * 2}, "window_s: expected shape (2, 2) (n_scenarios, [start, end] in s), "
                                          "got (2, 3)"),
])
def test_check_batch_names_the_argument_that_does_not_fit(kwargs, message):
    import wcopt
    from wcopt.errors import SpecError
    from wcopt.model.contract import check_batch
    m = wcopt.load_model(str(VALVE))
    P = np.tile([m.param_defaults[n] for n in m.param_names], (2, 1))
    with pytest.raises(SpecError) as exc:
        check_batch(m, P, [1, 2], 1.0, **kwargs)
    assert str(exc.value).startswith(message), str(exc.value)


# ----------------------------------------------------------------- e. one meaning for -1
def test_signatures_write_a_transient_entry_as_t_not_minus_1(capsys):
    """The paper bank's r7 responds to fs3 transiently only (a s/(s + a)): shown as t, in the text and
    the JSON, whose legend says so; the model's S-bar keeps -1, its "don't care"."""
    code, out, err = run_cli(capsys, "signatures", ROOT / "models" / "paper_linear.py")
    assert code == 0, err
    assert "t transient only" in out
    r7 = next(ln for ln in out.splitlines() if ln.strip().startswith("r7 "))
    assert r7.split() == ["r7", "0", "0", "t", "1"]
    entries = [ln for ln in out.splitlines() if re.search(r"(^|[\s\[])-1(\s|\]|$)", ln) and "poles at" not in ln]
    assert entries == []                 # no -1 entry anywhere in the text
    code, out, err = run_cli(capsys, "signatures", ROOT / "models" / "paper_linear.py", "--json")
    assert code == 0, err
    d = json.loads(out)
    assert set(d["legend"]) == {"1", "t", "0"} and "transient" in d["legend"]["t"]
    assert d["structure_matrix"][6] == [0, 0, "t", 1] and d["model_designed"][6] == [0, 0, -1, 1]
    rows = [e["row"] for e in d["afsm"]] + d["designed"] + d["structure_matrix_numeric"]
    rows += [e["row"] for c in d["comparison"].values() for e in c["entries"]]
    assert all(v in (0, 1, "t") for r in rows for v in r)
    assert any("t" in r for r in rows)


# ----------------------------------------------------------------- f. required fault-kind parameters
def test_a_fault_without_onset_is_one_line_naming_the_campaign_field(capsys, tmp_path):
    """The linear adapter's onset_s is required (nominal nan): omitting it is an error at its line."""
    text = VALVE_CAMPAIGN.read_text().replace("model: valve.py", f"model: {VALVE}")
    text = text.replace("{fault: f2, kind: bias, amplitude: 2.0, signs: [1, -1], onset_s: 4.0}",
                        "{fault: f2, kind: bias, amplitude: 2.0, signs: [1, -1]}")
    p = tmp_path / "no_onset.yaml"
    p.write_text(text)
    line = 1 + text.splitlines().index("  - {fault: f2, kind: bias, amplitude: 2.0, signs: [1, -1]}")
    code, out, err = run_cli(capsys, "run", p, "--out", tmp_path / "out", "--quick")
    assert code == 2
    msg = one_error_line(err)
    assert msg.startswith(f"wcopt: error: {p}:{line}: faults.1.onset_s: required (onset"), msg
    assert "add onset_s: VALUE" in msg


def test_simulate_a_fault_without_onset_is_one_line(capsys):
    code, _, err = run_cli(capsys, "simulate", VALVE, "--fault", "fault=f1,kind=bias,amplitude=1")
    assert code == 2 and "fault.onset_s: required" in one_error_line(err)


def test_check_model_accepts_a_required_parameter_and_still_checks_the_others():
    import wcopt
    from wcopt.errors import ModelError
    from wcopt.model.contract import Kind, Parameter, check_model
    m = wcopt.load_model(str(VALVE))
    kinds = m.declaration.fault_kinds
    assert all(math.isnan(next(p for p in k.parameters if p.name == "onset_s").nominal) for k in kinds)
    check_model(m, "valve")
    bad = dataclasses.replace(kinds[0], parameters=kinds[0].parameters + (
        Parameter("width_s", "s", -1.0, 0.0, 5.0, kernel="fault_duration_s"),))
    assert isinstance(bad, Kind)

    class WithKinds:
        """The valve model with other fault kinds."""
        declaration = dataclasses.replace(m.declaration, fault_kinds=(bad,) + kinds[1:])

        def __getattr__(self, name):
            return getattr(m, name)
    with pytest.raises(ModelError, match=r"'width_s': nominal -1.0 outside \[0.0, 5.0\]"):
        check_model(WithKinds(), "valve")


def test_the_compile_line_is_silent_under_quiet(monkeypatch, capsys, tmp_path):
    """``_compile_announced`` prints its two lines, unless WCOPT_QUIET (set by ``--quiet``) is."""
    import types
    from wcopt.kernel import nonlinear
    monkeypatch.setattr(nonlinear, "_compile_in_child", lambda *a: None)
    module = types.SimpleNamespace(__file__=str(tmp_path / "k.py"))
    model = types.SimpleNamespace(name="toy")
    monkeypatch.delenv("WCOPT_QUIET", raising=False)
    nonlinear._compile_announced(model, module, "lanes64", "x" * 5000, (), "lanes")
    err = capsys.readouterr().err
    assert "compiling the 64-lane kernel of model 'toy' (once; about" in err and "done in" in err
    monkeypatch.setenv("WCOPT_QUIET", "1")
    nonlinear._compile_announced(model, module, "lanes64", "x" * 5000, (), "lanes")
    assert capsys.readouterr().err == ""


def test_quiet_sets_wcopt_quiet_only_while_the_command_runs(monkeypatch):
    import os
    from wcopt.cli.process import _quiet_kernels
    monkeypatch.delenv("WCOPT_QUIET", raising=False)
    with _quiet_kernels(True):
        assert os.environ["WCOPT_QUIET"] == "1"
    assert "WCOPT_QUIET" not in os.environ
