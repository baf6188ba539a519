"""Evaluation store of a campaign: SQLite, WAL, one row per evaluation.

A campaign commits every simulation it makes as one row of its store: the
family id (one simulation serves every residual's subproblem of a family),
the point ``x``, the per-residual values of that one simulation, the noise
seed and the wall time. A killed campaign (kill -9,
at any moment) resumes by skipping the subproblems marked done and rerunning
the others with the same seeds; the objective answers every point it has
already evaluated from the store (:meth:`EvaluationStore.lookup`), so a
deterministic optimizer replays its earlier path without simulating.

Floats are stored exactly, as :meth:`float.hex` strings (NaN with its bit
pattern), so a replayed value is the one computed, bit for bit.

File layout next to the store ``<path>``:

``<path>``
    The SQLite database (WAL mode), created atomically: it is built under a
    temporary name and linked into place complete with its header.
``<path>-wal``, ``<path>-shm``
    SQLite's write-ahead log and its index, while the store is open (and
    after a crash, until the next opening replays them). Never delete them
    by hand: the last committed evaluations may live only in ``-wal``.
``<path>.lock``
    Sidecar file of the single-writer lock (``fcntl.flock``); it holds the
    writer's pid. It is left in place when the store closes: the lock is
    the kernel's, not the file's existence, so a stale file blocks nobody.

Schema version 2 names the family column ``family_id`` (version 1 called it
``subproblem_id``, though it always held family ids). A writer upgrades a
version-1 store in place when it opens it (one transaction; the rows are
not touched) and says so in :attr:`EvaluationStore.upgrade_note`; a reader
reads a version-1 store as it is.

The store must live on a local file system (SQLite's WAL needs shared
memory between processes, which network file systems do not provide).
"""

from __future__ import annotations

import datetime
import json
import math
import numbers
import os
import sqlite3
import weakref
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence
from urllib.parse import quote

from wcopt._package import __version__
from wcopt.files.codec import _decode_point, _decode_tree, _dumps, _encode_point, _encode_tree, decode_float, encode_float, point_key
from wcopt.errors import DiskError, SpecError, StoreError
from wcopt.files.outdir import acquire_lock, check_output
from wcopt.files.untrusted import printable
from wcopt.search import NewRow, SubproblemResult

__all__ = ["SCHEMA_VERSION", "StoreHeader", "EvaluationRecord", "EvaluationStore",
           "encode_float", "decode_float", "point_key"]   # the codec, re-exported

#: Version of the table layout; a store with another version is refused (version 1 is upgraded on opening).
SCHEMA_VERSION = 2

#: ``PRAGMA application_id`` of a wcopt store (ASCII "wcop").
_APPLICATION_ID = 0x77636F70

_SQLITE_MAGIC = b"SQLite format 3\x00"
_SQLITE_HEADER_BYTES = 100
_HEADER_KEYS = ("schema_version", "campaign_hash", "campaign_name", "wcopt_version", "created_utc")

_SCHEMA = """
CREATE TABLE header (
    key   TEXT PRIMARY KEY,
    value TEXT NOT NULL
) WITHOUT ROWID;
CREATE TABLE evaluations (
    id            INTEGER PRIMARY KEY,
    family_id TEXT NOT NULL,
    x_key         TEXT NOT NULL,
    values_json   TEXT NOT NULL,
    seed          TEXT NOT NULL,
    wall_time_s   REAL NOT NULL,
    extra_json    TEXT NOT NULL
);
CREATE INDEX evaluations_point ON evaluations (family_id, x_key);
CREATE TABLE done (
    subproblem_id TEXT PRIMARY KEY,
    result_json   TEXT NOT NULL
);
"""
# ``family_id TEXT`` has one space: it is what ALTER TABLE ... RENAME COLUMN makes of version 1's
# ``subproblem_id TEXT``, so an upgraded store and a new one have the same schema, byte for byte.

#: The family column of each schema version (the only difference between them).
_FAMILY_COLUMN = {1: "subproblem_id", 2: "family_id"}

#: The schema of each version this wcopt opens: version 1 is the current one before the rename.
_SCHEMAS = {2: _SCHEMA, 1: _SCHEMA.replace("family_id TEXT", "subproblem_id TEXT")
                              .replace("(family_id, x_key)", "(subproblem_id, x_key)")}
_TABLES = {"header", "evaluations", "done"}
_INSERT = ("INSERT INTO evaluations (family_id, x_key, values_json, seed, wall_time_s, extra_json)"
           " VALUES (?, ?, ?, ?, ?, ?)")


def _select(column: str) -> str:
    return f"SELECT id, {column}, x_key, values_json, seed, wall_time_s, extra_json FROM evaluations"


# --------------------------------------------------------------------------- exact floats

# --------------------------------------------------------------------------- results

