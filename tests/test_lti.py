import numpy as np
import pytest
import scipy.linalg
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


# --- minimal realizations against the exact transfer matrix (issue 20, item 3) ---

def _rel_error(sys, reference, ws):
    """Largest ||H(jw) - H_ref(jw)||_2 / ||H_ref(jw)||_2 over the frequencies ws [rad/s]."""
    worst = 0.0
    for w in ws:
        H = freq_response(sys, w)
        Href = reference(w)
        worst = max(worst, np.linalg.norm(H - Href, 2) / np.linalg.norm(Href, 2))
    return worst


def _exact(G):
    f = sp.lambdify(s, G, "numpy")
    return lambda w: np.array(f(1j * w), dtype=complex)


def _slow_pole_bank():
    """A DC-motor-like bank: a -1.1/s pole among -30..-2000/s ones, gains from 1e-3 to 3e4 (units mA vs A)."""
    R = sp.Rational
    p_slow, p_fast = R(11, 10), R(2000)
    G = R(1, 20) * p_slow * p_fast / ((s + p_slow) * (s + p_fast))
    Gi = R(3, 1000) * p_fast / (s + p_fast)
    h1, h2, h3 = R(50) / (s + 50), R(400) / (s + 400), R(30) / (s + 30)
    return sp.Matrix([[h1, 0, -h1 * G],
                      [0, h2 / 1000, -h2 * Gi],
                      [1000 * h3, -h3 * G / Gi, 0]]).applyfunc(lambda e: sp.cancel(sp.together(e)))


def test_minimal_realization_keeps_a_slow_pole_among_fast_ones():
    """The Krylov version kept 2 of these 6 states (relative error 1.0); every pole must stay."""
    Q = _slow_pole_bank()
    full = tf_to_ss(Q, minimal=False)
    m = minimal_realization(full)
    # McMillan degree by hand: -50, -2000, -400, -30 once each; -1.1 in entries (0, 2) and (2, 1): rank-2 residue
    assert m.n_states == 6
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(m.A).real), [-2000, -400, -50, -30, -1.1, -1.1], rtol=1e-9)
    ws = np.concatenate([[0.0], 10 ** np.random.default_rng(20).uniform(-2, 4, 30)])
    assert _rel_error(m, _exact(Q), ws) < 1e-8
    assert tf_to_ss(Q).n_states == 6


def test_minimal_realization_of_the_valve_bank_at_a_fast_filter():
    """valve.py at a=50, g=1, k=4: the Krylov version dropped the -1/s pole (H wrong by 100 %)."""
    a, g, k = sp.Integer(50), sp.Integer(1), sp.Integer(4)
    h, G = a / (s + a), g / (s + g)
    Q = sp.Matrix([[k * h, -h, 0], [h, 0, -h * G], [0, h / k, -h * G]])
    m = tf_to_ss(Q)
    assert m.n_states == 3
    ws = np.concatenate([[0.0], 10 ** np.random.default_rng(3).uniform(-2, 3, 20)])
    assert _rel_error(m, _exact(Q), ws) < 1e-8


