"""The output folder: created, probed, and held by one writer at a time.

Every command that writes into an output folder (``wcopt run``, ``wcopt
validate``, ``wcopt report``, :func:`wcopt.run`) holds an exclusive
``flock`` on ``OUT/.wcopt.lock`` for as long as it writes, so a second
command on the same folder is refused in one line instead of interleaving
its files with the first's. The lock is the kernel's: it goes with the
process (a killed run never blocks the next), and the file left behind
blocks nobody. The store keeps its own lock (:mod:`wcopt.store`), taken
with the same :func:`acquire_lock`.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
from pathlib import Path

from .errors import SpecError

__all__ = ["LOCK_FILE", "NOFOLLOW", "acquire_lock", "refuse_link", "release_lock", "prepare", "writer"]

#: Name of the folder's lock file.
LOCK_FILE = ".wcopt.lock"


def _holder_pid(lock_path: Path) -> str:
    try:
        text = lock_path.read_text(encoding="ascii", errors="replace").strip()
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


def acquire_lock(lock_path: Path, subject: str) -> int:
    """Take the exclusive lock ``lock_path`` without waiting; returns its descriptor.

    Parameters
    ----------
    lock_path : Path
        The lock file (created if missing; it receives this process's pid).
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
        One line: another process holds the lock (with its pid), or the
        lock file cannot be created.
    """
    for _ in range(10):   # the file may be unlinked by a holder tidying an empty folder: retry on the new one
        try:
            fd = os.open(lock_path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC | NOFOLLOW, 0o644)
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                refuse_link(lock_path, "the lock file")
            raise SpecError(f"cannot create the lock file {lock_path} of {subject}: {exc.strerror}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise SpecError(f"{subject} is in use by another wcopt process (pid {_holder_pid(lock_path)}); "
                                "wait for it to finish or stop it, or use another output folder") from None
            raise SpecError(f"cannot lock {subject} ({lock_path}): {exc.strerror}") from None
        if _same_file(fd, lock_path):
            break
        os.close(fd)
    else:  # pragma: no cover - ten unlinks in a row
        raise SpecError(f"cannot lock {subject} ({lock_path}): the lock file keeps being replaced")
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
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        probe = out_dir / f".wcopt-write-test-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise SpecError(f"--out {out_dir}: cannot write there: {exc.strerror or exc}") from None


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
