"""Tests of wcopt.signatures.

Expected matrices are derived by hand from the transfer functions (derivations
in the comments), not from the module's output. Independent checks of the
generators evaluate the internal form at exact rational points instead of
calling the module's own structure test.
"""

import json
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from wcopt.errors import ModelError
from wcopt.filters import FilterBank, connect, internal_form
from wcopt.lti import StateSpace, rational, s
from wcopt.model import LinearModel, load_linear_model as load_model
from wcopt.plant import Plant
from wcopt.signatures import (
    achievable_signatures,
    analyze,
    compare_with_reference,
    isolation_properties,
    select_designed,
    structure_matrix,
    structure_matrix_numeric,
)
from wcopt.model import import_model_file

from tests.conftest import ROOT

_PAPER = import_model_file(ROOT / "models" / "paper_linear.py")
PAPER_EQ12, PAPER_EQ13 = _PAPER.PAPER_EQ12, _PAPER.PAPER_EQ13

MODEL = Path(__file__).resolve().parents[1] / "models" / "paper_linear.py"

# S-bar of eq. (13), typed from the paper.
EQ13 = [
    [1, 1, 0, 1],
    [1, 0, 1, 1],
    [1, 1, 0, 0],
    [1, 0, 1, 0],
    [1, 1, 1, 0],
    [0, 1, 1, 0],
    [0, 0, -1, 1],
]

# M of eq. (12), typed from the paper.
EQ12 = [
    [1, 1, 1, 1],
    [-1, 0, 0, 1],
    [1, 1, 0, 1],
    [1, 0, 1, 1],
    [0, 1, 1, 0],
    [-1, 1, 1, 1],
    [0, -1, 0, 1],
    [0, 0, -1, 1],
    [0, -1, -1, 1],
    [1, 1, 0, 0],
    [1, 0, 1, 0],
    [1, 1, 1, 0],
]

# Hand derivation of the AFSM of the paper plant (loop on y1), k = kp ka, L = k/(s+k),
# c = [1, kf, 1]: G_f = [e1 - c L, e2, e3, c L/kp], G_u = c L.
# For each closed zero set Z: left nullspace N_Z, DC directions g_i, flats of rank < nu.
#   Z={}        N=I, g = [0,-kf,-1], e2, e3, c/kp; rank-2 flats {1,2,3},{1,4},{2,4},{3,4}
#   Z={fs1}     N=[[0,1,-kf],[k,0,s]], g2=[1,0] || g3=[-kf,0], g4=[0,ka]: flats {}, {2,3}, {4}
#   Z={fs2}     N=[e1;e3], g1=[0,-1] || g3=[0,1], g4: flats {}, {1,3}, {4}
#   Z={fs3}     N=[e1;e2], g1=[0,-kf] || g2=[0,1], g4: flats {}, {1,2}, {4}
#   Z={fa}      N ⊥ c (nu=2), g1=[kf,1], g2=[-1,0], g3=[0,-1] pairwise independent
#   Z={fs1,fs2} N=[k,0,s]: g3=0, g4=ka -> strongest [0,0,-1,1]
#   Z={fs1,fs3} N=[kf k,s,0]: g2=0 -> [0,-1,0,1];   Z={fs2,fs3} N=e1: g1=0 -> [-1,0,0,1]
#   Z={fs1,fa} [0,1,-kf]; Z={fs2,fa} [1,0,-1]; Z={fs3,fa} [kf,-1,0]: all g nonzero
#   every Z with 3 or 4 faults: empty nullspace.
STRONGEST = {
    (1, 1, 1, 1), (0, 1, 1, 1), (1, 0, 1, 1), (1, 1, 0, 1), (1, 1, 1, 0),
    (0, 0, -1, 1), (0, -1, 0, 1), (-1, 0, 0, 1), (0, 1, 1, 0), (1, 0, 1, 0), (1, 1, 0, 0),
}
WEAKER = {
    (-1, 1, 1, 1), (1, -1, 1, 1), (1, 1, -1, 1), (1, 1, 1, -1),
    (-1, -1, -1, 1), (-1, 1, 1, -1), (1, -1, 1, -1), (1, 1, -1, -1), (-1, -1, -1, -1),
    (0, -1, -1, 1), (0, 1, 1, -1), (0, -1, -1, -1),
    (-1, 0, -1, 1), (1, 0, 1, -1), (-1, 0, -1, -1),
    (-1, -1, 0, 1), (1, 1, 0, -1), (-1, -1, 0, -1),
    (-1, 1, 1, 0), (1, -1, 1, 0), (1, 1, -1, 0), (-1, -1, -1, 0),
    (0, 0, -1, -1), (0, -1, 0, -1), (-1, 0, 0, -1), (0, -1, -1, 0), (-1, 0, -1, 0), (-1, -1, 0, 0),
}

