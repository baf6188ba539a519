"""Minimum detectable amplitudes: exact scaling, sympy steady states, structure, paper-notes' fa remark."""

import json

import numpy as np
import pytest
import sympy as sp

from wcopt.cli import main
from wcopt.detectability import detectability
from wcopt.errors import SpecError
from wcopt.evaluate import narendra
from wcopt.filters import internal_form
from wcopt.model import load_linear_model
from wcopt.simulate import Fault, Scenario, simulate

from tests.conftest import ROOT

MODEL = ROOT / "models" / "paper_linear.py"


@pytest.fixture(scope="module")
def model():
    return load_linear_model(str(MODEL))


@pytest.fixture(scope="module")
def nominal(model):
    return detectability(model)


def test_structural_zeros_never_fire(model, nominal):
    """inf exactly where the exact fault-to-residual transfer (sympy) is identically zero."""
    Rf = internal_form(model.plant(), model.filter_bank()).Rf
    zero = np.array([[sp.simplify(e) == 0 for e in Rf.row(j)] for j in range(Rf.rows)])
    assert np.array_equal(np.isinf(nominal.min_amplitude), zero)


def test_gain_is_at_least_the_steady_state(model, nominal):
    """sup theta of the unit fault >= (alpha + beta/gamma)|R(0)| (sympy), and equal where the step response
    does not overshoot; theta settles to within 1 - exp(-gamma 39 s) = 0.04 % in the 40-s horizon."""
    s = sp.Symbol("s")
    Rf = internal_form(model.plant(), model.filter_bank()).Rf
    ss = np.array([[abs(float(sp.limit(e, s, 0))) for e in Rf.row(j)] for j in range(Rf.rows)])
    ss *= model.alpha + model.beta / model.gamma
    finite = np.isfinite(nominal.min_amplitude) & (ss > 0)
    ratio = nominal.gain[finite] / ss[finite]
    assert np.all(ratio >= 1 - 1e-3)
    assert np.isclose(ratio.min(), 1.0, atol=2e-3)     # some entries settle without overshoot


@pytest.mark.parametrize("fault", ["fs1", "fs2", "fs3", "fa"])
def test_the_minimum_amplitude_is_where_the_residual_starts_to_fire(model, nominal, fault):
    i = nominal.faults.index(fault)
    th = np.asarray(nominal.thresholds)
    for j in np.flatnonzero(np.isfinite(nominal.min_amplitude[:, i])):
        a = nominal.min_amplitude[j, i]
        for factor, fires in ((1.001, True), (0.999, False)):
            tr = simulate(model, Scenario(faults=(Fault(fault, "bias", factor * a, 1.0),)), 40.0)
            theta = narendra(tr.r, model.alpha, model.beta, model.gamma, 0.01)
            assert (theta[j].max() >= th[j]) == fires, (fault, nominal.residuals[j], factor)


def test_constant_fa_fires_r7_before_r1_and_r2(nominal):
    """paper-notes: between the two amplitudes only part of fa's signature appears."""
    fa = nominal.faults.index("fa")
    a = dict(zip(nominal.residuals, nominal.min_amplitude[:, fa]))
    assert a["r7"] < a["r1"] and a["r7"] < a["r2"]
    lo, hi = nominal.isolation_range[fa]
    assert lo == max(a["r1"], a["r2"], a["r7"]) and hi == np.inf


def test_ka_mismatch_can_end_the_isolation_range(model, nominal):
    """Off-nominal ka makes a must-not-fire residual respond to fs1: its range gets an upper end."""
    d = detectability(model, variants=[{"ka": 0.75}, {}, {"ka": 1.25}])
    i = d.faults.index("fs1")
    assert nominal.isolation_range[i][1] == np.inf
    lo, hi = d.isolation_range[i]
    assert lo >= nominal.isolation_range[i][0] and np.isfinite(hi) and hi > lo
    S = np.asarray(model.designed)
    j = int(np.argmin(np.where(S[:, i] == 0, d.min_amplitude[:, i], np.inf)))
    assert d.min_amplitude[j, i] == hi


