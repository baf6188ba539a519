"""The batched nonlinear engine on a toy casadi model with a closed-form answer."""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from wcopt.errors import SimulationError, SpecError
from wcopt.nonlinear import BatchSimulator, NonlinearModel


def rk4(f, x, u, h):
    k1 = f(x, u)
    k2 = f(x + h / 2 * k1, u)
    k3 = f(x + h / 2 * k2, u)
    k4 = f(x + h * k3, u)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def toy_model(frame_s=0.01, n_sub=10):
    """x' = -k x + k u with u a step held per frame; r = x + sigma e; theta = |r| (alpha 1, beta 0)."""
    xc, xd = ca.SX.sym("xc", 1), ca.SX.sym("xd", 1)
    e, p, t = ca.SX.sym("e", 1), ca.SX.sym("p", 4), ca.SX.sym("t", 1)
    k, U, t0, sig = p[0], p[1], p[2], p[3]
    hold = ca.SX.sym("hold", 1)
    u = ca.if_else(t >= t0, U, 0.0)
    r = xc[0] + sig * e[0]
    init = ca.Function("init", [p], [ca.SX.zeros(1), ca.SX.zeros(1)])
    sample = ca.Function("sample", [xc, xd, e, p, t], [xd + 1, ca.vertcat(u), r])
    f = lambda x, uu: -k * x + k * uu
    h = frame_s / n_sub
    sub = ca.Function("substep", [xc, hold, p, t], [rk4(f, xc, hold[0], h), ca.if_else(ca.fabs(xc[0]) > 100, 1.0, 0.0)])
    return NonlinearModel("toy", init, sample, sub, ("k", "U", "t0", "sigma", "alpha", "beta"),
                          {"k": 15.0, "U": 1.0, "t0": 0.5, "sigma": 0.0, "alpha": 1.0, "beta": 0.0},
                          {"k": "1/s", "U": "mm", "t0": "s", "sigma": "mm", "alpha": "-", "beta": "1/s"},
                          ("e",), frame_s, n_sub, ("r",), ("f",), ((1,),), (0.5,), ("mm",))


@pytest.fixture(scope="module", params=["lanes", "numba", "numpy"])
def sim(request):
    return BatchSimulator(toy_model(), engine=request.param)


def test_step_response_matches_closed_form(sim):
    m = sim.model
    P = m.parameters([{"k": 15.0, "U": 2.0}, {"k": 5.0, "U": -1.0}])
    out = sim.run(P, seeds=[1, 1], duration_s=3.0, traces=True)
    t = out.t
    for b, (k, U) in enumerate(((15.0, 2.0), (5.0, -1.0))):
        # the command switches at the first frame >= t0 and is held over the frame
        ton = np.ceil(0.5 / 0.01 - 1e-9) * 0.01
        x = np.where(t >= ton, U * (1 - np.exp(-k * np.maximum(t - ton, 0))), 0.0)
        np.testing.assert_allclose(out.r[b, 0], x, atol=1e-9)
        assert out.sup[b, 0] == pytest.approx(abs(x).max(), abs=1e-9)
    assert out.first_fire_s[0, 0] == pytest.approx(0.5 + np.log(4 / 3) / 15, abs=0.011)   # |x| >= 0.5
    assert np.isnan(out.first_fire_s[1, 0]) or out.first_fire_s[1, 0] > 0.5


def test_contract_types_are_the_engine_s(sim):
    """The simulator returns the contract's BatchOutput; wcopt.nonlinear re-exports it and Scenario."""
    import wcopt.contract as contract
    import wcopt.nonlinear as nonlinear
    assert nonlinear.BatchOutput is contract.BatchOutput and nonlinear.Scenario is contract.Scenario
    m = sim.model
    assert isinstance(m.simulator(sim.engine), BatchSimulator) and m.simulator(sim.engine).engine == sim.engine
    out = sim.run(m.parameters([{}]), [1], 1.0)
    assert isinstance(out, contract.BatchOutput) and out.sup.shape == (1, 1) and out.r.shape == (0, 0, 0)


@pytest.mark.parametrize("engine", ["lanes", "numba"])
def test_engines_agree(engine):
    m = toy_model()
    P = m.parameters([{"k": k, "U": U, "sigma": 0.1} for k in (3.0, 15.0) for U in (-2.0, 1.0)])
    a = BatchSimulator(m, engine).run(P, [3, 4, 5, 6], 2.0, window_s=np.tile([1.0, 1.5], (4, 1)))
    b = BatchSimulator(m, "numpy").run(P, [3, 4, 5, 6], 2.0, window_s=np.tile([1.0, 1.5], (4, 1)))
    for f in ("sup", "window_min", "window_end"):
        np.testing.assert_allclose(getattr(a, f), getattr(b, f), rtol=1e-11)
    np.testing.assert_array_equal(a.sup_time_s, b.sup_time_s)
    np.testing.assert_array_equal(a.window_min_time_s, b.window_min_time_s)


