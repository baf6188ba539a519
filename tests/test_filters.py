import numpy as np
import pytest
import sympy as sp

from wcopt.filters import FilterBank, connect, first_order_form, internal_form
from wcopt.lti import StateSpace, dc_gain, s


def corrected_eq15(a, kp, ka, kf):
    """Eq. (15) with the three entries that paper-notes.md corrects, derived by hand from eq. (14)."""
    k = kp * ka
    B = np.array([
        [0, -(a / kf) * (1 - a / k), 0, a],      # printed with + sign
        [0, 0, -a * (1 - a / k), a],             # printed with + sign
        [kf * a, -a, 0, 0],
        [a, 0, -a, 0],
        [-a, 2 * a / kf, -a, 0],
        [0, a, -kf * a, 0],                      # printed -kf (factor a missing)
        [k * a, 0, -a**2, -k * a],
    ])
    D = np.zeros((7, 4))
    D[0, 1] = -a / (kf * k)
    D[1, 2] = -a / k
    D[6, 2] = a
    return B, D


def printed_eq15(a, kp, ka, kf):
    k = kp * ka
    B, D = corrected_eq15(a, kp, ka, kf)
    B = B.copy()
    B[0, 1] = (a / kf) * (1 - a / k)
    B[1, 2] = a * (1 - a / k)
    B[5, 2] = -kf
    return B, D


@pytest.mark.parametrize("params", [dict(a=5.0, kp=2.0, ka=7.5, kf=1.3), dict(a=3.0, kp=1.5, ka=9.0, kf=1.1)])
def test_first_order_form_matches_hand_derived_eq15(paper_module, params):
    bank = paper_module.filter_bank(**params)
    B, D = corrected_eq15(**params)
    assert bank.realization == "first_order"
    np.testing.assert_allclose(bank.ss.A, -params["a"] * np.eye(7))
    np.testing.assert_allclose(bank.ss.C, np.eye(7))
    np.testing.assert_allclose(bank.ss.B, B, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(bank.ss.D, D, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("params", [dict(a=5.0, kp=2.0, ka=7.5, kf=1.3), dict(a=0.7, kp=3.0, ka=4.0, kf=2.0)])
def test_u_to_r_is_identically_zero(paper_module, params):
    plant, bank = paper_module.plant(**params), paper_module.filter_bank(**params)
    R = internal_form(plant, bank)
    assert R.R["u"] == sp.zeros(7, 1)
    # numerically too, through the connected state space
    y_cols, u_cols = bank.check_against(plant)
    sys = connect(plant.ss, bank.ss, y_cols, u_cols, plant.indices("u")).select(outputs=range(7), inputs=[0])
    for w in (0.0, 1.0, 30.0):
        H = sys.C @ np.linalg.solve(1j * w * np.eye(sys.n_states) - sys.A, sys.B) + sys.D
        assert np.abs(H).max() < 1e-12


def test_printed_eq15_does_not_decouple_u(paper_model):
    """With the printed B, r1, r2 and r6 respond to u at DC (paper-notes.md)."""
    plant = paper_model.plant()
    B, D = printed_eq15(5.0, 2.0, 7.5, 1.3)
    printed = StateSpace(-5.0 * np.eye(7), B, np.eye(7), D)
    sys = connect(plant.ss, printed, [0, 1, 2], [3], plant.indices("u")).select(outputs=range(7), inputs=[0])
    dc = np.abs(dc_gain(sys)[:, 0])
    assert set(np.flatnonzero(dc > 1e-9)) == {0, 1, 5}


def test_minimal_realization_has_mcmillan_degree_three(paper_model):
    bank = paper_model.filter_bank()
    m = bank.minimal()
    assert m.n_states == 3
    for w in (0.0, 0.5, 7.0):
        H1 = bank.ss.C @ np.linalg.solve(1j * w * np.eye(7) - bank.ss.A, bank.ss.B) + bank.ss.D
        H2 = m.C @ np.linalg.solve(1j * w * np.eye(3) - m.A, m.B) + m.D
        np.testing.assert_allclose(H1, H2, atol=1e-10)


def test_internal_form_fault_columns_by_hand(paper_model):
    R = internal_form(paper_model.plant(), paper_model.filter_bank()).Rf
    a, ka, kf = 5, sp.Rational(15, 2), sp.Rational(13, 10)
    h = a / (s + a)
    assert sp.simplify(R[0, 0] - h) == 0                  # fs1 -> r1
    assert sp.simplify(R[6, 3] - a * ka / (s + a)) == 0   # fa -> r7
    assert sp.simplify(R[6, 2] - a * s / (s + a)) == 0    # fs3 -> r7, transient only
    assert sp.simplify(R[2, 0] - kf * h) == 0             # fs1 -> r3


def test_first_order_form_rejects_two_poles():
    from wcopt.errors import ModelError
    with pytest.raises(ModelError, match="different poles"):
        first_order_form(sp.Matrix([[1 / (s + 1), 1 / (s + 2)]]))
    with pytest.raises(ModelError, match="unknown realization"):
        FilterBank.from_transfer(sp.Matrix([[1 / (s + 1)]]), ["r"], ["y"], realization="x")
