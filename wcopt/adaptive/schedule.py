"""Scheduled thresholds: one constant threshold per value of the fields the flight software schedules on.

The campaign's operating-point cells are grouped by their values of
``schedule.over`` (e.g. altitude and speed); a group's J^f and J^d are the
extremes over its cells' families of what the constant search evaluated,
placed by the campaign's threshold policy. No scenario is simulated again:
a group's bound is the same search's sup (inf) restricted to its families.
Its evidence is the search's (the confirmation with fresh noise covers the
points that define the campaign-wide bounds, which lie in one group).
"""

from __future__ import annotations

import dataclasses

from wcopt.errors import SpecError
from wcopt.thresholds import ScheduledThreshold, ScheduleEntry

__all__ = ["check_schedule", "groups", "scheduled"]


def check_schedule(campaign) -> None:
    """Refuse a schedule over a field the campaign's cells do not vary (``schedule.over.N: ...``)."""
    spec = getattr(campaign, "schedule", None)
    if spec is None:
        return
    cells = campaign.operating_points
    if len(cells) < 2:
        raise SpecError(f"schedule.over: a schedule needs operating_points with at least two cells "
                        f"(the campaign has {len(cells)})")
    for n, name in enumerate(spec.over):
        values = {c.values.get(name) for c in cells}
        if None in values:
            raise SpecError(f"schedule.over.{n}: {name!r} is not given in every operating point "
                            f"(the cells give {', '.join(sorted({k for c in cells for k in c.values}))})")
        if len(values) < 2:
            raise SpecError(f"schedule.over.{n}: {name!r} is {values.pop()!r} in every cell: the campaign does not "
                            "vary it, so there is nothing to schedule on")


def groups(campaign) -> list[tuple[tuple, tuple]]:
    """``[(key, cell names)]``: the cells grouped by their values of ``schedule.over``, in first-seen order."""
    out: dict = {}
    for c in campaign.operating_points:
        key = tuple((name, c.values[name]) for name in campaign.schedule.over)
        out.setdefault(key, []).append(c.name)
    return [(k, tuple(v)) for k, v in out.items()]


def scheduled(ts, campaign, plan, rows, final_bounds, synthesize) -> tuple:
    """Per residual, its :class:`ScheduledThreshold` over the campaign's schedule.

    Parameters
    ----------
    ts : ThresholdSet
        The constant campaign's thresholds.
    campaign : Campaign
        The campaign (with ``schedule``).
    plan : wcopt.worstcase.CampaignPlan
        Its plan.
    rows : sequence of EvaluationRecord
        Its store's evaluations (typed values).
    final_bounds : callable
        ``final_bounds(rows, plan, campaign) -> (J^f witnesses, J^d witnesses)`` per residual.
    synthesize : callable
        ``synthesize(wf, wd) -> ThresholdSet``: the thresholds of witnesses.

    Returns
    -------
    tuple of ScheduledThreshold
        One per residual, in bank order.
    """
    per_group = []
    for key, cells in groups(campaign):
        fams = [f for f in plan.families if f.id.split("/", 1)[0] in cells]
        ids = {f.id for f in fams}
        wf, wd = final_bounds([r for r in rows if r.family_id in ids], dataclasses.replace(plan, families=fams),
                              campaign)
        per_group.append((key, cells, synthesize(wf, wd)))
    out = []
    for j, r in enumerate(ts.residuals):
        entries = tuple(ScheduleEntry(key, cells, part.residuals[j]) for key, cells, part in per_group)
        out.append(ScheduledThreshold(r.residual, r.unit, tuple(campaign.schedule.over), entries))
    return tuple(out)