def test_default_engine_is_lanes():
    assert BatchSimulator(toy_model()).engine == "lanes"
    with pytest.raises(SpecError, match="unknown engine"):
        BatchSimulator(toy_model(), "simd")


@pytest.mark.parametrize("engine", ["lanes", "numba"])
def test_scenario_independent_of_batch(engine):
    m = toy_model()
    sim = BatchSimulator(m, engine)
    P = m.parameters([{"k": k, "sigma": 0.2} for k in (3.0, 7.0, 15.0)])
    full = sim.run(P, [9, 10, 11], 2.0)
    one = sim.run(P[1:2], [10], 2.0)
    assert np.array_equal(full.sup[1], one.sup[0])


def test_window_and_bad_input(sim):
    m = sim.model
    P = m.parameters([{}])
    out = sim.run(P, [1], 2.0, window_s=[[1.0, 1.5]])
    assert out.window_min[0, 0] <= out.window_end[0, 0] <= out.sup[0, 0]
    with pytest.raises(SpecError, match="starts after the horizon"):
        sim.run(P, [1], 2.0, window_s=[[5.0, 6.0]])
    with pytest.raises(SpecError, match="not finite"):
        m.parameters([{"k": float("nan")}])
    with pytest.raises(SpecError, match="unknown model parameter"):
        m.parameters([{"kk": 1.0}])


def test_window_minimum_time(sim):
    """|x| of a step response rises monotonically, so the window minimum is at the window's first frame;
    with the command switched off inside the window (t0 after it starts: x = 0 until then) it is at 0."""
    m = sim.model
    P = m.parameters([{"k": 5.0, "t0": 0.2}, {"k": 5.0, "t0": 1.3}])
    out = sim.run(P, [1, 1], 2.0, window_s=[[1.004, 1.8], [1.0, 1.8]], traces=True)
    assert out.window_min_time_s[0, 0] == pytest.approx(1.01, abs=1e-12)   # first frame >= 1.004 s
    ton = 0.2
    assert out.window_min[0, 0] == pytest.approx(1 - np.exp(-5.0 * (1.01 - ton)), abs=1e-9)
    assert out.window_min[1, 0] == 0.0 and out.window_min_time_s[1, 0] == pytest.approx(1.0, abs=1e-12)
    k = int(round(out.window_min_time_s[0, 0] / 0.01))
    assert out.theta[0, 0, k] == out.window_min[0, 0]
    none = sim.run(P[:1], [1], 2.0)
    assert np.isnan(none.window_min_time_s).all()


def test_divergence_is_flagged_not_dropped(sim):
    m = sim.model
    P = m.parameters([{"k": 15.0}, {"k": -400.0}, {"k": 5.0}])   # the second one blows up
    out = sim.run(P, [1, 1, 1], 5.0)
    assert out.diverged.tolist() == [False, True, False]
    assert out.stall_count[1] > 0                 # the toy flags |x| > 100 as "stall"
    with pytest.raises(SimulationError, match="scenario 1"):
        sim.check(out)


_PROBE = textwrap.dedent("""
    import hashlib, sys
    import numpy as np
    from wcopt.model import load_model
    from wcopt.nonlinear import BatchSimulator
    m = load_model(sys.argv[1])
    sim = m.simulator()
    assert isinstance(sim, BatchSimulator) and sim.engine == "lanes"
    P = np.tile([m.param_defaults[n] for n in m.param_names], (4, 1))
    P[:, m.param_names.index("ka_scale")] = [0.75, 0.9, 1.1, 1.25]
    out = sim.run(P, [1, 2, 3, 4], 3.0, window_s=np.tile([1.0, 2.5], (4, 1)))
    digest = hashlib.sha256(out.sup.tobytes() + out.window_min.tobytes()).hexdigest()
    print(sum(sim._kernel.stats.cache_hits.values()), sum(sim._kernel.stats.cache_misses.values()), digest)
""")


def test_every_process_computes_the_same_bits(tmp_path):
    """A process that finds the kernel cache cold gets the same bits as every later one.

    numba's freshly compiled parallel code can differ in the last bit from the
    same code loaded from its disk cache (it did for the elevator model), so the
    kernel is compiled in a child process and always run as loaded from the cache.
    """
    pytest.importorskip("numba")
    model = Path(__file__).resolve().parents[1] / "models" / "elevator_nonlinear.py"
    env = dict(os.environ, WCOPT_CACHE=str(tmp_path))

    def probe():
        res = subprocess.run([sys.executable, "-c", _PROBE, str(model)], env=env, capture_output=True, text=True,
                             timeout=600)
        assert res.returncode == 0, res.stderr[-3000:]
        hits, misses, digest = res.stdout.split()
        return int(hits), int(misses), digest

    cold, warm = probe(), probe()
    assert cold[:2] == warm[:2] == (1, 0)     # both ran the kernel as loaded from the disk cache
    assert cold[2] == warm[2]


