"""The Python API: run a campaign and write its outputs, as ``wcopt run`` does.

>>> import wcopt
>>> ts = wcopt.run("campaigns/paper_linear.yaml", quick=True)      # doctest: +SKIP
>>> ts.residual("r7").margin > 0                                   # doctest: +SKIP
True
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from wcopt.spec import Campaign, load_campaign
from wcopt.thresholds import ThresholdSet

__all__ = ["run", "run_into", "RunOutputs", "write_outputs", "tune"]


def write_outputs(ts: ThresholdSet, out, report: bool = True, campaign=None) -> list[Path]:
    """Write thresholds.yaml, report.md, margins.png and (optionally) report.html.

    Parameters
    ----------
    ts : ThresholdSet
        The result of a run whose store is in ``out``.
    out : path
        The run's output folder.
    report : bool
        Also write ``report.html`` (it replays every witness).
    campaign : path, optional
        The campaign file of the run, whose model replays the witnesses
        (default: see :func:`wcopt.report.write_report_html`).

    Returns
    -------
    list of Path
        The files written.
    """
    from wcopt.errors import SpecError
    from wcopt.files.export import format_report, plot_margins, write_text_atomic, write_thresholds
    out = Path(out)
    try:
        written = [write_thresholds(ts, out / "thresholds.yaml"),
                   write_text_atomic(out / "report.md", format_report(ts)), plot_margins(ts, out / "margins.png")]
        if report:
            from wcopt.report.html import write_report_html
            written.insert(0, write_report_html(out, campaign))
    except SpecError as exc:
        if not (out / "store.sqlite").is_file():
            raise
        raise type(exc)(f"{exc}; the store holds the finished run: once there is room, `wcopt report {out}` "
                        "or the same `wcopt run` writes the outputs again, without simulating") from None
    return written


@dataclass(frozen=True, slots=True)
class RunOutputs:
    """A campaign run into its output folder.

    Attributes
    ----------
    thresholds : ThresholdSet
        The result.
    files : tuple of Path
        The files written (report.html first when written, then
        thresholds.yaml, report.md, margins.png).
    """

    thresholds: ThresholdSet
    files: tuple[Path, ...]


def run(campaign, out=None, *, campaign_path=None, quick: bool = False, workers: int = 1,
        backend: str | None = None, scheduler: str | None = None, report: bool = True,
        progress: Callable[[str], None] = lambda message: None,
        max_simulations: float | None = None, proof: bool = True) -> ThresholdSet:
    """Run (or resume) a campaign; files are written only when ``out`` is given.

    Parameters
    ----------
    campaign : path or wcopt.spec.Campaign
        A campaign file, or a validated campaign (then ``campaign_path``
        names the file its model path is relative to; default: the working
        folder).
    out : path, optional
        Output folder: the store (a run resumes from it), thresholds.yaml,
        report.md, margins.png and report.html. None: a temporary store,
        nothing kept.
    campaign_path : path, optional
        See ``campaign``.
    quick : bool
        Budget capped at 12 per subproblem, one restart, no polish.
    workers : int
        Worker processes (joblib by default when > 1).
    backend : {None, "serial", "joblib", "dask"}
        Where families run; results do not depend on it.
    scheduler : str, optional
        A dask scheduler address (implies dask).
    report : bool
        With ``out``: also write report.html.
    progress : callable
        Receives one-line progress messages. If it has a ``close`` method
        (a :class:`wcopt.progress.Progress`), that is called when the
        search ends, before any file is written.
    max_simulations : float, optional
        Refuse a campaign that may need more simulations (default
        :data:`wcopt.budget.MAX_SIMULATIONS` or ``WCOPT_MAX_SIMULATIONS``).
    proof : bool
        Prove a linear model's bracket (default); False: skip it, recorded
        as "not attempted" (``wcopt run --no-proof``).

    Returns
    -------
    ThresholdSet
        J^f, J^d, J_th and the margin of every residual, with the
        provenance of the run.
    """
    if out is not None:
        return run_into(campaign, out, campaign_path=campaign_path, quick=quick, workers=workers, backend=backend,
                        scheduler=scheduler, report=report, progress=progress,
                        max_simulations=max_simulations, proof=proof).thresholds
    from wcopt.worstcase import run_worstcase
    campaign, path, options = _prepared(campaign, campaign_path, quick, workers, backend, scheduler, progress,
                                        max_simulations, proof)
    with tempfile.TemporaryDirectory(prefix="wcopt-") as tmp:
        try:
            return run_worstcase(campaign, path, tmp, **options)
        finally:
            _close(progress)


def run_into(campaign, out, *, campaign_path=None, quick: bool = False, workers: int = 1,
             backend: str | None = None, scheduler: str | None = None, report: bool = True,
             progress: Callable[[str], None] = lambda message: None,
             max_simulations: float | None = None, proof: bool = True) -> RunOutputs:
    """Run (or resume) a campaign in a folder and write its outputs (``wcopt run``).

    Parameters
    ----------
    campaign : path or wcopt.spec.Campaign
        A campaign file, or a validated campaign (see :func:`run`).
    out : path
        Output folder: the store (a run resumes from it), thresholds.yaml,
        report.md, margins.png and report.html.
    campaign_path : path, optional
        The file a :class:`~wcopt.spec.Campaign`'s model path is relative to.
    quick : bool
        Budget capped at 12 per subproblem, one restart, no polish.
    workers : int
        Worker processes (joblib by default when > 1).
    backend : {None, "serial", "joblib", "dask"}
        Where families run; results do not depend on it.
    scheduler : str, optional
        A dask scheduler address (implies dask).
    report : bool
        Also write report.html.
    progress : callable
        Receives one-line progress messages; its ``close``, if it has one,
        is called when the search ends, before any file is written.
    max_simulations : float, optional
        Refuse a campaign that may need more simulations.
    proof : bool
        Prove a linear model's bracket (default); False: ``--no-proof``.

    Returns
    -------
    RunOutputs
        Fields ``thresholds`` and ``files`` (the files written).
    """
    from wcopt.files.outdir import writer
    from wcopt.worstcase import run_worstcase
    campaign, path, options = _prepared(campaign, campaign_path, quick, workers, backend, scheduler, progress,
                                        max_simulations, proof)
    with writer(out):    # one writer per output folder
        try:
            ts = run_worstcase(campaign, path, out, **options)
        finally:
            _close(progress)
        written = write_outputs(ts, out, report, path if path.is_file() else None)
    return RunOutputs(ts, tuple(written))


def _prepared(campaign, campaign_path, quick, workers, backend, scheduler, progress, max_simulations, proof=True):
    """The campaign, its file and the options of :func:`wcopt.worstcase.run_worstcase`, the backend checked."""
    from wcopt.runner import check_backend
    if isinstance(campaign, Campaign):
        path = Path(campaign_path) if campaign_path else Path.cwd() / f"{campaign.name}.yaml"
    else:
        path, campaign = Path(campaign), load_campaign(campaign)
    check_backend(workers, backend, scheduler)    # before anything is written
    return campaign, path, dict(quick=quick, progress=progress, workers=workers, backend=backend,
                                scheduler=scheduler, max_simulations=max_simulations, proof=bool(proof))


def _close(progress) -> None:
    """End a progress display that can be closed (the search is over)."""
    close = getattr(progress, "close", None)
    if callable(close):
        close()


def tune(campaign, out, *, campaign_path=None, quick: bool = False, workers: int = 1, backend: str | None = None,
         scheduler: str | None = None, progress: Callable[[str], None] = lambda message: None):
    """Tune alpha, beta, gamma and the detection delay of a campaign (``wcopt tune``), and write its outputs.

    Parameters
    ----------
    campaign : path or wcopt.spec.Campaign
        A campaign with a ``tuning`` section (ranges, objectives, points).
    out : path
        The tuning folder: ``points/pNN`` (one worst-case run per point,
        each resumable), ``tuning.json``, ``tuned.yaml``, ``tuning.png``,
        ``tuning_residuals.png``, ``report.html``.
    campaign_path : path, optional
        The file a :class:`~wcopt.spec.Campaign`'s model path is relative to.
    quick : bool
        Each point's campaign as ``wcopt run --quick``.
    workers : int
        Worker processes of each point's campaign.
    backend : {None, "serial", "joblib", "dask"}
        Where its families run; results do not depend on it.
    scheduler : str, optional
        A dask scheduler address (implies dask).
    progress : callable
        One-line progress messages.

    Returns
    -------
    result : wcopt.tuning.front.TuningResult
        Every verified point, the front, the baseline and the chosen point.
    files : list of Path
        The files written.
    """
    from wcopt.files.outdir import writer
    from wcopt.tuning.tune import tune as _tune, write_tuning
    campaign, path, options = _prepared(campaign, campaign_path, quick, workers, backend, scheduler, progress, None)
    with writer(out):
        try:
            result = _tune(campaign, path, out, quick=quick, workers=workers, backend=backend, scheduler=scheduler,
                           progress=progress)
        finally:
            _close(progress)
        files = write_tuning(result, out)
    return result, files