@dataclass(frozen=True, slots=True)
class StoreHeader:
    """Header of a store, written once when it is created.

    Attributes
    ----------
    schema_version : int
        Table layout version (:data:`SCHEMA_VERSION`).
    campaign_hash : str
        Hash of the canonical campaign spec that owns the store.
    campaign_name : str
        Human-readable campaign name (informational only).
    wcopt_version : str
        ``wcopt.__version__`` of the process that created the store.
    created_utc : str
        Creation time, ISO 8601 in UTC.
    """

    schema_version: int
    campaign_hash: str
    campaign_name: str
    wcopt_version: str
    created_utc: str

    def to_dict(self) -> dict:
        """Return the JSON-safe form; :meth:`from_dict` restores it.

        Returns
        -------
        dict
            One key per field.
        """
        return {"schema_version": self.schema_version, "campaign_hash": self.campaign_hash,
                "campaign_name": self.campaign_name, "wcopt_version": self.wcopt_version,
                "created_utc": self.created_utc}

    @classmethod
    def from_dict(cls, d: Mapping) -> "StoreHeader":
        """Build a header from :meth:`to_dict` output.

        Parameters
        ----------
        d : mapping
            With the keys of :meth:`to_dict`.

        Returns
        -------
        StoreHeader
            The header.
        """
        return cls(int(d["schema_version"]), str(d["campaign_hash"]), str(d["campaign_name"]),
                   str(d["wcopt_version"]), str(d["created_utc"]))


@dataclass(frozen=True, slots=True)
class EvaluationRecord:
    """One committed evaluation, as read back from the store.

    The engine's rows hold a :class:`wcopt.search.Evaluation` as ``values``
    (:func:`wcopt.search.decoded` turns what is read back into one).

    Attributes
    ----------
    family_id : str
        Stable id of the family whose scenario was simulated
        (:class:`wcopt.scenarios.Family`); one simulation serves every
        residual's subproblem of the family.
    x : tuple of float, shape (n_variables,)
        The point, bit for bit as recorded.
    values : dict or list
        Results of the one simulation at ``x``, exactly as recorded: a
        dict (str keys) or list, nested as recorded, with float and int
        leaves (tuples and arrays come back as lists, like ``tolist()``;
        numpy scalars as Python floats and ints).
    seed : int
        Noise seed the simulation used.
    wall_time_s : float
        Wall time of the evaluation [s].
    extra : dict
        Free metadata as recorded (JSON; tuples come back as lists); empty
        when none was given.
    row_id : int
        Row number in the store: increasing in commit order.
    """

    family_id: str
    x: tuple
    values: Any
    seed: int
    wall_time_s: float
    extra: dict = field(default_factory=dict)
    row_id: int = 0

    def to_dict(self) -> dict:
        """Return the JSON-safe form; :meth:`from_dict` restores it exactly.

        Returns
        -------
        dict
            ``x`` and ``values`` hold :func:`encode_float` strings; the other
            fields are plain JSON types.
        """
        return {"family_id": self.family_id, "x": _encode_point(self.x),
                "values": _encode_tree(self.values), "seed": self.seed,
                "wall_time_s": self.wall_time_s, "extra": self.extra, "row_id": self.row_id}

    @classmethod
    def from_dict(cls, d: Mapping) -> "EvaluationRecord":
        """Build a record from :meth:`to_dict` output.

        Parameters
        ----------
        d : mapping
            With the keys of :meth:`to_dict`.

        Returns
        -------
        EvaluationRecord
            The record, bit for bit.
        """
        return cls(str(d["family_id"]), tuple(decode_float(s) for s in d["x"]),
                   _decode_tree(d["values"]), int(d["seed"]), float(d["wall_time_s"]),
                   dict(d.get("extra", {})), int(d.get("row_id", 0)))


# --------------------------------------------------------------------------- helpers

def _sqlite_uri(path: Path, mode: str) -> str:
    return f"file:{quote(str(path))}?mode={mode}"


