"""wcopt applies eq. (16) to a nonlinear model's residuals (wcopt.kernel.evaluation), and checks its functions."""

import math
import re
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from wcopt.cli.process import main
from wcopt.errors import ModelError
from wcopt.kernel.evaluation import kernel_functions, structure_problems
from wcopt.kernel.nonlinear import BatchSimulator
from wcopt.model.evaluate import narendra
from wcopt.model.loader import load_model

DATA = Path(__file__).resolve().parent / "data"
MISTAKES = DATA / "nl_mistakes.py"


@pytest.fixture(scope="module")
def servo():
    return load_model(f"{MISTAKES}:build")


@pytest.mark.parametrize("engine", ["numpy", "lanes"])
def test_theta_is_the_narendra_filter_of_the_model_s_residuals(servo, engine):
    """Kernel theta (casadi graph, one step per frame) against scipy's lfilter over the whole r record."""
    rows = [{"u_mm": 1.0, "alpha": a, "beta": b, "gamma": g, "fault_mm": 0.3, "fault_onset_s": 0.5}
            for a, b, g in ((0.2, 0.2, 0.2), (1.0, 0.0, 3.0), (0.0, 2.0, 1e-6), (0.5, 1.5, 40.0))]
    out = BatchSimulator(servo, engine).run(servo.parameters(rows), [3, 4, 5, 6], 2.0, traces=True)
    for b, row in enumerate(rows):
        ref = narendra(out.r[b], row["alpha"], row["beta"], row["gamma"], servo.frame_s)
        np.testing.assert_allclose(out.theta[b], ref, rtol=1e-12, atol=1e-15)
        assert out.sup[b, 0] == pytest.approx(ref.max(), rel=1e-12)


def test_theta_of_a_constant_residual_has_the_closed_form():
    """|r| = c held: theta[k] = alpha c + beta c (1 - exp(-gamma k T)) / gamma, exactly the integral of eq. (16)."""
    xc, xd, e, p, t = (ca.SX.sym(n, 1) for n in ("xc", "xd", "e", "p", "t"))
    p = ca.SX.sym("p", 4)
    init = ca.Function("init", [p], [ca.SX.zeros(1), ca.SX.zeros(1)])
    sample = ca.Function("sample", [xc, xd, e, p, t], [xd, ca.vertcat(0.0), xc[0] + 0.7 + 0 * e[0]])
    substep = ca.Function("substep", [xc, ca.SX.sym("h", 1), p, t], [xc, ca.SX(0)])
    names = ("a", "alpha", "beta", "gamma")
    fns = kernel_functions(init, sample, substep, names, 0.01)
    assert fns.n_model_states == 1 and fns.init.size1_out(1) == 2
    alpha, beta, gamma, T = 0.3, 0.5, 0.8, 0.01
    x, z = np.zeros(1), np.zeros(2)
    for k in range(500):
        xd_next, _, r, theta = fns.sample(x, z, 0.0, [0.0, alpha, beta, gamma], k * T)
        exact = alpha * 0.7 + beta * 0.7 * (1 - math.exp(-gamma * k * T)) / gamma
        assert float(theta) == pytest.approx(exact, rel=1e-13)
        z = np.asarray(xd_next).ravel()


def test_evaluation_parameters_are_added_when_a_model_does_not_name_them(servo):
    assert servo.param_names[-3:] == ("alpha", "beta", "gamma")
    assert [servo.param_defaults[n] for n in ("alpha", "beta", "gamma")] == [0.2, 0.2, 0.2]
    assert servo.param_units["beta"] == "1/s"


@pytest.mark.parametrize("function, words", [
    ("returns_theta", "wcopt evaluates theta (eq. 16) itself"),
    ("state_too_large", "xd0 from init has 1 entries but xd of sample has 2"),
    ("dead_residual", "residual 'r' depends on no state and no measurement"),
    ("not_at_rest", "leaves residual 'r' at |r| = 1 mm"),
    ("unstable_filter", "has a mode growing as exp(2 1/s * t)"),
    ("unscaled_noise", "with noise_scale = 0 the noise still reaches the model's outputs"),
    ("misspelled_default", "param_defaults key 'sigma' is not a kernel parameter (did you mean 'sigma_mm'?)"),
])
def test_each_mistake_is_one_line_naming_the_file_exit_2(capsys, function, words):
    with pytest.raises(ModelError, match=f"nl_mistakes.py:{function}: .*{re.escape(words)}"):
        load_model(f"{MISTAKES}:{function}")
    code = main(["simulate", f"{MISTAKES}:{function}", "--duration", "1"])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and "nl_mistakes.py" in err and words in err, err


