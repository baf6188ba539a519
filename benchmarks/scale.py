"""Wall time of a worst-case campaign against backend, workers and operating-point cells.

Runs, side by side in one process tree, fresh each time (new output folder):

1. ``campaigns/paper.yaml`` serially, with joblib (2 workers) and with a dask
   ``LocalCluster`` (2 workers), checking that the thresholds agree;
2. serial runs of the same campaign with 1, 2 and 4 operating-point cells, to
   show how the cost grows with the envelope.

Each worker compiles the simulator once (about 8 s), which is part of the
measured time. From the figures it estimates the wall time of a full-envelope
campaign on a cluster.

Usage: ``python benchmarks/scale.py [--quick] [--cells 1 2 4]``
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "campaigns" / "paper.yaml"


def run(campaign: Path, out: Path, *extra) -> float:
    t0 = time.perf_counter()
    subprocess.run(["wcopt", "run", str(campaign), "--out", str(out), "--quiet", "--no-report", *extra], check=True,
                   stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def cells_campaign(n: int, folder: Path) -> Path:
    """paper.yaml with n operating-point cells (altitudes and speeds spread over RCAM's range)."""
    c = yaml.safe_load(PAPER.read_text())
    grid = [(300, 70), (3000, 90), (1500, 80), (800, 65), (2200, 85), (100, 75), (2600, 62), (1200, 88)]
    c["operating_points"] = [{"name": f"c{i}", "altitude_m": h, "speed_mps": v, "dP_scale": {"min": 0.9, "max": 1.0}}
                             for i, (h, v) in enumerate(grid[:n])]
    c["model"] = str(ROOT / "models" / "elevator_nonlinear.py")
    c["name"] = f"cells{n}"
    path = folder / f"cells{n}.yaml"
    path.write_text(yaml.safe_dump(c, sort_keys=False))
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="use the --quick budget (faster, less parallel work)")
    ap.add_argument("--cells", type=int, nargs="*", default=[1, 2, 4], help="cell counts for the growth test")
    args = ap.parse_args(argv)
    q = ("--quick",) if args.quick else ()
    from wcopt.export import read_thresholds

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}; campaign {PAPER.name}{' --quick' if args.quick else ''}")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        times, ths = {}, {}
        for label, extra in (("serial", ()), ("joblib x2", ("--workers", "2")),
                             ("dask LocalCluster x2", ("--backend", "dask", "--workers", "2"))):
            out = tmp / label.replace(" ", "_")
            times[label] = run(PAPER, out, *q, *extra)
            ths[label] = [(r.j_false, r.j_detect) for r in read_thresholds(out / "thresholds.yaml").residuals]
        n_sub = read_thresholds(tmp / "serial" / "thresholds.yaml").provenance["search"]["subproblems"]
        print(f"\n{'backend':24} {'wall s':>8} {'speed-up':>9}   ({n_sub} subproblems)")
        for label, t in times.items():
            print(f"{label:24} {t:8.1f} {times['serial'] / t:8.2f}x")
        same = all(v == ths["serial"] for v in ths.values())
        print(f"thresholds identical across backends: {same}")

        print(f"\n{'cells':>5} {'subproblems':>12} {'wall s':>8} {'s per subproblem':>17}")
        per = []
        for n in args.cells:
            path = cells_campaign(n, tmp)
            t = run(path, tmp / f"out{n}", *q)
            ns = read_thresholds(tmp / f"out{n}" / "thresholds.yaml").provenance["search"]["subproblems"]
            per.append((t - 8.0) / ns)   # the one-off compile is about 8 s
            print(f"{n:5d} {ns:12d} {t:8.1f} {(t - 8.0) / ns:17.3f}")
        sps = sum(per) / len(per)
        sub_per_cell = 108  # paper.yaml: 2 manoeuvres x 8 fault families x ~6.75 residual subproblems
        for cells, nodes in ((200, 8), (200, 32), (1000, 64)):
            est = cells * sub_per_cell * sps / (nodes * 2 * 0.85) + 8.0
            print(f"estimate: {cells} cells ({cells * sub_per_cell} subproblems) on {nodes} nodes x 2 cores "
                  f"(85 % efficiency): {est / 60:.0f} min")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
