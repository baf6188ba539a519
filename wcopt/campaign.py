"""Run a threshold campaign: dense sampling, local refinement, synthesis.

This is the only module that dispatches work. Steps:

1. expand the campaign into scenario families (:mod:`wcopt.scenarios`);
2. simulate every family's grid in batches; one simulation gives, for all
   residuals at once, sup theta_j and the smallest theta_j inside the
   detection window;
3. for each residual and each bound, refine the best grid points with a
   bounded local optimizer (nlopt ``LN_SBPLX``) over the family's
   continuous variables; every point evaluated is kept in an archive, so a
   point simulated for one residual also tightens the others' bounds;
4. J^f, J^d and thresholds from the archive (:mod:`wcopt.thresholds`).
"""

from __future__ import annotations

import dataclasses
import platform
import time
from pathlib import Path
from typing import Callable

import nlopt
import numpy as np

from . import __version__
from .evaluate import narendra
from .model import LinearModel, load_model, parse_model_ref
from .scenarios import Family, designed_matrix, expand_families
from .simulate import Simulator, time_grid
from .errors import SpecError
from .spec import Campaign, campaign_hash, locate_error
from .thresholds import ThresholdSet, Witness, synthesize_thresholds

__all__ = ["Measurements", "measure", "Archive", "run_campaign", "prepare_model"]


@dataclasses.dataclass(frozen=True, slots=True)
class Measurements:
    """Per-scenario summaries of theta for all residuals.

    Attributes
    ----------
    sup : ndarray, shape (n_scenarios, n_residuals)
        sup over the horizon of theta_j.
    sup_time_s : ndarray, shape (n_scenarios, n_residuals)
        When it is attained [s].
    window_min : ndarray, shape (n_scenarios, n_residuals)
        Smallest theta_j inside the detection window (nan when fault-free).
    window_min_time_s : ndarray, shape (n_scenarios, n_residuals)
        When it is attained [s].
    """

    sup: np.ndarray
    sup_time_s: np.ndarray
    window_min: np.ndarray
    window_min_time_s: np.ndarray


def measure(theta: np.ndarray, t: np.ndarray, onsets_s: np.ndarray, delay_s: float,
            length_s: float) -> Measurements:
    """Summaries of theta over the horizon and over the detection window.

    Parameters
    ----------
    theta : ndarray, shape (n_scenarios, n_residuals, n_timepts)
        Evaluated residuals.
    t : ndarray, shape (n_timepts,)
        Time [s].
    onsets_s : ndarray, shape (n_scenarios,)
        Fault onset of each scenario [s]; nan for fault-free scenarios.
    delay_s, length_s : float
        Window ``[onset + delay, onset + delay + length]`` (clipped to the
        horizon).

    Returns
    -------
    Measurements
    """
    k_sup = theta.argmax(axis=2)
    sup = np.take_along_axis(theta, k_sup[:, :, None], axis=2)[:, :, 0]
    start = onsets_s + delay_s
    inwin = (t[None, :] >= start[:, None] - 1e-9) & (t[None, :] <= start[:, None] + length_s + 1e-9)
    masked = np.where(inwin[:, None, :], theta, np.inf)
    k_min = masked.argmin(axis=2)
    wmin = np.take_along_axis(masked, k_min[:, :, None], axis=2)[:, :, 0]
    wmin[~inwin.any(axis=1)] = np.nan
    return Measurements(sup, t[k_sup], wmin, t[k_min])


class Archive:
    """Every evaluated scenario with its measurements (grows, never forgets)."""

    def __init__(self, n_residuals: int):
        self.family: list[int] = []
        self.x: list[np.ndarray] = []
        self.sup = np.zeros((0, n_residuals))
        self.sup_t = np.zeros((0, n_residuals))
        self.wmin = np.zeros((0, n_residuals))
        self.wmin_t = np.zeros((0, n_residuals))

    def add(self, family: int, X: np.ndarray, m: Measurements) -> None:
        """Append a batch of points of one family."""
        self.family += [family] * len(X)
        self.x += [np.array(x, dtype=float) for x in X]
        self.sup = np.vstack([self.sup, m.sup])
        self.sup_t = np.vstack([self.sup_t, m.sup_time_s])
        self.wmin = np.vstack([self.wmin, m.window_min])
        self.wmin_t = np.vstack([self.wmin_t, m.window_min_time_s])

    def __len__(self) -> int:
        return len(self.family)


