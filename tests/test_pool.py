"""The screening pool (wcopt.tuning.pool): its estimates against the model's own evaluation at other weights."""

import math

import numpy as np
import pytest

from tests.conftest import DATA
from wcopt.model.contract import Scenario
from wcopt.tuning.detection import isolation_time
from wcopt.tuning.pool import build_pool, estimate, isolation_times, normalized_margin, pool_rows


def test_vectorized_isolation_times_equal_the_scalar_rule_on_random_fire_times():
    rng = np.random.default_rng(3)
    S = np.array([[1, 1, 0, 1], [1, 0, 1, 1], [1, 1, 0, 0], [0, 1, 1, -1], [0, 0, -1, 1]])
    faults = ("a", "b", "c", "d")
    ff = np.round(rng.uniform(0, 3, size=(400, 5)), 1)
    ff[rng.uniform(size=ff.shape) < 0.3] = np.nan
    col = rng.integers(0, 4, size=400)
    got = isolation_times(ff, col, S)
    want = np.array([isolation_time(ff[k], int(col[k]), S, faults) for k in range(400)])
    assert np.array_equal(got, want)
    assert np.isfinite(got).sum() > 20 and np.isinf(got).sum() > 20       # both cases are exercised


def test_normalized_margin_cases():
    assert normalized_margin(1.0, 4.0) == 0.75
    assert normalized_margin(5.0, 4.0) == -0.25
    assert math.isnan(normalized_margin(1.0, math.inf))


@pytest.mark.slow
def test_pool_estimates_equal_the_model_evaluated_at_those_weights(tmp_path):
    from wcopt.search import decoded
    from wcopt.spec import load_campaign
    from wcopt.store import EvaluationStore
    from wcopt.worstcase import plan_campaign, run_worstcase
    path = DATA / "tune_tiny.yaml"
    campaign = load_campaign(path)
    run_worstcase(campaign, path, tmp_path)
    plan = plan_campaign(campaign, path, False)
    with EvaluationStore.open(tmp_path / "store.sqlite", None, read_only=True) as st:
        rows = decoded(st.evaluations())
    draws = pool_rows(rows, plan, 3, 0)
    pool = build_pool(plan, campaign, draws)
    a, b, g, delay, length = 0.3, 0.7, 1.1, 0.6, campaign.detection_window.length_s
    est = estimate(pool, a, b, g, delay, length)
    # the model's own eq. (16) at those weights, with that window: an independent evaluation of the same scenarios
    scen = []
    for f, x, seed in draws:
        fam = plan.families[f]
        p = {**fam.parameters(np.asarray(x)), "alpha": a, "beta": b, "gamma": g}
        w = (p[fam.onset] + delay, p[fam.onset] + delay + length) if fam.column >= 0 else (math.nan, math.nan)
        scen.append(Scenario(tuple(sorted(p.items())), int(seed), campaign.duration_s, w))
    out = plan.model.evaluate(scen)
    S = np.asarray(plan.S)
    for j in range(S.shape[0]):
        ent = np.array([plan.families[f].entry(S, j) for f, _, _ in draws])
        jf = np.max(out.sup[ent == 0, j])
        assert est.j_false[j] == pytest.approx(jf, rel=1e-12, abs=1e-15)
        if (ent == 1).any():
            assert est.j_detect[j] == pytest.approx(np.min(out.window_min[ent == 1, j]), rel=1e-12)
