"""Lane occupancy: how a simulator's calls filled the kernel's blocks.

Every batched simulator (:class:`wcopt.kernel.nonlinear.BatchSimulator`,
:class:`wcopt.linear.adapter.LinearBatchSimulator`) counts what it ran in
a :class:`KernelCalls`: its ``run`` calls, the scenarios simulated and,
for the lane kernel, the full blocks of :data:`wcopt.kernel.lanes.LANES`
scenarios, the scenarios left to the 8-lane kernel and the padding lanes
it ran for them. The counts are kept per simulator (``kernel_calls``) and
per process (:func:`process_calls`); they only count, they never change
what is computed. A worker's counts travel back to the driver with its
results (:class:`wcopt.search.FamilyResult`), which sums them per phase
(:class:`KernelOccupancy`: search, confirmation) for ``run.log``, ``run.json``
and ``wcopt run --json``.

This module imports nothing of wcopt, so that every layer may count with it.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

__all__ = ["KernelCalls", "KernelOccupancy", "WIDE_BLOCK_COST", "PAD", "lane_split", "lane_calls", "calls_of", "note_calls",
           "process_calls"]

#: Wall time of one block of the wide (64-lane) kernel, in blocks of the narrow (8-lane) one, each on
#: one thread: 44 ms against 9 ms for the elevator on znver5 (``python benchmarks/padding.py``).
WIDE_BLOCK_COST = 4.9

#: ``"always"`` or ``"never"`` pads a batch's rest into a wide block whatever it costs (benchmarks and
#: tests); None: :func:`lane_split`'s cost model decides.
PAD: str | None = None


@dataclass(frozen=True, slots=True)
class KernelCalls:
    """Kernel calls of a simulator and how they filled the lanes.

    Counts add up (``a + b``) and subtract (``after - before``: what ran
    in between).

    Attributes
    ----------
    calls : int
        ``run`` calls (batches) [-].
    scenarios : int
        Scenarios simulated [-].
    full_blocks : int
        Blocks of ``lanes`` scenarios run on the wide lane kernel [-].
    small_scenarios : int
        Scenarios run on the narrow (``small_lanes``) lane kernel: the rest
        of each batch after its full blocks [-].
    small_blocks : int
        Blocks the narrow kernel ran for them [-].
    padding_lanes : int
        Lanes of those blocks that held padding (copies of the batch's last
        scenario), ``small_blocks * small_lanes - small_scenarios`` [-].
    partial_blocks : int
        Wide blocks run partly filled: a batch's rest padded to ``lanes``
        where that is faster (:func:`lane_split`) [-].
    partial_scenarios : int
        Scenarios of those blocks [-].
    lanes : int
        Lanes of a full block (64); 0: no lane kernel (the scalar and numpy
        engines, linear models), every scenario counts outside full blocks.
    small_lanes : int
        Lanes of the narrow kernel's block (8); 0: none.
    """

    calls: int = 0
    scenarios: int = 0
    full_blocks: int = 0
    small_scenarios: int = 0
    small_blocks: int = 0
    padding_lanes: int = 0
    partial_blocks: int = 0
    partial_scenarios: int = 0
    lanes: int = 0
    small_lanes: int = 0

    @property
    def per_call(self) -> float:
        """Scenarios per call [-] (0 with no call)."""
        return self.scenarios / self.calls if self.calls else 0.0

    @property
    def full_block_share(self) -> float:
        """Share of the scenarios that ran in full blocks [-], 0 to 1 (0 with none, or no lane kernel)."""
        return self.lanes * self.full_blocks / self.scenarios if self.scenarios else 0.0

    def __add__(self, other: "KernelCalls") -> "KernelCalls":
        counts = {f.name: getattr(self, f.name) + getattr(other, f.name) for f in fields(self)
                  if f.name not in ("lanes", "small_lanes")}
        return KernelCalls(**counts, lanes=max(self.lanes, other.lanes),
                           small_lanes=max(self.small_lanes, other.small_lanes))

    def __sub__(self, other: "KernelCalls") -> "KernelCalls":
        counts = {f.name: getattr(self, f.name) - getattr(other, f.name) for f in fields(self)
                  if f.name not in ("lanes", "small_lanes")}
        return KernelCalls(**counts, lanes=self.lanes, small_lanes=self.small_lanes)

    def text(self) -> str:
        """One line: ``"N calls, M scenarios, M/N per call, X % in full 64-lane blocks"`` (and the rest).

        Examples
        --------
        >>> print(lane_calls(130, 64, 8).text())
        1 call, 130 scenarios, 130.0 per call, 98.5 % in full 64-lane blocks (2 blocks), 2 on the 8-lane
        kernel (1 block, 6 padding lanes)
        """
        head = f"{_n(self.calls, 'call')}, {_n(self.scenarios, 'scenario')}, {self.per_call:.1f} per call"
        if not self.lanes:
            return head + " (no lane kernel)"
        head += (f", {100 * self.full_block_share:.1f} % in full {self.lanes}-lane blocks "
                 f"({_n(self.full_blocks, 'block')})")
        if self.partial_blocks:
            head += f", {self.partial_scenarios} in {_n(self.partial_blocks, 'padded block')}"
        if self.small_lanes:
            head += (f", {self.small_scenarios} on the {self.small_lanes}-lane kernel "
                     f"({_n(self.small_blocks, 'block')}, {_n(self.padding_lanes, 'padding lane')})")
        return head

    def to_dict(self) -> dict:
        """JSON-safe fields, with ``per_call`` and ``full_block_share``."""
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        return {"calls": d.pop("calls"), "scenarios": d.pop("scenarios"), "per_call": self.per_call,
                "full_block_share": self.full_block_share, **d}

    @classmethod
    def from_dict(cls, d: dict) -> "KernelCalls":
        """Inverse of :meth:`to_dict` (the derived figures are ignored)."""
        return cls(**{f.name: int(d.get(f.name, 0)) for f in fields(cls)})


def _n(count: int, noun: str) -> str:
    """``"1 call"``, ``"2 calls"``."""
    return f"{count} {noun}{'' if count == 1 else 's'}"


def lane_split(n: int, lanes: int, small_lanes: int, threads: int = 1) -> int:
    """The rows of a batch of ``n`` that run on the wide kernel (the rest runs on the narrow one).

    Whole blocks of ``lanes``, and the rest too, as one padded block, when
    that is faster: blocks run ``threads`` at a time, so a padded block is
    free where the last round of wide blocks leaves a thread idle, and costs
    :data:`WIDE_BLOCK_COST` narrow blocks where it does not. Either way every
    scenario's results are the same bits (the kernels compute each lane alike).

    Parameters
    ----------
    n : int
        Scenarios of the batch [-].
    lanes, small_lanes : int
        Lanes of the wide and the narrow kernel's blocks [-] (``small_lanes``
        0: no narrow kernel, everything runs wide).
    threads : int
        Threads the kernels run their blocks on [-].

    Returns
    -------
    int
        Rows ``0 .. k - 1`` run wide.

    Examples
    --------
    >>> lane_split(130, 64, 8, threads=2), lane_split(100, 64, 8, threads=2), lane_split(63, 64, 8, threads=2)
    (128, 100, 0)
    >>> lane_split(40, 64, 8, threads=1), lane_split(32, 64, 8, threads=1), lane_split(20, 64, 0)
    (40, 0, 20)
    """
    full, rest = divmod(int(n), int(lanes))
    if not small_lanes or not rest or PAD == "always":
        return int(n)
    if PAD == "never":
        return full * int(lanes)
    t = max(1, int(threads))
    narrow = -(-full // t) * WIDE_BLOCK_COST + -(-(-(-rest // int(small_lanes))) // t)
    padded = -(-(full + 1) // t) * WIDE_BLOCK_COST
    return int(n) if padded < narrow else full * int(lanes)


def lane_calls(n: int, lanes: int, small_lanes: int, threads: int = 1) -> KernelCalls:
    """The counts of one call of ``n`` scenarios on the lane kernels.

    ``n // lanes`` full blocks on the wide kernel; the rest on the narrow
    one, padded up to a multiple of ``small_lanes``, or in one padded wide
    block (:func:`lane_split`: the blocks
    :meth:`wcopt.kernel.nonlinear.BatchSimulator.run` runs).

    Parameters
    ----------
    n : int
        Scenarios of the call [-].
    lanes : int
        Lanes of a full block [-].
    small_lanes : int
        Lanes of the narrow kernel's block [-] (0: the rest runs in one
        padded wide block).
    threads : int
        Threads of the kernels [-] (:func:`lane_split`).

    Returns
    -------
    KernelCalls
        One call.

    Examples
    --------
    >>> c = lane_calls(130, 64, 8)
    >>> c.full_blocks, c.small_scenarios, c.small_blocks, c.padding_lanes, c.partial_blocks
    (2, 2, 1, 6, 0)
    >>> c = lane_calls(100, 64, 8, threads=2)
    >>> c.full_blocks, c.small_scenarios, c.partial_blocks, c.partial_scenarios
    (1, 0, 1, 36)
    """
    full, rest = divmod(int(n), int(lanes))
    if lane_split(n, lanes, small_lanes, threads) == int(n) and rest:
        return KernelCalls(1, int(n), full, 0, 0, 0, 1, rest, int(lanes), int(small_lanes))
    blocks = -(-rest // int(small_lanes)) if rest else 0
    return KernelCalls(1, int(n), full, rest, blocks, blocks * int(small_lanes) - rest, 0, 0, int(lanes),
                       int(small_lanes))


def calls_of(simulator) -> KernelCalls:
    """A simulator's ``kernel_calls`` (none for a simulator that does not count, e.g. a user's own)."""
    calls = getattr(simulator, "kernel_calls", None)
    return calls if isinstance(calls, KernelCalls) else KernelCalls()


_PROCESS = [KernelCalls()]


def note_calls(calls: KernelCalls) -> None:
    """Add a simulator's new calls to this process's count (:func:`process_calls`)."""
    _PROCESS[0] = _PROCESS[0] + calls


def process_calls() -> KernelCalls:
    """Every kernel call of every simulator of this process so far (a benchmark takes differences)."""
    return _PROCESS[0]


@dataclass(frozen=True, slots=True)
class KernelOccupancy:
    """A run's kernel calls by phase: what ``run.log``, ``run.json`` and ``wcopt run --json`` report.

    Attributes
    ----------
    search : KernelCalls
        The searches' calls (points of the optimizers, one batch per call).
    confirmation : KernelCalls
        The confirmation's calls (batches of fresh-noise draws).
    """

    search: KernelCalls = field(default_factory=KernelCalls)
    confirmation: KernelCalls = field(default_factory=KernelCalls)

    @property
    def total(self) -> KernelCalls:
        """Both phases together."""
        return self.search + self.confirmation

    def to_dict(self) -> dict:
        """The total's :meth:`KernelCalls.to_dict`, with ``phases``: ``{"search": ..., "confirmation": ...}``."""
        return {**self.total.to_dict(), "phases": {"search": self.search.to_dict(),
                                                   "confirmation": self.confirmation.to_dict()}}

    @classmethod
    def from_dict(cls, d: dict) -> "KernelOccupancy":
        """Inverse of :meth:`to_dict`."""
        phases = d.get("phases", {})
        return cls(KernelCalls.from_dict(phases.get("search", {})),
                   KernelCalls.from_dict(phases.get("confirmation", {})))
