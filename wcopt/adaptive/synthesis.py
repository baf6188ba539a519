"""Adaptive thresholds where no constant one exists: choose the gain, then bound it by worst case.

For each residual to adapt (default: those without a constant threshold)
and each signal the campaign names:

1. ``c_ref``: the gain at which ``c theta_rho`` equals theta_j at the peak of
   the constant J^f witness (:func:`wcopt.adaptive.choice.reference_gain`);
2. the gain with the largest margin on the constant search's points, over
   ``points`` gains from 0 to ``2 c_ref`` (:func:`~wcopt.adaptive.choice.gain_curves`);
3. the worst cases of ``theta_j - c theta_rho`` at that gain, searched,
   confirmed and placed as any bound: a campaign on the adapted model
   (``adaptive.gains`` set; its store in ``OUT/adaptive``, so it resumes).

The result per (residual, signal) is an :class:`AdaptiveThreshold`: the
threshold ``J_th(t) = J_0 + c theta_rho(t)`` with J^f(c), J^d(c), the
margin, the witnesses and the evidence of both bounds.
"""

from __future__ import annotations

import math
from typing import Callable

from wcopt.adaptive.choice import gain_curves, probe_model, reference_gains
from wcopt.adaptive.model import column_name
from wcopt.thresholds import AdaptiveThreshold

__all__ = ["synthesize"]


def synthesize(ts, campaign, plan, records, run_adapted: Callable, progress=lambda m: None) -> tuple:
    """The adaptive thresholds of a finished constant campaign.

    Parameters
    ----------
    ts : ThresholdSet
        The constant campaign's thresholds.
    campaign : Campaign
        The campaign (its ``adaptive`` section set, no gains).
    plan : wcopt.worstcase.CampaignPlan
        Its plan (the model, families, S-bar).
    records : sequence of EvaluationRecord
        Its store's evaluated points.
    run_adapted : callable
        ``run_adapted(campaign) -> ThresholdSet``: runs a campaign on the adapted model.
    progress : callable
        One-line messages.

    Returns
    -------
    tuple of AdaptiveThreshold
        One per residual and signal with a gain (empty: nothing to adapt).
    """
    spec = campaign.adaptive
    names = spec.residuals or tuple(r.residual for r in ts.residuals if not r.feasible)
    if not names:
        progress("adaptive: every residual has a constant threshold; nothing to adapt")
        return ()
    model = plan.model
    pairs = [(r, s) for r in names for s in spec.signals]
    witnesses = {r: ts.residual(r).witness_false for r in names}
    progress(f"adaptive: choosing the gains of {', '.join(names)} on {', '.join(spec.signals)} "
             f"({spec.points} gains each, on {len(records)} evaluated points)")
    probe = probe_model(model, names, spec.signals)
    c_refs = reference_gains(probe, witnesses, pairs)
    curves = gain_curves(probe, plan, records, pairs, c_refs, campaign.duration_s, spec.points)
    for c in curves:
        progress(f"adaptive: {c.residual} on {c.signal}: " + (
            f"theta_{c.signal} is 0 where the J^f witness peaks: it cannot adapt {c.residual}"
            if not math.isfinite(c.chosen) else
            f"c = {c.chosen:.4g} {c.unit} (estimated margin {max(c.margins):.4g})"))
    from wcopt.spec import AdaptiveGain
    gains = tuple(AdaptiveGain(residual=c.residual, signal=c.signal, c=c.chosen) for c in curves
                  if math.isfinite(c.chosen))
    if not gains:
        return ()
    adapted_ts = run_adapted(campaign.model_copy(update={"adaptive": spec.model_copy(update={"gains": gains})}))
    by_pair = {(c.residual, c.signal): c for c in curves}
    out = []
    for g in gains:
        bounds = adapted_ts.residual(column_name(g.residual, g.signal))
        curve = by_pair[(g.residual, g.signal)]
        out.append(AdaptiveThreshold(g.residual, g.signal, g.c, curve.unit, bounds, curve))
    return tuple(out)