def test_sizes_that_disagree_are_each_named():
    p, x, xd, t = ca.SX.sym("p", 2), ca.SX.sym("x", 1), ca.SX.sym("xd", 1), ca.SX.sym("t", 1)
    h, e = ca.SX.sym("h", 2), ca.SX.sym("e", 2)
    init = ca.Function("init", [p], [ca.SX.zeros(1), ca.SX.zeros(1)])
    sample = ca.Function("sample", [x, xd, e, p, t], [xd, ca.vertcat(x, x), x + e[0]])
    substep = ca.Function("substep", [x, ca.SX.sym("h3", 3), p, t], [x, ca.SX(0)])
    got = structure_problems(init, sample, substep, ("a", "b"), ("e",), ("r1", "r2"))
    assert "hold from sample has 2 entries but hold of substep has 3" in got
    assert "e of sample has 2 entries but noise_names has 1" in got
    assert "r from sample has 1 entries but residuals has 2" in got
    got = structure_problems(init, sample, ca.Function("substep", [x, h, p, t], [x, ca.SX(0)]), ("a", "b", "q", "alpha"),
                             ("e1", "e2"), ("r1",))
    assert got == ["p of sample has 2 entries, so the model never sees its parameter(s) 'q'"]


def test_measured_signals_are_a_fourth_output():
    from wcopt.kernel.nonlinear import NonlinearModel
    from wcopt.model.loader import import_model_file
    nl = import_model_file(MISTAKES)
    init, sample, substep = nl._functions()
    xc, xd, e, p, t = (ca.SX.sym(n, sample.size1_in(i)) for i, n in enumerate(("xc", "xd", "e", "p", "t")))
    outs = sample(xc, xd, e, p, t)
    with_m = ca.Function("sample", [xc, xd, e, p, t], list(outs) + [p[1]])
    kw = dict(name="servo", init=init, substep=substep, param_names=nl.NAMES, param_defaults=nl.DEFAULTS,
              param_units=nl.UNITS, noise_names=("e",), frame_s=nl.FRAME_S, n_substeps=nl.N_SUB, residuals=("r",),
              faults=("fy",), designed=((1,),), thresholds=(0.1,), residual_units=("mm",))
    m = NonlinearModel(sample=with_m, measured=("u_cmd",), measured_units=("mm",), **kw)
    assert m.kernel_functions.sample.n_out() == 4
    with pytest.raises(ModelError, match="4 outputs and the model declares no measured signals"):
        NonlinearModel(sample=with_m, **kw)
    with pytest.raises(ModelError, match="0 measured_units for 1 measured signals"):
        NonlinearModel(sample=with_m, measured=("u_cmd",), **kw)


@pytest.mark.parametrize("name, value", [("alpha", -0.1), ("beta", -1.0), ("gamma", 0.0), ("gamma", -2.0)])
def test_weights_eq_16_cannot_use_are_refused_naming_the_scenario(servo, name, value):
    from wcopt.errors import SpecError
    P = servo.parameters([{}, {name: value}])
    with pytest.raises(SpecError, match=f"scenario 1: {name} = {value:g} must be"):
        BatchSimulator(servo, "numpy").run(P, [1, 2], 1.0)


def test_duplicate_declared_names_are_refused(servo):
    import dataclasses
    from wcopt.model.contract import check_model
    kinds = servo.declaration.fault_kinds
    decl = dataclasses.replace(servo.declaration, fault_kinds=kinds + kinds)
    with pytest.raises(ModelError, match=r"fault kinds has duplicates: \['bias'\]"):
        check_model(dataclasses.replace(servo, declaration=decl), "servo.py")
