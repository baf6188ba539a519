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

The files of a run folder are tied together by the store hash (campaign,
model files, ``--quick`` and kernel: :mod:`wcopt.store`): the store's
header, ``run.json``, ``thresholds.yaml`` (``provenance.store_hash``) and
``subproblems.json`` (and ``validation.json``) each carry it, and :func:`check_tied` refuses a folder
where two of them disagree, so a file copied in from another run is never
read as this run's.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from wcopt.errors import SpecError, StoreError
from wcopt.scenarios import Side

__all__ = ["RUN_FILE", "SUBPROBLEMS_FILE", "RunRecord", "Subproblems", "read_record", "write_record",
           "record_provenance", "recorded_search", "remember_campaign", "ran_here", "campaign_of",
           "store_hash", "SubproblemEntry", "RestartEntry", "entries_of", "subproblems_text", "read_subproblems", "tied_hashes", "check_tied", "check_in_folder"]

#: In a run's output folder: the campaign file and the quick flag of the run (JSON).
RUN_FILE = "run.json"

#: In a run's output folder: the per-subproblem results of the search (JSON).
SUBPROBLEMS_FILE = "subproblems.json"

#: ``kind`` of a ``subproblems.json``.
_SUBPROBLEMS_KIND = "wcopt-subproblems"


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
    from wcopt.files.untrusted import load_json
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
    from wcopt.files.outdir import write_text_atomic
    from wcopt.files.outdir import check_output
    path = Path(out_dir) / RUN_FILE
    check_output(path)      # a FIFO there would hang the read; a link is refused by the write anyway
    earlier = _earlier_record(path)
    kept = earlier.get("provenance") if earlier.get("store_hash") == store_hash else None   # another run's: not ours
    write_text_atomic(path, json.dumps({"campaign_file": str(Path(campaign_path).resolve()), "quick": quick,
                                        "store_hash": store_hash, "provenance": kept}, indent=1))


def record_provenance(out_dir, provenance: Mapping) -> None:
    """Keep the search figures of the run that did the search in ``run.json``.

    A rebuild or a finished resume, which simulate nothing, leave them as
    they are.

    Parameters
    ----------
    out_dir : path
        The run's output folder.
    provenance : wcopt.thresholds.Provenance or mapping
        The run's provenance (its ``search`` and ``wall_time_s`` are kept).
    """
    from wcopt.files.outdir import write_text_atomic
    from wcopt.files.outdir import check_output
    path = Path(out_dir) / RUN_FILE
    check_output(path)
    info = _earlier_record(path)
    if provenance["search"]["simulated_this_run"] > 0 or not info.get("provenance"):
        info["provenance"] = {k: provenance[k] for k in ("search", "wall_time_s")}
        write_text_atomic(path, json.dumps(info, indent=1))


def _earlier_record(path: Path) -> dict:
    """What ``run.json`` held before this run rewrites it: a mapping, else {} (missing, too deep, not JSON...)."""
    from wcopt.files.untrusted import load_json
    if not path.exists():
        return {}
    try:
        info = load_json(path, "run.json")      # the one reader: size, depth, encoding checked
    except SpecError:
        return {}
    return info if isinstance(info, dict) else {}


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
    from wcopt.files.untrusted import load_json
    try:
        info = load_json(Path(out_dir) / RUN_FILE, "run.json")
    except SpecError:
        return {}
    kept = info.get("provenance") if isinstance(info, dict) else None
    return {k: v for k, v in kept.items() if k in ("search", "wall_time_s")} if isinstance(kept, dict) else {}


def _trust_dir(create: bool) -> Path | None:
    """The user's own folder of campaigns run here; None when it is missing or others could write it."""
    try:
        from wcopt.kernel.codegen import cache_root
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
    from wcopt.files.untrusted import read_text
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
    from wcopt.files.outdir import write_text_atomic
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
    from wcopt.model.loader import bundle_sha, model_bundle, parse_model_ref
    from wcopt.spec import load_campaign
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
        raise type(exc)(f"{exc}; give the campaign file (--campaign FILE)") from None
    if not ran_here(record.campaign_file):
        raise SpecError(f"{out_dir / RUN_FILE}: names {record.campaign_file}, which you have not run on this "
                        "machine as it is now: wcopt imports no model that an output folder names; give "
                        f"--campaign FILE to trust a campaign")
    return record.campaign_file, record.quick


