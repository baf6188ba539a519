"""Confirm the bounds with fresh noise: the points that define them, under n new realizations.

The search worst-cases the deterministic factors under the campaign's
``noise.realizations`` seeds (common random numbers). The random inputs
are then covered as ``noise.coverage`` states: for each residual and side,
the ``candidates`` best distinct points of the search are simulated under
``n = ceil(ln beta / ln(1 - p))`` fresh noise seeds, the same for every
point. At a point x, the largest of n i.i.d. realizations of sup theta_j
lies below the upper p-quantile of sup theta_j(x, noise) only with
probability (1 - p)^n <= beta; so J^f, taken over every stored evaluation
(these included), is at least that quantile at every confirmed point with
confidence 1 - beta, and J^d at most the lower p-quantile of the window
minimum. The rows go into the store like any other: a resumed run
simulates only what is missing, and the witnesses carry their seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wcopt.errors import SimulationError
from wcopt.scenarios import Side
from wcopt.search import NewRow, SearchJob, decoded, diverged_text, simulate_draws, worst_of

__all__ = ["Confirmation", "confirmation_seeds", "candidates", "confirm"]

#: Scenarios per confirmation batch.
_BATCH = 1024


@dataclass(frozen=True, slots=True)
class Confirmation:
    """What the confirmation did.

    Attributes
    ----------
    points : int
        Distinct points confirmed.
    realizations : int
        Fresh noise seeds per point (n).
    simulated : int
        Simulations this run (the rest were in the store).
    diverged : int
        Of those, simulations that diverged (kept in the store, counted as
        the campaign's ``on_divergence`` says).
    """

    points: int
    realizations: int
    simulated: int
    diverged: int = 0


def confirmation_seeds(noise) -> tuple[int, ...]:
    """The n fresh noise seeds of a campaign's ``noise`` block, disjoint from its search seeds."""
    n = noise.coverage.realizations
    rng = np.random.default_rng([noise.seed, 0x636F6E66])     # "conf": a stream of its own
    search, out = set(noise.search_seeds), list[int]()
    while len(out) < n:
        s = int(rng.integers(2**32, 2**62))
        if s not in search and s not in out:
            out.append(s)
    return tuple(out)


def candidates(records, setup, noise, policy: str = "exclude") -> list[tuple[int, tuple]]:
    """The points to confirm: per residual and side, the ``coverage.candidates`` best (family index, x).

    Ranked on every stored row (:func:`wcopt.search.decoded`: values as
    :class:`~wcopt.search.Evaluation`) except the confirmation's own, so a
    resumed confirmation picks the same points. ``setup`` is the
    :class:`~wcopt.worstcase.CampaignPlan`; a diverged row ranks as the
    campaign's ``on_divergence`` ``policy`` counts it (:func:`wcopt.search.bound_view`).
    """
    fam_of = {f.id: i for i, f in enumerate(setup.families)}
    skip = set(confirmation_seeds(noise))
    rows: dict = {}
    for r in records:
        if r.family_id in fam_of and r.seed not in skip:
            rows.setdefault((fam_of[r.family_id], tuple(r.x)), []).append(r.values)
    worst = {k: worst_of(v, policy) for k, v in rows.items()}
    keys = sorted(worst)                        # canonical order: ties resolve the same way every run
    chosen: list = []
    for j in range(len(setup.model.residuals)):
        for side in Side:
            pool = [k for k in keys if setup.families[k[0]].entry(setup.S, j) == side.entry]
            if side is Side.FALSE:
                pool.sort(key=lambda k: -worst[k].sup[j])
            else:
                pool = [k for k in pool if np.isfinite(worst[k].window_min[j])]
                pool.sort(key=lambda k: worst[k].window_min[j])
            chosen += [k for k in pool[:noise.coverage.candidates] if k not in chosen]
    return chosen


def confirm(store, setup, job: SearchJob, runner, progress=lambda message: None,
            simulate: bool = True) -> Confirmation:
    """Simulate the candidates' missing confirmation rows and commit them to ``store``.

    Parameters
    ----------
    store : EvaluationStore
        The run's store.
    setup : wcopt.worstcase.CampaignPlan
        The campaign expanded against its model.
    job : SearchJob
        Its job (:meth:`SearchJob.of`), which simulates the draws.
    runner : callable
        Where they run (:mod:`wcopt.runner`).
    progress : callable
        One-line progress messages.
    simulate : bool
        With False nothing runs: ``simulated`` counts what is missing.

    Returns
    -------
    Confirmation

    Raises
    ------
    SimulationError
        A fresh-noise draw diverged under ``on_divergence: fail`` (its batch
        is committed first). Under ``exclude`` and ``worst`` it is a row
        like any other, counted in ``diverged`` and reported with the run's.
    """
    noise, policy = job.campaign.noise, job.campaign.on_divergence
    points = candidates(decoded(store.evaluations()), setup, noise, policy)
    seeds = confirmation_seeds(noise)
    draws = [(f, list(x), s) for f, x in points for s in seeds
             if store.lookup(setup.families[f].id, list(x), s) is None]
    batches = [draws[i:i + _BATCH] for i in range(0, len(draws), _BATCH)]
    if not simulate:
        return Confirmation(len(points), len(seeds), len(draws))
    if draws:
        progress(f"confirming {len(points)} points under {len(seeds)} fresh noise realizations "
                 f"({len(draws)} simulations)")
    diverged = 0
    for i, res in enumerate(simulate_draws(runner, job, batches)):
        batch = batches[i]
        store.record_many([NewRow.of(setup.families[f].id, x, res, k, s) for k, (f, x, s) in enumerate(batch)])
        if res.diverged.any() and policy == "fail":     # committed first: a rerun resumes
            f, x, s = batch[int(np.flatnonzero(res.diverged)[0])]
            raise SimulationError(diverged_text(f"confirmation of family {setup.families[f].id}", setup.families[f],
                                                x, s))
        diverged += int(np.count_nonzero(res.diverged))
        progress(f"confirmed {min((i + 1) * _BATCH, len(draws))}/{len(draws)}"
                 + (f" ({diverged} diverged: on_divergence {policy})" if diverged else ""))
    return Confirmation(len(points), len(seeds), len(draws), diverged)
