"""The fused linear pass (simulation, theta and summaries in one compiled loop) against the per-scenario path.

The reference is the path the adapter took before: a Scenario per row, the
input record of :meth:`Simulator.inputs`, :func:`_lsim_batch`,
:func:`wcopt.evaluate.narendra` (scipy's ``lfilter``) and :func:`summarize`,
whose theta is also checked against a plain Python recursion of eq. (16).
"""

import dataclasses

import numpy as np
import pytest

from wcopt.model import load_model
from wcopt.linear import simulate as lsim

from tests.conftest import PAPER_MODEL

pytestmark = pytest.mark.skipif(lsim._summary_kernel is None, reason="the fused pass needs numba")


@pytest.fixture(scope="module")
def model():
    return load_model(str(PAPER_MODEL))


def random_batch(model, n, seed):
    """Every command and fault kind, several plants, weights, noise scales, windows and caps."""
    rng = np.random.default_rng(seed)
    col = {name: i for i, name in enumerate(model.param_names)}
    P = np.tile([model.param_defaults[name] for name in model.param_names], (n, 1))
    P[:, col["ka"]] = rng.choice(rng.uniform(5.625, 9.375, 9), n)
    P[:, col["kp"]] = rng.choice([P[0, col["kp"]], 1.7], n)
    for name, values in (("command_code", [0, 1, 2]), ("fault_code", [0, 1, 2, 3, 4]), ("fault_input", [0, 1, 2, 3]),
                         ("noise_scale", [0.0, 1.0, 2.5]), ("gamma", [0.2, 0.7]), ("alpha", [0.0, 0.2]),
                         ("beta", [0.0, 0.2]), ("fault_limit", [1e300, 7.0, 2.0]),
                         ("fault_duration_s", [1e300, 3.0])):
        P[:, col[name]] = rng.choice(values, n)
    P[:, col["command_amplitude"]] = rng.uniform(-5, 5, n)
    P[:, col["command_onset_s"]] = rng.uniform(0, 3, n)
    P[:, col["command_width_s"]] = rng.uniform(0.3, 2, n)
    P[:, col["fault_amplitude"]] = rng.uniform(-30, 30, n)
    P[:, col["fault_onset_s"]] = rng.uniform(0, 10, n)
    P[:, col["fault_time_constant_s"]] = rng.uniform(0.2, 3, n)
    window = np.column_stack([rng.uniform(0, 5, n), rng.uniform(5, 25, n)])
    window[::5] = np.nan
    return P, rng.integers(0, 6, n), window, rng.uniform(0, 2, (n, len(model.residuals)))


def fields(out):
    return {f.name: getattr(out, f.name) for f in dataclasses.fields(out) if isinstance(getattr(out, f.name), np.ndarray)}


def assert_same_bits(a, b):
    for name, x in fields(a).items():
        y = fields(b)[name]
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert np.array_equal(x.view(np.uint8), y.view(np.uint8)), name     # bits, nan and signed zero included


@pytest.mark.parametrize("seed", [0, 1])
def test_fused_pass_gives_the_bits_of_the_per_scenario_path(model, seed):
    P, seeds, window, thr = random_batch(model, 120, seed)
    fused, reference = model.simulator(), model.simulator()
    reference.fused = False
    assert fused.fused
    assert_same_bits(fused.run(P, seeds, 20.0, window, thr), reference.run(P, seeds, 20.0, window, thr))


def test_a_scenario_alone_gives_its_bits_in_a_batch(model):
    P, seeds, window, thr = random_batch(model, 37, 3)
    sim = model.simulator()
    batch = fields(sim.run(P, seeds, 20.0, window, thr))
    for b in (0, 8, 17, 36):                # lanes 0 and 1 of blocks, the last, partial block
        alone = fields(sim.run(P[b:b + 1], seeds[b:b + 1], 20.0, window[b:b + 1], thr[b:b + 1]))
        for name, x in alone.items():
            if batch[name].ndim and batch[name].shape[0] == P.shape[0]:
                assert np.array_equal(np.atleast_1d(x[0]).view(np.uint8), np.atleast_1d(batch[name][b]).view(np.uint8)), name


def test_theta_follows_eq_16_recursion(model):
    """The sup of theta equals a plain recursion of eq. (16) over the traces' residuals (independent of lfilter)."""
    P, seeds, window, thr = random_batch(model, 6, 4)
    sim = model.simulator()
    out, tr = sim.run(P, seeds, 20.0, window, thr), sim.run(P, seeds, 20.0, window, thr, traces=True)
    col = {name: i for i, name in enumerate(model.param_names)}
    for b in range(P.shape[0]):
        alpha, beta, gamma = (P[b, col[k]] for k in ("alpha", "beta", "gamma"))
        w = np.exp(-gamma * model.frame_s)
        c = (1 - w) / gamma
        for i in range(len(model.residuals)):
            z, best = 0.0, -np.inf
            for rk in tr.r[b, i]:
                best = max(best, alpha * abs(rk) + beta * z)
                z = w * z + c * abs(rk)
            assert out.sup[b, i] == pytest.approx(best, rel=1e-12, abs=1e-300)


def test_overflow_is_flagged_as_the_per_scenario_path_flags_it(model):
    """A state that overflows (a 1e308 actuator bias) and a theta that does (alpha 1e308): same frames, same bits."""
    P, seeds, window, thr = random_batch(model, 10, 5)
    col = {name: i for i, name in enumerate(model.param_names)}
    P[3, [col["fault_code"], col["fault_input"], col["fault_amplitude"], col["fault_onset_s"]]] = 1, 3, 1e308, 2.0
    P[5, col["alpha"]] = 1e308
    fused, reference = model.simulator(), model.simulator()
    reference.fused = False
    a, b = fused.run(P, seeds, 20.0, window, thr), reference.run(P, seeds, 20.0, window, thr)
    assert a.diverged[3] and a.diverged[5] and not a.diverged[[0, 1, 2, 4]].any()
    assert_same_bits(a, b)


def test_sparse_terms_keep_every_entry_nonzero_in_some_system():
    M = np.zeros((2, 3, 4))
    M[0, 0, 1], M[1, 0, 3], M[1, 2, 0] = 1.0, -2.0, 3.0
    rows, cols = lsim._sparse_terms(M)
    assert list(zip(rows, cols)) == [(0, 1), (0, 3), (2, 0)]
