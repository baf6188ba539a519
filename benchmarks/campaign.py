"""Benchmark: a whole campaign, today's one-subproblem-at-a-time search against lock-step, side by side.

Runs a campaign (default ``campaigns/paper.yaml``) three times in this process, serially (the lane
kernel on its threads: 2 on this machine), into temporary folders:

* ``one at a time``: a family's subproblems searched one after the other (``WCOPT_LOCKSTEP=0``), each
  search asking for its points as the optimizer proposes them;
* ``lock-step``: the family's subproblems, and in a serial run groups of families, advance together
  (:func:`wcopt.search.lock_step`), one kernel call per round carrying the points of all of them
  (the default);
* ``lock-step METHOD``: the same with the optimizer ``--method`` (default ``batched-direct-l``, which
  proposes every new centre of an iteration at once).

For each: wall time of the whole run (search, confirmation, proof, export; the kernel is compiled and
loaded before either clock starts), simulations, the search's kernel calls and scenarios per call (its
batches: :meth:`wcopt.search.Evaluator._simulate`), and J^f / J^d per residual. The bounds of the two
are identical when both use the same method: a point's value does not depend on the batch it is
simulated in (checked); the third run's differ.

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
    ap.add_argument("--method", help="the third run's optimizer (default batched-direct-l)")
    args = ap.parse_args(argv)
    path = Path(args.campaign).resolve()
    campaign = load_campaign(path)
    if args.budget:
        campaign = _with(campaign, budget=args.budget)
    from wcopt.model.loader import load_model
    load_model(str((path.parent / campaign.model).resolve())).simulator()     # compiled and loaded before the clocks
    batches = _Batches()
    method = args.method or "batched-direct-l"
    runs = [("one at a time", _one(campaign, path, False, batches)),
            ("lock-step", _one(campaign, path, True, batches)),
            (f"lock-step, {method}", _one(_with(campaign, method=method), path, True, batches))]
    _print(path, campaign, runs)
    same = runs[0][1]["bounds"] == runs[1][1]["bounds"]
    print("one at a time and lock-step (same method): bounds identical bit for bit" if same else
          "one at a time and lock-step: BOUNDS DIFFER")
    return 0 if same else 1


def _print(path: Path, campaign, runs) -> None:
    base = runs[0][1]
    print(f"campaign {path.name}, budget {campaign.optimizer.budget}, method {campaign.optimizer.method} unless "
          f"named, serial; machine: {_machine()}")
    print(f"{'':22}" + "".join(f"{label:>29}" for label, _ in runs))
    rows = [("wall time [s]", "wall", "{:29.1f}"), ("simulations", "simulations", "{:29d}"),
            ("search kernel calls", "calls", "{:29d}"), ("scenarios per call", "per_call", "{:29.1f}"),
            ("share of calls >= 64", "full", "{:28.1%} ")]
    for title, key, fmt in rows:
        print(f"{title:22}" + "".join(fmt.format(r[key]) for _, r in runs))
    print(f"{'speed-up (wall)':22}" + "".join(f"{base['wall'] / r['wall']:29.2f}" for _, r in runs))
    for name in base["bounds"]:
        print(f"{name + ' J^f / J^d':22}" + "".join(f"{r['bounds'][name][0]:16.6g}{r['bounds'][name][1]:13.6g}"
                                                   for _, r in runs))


if __name__ == "__main__":
    sys.exit(main())
