"""The rest of a batch: on the 8-lane kernel, or as one padded 64-lane block?

A batch of ``n`` scenarios runs its whole 64-lane blocks on the wide lane
kernel; what is left (the rest) runs either on the 8-lane kernel (blocks of 8,
padded) or as one padded block of the wide kernel. Both give the same bits
(``tests/test_occupancy.py``); only the time differs. For rests of 8 to 63
scenarios of the paper's elevator model (20 s, 2,001 frames, noise on), this
times both ways side by side in one process (interleaved, best of ``--reps``),
alone and after one full block, and prints the ratio, the rest from which the
padded block is faster, and the machine. :func:`wcopt.kernel.occupancy.lane_split`
decides by a cost model (:data:`~wcopt.kernel.occupancy.WIDE_BLOCK_COST`); the last column says what
it chooses.

Usage: ``python benchmarks/padding.py [--reps 3]``
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from machine import cpu_name  # noqa: E402  (benchmarks/machine.py)


def timed(sim, P, seeds, reps: int) -> float:
    """Best wall time of ``reps`` runs of the batch [s]."""
    best = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        sim.run(P, seeds, 20.0)
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3, help="runs per case; the best counts")
    args = ap.parse_args(argv)
    import wcopt.kernel.occupancy as occupancy
    from wcopt.model import load_model
    from wcopt.contract import parameter_matrix
    model = load_model(str(ROOT / "models" / "elevator_nonlinear.py"))
    sim = model.simulator()
    rng = np.random.default_rng(0)
    base = parameter_matrix(model, [{}])
    P_all = np.repeat(base, 127, axis=0)
    seeds_all = rng.integers(1, 2 ** 31, 127)
    sim.run(P_all[:70], seeds_all[:70], 20.0)          # compile (or load) both kernels first
    import numba
    threads = numba.get_num_threads()
    print(f"rest of a batch: 8-lane kernel against one padded 64-lane block, elevator model, 20 s; "
          f"best of {args.reps}; {cpu_name()}, {os.cpu_count()} CPUs, Python {platform.python_version()}")
    print(f"{'batch':>6} {'rest':>5} {'8-lane [ms]':>12} {'padded [ms]':>12} {'padded/8-lane':>14}  "
          f"chosen ({threads} threads)")
    first_faster = {}
    saved = occupancy.PAD
    try:
        for full in (0, 64):
            for rest in (8, 16, 24, 32, 33, 40, 48, 56, 63):
                n = full + rest
                P, seeds = P_all[:n], seeds_all[:n]
                occupancy.PAD = "never"
                narrow = timed(sim, P, seeds, args.reps)
                occupancy.PAD = "always"
                padded = timed(sim, P, seeds, args.reps)
                occupancy.PAD = None
                chosen = "padded" if occupancy.lane_split(n, 64, 8, threads) == n else "8-lane"
                if padded < narrow and full not in first_faster:
                    first_faster[full] = rest
                right = (chosen == "padded") == (padded < narrow)
                print(f"{n:>6} {rest:>5} {1e3 * narrow:>12.1f} {1e3 * padded:>12.1f} {padded / narrow:>14.2f}  "
                      f"{chosen}{'' if right else ' (the other was faster)'}")
    finally:
        occupancy.PAD = saved
    for full, rest in first_faster.items():
        print(f"after {full} scenarios in full blocks, the padded block is faster from a rest of {rest}")
    print(f"wcopt.kernel.occupancy.WIDE_BLOCK_COST = {occupancy.WIDE_BLOCK_COST}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
