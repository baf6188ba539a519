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
        Its store's evaluated points, typed (:func:`wcopt.search.decoded`).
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
    curves, defining = gain_curves(probe, plan, records, pairs, c_refs, campaign.duration_s, spec.points)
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
    by_pair = {(c.residual, c.signal): (c, d) for c, d in zip(curves, defining)}
    kept = [by_pair[(g.residual, g.signal)] for g in gains]
    bounds = _with_known_points(adapted_ts, model, gains, [d for _, d in kept], campaign)
    return tuple(AdaptiveThreshold(g.residual, g.signal, g.c, c.unit, b, c)
                 for g, (c, _), b in zip(gains, kept, bounds))


def _with_known_points(adapted_ts, model, gains, defining, campaign) -> list:
    """The adapted run's bounds, each widened by the stored points that attain its estimate, replayed exactly.

    The points of the choice are scenarios the constant search simulated:
    replayed on the adapted kernel (the run's, so bit for bit as a witness),
    one that goes beyond a searched bound becomes that bound's witness.
    """
    import dataclasses
    from wcopt.adaptive.model import Adaptation, adapted
    from wcopt.model.contract import Scenario
    from wcopt.thresholds import Witness, place_threshold
    columns = adapted(model, [Adaptation(g.residual, g.signal, g.c) for g in gains])
    sim = columns.simulator()
    out = []
    for n, (g, points) in enumerate(zip(gains, defining)):
        b = adapted_ts.residual(column_name(g.residual, g.signal))
        for side, (fam, x, seed) in points:
            p = fam.parameters(x)
            sc = Scenario(tuple(sorted(p.items())), int(seed), float(campaign.duration_s),
                          tuple(map(float, fam.window(p))))
            res = columns.evaluate([sc], simulator=sim)
            words = f"{fam.describe(x)}; noise seed {seed} (a point of the constant search)"
            if side == 0:
                v = float(res.sup[0, n])
                if v > b.j_false:
                    b = dataclasses.replace(b, j_false=v, witness_false=Witness(
                        fam.id, sc, v, float(res.sup_time_s[0, n]), words))
            elif math.isfinite(float(res.window_min[0, n])) and float(res.window_min[0, n]) < b.j_detect:
                v = float(res.window_min[0, n])
                b = dataclasses.replace(b, j_detect=v, witness_detect=Witness(
                    fam.id, sc, v, float(res.window_min_time_s[0, n]), words))
        if b is not adapted_ts.residual(column_name(g.residual, g.signal)):
            th, note = place_threshold(b.j_false, b.j_detect, campaign.threshold_policy.kind,
                                       campaign.threshold_policy.factor)
            b = dataclasses.replace(b, threshold=th, margin=b.j_detect - b.j_false, feasible=b.j_false < b.j_detect,
                                    note=note + "; a bound set by a point of the constant search")
        out.append(b)
    return out
