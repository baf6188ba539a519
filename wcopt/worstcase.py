"""Worst-case threshold synthesis on any model (eqs. 20-21): search, store, resume.

Decomposition. The discrete factors (operating-point cell, manoeuvre
family, fault family and sign) make *families*; for each family and
residual j the designed S-bar decides the side:

* fault-free families, and faults i with S-bar[j, i] = 0: maximize sup theta_j
  (a J^f subproblem);
* faults i with S-bar[j, i] = 1: minimize the smallest theta_j inside the
  detection window (a J^d subproblem);
* S-bar[j, i] = -1: "don't care", no subproblem.

The continuous factors (uncertain parameters, manoeuvre and fault
parameters) are the optimizer's variables (:func:`wcopt.optimize.minimize`,
vectorized through the batched simulator). Noise uses common random
numbers: every scenario of a campaign has the same seed, so each objective
is deterministic.

Every simulation is committed to the campaign's SQLite store
(:class:`wcopt.store.EvaluationStore`), keyed by its family
and point, with sup theta and the window minimum of all residuals: the
subproblems of one family (one per residual) share their simulations. A
serial run commits each batch as it is simulated; joblib and dask runs
commit a family's rows when its worker returns them. A resumed run replays the same
deterministic optimizers and answers every point already in the store
from it, so no committed evaluation is redone and the result equals the
uninterrupted run. Because one simulation serves every residual, J^f and
J^d are finally taken over *all* stored evaluations of the eligible
families, not only those of the residual's own subproblems.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import os
import platform
import stat
import time
from pathlib import Path
from typing import Callable

import numpy as np

from wcopt._package import __version__
from wcopt.errors import CampaignError, SimulationError, SpecError, StoreError
from wcopt.model.base import Model
from wcopt.model.contract import Scenario
from wcopt.model.loader import bundle_sha, load_model, model_bundle, parse_model_ref
from wcopt.runner import SerialRunner, open_runner
from wcopt.scenarios import Side, Subproblem, expand
from wcopt.budget import ProofEstimate, check_run, proof_estimate, run_estimate
from wcopt.files.outdir import write_text_atomic
from wcopt.confirm import Confirmation, confirm
from wcopt.kernel.occupancy import KernelCalls, KernelOccupancy, calls_of
from wcopt.evidence import (BoundEvidence, Divergence, NoiseCoverage, convergence, divergence, noise_coverage,
                            with_exclusions)
from wcopt.adaptive.model import adapt_for, check_adaptive
from wcopt.adaptive.schedule import check_schedule
from wcopt.search import (Evaluation, FamilyResult, FamilyTask, SearchJob, SubproblemResult, bound_view, decoded,
                          family_groups, settings, solve_families, stored_lookup)
from wcopt.spec import Campaign, campaign_hash, locate_error
from wcopt.files.outdir import prepare
from wcopt.files.runrecord import (RUN_FILE, campaign_of, record_provenance, recorded_search, remember_campaign,
                        store_hash, RestartEntry, SubproblemEntry, subproblems_text, write_record)
from wcopt.store import EvaluationStore
from wcopt.thresholds import Provenance, ThresholdSet, Witness, synthesize_thresholds

__all__ = ["CampaignPlan", "plan_campaign", "kernel_identity", "rebuild_from_store", "run_worstcase", "set_aside_other_run",
           "DerivedCampaign", "derived_campaign_file", "RUN_FILE"]

def _report(progress, done: int, total: int, text: str, running: dict, residuals) -> None:
    """Progress after a step, with the current best bounds per residual."""
    def g(key):    # a bound not found yet is "–", not nan or inf
        return f"{running[key]:.3g}" if key in running and math.isfinite(running[key]) else "–"
    bounds = " ".join(f"{r} {g((r, Side.FALSE))}/{g((r, Side.DETECT))}" for r in residuals)
    if hasattr(progress, "update"):
        progress.update(done, total, text, "J^f/J^d " + bounds)
    else:
        progress(f"[{done}/{total}] {text} | J^f/J^d {bounds}")


def _result_text(sub: Subproblem, best: SubproblemResult) -> str:
    """``"<subproblem id>: J^f 0.1234"``: a finished subproblem for the progress lines."""
    return f"{sub.id}: {Side(sub.side).symbol} {best.value:.4g}"


def _note_bound(running: dict, residual: str, side: Side, value: float) -> None:
    key = (residual, side)
    if side == Side.FALSE:
        running[key] = max(running.get(key, -math.inf), value)
    else:
        running[key] = min(running.get(key, math.inf), value)




def rebuild_from_store(out_dir, campaign_path=None) -> ThresholdSet:
    """Thresholds, witnesses and ``subproblems.json`` of a finished run, from its store alone.

    Parameters
    ----------
    out_dir : path
        Output folder of ``wcopt run`` (with ``store.sqlite``).
    campaign_path : path, optional
        The campaign file (default: the one recorded in ``out_dir/run.json``).

    Returns
    -------
    ThresholdSet
        The thresholds of the finished run, as ``wcopt run`` synthesized them.

    Raises
    ------
    SpecError
        No store, no campaign, a store of another campaign, or a run that
        has not finished (nothing is simulated here: ``wcopt run`` resumes it).
    """
    from wcopt.spec import load_campaign
    out_dir = Path(out_dir)
    store_path = out_dir / "store.sqlite"
    if not store_path.is_file():
        raise SpecError(f"{out_dir}: no store.sqlite here (give the output folder of `wcopt run`)")
    campaign_path, quick = campaign_of(out_dir, campaign_path)
    campaign = load_campaign(campaign_path)
    original = recorded_search(out_dir)
    proof = original.get("search", {}).get("proof") != NO_PROOF     # a run with --no-proof: none here either
    ts = _run_worstcase(campaign, campaign_path, out_dir, quick, lambda m: None, SerialRunner(),
                        finished_only=True, proof=proof)
    # the search's own figures are those of the run that made the store, not of this rebuild
    prov = dict(ts.provenance)
    for key in ("search", "wall_time_s"):
        if key in original:
            prov[key] = original[key]
    prov["rebuilt_from_store"] = time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime()) + "Z"
    return dataclasses.replace(ts, provenance=Provenance.from_dict(prov))


def run_worstcase(campaign: Campaign, campaign_path, out_dir, quick: bool = False,
                  progress: Callable[[str], None] = lambda m: None, workers: int = 1,
                  backend: str | None = None, scheduler: str | None = None,
                  max_simulations: float | None = None, proof: bool = True, setup=None) -> ThresholdSet:
    """Run (or resume) a worst-case campaign on any model.

    Parameters
    ----------
    campaign : Campaign
        The validated campaign.
    campaign_path : Path
        Its file (the model path is relative to it).
    out_dir : Path
        Output folder; the store is ``out_dir/store.sqlite``.
    quick : bool
        A small version: budget capped at 12 per subproblem, one restart, no polish.
    progress : callable
        One-line progress messages.
    workers : int
        Worker processes (default backend: 1 serial, more joblib).
    backend : {None, "serial", "joblib", "dask"}
        ``serial`` commits every simulation as it is made. ``joblib`` (loky) and
        ``dask`` (dask.distributed; a ``LocalCluster`` of ``workers`` processes
        unless ``scheduler`` is given) run whole families in workers, which get
        the family's committed evaluations with the task and return their new
        ones; this process commits them when the family returns. The
        thresholds do not depend on the backend or the number of workers.
    scheduler : str, optional
        Address of a running dask scheduler, e.g. ``tcp://host:8786``.
    max_simulations : float, optional
        Refuse a campaign that may need more (default :data:`wcopt.budget.MAX_SIMULATIONS`
        or ``WCOPT_MAX_SIMULATIONS``).
    proof : bool
        Prove the bracket of a linear model's bounds (:mod:`wcopt.linear.l1bound`);
        False (``--no-proof``): skip it, and the provenance and every bound's
        evidence record the proof as "not attempted" (any model).
    setup : CampaignPlan, optional
        The campaign's plan, when it was made already (:func:`plan_campaign`
        of this campaign, file and ``quick``; it loads the model).

    Returns
    -------
    ThresholdSet
    """
    runner = open_runner(workers, backend, scheduler)   # a bad address fails here, before anything is written
    try:
        done = _run_parts(campaign, campaign_path, out_dir, quick, progress, runner,
                          max_simulations=max_simulations, proof=proof, setup=setup)
        ts = done.thresholds
        if campaign.schedule is not None:
            ts = _scheduled(ts, campaign, done)
        if campaign.adaptive is not None and not campaign.adaptive.gains:
            def run_adapted(adapted: Campaign) -> ThresholdSet:
                from wcopt.files.export import write_thresholds
                d = _adapted_campaign_file(adapted, Path(campaign_path), Path(out_dir) / "adaptive", quick, progress)
                ts_adapted = _run_parts(d.campaign, d.path, d.path.parent, quick, progress, runner,
                                        max_simulations=max_simulations, proof=proof, setup=d.plan).thresholds
                write_thresholds(ts_adapted, d.path.parent / "thresholds.yaml")     # wcopt validate OUT/adaptive
                return ts_adapted
            ts = _adaptive(ts, campaign, Path(campaign_path), done, progress, run_adapted)
        if campaign.detection_time is not None:
            ts = _with_detection_times(ts, campaign, done, Path(out_dir), progress)
        return ts
    finally:
        runner.close()


@dataclasses.dataclass(frozen=True, slots=True)
class _Finished:
    """A finished campaign's thresholds, with the plan and the store's rows they came from (read once)."""

    thresholds: ThresholdSet
    plan: "CampaignPlan"
    rows: list


@dataclasses.dataclass(frozen=True, slots=True)
class DerivedCampaign:
    """A campaign wcopt derived from the user's and wrote into a run folder of its own, and its plan.

    Attributes
    ----------
    path : Path
        Its file, ``<folder>/campaign.yaml``.
    campaign : Campaign
        What the file holds, validated (what ``load_campaign(path)`` gives).
    plan : CampaignPlan
        Its expansion (:func:`plan_campaign`).
    """

    path: Path
    campaign: Campaign
    plan: "CampaignPlan"


def _with_detection_times(ts: ThresholdSet, campaign: Campaign, done: _Finished, out_dir: Path,
                          progress) -> ThresholdSet:
    """``ts`` with the worst-case detection and isolation times at its constant thresholds (:mod:`wcopt.tuning.detection`).

    They are kept in ``out_dir/detection_time.yaml``, keyed by what they
    depend on (the store, the thresholds, the search settings): a rerun of a
    finished campaign reads them back instead of searching again.
    """
    from wcopt.tuning.detection import detection_times, expected_times, read_times, write_times
    key = _detection_key(ts, campaign, done.plan)
    path = out_dir / "detection_time.yaml"
    times = read_times(path, key, expected_times(done.plan, ts.thresholds))
    if times is None:
        times = detection_times(ts.thresholds, campaign, done.plan, progress)
        with _store_kept(out_dir):
            write_times(path, key, times)
    else:
        progress(f"detection times: read back from {path.name} (the same store, thresholds and search)")
    for t in times:
        progress(f"detection time: {t.words()}")
    return dataclasses.replace(ts, detection=times)


def _detection_key(ts: ThresholdSet, campaign: Campaign, plan: "CampaignPlan") -> str:
    """SHA-256 of what the detection times depend on: the store, the thresholds (exact), the search settings."""
    import hashlib
    import json
    tree = {"store": plan.store_hash, "thresholds": [repr(float(x)) for x in ts.thresholds],
            "search": campaign.detection_time.model_dump(mode="json") if campaign.detection_time else None,
            "optimizer": campaign.optimizer.model_dump(mode="json")}
    return hashlib.sha256(json.dumps(tree, sort_keys=True).encode()).hexdigest()


def _scheduled(ts: ThresholdSet, campaign: Campaign, done: _Finished) -> ThresholdSet:
    """``ts`` with its thresholds scheduled over ``campaign.schedule`` (:mod:`wcopt.adaptive.schedule`)."""
    from wcopt.adaptive.schedule import scheduled
    plan = done.plan

    def synthesize(wf, wd) -> ThresholdSet:
        return synthesize_thresholds(plan.model.residuals, plan.model.residual_units, wf, wd, plan.model.faults,
                                     plan.S, campaign.threshold_policy.kind, campaign.threshold_policy.factor)
    return dataclasses.replace(ts, scheduled=scheduled(ts, campaign, plan, done.rows, _final_bounds, synthesize))


def set_aside_other_run(folder: Path, expected_hash: str, progress, what: str = "the adapted run of other gains",
                        tag: str = "adaptive") -> None:
    """Move ``folder`` to ``folder.<hash>`` when its store is another campaign's: kept, not resumed.

    Parameters
    ----------
    folder : Path
        A run folder made by wcopt for a derived campaign (``OUT/adaptive``, ``points/pNN`` of a tuning).
    expected_hash : str
        The store hash of the run about to be made there.
    progress : callable
        One-line messages.
    what : str
        What the other store holds, in words.
    tag : str
        The message's prefix.
    """
    if not (folder / "store.sqlite").is_file():
        return
    with EvaluationStore.open(folder / "store.sqlite", None, read_only=True) as st:
        found = st.header.campaign_hash
    if found == expected_hash:
        return                                            # the same run: resume it
    target = folder.with_name(f"{folder.name}.{found[:12]}")
    if target.exists():
        raise StoreError(f"{folder}: holds {what}, and {target} exists: remove one of them")
    folder.rename(target)
    progress(f"{tag}: {folder} held {what}; moved to {target} (kept, not resumed)")


def derived_campaign_file(campaign_path: Path, folder: Path, edit, header: str, quick: bool, progress,
                          what: str, tag: str) -> DerivedCampaign:
    """Write ``folder/campaign.yaml``: the user's campaign file, edited, its model named by absolute path.

    ``wcopt run`` or ``wcopt validate`` on that folder then work as on any
    run. A folder holding another campaign's store is moved aside first
    (:func:`set_aside_other_run`); a folder that is a link or a file, or a
    campaign file that is a link, FIFO or device, is refused in one line.
    The file is rewritten only when its text differs, so a rerun resumes.

    Parameters
    ----------
    campaign_path : Path
        The user's campaign file.
    folder : Path
        The run folder.
    edit : callable
        ``edit(data)``: changes the parsed YAML mapping in place.
    header : str
        The comment line the file starts with (without ``#``).
    quick : bool
        The run is ``--quick`` (part of its store's identity).
    progress : callable
        One-line messages.
    what, tag : str
        What another store there holds, and the message's prefix (:func:`set_aside_other_run`).

    Returns
    -------
    DerivedCampaign
    """
    import yaml
    from wcopt.files.outdir import check_output, refuse_link
    from wcopt.files.untrusted import load_yaml
    data, _ = load_yaml(campaign_path, "campaign")
    model_path, model_func = parse_model_ref(data["model"], campaign_path.parent)
    data["model"] = f"{Path(model_path).resolve()}:{model_func}"
    edit(data)
    path = folder / "campaign.yaml"
    campaign = Campaign.model_validate(data)         # what load_campaign(path) gives, without reading it again
    plan = plan_campaign(campaign, path, quick)
    refuse_link(folder, "a run folder")
    if folder.exists() and not folder.is_dir():
        raise SpecError(f"{folder}: is not a folder; wcopt keeps a run there (remove it)")
    set_aside_other_run(folder, plan.store_hash, progress, what, tag)
    folder.mkdir(parents=True, exist_ok=True)
    text = f"# {header}\n" + yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=110)
    check_output(path)                      # a link, FIFO or device there is refused before it is read
    raw = text.encode("utf-8")
    if not path.exists() or path.stat().st_size != len(raw) or path.read_bytes() != raw:
        write_text_atomic(path, text)
    return DerivedCampaign(path, campaign, plan)


def _adapted_campaign_file(adapted: Campaign, campaign_path: Path, folder: Path, quick: bool,
                           progress) -> DerivedCampaign:
    """Write the adapted run's campaign as ``folder/campaign.yaml``: the user's file, its gains added."""
    gains = adapted.adaptive.gains if adapted.adaptive is not None else ()

    def edit(data: dict) -> None:
        data["adaptive"] = {**data["adaptive"], "gains": [g.model_dump(mode="json") for g in gains]}
    return derived_campaign_file(campaign_path, folder, edit,
                                 f"written by wcopt: the adapted run of {campaign_path.name}, with the gains it chose",
                                 quick, progress, "the adapted run of other gains", "adaptive")


def _adaptive(ts: ThresholdSet, campaign: Campaign, campaign_path: Path, done: _Finished, progress,
              run_adapted) -> ThresholdSet:
    """``ts`` with the adaptive thresholds the campaign asks for (:mod:`wcopt.adaptive.synthesis`)."""
    from wcopt.adaptive.synthesis import synthesize
    try:
        adaptive = synthesize(ts, campaign, done.plan, done.rows, run_adapted, progress)
    except SpecError as exc:
        raise CampaignError(locate_error(campaign_path, str(exc))) from None
    return dataclasses.replace(ts, adaptive=adaptive)


@dataclasses.dataclass(frozen=True, slots=True)
class CampaignPlan:
    """A campaign expanded against its model, and what ties a store to both (:func:`plan_campaign`).

    What every stage after the expansion works from: the search
    (:func:`run_worstcase`), the confirmation (:func:`wcopt.confirm.confirm`),
    the job the runners run (:meth:`wcopt.search.SearchJob.of`) and the validation
    (:func:`wcopt.checks.validate.validate`).

    Attributes
    ----------
    model : Model
        The loaded model (the contract: :class:`wcopt.model.base.Model`).
    model_path : Path
        Its file.
    model_func : str
        The function of that file that builds it.
    families : list of Family
        The campaign's families (:func:`wcopt.scenarios.expand`).
    subs : list of Subproblem
        Their subproblems, in order.
    S : ndarray of int, shape (n_residuals, n_faults)
        The designed S-bar.
    bundle : tuple of (str, str)
        ``(file name, text)`` of the model file and the files it imports
        (what a worker needs to load it).
    model_sha : str
        Hash of the bundle.
    store_hash : str
        The hash a store of this run must carry (campaign, model bundle,
        ``--quick`` and the kernel).
    kernel : str
        The kernel identity (:func:`kernel_identity`).
    """

    model: Model
    model_path: Path
    model_func: str
    families: list
    subs: list
    S: np.ndarray
    bundle: tuple
    model_sha: str
    store_hash: str
    kernel: str = ""


def plan_campaign(campaign: Campaign, campaign_path: Path, quick: bool) -> CampaignPlan:
    """Load a campaign's model, expand the campaign against it and hash what ties a store to both.

    Parameters
    ----------
    campaign : Campaign
        The validated campaign.
    campaign_path : Path
        Its file (the model path is relative to its folder).
    quick : bool
        A ``--quick`` run (its store is another one).

    Returns
    -------
    CampaignPlan

    Raises
    ------
    SpecError
        The model does not load, or the campaign names what it does not
        declare (``file:line: message``).
    """
    model_path, model_func = parse_model_ref(campaign.model, campaign_path.parent)
    try:
        model = load_model(f"{model_path}:{model_func}")
        check_adaptive(campaign, model)
        check_schedule(campaign)
        model = adapt_for(campaign, model)
        families, subs, S = expand(campaign, model)
    except SpecError as exc:
        raise CampaignError(locate_error(campaign_path, str(exc))) from None
    # the store is tied to the campaign, the content of the model and its sibling files, and the quick flag
    bundle = model_bundle(model_path)
    model_sha = bundle_sha(bundle)
    kernel = kernel_identity(model)
    chash = store_hash(campaign_hash(campaign), model_sha, quick, kernel)
    return CampaignPlan(model, model_path, model_func, families, subs, S, bundle, model_sha, chash, kernel)


def kernel_identity(model) -> str:
    """The code that computes a model's results (:func:`wcopt.nonlinear.kernel_identity`), for the store hash.

    A store made by another kernel (engine, lane width, elementary functions,
    CPU) holds other bits, so it is refused rather than mixed in. A linear
    model's exact zero-order-hold simulation gives the same bits on either
    engine.
    """
    return model.kernel_identity()


def _check_rows(records, setup: CampaignPlan, path: Path) -> list:
    """Store rows as the engine wrote them, or one SpecError line.

    The store's JSON of an :class:`~wcopt.search.Evaluation` holds, per
    residual, sup, sup_t, wmin and wmin_t; checked here, a row decodes
    (:func:`~wcopt.search.decoded`).
    """
    n = len(setup.model.residuals)
    signed = bool(getattr(setup.model, "adaptive", ()))      # theta_j - c theta_rho may be < 0
    boxes = {f.id: [(lo, hi) for _, lo, hi, _ in f.variables] for f in setup.families}
    for r in records:
        problem = _row_problem(r, n, signed) or _point_problem(r.x, boxes.get(r.family_id))
        if problem:
            raise StoreError(f"{path}: evaluation {r.row_id} ({r.family_id}) {problem}: the store was not "
                            "written by this campaign's run")
    return records


def _row_problem(r, n: int, signed: bool = False) -> str:
    """What is wrong with one store row (empty if nothing): shapes, types, finiteness, seed.

    ``signed``: the columns are adapted residuals, whose sup may be negative.
    """
    v = r.values
    keys = ("sup", "sup_t", "wmin", "wmin_t")
    if not (isinstance(v, dict) and all(isinstance(v.get(k), list) and len(v[k]) == n for k in keys)):
        return f"does not hold {n} residuals' sup, sup_t, wmin and wmin_t"
    if not all(isinstance(a, (int, float)) and not isinstance(a, bool) for k in keys for a in v[k]):
        return "holds a value that is not a number"
    stall = v.get("stall", 0)
    if isinstance(stall, bool) or not isinstance(stall, int) or stall < 0:
        return "holds a stall count that is not an integer >= 0"
    if "diverged" in v and (v["diverged"] != 1 or isinstance(v["diverged"], bool)):
        return "holds a divergence flag that is not 1"
    try:
        if v.get("diverged") == 1:      # what the kernel had when the state became non-finite: not results
            return _seed_and_point_problem(r)
        if not all(math.isfinite(a) and (signed or a >= 0) for a in v["sup"]) \
                or not all(math.isfinite(a) for a in v["sup_t"]):
            return "holds a sup of theta that is not a finite number" + ("" if signed else " >= 0")
        if any(math.isinf(a) for a in v["wmin"] + v["wmin_t"]):
            return "holds an infinite window minimum"
    except OverflowError:
        return "holds an integer too large for a float"
    return _seed_and_point_problem(r)


def _seed_and_point_problem(r) -> str:
    """What is wrong with a row's seed or point (empty if nothing)."""
    if isinstance(r.seed, bool) or r.seed < 0:
        return f"has a negative noise seed ({r.seed})"
    if not all(math.isfinite(a) for a in r.x):
        return "has a point that is not finite"
    return ""


def _point_problem(x, box) -> str:
    """What is wrong with a row's point in its family's box (empty if nothing; None box: not a family's row)."""
    if box is None:
        return ""
    if len(x) != len(box):
        return f"has a point of {len(x)} coordinates where its family has {len(box)}"
    for a, (lo, hi) in zip(x, box):
        slack = 1e-9 * max(hi - lo, abs(lo), abs(hi), 1.0)     # rounding of lo + (hi - lo) * u
        if not lo - slack <= a <= hi + slack:
            return f"has a point outside its family's box ({a!r} not in [{lo!r}, {hi!r}])"
    return ""


def _check_done(done: dict, setup: CampaignPlan, path: Path) -> dict:
    """The store's finished subproblems (``store.done()``) if finite and of their family's shape, else one line."""
    dims = {s.id: len(setup.families[s.family].variables) for s in setup.subs}
    for sid, r in done.items():
        # fun may be +-inf: points that diverged (on_divergence exclude or worst), never nan
        ok = not math.isnan(r.fun) and all(math.isfinite(a) for a in r.x) and len(r.x) == dims.get(sid, len(r.x))
        if not ok:
            raise StoreError(f"{path}: the result of finished subproblem {sid!r} is malformed: the store was not "
                            "written by this campaign's run")
    return done


def _open_store(out_dir: Path, setup: CampaignPlan, campaign: Campaign, campaign_path: Path, quick: bool, progress):
    prepare(out_dir)
    store = EvaluationStore.open(out_dir / "store.sqlite", setup.store_hash, campaign.name)
    if store.upgrade_note:
        progress(store.upgrade_note)
    # what `wcopt report OUT` needs to rebuild everything from the store alone
    write_record(out_dir, campaign_path, quick, setup.store_hash)
    remember_campaign(campaign_path, setup.model_sha)     # this user ran it: its model may be replayed
    return store


def _search(store, setup: CampaignPlan, job: SearchJob, progress, runner, pending) -> tuple[int, int, KernelCalls]:
    """Run the pending subproblems family by family through ``runner``; (simulated, reused, kernel calls)."""
    model, families, subs = setup.model, setup.families, setup.subs
    sub_of = {s.id: s for s in subs}
    running: dict = {}
    for sid, res in store.done().items():   # resumed: start from the bounds already found
        if sid in sub_of:
            _note_bound(running, model.residuals[sub_of[sid].residual], sub_of[sid].side, res.value)
    by_family: dict = {}
    for s in pending:
        by_family.setdefault(s.family, []).append(s.id)
    counts = {"done": len(subs) - len(pending), "sim": 0, "reused": 0}
    kernel = KernelCalls()
    finished: set = set()

    def finish(sid, best, ev=None):
        store.mark_done(sid, best)
        finished.add(sid)
        s = sub_of[sid]
        _note_bound(running, model.residuals[s.residual], s.side, best.value)
        counts["done"] += 1
        extra = f"{ev.n_sim} simulated, {ev.n_reused} reused" if ev else f"{best.nfev} evaluations"
        _report(progress, counts["done"], len(subs), f"{_result_text(s, best)} ({extra})", running, model.residuals)

    if runner.parallel:     # a worker gets the family's committed rows with its task and returns its new ones
        # families side by side in groups too, as many groups as keep every worker busy
        each = [FamilyTask(f, tuple(ids), tuple(decoded(store.evaluations(families[f].id))))
                for f, ids in sorted(by_family.items())]
        n_seeds = len(settings(job.campaign, job.quick).seeds)
        per_round = sum(len(t.subproblem_ids) for t in each) * n_seeds
        tasks: list = family_groups(each, lambda t: len(t.subproblem_ids), n_seeds,
                                    lanes=max(1, min(64, per_round // (2 * max(1, runner.workers)))))
        solve: Callable[..., FamilyResult] = job.solve_group
    else:                   # here, against the store itself: every batch committed as it is simulated;
        # families side by side, up to SERIAL_GROUP searches at once (the subproblems of a family
        # ask for the same first points, so a block needs many families)
        n_seeds = len(settings(job.campaign, job.quick).seeds)
        tasks = family_groups([FamilyTask(f, tuple(ids)) for f, ids in sorted(by_family.items())],
                              lambda t: len(t.subproblem_ids), n_seeds, lanes=SERIAL_GROUP * n_seeds)
        solve = _solve_here(job, store, finish)
        if tasks:
            job.simulator()     # before the clock starts: a first compile is not search work
    if hasattr(progress, "start"):
        progress.start(len(subs) - len(pending), len(subs))
    if tasks and runner.parallel:
        progress(f"{sum(len(g) for g in tasks)} families to run on {runner.workers} {runner.name} worker(s), "
                 f"in {len(tasks)} group(s) searched side by side")
    for res in (runner(solve, tasks, ordered=False) if tasks else ()):
        store.record_many(res.rows)   # a worker's rows, committed as soon as its family returns
        for sid, best in res.results.items():
            if sid not in finished:
                finish(sid, best)
        counts["sim"] += res.simulated
        counts["reused"] += res.reused
        kernel += res.kernel
        fams = sorted({sub_of[sid].family for sid in res.results})     # a serial group: several families
        what = f"family {families[fams[0]].id}" if len(fams) == 1 else \
            f"families {families[fams[0]].id} .. {families[fams[-1]].id} ({len(fams)}, side by side)"
        _log(progress, f"{what}: kernel: {res.kernel.text()}")
        if runner.parallel:
            _report(progress, counts["done"], len(subs), f"{what} done ({counts['sim']} "
                    f"simulated, {counts['reused']} reused, {runner.name} x {runner.workers})", running,
                    model.residuals)
    return counts["sim"], counts["reused"], kernel


def _log(progress, text: str) -> None:
    """A line for ``run.log`` only (:meth:`wcopt.progress.Progress.log`); nothing for a plain callable."""
    log = getattr(progress, "log", None)
    if callable(log):
        log(text)


#: Most searches a serial run keeps side by side (one thread each). On campaigns/paper.yaml all 216 in
#: one group give 60.6 scenarios per kernel call against 14.3 in groups of about 64 (36.7 s against
#: 53.9 s, benchmarks/campaign.py): a family's subproblems share their first points.
SERIAL_GROUP = 512


def _solve_here(job: SearchJob, store, on_done) -> Callable[[list], FamilyResult]:
    """Solve a group of tasks in this process, side by side, against ``store``: each batch committed, each
    subproblem reported, as made."""
    lookup = stored_lookup(store)

    def solve(group: list) -> FamilyResult:
        before = calls_of(job.simulator())
        results, ev = solve_families(job, [(t.family, t.subproblem_ids) for t in group], lookup, store.record_many,
                                     on_done)
        return FamilyResult(group[0].family, (), results, ev.n_reused, ev.n_sim, calls_of(job.simulator()) - before)
    return solve


def _write_subproblems(path: Path, store, setup: CampaignPlan) -> None:
    """Per-subproblem results: best value, evaluations, method, convergence history, witness point."""
    done = store.done()
    write_text_atomic(path, subproblems_text(setup.store_hash, [_entry(sub, done.get(sub.id), setup)
                                                                for sub in setup.subs]))


def _entry(sub: Subproblem, res: SubproblemResult | None, setup: CampaignPlan) -> SubproblemEntry:
    """What subproblems.json keeps of one subproblem (``res`` None: not finished)."""
    fam = setup.families[sub.family]
    head = (sub.id, fam.id, setup.model.residuals[sub.residual], Side(sub.side))
    if res is None:
        return SubproblemEntry(*head, value=math.nan)
    point = fam.parameters(res.x)
    runs = tuple(RestartEntry(r.seed, r.method, abs(r.fun), r.nfev, tuple(tuple(h) for h in r.history))
                 for r in res.runs)
    return SubproblemEntry(*head, value=res.value, nfev=res.nfev, method=res.method, seed=res.seed, witness=point,
                           window_s=tuple(fam.window(point)), description=fam.describe(res.x),
                           history=tuple(tuple(h) for h in res.history), converged=res.converged,
                           spread=res.spread, runs=runs)


def _final_bounds(rows, setup: CampaignPlan, campaign: Campaign) -> tuple[list, list]:
    """J^f and J^d witnesses per residual over every stored evaluation (typed rows) of the eligible families."""
    families, S = setup.families, setup.S
    fam_of = {f.id: i for i, f in enumerate(families)}
    # canonical order (family, point), not commit order: ties between families (a fault that
    # leaves a residual untouched gives the same theta as the fault-free family) then resolve
    # the same way whatever the backend, the number of workers or a resume
    records = sorted((r for r in rows if r.family_id in fam_of), key=lambda r: (fam_of[r.family_id], r.x))
    wf, wd = [], []
    for j in range(len(setup.model.residuals)):
        best_f, best_d = None, None
        seen = {Side.FALSE: [0, 0], Side.DETECT: [0, 0]}         # rows of the side, and of them diverged
        for rec in records:
            fam = families[fam_of[rec.family_id]]
            side = Side.of_entry(fam.entry(S, j))
            row: Evaluation = bound_view(rec.values, campaign.on_divergence)
            if side is not None:
                seen[side][0] += 1
                seen[side][1] += bool(rec.values.diverged)
            if side is Side.FALSE:
                v = row.sup[j]
                if best_f is None or v > best_f[0]:
                    best_f = (v, fam, rec.x, row.sup_time_s[j], rec.seed)
            elif side is Side.DETECT:
                v = row.window_min[j]
                if math.isfinite(v) and (best_d is None or v < best_d[0]):
                    best_d = (v, fam, rec.x, row.window_min_time_s[j], rec.seed)
        _check_not_all_diverged(seen, setup.model.residuals[j], campaign.on_divergence)
        wf.append(_witness(best_f, campaign))
        wd.append(_witness(best_d, campaign) if best_d else None)
    return wf, wd


def _check_not_all_diverged(seen: dict, residual: str, policy: str) -> None:
    """One line when every simulated scenario of a bound diverged and ``exclude`` leaves none to bound it."""
    if policy == "worst":
        return          # an unbounded theta: J^f = inf, said in the residual's note
    for side, (n, n_div) in seen.items():
        if n and n_div == n:
            raise SimulationError(f"{residual} {side.symbol}: every one of its {n} simulated scenarios diverged "
                                  f"(on_divergence: {policy}), so none is left to bound it: the campaign's box lies "
                                  "outside the model's valid domain there (narrow it, or use on_divergence: worst)")


def _run_worstcase(campaign, campaign_path, out_dir, quick, progress, runner,
                   finished_only: bool = False, max_simulations: float | None = None,
                   proof: bool = True) -> ThresholdSet:
    """:func:`run_worstcase` once the runner is up; ``finished_only``: refuse to search (a rebuild)."""
    return _run_parts(campaign, campaign_path, out_dir, quick, progress, runner, finished_only, max_simulations,
                      proof).thresholds


def _run_parts(campaign, campaign_path, out_dir, quick, progress, runner, finished_only: bool = False,
               max_simulations: float | None = None, proof: bool = True, setup=None) -> _Finished:
    """:func:`_run_worstcase`, with the plan (``setup``: one made already) and the rows it read."""
    t_start = time.perf_counter()
    campaign_path, out_dir = Path(campaign_path), Path(out_dir)
    setup = setup if setup is not None else plan_campaign(campaign, campaign_path, quick)
    cfg = settings(campaign, quick)
    proof_cost = _proof_cost(setup, campaign) if proof and not quick else None
    if not finished_only:     # refused before anything is written
        estimate = run_estimate(len(setup.subs), len(setup.model.residuals), cfg, campaign.noise.coverage)
        check_run(dataclasses.replace(estimate, proof=proof_cost), max_simulations)
    store = _open_store(out_dir, setup, campaign, campaign_path, quick, progress)
    try:
        progress(f"{len(setup.families)} families, {len(setup.subs)} subproblems, budget {cfg.budget} x "
                 f"{cfg.restarts}-{cfg.max_restarts} restarts x {len(cfg.seeds)} noise realizations"
                 + (f"; {proof_cost.text()}" if proof_cost and not finished_only else "")
                 + "; loading the simulator (compiled once per machine, then cached)")
        _check_rows(store.evaluations(), setup, store.path)   # a hand-edited store fails here, in one line
        done = _check_done(store.done(), setup, store.path)
        pending = [s for s in setup.subs if s.id not in done]
        if finished_only and pending:
            raise SpecError(f"{out_dir / 'store.sqlite'}: the run has not finished "
                            f"({len(setup.subs) - len(pending)} of {len(setup.subs)} subproblems); "
                            f"`wcopt run {campaign_path} --out {out_dir}` resumes it")
        job = SearchJob.of(setup, campaign, quick)
        n_sim, n_reused, searched = _search(store, setup, job, progress, runner, pending)
        if searched.calls:
            progress(f"kernel (search): {searched.text()}")
        conf = Confirmation(0, 0, 0)
        drawn = job.drawn
        if cfg.confirm:
            conf = confirm(store, setup, job, runner, progress, simulate=not finished_only)
            if finished_only and conf.simulated:
                raise SpecError(f"{out_dir / 'store.sqlite'}: the run has not finished (its confirmation "
                                f"lacks {conf.simulated} simulations); `wcopt run {campaign_path} --out "
                                f"{out_dir}` resumes it")
            n_sim += conf.simulated
        kernel = KernelOccupancy(searched, job.drawn - drawn)
        if kernel.confirmation.calls:
            progress(f"kernel (confirmation): {kernel.confirmation.text()}")
        if kernel.total.calls:
            progress(f"kernel: {kernel.total.text()}")
        with _store_kept(out_dir):
            _write_subproblems(out_dir / "subproblems.json", store, setup)
        rows = decoded(store.evaluations())     # read once: the bounds and their evidence come from the same rows
        wf, wd = _final_bounds(rows, setup, campaign)
        div = divergence(rows, setup.families, campaign.on_divergence, campaign.duration_s)
        _report_divergence(div, progress)
        evidence = _evidence(store.done(), rows, setup, campaign, cfg, conf, proof, progress, div)
        n_eval = store.count()
    finally:
        store.close()
    search = {"method": campaign.optimizer.method, "budget_per_subproblem": cfg.budget,
              "restarts": cfg.restarts, "max_restarts": cfg.max_restarts, "tolerance": cfg.tolerance,
              "polish": cfg.polish, "noise_seeds": list(cfg.seeds), "subproblems": len(setup.subs),
              "families": len(setup.families), "simulations": n_eval, "simulated_this_run": n_sim,
              "reused_from_store": n_reused, "confirmed_points": conf.points,
              "confirmation_realizations": conf.realizations, "workers": runner.workers, "backend": runner.name,
              "kernel": kernel.to_dict(), "proof": _proof_status(setup, quick, proof)}
    provenance = _provenance(campaign, campaign_path, setup, quick, search, time.perf_counter() - t_start)
    provenance = dataclasses.replace(provenance, extra={**provenance.extra, "divergence": div.to_dict()})
    with _store_kept(out_dir):
        record_provenance(out_dir, provenance)
    ts = synthesize_thresholds(setup.model.residuals, setup.model.residual_units, wf, wd, setup.model.faults,
                               setup.S, campaign.threshold_policy.kind, campaign.threshold_policy.factor,
                               provenance, evidence)
    return _Finished(_unbounded_notes(ts, setup, div), setup, rows)


def _report_divergence(div: Divergence, progress) -> None:
    """What ``on_divergence`` means, in ``run.log``; where the envelope diverged, on the progress lines."""
    _log(progress, f"on_divergence: {div.policy}: {div.meaning}")
    if div.scenarios:
        progress(div.words())
        for fam in div.families:
            progress(f"  diverged: {fam.words()}")


def _unbounded_notes(ts: ThresholdSet, setup: CampaignPlan, div: Divergence) -> ThresholdSet:
    """``on_divergence: worst``: the note of each residual whose J^f is infinite says that a divergence made it so."""
    if div.policy != "worst" or not div.scenarios:
        return ts
    out = []
    for j, r in enumerate(ts.residuals):
        fams = [f.id for f in setup.families if f.entry(setup.S, j) == Side.FALSE.entry]
        n = div.count(fams)
        if n and math.isinf(r.j_false):
            r = dataclasses.replace(r, note=f"no constant threshold: {n} scenario(s) that must not fire it diverged, "
                                            f"and on_divergence: worst counts each as an unbounded theta (J^f = inf; "
                                            f"see provenance.divergence). {r.note}".strip())
        out.append(r)
    return dataclasses.replace(ts, residuals=tuple(out))


@contextlib.contextmanager
def _store_kept(out_dir: Path):
    """A failed write after the search says that the store holds the finished search (a rerun resumes it)."""
    try:
        yield
    except SpecError as exc:
        raise type(exc)(f"{exc}; {out_dir / 'store.sqlite'} holds every simulation of the run: once there is room, "
                        "the same `wcopt run` finishes it without simulating again") from None


def _evidence(done: dict, rows, setup: CampaignPlan, campaign: Campaign, cfg, conf: Confirmation,
              proof: bool = True, progress: Callable = lambda m: None, div: Divergence | None = None) -> list:
    """(J^f evidence, J^d evidence or None) per residual: convergence, noise coverage, proof.

    Under ``on_divergence: exclude`` each bound's noise statement says how many diverged scenarios of its
    families it excludes (``div``).
    """
    seeds = set(cfg.seeds)
    search_rows = [r for r in rows if r.seed in seeds]
    proofs = _proofs(setup, campaign, cfg, proof, progress)
    out: list[tuple] = []
    for j in range(len(setup.model.residuals)):
        pair: list[BoundEvidence | None] = []
        for side in Side:
            results = {s.id: done[s.id] for s in setup.subs if s.residual == j and s.side == side}
            if not results:
                pair.append(None)
                continue
            value = _search_value(search_rows, setup, j, side, campaign.on_divergence)
            noise = noise_coverage(campaign.noise, conf.points, value, side) if cfg.confirm else \
                NoiseCoverage(len(cfg.seeds), None, None, 0, 0, None if math.isnan(value) else value,
                              "no random input (noise scale 0)" if campaign.noise.scale == 0 else
                              "not confirmed with fresh noise (quick run): the bound holds for the search's "
                              "noise realization only")
            proven, statement = proofs.get((j, side), (None, "not proven: no proof method for this model"))
            excluded = div.count(f.id for f in setup.families if f.entry(setup.S, j) == side.entry) \
                if div is not None and div.policy == "exclude" else 0
            pair.append(with_exclusions(BoundEvidence(convergence(results, side), noise, proven, statement), excluded))
        out.append(tuple(pair))
    return out


def _search_value(rows, setup: CampaignPlan, j: int, side: Side, policy: str = "exclude") -> float:
    """The bound of residual j over the search's own rows (typed, before confirmation)."""
    fam_of = {f.id: f for f in setup.families}
    vals = [bound_view(r.values, policy).sup[j] if side == Side.FALSE else bound_view(r.values, policy).window_min[j]
            for r in rows if r.family_id in fam_of and fam_of[r.family_id].entry(setup.S, j) == side.entry]
    vals = [v for v in vals if math.isfinite(v) or (side == Side.FALSE and v == math.inf)]
    return (max(vals) if side == Side.FALSE else min(vals)) if vals else math.nan


#: The proof's status in provenance (``search.proof``) and evidence when ``--no-proof`` skipped it.
NO_PROOF = "not attempted (--no-proof)"


def _proof_status(setup: CampaignPlan, quick: bool, proof: bool) -> str:
    """What provenance records of the proof: attempted, or not and why."""
    if not proof:
        return NO_PROOF
    if setup.model.prove is None:
        return "none: no proof method for this model"
    return "not attempted (quick run)" if quick else "attempted (wcopt.linear.l1bound)"


def _proof_cost(setup: CampaignPlan, campaign: Campaign) -> ProofEstimate | None:
    """The proof's cost (:func:`wcopt.budget.proof_estimate`) of a linear campaign; None for another model."""
    from wcopt.linear.adapter import LinearAdapter
    from wcopt.linear.simulate import time_grid
    model = setup.model
    if model.prove is None or not isinstance(model, LinearAdapter):
        return None
    plant = set(model.plant_parameters)
    boxes = {(tuple((n, v) for n, v in f.fixed if n in plant), tuple((n, lo, hi) for n, lo, hi, _ in f.variables
                                                                      if n in plant)) for f in setup.families}
    frames = time_grid(float(campaign.duration_s), float(setup.model.frame_s)).size
    n_inputs = len(model.linear.plant().input_names)
    return proof_estimate(len(model.residuals), len(boxes), frames, n_inputs)


def _proofs(setup: CampaignPlan, campaign: Campaign, cfg, proof: bool = True,
            progress: Callable = lambda m: None) -> dict:
    """``{(residual index, side): (proven value or None, statement)}`` where a proof method applies.

    Linear models: :func:`wcopt.l1bound.prove_bracket`, its noise terms at
    probability ``coverage.beta`` per scenario, its progress on ``progress``.
    Quick runs prove nothing; ``proof`` False (``--no-proof``): no model is
    proven, every bound records :data:`NO_PROOF`, and ``progress`` says so once.
    """
    if not proof:
        progress(f"proof: {NO_PROOF}; thresholds.yaml records it")
        return {(j, side): (None, NO_PROOF) for j in range(len(setup.model.residuals)) for side in Side}
    if setup.model.prove is None:     # no proof method for this kind of model (nonlinear ones)
        return {}
    if cfg.quick:
        return {(j, side): (None, "not proven: quick run") for j in range(len(setup.model.residuals))
                for side in Side}
    out = {}
    for j, b in enumerate(_proven(setup, campaign, progress)):
        out[j, Side.FALSE] = (b.j_false_upper, b.statement + (f" ({b.j_false_reason})" if b.j_false_reason else ""))
        out[j, Side.DETECT] = (b.j_detect_lower, b.j_detect_reason or b.statement)
    return out


def _proven(setup: CampaignPlan, campaign: Campaign, progress: Callable = lambda m: None) -> tuple:
    """:func:`wcopt.l1bound.prove_bracket` of a linear campaign, cached by content in the kernel cache.

    The proof is a pure function of the campaign, the model's files and
    wcopt's version: a resume, a rebuild or another output folder reuses it.
    Its progress (a line per residual side, with an ETA) goes to ``progress``.
    """
    from wcopt.kernel.codegen import cache_root
    from wcopt.linear.l1bound import ProvenBound
    key = hashlib.sha256(f"{campaign_hash(campaign)}:{setup.model_sha}:{__version__}:l1".encode()).hexdigest()
    path = cache_root() / "proofs" / f"{key[:32]}.json"
    try:       # a regular file only (a FIFO there would block the read); a bad one is proved again
        if stat.S_ISREG(os.lstat(path).st_mode):
            return tuple(ProvenBound.from_dict(d) for d in json.loads(path.read_text()))
    except (OSError, ValueError, TypeError, KeyError, AttributeError, RecursionError):
        pass
    prove = setup.model.prove
    assert prove is not None     # asked only of a model that has a proof method (_proofs)
    bounds = prove(campaign, setup.families, setup.S, p=campaign.noise.coverage.beta,
                   progress=_proof_progress(progress))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(path, json.dumps([b.to_dict() for b in bounds]))    # never through a link
    except (OSError, SpecError):
        pass                      # a cache that cannot be written only costs time
    return bounds


def _proof_progress(progress) -> Callable[[int, int, str], None]:
    """``progress(done, total, text)`` of the proof on the run's progress (bar and ETA when it has them)."""
    started: list[bool] = []

    def report(done: int, total: int, text: str) -> None:
        if hasattr(progress, "update"):
            if not started:
                started.append(True)
                progress.start(0, total)
            progress.update(done, total, text)
        else:
            progress(f"[{done}/{total}] {text}")
    return report


def _provenance(campaign, campaign_path, setup: CampaignPlan, quick: bool, search: dict, wall_s: float) -> Provenance:
    model = setup.model
    return Provenance(
        store_hash=setup.store_hash,
        campaign={"name": campaign.name, "file": str(campaign_path), "sha256": campaign_hash(campaign),
                  "quick": quick},
        model={"file": str(setup.model_path), "function": setup.model_func,
               "sha256": setup.model_sha, "reference_thresholds": [float(x) for x in model.thresholds],
               "kernel": setup.kernel},
        wcopt_version=__version__, python=platform.python_version(), dependencies=_versions(),
        evaluation=campaign.evaluation.model_dump(),
        horizon={"duration_s": campaign.duration_s, "sample_time_s": model.frame_s},
        detection_window=campaign.detection_window.model_dump(), search=search, wall_time_s=round(wall_s, 3),
        model_kind=type(model).__name__)


def _witness(best, campaign: Campaign) -> Witness:
    v, fam, x, t, seed = best     # the row's own seed: validation rows (wcopt validate) have fresh ones
    params = fam.parameters(x)
    sc = Scenario(tuple(sorted(params.items())), int(seed), campaign.duration_s,
                  tuple(float(w) for w in fam.window(params)))
    return Witness(fam.id, sc, float(v), float(t), f"{fam.describe(x)}; noise seed {int(seed)}")


def _versions() -> dict:
    out = {}
    for name in ("numpy", "scipy", "casadi", "nlopt", "numba", "pydantic", "yaml"):
        try:
            mod = __import__(name)
            out[name] = getattr(mod, "__version__", getattr(mod, "__VERSION__", "?"))
        except ImportError:
            out[name] = None
    return out
