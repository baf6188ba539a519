"""The linear adapter: contract, closed-form residuals, the nonlinear kernel's summary rules, batch independence."""

import math

import numpy as np
import pytest

from wcopt.adapter import LinearAdapter, summarize
from wcopt.contract import check_model
from wcopt.errors import SpecError
from wcopt.evaluate import narendra
from wcopt.model import load_model
from wcopt.simulate import Command, Fault, Scenario, simulate

from tests.conftest import PAPER_MODEL

A, KN = 5.0, 15.0           # filter pole [1/s]; kp * ka at nominal [1/s]
DT = 0.01


@pytest.fixture(scope="module")
def model():
    return load_model(str(PAPER_MODEL))


@pytest.fixture(scope="module")
def sim(model):
    return model.simulator()


def run_one(model, sim, duration_s=20.0, window_s=None, traces=False, seed=0, **overrides):
    P = model.parameters([overrides])
    w = None if window_s is None else np.array([window_s], dtype=float)
    return sim.run(P, [seed], duration_s, window_s=w, traces=traces)


def test_load_model_gives_an_adapter_that_meets_the_contract(model):
    assert isinstance(model, LinearAdapter)
    check_model(model, "paper_linear")
    assert model.faults == ("fs1", "fs2", "fs3", "fa")
    assert [f.name for f in model.declaration.faults] == ["fs1", "fs2", "fs3", "fa"]
    assert [f.unit for f in model.declaration.faults] == ["mm", "deg", "mm", "mA"]
    assert model.residuals == tuple(f"r{j}" for j in range(1, 8)) and model.frame_s == DT
    assert model.param_names == ("a", "kp", "ka", "kf", "command_code", "command_amplitude", "command_onset_s",
                                 "command_width_s", "fault_input", "fault_code", "fault_amplitude",
                                 "fault_onset_s", "fault_duration_s", "fault_time_constant_s", "fault_limit",
                                 "alpha", "beta", "gamma", "noise_scale")
    assert model.param_defaults["ka"] == 7.5 and model.param_defaults["fault_duration_s"] == 1e300
    assert model.param_units["command_amplitude"] == "mm"


def test_declaration(model):
    d = model.declaration
    assert [p.name for p in d.parameters] == ["a", "kp", "ka", "kf"] and d.operating_point is None
    assert [(k.name, k.fixed) for k in d.maneuvers] == [
        ("none", (("command_code", 0.0),)), ("step", (("command_code", 1.0),)),
        ("doublet", (("command_code", 2.0),))]
    assert [p.target for p in d.maneuver("doublet").parameters] == ["command_amplitude", "command_onset_s",
                                                                     "command_width_s"]
    extra = {"bias": "duration_s", "step": "duration_s", "ramp": "limit", "drift": "time_constant_s"}
    for code, (kind, x) in enumerate(extra.items(), start=1):
        k = d.fault_kind(kind)
        assert k.fixed == (("fault_code", float(code)),)
        assert [p.name for p in k.parameters] == ["amplitude", "onset_s", x]
        assert k.parameters[0].signed and k.parameters[0].target == "fault_amplitude"
        assert all(math.isfinite(p.nominal) for p in k.parameters if p.name != "onset_s")
        assert math.isnan(k.parameters[1].nominal)       # onset_s: required, no default
    assert d.fault("fa").fixed == (("fault_input", 3.0),)


def test_nominal_command_is_decoupled(model, sim):
    for cmd in ({"command_code": 1, "command_amplitude": 5.0, "command_onset_s": 1.0},
                {"command_code": 2, "command_amplitude": 3.0, "command_onset_s": 1.0, "command_width_s": 1.5}):
        out = run_one(model, sim, noise_scale=0.0, **cmd)
        assert np.all(np.abs(out.sup) < 1e-9 * cmd["command_amplitude"])
        assert not out.diverged.any() and out.r.shape == (0, 0, 0)


