"""wcopt.evidence and the restarts of wcopt.search: when a bound may say "converged"."""

import math

import numpy as np
import pytest

from wcopt.evidence import BoundEvidence, BoundValidation, Convergence, NoiseCoverage, convergence
from wcopt.scenarios import Family, Subproblem
from wcopt.search import Run, Settings, SubproblemResult, Worst, restart_plan, solve, spread


def _result(value: float, *runs: float, side: str = "false", tol: float = 0.02) -> SubproblemResult:
    sign = -1.0 if side == "false" else 1.0     # J^f subproblems minimize -sup theta
    funs = [sign * v for v in (runs or (value,))]
    return SubproblemResult(sign * value, (), 10, 0, "direct-l", (),
                            tuple(Run(k, "m", f, 10) for k, f in enumerate(funs)), tol)


def test_spread_is_the_relative_gap_of_the_best_two():
    assert spread([-1.0, -0.99, -0.5]) == pytest.approx(0.01)
    assert spread([2.0, 2.0]) == 0.0 and spread([math.inf, math.inf]) == 0.0
    assert math.isnan(spread([1.0])) and spread([1.0, math.inf]) == math.inf
    assert spread([0.0, 1e-13]) == 0.0          # both at zero


def test_a_bound_is_converged_only_if_nothing_could_still_reach_it():
    # defining subproblem: restarts agree within 2 %; the other is far below even with its spread
    ok = convergence({"a": _result(1.0, 1.0, 0.995), "b": _result(0.5, 0.5, 0.3)}, "false")
    assert ok.converged and ok.defining == "a" and ok.spread == pytest.approx(0.005) and ok.reason == ""
    assert ok.evaluations == 40 and ok.subproblems == 2 and ok.restarts == 2
    # the same other subproblem, but its restarts disagree so much it could pass the bound
    bad = convergence({"a": _result(1.0, 1.0, 0.995), "b": _result(0.8, 0.8, 0.4)}, "false")
    assert not bad.converged and "b:" in bad.reason and "could reach the bound" in bad.reason
    # the defining subproblem itself disagrees
    worse = convergence({"a": _result(1.0, 1.0, 0.9)}, "false")
    assert not worse.converged and "differ by 10 %" in worse.reason
    # one restart proves nothing
    assert "one restart only" in convergence({"a": _result(1.0)}, "false").reason


def test_detect_side_is_the_mirror_image():
    ok = convergence({"a": _result(1.0, 1.0, 1.001, side="detect"), "b": _result(3.0, 3.0, 2.0, side="detect")},
                     "detect")
    assert ok.converged and ok.defining == "a"
    bad = convergence({"a": _result(1.0, 1.0, 1.001, side="detect"), "b": _result(1.5, 1.5, 0.9, side="detect")},
                      "detect")
    assert not bad.converged and "b:" in bad.reason


def test_evidence_round_trips_and_keeps_strict_booleans():
    ev = BoundEvidence(Convergence(3, 100, "a", 2, None, 0.02, True, ""),
                       NoiseCoverage(2, 0.01, 1e-3, 688, 5, 0.5, "words"), 0.7, "proof",
                       BoundValidation(0.01, 0.99, 7, 3, 0.25, 0, 1))
    assert BoundEvidence.from_dict(ev.to_dict()) == ev
    assert list(ev.to_dict()["validation"]) == ["epsilon", "beta", "seed", "scenarios", "worst", "beyond_bound",
                                                "beyond_threshold"]       # the keys thresholds.yaml has held
    assert ev.validation["worst"] == 0.25 and ev.validation.get("statement") is None      # read as a dict, as before
    assert ev.bracket(0.5) == (0.5, 0.7, pytest.approx(0.2 / 0.7))
    d = ev.to_dict()
    d["convergence"]["converged"] = "false"
    with pytest.raises(ValueError, match="converged must be true or false"):
        BoundEvidence.from_dict(d)


def test_restart_plan_changes_method_and_grows_the_budget():
    assert [restart_plan("direct-l", 60, k) for k in range(4)] == [("direct-l", 60), ("crs2", 60), ("crs2", 120),
                                                                  ("crs2", 240)]
    assert restart_plan("differential_evolution", 30, 1) == ("differential_evolution", 30)


class _Evaluator:
    """A stand-in for wcopt.search.Evaluator on a known function of one variable."""

    def __init__(self, f):
        self.f, self.n = f, 0

    def __call__(self, sub, X):
        self.n += len(X)
        return [Worst((float(self.f(x[0])),), (0.0,)) for x in np.atleast_2d(X)]


def test_solve_restarts_until_two_agree_or_the_cap():
    fam = Family("f", -1, (), (("x", 0.0, 1.0, 1.0),), "", (1.0, 2.0))
    sub = Subproblem("f/r1:false", 0, 0, "false")
    opt = type("O", (), {"method": "direct-l"})()
    smooth = solve(sub, fam, _Evaluator(lambda x: 1 - (x - 0.3) ** 2), opt,
                   Settings(30, 1, 5, 1e-3, True, (1,), False))
    assert smooth.converged and 2 <= len(smooth.runs) < 5 and smooth.value == pytest.approx(1.0, abs=1e-6)
    # a needle DIRECT-L and CRS2 find at random: the restarts disagree, the cap stops them
    needle = solve(sub, fam, _Evaluator(lambda x: 1.0 if abs(x - 0.123456) < 1e-9 else x * 0.1), opt,
                   Settings(20, 2, 3, 1e-6, False, (1,), False))
    assert len(needle.runs) == 3 and [r.nfev for r in needle.runs] == [20, 20, 40]
    assert needle.evaluations == 80
