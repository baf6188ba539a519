"""The SIMD lane kernel: agreement with the numpy reference, bit-identity, packed machine code, identity."""

from pathlib import Path
import sys

import casadi as ca
import numpy as np
import pytest

pytest.importorskip("numba")
from wcopt import vecmath  # noqa: E402
from wcopt.codegen import generate_lane_source  # noqa: E402
from wcopt.lanes import LANES, inspect_machine_code, lane_layout  # noqa: E402
from wcopt.nonlinear import BatchSimulator, NonlinearModel, kernel_identity  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def transcendental_model(frame_s=0.01, n_sub=4):
    """A toy plant whose graphs use every replaced elementary function, and parameter-only work."""
    xc, xd = ca.SX.sym("xc", 2), ca.SX.sym("xd", 1)
    e, p, t = ca.SX.sym("e", 1), ca.SX.sym("p", 3), ca.SX.sym("t", 1)
    hold = ca.SX.sym("hold", 1)
    k, w, sig = p[0], p[1], p[2]
    gain = ca.exp(-k * frame_s) * ca.log(1 + k) / ca.expm1(k * frame_s)   # parameter-only: hoisted
    u = ca.sin(w * t[0]) + ca.floor(2 * ca.cos(w * t[0]))
    r = xc[0] + sig * e[0] + 0.01 * ca.atan2(xc[1], 1 + xc[0])
    init = ca.Function("init", [p], [ca.SX.zeros(2), ca.SX.zeros(1)])
    sample = ca.Function("sample", [xc, xd, e, p, t], [xd + gain, ca.vertcat(u), r])
    h = frame_s / n_sub
    f = lambda x: ca.vertcat(x[1], -k * k * x[0] - 0.5 * k * x[1] + k * k * hold[0] * ca.sin(x[0] + 1))
    k1 = f(xc)
    k2 = f(xc + h / 2 * k1)
    k3 = f(xc + h / 2 * k2)
    k4 = f(xc + h * k3)
    substep = ca.Function("substep", [xc, hold, p, t], [xc + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4),
                                                        ca.if_else(ca.fabs(xc[0]) > 1.5, 1.0, 0.0)])
    return NonlinearModel("transcendental", init, sample, substep, ("k", "w", "sigma"),
                          {"k": 8.0, "w": 3.0, "sigma": 0.05}, {"k": "1/s", "w": "rad/s", "sigma": "-"}, ("e",),
                          frame_s, n_sub, ("r",), ("f",), ((1,),), (0.8,), ("-",))


@pytest.fixture(scope="module")
def toy():
    m = transcendental_model()
    return m, BatchSimulator(m, "lanes"), BatchSimulator(m, "numpy")


def _batch(m, n, seed=0):
    rng = np.random.default_rng(seed)
    P = m.parameters([{"k": rng.uniform(2, 20), "w": rng.uniform(0.5, 6)} for _ in range(n)])
    return P, np.arange(n) + 100


def test_lanes_agree_with_numpy(toy):
    m, lanes, ref = toy
    P, seeds = _batch(m, 70)             # two blocks, the second one padded
    W = np.tile([0.5, 1.5], (70, 1))
    a = lanes.run(P, seeds, 2.0, window_s=W)
    b = ref.run(P, seeds, 2.0, window_s=W)
    for f in ("sup", "window_min", "window_end"):
        np.testing.assert_allclose(getattr(a, f), getattr(b, f), rtol=1e-11)
    np.testing.assert_array_equal(a.stall_count, b.stall_count)
    assert a.stall_count.sum() > 0
    np.testing.assert_array_equal(np.isfinite(a.first_fire_s), np.isfinite(b.first_fire_s))


def test_bits_do_not_depend_on_batch_order_or_padding(toy):
    m, lanes, _ = toy
    P, seeds = _batch(m, 70, seed=1)
    full = lanes.run(P, seeds, 1.0, traces=True)
    again = lanes.run(P, seeds, 1.0, traces=True)
    order = np.random.default_rng(2).permutation(70)
    shuffled = lanes.run(P[order], seeds[order], 1.0)
    one = lanes.run(P[37:38], seeds[37:38], 1.0)   # alone in a narrow 8-lane block, vs its lane in a wide one
    assert np.array_equal(full.sup, again.sup) and np.array_equal(full.theta, again.theta)
    assert np.array_equal(full.sup[order], shuffled.sup)
    assert np.array_equal(full.sup[37], one.sup[0])


def test_divergence_in_one_lane_leaves_the_others(toy):
    m, lanes, ref = toy
    P = m.parameters([{"k": 5.0}, {"k": -2000.0}, {"k": 9.0}])
    a, b = lanes.run(P, [1, 2, 3], 3.0), ref.run(P, [1, 2, 3], 3.0)
    assert a.diverged.tolist() == b.diverged.tolist() == [False, True, False]
    np.testing.assert_allclose(a.sup[[0, 2]], b.sup[[0, 2]], rtol=1e-11)
    np.testing.assert_array_equal(a.stall_count, b.stall_count)


