"""Wall time of a worst-case campaign against backend, workers and operating-point cells.

Runs, side by side in one process tree, fresh each time (new output folder):

1. ``campaigns/paper.yaml`` serially, with joblib (2 workers) and with a dask
   ``LocalCluster`` (2 workers), checking that the thresholds agree;
2. serial runs of the same campaign with 1, 2 and 4 operating-point cells, to
   show how the cost grows with the envelope.

The batched kernel is compiled once per machine and loaded from numba's disk
cache by every later process (the workers included); the benchmark times that
compile separately, first, and the runs then load it. The growth with the
number of cells is fitted as ``wall = fixed + per_subproblem * n``, and from
the fit it estimates the wall time of a full-envelope campaign on a cluster.

Usage: ``python benchmarks/scale.py [--quick] [--repeat 2] [--cells 1 2 4] [--campaign FILE]``
(a tiny run: ``--quick --repeat 1 --cells 1 2 --campaign tests/data/nl_tiny.yaml``).
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml
from machine import cpu_name  # noqa: E402  (benchmarks/machine.py)

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "campaigns" / "paper.yaml"


def run(campaign: Path, out: Path, *extra) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "wcopt.cli", "run", str(campaign), "--out", str(out), "--quiet",
                    "--no-report", *extra], check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def kernel_times(cache: Path) -> tuple[float, float]:
    """Seconds to build the paper model's batched kernel in a fresh process: cold, then from the disk cache."""
    code = ("import sys, time; from wcopt.model import load_model; m = load_model(sys.argv[1]); "
            "t = time.perf_counter(); m.simulator().run(m.parameters([{}]), [0], 0.02); "
            "print(time.perf_counter() - t)")
    env = dict(os.environ, WCOPT_CACHE=str(cache))
    model = str(ROOT / "models" / "elevator_nonlinear.py")
    cold, warm = (float(subprocess.run([sys.executable, "-c", code, model], env=env, check=True, capture_output=True,
                                       text=True).stdout) for _ in range(2))
    return cold, warm


def cluster_seconds() -> float:
    """Wall time to start a 2-worker LocalCluster, connect a client and shut both down."""
    from dask.distributed import Client, LocalCluster
    t = time.perf_counter()
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(cluster)
    client.close()
    cluster.close()
    return time.perf_counter() - t


def cells_campaign(base: Path, n: int, folder: Path) -> Path:
    """The campaign with n operating-point cells (altitudes and speeds spread over RCAM's range).

    Its uncertain parameters (``parameters:``, e.g. the pressure ``dP_scale``) are searched in every cell.
    """
    c = yaml.safe_load(base.read_text())
    grid = [(300, 70), (3000, 90), (1500, 80), (800, 65), (2200, 85), (100, 75), (2600, 62), (1200, 88)]
    c["operating_points"] = [{"name": f"c{i}", "altitude_m": h, "speed_mps": v} for i, (h, v) in enumerate(grid[:n])]
    model, _, func = c["model"].partition(":")
    c["model"] = str((base.parent / model).resolve()) + (f":{func}" if func else "")
    c["name"] = f"cells{n}"
    path = folder / f"cells{n}.yaml"
    path.write_text(yaml.safe_dump(c, sort_keys=False))
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="use the --quick budget (faster, less parallel work)")
    ap.add_argument("--repeat", type=int, default=2, help="interleaved repeats per backend (best is kept)")
    ap.add_argument("--cells", type=int, nargs="*", default=[1, 2, 4], help="cell counts for the growth test")
    ap.add_argument("--campaign", type=Path, default=PAPER,
                    help="campaign with operating points (default campaigns/paper.yaml)")
    args = ap.parse_args(argv)
    campaign = args.campaign.resolve()
    q = ("--quick",) if args.quick else ()
    from wcopt.export import read_thresholds

    print(f"machine: {cpu_name()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}; campaign {campaign.name}{' --quick' if args.quick else ''}")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        compile_s, load_s = kernel_times(tmp / "cache")
        print(f"batched kernel: compile {compile_s:.1f} s once per machine, then loaded from the disk cache "
              f"in {load_s:.2f} s per process")
        os.environ["WCOPT_CACHE"] = str(tmp / "cache")
        times, ths = {}, {}
        runs = (("serial", ()), ("joblib x2", ("--workers", "2")),
                ("dask LocalCluster x2", ("--backend", "dask", "--workers", "2")))
        # interleaved repeats, best of each: this shared machine's speed drifts by 10-15 % over minutes
        for rep in range(args.repeat):
            for label, extra in runs:
                out = tmp / f"{label.replace(' ', '_')}_{rep}"
                times.setdefault(label, []).append(run(campaign, out, *q, *extra))
                ths.setdefault(label, []).append(
                    [(r.j_false, r.j_detect) for r in read_thresholds(out / "thresholds.yaml").residuals])
        n_sub = read_thresholds(tmp / "serial_0" / "thresholds.yaml").provenance["search"]["subproblems"]
        best = {label: min(ts) for label, ts in times.items()}
        print(f"\n{'backend':24} {'best wall s':>11} {'speed-up':>9}   all runs s   ({n_sub} subproblems, "
              f"best of {args.repeat})")
        for label, t in best.items():
            print(f"{label:24} {t:11.1f} {best['serial'] / t:8.2f}x   "
                  + " ".join(f"{x:.1f}" for x in times[label]))
        print(f"dask LocalCluster x2 start-up and shut-down alone: {cluster_seconds():.1f} s")
        ratio = best["serial"] / best["dask LocalCluster x2"]
        print(f"target: dask x2 >= 1.6x serial throughput on >= 16 subproblems: {ratio:.2f}x on {n_sub}: "
              f"{'met' if ratio >= 1.6 and n_sub >= 16 else 'NOT met'}")
        same = all(v == ths["serial"][0] for vs in ths.values() for v in vs)
        print(f"thresholds identical across backends and repeats: {same}")
        if len(args.cells) < 2:
            return 0

        print(f"\n{'cells':>5} {'subproblems':>12} {'wall s':>8}   (serial)")
        ns, ts = [], []
        for n in args.cells:
            path = cells_campaign(campaign, n, tmp)
            ts.append(run(path, tmp / f"out{n}", *q))
            ns.append(read_thresholds(tmp / f"out{n}" / "thresholds.yaml").provenance["search"]["subproblems"])
            print(f"{n:5d} {ns[-1]:12d} {ts[-1]:8.1f}")
        per, fixed = np.polyfit(ns, ts, 1)
        print(f"fit: wall = {fixed:.1f} s + {per:.3f} s x subproblems")
        sub_per_cell = n_sub / max(1, len(yaml.safe_load(campaign.read_text()).get("operating_points") or ()))
        for cells, nodes in ((200, 8), (200, 32), (1000, 64)):
            est = cells * sub_per_cell * per / (nodes * 2 * 0.85) + fixed + compile_s
            print(f"estimate: {cells} cells ({cells * sub_per_cell:.0f} subproblems) on {nodes} nodes x 2 cores "
                  f"(85 % efficiency): {est / 60:.0f} min")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
