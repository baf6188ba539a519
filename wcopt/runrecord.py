"""A run's record (``run.json``), and which recorded campaigns may run code.

An output folder is data. It arrives as a CI artefact or sits on a shared
drive, and anyone who can edit it can write any path into its
``run.json``. Importing the model of that campaign would run their code as
the user who asked for a report. So wcopt imports the model of a recorded
campaign only when one of these holds:

* the user names the campaign (``--campaign FILE``, or ``campaign=`` in
  the Python API): a path typed by the user is trusted as they trust it;
* this user ran that campaign on this machine: the same file, with the
  same bytes, and a model whose files hash as they did. ``wcopt run``
  notes each campaign it runs in the user's cache (``trusted/`` under
  :func:`wcopt.codegen.cache_root`), which the folder cannot reach.

Anything else is refused in one line that says how to trust the campaign.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

from .errors import SpecError

__all__ = ["RUN_FILE", "RunRecord", "read_record", "write_record", "record_provenance", "recorded_search",
           "remember_campaign",
           "ran_here", "campaign_of"]

#: In a run's output folder: the campaign file and the quick flag of the run (JSON).
RUN_FILE = "run.json"


@dataclass(frozen=True, slots=True)
class RunRecord:
    """What ``run.json`` says of the run that wrote a folder.

    Attributes
    ----------
    campaign_file : Path
        The campaign file, resolved when the run started. Data: it is only
        a name until :func:`campaign_of` trusts it.
    quick : bool
        Whether it was a ``--quick`` run.
    """

    campaign_file: Path
    quick: bool


def read_record(out_dir) -> RunRecord:
    """The record of the run in ``out_dir``, or one SpecError line.

    Parameters
    ----------
    out_dir : path
        Output folder of ``wcopt run``.

    Returns
    -------
    RunRecord

    Raises
    ------
    SpecError
        ``run.json`` missing, unreadable, or without a campaign file and a
        boolean quick flag.
    """
    from .untrusted import load_json
    path = Path(out_dir) / RUN_FILE
    info = load_json(path, "run.json")
    if not isinstance(info, dict) or not isinstance(info.get("campaign_file"), str) or not info["campaign_file"]:
        raise SpecError(f"{path}: campaign_file: must be the path of a campaign file")
    if not isinstance(info.get("quick"), bool):
        raise SpecError(f"{path}: quick: must be true or false")
    return RunRecord(Path(info["campaign_file"]), info["quick"])


def write_record(out_dir, campaign_path, quick: bool, store_hash: str) -> None:
    """Write ``run.json`` as a run starts (the provenance of an earlier run of the folder is kept).

    Parameters
    ----------
    out_dir : path
        The run's output folder.
    campaign_path : path
        The campaign file being run.
    quick : bool
        Whether it is a ``--quick`` run.
    store_hash : str
        The hash that ties the store to campaign and model.
    """
    from .export import write_text_atomic
    from .outdir import check_output
    path = Path(out_dir) / RUN_FILE
    check_output(path)      # a FIFO there would hang the read; a link is refused by the write anyway
    try:
        earlier = json.loads(path.read_text()).get("provenance")
    except (OSError, ValueError, AttributeError):
        earlier = None
    write_text_atomic(path, json.dumps({"campaign_file": str(Path(campaign_path).resolve()), "quick": quick,
                                        "store_hash": store_hash, "provenance": earlier}, indent=1))


def record_provenance(out_dir, provenance: dict) -> None:
    """Keep the search figures of the run that did the search in ``run.json``.

    A rebuild or a finished resume, which simulate nothing, leave them as
    they are.

    Parameters
    ----------
    out_dir : path
        The run's output folder.
    provenance : dict
        The run's provenance (its ``search`` and ``wall_time_s`` are kept).
    """
    from .export import write_text_atomic
    from .outdir import check_output
    path = Path(out_dir) / RUN_FILE
    check_output(path)
    try:
        info = json.loads(path.read_text())
    except (OSError, ValueError):
        info = {}
    if provenance["search"]["simulated_this_run"] > 0 or not info.get("provenance"):
        info["provenance"] = {k: provenance[k] for k in ("search", "wall_time_s")}
        write_text_atomic(path, json.dumps(info, indent=1))


def recorded_search(out_dir) -> dict:
    """The search figures that :func:`record_provenance` kept (``search``, ``wall_time_s``), or {}.

    Parameters
    ----------
    out_dir : path
        The run's output folder.

    Returns
    -------
    dict
        Empty when ``run.json`` is missing, unreadable or holds none.
    """
    from .untrusted import load_json
    try:
        info = load_json(Path(out_dir) / RUN_FILE, "run.json")
    except SpecError:
        return {}
    kept = info.get("provenance") if isinstance(info, dict) else None
    return {k: v for k, v in kept.items() if k in ("search", "wall_time_s")} if isinstance(kept, dict) else {}


def _trust_dir(create: bool) -> Path | None:
    """The user's own folder of campaigns run here; None when it is missing or others could write it."""
    try:
        from .codegen import cache_root
        path = cache_root() / "trusted"
        if create:
            path.mkdir(mode=0o700, exist_ok=True)
        st = path.stat()
    except OSError:
        return None
    mine = not hasattr(os, "getuid") or st.st_uid == os.getuid()
    return path if mine and not st.st_mode & 0o022 else None


