"""The at-rest checks of a nonlinear model (wcopt.kernel.rest)."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from wcopt.kernel.rest import REST_RELATIVE, frame_jacobian, growth_problems, rest_problems, rest_run
from wcopt.model.loader import import_model_file, load_model

DATA = Path(__file__).resolve().parent / "data"
NL = import_model_file(DATA / "nl_mistakes.py")
ROOT = DATA.parents[1]


def test_the_frame_map_is_rk4_and_the_replica_in_closed_form():
    """Servo x' = k (u - x), RK4 with n substeps of h: d x+/d x = R(-k h)^n, R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24;
    the replica x_hat+ = w x_hat + (1 - w) u: d/d x_hat = exp(-k T); r = y - x_hat: R = [1, -1]."""
    m = NL.build()
    lin = frame_jacobian(m)
    J, R = lin.J, lin.R
    assert lin.noise_gain == 0.0
    k, h = m.param_defaults["k"], NL.FRAME_S / NL.N_SUB
    z = -k * h
    rk4 = (1 + z + z ** 2 / 2 + z ** 3 / 6 + z ** 4 / 24) ** NL.N_SUB
    np.testing.assert_allclose(J, [[rk4, 0.0], [0.0, math.exp(-k * NL.FRAME_S)]], rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(R, [[1.0, -1.0]])
    assert growth_problems(m) == []


def test_a_model_not_at_rest_may_say_why_or_state_its_tolerance():
    m = NL.not_at_rest()
    run = rest_run(m)
    assert run.peak[0] == pytest.approx(1.0) and run.peak_time_s[0] == 0.0 and math.isnan(run.diverged_at_s)
    assert run.tolerance[0] == pytest.approx(REST_RELATIVE * 0.1)
    assert rest_problems(m)
    assert rest_problems(dataclasses.replace(m, rest_note="starts displaced on purpose")) == []
    assert rest_problems(dataclasses.replace(m, rest_tolerance=(1.5,))) == []
    assert "one number >= 0 per residual" in rest_problems(dataclasses.replace(m, rest_tolerance=(1.0, 2.0)))[0]


def test_the_note_does_not_hide_a_growing_mode():
    m = dataclasses.replace(NL.unstable_filter(), rest_note="whatever")
    assert "growing as exp(2 1/s * t)" in rest_problems(m)[0]


@pytest.mark.parametrize("ref", ["models/elevator_nonlinear.py", "models/ema.py"])
def test_the_example_models_are_at_rest_and_nothing_grows(ref):
    m = load_model(str(ROOT / ref))          # load_model runs the checks; here the figures behind them
    run = rest_run(m)
    assert np.all(run.peak <= run.tolerance) and math.isnan(run.diverged_at_s)
    J = frame_jacobian(m).J
    assert np.max(np.abs(np.linalg.eigvals(J))) <= 1 + 1e-9
