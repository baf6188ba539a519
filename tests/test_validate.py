"""wcopt validate: the sample size, the bound, the draws, the counts and what the store keeps."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.stats import binom

from wcopt.confirm import confirmation_seeds
from wcopt.errors import SpecError
from wcopt.export import read_thresholds
from wcopt.model import load_model
from wcopt.scenarios import expand
from wcopt.spec import load_campaign
from wcopt.runrecord import tied_hashes
from wcopt.store import EvaluationStore
from wcopt.validate import _bound, _draws, sample_size

from tests.conftest import DATA, ROOT

CAMPAIGN = DATA / "nl_tiny.yaml"


def _cli(*argv):
    return subprocess.run([sys.executable, "-m", "wcopt.cli", *argv], capture_output=True, text=True, cwd=ROOT,
                          timeout=600)


@pytest.mark.parametrize("eps,beta", [(1e-4, 1e-6), (1e-3, 1e-6), (0.05, 0.01), (0.5, 0.5)])
def test_sample_size_is_the_smallest_that_proves_epsilon(eps, beta):
    n = sample_size(eps, beta)
    assert (1 - eps) ** n <= beta < (1 - eps) ** (n - 1)
    assert sample_size(1e-4, 1e-6) == 138149     # the figure


@pytest.mark.parametrize("k,n,beta", [(0, 459, 0.01), (2, 459, 0.01), (7, 1000, 1e-6)])
def test_bound_is_the_exact_binomial_upper_limit(k, n, beta):
    p = _bound(k, n, beta)
    assert binom.cdf(k, n, p) == pytest.approx(beta, rel=1e-6)     # P(X <= k | p_u) = beta
    assert binom.cdf(k, n, p * 0.99) > beta                          # and it is the smallest such p


@pytest.mark.parametrize("bad", [0.0, 1.0, -0.1, float("nan"), 2.0])
def test_epsilon_and_beta_outside_0_1_are_refused(bad):
    with pytest.raises(SpecError, match="must lie in"):
        sample_size(bad, 1e-6)
    with pytest.raises(SpecError, match="must lie in"):
        sample_size(1e-3, bad)


def test_draws_share_families_and_stay_in_their_boxes():
    c = load_campaign(CAMPAIGN)
    fams, _, _ = expand(c, load_model(str(ROOT / "models" / "elevator_nonlinear.py")))
    draws = list(_draws(fams, 301, seed=5))
    counts = np.bincount([f for f, _, _ in draws])
    assert counts.max() - counts.min() <= 1 and len(counts) == len(fams)
    for f, x, _ in draws:
        assert all(lo <= v <= hi for (_, lo, hi, _), v in zip(fams[f].variables, x))
    seeds = [s for _, _, s in draws]
    assert len(set(seeds)) == len(seeds) and c.noise.seed not in seeds
    assert draws == list(_draws(fams, 301, seed=5)) and draws != list(_draws(fams, 301, seed=6))


def test_draws_follow_the_campaigns_distributions(tmp_path):
    from scipy.stats import kstest, truncnorm
    text = CAMPAIGN.read_text().replace("ka_scale: {min: 0.75, max: 1.25}",
                                        "ka_scale: {min: 0.75, max: 1.25, distribution: {kind: normal, "
                                        "mean: 1.0, std: 0.1}}")
    path = tmp_path / "nl_dist.yaml"
    path.write_text(text.replace("../../models/", str(ROOT / "models") + "/"))
    fams, _, _ = expand(load_campaign(path), load_model(str(ROOT / "models" / "elevator_nonlinear.py")))
    assert [lab for lab, _ in fams[0].labels] == ["ka_scale", "doublet.amplitude_rad_s"]
    draws = list(_draws(fams, 3000, seed=2))
    ka = np.array([x[0] for _, x, _ in draws])
    amp = np.array([x[1] for _, x, _ in draws])
    assert kstest(ka, truncnorm(-2.5, 2.5, loc=1.0, scale=0.1).cdf).pvalue > 1e-3      # as the campaign says
    assert kstest(amp, "uniform", args=(0.01, 0.02)).pvalue > 1e-3                     # uniform without one
    assert kstest(ka, "uniform", args=(0.75, 0.5)).pvalue < 1e-6                        # and not uniform


@pytest.fixture(scope="module")
def validated(tmp_path_factory):
    out = tmp_path_factory.mktemp("val")
    assert _cli("run", str(CAMPAIGN), "--out", str(out), "--quiet", "--no-report").returncode == 0
    before = read_thresholds(out / "thresholds.yaml")
    res = _cli("validate", str(out), "--epsilon", "0.01", "--beta", "0.01", "--json")
    return out, before, res


def test_counts_and_certificate(validated):
    out, before, res = validated
    v = json.loads(res.stdout)
    assert res.returncode == (1 if v["crossings"] else 0)
    assert v["n_scenarios"] == sample_size(0.01, 0.01) == 459
    assert v["probability_bound"] == pytest.approx(_bound(v["crossings"], 459, 0.01))
    saved = json.loads((out / "validation.json").read_text())
    assert saved.pop("store_hash") == tied_hashes(out)["store.sqlite"]       # tied to its run folder
    assert saved == v
    for r, b in zip(v["residuals"], before.residuals):
        assert r["n_false"] + r["n_detect"] <= 459 and r["j_false"] == b.j_false
        mx = float(r["max_false"]) if r["n_false"] else -math.inf
        assert (r["above_j_false"] > 0) == (mx > b.j_false)
        assert r["false_alarms"] <= r["above_j_false"] or b.threshold < b.j_false


def test_exceedances_join_the_bounds_and_replay(validated):
    out, before, res = validated
    v = json.loads(res.stdout)
    c = load_campaign(CAMPAIGN)
    run_seeds = set(c.noise.search_seeds) | set(confirmation_seeds(c.noise))
    with EvaluationStore.open(out / "store.sqlite", None, read_only=True) as st:
        fresh = [r for r in st.evaluations() if r.seed not in run_seeds]
    assert len(fresh) == v["committed"] > 0         # nl_tiny has noise: fresh seeds go beyond the run's ones
    assert _cli("run", str(CAMPAIGN), "--out", str(out), "--quiet", "--no-report").returncode == 0
    after = read_thresholds(out / "thresholds.yaml")
    for r, b, a in zip(v["residuals"], before.residuals, after.residuals):
        # the exceedances join the bounds (and their points are confirmed in turn, which may add more)
        if r["n_false"]:
            assert a.j_false >= max(b.j_false, float(r["max_false"]))
        if r["n_detect"]:
            assert a.j_detect <= min(b.j_detect, float(r["min_detect"]))
    moved = [a for a, b in zip(after.residuals, before.residuals) if a.j_false != b.j_false]
    assert moved
    for a in moved:     # the witness carries its own seed, not a search seed, and replays bit for bit
        assert a.witness_false.scenario.seed not in c.noise.search_seeds
        rep = _cli("simulate", str(ROOT / "models" / "elevator_nonlinear.py"), "--witness",
                   f"{out / 'thresholds.yaml'}:{a.residual}:false")
        assert rep.returncode == 0 and "identical" in rep.stdout


def test_a_second_validation_commits_nothing_twice(validated):
    out, _, _ = validated
    with EvaluationStore.open(out / "store.sqlite", None, read_only=True) as st:
        n = st.count()
    res = _cli("validate", str(out), "--epsilon", "0.01", "--beta", "0.01", "--json")
    with EvaluationStore.open(out / "store.sqlite", None, read_only=True) as st:
        assert st.count() == n + json.loads(res.stdout)["committed"]


@pytest.mark.parametrize("args,needle", [(["--epsilon", "0"], "--epsilon 0.0: must lie in (0, 1)"),
                                         (["--beta", "1.5"], "--beta 1.5: must lie in (0, 1)"),
                                         (["--seed", "-1"], "--seed -1")])
def test_bad_options_are_one_line(validated, args, needle):
    out, _, _ = validated
    res = _cli("validate", str(out), *args)
    assert res.returncode == 2 and needle in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_an_epsilon_near_1_that_would_draw_fewer_scenarios_than_families_is_one_line(validated):
    """(1 - eps)^N <= beta holds with N = 1 for eps = 1 - 1e-16: a run's other families would go undrawn
    (their J^d sides counted on 0 scenarios). Refused in one line with the usable range, nothing written."""
    import re
    out, _, _ = validated
    assert sample_size(0.9999999999999999, 0.9999999999) == 1         # never 0 draws
    kept = {f: (out / f).read_bytes() for f in ("validation.json", "thresholds.yaml")}
    with EvaluationStore.open(out / "store.sqlite", None, read_only=True) as st:
        n = st.count()
    res = _cli("validate", str(out), "--epsilon", "0.9999999999999999")
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1, res.stderr
    m = re.fullmatch(r"wcopt: error: --epsilon 0\.9999999999999999 --beta 1e-06: 1 scenario to draw, fewer than "
                     r"the run's (\d+) families \(each must be drawn at least once\); give an epsilon in "
                     r"\(0, ([0-9.]+)\]", lines[0])
    assert m, lines[0]
    families, largest = int(m[1]), float(m[2])
    assert sample_size(largest, 1e-6) >= families > sample_size(min(1 - 1e-16, largest * 1.01), 1e-6)
    assert {f: (out / f).read_bytes() for f in kept} == kept
    with EvaluationStore.open(out / "store.sqlite", None, read_only=True) as st:
        assert st.count() == n


def test_no_run_or_unfinished_run_is_refused_and_the_store_kept(tmp_path):
    res = _cli("validate", str(tmp_path))
    assert res.returncode == 2 and "no finished `wcopt run` here" in res.stderr
    out = tmp_path / "half"
    assert _cli("run", str(CAMPAIGN), "--out", str(out), "--quiet", "--no-report").returncode == 0
    import sqlite3
    conn = sqlite3.connect(out / "store.sqlite")    # undo one finished subproblem, as a kill would leave it
    with conn:
        conn.execute("DELETE FROM done WHERE subproblem_id = (SELECT MIN(subproblem_id) FROM done)")
    conn.close()
    with EvaluationStore.open(out / "store.sqlite", None, read_only=True) as st:
        n = st.count()
    res = _cli("validate", str(out), "--epsilon", "0.1", "--beta", "0.1")
    assert res.returncode == 2 and "has not finished" in res.stderr
    with EvaluationStore.open(out / "store.sqlite", None, read_only=True) as st:
        assert st.count() == n


def test_a_distribution_that_does_not_fit_its_box_is_one_line(tmp_path):
    text = CAMPAIGN.read_text().replace("ka_scale: {min: 0.75, max: 1.25}",
                                        "ka_scale: {min: 0.75, max: 1.25, distribution: {kind: normal, "
                                        "mean: 1.3, std: 0.1}}")
    bad = tmp_path / "nl_bad.yaml"
    bad.write_text(text.replace("../../models/", str(ROOT / "models") + "/"))
    for argv in (["run", str(bad), "--out", str(tmp_path / "o")], ["validate", str(tmp_path / "o")]):
        res = _cli(*argv)
        assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert f"{bad}:" in _cli("run", str(bad)).stderr and "outside the box [0.75, 1.25]" in _cli("run", str(bad)).stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.slow     # CI runs it in its second, bounded step (.ci/run)
@pytest.mark.parametrize("backend", ["joblib", "dask"])
def test_workers_give_the_serial_validation(tmp_path, backend):
    runs = []
    for how in (["--backend", "serial"], ["--backend", backend, "--workers", "2"]):
        out = tmp_path / how[1]
        assert _cli("run", str(CAMPAIGN), "--out", str(out), "--quiet", "--no-report").returncode == 0
        res = _cli("validate", str(out), "--epsilon", "0.02", "--beta", "0.05", "--json", *how)
        assert res.returncode in (0, 1), res.stderr
        runs.append(json.loads(res.stdout))
    assert runs[0] == runs[1]


def test_only_a_campaign_the_user_ran_or_names_is_imported(validated, tmp_path):
    """run.json is data: a campaign it names that this user never ran is refused, --campaign trusts one."""
    import shutil
    import yaml
    out = tmp_path / "copy"
    shutil.copytree(validated[0], out)
    marker = tmp_path / "imported"
    (tmp_path / "evil.py").write_text(f"from pathlib import Path\nPath({str(marker)!r}).write_text('x')\n")
    evil = tmp_path / "evil.yaml"
    evil.write_text(yaml.safe_dump({**yaml.safe_load(CAMPAIGN.read_text()), "model": "evil.py"}))
    info = json.loads((out / "run.json").read_text())
    (out / "run.json").write_text(json.dumps({**info, "campaign_file": str(evil)}))
    res = _cli("validate", str(out), "--epsilon", "0.5", "--beta", "0.5")
    assert res.returncode == 2 and not marker.exists()
    assert len(res.stderr.strip().splitlines()) == 1 and "--campaign FILE" in res.stderr and str(evil) in res.stderr
    res = _cli("validate", str(out), "--epsilon", "0.2", "--beta", "0.5", "--campaign", str(CAMPAIGN), "--json")
    assert res.returncode in (0, 1) and json.loads(res.stdout)["n_scenarios"] == 4, res.stderr   # one per family at least


def test_a_terminal_that_cannot_show_theta_still_gets_the_table(validated, tmp_path):
    """stdout in ASCII (PYTHONIOENCODING=ascii, an old terminal): the θ of the table is escaped, never an error."""
    import os
    import shutil
    out = tmp_path / "copy"
    shutil.copytree(validated[0], out)
    res = subprocess.run([sys.executable, "-m", "wcopt.cli", "validate", str(out), "--epsilon", "0.2",
                          "--beta", "0.5", "--quiet"], capture_output=True, text=True, cwd=ROOT, timeout=600,
                         env=dict(os.environ, PYTHONIOENCODING="ascii"))
    assert res.returncode in (0, 1) and res.stderr == "", res.stderr
    assert "max \\u03b8" in res.stdout.splitlines()[0]


@pytest.mark.parametrize("name", ["thresholds.yaml", "validation.json"])
def test_a_file_of_another_run_is_refused(validated, tmp_path, name):
    """A thresholds.yaml (or validation.json) whose store hash is not the run's: one line, nothing simulated."""
    import shutil
    import yaml
    out = tmp_path / "copy"
    shutil.copytree(validated[0], out)
    path = out / name
    if name == "thresholds.yaml":
        doc = yaml.safe_load(path.read_text())
        doc["provenance"]["store_hash"] = "0" * 64
        path.write_text(yaml.safe_dump(doc, sort_keys=False))
    else:
        path.write_text(json.dumps({**json.loads(path.read_text()), "store_hash": "0" * 64}))
    before = (out / "store.sqlite").read_bytes()
    res = _cli("validate", str(out), "--epsilon", "0.5", "--beta", "0.5", "--campaign", str(CAMPAIGN))
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr
    why = "provenance.store_hash: 000000000000 is not the hash" if name == "thresholds.yaml" else \
        "validation.json: belongs to another run (store hash 000000000000"
    assert why in res.stderr, res.stderr
    assert (out / "store.sqlite").read_bytes() == before
