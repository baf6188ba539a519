"""Minimum detectable amplitudes (wcopt.tuning.amplitude): closed forms, a fine scan at the witness, the linear
``detectability``, non-monotone detection, bad input via the CLI."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.optimize import brentq

from wcopt.cli import main
from wcopt.search import run_points
from wcopt.tuning.amplitude import AmplitudeStep, AmplitudeTable, minimum_amplitudes, monotonicity

from tests.conftest import ROOT

DATA = ROOT / "tests" / "data"
TOY = DATA / "amp_toy.yaml"
sys.path.insert(0, str(DATA))
from amp_toy import phi  # noqa: E402


@pytest.fixture(scope="module")
def toy():
    return minimum_amplitudes(str(TOY), None, {"r": 0.3})


def _witness_scan(campaign_path, entry, amplitudes):
    """Window minimum of theta at the witness at lo, simulated at each amplitude (the model, not the bisection)."""
    from wcopt.spec import load_campaign
    from wcopt.tuning.amplitude import amplitude_targets
    from wcopt.worstcase import plan_campaign
    campaign = load_campaign(campaign_path)
    plan = plan_campaign(campaign, campaign_path, False)
    target = amplitude_targets(campaign, plan.model, plan.families)[entry.family_index]
    fam = next(f for f in plan.families if f.id == entry.witness.family)
    j = list(plan.model.residuals).index(entry.residual)
    points = [(target.at(fam, a), np.array(entry.witness.x), entry.witness.seed) for a in amplitudes]
    res, _ = run_points(plan.model.simulator(), campaign.duration_s, points)
    return res.window_min[:, j]


@pytest.mark.slow      # compiles the toy's kernel (~20 s on a fresh machine): CI's second step
def test_toy_minimum_amplitude_matches_the_closed_form_and_a_scan_at_the_witness(toy):
    """J^d(a) = 0.5 (a + a^3) (kappa = 0.5 the worst): a_min solves it = J_th; the witness scanned finely
    crosses J_th at the same amplitude (within 1 %)."""
    e = toy.entry("fy", "r")
    exact = brentq(lambda a: 0.5 * phi(a, 0) - 0.3, 0.0, 1.0)
    assert e.bracket_lo <= exact * 1.001 and abs(e.amplitude / exact - 1) < 0.01
    assert (e.bracket_hi - e.bracket_lo) <= 0.005 * e.bracket_hi
    assert e.monotone and e.detected_at_campaign_amplitude and e.witness.value < 0.3
    grid = np.linspace(0.3, 0.7, 801)
    wmin = _witness_scan(TOY, e, grid)
    crossing = grid[np.argmax(wmin >= 0.3)]
    assert abs(e.amplitude / crossing - 1) < 0.01
    assert np.all(np.diff(wmin) >= 0)          # the witness's theta grows with a: a monotone case


@pytest.mark.slow      # compiles the toy's kernel (~20 s on a fresh machine): CI's second step
def test_the_table_reads_back_from_its_json(toy):
    from wcopt.files.export import strict_json
    back = AmplitudeTable.from_dict(json.loads(json.dumps(strict_json(toy.to_dict()))))
    assert back == toy


@pytest.mark.slow      # compiles the toy's kernel (~20 s on a fresh machine): CI's second step
def test_a_dip_in_the_response_is_said_to_be_non_monotone():
    """phi = a ((|a| - 1)^2 + 0.05): 0.5 phi >= 0.05 at a = 0.5 but not at a = 1 (0.025): a scan below the
    campaign amplitude sees it; the amplitude is the crossing above the dip, a + closed form."""
    t = minimum_amplitudes(str(DATA / "amp_dip.yaml"), None, {"r": 0.05}, scan=3)
    e = t.entry("fy", "r")
    assert not e.monotone and "not monotone" in e.note
    exact = brentq(lambda a: 0.5 * phi(a, 1) - 0.05, 1.0, 2.0)
    assert abs(e.amplitude / exact - 1) < 0.01
    assert any(s.detected and s.amplitude < e.bracket_lo for s in e.steps)


def test_monotonicity_on_stub_steps():
    steps = [AmplitudeStep(a, d, 0.0, "search", 1) for a, d in ((0.0, False), (1.0, True), (2.0, False), (4.0, True))]
    mono, text = monotonicity(steps)
    assert not mono and "detected at 1" in text and "not at 2" in text
    assert monotonicity([AmplitudeStep(a, a > 1, 0.0, "search", 1) for a in (0.0, 1.0, 2.0)]) == (True, "")


def test_linear_without_command_or_noise_equals_todays_detectability():
    """A constant bias on the linear model, window late in a 40-s horizon (theta settled): the bracket holds
    J_th / sup theta of the unit fault (``wcopt.linear.detectability``) for every pair with S-bar = 1."""
    from wcopt.linear.detectability import detectability
    from wcopt.model.loader import load_linear_model
    d = detectability(load_linear_model(str(ROOT / "models" / "paper_linear.py")))
    t = minimum_amplitudes(str(DATA / "amp_linear.yaml"), None, dict(zip(d.residuals, d.thresholds)))
    assert len(t.entries) == 16
    for e in t.entries:
        ref = d.min_amplitude[d.residuals.index(e.residual), d.faults.index(e.fault)]
        assert e.bracket_lo * (1 - 3e-3) <= ref <= e.bracket_hi * (1 + 3e-3), (e.fault, e.residual)
        assert abs(e.amplitude / ref - 1) < 0.006


@pytest.mark.parametrize("extra, words", [
    (["--faults", "nope"], "no fault 'nope'"),
    (["--rtol", "0"], "rtol"),
    (["--rtol", "-1"], "rtol"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, extra, words):
    th = tmp_path / "thresholds.yaml"
    th.write_text("not used before the arguments are checked\n")
    rc = main(["detectability", str(TOY), "--thresholds", str(th), *extra])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and words in err


def test_no_thresholds_file_exits_2_with_one_line(tmp_path):
    res = subprocess.run([sys.executable, "-m", "wcopt.cli", "detectability", str(TOY), "--out", str(tmp_path)],
                         capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1 and "--thresholds" in res.stderr
    res = subprocess.run([sys.executable, "-m", "wcopt.cli", "detectability", str(TOY), "--thresholds",
                          str(tmp_path / "missing.yaml")], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1 and "no such file" in res.stderr


@pytest.mark.slow      # compiles the toy's kernel (~20 s on a fresh machine): CI's second step
def test_the_cli_writes_the_json_and_the_figure_and_the_report_shows_them(tmp_path):
    """``--out`` holding a run's thresholds.yaml (the toy's run: J^f = 0, J^d = 1, J_th = 0.5) is where J_th comes
    from; the amplitude solves 0.5 (a + a^3) = 0.5; the report's section shows the table and the figure."""
    from wcopt.report.detectability import detectability_html
    th = tmp_path / "th"
    th.mkdir()
    (th / "thresholds.yaml").write_text((DATA / "amp_toy_thresholds.yaml").read_text())
    assert main(["detectability", str(TOY), "--out", str(th), "--json"]) == 0
    doc = json.loads((th / "detectability.json").read_text())
    assert doc["kind"] == "wcopt-detectability" and (th / "detectability.png").stat().st_size > 1000
    e = AmplitudeTable.from_dict(doc).entry("fy", "r")
    assert e.threshold == 0.5
    assert math.isclose(e.amplitude, brentq(lambda a: 0.5 * phi(a, 0) - 0.5, 0.0, 1.0), rel_tol=0.01)
    html = "".join(detectability_html(th, []))
    assert "Minimum detectable amplitudes" in html and "data:image/png" in html


@pytest.mark.parametrize("edit, words", [
    (("evaluation: {alpha: 1.0, beta: 0.0, gamma: 1.0}", "evaluation: {alpha: 0.2, beta: 0.2, gamma: 0.2}"),
     "placed at alpha, beta, gamma = 0.2, 0.2, 0.2, but the campaign evaluates theta (eq. 16) at 1, 0, 1"),
    (("unit: mm", "unit: deg"), "residual r is in deg, the model's in mm: the thresholds of another model"),
])
def test_thresholds_of_another_theta_or_model_exit_2_naming_the_file(tmp_path, capsys, edit, words):
    """Were used as they were: amplitudes against J_th of another evaluation (eq. 16) or of other units."""
    text = (DATA / "amp_toy_thresholds.yaml").read_text()
    assert edit[0] in text
    th = tmp_path / "thresholds.yaml"
    th.write_text(text.replace(edit[0], edit[1]))
    rc = main(["detectability", str(TOY), "--thresholds", str(th), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and words in err and f"{th}:" in err, err
    assert not (tmp_path / "o" / "detectability.json").exists()