def test_variants_name_any_parameter(model, nominal):
    """A variant is a set of scale factors on named plant parameters; the worst over the variants is kept."""
    assert nominal.variants == ((),)
    d = detectability(model, variants=[{"ka": 0.75, "kp": 1.1}, {"a": 1.2}])
    assert d.variants == ((("ka", 0.75), ("kp", 1.1)), (("a", 1.2),))
    parts = [detectability(model, variants=[v]) for v in ({"ka": 0.75, "kp": 1.1}, {"a": 1.2})]
    S = np.asarray(model.designed)
    worst = np.where(S == 1, np.maximum(parts[0].min_amplitude, parts[1].min_amplitude),
                     np.minimum(parts[0].min_amplitude, parts[1].min_amplitude))
    np.testing.assert_array_equal(d.min_amplitude, worst)
    # a scale of 1 is the nominal plant, bit for bit
    np.testing.assert_array_equal(detectability(model, variants=[{"ka": 1.0}]).min_amplitude, nominal.min_amplitude)


def test_bad_input(model):
    with pytest.raises(SpecError, match="thresholds"):
        detectability(model, thresholds=[1.0] * 6 + [0.0])
    with pytest.raises(SpecError, match="scale factor must be finite and > 0"):
        detectability(model, variants=[{"ka": 0.0}])
    with pytest.raises(SpecError, match="the model has no parameter 'kx'"):
        detectability(model, variants=[{"kx": 1.1}])
    with pytest.raises(SpecError, match="at least one"):
        detectability(model, variants=[])
    # the scaled parameter must stay inside the model's bounds, as for `simulate` (ka in [3.75, 11.25])
    with pytest.raises(SpecError, match=r"--scale ka=1e-300: ka = 7.5e-300 \(nominal 7.5 x 1e-300\) is outside "
                                        r"the model's bounds \[3.75, 11.25\] mm/s/mA"):
        detectability(model, variants=[{"ka": 1e-300}])
    with pytest.raises(SpecError, match=r"ka = 11.250000000000002 .* bounds \[3.75, 11.25\]"):
        detectability(model, variants=[{"ka": 1.5000000000000002}])
    with pytest.raises(SpecError, match=r"ka = inf .* is not a finite number"):
        detectability(model, variants=[{"ka": 1e308}])
    with pytest.raises(SpecError, match="onset"):
        detectability(model, duration_s=1.0, onset_s=2.0)