class _Evaluator:
    """Simulates points of families and measures them (one place for both)."""

    def __init__(self, model: LinearModel, campaign: Campaign, families: list[Family]):
        h = campaign.horizon
        self.t = time_grid(h.duration_s, h.sample_time_s)
        self.sim = Simulator(model, h.sample_time_s)
        self.ev = campaign.evaluation
        self.win = campaign.detection_window
        self.families = families
        self.n_sim = 0

    def __call__(self, ifam: int, X: np.ndarray, chunk: int = 128) -> Measurements:
        fam = self.families[ifam]
        parts = []
        for k in range(0, len(X), chunk):
            scen = [fam.scenario(x) for x in X[k:k + chunk]]
            r, _ = self.sim.run(scen, self.t)
            self.n_sim += len(scen)
            theta = narendra(r, self.ev.alpha, self.ev.beta, self.ev.gamma, self.sim.dt)
            onsets = np.array([s.faults[0].onset_s if s.faults else np.nan for s in scen])
            parts.append(measure(theta, self.t, onsets, self.win.delay_s, self.win.length_s))
        return Measurements(*(np.concatenate([getattr(p, f.name) for p in parts])
                              for f in dataclasses.fields(Measurements)))


def _refine(evaluate: _Evaluator, archive: Archive, ifam: int, x0: np.ndarray, j: int,
            maximize: bool, max_evaluations: int) -> None:
    """Local bounded search (nlopt LN_SBPLX) from x0 on residual j's bound."""
    fam = evaluate.families[ifam]
    lo, hi = fam.bounds()
    free = fam.continuous()
    if not free.any():
        return
    span = hi[free] - lo[free]

    def to_x(z):
        x = x0.copy()
        x[free] = lo[free] + np.clip(z, 0.0, 1.0) * span
        return x

    def objective(z, grad):
        x = to_x(np.asarray(z))
        m = evaluate(ifam, x[None, :])
        archive.add(ifam, x[None, :], m)
        v = m.sup[0, j] if maximize else m.window_min[0, j]
        return float(v) if np.isfinite(v) else (-1e300 if maximize else 1e300)

    opt = nlopt.opt(nlopt.LN_SBPLX, int(free.sum()))
    opt.set_lower_bounds(np.zeros(int(free.sum())))
    opt.set_upper_bounds(np.ones(int(free.sum())))
    (opt.set_max_objective if maximize else opt.set_min_objective)(objective)
    opt.set_maxeval(max_evaluations)
    opt.set_xtol_rel(1e-6)
    opt.set_initial_step(0.1)
    z0 = (x0[free] - lo[free]) / span
    try:
        opt.optimize(np.clip(z0, 0.0, 1.0))
    except nlopt.RoundoffLimited:  # converged to rounding: the archive holds the points
        pass


def _best(archive: Archive, rows: np.ndarray, values: np.ndarray, k: int, maximize: bool) -> list[int]:
    """Indices of the k best distinct archive points among ``rows``."""
    order = rows[np.argsort(-values[rows] if maximize else values[rows], kind="stable")]
    picked, seen = [], set()
    for i in order:
        key = (archive.family[i], tuple(np.round(archive.x[i], 12)))
        if key not in seen:
            seen.add(key)
            picked.append(int(i))
        if len(picked) == k:
            break
    return picked


def prepare_model(campaign: Campaign, campaign_path: Path) -> LinearModel:
    """Load the campaign's model with its parameter overrides applied."""
    model = load_model(campaign.model, base=Path(campaign_path).parent)
    if campaign.parameters:
        model = dataclasses.replace(model, parameters=model.with_parameters(campaign.parameters))
    return model