# --------------------------------------------------------------------------- files tied by the store hash

@dataclass(frozen=True, slots=True)
class RestartEntry:
    """One seeded restart of a subproblem, as ``subproblems.json`` keeps it.

    Attributes
    ----------
    seed : int or None
        The restart's seed.
    method : str or None
        Its optimizer.
    value : float or None
        Its best |objective| (the bound candidate, residual unit).
    nfev : int or None
        Its evaluations.
    history : tuple of (int, float)
        ``(nfev, best so far)``.
    """

    seed: int | None = None
    method: str | None = None
    value: float | None = None
    nfev: int | None = None
    history: tuple = ()

    def to_dict(self) -> dict:
        """The JSON form (the keys ``subproblems.json`` has always had)."""
        return {"seed": self.seed, "method": self.method, "value": self.value, "nfev": self.nfev,
                "history": [list(h) for h in self.history]}

    @classmethod
    def from_dict(cls, d: Mapping) -> "RestartEntry":
        """Read a restart back (keys that an older file lacks are None)."""
        return cls(d.get("seed"), d.get("method"), d.get("value"), d.get("nfev"), _history(d.get("history")))


@dataclass(frozen=True, slots=True)
class SubproblemEntry:
    """One subproblem's result, as ``subproblems.json`` keeps it (unfinished: its fields None).

    Attributes
    ----------
    id : str
        The subproblem (``family/residual:side``).
    family : str
        Its family.
    residual : str
        Its residual.
    side : Side
        J^f (``false``) or J^d (``detect``).
    value : float or None
        Its bound candidate (residual unit; nan while unfinished).
    nfev, method, seed : int, str, int or None
        Of its best restart.
    witness : mapping of str to float or None
        The kernel parameters of its best point.
    window_s : tuple of float or None
        Its detection window [s] (older files: None).
    description : str or None
        The best point in words.
    history : tuple of (int, float)
        ``(nfev, best so far)`` of the best restart.
    converged : bool or None
        Whether its restarts agree.
    spread : float or None
        Their relative spread.
    runs : tuple of RestartEntry
        Every restart.
    """

    id: str
    family: str
    residual: str
    side: Side
    value: float | None = None
    nfev: int | None = None
    method: str | None = None
    seed: int | None = None
    witness: Mapping | None = None
    window_s: tuple | None = None
    description: str | None = None
    history: tuple = ()
    converged: bool | None = None
    spread: float | None = None
    runs: tuple = ()

    def to_dict(self) -> dict:
        """The JSON form, key for key what ``subproblems.json`` has always held."""
        return {"id": self.id, "family": self.family, "residual": self.residual, "side": self.side.value,
                "value": self.value, "nfev": self.nfev, "method": self.method, "seed": self.seed,
                "witness": self.witness, "window_s": None if self.window_s is None else list(self.window_s),
                "description": self.description, "history": [list(h) for h in self.history],
                "converged": self.converged, "spread": self.spread, "runs": [r.to_dict() for r in self.runs]}

    @classmethod
    def from_dict(cls, d: Mapping) -> "SubproblemEntry":
        """Read an entry back: SpecError naming the field if its side is not one (older files lack some keys)."""
        try:
            side = Side(d.get("side"))
        except ValueError:
            raise SpecError(f"side: {d.get('side')!r} is not false or detect") from None
        window = d.get("window_s")
        runs = d.get("runs") or ()
        if not isinstance(runs, (list, tuple)) or not all(isinstance(r, Mapping) for r in runs):
            raise SpecError("runs: not a list of restarts")
        return cls(str(d.get("id", "")), str(d.get("family", "")), str(d.get("residual", "")), side, d.get("value"),
                   d.get("nfev"), d.get("method"), d.get("seed"), d.get("witness"),
                   None if window is None else tuple(window), d.get("description"), _history(d.get("history")),
                   d.get("converged"), d.get("spread"), tuple(RestartEntry.from_dict(r) for r in runs))

    def __getitem__(self, key: str):
        """The JSON form's field ``key`` (``entry["history"]``): scripts that read the entries as dicts still work."""
        return self.to_dict()[key]

    def get(self, key: str, default=None):
        """The JSON form's field ``key``, or ``default``, as for a dict."""
        return self.to_dict().get(key, default)

    def restarts(self) -> tuple:
        """Every restart (an older file: the best one only, from the entry's own fields)."""
        return self.runs or (RestartEntry(self.seed, self.method, self.value, self.nfev, self.history),)


