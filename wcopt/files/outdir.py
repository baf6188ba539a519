"""The output folder: created, probed, and held by one writer at a time.

Every command that writes into an output folder (``wcopt run``, ``wcopt
validate``, ``wcopt report``, :func:`wcopt.run`) holds an exclusive
``flock`` on ``OUT/.wcopt.lock`` for as long as it writes, so a second
command on the same folder is refused in one line instead of interleaving
its files with the first's. The lock is the kernel's: it goes with the
process (a killed run never blocks the next), and the file left behind
blocks nobody. The store keeps its own lock (:mod:`wcopt.store`), taken
with the same :func:`acquire_lock`.

No write goes through a link. Every file wcopt writes in place (a lock
file, ``run.log``) is opened with :func:`open_output`, and every file it
replaces whole (:func:`wcopt.export.write_bytes_atomic`) is checked with
:func:`check_output` first: what is at the path must be missing or a
regular file with one link (``st_nlink == 1``). A symbolic link, a hard
link (a file with another name, possibly outside the folder), a FIFO, a
device, a socket or a folder is refused in one line naming the path, never
written through, replaced or waited on.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import stat
import tempfile
from pathlib import Path

from wcopt.errors import DiskError, SpecError, StoreError

__all__ = ["LOCK_FILE", "NOFOLLOW", "write_text_atomic", "write_bytes_atomic", "acquire_lock", "check_output", "open_output", "refuse_link", "release_lock",
           "prepare", "writer"]

#: Name of the folder's lock file.
LOCK_FILE = ".wcopt.lock"


def _holder_pid(fd: int) -> str:
    """The pid the holder wrote into the lock file open as ``fd`` ("unknown" if none)."""
    try:
        text = os.pread(fd, 32, 0).decode("ascii", errors="replace").strip()
    except OSError:
        return "unknown"
    return text if text.isdigit() else "unknown"


def _same_file(fd: int, path: Path) -> bool:
    try:
        a, b = os.fstat(fd), os.stat(path)
    except OSError:
        return False
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


#: ``os.open`` flag that refuses a symbolic link as the last component (0 where the OS has none).
NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)


def refuse_link(path: Path, what: str) -> None:
    """One SpecError line if ``path`` is a symbolic link: writing through it would write outside the folder.

    Parameters
    ----------
    path : Path
        A file wcopt writes (or opens for writing) in an output folder.
    what : str
        What the file is, for the message ("the store").
    """
    if Path(path).is_symlink():
        raise SpecError(f"{path}: {what} is a symbolic link; wcopt writes only inside the output folder, "
                        "never through a link (remove it)")


def _not_own_file(st: os.stat_result) -> str | None:
    """Why a file of status ``st`` is not one wcopt may write (None: a regular file with one link)."""
    mode = st.st_mode
    kinds = ((stat.S_ISLNK, "a symbolic link"), (stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO"),
             (stat.S_ISCHR, "a device"), (stat.S_ISBLK, "a device"), (stat.S_ISSOCK, "a socket"))
    for test, kind in kinds:
        if test(mode):
            return f"is {kind}, not a regular file"
    if not stat.S_ISREG(mode):     # pragma: no cover - a door, a whiteout...
        return "is not a regular file"
    if st.st_nlink > 1:
        return f"is a hard link (one file with {st.st_nlink} names, maybe outside the folder)"
    return None


def _label(path, what: str) -> str:
    return f"{path} ({what})" if what else f"{path}"


def _refuse(path, what: str, reason: str) -> SpecError:
    return SpecError(f"{_label(path, what)}: {reason}; wcopt writes only a regular file with one link there, "
                     "never through or over a link, a FIFO or a device (give another name, or remove it if it "
                     "does not belong there)")


def check_output(path, what: str = "") -> None:
    """Refuse a path that is not missing or a file with one link.

    For a file that is replaced whole (written beside it, then renamed
    over it): one line if something is at ``path`` and it is not a regular
    file with one link. The rename itself would write through nothing: over
    a symbolic link it replaces the link, over a hard link it leaves the
    file of the other name as it was. Both are refused all the same, like a
    FIFO, a device or a folder: what is at an output path is either wcopt's
    own file or a mistake to report, never something to replace silently
    (a user's link, ``/dev/stdout``), and a folder keeps one rule for the
    files replaced and the files written in place (:func:`open_output`).
    A link swapped in after the check is still only renamed over.

    Parameters
    ----------
    path : path
        The file about to be written.
    what : str
        What it is, for the message ("--out"); may be empty.

    Raises
    ------
    SpecError
        One line naming the path and what it is (a symbolic link, a hard
        link, a FIFO, a device, a socket, a folder).
    """
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    except OSError as exc:
        raise DiskError(f"{_label(path, what)}: cannot examine it: {exc.strerror or exc}") from None
    reason = _not_own_file(st)
    if reason is not None:
        raise _refuse(path, what, reason)


def open_output(path, flags: int, what: str, mode: int = 0o666) -> int:
    """Open a file written in place, checked on its descriptor.

    The open never follows a symbolic link (``O_NOFOLLOW``) and never waits
    (``O_NONBLOCK``: a FIFO with no reader is refused, not waited on), and
    the descriptor is close-on-exec. The file it opened is then checked with
    ``fstat``, so nothing can be swapped in between the check and the
    write: it must be a regular file with one link, else it is closed,
    untouched, and refused. ``O_NONBLOCK`` is cleared again for the caller.

    Parameters
    ----------
    path : path
        The file (created if ``flags`` has ``O_CREAT``).
    flags : int
        ``os.open`` flags (``O_WRONLY | O_APPEND | O_CREAT``, ...).
    what : str
        What it is, for the message ("the run log").
    mode : int
        Permission bits of a new file.

    Returns
    -------
    int
        The descriptor.

    Raises
    ------
    SpecError
        One line naming the path: a symbolic link, a hard link, a FIFO, a
        device, a socket or a folder there, or the file cannot be opened.
    """
    try:
        fd = os.open(path, flags | os.O_CLOEXEC | NOFOLLOW | os.O_NONBLOCK, mode)
    except OSError as exc:
        check_output(path, what)           # ELOOP, ENXIO, EISDIR...: say what is there
        raise DiskError(f"{_label(path, what)}: cannot open it: {exc.strerror or exc}") from None
    try:
        reason = _not_own_file(os.fstat(fd))
        if reason is None:
            fcntl.fcntl(fd, fcntl.F_SETFL, fcntl.fcntl(fd, fcntl.F_GETFL) & ~os.O_NONBLOCK)
    except OSError as exc:
        os.close(fd)
        raise DiskError(f"{_label(path, what)}: cannot open it: {exc.strerror or exc}") from None
    if reason is not None:
        os.close(fd)
        raise _refuse(path, what, reason)
    return fd


def acquire_lock(lock_path: Path, subject: str) -> int:
    """Take the exclusive lock ``lock_path`` without waiting; returns its descriptor.

    Parameters
    ----------
    lock_path : Path
        The lock file (created if missing; it receives this process's pid).
        It must be a regular file with one link (:func:`open_output`,
        checked before anything is locked or written).
    subject : str
        What the lock protects, for the messages ("store out/store.sqlite").

    Returns
    -------
    int
        The descriptor that holds the lock (close-on-exec, so workers
        started by this process never inherit it).

    Raises
    ------
    SpecError
        One line: another process holds the lock (with its pid), the
        lock file cannot be created, or it is not a regular file with one
        link (a symbolic or hard link, a FIFO, a device, a folder).
    """
    for _ in range(10):   # the file may be unlinked by a holder tidying an empty folder: retry on the new one
        fd = open_output(lock_path, os.O_RDWR | os.O_CREAT, f"the lock file of {subject}", 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = _holder_pid(fd)
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise StoreError(f"{subject} is in use by another wcopt process (pid {holder}); "
                                "wait for it to finish or stop it, or use another output folder") from None
            raise DiskError(f"cannot lock {subject} ({lock_path}): {exc.strerror}") from None
        if _same_file(fd, lock_path):
            break
        os.close(fd)
    else:  # pragma: no cover - ten unlinks in a row
        raise StoreError(f"cannot lock {subject} ({lock_path}): the lock file keeps being replaced")
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
    except OSError:  # the pid is informational only
        pass
    return fd


def release_lock(fd: int) -> None:
    """Release a lock taken by :func:`acquire_lock` (closing its descriptor)."""
    try:
        os.close(fd)
    except OSError:  # pragma: no cover - already closed
        pass


def prepare(out_dir: Path) -> None:
    """Create the output folder and check it can be written, or raise one SpecError line.

    Parameters
    ----------
    out_dir : Path
        The folder (created with its parents).

    Raises
    ------
    SpecError
        A file of that name, a read-only or missing parent, no permission,
        a full disk.
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise SpecError(f"--out {out_dir}: exists and is not a folder")
    if out_dir.is_symlink() and not out_dir.exists():     # a link the user named may lead to a folder, not nowhere
        raise SpecError(f"--out {out_dir}: a symbolic link to {os.readlink(out_dir)}, which does not exist; "
                        "wcopt does not create a folder through a link: make that folder, or give another --out")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".wcopt-write-test-", dir=out_dir)   # O_EXCL: a new file, no link
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise DiskError(f"--out {out_dir}: cannot write there: {exc.strerror or exc}") from None


@contextlib.contextmanager
def writer(out_dir, create: bool = True):
    """Hold ``out_dir`` as its one writer for the ``with`` block.

    Parameters
    ----------
    out_dir : path
        The output folder.
    create : bool
        Create it if missing (``wcopt run``); otherwise it must exist. A
        folder created here and left with nothing in it (a run refused
        before its first write) is removed again.

    Raises
    ------
    SpecError
        The folder is missing (``create=False``), cannot be written, or is
        held by another process.
    """
    out_dir = Path(out_dir)
    if not create and not out_dir.is_dir():
        raise SpecError(f"{out_dir}: no such output folder")
    made = _missing_parents(out_dir)      # the folders this call creates, deepest first
    prepare(out_dir)
    lock_path = out_dir / LOCK_FILE
    fd = acquire_lock(lock_path, f"output folder {out_dir}")
    try:
        yield out_dir
    finally:
        if made:   # refused before writing anything: leave no trace (unlinked while still locked)
            with contextlib.suppress(OSError):
                if [p.name for p in out_dir.iterdir()] == [LOCK_FILE]:
                    lock_path.unlink()
                    for folder in made:          # out/NAME, then out/ if this call made it too
                        folder.rmdir()
        release_lock(fd)


def _missing_parents(path: Path) -> list[Path]:
    """``path`` and its ancestors that do not exist yet, deepest first."""
    missing = []
    while not path.exists() and path != path.parent:
        missing.append(path)
        path = path.parent
    return missing


def write_text_atomic(path, text: str) -> Path:
    """Write a whole UTF-8 text file or nothing (:func:`write_bytes_atomic`); returns its path."""
    return write_bytes_atomic(path, text.encode("utf-8"))


def write_bytes_atomic(path, data: bytes) -> Path:
    """Write a whole file or nothing: a temporary file beside it, fsync, then a rename.

    A full disk or a read-only folder is one :class:`SpecError` line, and
    the file that was there before is left as it was (never truncated).

    What is at ``path`` must be missing or a regular file with one link
    (:func:`wcopt.outdir.check_output`): a symbolic link, a hard link, a
    FIFO, a device or a folder is refused in one line and left as it is,
    never written through nor renamed over. A link planted at the temporary
    name is removed, not followed, and the temporary file is created
    exclusively (``O_EXCL | O_NOFOLLOW``).
    """
    path = Path(path)
    check_output(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        if tmp.is_symlink() or tmp.exists():     # a stale one, or a link planted there: gone, not followed
            tmp.unlink()
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC | NOFOLLOW, 0o666)
        with open(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise DiskError(f"{path}: cannot write: {exc.strerror or exc} (the previous file, if any, is intact)") from None
    return path