@pytest.mark.parametrize("engine", ["lanes", "numba"])
def test_one_kernel_signature_whatever_the_input_layout(engine):
    """Every call must hit the one signature loaded from the disk cache; a second one would be
    compiled afresh in this process (and could differ in the last bit)."""
    pytest.importorskip("numba")
    m = toy_model()
    sim = BatchSimulator(m, engine)
    P = np.asfortranarray(m.parameters([{"k": 3.0}, {"k": 5.0}, {"k": 7.0}]))
    sim.run(P[::2], np.arange(6)[::3], 1.0, window_s=np.tile([0.2, 0.8], (2, 1))[:, ::1],
            thresholds=np.array([0.5, 0.1])[:1], traces=np.bool_(True))
    sim.run(P, [1, 2, 3], 1.0)
    assert len(sim._kernel.signatures) == 1


def test_a_planted_lane_kernel_in_a_shared_cache_is_not_run(tmp_path, monkeypatch, capsys):
    """The issue's case: a line added to a cached lane kernel file (another user's, when run as root)
    in a 0777 cache folder. It is not run: the kernel is compiled into a private cache, with one
    warning line, and gives the numpy engine's results. Pays one child compile (~25 s): the 8-lane
    kernel serves as the wide one too. The numba engine's kernel takes the same path (_load_kernel)."""
    engine = "lanes"
    import hashlib
    from wcopt import lanes, nonlinear
    pytest.importorskip("numba")
    m = toy_model()
    monkeypatch.setattr(lanes, "LANES", nonlinear.SMALL_LANES)     # one kernel to compile, not two
    shared = tmp_path / "shared"
    (shared / "kernels").mkdir(parents=True)
    marker = tmp_path / "planted-code-ran"
    for lanes_n in (None, nonlinear.SMALL_LANES):
        text, stem, _ = nonlinear._kernel_text(m, engine, lanes_n)
        name = f"{stem}_{hashlib.sha256(text.encode()).hexdigest()[:20]}"
        planted = shared / "kernels" / f"{name}.py"
        planted.write_text(text + f"\nopen({str(marker)!r}, 'w').close()\n")
        if os.geteuid() == 0:
            os.chown(planted, 65534, 65534)
        monkeypatch.delitem(sys.modules, f"wcopt_kernel_{name}", raising=False)
    for folder in (shared, shared / "kernels"):
        folder.chmod(0o777)
    monkeypatch.setenv("WCOPT_CACHE", str(shared))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    sim = BatchSimulator(m, engine)
    assert not marker.exists()
    warned = [line for line in capsys.readouterr().err.splitlines() if line.startswith("wcopt: warning:")]
    assert len(warned) == 1 and f"cache {shared} passed over" in warned[0] and "(mode 777)" in warned[0]
    assert Path(sim._kernel.py_func.__code__.co_filename).parents[1] == tmp_path / "xdg" / "wcopt"
    P = m.parameters([{"k": k, "U": U, "sigma": 0.1} for k in (3.0, 15.0) for U in (-2.0, 1.0)])
    got = sim.run(P, [3, 4, 5, 6], 1.0)
    ref = BatchSimulator(m, "numpy").run(P, [3, 4, 5, 6], 1.0)
    np.testing.assert_allclose(got.sup, ref.sup, rtol=1e-11)
    assert sum(sim._kernel.stats.cache_hits.values()) == 1       # compiled in the child, loaded from its cache


def test_kernel_identity_survives_the_cache_checks(monkeypatch):
    """The compiled kernels' identity (part of every store's hash) is what it was before the kernel cache
    was verified by content (issue 18): stores resume. Pinned on this CPU-free text for casadi 3.8.2 (another
    casadi may order the operations otherwise); a change of wcopt.rng, wcopt.vecmath or the lane kernel changes
    it, and stored nonlinear values with it. Re-pinned on purpose in issue 20: the kernels now apply eq. (16)
    themselves (wcopt.kernel.evaluation), so every nonlinear kernel's text changed."""
    import numba
    from wcopt import nonlinear
    if ca.__version__ != "3.8.2":
        pytest.skip(f"pinned for casadi 3.8.2, not {ca.__version__}")
    monkeypatch.setattr(nonlinear, "_host_cpu", lambda: "testcpu 000000000000")
    monkeypatch.setattr(numba, "__version__", "0.0.0")
    m = toy_model()
    assert nonlinear.kernel_identity(m, "lanes") == "lanes L64+8 vecmath-1 testcpu 39086a592fb8f910"
    assert nonlinear.kernel_identity(m, "numba") == "numba scalar libm testcpu b1a782fbd9be4633"