def _history(h) -> tuple:
    """A convergence history as ``((nfev, best), ...)``; SpecError if it is not a list of pairs."""
    if h is None:
        return ()
    if not isinstance(h, (list, tuple)) or not all(isinstance(p, (list, tuple)) and len(p) == 2 for p in h):
        raise SpecError("history: not a list of (nfev, value) pairs")
    return tuple(tuple(p) for p in h)


def entries_of(subproblems) -> list:
    """:class:`SubproblemEntry` objects from entries or their JSON dicts (as ``subproblems.json`` holds them)."""
    return [s if isinstance(s, SubproblemEntry) else SubproblemEntry.from_dict(s) for s in subproblems]


@dataclass(frozen=True, slots=True)
class Subproblems:
    """What ``subproblems.json`` holds.

    Attributes
    ----------
    store_hash : str or None
        The store hash of the run that wrote it (None: a list written by a
        wcopt before the files were tied, which cannot be checked).
    entries : list of SubproblemEntry
        One entry per subproblem.
    """

    store_hash: str | None
    entries: list


def subproblems_text(store_hash: str, entries: list) -> str:
    """The text of a ``subproblems.json`` tied to the store ``store_hash``.

    Parameters
    ----------
    store_hash : str
        The run's store hash.
    entries : list of SubproblemEntry
        One entry per subproblem.

    Returns
    -------
    str
        JSON (NaN allowed, as the values of unfinished subproblems are).
    """
    return json.dumps({"kind": _SUBPROBLEMS_KIND, "store_hash": store_hash,
                       "subproblems": [e.to_dict() for e in entries_of(entries)]},
                      indent=1, allow_nan=True)


def read_subproblems(path) -> Subproblems:
    """Read a ``subproblems.json`` (untrusted), or one SpecError line.

    Parameters
    ----------
    path : path
        The file.

    Returns
    -------
    Subproblems
        Its store hash (None for the untied list of an older wcopt) and entries.

    Raises
    ------
    SpecError
        Unreadable, not JSON, or not the shape wcopt writes.
    """
    from wcopt.files.untrusted import load_json
    path = Path(path)
    data = load_json(path, SUBPROBLEMS_FILE)
    hash_: object
    entries: object
    if isinstance(data, list):
        hash_, entries = None, data
    elif isinstance(data, dict) and data.get("kind") == _SUBPROBLEMS_KIND:
        hash_, entries = data.get("store_hash"), data.get("subproblems")
        if not isinstance(hash_, str) or not hash_:
            raise SpecError(f"{path}: store_hash: must be the run's store hash (a string)")
    else:
        raise SpecError(f"{path}: kind: not a {SUBPROBLEMS_FILE} of wcopt")
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise SpecError(f"{path}: subproblems: not a list of subproblem entries")
    typed = []
    for i, e in enumerate(entries):
        try:
            typed.append(SubproblemEntry.from_dict(e))
        except (SpecError, TypeError, ValueError) as exc:
            raise SpecError(f"{path}: subproblems[{i}]: {exc}") from None
    return Subproblems(hash_, typed)


