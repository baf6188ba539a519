import math

import numpy as np
import pytest
from scipy.integrate import quad

from wcopt.errors import SpecError
from wcopt.evaluate import decide, evaluate, isolate, match_columns, narendra

S_BAR = np.array([[1, 1, 0, 1], [1, 0, 1, 1], [1, 1, 0, 0], [1, 0, 1, 0], [1, 1, 1, 0], [0, 1, 1, 0], [0, 0, -1, 1]])
FAULTS = ["fs1", "fs2", "fs3", "fa"]


@pytest.mark.parametrize("alpha,beta,gamma,T", [(0.2, 0.2, 0.2, 0.01), (1.0, 0.5, 3.0, 0.05), (0.0, 1.0, 0.01, 0.1)])
def test_narendra_constant_residual_closed_form(alpha, beta, gamma, T):
    """|r| = c held: theta(kT) = alpha c + beta c (1 - exp(-gamma k T)) / gamma exactly."""
    c, n = 2.5, 400
    th = narendra(np.full((1, n), -c), alpha, beta, gamma, T)[0]
    k = np.arange(n)
    expected = alpha * c + beta * c * (1 - np.exp(-gamma * k * T)) / gamma
    np.testing.assert_allclose(th, expected, rtol=1e-12, atol=1e-14)


def test_narendra_dc_gain_and_paper_steady_state():
    th = narendra(np.ones((1, 20001)), 0.2, 0.2, 0.2, 0.01)[0]
    assert th[-1] == pytest.approx(1.2, rel=1e-8)          # (alpha + beta/gamma) |r|
    # 10 s after a step theta reaches only ~88 % of its final value (paper-notes.md)
    assert th[1000] / 1.2 == pytest.approx((0.2 + 1 - math.exp(-2)) / 1.2, rel=1e-9)


def test_narendra_against_quadrature_of_held_signal():
    """Independent check: integrate exp(-gamma (t - tau)) |r(tau)| with r held, by scipy.quad."""
    T, gamma, alpha, beta = 0.1, 0.7, 0.3, 0.9
    r = np.sin(np.arange(60) * 0.37) * 3
    th = narendra(r, alpha, beta, gamma, T)
    for k in (1, 17, 59):
        t = k * T
        integral = sum(quad(lambda tau: math.exp(-gamma * (t - tau)) * abs(r[i]), i * T, (i + 1) * T)[0]
                       for i in range(k))
        assert th[k] == pytest.approx(alpha * abs(r[k]) + beta * integral, rel=1e-10)


def test_narendra_rejects_bad_weights():
    with pytest.raises(SpecError, match="gamma"):
        narendra([1.0], 0.2, 0.2, 0.0, 0.01)
    with pytest.raises(SpecError, match="alpha"):
        narendra([1.0], -1.0, 0.2, 0.2, 0.01)


def test_decide_fires_at_equality():
    sig = decide(np.array([[0.5, 0.49], [1.0, 2.0]]), [0.5, 2.0])
    assert sig.tolist() == [[True, False], [False, True]]


def test_match_columns_treats_minus_one_as_dont_care():
    # fs3 column of S-bar is [0,1,0,1,1,1,-1]: matched with r7 fired or not
    base = [0, 1, 0, 1, 1, 1]
    assert match_columns(base + [0], S_BAR) == [2]
    assert match_columns(base + [1], S_BAR) == [2]
    # fs1 and fa differ in r3..r5 and r7
    assert match_columns([1, 1, 1, 1, 1, 0, 0], S_BAR) == [0]
    assert match_columns([1, 1, 0, 0, 0, 0, 1], S_BAR) == [3]


def test_isolate_none_and_unknown():
    assert isolate([0] * 7, S_BAR, FAULTS) == "none"
    assert isolate([1, 0, 0, 0, 0, 0, 0], S_BAR, FAULTS) == "unknown"   # partial firing
    assert isolate([1, 1, 1, 1, 1, 0, 0], S_BAR, FAULTS) == "fs1"


def test_evaluate_reports_detection_time():
    t = np.arange(0, 10.0001, 0.01)
    r = np.zeros((7, t.size))
    r[[0, 1, 2, 3, 4], :] = np.where(t >= 5.0, 5.0, 0.0)   # fs1-like signature
    ev = evaluate(r, t, 0.2, 0.2, 0.2, [0.5] * 6 + [5.0], S_BAR, [f"r{j}" for j in range(1, 8)], FAULTS)
    assert ev.fired == ("r1", "r2", "r3", "r4", "r5")
    assert ev.isolated == "fs1"
    assert ev.detection_time_s == pytest.approx(5.0)          # alpha * 5 = 1 >= 0.5 at once
    assert math.isnan(ev.first_fire_s[5])
    assert ev.to_dict()["first_fire_s"][5] is None
