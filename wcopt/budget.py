"""Resource budgets, checked before any work: what a command is about to commit, against stated limits.

A hostile or mistaken input (a huge grid, a horizon of 10^9 s, 10^5
workers) must be refused with its figure and the limit, not discovered as
a ``MemoryError`` or a hang. The limits can be raised on purpose: the
``WCOPT_MAX_SIMULATIONS`` and ``WCOPT_MAX_MEMORY_GIB`` environment
variables, or ``wcopt run --max-simulations``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

from wcopt.errors import CampaignError, SpecError

__all__ = ["MAX_SIMULATIONS", "MAX_MEMORY_GIB", "env_limit", "MAX_FAMILIES", "check_families", "check_validation", "RunEstimate", "row_bytes", "run_estimate", "check_run", "check_trace_memory",
           "check_workers", "max_local_workers", "ProofEstimate", "proof_estimate", "PROOF_S_PER_FRAME"]

#: Simulations one `wcopt run` may commit without being told more.
MAX_SIMULATIONS = 20_000_000
#: Families (scenario classes) one campaign may expand into without being told more.
MAX_FAMILIES = 100_000
#: Memory [GiB] one batch of traces, or one run's rows, may take without being told more.
MAX_MEMORY_GIB = 4.0


def env_limit(name: str, default: float) -> float:
    """A positive limit from the environment variable ``name`` (default ``default``), or one SpecError line."""
    try:
        v = float(os.environ.get(name, default))
    except ValueError:
        raise SpecError(f"{name}={os.environ[name]!r}: expected a number") from None
    if not (v > 0 and math.isfinite(v)):
        raise SpecError(f"{name}={v:g}: must be a finite number > 0")
    return v


@dataclass(frozen=True, slots=True)
class RunEstimate:
    """What a run may commit at most.

    Attributes
    ----------
    simulations : int
        Upper bound on simulations: every restart at its budget, each point
        under every search seed, and the confirmation.
    subproblems : int
        Subproblems of the campaign.
    memory_bytes : int
        Memory the run's rows take when its bounds are computed from them
        (all rows are read at once), :func:`row_bytes` each.
    """

    simulations: int
    subproblems: int
    memory_bytes: int
    proof: "ProofEstimate | None" = None


#: Wall time of the proof per sub-box, frame and residual [s], and per sub-box and residual [s]:
#: measured with benchmarks/proof.py on paper_linear (8 states, 8 inputs, 7 residuals; 2 loaded
#: cores): 363 sub-boxes of 30,001 frames in about 28 s (77 ms each), 383 of 2,001 in about 2.2 s.
PROOF_S_PER_FRAME = 2.6e-6 / 7
_PROOF_S_PER_BOX = 0.6e-3 / 7


@dataclass(frozen=True, slots=True)
class ProofEstimate:
    """What the proof of a linear campaign (:func:`wcopt.linear.l1bound.prove_bracket`) may cost.

    Attributes
    ----------
    sub_boxes : int
        Most parameter sub-boxes it evaluates: its budget per residual,
        side and plant box (the bisection usually stops far earlier).
    frames : int
        Frames of the horizon (its cost per sub-box is O(N log N) in them).
    seconds_per_box : float
        Wall time of one sub-box [s], from :data:`PROOF_S_PER_FRAME`.
    memory_bytes : int
        Peak memory of one sub-box evaluation [bytes] (impulse responses,
        matrix powers and transforms).
    """

    sub_boxes: int
    frames: int
    seconds_per_box: float
    memory_bytes: int

    def text(self) -> str:
        """``"proof: up to 3,584 sub-boxes x 2,001 frames (about 4 ms each)"``."""
        return (f"proof: up to {self.sub_boxes:,} sub-boxes x {self.frames:,} frames (about "
                f"{_duration(self.seconds_per_box)} each; the bisection usually stops far earlier)")


def _duration(s: float) -> str:
    return f"{1e3 * s:.0f} ms" if s < 1 else f"{s:.1f} s"


def proof_estimate(n_residuals: int, n_plant_boxes: int, n_frames: int, n_inputs: int,
                   max_boxes: int = 256) -> ProofEstimate:
    """The cost of a linear campaign's proof, before it runs.

    Parameters
    ----------
    n_residuals : int
        Residuals (two sides each).
    n_plant_boxes : int
        Distinct plant parameter boxes among the families (at least 1).
    n_frames : int
        Frames of the horizon.
    n_inputs : int
        Plant inputs (command, faults, noise).
    max_boxes : int
        Sub-box budget per residual, side and plant box.

    Returns
    -------
    ProofEstimate

    Examples
    --------
    >>> e = proof_estimate(7, 1, 2001, 8)
    >>> e.sub_boxes, round(e.seconds_per_box, 4)
    (3584, 0.0058)
    """
    boxes = 2 * n_residuals * max(n_plant_boxes, 1) * max_boxes
    per_box = (_PROOF_S_PER_BOX + PROOF_S_PER_FRAME * n_frames) * n_residuals
    # h, its |h| and h^2 (residuals x inputs x frames), powers and products of a 16-state block, transforms
    memory = 8 * n_frames * (3 * n_residuals * n_inputs + 16 * (16 + n_inputs + n_residuals) + 8 * n_residuals)
    return ProofEstimate(int(boxes), int(n_frames), float(per_box), int(memory))


def row_bytes(n_residuals: int) -> int:
    """Peak memory [bytes] of one store row read back: measured ~3.0 kB with 7 residuals (paper.yaml)."""
    return 1000 + 300 * n_residuals


def run_estimate(n_subproblems: int, n_residuals: int, cfg, coverage) -> RunEstimate:
    """The most simulations a run with these settings (:class:`wcopt.search.Settings`) can make."""
    per_point = len(cfg.seeds)
    restarts = sum(cfg.budget * 2 ** max(0, k - 1) for k in range(cfg.max_restarts))
    confirm = 2 * n_residuals * coverage.candidates * coverage.realizations if cfg.confirm else 0
    simulations = int(n_subproblems * restarts * per_point + confirm)
    return RunEstimate(simulations, int(n_subproblems), simulations * row_bytes(n_residuals))


def check_run(estimate: RunEstimate, max_simulations: float | None = None) -> None:
    """Refuse a run that may exceed the simulation budget, with the figure and the limit."""
    limit = max_simulations if max_simulations is not None else env_limit("WCOPT_MAX_SIMULATIONS", MAX_SIMULATIONS)
    if isinstance(limit, bool) or not (isinstance(limit, (int, float)) and math.isfinite(limit) and limit > 0):
        raise SpecError(f"--max-simulations {limit!r}: must be a finite number > 0")   # nan would switch it off
    if estimate.simulations > limit:
        raise CampaignError(f"this campaign may run up to {estimate.simulations:,} simulations "
                        f"({estimate.subproblems} subproblems), more than the limit of {int(limit):,}; "
                        "lower optimizer.budget, max_restarts or noise.realizations, or raise the limit "
                        "(--max-simulations N or WCOPT_MAX_SIMULATIONS)")
    memory = env_limit("WCOPT_MAX_MEMORY_GIB", MAX_MEMORY_GIB)
    if estimate.memory_bytes > memory * 2**30:
        raise CampaignError(f"this campaign may run up to {estimate.simulations:,} simulations, whose rows would "
                        f"need about {estimate.memory_bytes / 2**30:,.1f} GiB of memory when its bounds are "
                        f"computed, more than the limit of {memory:g} GiB; lower optimizer.budget, max_restarts "
                        "or noise.realizations, or raise the limit (WCOPT_MAX_MEMORY_GIB)")
    if estimate.proof is not None and estimate.proof.memory_bytes > memory * 2**30:
        raise CampaignError(f"the proof of this campaign evaluates {estimate.proof.frames:,} frames at once, which "
                            f"would need about {estimate.proof.memory_bytes / 2**30:.3g} GiB of memory, more than "
                            f"the limit of {memory:g} GiB; run it with --no-proof, shorten duration_s, or raise the "
                            "limit (WCOPT_MAX_MEMORY_GIB)")


def check_trace_memory(duration_s: float, frame_s: float, n_series: int, n_scenarios: int = 1,
                       flag: str = "--duration") -> int:
    """Frames of a horizon whose traces fit the memory budget; one SpecError line otherwise.

    Parameters
    ----------
    duration_s, frame_s : float
        Horizon and frame [s].
    n_series : int
        Time series kept per scenario (residuals, theta, inputs...).
    n_scenarios : int
        Scenarios in the batch.
    flag : str
        Where the horizon came from, for the message (an option, or a file's field).
    """
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise SpecError(f"{flag} {duration_s!r}: must be a finite number > 0 [s]")
    frames = math.floor(duration_s / frame_s) + 1
    need = frames * n_series * n_scenarios * 8 * 2
    limit = env_limit("WCOPT_MAX_MEMORY_GIB", MAX_MEMORY_GIB)
    if need > limit * 2**30:
        raise SpecError(f"{flag} {duration_s:g} s: {frames:,} frames of {frame_s:g} s would need about "
                        f"{need / 2**30:,.1f} GiB of traces, more than the limit of {limit:g} GiB "
                        "(WCOPT_MAX_MEMORY_GIB)")
    return frames


def check_validation(n: int, epsilon: float, beta: float) -> None:
    """Refuse a validation of more scenarios than the simulation limit, before drawing them."""
    limit = env_limit("WCOPT_MAX_SIMULATIONS", MAX_SIMULATIONS)
    if n > limit:
        count = f"{n:,}" if n < 10**15 else f"{float(n):.3g}"
        raise SpecError(f"--epsilon {epsilon:g} --beta {beta:g}: {count} scenarios to simulate, more than the limit "
                        f"of {int(limit):,}; give a larger epsilon or beta, or raise the limit "
                        "(WCOPT_MAX_SIMULATIONS)")


def check_families(n: int) -> None:
    """Refuse a campaign whose discrete choices multiply into more than the family limit, before listing them."""
    limit = env_limit("WCOPT_MAX_FAMILIES", MAX_FAMILIES)
    if n > limit:
        raise CampaignError(f"this campaign expands into {n:,} families (its operating points, parameter sets, "
                        f"manoeuvre and fault choices multiplied), more than the limit of {int(limit):,}; give "
                        "ranges ({min, max}) instead of long lists of values, or raise the limit (WCOPT_MAX_FAMILIES)")


def max_local_workers() -> int:
    """Most local worker processes: 4 per core."""
    return 4 * (os.cpu_count() or 1)


def check_workers(workers: int, scheduler: str | None) -> None:
    """Refuse more local workers than :func:`max_local_workers` (a remote scheduler has its own)."""
    if not scheduler and workers > max_local_workers():
        raise SpecError(f"--workers {workers}: more local processes than this machine can run "
                        f"({os.cpu_count()} cores; at most {max_local_workers()})")