def _store_hash_of_store(out_dir: Path) -> str | None:
    from wcopt.store import EvaluationStore
    path = out_dir / "store.sqlite"
    if not path.is_file():
        return None
    try:
        with EvaluationStore.open(path, None, read_only=True) as store:
            return store.header.campaign_hash
    except SpecError:       # an invalid store is refused where it is used, in its own words
        return None


def _store_hash_in_json(path: Path) -> str | None:
    from wcopt.files.untrusted import load_json
    if not path.is_file():
        return None
    try:
        info = load_json(path, path.name)
    except SpecError:
        return None
    if not isinstance(info, dict):
        return None         # not the shape wcopt writes: its own reader refuses it
    value = info.get("store_hash")
    if not (isinstance(value, str) and value):
        raise _Untied()     # a file of another run with its hash removed (or made a number) is not this run's
    return value


def _store_hash_of_record(out_dir: Path) -> str | None:
    return _store_hash_in_json(out_dir / RUN_FILE)


def _store_hash_of_validation(out_dir: Path) -> str | None:
    return _store_hash_in_json(out_dir / "validation.json")


def store_hash(campaign_sha: str, model_sha: str, quick: bool, kernel: str) -> str:
    """The hash that ties a store, and every file of its run folder, to what made them.

    Parameters
    ----------
    campaign_sha : str
        Hash of the canonical campaign (:func:`wcopt.spec.campaign_hash`).
    model_sha : str
        Hash of the model's files (:func:`wcopt.model.bundle_sha`).
    quick : bool
        Whether the run is ``--quick``.
    kernel : str
        Identity of the code that computes the results
        (:func:`wcopt.nonlinear.kernel_identity`).

    Returns
    -------
    str
        SHA-256, hexadecimal.
    """
    return hashlib.sha256(f"{campaign_sha}:{model_sha}:{quick}:{kernel}".encode()).hexdigest()


def _derived_store_hash(prov: dict) -> str | None:
    """The store hash that a thresholds file's provenance implies (files of before ``store_hash`` too)."""
    campaign, model = prov.get("campaign"), prov.get("model")
    if not isinstance(campaign, dict) or not isinstance(model, dict):
        return None
    campaign_sha, model_sha, quick, kernel = (campaign.get("sha256"), model.get("sha256"), campaign.get("quick"),
                                              model.get("kernel"))
    if not all(isinstance(p, str) and p for p in (campaign_sha, model_sha, kernel)) or not isinstance(quick, bool):
        return None
    return store_hash(str(campaign_sha), str(model_sha), quick, str(kernel))


class _Untied(Exception):
    """A file that names no store hash in a folder whose store does (see :func:`check_tied`)."""


def _store_hash_of_thresholds(out_dir: Path) -> str | None:
    from wcopt.files.untrusted import load_yaml
    path = out_dir / "thresholds.yaml"
    if not path.is_file():
        return None
    try:
        doc, _ = load_yaml(path, "thresholds file")
    except SpecError:
        return None
    prov = doc.get("provenance") if isinstance(doc, dict) else None
    prov = prov if isinstance(prov, dict) else {}
    given, derived = prov.get("store_hash"), _derived_store_hash(prov)
    if isinstance(given, str) and given and derived is not None and given != derived:
        raise StoreError(f"{path}: provenance.store_hash: {given[:12]} is not the hash of the campaign, model "
                        f"and kernel it records ({derived[:12]}): the file was edited")
    value = given if isinstance(given, str) and given else derived
    if value is None:
        raise _Untied()
    return value


def _store_hash_of_subproblems(out_dir: Path) -> str | None:
    if not (out_dir / SUBPROBLEMS_FILE).is_file():
        return None
    try:
        return read_subproblems(out_dir / SUBPROBLEMS_FILE).store_hash
    except SpecError:
        return None


#: The files of a run folder that carry the store hash, in the order of trust (the store first).
_TIED = (("store.sqlite", _store_hash_of_store), (RUN_FILE, _store_hash_of_record),
         ("thresholds.yaml", _store_hash_of_thresholds), (SUBPROBLEMS_FILE, _store_hash_of_subproblems),
         ("validation.json", _store_hash_of_validation))