def _fsync_dir(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # pragma: no cover - platform without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def _harden(conn: sqlite3.Connection) -> None:
    """Treat the file's schema as untrusted data: no extension loading, no functions from its schema.

    ``trusted_schema=OFF`` keeps SQL functions with side effects out of
    triggers, views and defaults that a store might carry; defensive mode
    (where this Python exposes it) forbids writing the schema or the file
    header through SQL. The schema itself is checked by :func:`_check_schema`.
    """
    if hasattr(conn, "enable_load_extension"):
        conn.enable_load_extension(False)
    conn.execute("PRAGMA trusted_schema=OFF")
    conn.execute("PRAGMA cell_size_check=ON")
    setconfig = getattr(conn, "setconfig", None)            # Python >= 3.12
    defensive = getattr(sqlite3, "SQLITE_DBCONFIG_DEFENSIVE", None)
    if setconfig is not None and defensive is not None:
        setconfig(defensive, True)


def _check_magic(path: Path) -> None:
    """Refuse a file that is not an SQLite database, without touching it."""
    if not path.is_file():
        raise StoreError(f"{path} is not a wcopt evaluation store (not a regular file)")
    try:
        with open(path, "rb") as f:
            head = f.read(_SQLITE_HEADER_BYTES)
    except OSError as exc:
        raise DiskError(f"cannot read evaluation store {path}: {exc.strerror}") from None
    if len(head) < _SQLITE_HEADER_BYTES or not head.startswith(_SQLITE_MAGIC):
        what = "an empty file" if not head else "not an SQLite database"
        raise StoreError(f"{path} is not a wcopt evaluation store ({what}); it was left unchanged: "
                        "point the campaign at another output folder or move the file away")


def _check_no_journal(path: Path) -> None:
    """Refuse a rollback journal next to the store: wcopt never writes one, and SQLite would play it back.

    wcopt's stores keep a write-ahead log from their creation on, so a
    non-empty ``<path>-journal`` was put there by someone else. SQLite
    treats it as a hot journal and copies its pages into the store at the
    first read (a read-only reader fails instead, with "attempt to write a
    readonly database"): refused before SQLite opens the store, both files
    left as they are.
    """
    journal = Path(f"{path}-journal")
    try:
        size = journal.lstat().st_size
    except FileNotFoundError:
        return
    except OSError as exc:
        raise DiskError(f"cannot read {journal}: {exc.strerror}") from None
    if size > 0:
        raise StoreError(f"{journal}: a rollback journal next to evaluation store {path}, which wcopt never writes "
                        "(its stores keep a write-ahead log); SQLite would copy its pages into the store, so both "
                        "were left unchanged: remove it if it does not belong there, or use another output folder")


def _check_no_orphan_log(path: Path) -> None:
    """Refuse to create a store next to a write-ahead log left without its store.

    SQLite would replay that ``-wal`` into the new store at its first
    opening: the rows of a deleted store (or of a planted log) would appear
    in a campaign that never computed them. The log is left as it is.
    """
    wal = Path(f"{path}-wal")
    try:
        size = wal.lstat().st_size
    except FileNotFoundError:
        return
    except OSError as exc:
        raise DiskError(f"cannot read {wal}: {exc.strerror}") from None
    if size > 0:
        raise StoreError(f"{wal}: a write-ahead log without its store {path.name} (the store was deleted, or the log "
                        "put there); SQLite would replay it into the new store, so nothing was created: remove "
                        f"{wal.name} and {path.name}-shm to start the campaign over, or use another output folder")


#: SQLite messages that say the environment failed (space, permissions, I/O), not the store.
_ENVIRONMENT = ("disk is full", "disk i/o error", "unable to open database file", "readonly database",
                "out of memory")

#: What to tell the user when the environment failed but the committed rows are safe.
RESUMABLE = ("the rows committed before it are intact: free space (or fix the folder's permissions) and run "
             "the same command again to resume")


def _environment_failure(exc: BaseException) -> bool:
    return isinstance(exc, sqlite3.OperationalError) and any(m in str(exc).lower() for m in _ENVIRONMENT)


def _unusable(path: Path, exc: sqlite3.Error) -> SpecError:
    """The error for an SQLite failure while opening: the environment's, or a store that is not valid."""
    if _environment_failure(exc):
        return DiskError(f"cannot open evaluation store {path} (sqlite: {exc}); the store was left unchanged "
                         f"and is not known to be damaged: {RESUMABLE}")
    return _invalid(path, f"sqlite: {exc}")


def _invalid(path: Path, why: str) -> StoreError:
    return StoreError(f"{path} is not a valid wcopt evaluation store ({why}); it was left unchanged: "
                     "use another output folder, or delete the store to start the campaign over")


def _schema_rows(conn: sqlite3.Connection) -> set[tuple]:
    """``(type, name, tbl_name, sql)`` of every schema object (tables, indexes, triggers, views)."""
    return set(conn.execute("SELECT type, name, tbl_name, sql FROM sqlite_master"))


def _expected_schema(version: int = SCHEMA_VERSION) -> frozenset[tuple]:
    """The schema objects of a store of ``version`` (:func:`_create` makes the current one), read back from an
    in-memory store built the same way."""
    if version not in _EXPECTED:
        conn = sqlite3.connect(":memory:")
        try:
            for stmt in filter(str.strip, _SCHEMAS[version].split(";")):
                conn.execute(stmt)
            _EXPECTED[version] = frozenset(_schema_rows(conn))
        finally:
            conn.close()
    return _EXPECTED[version]


_EXPECTED: dict = {}


def _check_schema(conn: sqlite3.Connection, path: Path) -> int:
    """Refuse a store whose schema is not exactly wcopt's: a trigger, view or extra index is code or a trap.

    A trigger planted in a store would run on every insert of a resumed
    campaign (rewriting rows as they are committed); a view or another
    table could shadow what wcopt reads. Only the three tables and the
    index of :data:`_SCHEMA` (or of an older version in :data:`_SCHEMAS`),
    with their exact definitions, are accepted. Returns the version whose
    schema it is.
    """
    found = _schema_rows(conn)
    for version in _SCHEMAS:
        if found == _expected_schema(version):
            return version
    expected = _expected_schema()
    ours = {(r[0], r[1]) for r in expected}
    extra = sorted(found - expected, key=lambda r: ((r[0], r[1]) in ours, r[0], r[1]))
    if extra:
        kind, name = extra[0][0], printable(extra[0][1])
        more = f" (and {len(extra) - 1} more schema objects differ)" if len(extra) > 1 else ""
        if (extra[0][0], extra[0][1]) in ours:
            raise _invalid(path, f"its {kind} {name!r} is not defined as wcopt defines it{more}")
        raise _invalid(path, f"its schema has a {kind} {name!r} that wcopt never creates{more}")
    kind, name = min(expected - found)[:2]
    raise _invalid(path, f"its schema lacks wcopt's {kind} {name!r}")


def _read_header(conn: sqlite3.Connection, path: Path) -> StoreHeader:
    """Check identity, layout and integrity; return the header (read only)."""
    try:
        app_id = conn.execute("PRAGMA application_id").fetchone()[0]
        if app_id != _APPLICATION_ID:
            raise _invalid(path, "an SQLite database of another application")
        layout = _check_schema(conn, path)
        tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if "header" not in tables:
            raise _invalid(path, "no header table")
        raw = dict(conn.execute("SELECT key, value FROM header"))
        missing = [k for k in _HEADER_KEYS if k not in raw]
        if missing:
            raise _invalid(path, f"header lacks {', '.join(missing)}")
        try:
            version = int(raw["schema_version"])
        except ValueError:
            raise _invalid(path, f"schema version {raw['schema_version']!r}") from None
        if version != layout:
            raise _invalid(path, f"schema version {version}; this wcopt {__version__} reads "
                                 f"version {SCHEMA_VERSION}")
        if not _TABLES <= tables:
            raise _invalid(path, f"missing tables {', '.join(sorted(_TABLES - tables))}")
        problems = [r[0] for r in conn.execute("PRAGMA quick_check(5)")]
        if problems != ["ok"]:
            raise _invalid(path, "corrupt: " + "; ".join(problems))
        return StoreHeader.from_dict(raw)
    except sqlite3.DatabaseError as exc:
        raise _unusable(path, exc) from None


def _upgrade(conn: sqlite3.Connection, path: Path) -> StoreHeader:
    """Upgrade an older store to :data:`SCHEMA_VERSION` in one transaction (the rows are not touched).

    Version 1 -> 2 renames the column ``subproblem_id`` of ``evaluations``
    (it holds family ids) to ``family_id``; its index follows.
    """
    try:
        conn.execute("BEGIN IMMEDIATE")
        try:
            conn.execute("ALTER TABLE evaluations RENAME COLUMN subproblem_id TO family_id")
            conn.execute("UPDATE header SET value = ? WHERE key = 'schema_version'", (str(SCHEMA_VERSION),))
        except BaseException:
            conn.execute("ROLLBACK")
            raise
        conn.execute("COMMIT")
    except sqlite3.DatabaseError as exc:
        raise _unusable(path, exc) from None
    return _read_header(conn, path)


def _create(path: Path, campaign_hash: str, campaign_name: str) -> None:
    """Build a complete store under a temporary name, then link it into place."""
    for stale in path.parent.glob(f"{path.name}.creating-*"):  # left by a killed creator (we hold the lock)
        try:
            stale.unlink()
        except OSError:  # pragma: no cover
            pass
    tmp = path.with_name(f"{path.name}.creating-{os.getpid()}")
    created = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    header = {"schema_version": str(SCHEMA_VERSION), "campaign_hash": campaign_hash,
              "campaign_name": campaign_name, "wcopt_version": __version__, "created_utc": created}
    try:
        conn = sqlite3.connect(tmp, isolation_level=None)
        try:
            conn.execute("PRAGMA journal_mode=WAL")
            conn.execute("PRAGMA synchronous=FULL")
            conn.execute(f"PRAGMA application_id={_APPLICATION_ID}")
            conn.execute("BEGIN IMMEDIATE")
            for stmt in filter(str.strip, _SCHEMA.split(";")):
                conn.execute(stmt)
            conn.executemany("INSERT INTO header (key, value) VALUES (?, ?)", header.items())
            conn.execute("COMMIT")
            busy, log, done = conn.execute("PRAGMA wal_checkpoint(TRUNCATE)").fetchone()
            if busy or log != done:      # a full disk: the pages did not reach the file
                raise sqlite3.OperationalError(f"the new store could not be written whole ({done} of {log} pages)")
        finally:
            conn.close()  # checkpoints the WAL into the file and removes it
        _check_complete(tmp)
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        try:
            os.link(tmp, path)  # never replaces a file that appeared meanwhile
        except FileExistsError:
            pass  # validated (and refused if foreign) by the caller
        except OSError:  # pragma: no cover - file system without hard links
            if not path.exists():
                os.rename(tmp, path)
        _fsync_dir(path.parent)
    except (OSError, sqlite3.Error) as exc:
        raise DiskError(f"cannot create evaluation store {path}: {exc}") from None
    finally:
        for leftover in (tmp, tmp.with_name(tmp.name + "-wal"), tmp.with_name(tmp.name + "-shm")):
            try:
                leftover.unlink()
            except FileNotFoundError:
                pass


def _check_complete(tmp: Path) -> None:
    """Raise if a newly built store is not whole (its WAL left behind, or a file that fails its check)."""
    wal = tmp.with_name(tmp.name + "-wal")
    if wal.exists() and wal.stat().st_size > 0:
        raise sqlite3.OperationalError("its write-ahead log could not be merged into it (is the disk full?)")
    conn = sqlite3.connect(f"file:{quote(str(tmp))}?mode=ro", uri=True)
    try:
        ok = conn.execute("PRAGMA quick_check").fetchone()[0] == "ok"
        rows = conn.execute("SELECT COUNT(*) FROM header").fetchone()[0]
    finally:
        conn.close()
    if not ok or rows == 0:
        raise sqlite3.OperationalError("it failed its integrity check once written (is the disk full?)")


_OPEN_STORES: "weakref.WeakSet[EvaluationStore]" = weakref.WeakSet()
_INHERITED_CONNECTIONS: list = []  # kept alive in forked children, so they are never closed there


def _after_fork_in_child() -> None:  # pragma: no cover - exercised only by forking callers
    for store in list(_OPEN_STORES):
        store._forget_after_fork()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork_in_child)