def closed_form_step(t, onset_s, kt):
    """r1 and r7 of a 1 mm u step on a plant with kp ka = kt (filter at KN), by partial fractions."""
    tau = np.maximum(t - onset_s, 0.0)
    shape = (np.exp(-A * tau) - np.exp(-kt * tau)) / (kt - A)
    return A * (KN - kt) / KN * shape, A * (kt - KN) * shape


def test_perturbed_ka_step_matches_closed_form(model, sim):
    out = run_one(model, sim, traces=True, noise_scale=0.0, ka=5.625, command_code=1, command_amplitude=1.0,
                  command_onset_s=1.0)
    kt = 2.0 * 5.625
    tau_peak = math.log(kt / A) / (kt - A)                       # where d/dt of the shape is zero
    peak = (math.exp(-A * tau_peak) - math.exp(-kt * tau_peak)) / (kt - A)
    peak_r1, peak_r7 = A * (KN - kt) / KN * peak, A * (KN - kt) * peak
    assert round(peak_r1, 4) == 0.0581 and round(peak_r7, 3) == 0.871
    r_max = np.abs(out.r[0]).max(axis=1)
    assert abs(r_max[0] / peak_r1 - 1) < 1e-3 and abs(r_max[6] / peak_r7 - 1) < 1e-3
    r1, r7 = closed_form_step(out.t, 1.0, kt)
    np.testing.assert_allclose(out.r[0, 0], r1, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out.r[0, 6], r7, rtol=0, atol=1e-11)
    theta = narendra(np.vstack([r1, r7]), 0.2, 0.2, 0.2, DT)
    np.testing.assert_allclose(out.sup[0, [0, 6]], theta.max(axis=1), rtol=1e-9)
    assert np.all(np.abs(out.sup[0, [2, 3, 4, 5]]) < 1e-9)


@pytest.fixture(scope="module")
def fs3_bias(model):
    """The 5 mm fs3 bias at 5 s, no noise, simulated independently of the adapter."""
    tr = simulate(model.linear, Scenario(faults=(Fault("fs3", "bias", 5.0, 5.0),)), 20.0, DT)
    return tr.t, narendra(tr.r, 0.2, 0.2, 0.2, DT)


def test_bias_window_min_and_sup_match_an_independent_trace(model, sim, fs3_bias):
    t, theta = fs3_bias
    out = run_one(model, sim, window_s=(6.0, 16.0), noise_scale=0.0, fault_code=1, fault_input=2,
                  fault_amplitude=5.0, fault_onset_s=5.0)
    win = np.flatnonzero((t >= 6.0 - 1e-9) & (t <= 16.0 + 1e-9))
    assert win[0] == 600 and win[-1] == 1600
    # the same discretization and signals: bit for bit
    np.testing.assert_array_equal(out.window_min[0], theta[:, win].min(axis=1))
    np.testing.assert_array_equal(out.sup[0], theta.max(axis=1))
    np.testing.assert_array_equal(out.window_end[0], theta[:, 1600])
    sees = [j for j, row in enumerate(model.designed) if row[2] == 1]   # S-bar column fs3: r2, r4, r5, r6
    assert sees == [1, 3, 4, 5] and np.all(out.window_min[0, sees] > 0.5) and out.sup[0, 2] == 0.0
    fired = theta >= np.array(model.thresholds)[:, None]
    first = np.where(fired.any(axis=1), t[np.argmax(fired, axis=1)], np.nan)
    np.testing.assert_array_equal(out.first_fire_s[0], first)
    assert out.detection_time_s[0] == np.nanmin(first)


