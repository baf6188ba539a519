"""A diverged scenario is a finding, not the end of the run (issue 22, item 5): ``on_divergence``.

The model (tests/data/nl_diverge.py) escapes to infinity for p > 1 and stays at rest for p <= 1;
its campaign (tests/data/nl_diverge.yaml) searches a 5 x 5 grid per family, without noise. The
bounds are checked against a brute-force grid simulated here, straight through the model.
"""

import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest
import yaml

from wcopt.errors import SimulationError
from wcopt.files.export import read_thresholds, write_thresholds
from wcopt.model import load_model
from wcopt.model.contract import Scenario
from wcopt.search import decoded
from wcopt.spec import campaign_hash, load_campaign
from wcopt.store import EvaluationStore
from wcopt.worstcase import run_worstcase

from tests.conftest import DATA, ROOT
from tests.test_worstcase import _kill_when

CAMPAIGN = DATA / "nl_diverge.yaml"
GRID = np.linspace(0.0, 1.0, 5)     # the grid method's points per axis (5 x 5 = budget 25)


def _campaign(tmp_path, policy=None, method=None):
    text = CAMPAIGN.read_text().replace("model: nl_diverge.py", f"model: {DATA / 'nl_diverge.py'}")
    if policy:
        text = text.replace("name: nl-diverge\n", f"name: nl-diverge\non_divergence: {policy}\n")
    if method:
        text = text.replace("method: grid, budget: 25, restarts: 1, max_restarts: 1", method)
    path = tmp_path / "c.yaml"
    path.write_text(text)
    return path


def _run(tmp_path, policy=None):
    path = _campaign(tmp_path, policy)
    out = tmp_path / "out"
    ts = run_worstcase(load_campaign(path), path, out)
    return ts, out


@pytest.fixture(scope="module")
def excluded(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("exclude"))


@pytest.fixture(scope="module")
def model():
    return load_model(str(DATA / "nl_diverge.py"))


def _brute_force(model, template: Scenario, n: int = 21, window=(math.nan, math.nan)):
    """(sup theta, window minimum, diverged) of every (p, q) of an n x n grid, the other parameters as ``template``."""
    base = dict(template.parameters)
    scenarios = []
    for p in np.linspace(0.0, 2.0, n):
        for q in np.linspace(0.5, 1.5, n):
            params = {**base, "p": float(p), "q_mm": float(q)}
            scenarios.append(Scenario(tuple(sorted(params.items())), template.seed, template.duration_s, window))
    out = model.evaluate(scenarios)
    return out.sup, out.window_min, out.diverged, np.array([dict(s.parameters)["p"] for s in scenarios])


def test_default_is_exclude_and_the_hash_of_older_campaigns_is_kept(tmp_path):
    c = load_campaign(_campaign(tmp_path))
    assert c.on_divergence == "exclude"
    explicit = load_campaign(_campaign(tmp_path, "exclude"))
    assert campaign_hash(explicit) == campaign_hash(c)          # the default leaves the hash as before
    assert campaign_hash(load_campaign(_campaign(tmp_path, "worst"))) != campaign_hash(c)
    # the golden paper campaign's hash: what its thresholds file records
    golden = yaml.safe_load((ROOT / "tests" / "regression" / "paper_thresholds.yaml").read_text())
    assert campaign_hash(load_campaign(ROOT / "campaigns" / "paper.yaml")) == golden["provenance"]["campaign"]["sha256"]


def test_exclude_bounds_are_the_brute_force_bounds_of_the_part_that_does_not_diverge(excluded, model):
    ts, out = excluded
    r1, r2 = ts.residuals
    nominal = Scenario.from_dict(r1.witness_false.scenario.to_dict())
    sup, _, div, p = _brute_force(model, nominal)
    assert div.any() and not div.all()
    assert np.array_equal(div, p > 1.0)                                # the closed form: escapes for p > 1
    assert r1.j_false == np.max(sup[~div, 0])                          # r1 must not fire anywhere
    assert np.nanmax(sup[div, 0]) > 10 * r1.j_false                    # what the diverged runs would have given
    faulty = r2.witness_detect.scenario
    _, wmin, div_f, _ = _brute_force(model, faulty, window=faulty.window_s)
    assert r2.j_detect == np.min(wmin[~div_f, 1])
    assert not (np.nanmin(wmin[div_f, 1]) >= r2.j_detect)              # the diverged runs would have lowered it
    assert r1.feasible and r2.feasible
    # every bound says what it excludes
    assert "excluding 20 diverged scenarios" in r1.evidence_false.noise.statement
    assert "excluding 10 diverged scenarios" in r2.evidence_detect.noise.statement


def test_exclude_lists_the_diverged_scenarios_with_their_region(excluded, model):
    ts, out = excluded
    div = ts.divergence
    assert div.policy == "exclude" and "default" in div.meaning
    assert div.scenarios == 20 and [f.family for f in div.families] == ["m0:step/fault-free", "m0:step/f0:fy:bias:+"]
    p_grid, q_grid = 0.0 + 2.0 * GRID, 0.5 + 1.0 * GRID
    for fam in div.families:
        assert (fam.diverged, fam.simulated) == (5 * int(np.sum(p_grid > 1)), 25)
        assert fam.region == (("p", "-", float(p_grid[p_grid > 1].min()), 2.0), ("q", "mm", 0.5, 1.5))
        for w in fam.witnesses:                                        # each replays to a divergence
            assert model.evaluate([Scenario.from_dict(w["scenario"])]).diverged[0]
    with EvaluationStore.open(out / "store.sqlite", None, read_only=True) as st:
        rows = decoded(st.evaluations())
    assert sum(r.values.diverged for r in rows) == 20
    assert all(r.values.diverged == (r.x[0] > 1.0) for r in rows)
    # the files say it: thresholds.yaml (typed on reading), report.md
    write_thresholds(ts, out / "thresholds.yaml")
    assert repr(read_thresholds(out / "thresholds.yaml").divergence) == repr(div)      # repr: nan windows
    from wcopt.files.export import format_report
    text = format_report(ts)
    assert "## Where the envelope diverged" in text and "on_divergence: **exclude**" in text
    assert "m0:step/fault-free: 10 of 25 scenarios, p 1.5 .. 2 -, q 0.5 .. 1.5 mm" in text


