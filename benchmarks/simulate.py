"""Benchmark the batched nonlinear simulator, side by side in one run.

Runs the same scenarios (the elevator actuator in the RCAM loop, RK4 at 1 ms
for the actuator, FDI at 10 ms, 20 s, 7 residuals) through:

1. the SIMD lane kernel (engine ``lanes``: blocks of L scenarios as vector lanes);
2. the scalar kernel (engine ``numba``: generated numba code, parallel over scenarios);
3. the numpy simulation vectorized across scenarios (same generated code; the reference);
4. scipy ``solve_ivp`` one scenario at a time (DOP853, rtol 1e-11, the
   actuator integrated frame by frame with the same held inputs).

It checks that they agree (sup theta, window minimum, stall counts, which
residuals fire), that the lane kernel is bit-identical run to run, in another
process and whatever the batch's size, order and padding, prints scenarios per
second and the ratios, the share of the machine's SIMD limit, the memory of a
10,000-scenario batch, and with ``--asm`` the packed share of the lane loops'
machine code.

Usage: ``python benchmarks/simulate.py [--n 4000] [--n-numpy 1000] [--n-ivp 2] [--asm]``
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import hashlib
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

ROOT = Path(__file__).resolve().parents[1]


def load_model_module():
    """The model file's module (its helpers and build()), through wcopt's one importer of model files."""
    from wcopt.model import import_model_file
    return import_model_file(ROOT / "models" / "elevator_nonlinear.py")


def scenarios(en, model, n, seed=0, duration_s=20.0):
    """A mix: ka +-25 %, doublets and 3-2-1-1s, a third with a sensor bias (at 5 s, or mid-horizon if shorter)."""
    rng = np.random.default_rng(seed)
    onset = min(5.0, duration_s / 2)
    ov = []
    for i in range(n):
        d = {"ka_scale": rng.uniform(0.75, 1.25)}
        d.update(en.maneuver_parameters(["doublet", "3211"][i % 2], amplitude_rad_s=rng.uniform(0.01, 0.05)))
        if i % 3 == 1:
            d.update(en.fault_parameters("bias", int(rng.integers(3)), amplitude=rng.uniform(1, 5), onset_s=onset))
        ov.append(d)
    return model.parameters(ov), np.arange(n) + 1


def windows(n, duration_s=20.0):
    """Detection windows: from the fault onset (5 s, or mid-horizon) for 5 s."""
    onset = min(5.0, duration_s / 2)
    return np.tile([onset, min(duration_s, onset + 5.0)], (n, 1))


def digest(out):
    """sha256 of a batch's summaries (their bits)."""
    return hashlib.sha256(b"".join(np.ascontiguousarray(a).tobytes() for a in
                                   (out.sup, out.window_min, out.first_fire_s, out.stall_count))).hexdigest()[:16]


_PROBE = """
import sys
sys.path.insert(0, sys.argv[1])
from simulate import load_model_module, scenarios, windows, digest
from wcopt.nonlinear import BatchSimulator
en = load_model_module(); model = en.build()
n, T = int(sys.argv[2]), float(sys.argv[3])
P, seeds = scenarios(en, model, n, duration_s=T)
print(digest(BatchSimulator(model, "lanes").run(P, seeds, T, window_s=windows(n, T))))
"""


def reproducibility(lanes, P, seeds, T, n):
    """Bit-identity of the lane kernel: rerun, reversed order, a batch of another size (other padding),
    another process. Returns a dict of booleans."""
    W = windows(n, T)
    a = lanes.run(P[:n], seeds[:n], T, window_s=W)
    b = lanes.run(P[:n], seeds[:n], T, window_s=W)
    rev = lanes.run(P[:n][::-1], seeds[:n][::-1], T, window_s=W)
    m = n - 5 if n > 5 else n
    part = lanes.run(P[:m], seeds[:m], T, window_s=W[:m])
    res = subprocess.run([sys.executable, "-c", _PROBE, str(Path(__file__).parent), str(n), str(T)],
                         capture_output=True, text=True)
    same = lambda x, y: all(np.array_equal(getattr(x, f), getattr(y, f), equal_nan=True)
                            for f in ("sup", "window_min", "first_fire_s", "stall_count"))
    return {"run to run": same(a, b),
            "reversed order": np.array_equal(a.sup[::-1], rev.sup) and np.array_equal(a.window_min[::-1], rev.window_min),
            f"batch of {m} (other padding)": np.array_equal(a.sup[:m], part.sup)
            and np.array_equal(a.window_min[:m], part.window_min),
            "another process": res.returncode == 0 and res.stdout.split()[-1] == digest(a)}


