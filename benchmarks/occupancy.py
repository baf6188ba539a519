"""Lane occupancy of a whole campaign, per phase: search, confirmation, validation.

Runs ``campaigns/paper.yaml`` (the elevator servo-actuator in the RCAM loop,
32 families, 7 residuals) serially in one process, by default as a copy with a
reduced search (budget 12, 2 restarts: about a minute on a 2-core machine;
``--full`` runs the campaign as it is, about 3 minutes), then validates it with
fresh draws (``wcopt validate``, ``--epsilon``/``--beta``). For each phase it
prints what the lane kernel was given: calls, scenarios, scenarios per call,
the share of scenarios in full 64-lane blocks, the scenarios left to the 8-lane
kernel and its padding lanes, the phase's wall time and scenarios per second,
and the machine.

The search and confirmation figures are the run's own (``search.kernel`` in
``run.json``, the same as ``wcopt run --json`` prints); the validation's are the
difference of this process's counter (:func:`wcopt.kernel.occupancy.process_calls`)
around ``wcopt.validate``. Phase times come from the run's progress messages
(the search ends with its ``kernel (search)`` line).

Usage: ``python benchmarks/occupancy.py [--full] [--budget 12] [--restarts 2] [--epsilon 2e-3] [--beta 1e-3]``
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from machine import cpu_name  # noqa: E402  (benchmarks/machine.py)


class Clock:
    """A progress sink that notes when each message came (the run's progress lines, timed)."""

    def __init__(self) -> None:
        self.t0 = time.perf_counter()
        self.marks: list = []
        self.search_started = self.t0

    def __call__(self, text: str) -> None:
        self.marks.append((time.perf_counter(), text))

    def start(self, done: int, total: int) -> None:
        self.search_started = time.perf_counter()      # the simulator is loaded: the search begins

    def update(self, done: int, total: int, text: str, bounds: str = "") -> None:
        self(text)

    def log(self, text: str) -> None:
        """run.log only: not timed."""

    def at(self, prefix: str) -> float:
        """When the first message starting with ``prefix`` came (nan: none)."""
        return next((t for t, m in self.marks if m.startswith(prefix)), float("nan"))


def campaign_copy(folder: Path, budget: int, restarts: int, full: bool) -> Path:
    """campaigns/paper.yaml, or a copy with a smaller search, in ``folder`` (model path made absolute)."""
    src = ROOT / "campaigns" / "paper.yaml"
    doc = yaml.safe_load(src.read_text())
    doc["model"] = str((src.parent / doc["model"]).resolve())
    if not full:
        doc["name"] = "paper-occupancy"
        doc["optimizer"] = {**doc["optimizer"], "budget": budget, "restarts": restarts, "max_restarts": restarts}
    path = folder / "campaign.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def row(name: str, c, seconds: float) -> str:
    """One phase's figures as a table row."""
    rate = c.scenarios / seconds if seconds > 0 else float("nan")
    pad = c.padding_lanes / max(c.small_blocks * c.small_lanes, 1)
    return (f"{name:13} {c.calls:7d} {c.scenarios:9d} {c.per_call:9.1f} {100 * c.full_block_share:9.1f} "
            f"{c.small_scenarios:8d} {100 * pad:8.1f} {seconds:8.1f} {rate:9.0f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full", action="store_true", help="campaigns/paper.yaml as it is (about 3 min)")
    ap.add_argument("--budget", type=int, default=12, help="points per restart of the reduced copy")
    ap.add_argument("--restarts", type=int, default=2, help="restarts (at least and at most) of the reduced copy")
    ap.add_argument("--epsilon", type=float, default=2e-3, help="validation: target crossing probability")
    ap.add_argument("--beta", type=float, default=1e-3, help="validation: risk")
    args = ap.parse_args(argv)

    import numba

    import wcopt
    from wcopt.kernel.occupancy import KernelOccupancy, process_calls

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        camp_path = campaign_copy(folder, args.budget, args.restarts, args.full)
        out = folder / "out"
        clock = Clock()
        t0 = time.perf_counter()
        ts = wcopt.run_into(camp_path, out, report=False, progress=clock).thresholds
        t_run = time.perf_counter() - t0
        search = ts.provenance["search"]
        occ = KernelOccupancy.from_dict(search["kernel"])
        t_search_end = clock.at("kernel (search)")
        t_conf_end = clock.at("kernel (confirmation)")
        before = process_calls()
        t1 = time.perf_counter()
        v = wcopt.validate(out, epsilon=args.epsilon, beta=args.beta)
        t_val = time.perf_counter() - t1
        validation = process_calls() - before

    print(f"machine: {cpu_name()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"numba {numba.__version__} ({numba.get_num_threads()} threads), kernel {ts.provenance['model']['kernel']}")
    print(f"campaign: campaigns/paper.yaml{'' if args.full else ' (copy: budget %d, %d restarts)' % (args.budget, args.restarts)}"
          f", {search['families']} families, {search['subproblems']} subproblems, {len(search['noise_seeds'])} "
          f"noise realizations; serial; run {t_run:.1f} s, {search['simulated_this_run']} simulations; "
          f"validation {v.n_scenarios} draws")
    print(f"{'phase':13} {'calls':>7} {'scenarios':>9} {'per call':>9} {'% full':>9} {'on 8-ln':>8} "
          f"{'% pad':>8} {'wall s':>8} {'scen/s':>9}")
    print(row("search", occ.search, t_search_end - clock.search_started))
    print(row("confirmation", occ.confirmation, t_conf_end - t_search_end))
    print(row("validation", validation, t_val))
    print(row("run (s + c)", occ.total, t_run))
    s, c = occ.search, occ.confirmation
    if s.per_call:
        print(f"ratios: scenarios per call, confirmation / search {c.per_call / s.per_call:.0f}x, "
              f"validation / search {validation.per_call / s.per_call:.0f}x; the search's {s.per_call:.1f} per "
              f"call is {100 * s.per_call / 64:.1f} % of a 64-lane block (issue 21 asks >= 48, 75 %)")
    assert occ.total.scenarios == search["simulated_this_run"], "kernel scenarios != simulations of the run"
    assert validation.scenarios == v.n_scenarios, "kernel scenarios != validation draws"
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
