"""wcopt.search: the typed row of the store (Evaluation), the worst over seeds, restarts as typed results."""

import math
import types

import numpy as np
import pytest

from wcopt.scenarios import Side, Subproblem
from wcopt.search import (Evaluation, Settings, SubproblemResult, Worst, decoded, objective_value, solve,
                          stored_lookup, worst_of)
from wcopt.store import EvaluationStore


def _batch(n=2):
    """A BatchOutput-shaped object of n scenarios and 3 residuals."""
    k = np.arange(n * 3, dtype=float).reshape(n, 3)
    return types.SimpleNamespace(sup=k + 0.5, sup_time_s=k * 0.1, window_min=np.where(k > 2, k, np.nan),
                                 window_min_time_s=np.where(k > 2, k * 0.2, np.nan),
                                 stall_count=np.array([0, 7][:n]))


def test_an_evaluation_has_batchoutputs_names_and_the_stores_keys():
    e = Evaluation.of(_batch(), 1)
    assert e.sup == (3.5, 4.5, 5.5) and e.sup_time_s[2] == 5 * 0.1 and e.window_min == (3.0, 4.0, 5.0)
    assert e.stall_count == 7 and all(type(v) is float for v in e.sup + e.window_min_time_s)
    d = e.to_dict()
    assert list(d) == ["sup", "sup_t", "wmin", "wmin_t", "stall"]      # what stores have always held
    assert Evaluation.from_dict(d) == e and Evaluation.from_dict({k: v for k, v in d.items() if k != "stall"}) \
        == Evaluation(e.sup, e.sup_time_s, e.window_min, e.window_min_time_s, 0)
    with pytest.raises(AttributeError):
        e.sup = ()                                                        # frozen


def test_the_store_keeps_an_evaluation_bit_for_bit(tmp_path):
    e = Evaluation.of(_batch(), 0)         # nan window minima
    with EvaluationStore.open(tmp_path / "store.sqlite", "ab" * 32) as store:
        store.record("fam", [0.25], e, 3, 0.0)
        store.record_many([("fam", [0.5], e, 4, 0.0)])
        got = store.lookup("fam", [0.25], 3)
        assert list(got) == list(e.to_dict()) and Evaluation.from_dict(got).sup == e.sup
        (r1, r2) = decoded(store.evaluations("fam"))
        assert r1.values.sup == e.sup and math.isnan(r1.values.window_min[0]) and r2.seed == 4
        assert stored_lookup(store)("fam", [0.5], 4).sup_time_s == e.sup_time_s
        assert stored_lookup(store)("fam", [0.5], 5) is None


def test_worst_and_objective_by_side():
    rows = [Evaluation((1.0, 2.0), (0.0, 0.0), (0.5, math.nan), (1.0, math.nan)),
            Evaluation((3.0, 1.0), (0.0, 0.0), (0.25, math.nan), (1.0, math.nan))]
    w = worst_of(rows)
    assert w == Worst((3.0, 2.0), (0.25, w.window_min[1])) and math.isnan(w.window_min[1])
    assert objective_value(w, Subproblem("f/r1:false", 0, 0, Side.FALSE)) == -3.0
    assert objective_value(w, Subproblem("f/r1:detect", 0, 0, Side.DETECT)) == 0.25
    assert objective_value(w, Subproblem("f/r2:detect", 0, 1, Side.DETECT)) == math.inf    # no window
    assert objective_value(w, Subproblem("f/r1:false", 0, 0, "false")) == -3.0             # its text works too


def test_side_is_its_text():
    assert Side.FALSE == "false" and {"detect": 1}[Side.DETECT] == 1 and f"{Side.DETECT}" == "detect"
    assert [Side.of_entry(e) for e in (0, 1, -1)] == [Side.FALSE, Side.DETECT, None]
    assert (Side.FALSE.entry, Side.DETECT.entry, Side.FALSE.symbol) == (0, 1, "J^f")


def test_a_subproblem_without_variables_is_one_exact_evaluation():
    fam = types.SimpleNamespace(variables=())
    cfg = Settings(budget=10, restarts=2, max_restarts=4, tolerance=1e-3, polish=False, seeds=(0,), confirm=False)
    ev = lambda sub, X: [Worst((2.5,), (math.nan,))] * len(X)        # noqa: E731
    res = solve(Subproblem("f/r1:false", 0, 0, Side.FALSE), fam, ev, types.SimpleNamespace(method="direct-l"), cfg)
    assert isinstance(res, SubproblemResult)
    assert (res.fun, res.x, res.nfev, res.seed, res.method, res.history) == (-2.5, (), 1, 0, "direct-l", ())
    assert [(r.seed, r.method, r.fun, r.nfev) for r in res.runs] == [(0, "direct-l", -2.5, 1), (0, "exact", -2.5, 1)]
    assert res.spread == 0.0 and res.converged
    assert SubproblemResult.from_dict(res.to_dict()) == res