# Exact evaluation points for independent zero tests (no pole of any entry here).
POINTS = [sp.Rational(n, d) for n, d in [(7, 3), (11, 5), (13, 2), (17, 4), (1, 9), (23, 7), (5, 11), (31, 3)]]


def ternary(e):
    """Independent ternary classification: exact values at 8 points and at 0."""
    e = sp.sympify(e)
    if all(e.subs(s, x) == 0 for x in POINTS):
        return 0
    return 1 if sp.nsimplify(e.subs(s, 0)) != 0 else -1


def numeric_structure(plant, bank):
    y_cols, u_cols = bank.check_against(plant)
    full = connect(plant.ss, bank.ss, y_cols, u_cols, plant.indices("u"))
    return structure_matrix_numeric(full.select(outputs=range(bank.n_residuals), inputs=plant.indices("f")))


@pytest.fixture(scope="module")
def model():
    return load_model(str(MODEL))


@pytest.fixture(scope="module")
def plant(model):
    return model.plant()


@pytest.fixture(scope="module")
def afsm(plant):
    return achievable_signatures(plant)


def loop_on_x_plant(kp=2.0, ka=7.5, kf=1.3):
    """Eq. (7) taken literally: i_c = kp (u - x) + fa, so fs1 only enters y1."""
    kp_, ka_, kf_ = rational(kp), rational(ka), rational(kf)
    k = kp_ * ka_
    c = sp.Matrix([1, kf_, 1])
    G = sp.Matrix.hstack(c * k / (s + k), sp.eye(3), c * ka_ / (s + k))
    return Plant.from_transfer(G, inputs={"u": ["u"], "f": ["fs1", "fs2", "fs3", "fa"]},
                               outputs=["y1", "y2", "y3"])


def disturbance_plant():
    """y = [1,1,1]' u/(s+1) + [1,-1,0]' d/(s+2) + [f1, f2, f3]'."""
    G = sp.Matrix.hstack(sp.Matrix([1, 1, 1]) / (s + 1), sp.Matrix([1, -1, 0]) / (s + 2), sp.eye(3))
    return Plant.from_transfer(G, inputs={"u": ["u"], "d": ["d"], "f": ["f1", "f2", "f3"]},
                               outputs=["y1", "y2", "y3"])


# ----------------------------------------------------------------- structure matrices
def test_structure_matrix_of_paper_bank_is_eq13_exact_and_numeric(model, plant):
    bank = model.filter_bank()
    assert structure_matrix(internal_form(plant, bank)).tolist() == EQ13
    assert numeric_structure(plant, bank).tolist() == EQ13
    minimal = load_model(f"{MODEL}:build_minimal").filter_bank()   # 3-state realization
    assert numeric_structure(plant, minimal).tolist() == EQ13


def test_loop_closed_on_x_changes_fs1_entries_of_rows_1_2_7(model):
    # With y1 = x + fs1 only: row 1 = h y2-part -> fs1 decoupled (0); row 2 likewise;
    # row 7: k h y1 -> k h fs1, DC k != 0 (1). Other rows see fs1 as before.
    plant = loop_on_x_plant()
    bank = model.filter_bank()
    expected = [row[:] for row in EQ13]
    expected[0][0], expected[1][0], expected[6][0] = 0, 0, 1
    S = structure_matrix(internal_form(plant, bank))
    assert S.tolist() == expected
    assert numeric_structure(plant, bank).tolist() == expected
    changed = {(j, i) for j in range(7) for i in range(4) if S[j, i] != EQ13[j][i]}
    assert changed == {(0, 0), (1, 0), (6, 0)}


def test_structure_matrix_hand_entries():
    R = sp.Matrix([[1 / (s + 1), s / (s + 2), (s + 1) / (s + 1) - 1, 1 / s, 2 * s**2 / (s**2 + s + 1)]])
    assert structure_matrix(R).tolist() == [[1, -1, 0, 1, -1]]