# --------------------------------------------------------------------------- the store

class EvaluationStore:
    """Durable record of every evaluation of one campaign.

    Open it with :meth:`open` (not the constructor). One process writes;
    any number of processes may read (``read_only=True``) at the same time.

    Parameters
    ----------
    path : Path
        Absolute path of the store file.
    conn : sqlite3.Connection
        Connection, validated by :meth:`open`.
    header : StoreHeader
        Header read from the store.
    read_only : bool
        Whether writes are refused.
    lock_fd : int or None
        Descriptor holding the writer lock (None for readers).

    Notes
    -----
    Contract of the store:

    - **Durability.** When :meth:`record`, :meth:`record_many` or
      :meth:`mark_done` returns, its rows are committed: SQLite has written
      them to the write-ahead log and fsynced it (``synchronous=FULL``).
      They survive kill -9 of the writer, and power loss on storage that
      honours fsync. A call that raises, or is interrupted (kill -9, an
      exception, Ctrl-C), leaves none of its rows: a transaction is all or
      nothing, and a torn log tail is discarded by SQLite's frame
      checksums at the next opening, never read as data.
    - **Exactness.** ``x`` and every float of ``values`` come back bit for
      bit (``-0.0``, subnormals, infinities and NaN with its sign and
      payload); ints of ``values`` come back as the same ints. ``extra``
      and ``mark_done`` results go through plain JSON (finite floats
      exact; NaN loses its sign).
    - **Order.** :meth:`evaluations` returns rows in commit order;
      ``row_id`` increases with it (rows are never deleted or updated).
    - **Readers.** Each read call sees every row committed before it
      started, and a consistent snapshot for its whole duration; it never
      sees part of a :meth:`record_many` batch. Readers do not block the
      writer, nor it them.
    - **Single writer.** A writer holds an exclusive ``flock`` on
      ``<path>.lock`` from :meth:`open` to :meth:`close`; a second writer is
      refused with :class:`~wcopt.errors.SpecError`. The kernel drops the
      lock when the process dies, so a killed campaign never blocks the
      next run.
    - **Identity.** A store belongs to one campaign hash; opening it with
      another is refused. Invalid files are refused and never modified.
    - **Threads and fork.** An instance is not thread-safe: use it from one
      thread. Do not use it across ``fork()``; a forked child loses access
      (its copy of the lock is closed, so it cannot keep the store locked).
      Returned objects are fresh copies: changing them does not change
      the store.

    Replay rule: several rows may exist for one ``(family_id, x)`` (a
    point evaluated twice); :meth:`lookup` answers with the first one.
    """

    def __init__(self, path: Path, conn: sqlite3.Connection, header: StoreHeader,
                 read_only: bool, lock_fd: int | None):
        self._path = path
        self._conn: sqlite3.Connection | None = conn
        self._header = header
        self._read_only = read_only
        self._lock_fd = lock_fd
        self._family = _FAMILY_COLUMN[header.schema_version]     # an older store read as it is
        self._upgraded_from = 0
        _OPEN_STORES.add(self)

    # ---------------------------------------------------------------- opening

    @classmethod
    def open(cls, path, campaign_hash: str | None, campaign_name: str = "", create: bool = True,
             read_only: bool = False) -> "EvaluationStore":
        """Open or create the store of a campaign.

        Parameters
        ----------
        path : str or path-like
            The store file, e.g. ``<output folder>/store.sqlite``. Its
            folder must exist.
        campaign_hash : str or None
            Hash of the canonical campaign spec. An existing store with
            another hash is refused. ``None`` (read-only only) accepts the
            store of any campaign, for inspection tools.
        campaign_name : str, optional
            Written to the header of a new store (informational).
        create : bool, optional
            Create the store if the file does not exist (writers only).
        read_only : bool, optional
            Open for reading only: no lock is taken, several readers and
            one writer may be open at once.

        Returns
        -------
        EvaluationStore
            The open store; close it with :meth:`close` or a ``with``
            block.

        Raises
        ------
        SpecError
            The file is not a valid store (not SQLite, not wcopt's, wrong
            schema version, corrupt: it is left unchanged), belongs to
            another campaign, does not exist and may not be created, or
            another process is writing it.

        Examples
        --------
        >>> import tempfile, pathlib
        >>> folder = tempfile.TemporaryDirectory()
        >>> path = pathlib.Path(folder.name) / "store.sqlite"
        >>> with EvaluationStore.open(path, "c0ffee" * 10, "demo") as store:
        ...     store.record("r1/cell0", [0.5, -0.0], {"sup_theta": [1.5, 2.0]}, seed=7,
        ...                  wall_time_s=0.01)
        ...     store.lookup("r1/cell0", [0.5, -0.0])
        {'sup_theta': [1.5, 2.0]}
        >>> with EvaluationStore.open(path, "c0ffee" * 10, read_only=True) as store:
        ...     store.count(), store.lookup("r1/cell0", [0.5, 0.0]) is None
        (1, True)
        >>> folder.cleanup()
        """
        path = Path(os.fspath(path)).absolute()
        if campaign_hash is None:
            if not read_only:
                raise ValueError("campaign_hash is required to open a store for writing")
        elif not isinstance(campaign_hash, str) or not campaign_hash:
            raise ValueError(f"campaign_hash must be a non-empty str, got {campaign_hash!r}")
        if not isinstance(campaign_name, str):
            raise ValueError(f"campaign_name must be a str, got {campaign_name!r}")
        for suffix in ("", "-wal", "-shm", "-journal", ".lock"):    # SQLite would write through any of them
            check_output(Path(f"{path}{suffix}"), "a file of the store")   # a link, a hard link, a FIFO...
        _check_no_journal(path)
        if read_only:
            return cls._open_reader(path, campaign_hash)
        assert campaign_hash is not None                 # refused above when writing
        return cls._open_writer(path, campaign_hash, campaign_name, create)

    @classmethod
    def _open_reader(cls, path: Path, campaign_hash: str | None) -> "EvaluationStore":
        if not path.exists():
            raise StoreError(f"no evaluation store at {path}")
        _check_magic(path)
        conn = cls._connect(path, "ro")
        try:
            header = cls._check(conn, path, campaign_hash)
        except BaseException:
            conn.close()
            raise
        return cls(path, conn, header, True, None)

    @classmethod
    def _open_writer(cls, path: Path, campaign_hash: str, campaign_name: str,
                     create: bool) -> "EvaluationStore":
        if not path.parent.is_dir():
            raise StoreError(f"cannot open evaluation store {path}: folder {path.parent} does not exist")
        if path.exists():
            _check_magic(path)  # before creating a lock file next to a foreign file
        elif not create:
            raise StoreError(f"no evaluation store at {path}")
        lock_fd = acquire_lock(path.with_name(path.name + ".lock"), f"store {path}")
        conn = None
        try:
            if not path.exists():
                _check_no_orphan_log(path)
                _create(path, campaign_hash, campaign_name)
            _check_magic(path)
            cls._check_read_only(path, campaign_hash)    # a refused store's -wal is never merged into it
            conn = cls._connect(path, "rw")
            header = cls._check(conn, path, campaign_hash)
            try:
                conn.execute("PRAGMA journal_mode=WAL")  # persistent; a no-op on our stores
            except sqlite3.DatabaseError as exc:
                raise (DiskError if _environment_failure(exc) else StoreError)(
                    f"cannot open evaluation store {path} for writing: {exc}") from None
            older = header.schema_version
            if older != SCHEMA_VERSION:
                header = _upgrade(conn, path)
        except BaseException:
            if conn is not None:
                conn.close()
            os.close(lock_fd)
            raise
        store = cls(path, conn, header, False, lock_fd)
        store._upgraded_from = 0 if older == SCHEMA_VERSION else older
        return store

    @classmethod
    def _check_read_only(cls, path: Path, campaign_hash: str) -> None:
        """Check the store through a read-only connection, before a writer's connection opens it.

        Closing the last read-write connection merges ``-wal`` into the
        store; a read-only one never writes. So a store refused here (a
        schema change planted in its ``-wal``, another campaign's) is left
        byte for byte as it was.
        """
        conn = cls._connect(path, "ro")
        try:
            cls._check(conn, path, campaign_hash)
        finally:
            conn.close()

    @staticmethod
    def _connect(path: Path, mode: str) -> sqlite3.Connection:
        try:
            conn = sqlite3.connect(_sqlite_uri(path, mode), uri=True, isolation_level=None,
                                   check_same_thread=True)
            _harden(conn)
            conn.execute("PRAGMA busy_timeout=10000")
            conn.execute("PRAGMA synchronous=FULL")  # per connection: fsync the WAL at every commit
            return conn
        except sqlite3.DatabaseError as exc:
            raise _unusable(path, exc) from None

    @staticmethod
    def _check(conn: sqlite3.Connection, path: Path, campaign_hash: str | None) -> StoreHeader:
        header = _read_header(conn, path)
        if campaign_hash is not None and header.campaign_hash != campaign_hash:
            raise StoreError(
                f"evaluation store {path} belongs to another campaign (store hash "
                f"{header.campaign_hash[:12]}, this campaign {campaign_hash[:12]}; the hash covers the "
                "campaign, the model file and the files it imports, --quick, and the kernel that computes "
                "the results: its engine, lane width, elementary functions and CPU): use another "
                "output folder, or delete the store to start this campaign over")
        return header

    # ---------------------------------------------------------------- properties

    @property
    def path(self) -> Path:
        """Path of the store file."""
        return self._path

    @property
    def header(self) -> StoreHeader:
        """Header written when the store was created."""
        return self._header

    @property
    def campaign_hash(self) -> str:
        """Hash of the campaign that owns the store."""
        return self._header.campaign_hash

    @property
    def upgrade_note(self) -> str:
        """One line saying that this opening upgraded the store's schema (empty if it did not)."""
        if not self._upgraded_from:
            return ""
        return (f"{self._path}: store schema upgraded from version {self._upgraded_from} to {SCHEMA_VERSION} "
                "(column subproblem_id renamed family_id, rows unchanged); an older wcopt no longer opens it")

    @property
    def read_only(self) -> bool:
        """Whether the store was opened for reading only."""
        return self._read_only

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called."""
        return self._conn is None

    def __repr__(self) -> str:
        state = "closed" if self.closed else ("read-only" if self._read_only else "writer")
        return f"<EvaluationStore {str(self._path)!r} campaign {self.campaign_hash[:12]} {state}>"

    # ---------------------------------------------------------------- writing

    def record(self, family_id: str, x: Sequence[float], values, seed: int, wall_time_s: float,
               extra: Mapping | None = None) -> None:
        """Commit one evaluation (one transaction, fsynced on return).

        Parameters
        ----------
        family_id : str
            Stable id of the family (or any other key of the points).
        x : sequence of float, shape (n_variables,)
            The point, stored bit for bit (may be empty).
        values : mapping or sequence, or an object with ``to_dict()``
            Results of the one simulation at ``x`` (for example a
            :class:`wcopt.search.Evaluation`, stored as its ``to_dict()``):
            floats and ints, or
            str-keyed mappings and sequences (or arrays) of them, nested.
            Stored bit for bit, NaN and infinities included; ints stay
            ints.
        seed : int
            Noise seed of the simulation (any size, not bool).
        wall_time_s : float
            Wall time of the evaluation [s], finite and >= 0.
        extra : mapping, optional
            JSON-serializable metadata (optimizer, iteration, ...).

        Raises
        ------
        TypeError, ValueError
            An argument has the wrong type or value; nothing is written.
        SpecError
            SQLite failed (disk full, I/O error); nothing is written.
        """
        self._write([_encode_row(family_id, x, values, seed, wall_time_s, extra)])

    def record_many(self, rows: Iterable) -> None:
        """Commit a batch of evaluations in one transaction: all or none.

        Parameters
        ----------
        rows : iterable
            Each row is a :class:`wcopt.search.NewRow`, an
            :class:`EvaluationRecord` (its ``row_id`` is ignored), a mapping
            with the parameter names of :meth:`record` (``extra`` optional)
            or a tuple in its argument order.

        Raises
        ------
        TypeError, ValueError
            A row is malformed; nothing is written.
        SpecError
            SQLite failed; nothing is written.
        """
        encoded = []
        for i, row in enumerate(rows):
            try:
                if isinstance(row, (EvaluationRecord, NewRow)):
                    encoded.append(_encode_row(row.family_id, row.x, row.values, row.seed,
                                               row.wall_time_s, getattr(row, "extra", None)))
                elif isinstance(row, Mapping):
                    encoded.append(_encode_row(**row))
                else:
                    encoded.append(_encode_row(*row))
            except (TypeError, ValueError) as exc:
                raise type(exc)(f"row {i}: {exc}") from None
        if encoded:
            self._write(encoded)

    def mark_done(self, subproblem_id: str, result: SubproblemResult) -> None:
        """Mark a subproblem finished, with its result (committed on return).

        Idempotent: marking it again with an equal result does nothing.

        Parameters
        ----------
        subproblem_id : str
            Stable id of the subproblem.
        result : SubproblemResult
            Its result, stored as its ``to_dict()`` (JSON).

        Raises
        ------
        TypeError
            ``result`` is not a :class:`~wcopt.search.SubproblemResult`.
        ValueError
            The subproblem is already done with a different result (the
            first one is kept).
        SpecError
            SQLite failed; nothing is written.
        """
        _check_id(subproblem_id, "subproblem_id")
        if not isinstance(result, SubproblemResult):
            raise TypeError(f"result must be a SubproblemResult, got {type(result).__name__}")
        text = json.dumps(result.to_dict(), sort_keys=True, separators=(",", ":"))
        conn = self._writable()

        def write() -> None:
            old = conn.execute("SELECT result_json FROM done WHERE subproblem_id = ?",
                               (subproblem_id,)).fetchone()
            if old is None:
                conn.execute("INSERT INTO done (subproblem_id, result_json) VALUES (?, ?)",
                             (subproblem_id, text))
            elif old[0] != text:
                raise ValueError(f"subproblem {subproblem_id} is already done with another result "
                                 f"(stored {old[0][:80]}..., new {text[:80]}...)")

        self._transaction(write)

    def _write(self, rows: list[tuple]) -> None:
        conn = self._writable()
        self._transaction(lambda: conn.executemany(_INSERT, rows))

    def _transaction(self, body) -> None:
        conn = self._writable()
        try:
            conn.execute("BEGIN IMMEDIATE")
            try:
                body()
            except BaseException:
                if conn.in_transaction:
                    conn.execute("ROLLBACK")
                raise
            conn.execute("COMMIT")
        except sqlite3.DatabaseError as exc:
            if conn.in_transaction:
                try:
                    conn.execute("ROLLBACK")
                except sqlite3.Error:  # pragma: no cover
                    pass
            tail = f"; {RESUMABLE}" if _environment_failure(exc) else ""
            raise (DiskError if tail else StoreError)(f"evaluation store {self._path}: write failed, nothing committed "
                            f"({exc}){tail}") from None

    # ---------------------------------------------------------------- reading

    def lookup(self, family_id: str, x: Sequence[float], seed: int | None = None):
        """Committed values at exactly this point, or None.

        Parameters
        ----------
        family_id : str
            Stable id of the family.
        x : sequence of float, shape (n_variables,)
            The point; it matches only a bit-identical recorded point.
        seed : int, optional
            If given, match only an evaluation made with this seed.

        Returns
        -------
        dict or list or None
            The ``values`` of the first matching evaluation, exactly as
            recorded (see :class:`EvaluationRecord`), or None.
        """
        _check_id(family_id)
        sql = f"SELECT values_json FROM evaluations WHERE {self._family} = ? AND x_key = ?"
        args: tuple = (family_id, point_key(x))
        if seed is not None:
            sql += " AND seed = ?"
            args += (_seed_text(seed),)
        row = self._query(sql + " ORDER BY id LIMIT 1", args)
        if not row:
            return None
        try:
            return _decode_tree(json.loads(row[0][0]))
        except (ValueError, TypeError, RecursionError) as exc:
            raise StoreError(f"evaluation store {self._path} is corrupt (values of {family_id}: "
                            f"{exc})") from None

    def evaluations(self, family_id: str | None = None) -> list[EvaluationRecord]:
        """Every committed evaluation, in commit order.

        Parameters
        ----------
        family_id : str, optional
            Only those of this family.

        Returns
        -------
        list of EvaluationRecord
            One consistent snapshot (see the class contract).
        """
        if family_id is None:
            rows = self._query(_select(self._family) + " ORDER BY id", ())
        else:
            _check_id(family_id)
            rows = self._query(_select(self._family) + f" WHERE {self._family} = ? ORDER BY id", (family_id,))
        return [self._decode_row(r) for r in rows]

    def count(self, family_id: str | None = None) -> int:
        """Number of committed evaluations.

        Parameters
        ----------
        family_id : str, optional
            Count only those of this family.

        Returns
        -------
        int
            Number of rows.
        """
        if family_id is None:
            return self._query("SELECT count(*) FROM evaluations", ())[0][0]
        _check_id(family_id)
        return self._query(f"SELECT count(*) FROM evaluations WHERE {self._family} = ?", (family_id,))[0][0]

    def done(self) -> dict[str, SubproblemResult]:
        """Finished subproblems and their results, in the order marked.

        Returns
        -------
        dict of str to SubproblemResult
            ``{subproblem_id: result}``, results as given to
            :meth:`mark_done` (through JSON: finite floats exact).

        Raises
        ------
        SpecError
            The done table is corrupt, or holds a result that is not a
            :class:`~wcopt.search.SubproblemResult`'s (a hand-edited store).
        """
        rows = self._query("SELECT subproblem_id, result_json FROM done ORDER BY rowid", ())
        try:
            texts = {sid: json.loads(text) for sid, text in rows}
        except (ValueError, TypeError, RecursionError) as exc:   # a nesting too deep for the parser, a blob
            raise StoreError(f"evaluation store {self._path} is corrupt (done table: {exc})") from None
        return {sid: self._result(sid, d) for sid, d in texts.items()}

    def _result(self, sid: str, d) -> SubproblemResult:
        """One decoded result of the done table, or one SpecError line saying it is malformed."""
        try:
            return SubproblemResult.from_dict(d)
        except (KeyError, TypeError, ValueError, IndexError, AttributeError, OverflowError):
            raise StoreError(f"{self._path}: the result of finished subproblem {sid!r} is malformed: the store "
                            "was not written by a wcopt run") from None

    def _decode_row(self, r: tuple) -> EvaluationRecord:
        row_id, sid, x_key, values_json, seed, wall, extra_json = r
        try:
            return EvaluationRecord(sid, _decode_point(x_key), _decode_tree(json.loads(values_json)),
                                    int(seed), float(wall), json.loads(extra_json), int(row_id))
        except (ValueError, TypeError, OverflowError, RecursionError) as exc:   # RecursionError: nested too deep
            raise StoreError(f"evaluation store {self._path} is corrupt (row {row_id}: {exc})") from None

    def _query(self, sql: str, args: tuple) -> list[tuple]:
        conn = self._open_conn()
        try:
            return conn.execute(sql, args).fetchall()
        except sqlite3.DatabaseError as exc:
            raise (DiskError if _environment_failure(exc) else StoreError)(f"evaluation store {self._path}: read failed ({exc})") from None

    # ---------------------------------------------------------------- closing

    def _open_conn(self) -> sqlite3.Connection:
        if self._conn is None:
            raise ValueError(f"evaluation store {self._path} is closed")
        return self._conn

    def _writable(self) -> sqlite3.Connection:
        conn = self._open_conn()
        if self._read_only:
            raise ValueError(f"evaluation store {self._path} is open read-only")
        return conn

    def close(self) -> None:
        """Close the store and release the writer lock (idempotent)."""
        conn, self._conn = self._conn, None
        try:
            if conn is not None:
                conn.close()
        finally:
            fd, self._lock_fd = self._lock_fd, None
            if fd is not None:
                os.close(fd)
            _OPEN_STORES.discard(self)

    def _forget_after_fork(self) -> None:  # pragma: no cover - runs in forked children
        """In a forked child: drop the inherited lock copy and connection."""
        fd, self._lock_fd = self._lock_fd, None
        if fd is not None:
            try:
                os.close(fd)  # the parent's copy keeps the lock
            except OSError:
                pass
        if self._conn is not None:  # never close (checkpoint) the parent's connection from the child
            _INHERITED_CONNECTIONS.append(self._conn)
        self._conn = None

    def __enter__(self) -> "EvaluationStore":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


# --------------------------------------------------------------------------- row encoding

def _check_id(key: str, name: str = "family_id") -> None:
    if not isinstance(key, str) or not key:
        raise ValueError(f"{name} must be a non-empty str, got {key!r}")


def _seed_text(seed: int) -> str:
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral):
        raise TypeError(f"seed must be an int, got {type(seed).__name__} {seed!r}")
    return str(int(seed))


def _encode_row(family_id: str, x: Sequence[float], values, seed: int, wall_time_s: float,
                extra: Mapping | None = None) -> tuple:
    _check_id(family_id)
    x_key = point_key(x)
    if hasattr(values, "to_dict"):       # a typed row (wcopt.search.Evaluation): stored as its dict
        values = values.to_dict()
    if isinstance(values, (str, bytes)):
        raise TypeError("values must be a mapping or a sequence of floats, got a string")
    values_json = _dumps(_encode_tree(values))
    if isinstance(wall_time_s, bool) or not isinstance(wall_time_s, numbers.Real):
        raise TypeError(f"wall_time_s must be a float, got {wall_time_s!r}")
    wall = float(wall_time_s)
    if not (math.isfinite(wall) and wall >= 0.0):
        raise ValueError(f"wall_time_s must be finite and >= 0, got {wall!r}")
    if extra is None:
        extra = {}
    if not isinstance(extra, Mapping):
        raise TypeError(f"extra must be a mapping or None, got {type(extra).__name__}")
    try:
        extra_json = _dumps(dict(extra))
    except (TypeError, ValueError) as exc:
        raise TypeError(f"extra is not JSON-serializable: {exc}") from None
    return (family_id, x_key, values_json, _seed_text(seed), wall, extra_json)