def tied_hashes(out_dir) -> dict[str, str]:
    """The store hash each file of a run folder carries, for the files that carry one.

    Parameters
    ----------
    out_dir : path
        Output folder of ``wcopt run``.

    Returns
    -------
    dict of str to str
        ``{file name: store hash}`` over ``store.sqlite`` (its header),
        ``run.json``, ``thresholds.yaml``, ``subproblems.json`` and
        ``validation.json``; a file
        that is missing, unreadable or written before the files were tied
        is left out (its own reader says what is wrong with it).
    """
    out_dir = Path(out_dir)
    found = {}
    for name, read in _TIED:
        try:
            value = read(out_dir)
        except _Untied:
            value = _UNTIED
        if value is not None:
            found[name] = value
    return found


#: What :func:`tied_hashes` gives a file that names no store hash (a thresholds file: nor the hashes it derives from).
_UNTIED = "(none)"

#: Why a file that names no store hash is refused in a folder whose other files name one.
_UNTIED_WHY = {
    "thresholds.yaml": "provenance: names no campaign, model and kernel hash, so it cannot be shown to belong to "
                       "this run folder; remove it and `wcopt report` rebuilds it from the store (with --campaign FILE)",
    RUN_FILE: "store_hash: missing or not a string, so the file cannot be shown to belong to this run folder; "
              "remove it and rerun the campaign (`wcopt run CAMPAIGN --out` this folder resumes from the store)",
    "validation.json": "store_hash: missing or not a string, so the file cannot be shown to belong to this run "
                       "folder; remove it and `wcopt validate` writes it again",
}


def check_tied(out_dir, expected: str | None = None) -> None:
    """Refuse a run folder whose files come from different runs, in one line.

    Parameters
    ----------
    out_dir : path
        Output folder of ``wcopt run``.
    expected : str, optional
        The store hash the caller computed from the campaign (``wcopt
        validate``); every file must carry it.

    Raises
    ------
    SpecError
        Two files carry different store hashes (or one differs from
        ``expected``): names both files and says how to rebuild.
    """
    out_dir = Path(out_dir)
    found = tied_hashes(out_dir)
    if expected is not None:
        found = {"the campaign": expected, **found}
    untied = [n for n, v in found.items() if v == _UNTIED]
    if untied:
        if len(untied) == len(found):    # no file names a hash (no store, files of an older wcopt): nothing to tie to
            return
        raise StoreError(f"{out_dir / untied[0]}: {_UNTIED_WHY[untied[0]]}")
    if len(set(found.values())) <= 1:
        return
    (ref_name, ref), = list(found.items())[:1]
    other, value = next((n, v) for n, v in found.items() if v != ref)
    where = ref_name if ref_name == "the campaign" else out_dir / ref_name
    raise StoreError(f"{out_dir / other}: belongs to another run (store hash {value[:12]}, {where} has "
                    f"{ref[:12]}): the files of a run folder must come from one run; remove {other} and "
                    "`wcopt report` rebuilds it from the store (with --campaign FILE), or rerun the campaign")


def check_in_folder(thresholds_path) -> None:
    """Refuse the ``thresholds.yaml`` of a run folder that is not that run's (``gate``, ``simulate --witness``).

    A thresholds file named ``thresholds.yaml`` with a store or a
    ``run.json`` beside it is part of a run folder (a CI artefact): it must
    carry the folder's store hash (:func:`check_tied`), else a file copied
    in from another run, or edited, would be read as this run's result. A
    thresholds file anywhere else is checked by its reader only.

    Parameters
    ----------
    thresholds_path : path
        The thresholds file a command reads.

    Raises
    ------
    SpecError
        The folder's files come from different runs (one line naming both).
    """
    path = Path(thresholds_path)
    folder = path.parent
    if path.name == "thresholds.yaml" and any(os.path.lexists(folder / n) for n in ("store.sqlite", RUN_FILE)):
        check_tied(folder)
