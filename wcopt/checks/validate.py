"""Monte Carlo validation of a finished run: i.i.d. scenarios, fresh noise, a stated certificate.

``wcopt validate OUT`` draws N scenarios from the campaign of the run in
``OUT``: the families in turn (each the same share), each continuous
variable uniform over its box, every scenario with its own fresh noise seed.
It replays them at the run's thresholds and counts, per residual, the
scenarios above J^f and at or above J_th on the side that must not fire,
and below J^d and below J_th in the detection window on the side that must.

A scenario *crosses J_th* when any residual fires that must not, or any
residual that must fire stays below J_th somewhere in its window. With k
crossings among N i.i.d. draws, the exact one-sided (Clopper-Pearson)
bound p_u with P(X <= k | N, p_u) = beta holds with confidence 1 - beta;
for k = 0 it is 1 - beta^(1/N), at most epsilon when
N >= ln(1/beta) / ln(1/(1 - epsilon)) (:func:`sample_size`).

Every exceedance of a bound is committed to the run's store with its own
seed, so a following ``wcopt run`` on the folder takes it into J^f or J^d.

A draw whose simulation diverges follows the campaign's ``on_divergence``:
``fail`` stops (one line, exit 2), ``exclude`` counts it apart (not a
crossing; the statement says how many were excluded), ``worst`` counts its
theta as unbounded (a false alarm of every residual that must not fire, a
detection of every one that must). Each is committed to the store.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from wcopt.model.contract import Scenario
from wcopt.errors import SpecError

__all__ = ["ResidualValidation", "Validation", "sample_size", "validate", "VALIDATION_FILE"]

#: In a run's output folder: the last validation (JSON).
VALIDATION_FILE = "validation.json"
_BATCH = 1024


def sample_size(epsilon: float, beta: float) -> int:
    """Smallest N with (1 - epsilon)^N <= beta: zero crossings in N draws prove P(cross) <= epsilon.

    >>> sample_size(1e-4, 1e-6)
    138149
    """
    for name, v in (("epsilon", epsilon), ("beta", beta)):
        if not (isinstance(v, (int, float)) and 0 < v < 1):
            raise SpecError(f"--{name} {v!r}: must lie in (0, 1)")
    return max(1, int(math.ceil(math.log(beta) / math.log1p(-epsilon) - 1e-9)))    # (1 - epsilon)^0 > beta


def _check_every_family_drawn(n: int, n_families: int, epsilon: float, beta: float) -> None:
    """Refuse fewer draws than families: a family never drawn (its residuals' J^d sides) would go unchecked.

    Raises
    ------
    SpecError
        Naming ``--epsilon``, N, the families and the largest epsilon that
        draws each of them (``1 - beta^(1 / families)``).
    """
    if n >= n_families:
        return
    largest = 1.0 - beta ** (1.0 / n_families)
    shown = f"{largest:.3g}"
    while sample_size(float(shown), beta) < n_families:      # the figure we print must itself be usable
        largest = math.nextafter(float(shown), 0.0) * (1 - 1e-3)
        shown = f"{largest:.3g}"
    raise SpecError(f"--epsilon {epsilon!r} --beta {beta:g}: {n} scenario{'s' if n != 1 else ''} to draw, fewer "
                    f"than the run's {n_families} families (each must be drawn at least once); give an epsilon "
                    f"in (0, {shown}]")


@dataclass(frozen=True, slots=True)
class ResidualValidation:
    """One residual's validation, in its unit.

    Attributes
    ----------
    residual, unit : str
        Name and unit.
    j_false, j_detect, threshold : float
        The run's bounds and J_th.
    n_false, n_detect : int
        Scenarios on the side that must not fire, and on the side that must.
    max_false : float
        Largest sup theta on the must-not-fire side (-inf: none).
    min_detect : float
        Smallest window minimum of theta on the must-fire side (inf: none).
    above_j_false, false_alarms : int
        Scenarios above J^f, and at or above J_th, on the must-not-fire side.
    below_j_detect, missed : int
        Scenarios below J^d, and below J_th, on the must-fire side.
    witness_false, witness_detect : dict or None
        ``{"family", "value", "time_s", "scenario"}`` of the extremes.
    """

    residual: str
    unit: str
    j_false: float
    j_detect: float
    threshold: float
    n_false: int
    n_detect: int
    max_false: float
    min_detect: float
    above_j_false: int
    false_alarms: int
    below_j_detect: int
    missed: int
    witness_false: dict | None
    witness_detect: dict | None


@dataclass(frozen=True, slots=True)
class Validation:
    """A validation of a run: the certificate and each residual's counts.

    Attributes
    ----------
    epsilon, beta : float
        The target crossing probability and the risk of the statement.
    n_scenarios : int
        Draws (:func:`sample_size`).
    seed : int
        Seed of the draws and of the fresh noise seeds.
    crossings : int
        Scenarios that cross J_th (module docstring).
    probability_bound : float
        p_u: with confidence 1 - beta, P(a drawn scenario crosses J_th) <= p_u.
    statement : str
        The statement in words.
    residuals : tuple of ResidualValidation
        Per residual.
    committed : int
        Exceedances of a bound committed to the store.
    diverged : int
        Draws whose simulation diverged (``on_divergence`` says what they count as).
    diverged_witnesses : tuple of dict
        The first few of them, ``{"family", "description", "scenario"}`` (replayable).
    """

    epsilon: float
    beta: float
    n_scenarios: int
    seed: int
    crossings: int
    probability_bound: float
    statement: str
    residuals: tuple
    committed: int
    diverged: int = 0
    diverged_witnesses: tuple = ()

    def to_dict(self) -> dict:
        """JSON-safe form (what ``validation.json`` holds; infinities as strings via strict JSON)."""
        return asdict(self)


class _Tally:
    """Running extremes and counts of one residual."""

    def __init__(self, r):
        self.r = r
        self.n = [0, 0]
        self.best = [(-math.inf, None), (math.inf, None)]
        self.counts = [0, 0, 0, 0]      # above J^f, false alarms, below J^d, missed

    def add_false(self, v: float, witness) -> None:
        """One scenario that must not fire; ``witness()`` builds its record (only for a new extreme)."""
        self.n[0] += 1
        self.counts[0] += int(v > self.r.j_false)
        self.counts[1] += int(v >= self.r.threshold)
        if v > self.best[0][0]:
            self.best[0] = (v, witness())

    def add_detect(self, v: float, witness) -> None:
        """One scenario that must fire; ``witness()`` as for :meth:`add_false`."""
        self.n[1] += 1
        self.counts[2] += int(v < self.r.j_detect)
        self.counts[3] += int(v < self.r.threshold)
        if v < self.best[1][0]:
            self.best[1] = (v, witness())

    def result(self) -> ResidualValidation:
        r = self.r
        return ResidualValidation(r.residual, r.unit, r.j_false, r.j_detect, r.threshold, self.n[0], self.n[1],
                                  self.best[0][0], self.best[1][0], self.counts[0], self.counts[1],
                                  self.counts[2], self.counts[3],
                                  self.best[0][1], self.best[1][1])


def _draws(families, n: int, seed: int):
    """(family index, point, noise seed) of n draws: families in turn, points drawn in their boxes.

    Each variable is uniform over its box unless the campaign gives it a
    distribution (:class:`wcopt.spec.Distribution`, by its quantile function).
    """
    rng = np.random.default_rng([seed, 0x76616C])     # "val": a stream of its own
    for i in range(n):
        f = i % len(families)
        fam = families[f]
        laws = fam.distributions or (None,) * len(fam.variables)
        x = [lo + (hi - lo) * u if law is None else law.ppf(float(u), lo, hi)
             for (_, lo, hi, _), law, u in zip(fam.variables, laws, rng.random(len(fam.variables)))]
        yield f, x, int(rng.integers(2, 2**62))


def _laws(families) -> str:
    """How the draws were made, in words."""
    named = sorted({f"{lab} {law.kind}" for fam in families for (lab, _), law in zip(fam.labels, fam.distributions)
                    if law is not None})
    return "uniform in their boxes" if not named else f"uniform in their boxes except {', '.join(named)}"


def _open_run(out_dir: Path, named=None, progress=lambda message: None):
    """(plan, job, thresholds, store) of a finished run in ``out_dir``, or one SpecError line.

    The plan is :func:`wcopt.worstcase.plan_campaign`'s, the job its
    :class:`wcopt.search.SearchJob` (with the campaign); an older store is
    upgraded on opening, said in one ``progress`` line.
    """
    from wcopt.files.export import read_thresholds
    from wcopt.files.runrecord import campaign_of, check_tied
    from wcopt.search import SearchJob
    from wcopt.spec import load_campaign
    from wcopt.store import EvaluationStore
    from wcopt.worstcase import plan_campaign
    if not (out_dir / "store.sqlite").is_file():
        raise SpecError(f"{out_dir}: no finished `wcopt run` here (no store.sqlite)")
    campaign_path, quick = campaign_of(out_dir, named)
    campaign = load_campaign(campaign_path)
    setup = plan_campaign(campaign, campaign_path, quick)
    check_tied(out_dir, setup.store_hash)
    ts = read_thresholds(out_dir / "thresholds.yaml")
    if [r.residual for r in ts.residuals] != list(setup.model.residuals):
        raise SpecError(f"{out_dir / 'thresholds.yaml'}: its residuals are not those of {campaign_path}")
    store = EvaluationStore.open(out_dir / "store.sqlite", setup.store_hash, campaign.name, create=False)
    if store.upgrade_note:
        progress(store.upgrade_note)
    pending = len(setup.subs) - len(set(store.done()) & {s.id for s in setup.subs})
    if pending:
        store.close()
        raise SpecError(f"{out_dir}: the run has not finished ({pending} subproblems left); `wcopt run` resumes it")
    return setup, SearchJob.of(setup, campaign, quick), ts, store


def _bound(k: int, n: int, beta: float) -> float:
    """Exact one-sided upper confidence bound on a probability from k events in n draws."""
    if k == 0:
        return -math.expm1(math.log(beta) / n)          # 1 - beta^(1/n)
    from scipy.stats import beta as beta_dist
    return float(beta_dist.ppf(1 - beta, k + 1, n - k)) if k < n else 1.0


def _batch(res, setup, campaign, draws, th, tallies, store, diverged: list) -> tuple[int, int]:
    """Tally one simulated batch of draws; (scenarios crossing J_th, rows committed).

    A diverged draw is appended to ``diverged`` as a replayable scenario
    (``fail``: committed, then one SimulationError line).
    """
    from wcopt.errors import SimulationError
    from wcopt.scenarios import Side
    from wcopt.search import NewRow
    from wcopt.thresholds import Witness
    fams = setup.families
    crossings, rows = 0, []
    unbounded = campaign.on_divergence == "worst"
    for k, (f, x, seed) in enumerate(draws):
        def scenario(f=f, x=x, seed=seed):   # built only for a new extreme or a divergence
            p = fams[f].parameters(x)
            return Scenario(tuple(sorted(p.items())), seed, campaign.duration_s,
                            tuple(float(t) for t in fams[f].window(p)))

        fam, crossed, exceeds = fams[f], False, False
        if res.diverged[k]:
            if store.lookup(fam.id, x, seed) is None:
                rows.append(NewRow.of(fam.id, x, res, k, seed))
            if campaign.on_divergence == "fail":
                store.record_many(rows)
                raise SimulationError(f"validation: simulation diverged at {scenario().describe()} "
                                      "(on_divergence: fail)")
            diverged.append({"family": fam.id, "description": f"{fam.describe(x)}; noise seed {seed}",
                             "scenario": scenario().to_dict()})
            if not unbounded:
                continue
        for j, tally in enumerate(tallies):
            side = Side.of_entry(fam.entry(setup.S, j))
            if side is Side.FALSE:
                v, t = float(res.sup[k, j]), float(res.sup_time_s[k, j])
                if res.diverged[k]:     # on_divergence: worst: an unbounded theta fires it
                    v, t = math.inf, math.nan
                tally.add_false(v, lambda: Witness(fam.id, scenario(), v, t).to_dict())
                crossed |= bool(v >= th[j])
                exceeds |= bool(v > tally.r.j_false)
            elif side is Side.DETECT:
                v, t = float(res.window_min[k, j]), float(res.window_min_time_s[k, j])
                if res.diverged[k]:     # on_divergence: worst: an unbounded theta is a detection
                    v, t = math.inf, math.nan
                tally.add_detect(v, lambda: Witness(fam.id, scenario(), v, t).to_dict())
                crossed |= bool(v < th[j])
                exceeds |= bool(v < tally.r.j_detect)
        crossings += int(crossed)
        if exceeds and not res.diverged[k] and store.lookup(fam.id, x, seed) is None:    # a following `wcopt run` takes it in
            rows.append(NewRow.of(fam.id, x, res, k, seed))
    store.record_many(rows)
    return crossings, len(rows)


def validate(out_dir, epsilon: float = 1e-3, beta: float = 1e-6, seed: int = 1,
             progress=lambda message: None, workers: int = 1, backend: str | None = None,
             scheduler: str | None = None, campaign=None) -> Validation:
    """Validate a finished run with i.i.d. draws from its campaign (module docstring).

    Parameters
    ----------
    out_dir : path
        Output folder of a finished ``wcopt run``.
    epsilon : float
        Target crossing probability, in (0, 1); sets N (:func:`sample_size`).
    beta : float
        Risk of the statement, in (0, 1): it holds with confidence 1 - beta.
    seed : int
        Seed of the draws (points and noise seeds), >= 0.
    progress : callable
        One-line progress messages.
    workers, backend, scheduler : int, str or None, str or None
        Where batches run, as for ``wcopt run`` (:func:`wcopt.runner.open_runner`);
        the result does not depend on them.
    campaign : path, optional
        The run's campaign file (default: the one ``run.json`` records, if
        this user ran it on this machine: :func:`wcopt.runrecord.campaign_of`).

    Returns
    -------
    Validation
        Also written to ``out_dir/validation.json``.

    Raises
    ------
    SpecError
        epsilon or beta outside (0, 1), a bad seed, or no finished run in
        ``out_dir`` (the store is left as it is).
    """
    from wcopt.budget import check_validation
    from wcopt.files.outdir import writer
    n = sample_size(epsilon, beta)
    check_validation(n, epsilon, beta)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SpecError(f"--seed {seed!r}: must be an integer >= 0")
    with writer(out_dir, create=False):     # not while a run or another validation writes there
        return _validate(Path(out_dir), n, epsilon, beta, seed, progress, workers, backend, scheduler, campaign)


def _validate(out_dir: Path, n: int, epsilon: float, beta: float, seed: int, progress,
              workers: int, backend, scheduler, named) -> Validation:
    from wcopt.files.export import strict_json, write_text_atomic
    from wcopt.runner import open_runner
    from wcopt.search import simulate_draws
    runner = open_runner(workers, backend, scheduler)
    try:
        setup, job, ts, store = _open_run(out_dir, named, progress)
    except Exception:
        runner.close()
        raise
    try:
        _check_every_family_drawn(n, len(setup.families), epsilon, beta)
    except SpecError:
        store.close()
        runner.close()
        raise
    th = np.array([r.threshold for r in ts.residuals], dtype=float)
    tallies = [_Tally(r) for r in ts.residuals]
    crossings = committed = 0
    diverged: list = []
    try:
        draws = list(_draws(setup.families, n, seed))
        batches = [draws[i:i + _BATCH] for i in range(0, n, _BATCH)]
        for i, res in enumerate(simulate_draws(runner, job, batches, th)):
            c, k = _batch(res, setup, job.campaign, batches[i], th, tallies, store, diverged)
            crossings, committed = crossings + c, committed + k
            progress(f"validated {min((i + 1) * _BATCH, n)}/{n} scenarios: {crossings} cross J_th"
                     + (f", {len(diverged)} diverged (on_divergence: {job.campaign.on_divergence})" if diverged else ""))
    finally:
        store.close()
        runner.close()
    p_u = _bound(crossings, n, beta)
    statement = (f"with confidence 1 - {beta:g}, a scenario drawn from this campaign (families in equal shares, "
                 f"variables {_laws(setup.families)}, fresh noise) crosses J_th with probability at most {p_u:.3g}"
                 + (f" ({crossings} crossings in {n} draws)" if crossings else f" (0 crossings in {n} draws)")
                 + _diverged_words(len(diverged), job.campaign.on_divergence)
                 + _unthresholded_words(ts))
    v = Validation(float(epsilon), float(beta), n, seed, crossings, p_u, statement,
                   tuple(t.result() for t in tallies), committed, len(diverged), tuple(diverged[:3]))
    tied = {"store_hash": setup.store_hash, **v.to_dict()}     # tied to its run folder (wcopt.runrecord)
    write_text_atomic(out_dir / VALIDATION_FILE, json.dumps(strict_json(tied), indent=1, allow_nan=False))
    _record_in_thresholds(out_dir / "thresholds.yaml", ts, v)
    return v


def _unthresholded_words(ts) -> str:
    """What the statement says of residuals without a threshold (empty: none): they cannot cross one."""
    none = [r.residual for r in ts.residuals if not math.isfinite(r.threshold)]
    return (f"; {', '.join(none)} ha{'ve' if len(none) > 1 else 's'} no threshold, so no draw can cross it: "
            "not validated" if none else "")


def _diverged_words(n: int, policy: str) -> str:
    """What the statement says of ``n`` diverged draws under ``on_divergence`` ``policy`` (empty: none)."""
    if not n:
        return ""
    if policy == "worst":
        return f"; {n} draw{'s' if n != 1 else ''} diverged, counted as unbounded theta (on_divergence: worst)"
    return (f"; excluding {n} diverged draw{'s' if n != 1 else ''} (on_divergence: exclude: the model left its "
            "valid domain there), which are not counted among the draws that cross")


def _record_in_thresholds(path: Path, ts, v: Validation) -> None:
    """Write each bound's validation figures into the evidence of ``thresholds.yaml`` (schema 2)."""
    import dataclasses

    from wcopt.evidence import BoundValidation, with_validation
    from wcopt.files.export import write_thresholds
    by_name = {r.residual: r for r in v.residuals}
    out = []
    for r in ts.residuals:
        rv = by_name[r.residual]
        ef = with_validation(r.evidence_false, BoundValidation(v.epsilon, v.beta, v.seed, rv.n_false, rv.max_false,
                                                               rv.above_j_false, rv.false_alarms))
        ed = with_validation(r.evidence_detect, BoundValidation(v.epsilon, v.beta, v.seed, rv.n_detect,
                                                                rv.min_detect, rv.below_j_detect, rv.missed))
        out.append(dataclasses.replace(r, evidence_false=ef, evidence_detect=ed))
    write_thresholds(dataclasses.replace(ts, residuals=tuple(out)), path)