def test_lane_loops_compile_to_packed_instructions(toy):
    """A regression to scalar code (a libm call, an aliasing check) shows as scalar instructions."""
    _, lanes, _ = toy
    mc = inspect_machine_code(sys.modules[lanes._kernel.py_func.__module__].__file__)
    assert mc.functions == ("sample_l", "substep_l", "noise_l")
    assert all(s == 0 for s in mc.scalar), mc
    assert all(p > 20 for p in mc.packed) and min(mc.widest_bits) >= 256, mc


def test_parameter_only_work_is_hoisted():
    m = transcendental_model()
    lay = lane_layout((2, 1, 1, 1, 1), 3, 0, 0, lanes=8)
    src = generate_lane_source(m.sample, "s", 8, (lay.row("XC"), lay.row("XD"), lay.row("E"), lay.row("P"),
                                                  lay.row("T")),
                               (lay.row("XD2"), lay.row("HOLD"), lay.row("R"), lay.row("TH")), hoist_input=3,
                               hoist_row=lay.n_rows)
    assert src.n_hoisted_ops >= 6 and src.n_hoisted_rows == 1       # gain: exp, log, expm1 ... one value
    assert "_vm.exp" in src.hoisted and "_vm.exp(" not in src.frame and "_vm.sin" in src.frame
    assert "math." not in src.frame


def test_lane_source_matches_casadi():
    x = ca.SX.sym("x", 3)
    p = ca.SX.sym("p", 2)
    y = ca.vertcat(ca.sin(x[0]) * ca.exp(-p[0] ** 2) + ca.atan2(x[2], x[0]), ca.log(1 + p[1] ** 2) * x[1],
                   ca.if_else(x[0] > x[1], ca.expm1(x[2]), ca.floor(x[1] * 3)))
    f = ca.Function("f", [x, p], [y])
    L = 16
    src = generate_lane_source(f, "f_l", L, (0, 3), (5,), hoist_input=1, hoist_row=8)
    import numba
    ns = {"math": __import__("math"), "_vm": vecmath}
    exec(src.frame + "\n" + src.hoisted, ns)
    frame, hoisted = numba.njit(ns["f_l"]), numba.njit(ns["f_l_hoisted"])
    rng = np.random.default_rng(4)
    B = np.zeros(12 * L)
    B[:5 * L] = rng.normal(size=5 * L) * 2
    hoisted(B)
    frame(B)
    for lane in range(L):
        ref = np.asarray(f(B[[0 * L + lane, 1 * L + lane, 2 * L + lane]], B[[3 * L + lane, 4 * L + lane]])).ravel()
        np.testing.assert_allclose(B[[(5 + i) * L + lane for i in range(3)]], ref, rtol=1e-14, atol=1e-15)


def test_identity_names_engine_width_functions_and_cpu():
    m = transcendental_model()
    ident = kernel_identity(m, "lanes")
    from wcopt.nonlinear import SMALL_LANES
    assert ident.startswith(f"lanes L{LANES}+{SMALL_LANES} {vecmath.VERSION} ") and len(ident) < 80
    assert kernel_identity(m) == ident == BatchSimulator(m, "lanes").identity
    others = {kernel_identity(m, "numba"), kernel_identity(m, "numpy")}
    assert ident not in others and len(others) == 2


def test_elevator_lanes_agree_with_numpy_and_count_the_same_stalls():
    """The real model, short: a 2 g pull-up at approach with 30 % pressure and twice the hinge load
    stalls the actuator; a bias fires residuals."""
    from wcopt.model import import_model_file
    en = import_model_file(ROOT / "models" / "elevator_nonlinear.py")
    m = en.build()
    op = en.operating_point_parameters(300.0, 70.0)
    weak = dict(en.operating_point_parameters(300.0, 70.0, dP_scale=0.3), load_scale=2.0)
    ov = [dict(weak, **en.maneuver_parameters("pullup", n_z=2.0, onset_s=0.1, duration_s=2.0, ramp_s=0.2)),
          dict(op, **en.fault_parameters("bias", 0, amplitude=5.0, onset_s=0.5)),
          dict(en.maneuver_parameters("doublet", amplitude_rad_s=0.05, onset_s=0.2, width_s=0.5), ka_scale=0.8)]
    P, seeds, W = m.parameters(ov), np.array([1, 2, 3]), np.tile([0.5, 1.5], (3, 1))
    a = BatchSimulator(m, "lanes").run(P, seeds, 1.5, window_s=W)
    b = BatchSimulator(m, "numpy").run(P, seeds, 1.5, window_s=W)
    np.testing.assert_allclose(a.sup, b.sup, rtol=1e-9)
    np.testing.assert_allclose(a.window_min, b.window_min, rtol=1e-9)
    np.testing.assert_array_equal(a.stall_count, b.stall_count)
    np.testing.assert_array_equal(np.isfinite(a.first_fire_s), np.isfinite(b.first_fire_s))
    assert a.stall_count[0] > 0 and np.isfinite(a.first_fire_s[1]).any()