def solve_ivp_one(en, model, p, seed, duration_s):
    """Reference: the sample function by casadi, the actuator ODE by solve_ivp per frame."""
    from wcopt.rng import normal_array
    init, sample, _, rhs = en.build_functions(model.frame_s, model.n_substeps)
    xc, xd = (np.array(v).ravel() for v in init(p))
    n_frames = int(round(duration_s / model.frame_s)) + 1
    sup = np.full(len(model.residuals), -np.inf)
    ne = len(model.noise_names)
    for k in range(n_frames):
        t = k * model.frame_s
        e = normal_array(seed, k, np.arange(ne))
        xd_next, hold, r, th = (np.array(v).ravel() for v in sample(xc, xd, e, p, t))
        sup = np.maximum(sup, th)
        xd = xd_next
        sol = solve_ivp(lambda tt, x: np.array(rhs(x, hold, p, t)).ravel(), (t, t + model.frame_s), xc,
                        method="DOP853", rtol=1e-11, atol=1e-12)
        xc = sol.y[:, -1]
    return sup


def flop_ceiling():
    """Measured GFLOP/s (all threads): scalar code with independent chains, and SIMD code.

    The generated kernel is scalar straight-line code per scenario, so the
    scalar figure is its ceiling; the SIMD figure is what lock-step lanes
    across scenarios could reach on this CPU.
    """
    import numba

    @numba.njit(parallel=True)
    def scalar(x, reps):          # 4 independent multiply-add chains per element, no reassociation
        out = np.zeros_like(x)
        for i in numba.prange(x.size):
            a, b, c, d = x[i], x[i] + 1, x[i] + 2, x[i] + 3
            for _ in range(reps):
                a = a * 0.999 + 0.5
                b = b * 0.999 + 0.5
                c = c * 0.999 + 0.5
                d = d * 0.999 + 0.5
            out[i] = a + b + c + d
        return out

    @numba.njit(parallel=True, fastmath=True)
    def simd(x, reps):            # elementwise over a cache-resident block: vectorized by LLVM
        n = x.size
        out = np.zeros_like(x)
        for blk in numba.prange(n // 256):
            y = x[blk * 256:(blk + 1) * 256].copy()
            for _ in range(reps):
                for j in range(256):
                    y[j] = y[j] * 0.999 + 0.5
            out[blk * 256:(blk + 1) * 256] = y
        return out

    x = np.random.default_rng(0).random(1 << 14)
    res = []
    for f, flops_per in ((scalar, 8.0), (simd, 2.0)):
        f(x, 4)
        reps = 20000
        t0 = time.perf_counter()
        f(x, reps)
        res.append(flops_per * x.size * reps / (time.perf_counter() - t0) / 1e9)
    return tuple(res)


def lanes_hoisted(sim):
    """Operations per frame the lane kernel hoists out of the time loop (from its source's header)."""
    import re
    text = Path(sys.modules[sim._kernel.py_func.__module__].__file__).read_text()
    m = re.search(r"sample (\d+) \((\d+) hoisted\), substep (\d+) \((\d+) hoisted\)", text)
    return int(m.group(2)) + sim.model.n_substeps * int(m.group(4)) if m else 0


from machine import cpu_name  # noqa: E402  (benchmarks/machine.py)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000, help="scenarios for the batched simulator")
    ap.add_argument("--n-numpy", type=int, default=500, help="scenarios for the numpy reference")
    ap.add_argument("--n-ivp", type=int, default=2, help="scenarios for solve_ivp")
    ap.add_argument("--duration", type=float, default=20.0, help="horizon [s]")
    ap.add_argument("--memory-n", type=int, default=10000, help="scenarios of the memory test (0: skip)")
    ap.add_argument("--asm", action="store_true", help="count packed instructions in the lane loops (compiles, ~10 s)")
    args = ap.parse_args(argv)

    import numba
    from wcopt.nonlinear import BatchSimulator

    en = load_model_module()
    model = en.build()
    T = args.duration
    P, seeds = scenarios(en, model, max(args.n, args.n_numpy, args.n_ivp), duration_s=T)
    print(f"machine: {cpu_name()}, {os.cpu_count()} cores, numba {numba.__version__} "
          f"({numba.get_num_threads()} threads), Python {platform.python_version()}")
    ops_frame = model.sample.n_instructions() + model.n_substeps * model.substep.n_instructions()
    n_frames = int(round(T / model.frame_s)) + 1
    print(f"model: {ops_frame} casadi operations per 10 ms frame "
          f"(sample {model.sample.n_instructions()}, substep {model.substep.n_instructions()} x {model.n_substeps}), "
          f"{n_frames} frames")

    t0 = time.perf_counter()
    lanes = BatchSimulator(model, "lanes")
    t_lanes = time.perf_counter() - t0
    hits = sum(lanes._kernel.stats.cache_hits.values())
    print(f"lane kernel ({lanes.identity}): {t_lanes:.1f} s to "
          + ("load from the disk cache (compiled once per machine)" if t_lanes < 5 else
             "generate, compile (in a child process, first time on this machine) and load")
          + ("" if hits else "; NOT served from the disk cache"))
    t0 = time.perf_counter()
    fast = BatchSimulator(model, "numba")
    print(f"scalar kernel ({fast.identity}): {time.perf_counter() - t0:.1f} s to load or compile")
    W = windows(len(P), T)

    def timed(sim, n):
        sim.run(P[:1], seeds[:1], T, window_s=W[:1])
        t0 = time.perf_counter()
        out = sim.run(P[:n], seeds[:n], T, window_s=W[:n])
        return out, n / (time.perf_counter() - t0)

    out_lanes, rate_lanes = timed(lanes, args.n)
    out_fast, rate_fast = timed(fast, args.n)
    ref = BatchSimulator(model, "numpy")
    out_np, rate_np = timed(ref, args.n_numpy)

    t0 = time.perf_counter()
    sup_ivp = np.array([solve_ivp_one(en, model, P[i], seeds[i], T) for i in range(args.n_ivp)])
    rate_ivp = args.n_ivp / (time.perf_counter() - t0)

    def rel(a, b):
        ok = np.isfinite(b)
        return float(np.max(np.abs(a[ok] - b[ok]) / np.maximum(np.abs(b[ok]), 1e-12), initial=0.0))

    nn = args.n_numpy
    d_np = rel(out_lanes.sup[:nn], out_np.sup)
    d_wmin = rel(out_lanes.window_min[:nn], out_np.window_min)
    d_scalar = rel(out_lanes.sup, out_fast.sup)
    d_ivp = rel(out_lanes.sup[:args.n_ivp], sup_ivp)
    stalls_same = bool(np.array_equal(out_lanes.stall_count[:nn], out_np.stall_count))
    fired_same = bool(np.array_equal(np.isfinite(out_lanes.first_fire_s[:nn]), np.isfinite(out_np.first_fire_s)))
    fire_times_same = bool(np.array_equal(out_lanes.first_fire_s[:nn], out_np.first_fire_s, equal_nan=True))
    print()
    print(f"{'method':44} {'scenarios/s':>12} {'lanes faster by':>16}")
    rows = ((f"lane kernel (SIMD, L={lanes.identity.split()[1][1:]}, {numba.get_num_threads()} threads)",
             rate_lanes), (f"scalar kernel (numba, {numba.get_num_threads()} threads)", rate_fast),
            ("numpy vectorized across scenarios", rate_np), ("solve_ivp per scenario (DOP853)", rate_ivp))
    for label, rate in rows:
        print(f"{label:44} {rate:12.2f} {rate_lanes / rate:15.1f}x")
    print()
    print(f"agreement, lanes vs numpy over {nn} scenarios: sup theta {d_np:.2e}, window min {d_wmin:.2e} (max rel); "
          f"stall counts {'identical' if stalls_same else 'DIFFER'}; fired residuals "
          f"{'identical' if fired_same else 'DIFFER'} (first-fire times {'identical' if fire_times_same else 'differ'})")
    print(f"agreement, lanes vs scalar kernel over {args.n}: sup theta {d_scalar:.2e}; lanes vs solve_ivp {d_ivp:.2e}")
    print(f"stalls: {int(out_lanes.stall_count.sum())}, diverged: {int(out_lanes.diverged.sum())}, "
          f"residuals fired: {int(np.isfinite(out_lanes.first_fire_s).sum())}")
    repro = reproducibility(lanes, P, seeds, T, min(args.n, 200))
    print("bit-identical: " + ", ".join(f"{k} {'yes' if v else 'NO'}" for k, v in repro.items()))

    g_scalar, g_simd = flop_ceiling()
    ops_scen = ops_frame * n_frames
    print(f"floating-point limit, measured on all threads: scalar {g_scalar:.1f} GFLOP/s, SIMD {g_simd:.1f} GFLOP/s; "
          f"{ops_scen / 1e6:.1f} M casadi operations per scenario -> at most "
          f"{g_scalar * 1e9 / ops_scen:,.0f} scenarios/s as scalar code, {g_simd * 1e9 / ops_scen:,.0f} with SIMD lanes; "
          f"the scalar kernel reaches {100 * rate_fast * ops_scen / (g_scalar * 1e9):.0f} % of the scalar limit, "
          f"the lane kernel {100 * rate_lanes * ops_scen / (g_simd * 1e9):.0f} % of the SIMD limit "
          f"(an operation is a sqrt, a comparison or a select as often as a multiply-add; the lane kernel "
          f"skips the {lanes_hoisted(lanes)} parameter-only operations per frame)")
    if args.asm:
        from wcopt.lanes import inspect_machine_code
        mc = inspect_machine_code(sys.modules[lanes._kernel.py_func.__module__].__file__)
        print("machine code of the lane loops (numba inspect_asm): " + ", ".join(
            f"{f} {p} packed / {sc} scalar double instructions ({100 * sh:.0f} % packed, {w}-bit)"
            for f, p, sc, sh, w in zip(mc.functions, mc.packed, mc.scalar, mc.packed_share, mc.widest_bits)))

    if args.memory_n:
        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        Pm, sm = scenarios(en, model, args.memory_n, seed=1, duration_s=T)
        t0 = time.perf_counter()
        outm = lanes.run(Pm, sm, T)
        dtm = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(f"{args.memory_n} scenarios x {T:g} s (lanes): {dtm:.1f} s ({args.memory_n / dtm:.0f}/s), "
              f"peak RSS {after:.0f} MiB (was {before:.0f} MiB before the batch); "
              f"outputs kept: {sum(a.nbytes for a in (outm.sup, outm.window_min, outm.first_fire_s)) / 2**20:.1f} MiB")

    for label, ok in (("lanes >= 3.5x the scalar kernel", rate_lanes >= 3.5 * rate_fast),
                      ("lanes >= 10x the numpy reference", rate_lanes >= 10 * rate_np),
                      ("lanes >= 1000x solve_ivp per scenario", rate_lanes >= 1000 * rate_ivp),
                      ("sup theta and window min agree with numpy to 1e-9", max(d_np, d_wmin) <= 1e-9),
                      ("stall counts and fired residuals identical", stalls_same and fired_same),
                      ("bit-identical run to run, process, batch, order, padding", all(repro.values()))):
        print(f"target {label}: {'met' if ok else 'NOT met'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