def _random_nonminimal(rng, n_max=12):
    """A stable system of at most n_max states in a Kalman form hidden by a similarity.

    States (co, c-no, nc-o, nc-no): a minimal part (A11, B1, C1) with poles from
    0.3 to 3000 /s, real and complex, repeated when there are inputs and outputs
    enough; then controllable-unobservable, uncontrollable-observable and
    uncontrollable-unobservable states that duplicate the real poles of the
    minimal part, with random couplings except between equal eigenvalues (a
    coupling there makes a Jordan chain, whose order is decided to sqrt(eps)
    only). The similarity is a random rotation times a diagonal scaling over
    1e-3..1e3 (states badly scaled). Returns the system, the minimal part and
    its poles.
    """
    m, p = int(rng.integers(1, 4)), int(rng.integers(1, 4))
    while True:
        poles = []
        n_co = int(rng.integers(1, 9))
        while sum(2 if isinstance(q, complex) else 1 for q in poles) < n_co:
            mag = 10 ** rng.uniform(-0.5, 3.5)
            if poles and min(m, p) > 1 and rng.random() < 0.15:
                poles.append(poles[-1])
            elif rng.random() < 0.3:
                th = rng.uniform(0.2, 1.3)
                poles.append(complex(-mag * np.cos(th), mag * np.sin(th)))
            else:
                poles.append(-mag)
        blocks = [np.array([[q.real, q.imag], [-q.imag, q.real]]) if isinstance(q, complex) else np.array([[q]])
                  for q in poles]
        A11 = scipy.linalg.block_diag(*blocks)
        n_co = A11.shape[0]
        if n_co >= n_max:
            continue
        B1, C1 = rng.standard_normal((n_co, m)), rng.standard_normal((p, n_co))
        lam = np.concatenate([[q, np.conj(q)] if isinstance(q, complex) else [q] for q in poles]).astype(complex)
        pbh = [min(np.linalg.svd(np.hstack([A11 - l * np.eye(n_co), B1]), compute_uv=False)[-1],
                   np.linalg.svd(np.vstack([A11 - l * np.eye(n_co), C1]), compute_uv=False)[-1]) for l in lam]
        if min(pbh) > 1e-6:
            break
    n2, n3, n4 = rng.multinomial(int(rng.integers(1, n_max - n_co + 1)), [1 / 3] * 3)
    real = [q for q in poles if not isinstance(q, complex)] or [-1.0]
    dup = [rng.choice(real, k) for k in (n2, n3, n4)]
    Z, Rn = np.zeros, rng.standard_normal
    A = np.block([[A11, Z((n_co, n2)), Rn((n_co, n3)), Z((n_co, n4))],
                  [Rn((n2, n_co)), np.diag(dup[0]), Rn((n2, n3)), Rn((n2, n4))],
                  [Z((n3, n_co)), Z((n3, n2)), np.diag(dup[1]), Z((n3, n4))],
                  [Z((n4, n_co)), Z((n4, n2)), Rn((n4, n3)), np.diag(dup[2])]])
    ev = np.concatenate([np.diag(A11), *dup])
    close = np.abs(ev[:, None] - ev[None, :]) <= 1e-2 * np.abs(ev[:, None])
    close[:n_co, :n_co] = False
    np.fill_diagonal(close, False)
    A[close] = 0.0
    B = np.vstack([B1, Rn((n2, m)), Z((n3 + n4, m))])
    C = np.hstack([C1, Z((p, n2)), Rn((p, n3)), Z((p, n4))])
    D = Rn((p, m))
    n = A.shape[0]
    U, _ = np.linalg.qr(Rn((n, n)))
    dv = 10 ** rng.uniform(-3, 3, n)
    T, Ti = U * dv, (U / dv).T        # T = U diag(dv), Ti = diag(1/dv) U^T
    return StateSpace(Ti @ A @ T, Ti @ B, C @ T, D), StateSpace(A11, B1, C1, D), lam


@pytest.mark.parametrize("seed", range(4))
def test_minimal_realization_of_random_nonminimal_systems(seed):
    rng = np.random.default_rng(1000 + seed)
    for _ in range(25):
        full, true, lam = _random_nonminimal(rng)
        m = minimal_realization(full)
        assert m.n_states == true.n_states, (full.n_states, true.n_states, m.n_states)
        ws = np.concatenate([[0.0], 10 ** rng.uniform(-2, 4.5, 12)])
        assert _rel_error(m, lambda w: freq_response(true, w), ws) < 1e-8
        got = list(np.linalg.eigvals(m.A))
        for l in lam:                      # each true pole matched once, relative 1e-7
            j = int(np.argmin([abs(g - l) for g in got]))
            assert abs(got.pop(j) - l) <= 1e-7 * abs(l)


def test_minimal_realization_edge_cases():
    # an integrator and an uncontrollable integrator; no input; no state
    sys = StateSpace([[0.0, 0.0], [0.0, 0.0]], [[1.0], [0.0]], [[1.0, 1.0]], [[0.0]])
    m = minimal_realization(sys)
    assert m.n_states == 1 and abs(freq_response(m, 2.0)[0, 0] - 1 / 2j) < 1e-12
    assert minimal_realization(StateSpace(-np.eye(2), np.zeros((2, 0)), np.ones((1, 2)), np.zeros((1, 0)))).n_states == 0
    empty = StateSpace(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[2.0]])
    assert minimal_realization(empty).n_states == 0
    unstable = StateSpace([[1.0, 0.0], [0.0, -300.0]], [[1.0], [1.0]], [[1.0, 0.0]], [[0.0]])
    assert minimal_realization(unstable).n_states == 1