def test_cli(capsys):
    assert main(["detectability", str(MODEL), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["faults"]["fa"]["min_amplitude"]["r5"] == "inf" and d["faults"]["fa"]["unit"] == "mA"
    assert d["variants"] == ["nominal"]
    assert main(["detectability", str(ROOT / "models" / "elevator_nonlinear.py")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs a linear model" in err[0] and "LinearModel" in err[0]


def test_cli_scale_variants(model, capsys):
    """--scale NAME=FACTOR[,NAME=FACTOR], repeatable: each is a variant, as detectability(variants=...)."""
    assert main(["detectability", str(MODEL), "--scale", "ka=0.75", "--scale", "ka=1.25,kp=1.1", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    ref = detectability(model, variants=[{"ka": 0.75}, {"ka": 1.25, "kp": 1.1}])
    assert d["variants"] == ["kax0.75", "kax1.25 kpx1.1"]
    for i, f in enumerate(ref.faults):
        for j, r in enumerate(ref.residuals):
            got = d["faults"][f]["min_amplitude"][r]
            assert (got == "inf") if np.isinf(ref.min_amplitude[j, i]) else got == ref.min_amplitude[j, i]
    assert main(["detectability", str(MODEL), "--scale", "ka=0.75"]) == 0
    assert "kax0.75" in capsys.readouterr().out


@pytest.mark.parametrize("argv,needle", [
    (["--scale", "ka=abc"], "--scale"),
    (["--scale", "ka"], "--scale 'ka': expected NAME=VALUE"),
    (["--scale", "kx=1.1"], "the model has no parameter 'kx'"),
    (["--scale", "ka=0"], "scale factor must be finite and > 0"),
    (["--scale", "ka=nan"], "must be finite"),
    (["--thresholds", "1,2"], "need 7 finite positive values"),
    (["--scale", "ka=1e-300"], "wcopt: error: --scale ka=1e-300: ka = 7.5e-300 (nominal 7.5 x 1e-300) is outside "
                               "the model's bounds [3.75, 11.25] mm/s/mA"),
    (["--scale", "kp=2,ka=1e300"], "--scale ka=1e+300: ka = 7.5e+300"),
])
def test_cli_bad_input_is_one_line(capsys, argv, needle):
    assert main(["detectability", str(MODEL), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err


def test_cli_refuses_the_scaled_value_that_simulate_refuses(capsys):
    """detectability --scale ka=F and simulate --parameter ka=7.5 F: the same bounds, both refused in one line."""
    for argv in (["detectability", str(MODEL), "--scale", "ka=1e-300"],
                 ["simulate", str(MODEL), "--parameter", "ka=7.5e-300"]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "outside the model's bounds [3.75, 11.25] mm/s/mA" in err[0], (argv, err)
        assert err[0].count("wcopt: error:") == 1 and err[0].count("--scale") <= 1


def test_a_scale_that_makes_an_unbounded_plant_non_finite_names_the_flag(tmp_path, capsys):
    """A model without bounds: the factor passes the bounds check, the plant it makes is refused by --scale."""
    p = tmp_path / "unbounded.py"
    p.write_text("import dataclasses, importlib.util\n"
                 f"spec = importlib.util.spec_from_file_location('paper_base', {str(MODEL)!r})\n"
                 "base = importlib.util.module_from_spec(spec)\nspec.loader.exec_module(base)\n\n"
                 "def build():\n    return dataclasses.replace(base.build(), parameter_bounds={})\n")
    for factor, needle in (("1e308", "ka = inf (nominal 7.5 x 1e+308) is not a finite number"),
                           ("1e300", "simulation diverged")):
        assert main(["detectability", str(p), "--scale", f"ka={factor}"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("wcopt: error: --scale ka=") and needle in err[0], err


def test_table_columns_never_run_together(nominal):
    """Numbers of any width are separated by at least one space; ordinary ones keep the 10-wide columns."""
    import dataclasses
    lines = nominal.format().splitlines()
    assert lines[1] == "fault  unit " + "".join(f"{r:>10}" for r in nominal.residuals)
    huge = dataclasses.replace(nominal, min_amplitude=np.full_like(nominal.min_amplitude, 1.6012345e297),
                               faults=("a_very_long_fault_name",) + nominal.faults[1:])
    rows = huge.format().splitlines()[2:2 + len(huge.faults)]
    for row in rows:
        assert row.split()[2:] == ["1.601e+297"] * len(huge.residuals), row
    assert rows[0].startswith("a_very_long_fault_name mm ")
    assert len({len(r) for r in rows}) == 1        # still a table: the columns line up


@pytest.mark.parametrize("flag", [["--ka-scale", "0.75"]])
def test_removed_flag_is_a_usage_error(capsys, flag):
    with pytest.raises(SystemExit) as e:
        main(["detectability", str(MODEL), *flag])
    assert e.value.code == 2


def test_isolation_follows_eq_19_with_dont_cares_and_ambiguity(model):
    """Judged by wcopt.evaluate.isolate between breakpoints, not by a max/min rule."""
    import dataclasses
    S = np.asarray(model.designed)
    S2 = S.copy()
    S2[:, 1] = -1                # fs2 all "don't care": it matches every pattern, so fs1 is never unique
    d = detectability(dataclasses.replace(model, designed=tuple(map(tuple, S2))))
    assert d.isolation_range[0] == (np.inf, np.inf) and "several faults" in d.isolation_note[0]
    S3 = S.copy()
    S3[S3[:, 3] == 1, 3] = 0     # fa with no must-fire residual: it can never be isolated
    d3 = detectability(dataclasses.replace(model, designed=tuple(map(tuple, S3))))
    assert d3.isolation_range[3] == (np.inf, np.inf) and "does not respond" in d3.isolation_note[3]
    assert d.isolation_range[2] == (np.inf, np.inf)              # fs3's patterns also match fs2


def test_thresholds_file_must_fit_the_model(tmp_path, capsys):
    assert main(["run", str(ROOT / "tests" / "data" / "tiny.yaml"), "--out", str(tmp_path), "--quiet",
                 "--no-report"]) == 0
    good = tmp_path / "thresholds.yaml"
    assert main(["detectability", str(MODEL), "--thresholds", str(good)]) == 0
    capsys.readouterr()
    text = good.read_text()
    for old, new, msg in (("alpha: 0.2", "alpha: 0.5", "its J_th do not apply"),
                          ("\n  r7:", "\n  r8:", "are not this model")):
        assert old in text
        bad = tmp_path / f"bad_{msg[:3]}.yaml"
        bad.write_text(text.replace(old, new, 1))
        assert main(["detectability", str(MODEL), "--thresholds", str(bad)]) == 2
        assert msg in capsys.readouterr().err
