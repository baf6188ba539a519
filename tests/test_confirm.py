"""wcopt.confirm: the bounds cover fresh noise as the campaign states (a held-out Monte Carlo in small)."""

import math

import numpy as np
import pytest
import yaml
from scipy.stats import binom

import wcopt
from wcopt.confirm import candidates, confirmation_seeds
from wcopt.scenarios import expand
from wcopt.search import decoded
from wcopt.spec import Coverage, Noise
from wcopt.store import EvaluationStore

from tests.conftest import DATA, ROOT

P, BETA = 0.05, 0.01


def test_seeds_are_fresh_and_as_many_as_the_statement_needs():
    noise = Noise(seed=7, realizations=3, coverage=Coverage(p=P, beta=BETA))
    seeds = confirmation_seeds(noise)
    n = math.ceil(math.log(BETA) / math.log(1 - P))
    assert len(seeds) == len(set(seeds)) == n == noise.coverage.realizations == 90
    assert (1 - P) ** n <= BETA < (1 - P) ** (n - 1)
    assert not set(seeds) & set(noise.search_seeds) and noise.search_seeds == (7, 8, 9)
    assert seeds == confirmation_seeds(noise) != confirmation_seeds(Noise(seed=8, coverage=noise.coverage))


@pytest.fixture(scope="module")
def noisy_run(tmp_path_factory):
    """tests/data/tiny.yaml with sensor noise on, run in full."""
    root = tmp_path_factory.mktemp("confirm")
    c = yaml.safe_load((DATA / "tiny.yaml").read_text())
    c["model"] = str(ROOT / "models" / "paper_linear.py")
    c["noise"] = {"scale": 1.0, "seed": 1, "realizations": 2, "coverage": {"p": P, "beta": BETA, "candidates": 1}}
    path = root / "tiny_noisy.yaml"
    path.write_text(yaml.safe_dump(c))
    return path, wcopt.run(path, out=root / "out", report=False), root / "out"


def test_the_points_that_define_the_bounds_are_confirmed(noisy_run):
    path, ts, out = noisy_run
    campaign = wcopt.load_campaign(path)
    model = wcopt.load_model(str(ROOT / "models" / "paper_linear.py"))
    fams, _, S = expand(campaign, model)
    seeds = set(confirmation_seeds(campaign.noise))
    with EvaluationStore.open(out / "store.sqlite", None, read_only=True) as st:
        rows = st.evaluations()
    setup = type("Setup", (), {"families": fams, "S": S, "model": model})()
    points = candidates(decoded(rows), setup, campaign.noise)
    fam_of = {f.id: i for i, f in enumerate(fams)}
    for f, x in points:      # every candidate has all 90 fresh realizations, and only those
        got = {r.seed for r in rows if fam_of.get(r.family_id) == f and tuple(r.x) == x} & seeds
        assert got == seeds
    for r in ts.residuals:
        ev = r.evidence_false
        assert ev.noise.confirmations == 90 and ev.noise.p == P and ev.noise.beta == BETA
        assert r.j_false >= ev.noise.search_value            # the fresh realizations can only add
        assert f"probability at most {P:g}" in ev.noise.statement


def test_held_out_noise_exceeds_j_false_at_most_as_stated(noisy_run):
    """At each J^f witness point, 2,000 noise seeds the run never used: the share above J^f is <= p."""
    path, ts, out = noisy_run
    campaign = wcopt.load_campaign(path)
    model = wcopt.load_model(str(ROOT / "models" / "paper_linear.py"))
    sim = model.simulator()
    held_out = np.arange(10**6, 10**6 + 2000)
    for r in ts.residuals:
        sc = r.witness_false.scenario
        j = [x.residual for x in ts.residuals].index(r.residual)
        P_ = np.repeat(model.parameters([dict(sc.parameters)]), held_out.size, axis=0)
        sup = sim.run(P_, held_out, sc.duration_s, window_s=[list(sc.window_s)] * held_out.size).sup[:, j]
        k = int(np.sum(sup > r.j_false))
        # binomial slack: if the true share were p, k would exceed this only with probability 1e-6
        assert k <= binom.ppf(1 - 1e-6, held_out.size, P), (r.residual, k)
