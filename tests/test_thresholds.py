import math

import pytest

from wcopt.simulate import Scenario
from wcopt.thresholds import Witness, place_threshold, synthesize_thresholds


def test_place_threshold_policies():
    assert place_threshold(1.0, 3.0) == (2.0, "midpoint of (J^f, J^d]")
    th, note = place_threshold(1.0, 3.0, "safety_factor", 1.5)
    assert th == 1.5
    th, note = place_threshold(1.0, 1.1, "safety_factor", 1.5)
    assert th == 1.1 and "capped" in note
    th, note = place_threshold(2.0, 1.0)
    assert math.isnan(th) and "infeasible" in note
    th, _ = place_threshold(2.0, math.inf)
    assert th == pytest.approx(2.4)


def test_threshold_inside_the_interval_always():
    for jf, jd in ((0.1, 0.2), (0.0, 1e-6), (5.0, 5.0000001)):
        for pol in ("midpoint", "safety_factor"):
            th, _ = place_threshold(jf, jd, pol, 1.2)
            assert jf < th <= jd


def test_infeasible_residual_names_both_witnesses():
    wf = Witness("famA", Scenario(scales=(("ka", 0.75),)), 2.0, 3.0)
    wd = Witness("famB", Scenario(), 1.0, 6.0)
    ts = synthesize_thresholds(["r1"], ["mm"], [wf], [wd], ["f"], [[1]])
    r = ts.residual("r1")
    assert not r.feasible and r.margin == -1.0
    assert "famA" in r.note and "famB" in r.note and "ka" in r.note
    assert not ts.all_feasible
