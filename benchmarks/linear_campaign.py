"""The linear model's batched evaluation: the fused compiled pass against the per-scenario path, side by side.

Runs the same batches (the paper's linear campaign shapes: search-sized
batches of 40 scenarios with two noise seeds, and confirmation-sized ones
of one point under many seeds) through ``LinearBatchSimulator.run`` with
the fused pass on and off (``sim.fused``; ``WCOPT_LINEAR_FUSED=0`` turns it
off for a whole run), checks the results are bit-identical, and prints the
ratio and absolute figures with the machine named. For the whole campaign:
``time WCOPT_LINEAR_FUSED=0 wcopt run campaigns/paper_linear.yaml`` and
without the variable.
"""

from __future__ import annotations

import dataclasses
import os
import platform
import time
from pathlib import Path

import numpy as np

from wcopt.model import load_model
from machine import cpu_name  # noqa: E402  (benchmarks/machine.py)

ROOT = Path(__file__).resolve().parents[1]


def machine() -> str:
    return f"{cpu_name()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}, Python {platform.python_version()}"


def batches(model, rng):
    col = {n: i for i, n in enumerate(model.param_names)}
    base = np.array([model.param_defaults[n] for n in model.param_names])
    search = []
    for _ in range(40):
        P = np.tile(base, (40, 1))
        P[:, col["ka"]] = np.repeat(rng.uniform(5.625, 9.375, 20), 2)
        P[:, col["command_code"]] = 2
        P[:, col["command_amplitude"]] = rng.uniform(-3, 3, 40)
        P[:, col["command_onset_s"]], P[:, col["command_width_s"]] = 1.0, rng.uniform(1, 2, 40)
        P[:, col["fault_code"]], P[:, col["fault_input"]] = 1, rng.integers(0, 3, 40)
        P[:, col["fault_amplitude"]], P[:, col["fault_onset_s"]] = 5.0, 5.0
        search.append((P, np.tile([1, 2], 20)))
    P = np.tile(search[0][0][:1], (688, 1))
    return search, [(P, np.arange(3, 3 + 688))]


def timed(sim, work, window):
    t0, outs = time.perf_counter(), []
    for P, seeds in work:
        outs.append(sim.run(P, seeds, 20.0, np.tile(window, (P.shape[0], 1))))
    return time.perf_counter() - t0, outs


def main() -> None:
    model = load_model(str(ROOT / "models" / "paper_linear.py"))
    search, confirm = batches(model, np.random.default_rng(0))
    fused, old = model.simulator(), model.simulator()
    old.fused = False
    window = np.array([6.0, 16.0])
    timed(fused, search[:1], window)        # compile / load the kernels
    timed(old, search[:1], window)
    print(f"machine: {machine()}")
    for label, work in (("search (40 x 40 scenarios)", search), ("confirmation (688 seeds)", confirm)):
        n = sum(P.shape[0] for P, _ in work)
        t_old, a = timed(old, work, window)
        t_new, b = timed(fused, work, window)
        same = all(np.array_equal(getattr(x, f.name), getattr(y, f.name), equal_nan=True)
                   for x, y in zip(a, b) for f in dataclasses.fields(x) if isinstance(getattr(x, f.name), np.ndarray))
        print(f"{label}: per-scenario path {t_old:.3f} s ({t_old / n * 1e6:.0f} us/scenario), fused {t_new:.3f} s "
              f"({t_new / n * 1e6:.0f} us/scenario), {t_old / t_new:.2f}x, bit-identical: {same}")


if __name__ == "__main__":
    main()
