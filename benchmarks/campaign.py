"""Benchmark: a whole campaign, today's one-subproblem-at-a-time search against lock-step, side by side.

Runs a campaign (default ``campaigns/paper.yaml``) twice in this process, serially (the lane kernel on
its threads: 2 on this machine), into temporary folders:

* ``one at a time``: a family's subproblems searched one after the other (``WCOPT_LOCKSTEP=0``), each
  search asking for its points as the optimizer proposes them;
* ``lock-step``: the family's subproblems advance together (:func:`wcopt.search.lock_step`), one kernel
  call per round carrying the points of all of them, with the optimizer ``--method`` (default: the
  campaign's; ``batched-direct-l`` proposes every new centre of an iteration at once).

For each: wall time of the whole run (search, confirmation, proof, export; the kernel is compiled and
loaded before either clock starts), simulations, the search's kernel calls and scenarios per call (its
batches: :meth:`wcopt.search.Evaluator._simulate`), and J^f / J^d per residual. The bounds of the two
are identical when both use the same method: a point's value does not depend on the batch it is
simulated in.

Usage: ``python benchmarks/campaign.py [CAMPAIGN.yaml] [--budget N] [--method M]`` (``--budget`` overrides the
campaign's evaluations per subproblem, for a shorter run).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import wcopt.search as search  # noqa: E402
from wcopt.api import run  # noqa: E402
from wcopt.spec import load_campaign  # noqa: E402


def _machine() -> str:
    from wcopt.kernel.nonlinear import _host_cpu
    return f"{platform.machine()} {_host_cpu().split()[0]}, {os.cpu_count()} cores, Python {platform.python_version()}"


class _Batches:
    """Counts the search's kernel batches (every call of Evaluator._simulate)."""

    def __init__(self) -> None:
        self.sizes: list[int] = []
        self._inner = search.Evaluator._simulate
        counter = self

        def counted(ev, requests, todo, found):
            counter.sizes.append(len(todo))
            return counter._inner(ev, requests, todo, found)
        search.Evaluator._simulate = counted     # type: ignore[method-assign]


def _with(campaign, **optimizer):
    return campaign.model_copy(update={"optimizer": campaign.optimizer.model_copy(update=optimizer)})


def _one(campaign, path: Path, lockstep: bool, batches: _Batches) -> dict:
    os.environ["WCOPT_LOCKSTEP"] = "1" if lockstep else "0"
    batches.sizes.clear()
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        ts = run(campaign, Path(tmp) / "out", campaign_path=path, report=False)
        wall = time.perf_counter() - start
    prov = ts.provenance.search
    sizes = list(batches.sizes)
    return {"wall": wall, "simulations": prov.get("simulations"), "calls": len(sizes),
            "per_call": sum(sizes) / max(1, len(sizes)), "full": sum(s >= 64 for s in sizes) / max(1, len(sizes)),
            "bounds": {r.residual: (r.j_false, r.j_detect) for r in ts.residuals}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("campaign", nargs="?", default=str(ROOT / "campaigns" / "paper.yaml"))
    ap.add_argument("--budget", type=int, help="evaluations per subproblem (default: the campaign's)")
    ap.add_argument("--method", help="the lock-step run's optimizer (default: the campaign's)")
    args = ap.parse_args(argv)
    path = Path(args.campaign).resolve()
    campaign = load_campaign(path)
    if args.budget:
        campaign = _with(campaign, budget=args.budget)
    from wcopt.model.loader import load_model
    load_model(str((path.parent / campaign.model).resolve())).simulator()     # compiled and loaded before the clocks
    batches = _Batches()
    old = _one(campaign, path, False, batches)
    new = _one(_with(campaign, method=args.method) if args.method else campaign, path, True, batches)
    method = args.method or campaign.optimizer.method
    print(f"campaign {path.name}, budget {campaign.optimizer.budget}, serial; machine: {_machine()}")
    print(f"{'':24}{'one at a time':>16}{'lock-step':>16}{'ratio':>10}")
    print(f"{'method':24}{campaign.optimizer.method:>16}{method:>16}")
    print(f"{'wall time [s]':24}{old['wall']:16.1f}{new['wall']:16.1f}{old['wall'] / new['wall']:10.2f}")
    print(f"{'simulations':24}{old['simulations']:16d}{new['simulations']:16d}")
    print(f"{'search kernel calls':24}{old['calls']:16d}{new['calls']:16d}{old['calls'] / max(1, new['calls']):10.2f}")
    print(f"{'scenarios per call':24}{old['per_call']:16.1f}{new['per_call']:16.1f}")
    print(f"{'calls of >= 64':24}{100 * old['full']:15.1f}%{100 * new['full']:15.1f}%")
    same = True
    for name, (jf, jd) in old["bounds"].items():
        jf2, jd2 = new["bounds"][name]
        same &= (jf, jd) == (jf2, jd2)
        print(f"{name + ' J^f / J^d':24}{jf:8.4g} {jd:7.4g}{jf2:8.4g} {jd2:7.4g}")
    print("bounds identical bit for bit" if same else
          ("BOUNDS DIFFER" if method == campaign.optimizer.method else "bounds differ (another method)"))
    return 0 if same or method != campaign.optimizer.method else 1


if __name__ == "__main__":
    sys.exit(main())