def test_structure_matrix_numeric_hand_system():
    # Two decoupled first-order channels: r1 = f1/(s+1), r2 = s f2/(s+2) = f2 - 2 f2/(s+2).
    sys = StateSpace(np.diag([-1.0, -2.0]), np.array([[1.0, 0.0], [0.0, 1.0]]),
                     np.array([[1.0, 0.0], [0.0, -2.0]]), np.array([[0.0, 0.0], [0.0, 1.0]]))
    assert structure_matrix_numeric(sys).tolist() == [[1, 0], [0, -1]]


# ----------------------------------------------------------------- AFSM
def test_afsm_of_paper_plant_matches_hand_derivation(afsm):
    assert afsm.faults == ("fs1", "fs2", "fs3", "fa")
    assert not afsm.uncertified
    assert len(afsm.rows) == len(set(afsm.rows)) == 39
    assert set(afsm.strongest_rows()) == STRONGEST
    assert set(afsm.rows) == STRONGEST | WEAKER
    assert set(map(tuple, EQ13)) <= STRONGEST           # eq. (13) uses strongest rows only
    assert afsm.strongest_for(("fa",)) == (1, 1, 1, 0)  # single 0 in the fa column
    assert afsm.strongest_for(("fs1", "fs2")) == (0, 0, -1, 1)
    assert afsm.strongest_for(("fs1", "fs2", "fs3")) == ()
    for r, z in zip(afsm.rows, afsm.decoupled):
        assert {afsm.faults[i] for i in range(4) if r[i] == 0} == set(z)
    json.dumps(afsm.to_dict())


def test_every_generator_decouples_u_and_attains_its_row(afsm, plant):
    Gu, Gf = plant.tf_of("u"), plant.tf_of("f")
    for row, Q in zip(afsm.rows, afsm.generators):
        assert Q.shape == (1, 4)
        Qy, Qu = Q[:, :3], Q[:, 3:]
        assert all(e.subs(s, x) == 0 for e in Qy * Gu + Qu for x in POINTS)
        assert tuple(ternary(e) for e in Qy * Gf) == row
        for e in Q:   # proper and stable
            num, den = sp.fraction(sp.cancel(e))
            assert sp.degree(num, s) <= sp.degree(den, s)
            coeffs = [float(c) for c in sp.Poly(den, s).all_coeffs()]
            assert len(coeffs) == 1 or np.all(np.roots(coeffs).real < 0)


def test_row_0111_is_achievable_by_a_hand_filter(afsm, plant):
    # Independent of the tool: k y1 + y2 + (s - kf) y3 - k u = fs2 + (s - kf) fs3 + ka fa, so
    # Q = 5/(s+5) [k, 1, s - kf, -k] decouples u and fs1 with DC gains [0, 1, -kf, ka]:
    # the row [0, 1, 1, 1], which eq. (12) does not list.
    k, kf = sp.Rational(15), sp.Rational(13, 10)
    Q = sp.Matrix([[k, 1, s - kf, -k]]) * 5 / (s + 5)
    Qy, Qu = Q[:, :3], Q[:, 3:]
    assert all(ternary(e) == 0 for e in Qy * plant.tf_of("u") + Qu)
    assert [ternary(e) for e in Qy * plant.tf_of("f")] == [0, 1, 1, 1]
    assert (0, 1, 1, 1) in afsm.strongest_rows()


def test_nullspace_basis_is_made_irreducible_at_zero():
    # f1 = [s, 1, 1]'/(s+1): the rref basis of its left nullspace, [-1, s, 0] and [-1, 0, s],
    # is rank deficient at s = 0 and would report g_f2 = g_f3 = 0. But [0, 1, -1] decouples
    # f1 and sees f2 (+1) and f3 (-1) at DC, so [0, 1, 1] is the strongest row for Z = {f1}.
    G = sp.Matrix.hstack(sp.Matrix([1, 0, 0]) / (s + 1), sp.Matrix([s, 1, 1]) / (s + 1),
                         sp.Matrix([0, 1, 0]), sp.Matrix([0, 0, 1]))
    plant = Plant.from_transfer(G, inputs={"u": ["u"], "f": ["f1", "f2", "f3"]}, outputs=["y1", "y2", "y3"])
    afsm = achievable_signatures(plant)
    assert afsm.strongest_for(("f1",)) == (0, 1, 1)
    assert afsm.subset(("f1",)).basis.subs(s, 0).rank() == 2


