"""library.discrete.zoh_filter: exact zero-order-hold residual filters for casadi models."""

import casadi as ca
import numpy as np
import pytest
from scipy.signal import cont2discrete

from wcopt.errors import ModelError
from wcopt.library.discrete import zoh_filter


def test_a_first_order_filter_has_the_closed_form():
    a, T = 3.0, 0.02
    f = zoh_filter([[-a]], [[a, -a]], [[1.0]], [[0.0, 0.0]], T)
    assert f.Ad[0, 0] == pytest.approx(np.exp(-a * T), rel=1e-14)
    np.testing.assert_allclose(f.Bd, [[1 - np.exp(-a * T), -(1 - np.exp(-a * T))]], rtol=1e-13)


def test_a_resonant_filter_matches_scipy_and_its_casadi_expressions_evaluate_so():
    A = np.array([[0.0, 1.0], [-25.0, -2.0]])
    B = np.array([[0.0], [25.0]])
    C, D = np.array([[1.0, 0.0], [0.0, 0.1]]), np.array([[0.0], [1.0]])
    f = zoh_filter(A, B, C, D, 0.01)
    Ad, Bd, *_ = cont2discrete((A, B, C, D), 0.01, method="zoh")
    np.testing.assert_allclose(f.Ad, Ad, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(f.Bd, Bd, rtol=1e-12, atol=1e-15)
    x, v = ca.SX.sym("x", 2), ca.SX.sym("v", 1)
    step = ca.Function("step", [x, v], [f.x_next(x, v), f.r(x, v)])
    xn, r = (np.array(o).ravel() for o in step([0.3, -0.2], [1.5]))
    np.testing.assert_allclose(xn, Ad @ [0.3, -0.2] + Bd @ [1.5], rtol=1e-12)
    np.testing.assert_allclose(r, C @ [0.3, -0.2] + D @ [1.5], rtol=1e-12)
    xs = np.array(ca.evalf(f.steady_state(ca.DM([2.0])))).ravel()
    np.testing.assert_allclose(xs, Ad @ xs + Bd @ [2.0], rtol=1e-12, atol=1e-12)     # a fixed point of x_next
    np.testing.assert_allclose(xs, [2.0, 0.0], rtol=1e-12, atol=1e-12)    # DC gain of 25/(s^2 + 2s + 25): 1


def test_symbolic_output_matrices_stay_expressions():
    k = ca.SX.sym("k")
    f = zoh_filter([[-1.0]], [[1.0]], ca.SX(1, 1) + k, ca.SX(1, 1), 0.1)
    x, v = ca.SX.sym("x"), ca.SX.sym("v")
    assert float(ca.Function("r", [x, v, k], [f.r(x, v)])(2.0, 0.0, 3.0)) == pytest.approx(6.0)


@pytest.mark.parametrize("A, B, words", [([[1.0]], [[1.0]], "not stable"),
                                         ([[0.0]], [[1.0]], "not stable"),
                                         (ca.SX.sym("a", 1, 1), [[1.0]], "must be numbers"),
                                         ([[-1.0, 0.0]], [[1.0]], "need (n, n)")])
def test_what_cannot_be_a_filter_is_one_line(A, B, words):
    with pytest.raises(ModelError, match="zoh_filter") as exc:
        zoh_filter(A, B, [[1.0]], [[0.0]], 0.01)
    assert words in str(exc.value) and "\n" not in str(exc.value)