def test_worst_counts_a_divergence_as_an_unbounded_theta(tmp_path, excluded):
    ts, _ = _run(tmp_path, "worst")
    ref, _ = excluded
    r1, r2 = ts.residuals
    assert r1.j_false == math.inf and r2.j_false == math.inf          # both must not fire on a diverged family
    assert not r1.feasible and not r2.feasible
    assert "no constant threshold" in r1.note and "on_divergence: worst" in r2.note
    assert r2.j_detect == ref.residuals[1].j_detect                    # a divergence is a detection: J^d unchanged
    assert ts.divergence.policy == "worst" and ts.divergence.scenarios == 20


def _cli(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "wcopt.cli", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd)


def test_fail_stops_in_one_line_after_committing_what_was_simulated(tmp_path):
    path = _campaign(tmp_path, "fail")
    out = tmp_path / "out"
    res = _cli("run", path, "--out", out, "--quiet", "--no-report")
    assert res.returncode == 2, res.stderr
    err = res.stderr.strip().splitlines()
    assert len(err) == 1 and "subproblem m0:step/fault-free/r1:false: simulation diverged at [" in err[0], err
    assert "p=1.5" in err[0] and "on_divergence: fail" in err[0] and "Traceback" not in res.stderr
    with EvaluationStore.open(out / "store.sqlite", None, read_only=True) as st:
        rows = decoded(st.evaluations())
    assert len(rows) == 50 and sum(r.values.diverged for r in rows) == 20     # the batch is in the store
    again = _cli("run", path, "--out", out, "--quiet", "--no-report")     # resumes, stops at the same scenario
    assert again.returncode == 2 and again.stderr == res.stderr
    with EvaluationStore.open(out / "store.sqlite", None, read_only=True) as st:
        assert st.count() == 50                                           # nothing simulated again
    with pytest.raises(SimulationError, match="simulation diverged"):
        run_worstcase(load_campaign(path), path, out)


def test_killed_and_resumed_run_gives_the_same_bits_diverged_rows_included(tmp_path):
    method = "method: direct-l, budget: 40, restarts: 1, max_restarts: 1"
    full_dir, cut_dir = tmp_path / "full", tmp_path / "cut"
    full_dir.mkdir()
    cut_dir.mkdir()
    c_full, c_cut = _campaign(full_dir, method=method), _campaign(cut_dir, method=method)
    ref = run_worstcase(load_campaign(c_full), c_full, full_dir / "out")
    with EvaluationStore.open(full_dir / "out" / "store.sqlite", None, read_only=True) as st:
        n_total = st.count()
        want = sorted((r.family_id, r.x, r.seed, r.values.diverged, repr(r.values)) for r in decoded(st.evaluations()))
    assert any(w[3] for w in want), "the search never reached the diverging half"
    out = cut_dir / "out"
    n_before = _kill_when([sys.executable, "-m", "wcopt.cli", "run", str(c_cut), "--out", str(out), "--quiet"],
                          out / "store.sqlite", n_total // 2)
    assert 0 < n_before < n_total
    ts = run_worstcase(load_campaign(c_cut), c_cut, out)
    for a, b in zip(ts.residuals, ref.residuals):
        assert (a.j_false, a.j_detect, a.threshold) == (b.j_false, b.j_detect, b.threshold), a.residual
    assert repr(ts.divergence) == repr(ref.divergence)
    with EvaluationStore.open(out / "store.sqlite", None, read_only=True) as st:
        got = sorted((r.family_id, r.x, r.seed, r.values.diverged, repr(r.values)) for r in decoded(st.evaluations()))
    assert got == want                                                    # no row simulated twice


def test_validate_counts_diverged_draws_apart_under_exclude(excluded):
    from wcopt.checks.validate import validate
    ts, out = excluded
    write_thresholds(ts, out / "thresholds.yaml")
    v = validate(out, epsilon=0.05, beta=0.05, seed=3, campaign=None)
    assert 0 < v.diverged < v.n_scenarios
    assert v.crossings == 0 and "excluding" in v.statement and "diverged draw" in v.statement
    assert all(dict(Scenario.from_dict(w["scenario"]).parameters)["p"] > 1 for w in v.diverged_witnesses)


def test_bad_on_divergence_is_one_line_naming_file_line_and_field(tmp_path):
    path = _campaign(tmp_path, "maybe")
    res = _cli("run", path, "--out", tmp_path / "out", "--quiet")
    assert res.returncode == 2
    err = res.stderr.strip().splitlines()
    assert len(err) == 1 and f"{path}:5: on_divergence: Input should be 'fail', 'exclude' or 'worst'" in err[0] and "Traceback" not in res.stderr, err