def test_disturbance_plant():
    # Decoupling d: v1 = v2, N = [[1,1,0],[0,0,1]]; g_f1 = g_f2 = [1,0], g_f3 = [0,1].
    # Z={}: flats {}, {f1,f2}, {f3}, plus all; Z={f1} or {f2}: closure {f1,f2};
    # Z={f1,f2}: N=[0,0,1]; Z={f3}: N=[1,1,0]; Z={f1,f3} etc.: empty.
    plant = disturbance_plant()
    afsm = achievable_signatures(plant)
    assert not afsm.uncertified
    assert set(afsm.rows) == {(1, 1, 1), (-1, -1, 1), (1, 1, -1), (-1, -1, -1),
                              (0, 0, 1), (0, 0, -1), (1, 1, 0), (-1, -1, 0)}
    assert set(afsm.strongest_rows()) == {(1, 1, 1), (0, 0, 1), (1, 1, 0)}
    Gd = plant.tf_of("d")
    for Q in afsm.generators:
        assert all(e.subs(s, x) == 0 for e in Q[:, :3] * Gd for x in POINTS)
    assert afsm.subset(("f1",)).closure == ("f1", "f2")
    cmp = compare_with_reference(afsm, [[0, 1, 1], [0, 0, 1]], "hand")
    assert [e.status for e in cmp.entries] == ["not achievable", "strongest"]
    assert "not closed" in cmp.entries[0].reason and "f2" in cmp.entries[0].reason
    sel = select_designed(afsm)   # f1 and f2 always have equal columns
    assert not sel.found and sel.rows == () and sel.search_complete


def test_unstable_or_integrating_gu_is_rejected():
    for pole in (s - 1, s):
        G = sp.Matrix([[1 / pole, 1, 0], [0, 0, 1]])
        plant = Plant.from_transfer(G, inputs={"u": ["u"], "f": ["f1", "f2"]}, outputs=["y1", "y2"])
        with pytest.raises(ModelError, match="not stable"):
            achievable_signatures(plant)
    with pytest.raises(ModelError, match="pole"):
        achievable_signatures(disturbance_plant(), pole=0.0)


# ----------------------------------------------------------------- isolation
def test_isolation_small_matrices():
    eye = isolation_properties(np.eye(3, dtype=int))
    assert eye.strong and eye.unidirectional_strong and eye.weak
    equal_cols = isolation_properties([[1, 1, 0], [0, 0, 1]])
    assert not equal_cols.weak and not equal_cols.unidirectional_strong and not equal_cols.strong
    dont_care = isolation_properties([[1, -1], [-1, 1]])   # -1 never separates
    assert not dont_care.weak
    minus_vs_zero = isolation_properties([[-1, 0], [0, -1]])
    assert not minus_vs_zero.weak and minus_vs_zero.missing_pairs == ((0, 1), (1, 0))
    one_way = isolation_properties([[1, 0], [1, 1]])       # (f1, f2) separated, (f2, f1) not
    assert one_way.weak and not one_way.unidirectional_strong
    assert one_way.missing_pairs == ((1, 0),)
    no_one = isolation_properties([[0, 1], [-1, 0]])       # f1 never has a 1
    assert not no_one.weak
    complement = isolation_properties(1 - np.eye(4, dtype=int))
    assert complement.unidirectional_strong and not complement.strong


def test_isolation_of_eq13():
    iso = isolation_properties(EQ13, ("fs1", "fs2", "fs3", "fa"))
    assert iso.unidirectional_strong and iso.weak and not iso.strong
    sep = dict(iso.separations)
    assert sep[(3, 0)] == (6,)          # (fa, fs1): only the last row, as the paper says
    assert sep[(0, 3)] == (2, 3, 4)     # (fs1, fa): rows 3-5
    assert sep[(2, 0)] == (5,)          # (fs3, fs1): row 6; the -1 of row 7 does not count
    # Without the last row, (fa, fs1) is the only unseparated pair.
    assert isolation_properties(EQ13[:6]).missing_pairs == ((3, 0),)


# ----------------------------------------------------------------- selection, comparison
def test_select_designed(afsm, plant):
    # Pairs (fa, i) need a row with fa = 1 and 0 at i: -1-free ones are 0111, 1011, 1101; they
    # leave (i, fa) for i = fs1..fs3, covered at once only by 1110. A 3-row set cannot cover 12
    # ordered pairs (a row covers at most 4, and the three 2x2 rows overlap).
    sel = select_designed(afsm)
    assert sel.found and sel.search_complete
    assert set(sel.rows) == {(0, 1, 1, 1), (1, 0, 1, 1), (1, 1, 0, 1), (1, 1, 1, 0)}
    assert len(sel.rows) <= 7
    assert isolation_properties(sel.rows).unidirectional_strong
    form = internal_form(plant, sel.bank)
    assert structure_matrix(form).tolist() == [list(r) for r in sel.rows]
    assert all(ternary(e) == 0 for e in form.R["u"])
    assert numeric_structure(plant, sel.bank).tolist() == [list(r) for r in sel.rows]
    json.dumps(sel.to_dict())


