"""The front's pieces (wcopt.tuning.front): the Pareto mask against brute force, the choice of points to verify."""

import math

import numpy as np

from wcopt.tuning.front import pareto_mask, select


def _dominated(m, t, i):
    return any(m[k] >= m[i] and t[k] <= t[i] and (m[k] > m[i] or t[k] < t[i]) for k in range(len(m)))


def test_pareto_mask_equals_brute_force_with_ties():
    rng = np.random.default_rng(7)
    for _ in range(30):
        m = np.round(rng.uniform(-1, 1, 25), 1)
        t = np.round(rng.uniform(0, 2, 25), 1)
        want = [not _dominated(m, t, i) for i in range(25)]
        assert pareto_mask(m, t).tolist() == want


def test_select_takes_distinct_points_front_first():
    X = np.array([[0.2, 0.2, 0.2, 1.0], [0.2, 0.3, 0.2, 1.0], [0.2, 0.3, 0.2, 1.0], [0.2, 0.5, 0.2, 1.0],
                  [0.2, 0.9, 0.2, 1.0]])
    F = np.array([[-0.5, 1.0], [-0.6, 1.2], [-0.6, 1.2], [-0.4, 0.5], [-0.1, 2.0]])     # row 4 is dominated by 3
    picks = select(X, F, 3)
    assert len(picks) == 3 and len({tuple(X[i]) for i in picks}) == 3
    assert 4 not in picks
    assert select(X, F, 10) == sorted(set(select(X, F, 10)), key=select(X, F, 10).index)
    assert len(select(X, F, 10)) == 4        # 5 rows, one repeated


def _point(i, margin, time_s):
    from wcopt.tuning.front import TuningPoint
    return TuningPoint(i, (0.2, 0.2, 0.2, 1.0), math.nan, math.nan, margin, time_s, (margin,), (time_s,), (time_s,),
                       f"points/p{i:02d}", 10, 1.0)


def test_a_better_but_still_negative_margin_is_said_so_not_called_no_improvement():
    from wcopt.tuning.front import TuningResult
    from wcopt.tuning.tune import _chosen
    pts = (_point(0, -592.7, 0.28), _point(1, -1921.2, 0.14), _point(2, -382.5, 0.22), _point(3, -267.1, 0.45))
    assert _chosen(pts) is None                  # no positive margin: nothing to ship as tuned.yaml
    words = TuningResult("c", ("r1",), ("f",), {}, "detection_time", pts, None, {}, 0, 0.0).words()
    assert "none chosen: no verified point reaches a positive smallest normalized margin" in words
    assert "the best, p02" in words and "from -592.7 to -382.5" in words
    assert "improves the smallest margin without" not in words
