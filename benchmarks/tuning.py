"""The screening of ``wcopt tune``: a population's estimates one point at a time, or all in one pass.

A tuning's screening estimates J^f, J^d, J_th and the worst-case detection
times of every point of an NSGA-II population on a pool of replayed
scenarios (:mod:`wcopt.tuning.pool`). Each |r_j(t)| row can be read once per
point (:func:`~wcopt.tuning.pool.estimate` in a loop) or once for the whole
population (:func:`~wcopt.tuning.pool.estimates`, what the screening does).
This builds the pool of a finished run of ``campaigns/paper.yaml`` (its
folder given, or run here first with ``--quick``), times both ways side by
side on the same population (best of ``--reps``), checks they give the same
numbers, and prints the ratio and the machine.

Usage: ``python benchmarks/tuning.py [--run OUT] [--population 48] [--reps 2]``
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from machine import cpu_name  # noqa: E402  (benchmarks/machine.py)


def _pool(run: Path | None):
    from wcopt.search import decoded
    from wcopt.spec import load_campaign
    from wcopt.store import EvaluationStore
    from wcopt.tuning.pool import build_pool, pool_rows
    from wcopt.worstcase import plan_campaign, run_worstcase
    path = ROOT / "campaigns" / "paper.yaml"
    campaign = load_campaign(path)
    if run is None:
        run = Path(tempfile.mkdtemp()) / "paper-quick"
        run_worstcase(campaign, path, run, quick=True)
    plan = plan_campaign(campaign, path, False)
    with EvaluationStore.open(run / "store.sqlite", None, read_only=True) as st:
        rows = decoded(st.evaluations())
    return build_pool(plan, campaign, pool_rows(rows, plan, 8, 1)), campaign


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", type=Path, help="a finished run folder of campaigns/paper.yaml (default: a --quick run)")
    ap.add_argument("--population", type=int, default=48)
    ap.add_argument("--reps", type=int, default=2)
    args = ap.parse_args()
    from wcopt.tuning.pool import estimate, estimates
    pool, campaign = _pool(args.run)
    rng = np.random.default_rng(0)
    pts = np.column_stack([np.full(args.population, 0.2), rng.uniform(0.02, 2, args.population),
                           rng.uniform(0.02, 2, args.population), rng.uniform(0.5, 1.5, args.population)])
    length = campaign.detection_window.length_s
    estimates(pool, pts[:2], length)                     # compiled before timing
    one = batch = float("inf")
    for _ in range(args.reps):
        t0 = time.perf_counter()
        singles = [estimate(pool, *p, length) for p in pts]
        one = min(one, time.perf_counter() - t0)
        t0 = time.perf_counter()
        together = estimates(pool, pts, length)
        batch = min(batch, time.perf_counter() - t0)
    same = all(np.array_equal(a.j_false, b.j_false) and np.array_equal(a.j_detect, b.j_detect)
               and np.array_equal(a.detection_s, b.detection_s, equal_nan=True) for a, b in zip(singles, together))
    shape = pool.abs_r.shape
    print(f"pool: {shape[0]} scenarios x {shape[1]} residuals x {shape[2]} frames ({pool.abs_r.nbytes / 1e6:.0f} MB)")
    print(f"population of {args.population}: one point at a time {one:.2f} s ({1e3 * one / args.population:.1f} ms "
          f"per point), all in one pass {batch:.2f} s ({1e3 * batch / args.population:.1f} ms per point): "
          f"{one / batch:.1f}x; same numbers: {same}")
    print(f"machine: {cpu_name()}, {os.cpu_count()} cores, Python {platform.python_version()}")


if __name__ == "__main__":
    main()