def test_compare_with_eq12(afsm):
    assert [list(r) for r in PAPER_EQ12] == EQ12 and [list(r) for r in PAPER_EQ13] == EQ13
    cmp = compare_with_reference(afsm, EQ12, "eq. (12)")
    status = [e.status for e in cmp.entries]
    assert status == ["strongest"] * 5 + ["weakening"] + ["strongest"] * 2 + ["weakening"] + ["strongest"] * 3
    assert cmp.entries[5].strongest == (1, 1, 1, 1)      # Z = {}: fs1 is seen at DC
    assert cmp.entries[8].strongest == (0, 1, 1, 1)      # Z = {fs1}: fs2, fs3 are seen at DC
    assert cmp.missing_strongest == ((0, 1, 1, 1),)
    cmp13 = compare_with_reference(afsm, EQ13, "eq. (13)")
    assert all(e.status == "strongest" for e in cmp13.entries)


def test_compare_not_achievable_reasons(afsm):
    # [0,0,1,1]: Z={fs1,fs2} gives g_fs3 = 0, so fs3 is at best -1.
    # [1,0,0,0]: decoupling fs2, fs3, fa needs v ⊥ e2, e3, c: impossible.
    cmp = compare_with_reference(afsm, [[0, 0, 1, 1], [1, 0, 0, 0]], "bad")
    assert [e.status for e in cmp.entries] == ["not achievable"] * 2
    assert cmp.entries[0].strongest == (0, 0, -1, 1) and "flat" in cmp.entries[0].reason
    assert "empty" in cmp.entries[1].reason and cmp.entries[1].generator == ""
    with pytest.raises(ModelError, match="4 entries"):
        compare_with_reference(afsm, [[1, 0, 1]], "short")


# ----------------------------------------------------------------- report
def test_analyze_paper_model(model):
    rep = analyze(model)
    d = json.loads(json.dumps(rep.to_dict()))
    assert d["faults"] == ["fs1", "fs2", "fs3", "fa"]
    assert d["residuals"] == [f"r{j}" for j in range(1, 8)]
    assert d["structure_matrix"] == [["t" if v == -1 else v for v in r] for r in EQ13]     # t: transient only
    assert d["numeric_agrees"] and d["matches_model_designed"]
    assert d["isolation"]["unidirectional_strong"] and d["isolation"]["weak"] and not d["isolation"]["strong"]
    assert len(d["afsm"]) == 39 and all({"row", "generator"} <= set(x) for x in d["afsm"])
    assert sorted(map(tuple, d["designed"])) == sorted({(0, 1, 1, 1), (1, 0, 1, 1), (1, 1, 0, 1), (1, 1, 1, 0)})
    assert {"eq. (12)", "eq. (13)"} <= set(d["comparison"])
    text = rep.format_text()
    assert "fs1  fs2  fs3   fa" in text
    assert "eq. (12) is not the strongest at row(s) 6, 9" in text
    assert "eq. (12) misses the achievable strongest row [ 0  1  1  1]" in text


def test_analyze_non_paper_model_has_no_paper_comparison():
    plant = disturbance_plant()
    # By hand: r1 = y3 - u/(s+1) -> [0, 0, 1]; r2 = y1 + y2 - 2u/(s+1) -> [1, 1, 0]; both blind to d.
    Q = sp.Matrix([[0, 0, 1, -1 / (s + 1)], [1, 1, 0, -2 / (s + 1)]])
    bank = FilterBank.from_transfer(Q, ["r1", "r2"], ["y1", "y2", "y3", "u"], realization="minimal")
    model = LinearModel("dist", {}, {}, lambda **p: plant, lambda **p: bank, ((0, 0, 1), (1, 1, 0)),
                        0.2, 0.2, 0.2, (1.0, 1.0), {}, ("-", "-"))
    d = analyze(model).to_dict()
    assert d["structure_matrix"] == [[0, 0, 1], [1, 1, 0]] and d["matches_model_designed"]
    assert d["u_decoupled"] and not d["isolation"]["weak"]
    assert set(d["comparison"]) == {"filter bank"} and d["designed"] == []