def run_campaign(campaign: Campaign, campaign_path, progress: Callable[[str], None] = lambda msg: None
                 ) -> ThresholdSet:
    """Compute J^f, J^d and thresholds for every residual of a campaign.

    Parameters
    ----------
    campaign : Campaign
        The validated campaign.
    campaign_path : str or Path
        Its file (model paths are relative to it; it is hashed into the
        provenance).
    progress : callable, optional
        Receives one-line progress messages.

    Returns
    -------
    ThresholdSet
    """
    t_start = time.perf_counter()
    campaign_path = Path(campaign_path)
    try:
        model = prepare_model(campaign, campaign_path)
        plant, bank = model.plant(), model.filter_bank()
        faults = plant.inputs["f"]
        S = designed_matrix(campaign, model, bank.n_residuals, len(faults))
        families = expand_families(campaign, model, faults)
    except SpecError as exc:
        raise SpecError(locate_error(campaign_path, str(exc))) from None
    evaluate = _Evaluator(model, campaign, families)
    archive = Archive(bank.n_residuals)

    n_grid = sum(len(f.grid()) for f in families)
    progress(f"sampling {n_grid} grid scenarios in {len(families)} families")
    for i, fam in enumerate(families):
        X = fam.grid()
        archive.add(i, X, evaluate(i, X))
    progress(f"grid done: {evaluate.n_sim} simulations")

    fam_fault = np.array([faults.index(f.fault) if f.fault else -1 for f in families])

    def rows_for(j: int, want: int) -> np.ndarray:
        fam_of_row = np.array(archive.family)
        if want == 0:
            ok = (fam_fault == -1) | (fam_fault >= 0) & (S[j, np.maximum(fam_fault, 0)] == 0)
        else:
            ok = (fam_fault >= 0) & (S[j, np.maximum(fam_fault, 0)] == 1)
        return np.flatnonzero(ok[fam_of_row])

    if campaign.search.refine:
        for j, name in enumerate(bank.residuals):
            for want, maximize in ((0, True), (1, False)):
                rows = rows_for(j, want)
                if rows.size == 0:
                    continue
                vals = archive.sup if maximize else archive.wmin
                for i in _best(archive, rows, vals[:, j], campaign.search.starts, maximize):
                    _refine(evaluate, archive, archive.family[i], archive.x[i], j, maximize,
                            campaign.search.max_evaluations)
            progress(f"refined {name}: {evaluate.n_sim} simulations so far")

    witnesses_f, witnesses_d = [], []
    for j in range(bank.n_residuals):
        rows = rows_for(j, 0)
        i = int(rows[np.argmax(archive.sup[rows, j])])
        witnesses_f.append(Witness(families[archive.family[i]].id, families[archive.family[i]].scenario(archive.x[i]),
                                   float(archive.sup[i, j]), float(archive.sup_t[i, j])))
        rows = rows_for(j, 1)
        if rows.size == 0:
            witnesses_d.append(None)
            continue
        i = int(rows[np.argmin(archive.wmin[rows, j])])
        witnesses_d.append(Witness(families[archive.family[i]].id, families[archive.family[i]].scenario(archive.x[i]),
                                   float(archive.wmin[i, j]), float(archive.wmin_t[i, j])))

    model_path, model_func = parse_model_ref(campaign.model, campaign_path.parent)
    provenance = {
        "campaign": {"name": campaign.name, "file": str(campaign_path), "sha256": campaign_hash(campaign)},
        "model": {"file": str(model_path), "function": model_func,
                  "sha256": _file_hash(model_path), "parameters": dict(model.parameters),
                  "reference_thresholds": [float(x) for x in model.thresholds]},
        "wcopt_version": __version__,
        "python": platform.python_version(),
        "evaluation": campaign.evaluation.model_dump(),
        "horizon": campaign.horizon.model_dump(),
        "detection_window": campaign.detection_window.model_dump(),
        "search": {"method": "grid + nlopt LN_SBPLX refinement", **campaign.search.model_dump(),
                   "grid_scenarios": n_grid, "simulations": evaluate.n_sim},
        "wall_time_s": round(time.perf_counter() - t_start, 3),
    }
    return synthesize_thresholds(bank.residuals, model.residual_units, witnesses_f, witnesses_d, faults, S,
                                 campaign.threshold_policy.kind, campaign.threshold_policy.factor, provenance)


def _file_hash(path: Path) -> str:
    import hashlib
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