def _key(campaign_path: Path, model_sha: str) -> str | None:
    """What identifies a campaign as run: its resolved path, its bytes and its model's hash."""
    from .untrusted import read_text
    path = Path(campaign_path).resolve()
    try:
        text = read_text(path, "campaign file")
    except SpecError:
        return None
    h = hashlib.sha256()
    for part in (str(path), text, model_sha):
        h.update(part.encode("utf-8", "surrogateescape") + b"\0")
    return h.hexdigest()


def remember_campaign(campaign_path, model_sha: str) -> None:
    """Note in the user's cache that this user runs this campaign here (best effort).

    Parameters
    ----------
    campaign_path : path
        The campaign file being run.
    model_sha : str
        SHA-256 of its model's files (:func:`wcopt.model.bundle_sha`).
    """
    folder, key = _trust_dir(create=True), _key(Path(campaign_path), model_sha)
    if folder is None or key is None or (folder / key).is_file():
        return
    from .export import write_text_atomic
    try:
        write_text_atomic(folder / key, f"{Path(campaign_path).resolve()}\n")
    except SpecError:      # a full or read-only cache: later reports need --campaign, nothing else changes
        pass


def ran_here(campaign_path) -> bool:
    """Whether this user ran this campaign, as it is now and with its model as it is now, on this machine.

    Parameters
    ----------
    campaign_path : path
        A campaign file, as named by ``run.json``.

    Returns
    -------
    bool
        True only for a file noted by :func:`remember_campaign` with the
        same bytes and the same model hash. Nothing is imported to decide.
    """
    from .model import bundle_sha, model_bundle, parse_model_ref
    from .spec import load_campaign
    folder = _trust_dir(create=False)
    if folder is None:
        return False
    try:
        campaign = load_campaign(campaign_path)          # parses only: no code runs
        model_path, _ = parse_model_ref(campaign.model, Path(campaign_path).parent)
        model_sha = bundle_sha(model_bundle(model_path))
    except (SpecError, OSError):
        return False
    key = _key(Path(campaign_path), model_sha)
    return key is not None and (folder / key).is_file()


def campaign_of(out_dir, named=None) -> tuple[Path, bool]:
    """The campaign file of a run folder that may be imported, and the run's quick flag.

    Parameters
    ----------
    out_dir : path
        Output folder of ``wcopt run``.
    named : path, optional
        A campaign file the user named; without it, the one ``run.json``
        records, if :func:`ran_here`.

    Returns
    -------
    tuple of (Path, bool)
        The campaign file and whether the run was ``--quick`` (False when
        ``run.json`` cannot say).

    Raises
    ------
    SpecError
        No campaign named and ``run.json`` unreadable, or naming a campaign
        this user did not run here; the line says to pass ``--campaign``.
    """
    out_dir = Path(out_dir)
    if named is not None:
        try:
            return Path(named), read_record(out_dir).quick
        except SpecError:
            return Path(named), False
    try:
        record = read_record(out_dir)
    except SpecError as exc:
        raise SpecError(f"{exc}; give the campaign file (--campaign FILE)") from None
    if not ran_here(record.campaign_file):
        raise SpecError(f"{out_dir / RUN_FILE}: names {record.campaign_file}, which you have not run on this "
                        "machine as it is now: wcopt imports no model that an output folder names; give "
                        f"--campaign FILE to trust a campaign")
    return record.campaign_file, record.quick