def test_bias_extremum_times_match_an_independent_trace(model, sim, fs3_bias):
    t, theta = fs3_bias
    out = run_one(model, sim, window_s=(6.0, 16.0), noise_scale=0.0, fault_code=1, fault_input=2,
                  fault_amplitude=5.0, fault_onset_s=5.0)
    win = np.flatnonzero((t >= 6.0 - 1e-9) & (t <= 16.0 + 1e-9))
    np.testing.assert_array_equal(out.window_min_time_s[0], t[win][np.argmin(theta[:, win], axis=1)])
    np.testing.assert_array_equal(out.sup_time_s[0], t[np.argmax(theta, axis=1)])
    assert np.all(out.sup_time_s[0, [1, 3, 4, 5]] == 20.0)      # a bias: their theta keeps rising
    assert np.all(out.window_min_time_s[0, [1, 3, 4, 5]] == 6.0)


def kernel_loop(theta, k0, k1, thr):
    """The nonlinear kernel's per-frame summary loop (wcopt.nonlinear, numba source), one scenario at a time."""
    n, nr, nt = theta.shape
    res = {k: np.zeros((n, nr), dtype=np.int64) for k in ("sup_k", "wmin_k", "first_k")}
    res.update(sup=np.full((n, nr), -np.inf), wmin=np.full((n, nr), np.inf), wend=np.full((n, nr), np.nan))
    for b in range(n):
        for j in range(nr):
            res["wmin_k"][b, j] = res["first_k"][b, j] = -1
            for k in range(nt):
                v = theta[b, j, k]
                if v > res["sup"][b, j]:
                    res["sup"][b, j], res["sup_k"][b, j] = v, k
                if k0[b] <= k <= k1[b]:
                    if v < res["wmin"][b, j]:
                        res["wmin"][b, j], res["wmin_k"][b, j] = v, k
                    if k == k1[b]:
                        res["wend"][b, j] = v
                if res["first_k"][b, j] < 0 and v >= thr[b, j]:
                    res["first_k"][b, j] = k
    return res


def test_summary_follows_the_kernel_rules_with_ties():
    rng = np.random.default_rng(1)
    theta = rng.integers(0, 4, size=(30, 3, 12)).astype(float)     # many ties
    k0 = rng.integers(0, 14, size=30)
    k1 = np.minimum(rng.integers(-1, 14, size=30), 11)
    thr = rng.integers(1, 5, size=(30, 3)).astype(float)
    got, ref = summarize(theta, k0, k1, thr), kernel_loop(theta, k0, k1, thr)
    for key, val in ref.items():
        np.testing.assert_array_equal(got[key], val, err_msg=key)
    assert not got["diverged"].any()


MIXED = [
    {"ka": 5.625, "command_code": 1, "command_amplitude": 2.0, "command_onset_s": 0.5},
    {"ka": 9.0, "command_code": 2, "command_amplitude": -1.5, "command_onset_s": 0.3, "command_width_s": 0.4},
    {"fault_code": 1, "fault_input": 0, "fault_amplitude": 5.0, "fault_onset_s": 1.0, "fault_duration_s": 0.7},
    {"fault_code": 3, "fault_input": 3, "fault_amplitude": 31.0, "fault_onset_s": 1.0, "fault_limit": 20.0},
    {"ka": 5.625, "fault_code": 4, "fault_input": 1, "fault_amplitude": -2.85, "fault_onset_s": 0.5,
     "fault_time_constant_s": 0.3, "alpha": 0.5, "gamma": 1.0},
    {"kp": 2.5, "fault_code": 2, "fault_input": 2, "fault_amplitude": 1.0, "fault_onset_s": 1.2},
]