def test_restarts_keep_the_best_optimize_result():
    fam = types.SimpleNamespace(variables=(("a", 0.0, 1.0, 1.0),))
    cfg = Settings(budget=20, restarts=2, max_restarts=2, tolerance=1e-3, polish=False, seeds=(0,), confirm=False)
    ev = lambda sub, X: [Worst(((x[0] - 0.3) ** 2,), (0.0,)) for x in X]    # noqa: E731  J^f: maximize
    res = solve(Subproblem("f/r1:false", 0, 0, Side.FALSE), fam, ev, types.SimpleNamespace(method="direct-l"), cfg)
    best = min(res.runs, key=lambda r: r.fun)
    assert res.fun == best.fun and res.seed == best.seed and res.method == best.method and res.nfev == best.nfev
    assert res.history == best.history and len(res.x) == 1 and abs(res.fun + 0.49) < 1e-2


# ------------------------------------------------------------------ lock-step searches
class _Recorder:
    """An evaluator that records each batch; a point's value is the sum of its coordinates."""

    def __init__(self, fail_at=None):
        self.batches, self.fail_at = [], fail_at

    def many(self, requests):
        self.batches.append([(sub, X.copy()) for sub, X in requests])
        if self.fail_at is not None and len(self.batches) == self.fail_at:
            raise RuntimeError("diverged")
        return [[float(np.sum(x)) for x in X] for _, X in requests]


def _walker(name, steps, width):
    """A search asking for `steps` batches of `width` points, each batch chosen from the last answer."""
    def search(ev):
        x, seen = np.zeros(2), []
        for _ in range(steps):
            values = ev(name, np.array([x + i for i in range(width)]))
            seen.append(values)
            x = x + min(values)
        return name, seen
    return search


def test_lock_step_searches_each_follow_their_own_path_in_one_batch_per_round():
    from wcopt.search import lock_step
    alone = [_walker(n, s, w)(_Solo()) for n, s, w in (("a", 3, 2), ("b", 1, 3), ("c", 4, 1))]
    rec, done = _Recorder(), []
    got = lock_step(rec, [_walker(n, s, w) for n, s, w in (("a", 3, 2), ("b", 1, 3), ("c", 4, 1))],
                    lambda i, r: done.append(i))
    assert got == alone                                   # the same path as alone, whatever runs beside it
    assert [[sub for sub, _ in b] for b in rec.batches] == [["a", "b", "c"], ["a", "c"], ["a", "c"], ["c"]]
    assert done == [1, 0, 2]                              # b ends after round 1, a after round 3, c last


class _Solo:
    def __call__(self, sub, X):
        return [float(np.sum(x)) for x in X]


def test_an_error_in_one_search_stops_them_all_and_is_raised():
    from wcopt.search import lock_step

    def broken(ev):
        ev("x", np.zeros((1, 2)))
        raise ValueError("bad bounds")
    with pytest.raises(ValueError, match="bad bounds"):
        lock_step(_Recorder(), [_walker("a", 50, 2), broken, _walker("c", 50, 1)])
    with pytest.raises(RuntimeError, match="diverged"):
        lock_step(_Recorder(fail_at=2), [_walker("a", 50, 2), _walker("c", 50, 1)])
    import threading
    assert not [t for t in threading.enumerate() if t.name.startswith("wcopt-search-")]     # none left behind


def test_families_are_grouped_to_fill_a_block_in_order():
    from wcopt.search import family_groups
    tasks = [("a", 7), ("b", 7), ("c", 3), ("d", 7), ("e", 1)]
    groups = family_groups(tasks, lambda t: t[1], 2, lanes=30)
    assert groups == [[("a", 7), ("b", 7), ("c", 3)], [("d", 7), ("e", 1)]]     # 34 >= 30, then the rest
    assert family_groups([], lambda t: 1, 2) == []
    assert [len(g) for g in family_groups(tasks, lambda t: t[1], 2, lanes=1)] == [1] * 5
