import numpy as np
import pytest
import sympy as sp

from wcopt.errors import ModelError
from wcopt.lti import (StateSpace, dc_gain, is_identically_zero, markov_parameters, minimal_realization,
                       rational, s, ss_to_tf, tf_to_ss)


def freq_response(sys, w):
    return sys.C @ np.linalg.solve(1j * w * np.eye(sys.n_states) - sys.A, sys.B) + sys.D


def test_rational_keeps_decimal_meaning():
    assert rational(1.3) == sp.Rational(13, 10)
    assert rational(7.5) == sp.Rational(15, 2)
    assert rational(2) == 2
    with pytest.raises(ModelError):
        rational(float("nan"))


def test_statespace_validates_shapes_and_values():
    with pytest.raises(ModelError, match="B has 2 rows"):
        StateSpace([[-1.0]], [[1.0], [2.0]], [[1.0]], [[0.0]])
    with pytest.raises(ModelError, match="non-finite"):
        StateSpace([[np.inf]], [[1.0]], [[1.0]], [[0.0]])
    with pytest.raises(ModelError, match="D has shape"):
        StateSpace([[-1.0]], [[1.0]], [[1.0]], [[0.0, 1.0]])


def test_ss_to_tf_first_order_lag_closed_form():
    # x' = -k x + k u, y = x  ->  k/(s+k)
    sys = StateSpace([[-15.0]], [[15.0]], [[1.0]], [[0.0]])
    G = ss_to_tf(sys)
    assert sp.simplify(G[0, 0] - 15 / (s + 15)) == 0


def test_tf_to_ss_realizes_the_same_transfer():
    G = sp.Matrix([[5 / (s + 5), (2 * s + 1) / (s**2 + 3 * s + 2)], [0, 3]])
    sys = tf_to_ss(G)
    assert sys.n_states == 3  # McMillan degree: poles -5, -1, -2, each once
    for w in (0.0, 0.3, 2.0, 40.0):
        expected = np.array([[complex(e.subs(s, 1j * w)) for e in row] for row in G.tolist()])
        np.testing.assert_allclose(freq_response(sys, w), expected, rtol=1e-10, atol=1e-12)


def test_tf_to_ss_rejects_improper():
    with pytest.raises(ModelError, match="improper"):
        tf_to_ss(sp.Matrix([[s + 1]]))


def test_minimal_realization_removes_duplicate_modes():
    # two identical parallel lags feeding the same output: one state suffices
    sys = StateSpace(-2 * np.eye(2), [[1.0], [1.0]], [[1.0, 1.0]], [[0.0]])
    m = minimal_realization(sys)
    assert m.n_states == 1
    np.testing.assert_allclose(dc_gain(m), [[1.0]])


def test_markov_parameters_and_zero_test():
    sys = StateSpace([[-1.0, 0.0], [0.0, -3.0]], [[1.0], [0.0]], [[0.0, 1.0]], [[0.0]])  # unobservable path
    assert np.allclose(markov_parameters(sys), 0.0)
    assert is_identically_zero(1 / (s + 1) - 2 / (2 * s + 2))
    assert not is_identically_zero(s / (s + 1))
