"""wcopt.linear.checks: a linear model's mistakes refused at load, one line each (issue 20, item 2)."""

import dataclasses
import importlib.util
import math

import numpy as np
import pytest
import sympy as sp

from wcopt.errors import ModelError
from wcopt.linear.checks import (REST_RTOL, STABILITY_MARGIN, frequency_grid, frequency_response, linear_problems,
                                 response_problems, stability_problems)
from wcopt.linear.filters import FilterBank
from wcopt.linear.lti import StateSpace, dc_gain, s
from wcopt.model import load_linear_model, load_model

from tests.conftest import DATA, PAPER_MODEL, ROOT

VALVE = DATA / "own_model" / "valve.py"
MOTOR = DATA / "linear_multipole_bank.py"


def _module(path):
    spec = importlib.util.spec_from_file_location(f"checks_{path.stem}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _refusal(capsys, ref) -> str:
    """The one error line of ``wcopt signatures REF`` (exit 2)."""
    from wcopt.cli import main
    assert main(["signatures", str(ref)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


# ------------------------------------------------------------------ the example models pass every check
@pytest.mark.parametrize("ref", [f"{PAPER_MODEL}", f"{PAPER_MODEL}:build_minimal", f"{VALVE}",
                                 f"{ROOT / 'models' / 'ema.py'}:build_linear", f"{MOTOR}"])
def test_the_example_models_pass_every_linear_check(ref):
    model = load_linear_model(ref)
    plant, bank = model.plant(), model.filter_bank()
    assert linear_problems(model, plant, bank) == []
    assert model.rest_note == ""          # so the command-decoupling check ran, and passed


def test_the_paper_model_loads_through_the_contract():
    assert load_model(str(PAPER_MODEL)).residuals == tuple(f"r{j}" for j in range(1, 8))


# ------------------------------------------------------------------ 1. stable with a margin
def test_an_unstable_residual_filter_is_refused_naming_the_residual_and_its_pole(capsys):
    # rB = (y1 - G u) / (0.5 s - 1): the pole is +2 1/s; rA and rC are stable
    line = _refusal(capsys, DATA / "linear_unstable_filter.py")
    assert line.startswith(f"wcopt: error: {DATA / 'linear_unstable_filter.py'}:build: the filter bank is not stable")
    assert "residual rB has the pole 2 1/s" in line and "rA" not in line and "rC" not in line


def test_an_unstable_bank_built_by_hand_is_refused_by_the_discrete_check(capsys):
    line = _refusal(capsys, DATA / "linear_unstable_realization.py")
    assert f"{DATA / 'linear_unstable_realization.py'}:build: the residual filter is not stable" in line
    # z = exp(2 * 0.01) = 1.02020134 at the valve's sample time 0.01 s
    assert "pole 2 1/s reaches residual rB (|z| = 1.02020134 at sample_time_s = 0.01 s" in line
    assert "rA" not in line and "rC" not in line


@pytest.mark.parametrize("pole,refused", [(-1e-9, True), (0.0, True), (-1e-5, False), (-3.0, False)])
def test_the_stability_margin_refuses_poles_too_close_to_the_unit_circle(pole, refused):
    """T = 0.01 s: |z| = exp(p T) >= 1 - 1e-9 iff p >= ln(1 - 1e-9) / T, about -1e-7 1/s."""
    T = 0.01
    assert (math.exp(pole * T) >= 1 - STABILITY_MARGIN) == refused
    ss = StateSpace([[pole]], [[1.0, 0.0]], [[1.0], [0.0]], [[0.0, 0.0], [0.0, 1.0]])
    bank = FilterBank(sp.Matrix([[1 / (s - sp.Float(pole)), 0], [0, 1]]), ("r1", "r2"), ("y", "u"), ss, "by hand")
    found = stability_problems(bank, T)
    assert bool(found) == refused
    if refused:
        assert len(found) == 1 and "reaches residual r1 (" in found[0] and "r2" not in found[0]


def test_a_pair_of_complex_unstable_poles_is_named_once():
    A = [[0.5, 3.0], [-3.0, 0.5]]       # poles 0.5 +- 3j
    bank = FilterBank(sp.Matrix([[0]]), ("r1",), ("y",), StateSpace(A, [[1.0], [0.0]], [[1.0, 0.0]], [[0.0]]), "x")
    found = stability_problems(bank, 0.01)
    assert len(found) == 1 and "pole 0.5+3j 1/s reaches residual r1" in found[0]


def test_a_hidden_unstable_mode_is_refused_too():
    ss = StateSpace([[-1.0, 0.0], [0.0, 1.0]], [[1.0], [0.0]], [[1.0, 0.0]], [[0.0]])     # +1 reaches nothing
    bank = FilterBank(sp.Matrix([[1 / (s + 1)]]), ("r1",), ("y",), ss, "by hand")
    found = stability_problems(bank, 0.01)
    assert len(found) == 1 and "pole 1 1/s reaches no residual (hidden)" in found[0]


# ------------------------------------------------------------------ 2. the realization is Q(s)
def test_a_realization_that_is_not_q_is_refused_naming_residual_input_and_frequency(capsys):
    line = _refusal(capsys, DATA / "linear_wrong_realization.py")
    # the y2 column of B is 1 % too large: rA = -h y2 and rC = h/k y2 both see it, rB does not read y2
    assert f"{DATA / 'linear_wrong_realization.py'}:build: the realization of residual rA from input y2 differs " \
           "from Q(s) at " in line
    assert " rad/s: " in line and "(and 1 more)" in line


def test_the_wrong_realization_names_both_residuals_and_no_others():
    found = response_problems(_module(DATA / "linear_wrong_realization.py").bank())
    assert [f.split(" differs")[0] for f in found] == ["the realization of residual rA from input y2",
                                                       "the realization of residual rC from input y2"]


def test_the_multipole_bank_is_realized_with_every_pole():
    mod = _module(MOTOR)
    p = mod.NOMINAL
    J, b, kt, R, L, a = (p[k] for k in ("J", "b", "kt", "R", "L", "a"))
    bank = mod.bank()
    # McMillan degree 4: -a twice (r1 and r2 have independent residues there) and the motor's two poles
    motor = np.sort(np.roots([J * L, J * R + b * L, b * R + kt ** 2]).real)
    assert bank.ss.n_states == 4
    assert np.allclose(np.sort(np.linalg.eigvals(bank.ss.A).real), np.sort([-a, -a, *motor]), rtol=1e-9)
    # DC gains by hand: r1 = (J s + b) y_w - kt y_i, r2 = (L s + R) y_i + kt y_w - u, r3 = y_w - kt/D u at s = 0
    exact = np.array([[b, -kt, 0.0], [kt, R, -1.0], [1.0, 0.0, -kt / (b * R + kt ** 2)]])
    assert exact[2, 2] == pytest.approx(-100 / 7)
    assert np.allclose(dc_gain(bank.ss), exact, rtol=1e-9, atol=1e-12)
    assert response_problems(bank) == []


def test_a_fault_free_command_step_leaves_the_multipole_banks_residuals_at_rest():
    from wcopt.linear.simulate import Command, Scenario, simulate
    model = load_linear_model(str(MOTOR))
    tr = simulate(model, Scenario(command=Command("step", 1.0, 0.1)), 5.0, model.sample_time_s)
    assert tr.y[0, -1] == pytest.approx(100 / 7 * (1 - math.exp(-0.35 * 4.9)), rel=0.02)   # the speed moved
    assert np.abs(tr.r).max() < 1e-10


def test_first_order_refuses_several_poles_and_advises_minimal():
    mod = _module(MOTOR)
    with pytest.raises(ModelError) as e:
        mod.bank(realization="first_order")
    text = str(e.value)
    assert text.startswith("Q[r3, u] = ") and "has 3 poles" in text and "use realization='minimal'" in text


# ------------------------------------------------------------------ 3. names
def test_a_misspelled_noise_std_key_is_refused_with_the_known_names(capsys):
    line = _refusal(capsys, DATA / "linear_noise_std_typo.py")
    assert f"{DATA / 'linear_noise_std_typo.py'}:build: noise_std key 'n_2' is not a noise input of the plant " \
           "(['n1', 'n2']); did you mean 'n2'?" in line


def test_a_noise_input_without_noise_std_is_refused_unless_zero_is_given(capsys):
    line = _refusal(capsys, DATA / "linear_noise_std_missing.py")
    assert line.endswith("linear_noise_std_missing.py:build: noise input 'n2' of the plant has no noise_std entry "
                         "(give 'n2': 0.0 for a noise-free sensor)")
    assert load_linear_model(f"{DATA / 'linear_noise_std_missing.py'}:build_explicit_zero").noise_std["n2"] == 0.0


def _variant(tmp_path, **changes) -> str:
    p = tmp_path / "variant.py"
    p.write_text("import dataclasses, importlib.util\n"
                 f"spec = importlib.util.spec_from_file_location('valve_base', {str(VALVE)!r})\n"
                 "base = importlib.util.module_from_spec(spec)\nspec.loader.exec_module(base)\n\n"
                 f"def build():\n    return dataclasses.replace(base.build(), **{changes!r})\n")
    return str(p)


UNITS = {"g": "1/s", "k": "l/min/mm", "a": "1/s"}


@pytest.mark.parametrize("changes,needle", [
    ({"parameter_bounds": {"gg": (1.0, 2.0)}},
     "parameter_bounds key 'gg' is not a declared parameter (['g', 'k', 'a']); did you mean 'g'?"),
    ({"parameter_units": {**UNITS, "kk": "-"}}, "parameter_units key 'kk' is not a declared parameter"),
    ({"parameter_units": {"g": "1/s", "k": "l/min/mm"}},
     "parameter 'a' has no unit in parameter_units (give '-' for a dimensionless one)"),
    ({"residual_units": ("mm", "mm")}, "2 residual_units for 3 residuals"),
    ({"references": {"hand": ((1, 1), (1, 0))}}, "reference 'hand' has 2 columns, expected 3, one per fault "
                                                 "['f1', 'f2', 'f_act']"),
    ({"references": {"hand": ((1, 2, 0),)}}, "reference 'hand': entries must be the integers -1, 0 or 1"),
    ({"references": {"hand": ((1, 0, 0), (1,))}}, "reference 'hand': "),
    ({"rest_note": 3}, "rest_note must be a text, got int"),
])
def test_a_key_that_names_nothing_is_refused_by_name(tmp_path, changes, needle):
    ref = _variant(tmp_path, **changes)
    for load in (load_linear_model, load_model):
        with pytest.raises(ModelError) as e:
            load(ref)
        assert f"variant.py:build: {needle}" in str(e.value) and len(str(e.value).splitlines()) == 1


def test_references_may_have_any_number_of_rows(tmp_path):
    """An AFSM has more candidate rows than the bank has residuals (the paper's eq. (12): 12 rows, 7 residuals)."""
    rows = ((1, 1, 0), (1, 0, 1), (0, 1, 1), (1, 1, 1))
    assert load_linear_model(_variant(tmp_path, references={"afsm": rows})).references["afsm"] == rows


# ------------------------------------------------------------------ 4. at rest: the command decoupled at nominal
def test_a_residual_that_a_command_moves_is_refused_unless_the_model_says_why(capsys):
    line = _refusal(capsys, DATA / "linear_not_decoupled.py")
    assert "linear_not_decoupled.py:build: residual rB does not decouple the command u at nominal parameters" in line
    assert "rest_note" in line and "rA" not in line and "rC" not in line
    assert "steady state" not in line      # 5/(s+5) and 4/(s+4) agree at DC: it is the dynamics that differ
    noted = load_linear_model(f"{DATA / 'linear_not_decoupled.py'}:build_noted")
    assert noted.rest_note.startswith("rB compares")


def test_the_frequency_check_agrees_with_a_simulated_step():
    """The not-decoupled rB moves in a simulated fault-free step; the valve's does not."""
    from wcopt.linear.simulate import Command, Scenario, simulate
    sc = Scenario(command=Command("step", 1.0, 0.0))
    moved = simulate(load_linear_model(f"{DATA / 'linear_not_decoupled.py'}:build_noted"), sc, 3.0)
    rest = simulate(load_linear_model(str(VALVE)), sc, 3.0)
    assert np.abs(moved.r[1]).max() > 1e-3 and np.abs(rest.r).max() < 1e-12
    assert REST_RTOL <= 1e-6


# ------------------------------------------------------------------ 5. FilterBank.from_control
def _valve_q():
    return _module(VALVE).bank().Q


@pytest.mark.parametrize("kind", ["tf", "ss"])
def test_a_python_control_bank_has_the_response_of_its_sympy_q(kind):
    control = pytest.importorskip("control")
    # the valve's bank, g = 4, k = 2, a = 10: h = 10/(s+10), G = 4/(s+4), columns [y1, y2, u]
    num = [[[20], [-10], [0]], [[10], [0], [-40]], [[0], [5], [-40]]]
    den = [[[1, 10], [1, 10], [1]], [[1, 10], [1], [1, 14, 40]], [[1], [1, 10], [1, 14, 40]]]
    sys = control.tf(num, den)
    if kind == "ss":     # by hand (control.ss of a MIMO tf needs slycot): states h(k y1 - y2), h y1, h y2/k, G u, h G u
        A = np.diag([-10.0, -10, -10, -4, -10])
        A[4, 3] = 10.0
        B = [[20, -10, 0], [10, 0, 0], [0, 5, 0], [0, 0, 4], [0, 0, 0]]
        C = [[1, 0, 0, 0, 0], [0, 1, 0, 0, -1], [0, 0, 1, 0, -1]]
        sys = control.ss(A, B, C, np.zeros((3, 3)))
    bank = FilterBank.from_control(sys, inputs=["y1", "y2", "u"])
    assert bank.residuals == ("r1", "r2", "r3") and bank.realization == "minimal"
    Q = _valve_q()
    omega = np.array([0.0, 0.3, 4.0, 10.0, 77.0])
    expected = np.array([[[complex(Q[j, k].subs(s, sp.I * sp.Float(w))) for k in range(3)] for j in range(3)]
                         for w in omega])
    assert np.allclose(frequency_response(bank.ss, omega), expected, rtol=1e-9, atol=1e-12)
    assert response_problems(bank) == []


def test_from_control_takes_the_labels_a_user_set_and_refuses_generic_inputs():
    control = pytest.importorskip("control")
    sys = control.tf([[[10], [-10]]], [[[1, 10], [1, 10]]], inputs=["y1", "u"], outputs=["rX"])
    bank = FilterBank.from_control(sys)
    assert bank.residuals == ("rX",) and bank.inputs == ("y1", "u")
    with pytest.raises(ModelError, match=r"the bank's inputs have no names: give inputs=\[...\]"):
        FilterBank.from_control(control.tf([[[1], [1]]], [[[1, 1], [1, 1]]]))
    with pytest.raises(ModelError, match="the bank has 2 inputs but 3 filter input names are given"):
        FilterBank.from_control(sys, inputs=["a", "b", "c"])
    with pytest.raises(ModelError, match="continuous-time"):
        FilterBank.from_control(control.tf([1], [1, 0.5], dt=0.1), inputs=["y"])
    with pytest.raises(ModelError, match="not stable: residual r1 has the pole 1 1/s"):
        FilterBank.from_control(control.tf([1], [1, -1]), inputs=["y"])
    with pytest.raises(ModelError, match="expected a control.StateSpace or control.TransferFunction"):
        FilterBank.from_control("not a system")


# ------------------------------------------------------------------ the grid
def test_the_frequency_grid_covers_the_poles_and_zero():
    w = frequency_grid([-1.0, -100.0 + 5j, -100.0 - 5j])
    assert w[0] == 0.0 and w[1] == pytest.approx(0.1) and w[-1] == pytest.approx(10 * abs(-100 + 5j))
    assert np.all(np.diff(w) > 0)
    assert frequency_grid([0.0, -2.0])[0] == pytest.approx(0.2)      # a pole at 0: no 0 in the grid
    assert list(frequency_grid([])[:1]) == [0.0]


def test_dataclass_default_of_rest_note_is_empty():
    from wcopt.linear.model import LinearModel
    assert {f.name: f.default for f in dataclasses.fields(LinearModel)}["rest_note"] == ""