def test_a_scenario_does_not_depend_on_its_batch(model, sim):
    rows = [{**MIXED[i % len(MIXED)], "noise_scale": float(i % 3)} for i in range(20)]
    target = {"ka": 5.625, "command_code": 2, "command_amplitude": 1.0, "command_onset_s": 0.2,
              "command_width_s": 0.5, "fault_code": 3, "fault_input": 3, "fault_amplitude": 10.0,
              "fault_onset_s": 1.0, "noise_scale": 1.0}
    rows[7] = target
    P = model.parameters(rows)
    seeds = np.arange(20) % 4
    W = np.array([[r.get("fault_onset_s", 0.5) + 0.1, 1.9] for r in rows])
    batch = sim.run(P, seeds, 2.0, window_s=W, traces=True)
    alone = sim.run(P[7:8], seeds[7:8], 2.0, window_s=W[7:8], traces=True)
    for name in ("sup", "sup_time_s", "window_min", "window_min_time_s", "window_end", "first_fire_s",
                 "detection_time_s", "stall_count", "diverged", "r", "theta"):
        np.testing.assert_array_equal(getattr(batch, name)[7:8], getattr(alone, name), err_msg=name)
    assert not batch.diverged.any() and np.all(batch.stall_count == 0)
    assert np.isfinite(batch.window_min).all() and batch.r.shape == (20, 7, 201)
    numpy = model.simulator("numpy").run(P, seeds, 2.0, window_s=W, traces=True)
    np.testing.assert_array_equal(numpy.theta, batch.theta)


def test_absolute_parameters_equal_scales_in_simulate(model):
    sc = dict(command=Command("step", 2.0, 1.0), faults=(Fault("fa", "ramp", 3.0, 2.0, limit=4.0),))
    a = simulate(model.linear, Scenario(scales=(("ka", 0.75),), **sc), 5.0).r
    b = simulate(model.linear, Scenario(parameters=(("ka", 5.625),), **sc), 5.0).r
    np.testing.assert_array_equal(a, b)
    rt = Scenario(parameters=(("ka", 5.625),), **sc)
    assert "ka=5.625" in rt.describe()
    with pytest.raises(SpecError, match="both scaled and set"):
        simulate(model.linear, Scenario(scales=(("ka", 0.75),), parameters=(("ka", 5.625),)), 1.0)
    with pytest.raises(SpecError, match="unknown model parameter 'kx'"):
        simulate(model.linear, Scenario(parameters=(("kx", 1.0),)), 1.0)


def test_divergence_is_flagged_not_raised(model, sim):
    P = model.parameters([{"ka": -37.5, "command_code": 1, "command_amplitude": 1.0}, {}])
    out = sim.run(P, [0, 0], 20.0)
    assert out.diverged.tolist() == [True, False] and np.isfinite(out.sup[1]).all()


@pytest.mark.parametrize("column, value, message", [
    ("command_code", 3.0, "scenario 1: command_code = 3: unknown command code"),
    ("fault_code", 2.5, "scenario 1: fault_code = 2.5: unknown fault code"),
    ("fault_code", 5.0, "scenario 1: fault_code = 5: unknown fault code"),
    ("ka", math.nan, "scenario 1: parameter 'ka' is not finite"),
    ("fault_amplitude", math.inf, "scenario 1: parameter 'fault_amplitude' is not finite"),
    ("gamma", 0.0, "scenario 1: gamma = 0: gamma must be > 0"),
])
def test_invalid_values_name_the_scenario(model, sim, column, value, message):
    P = model.parameters([{}, {}])
    P[1, model.param_names.index(column)] = value
    with pytest.raises(SpecError, match=message):
        sim.run(P, [0, 0], 1.0)


def test_invalid_fault_input_and_shape(model, sim):
    P = model.parameters([{"fault_code": 1, "fault_input": 4, "fault_onset_s": 0.5}])
    with pytest.raises(SpecError, match=r"scenario 0: fault_input = 4: no such fault input"):
        sim.run(P, [0], 1.0)
    with pytest.raises(SpecError, match=r"P must have shape \(n_scenarios, 19\), got \(1, 18\)"):
        sim.run(model.parameters([{}])[:, :-1], [0], 1.0)
    with pytest.raises(SpecError, match=r"P must have shape \(n_scenarios, 19\), got \(19,\)"):
        sim.run(model.parameters([{}])[0], [0], 1.0)
    with pytest.raises(SpecError, match="scenario 0: unknown model parameter 'kx'"):
        model.parameters([{"kx": 1.0}])
