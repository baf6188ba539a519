"""The fence around a model's own code: its output, working directory, threads, signals and time limit.

Every call into a model file (its import, its ``build`` function, the
functions a model gives the engine) runs inside :func:`fence` or
:func:`_guarded`: what the code prints goes to standard error, the working
directory and environment are put back, a time limit
(``WCOPT_MODEL_TIMEOUT``) ends code that hangs, and threads or exit
handlers it leaves behind are found (:func:`lingering_threads`,
:func:`model_exit_handlers`).
"""

from __future__ import annotations

import atexit
import contextlib
import io
import os
import signal
import sys
import threading

from wcopt.errors import ModelError

__all__ = ["MODEL_TIMEOUT_S", "fence", "lingering_threads", "model_exit_handlers"]


MODEL_TIMEOUT_S = 120.0

#: Signals whose handlers wcopt sets besides its time limit (Ctrl-C and kills): put back after a model's code.
_OWN_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))


def _grace_s(limit: float) -> float:
    """How long past its time limit a model's code may go on before wcopt ends the process [s].

    The time limit first raises an exception in the model's code; only a
    model that catches it, or ignores SIGALRM, reaches the hard deadline,
    ``limit + _grace_s(limit)``: 10 % of the limit, at least 1 s, at most 10 s.
    """
    return min(10.0, max(1.0, 0.1 * limit))


class _Fence:
    """What the outermost :func:`fence` saved: standard output and error, the working directory, the threads."""

    lock = threading.Lock()
    depth = 0
    stdout_fd: int | None = None     # a duplicate of descriptor 1 (restored after) and of 2 (the hard deadline's)
    stderr_fd: int | None = None
    cwd_fd: int | None = None
    threads: frozenset = frozenset()
    left: list = []                  # non-daemon threads that a model's code started and left running
    pid: int = 0                     # the process that entered: a child the model's os.fork() made never leaves
    environ: dict = {}               # wcopt's own variables (WCOPT_*, NUMBA_CACHE_DIR), put back after
    exit_handlers: int = 0           # atexit handlers before the model's code ran
    added_exit_handlers = False      # whether a model's code registered atexit handlers
    deadline_file: str | None = None  # where a worker's hard deadline leaves its line, for the driver to tell


def _own_environ() -> dict:
    """The environment variables that steer wcopt (``WCOPT_*``, ``NUMBA_CACHE_DIR``), which model code must not change."""
    return {k: v for k, v in os.environ.items() if k.startswith("WCOPT_") or k == "NUMBA_CACHE_DIR"}


def _restore_environ(saved: dict) -> None:
    """Put back the variables of :func:`_own_environ` as they were in ``saved``."""
    for key in set(_own_environ()) - set(saved):
        os.environ.pop(key, None)
    for key, value in saved.items():
        if os.environ.get(key) != value:
            os.environ[key] = value


def _exit_handler_count() -> int:
    """How many atexit handlers are registered (0 where Python does not say)."""
    count = getattr(atexit, "_ncallbacks", None)
    return count() if callable(count) else 0


_LIBC: list = []


def _flush_stdout() -> None:
    """Flush Python's and C's buffered standard output, so that it goes where descriptor 1 points now."""
    for stream in {id(s): s for s in (sys.stdout, sys.__stdout__, sys.stderr) if s is not None}.values():
        with contextlib.suppress(Exception):
            stream.flush()
    with contextlib.suppress(Exception):     # printf() of a C library keeps its own buffer
        if not _LIBC:
            import ctypes
            _LIBC.append(ctypes.CDLL(None))
        _LIBC[0].fflush(None)


def _dup(fd: int) -> int | None:
    """A duplicate of ``fd`` (not inherited), or None if it is not open."""
    try:
        return os.dup(fd)
    except OSError:
        return None


def _enter_fence() -> None:
    with _Fence.lock:
        _Fence.depth += 1
        if _Fence.depth > 1:
            return
        _flush_stdout()
        _Fence.stdout_fd, _Fence.stderr_fd = _dup(1), _dup(2)
        if _Fence.stdout_fd is not None and _Fence.stderr_fd is not None:
            os.dup2(_Fence.stderr_fd, 1)     # what model code writes to descriptor 1 goes to standard error
        try:
            _Fence.cwd_fd = os.open(".", os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
        except OSError:     # a working directory gone or unreadable: nothing to come back to
            _Fence.cwd_fd = None
        _Fence.threads = frozenset(threading.enumerate())
        _Fence.pid, _Fence.environ, _Fence.exit_handlers = os.getpid(), _own_environ(), _exit_handler_count()


def _leave_fence() -> None:
    if os.getpid() != _Fence.pid:    # a child of the model's os.fork(): it must not go on as a second wcopt
        os._exit(0)
    with _Fence.lock:
        _Fence.depth -= 1
        if _Fence.cwd_fd is not None:
            with contextlib.suppress(OSError):
                os.fchdir(_Fence.cwd_fd)
        if _Fence.depth > 0:
            return
        _flush_stdout()
        if _Fence.stdout_fd is not None and _Fence.stderr_fd is not None:
            with contextlib.suppress(OSError):     # what the model closed or moved is put back
                os.dup2(_Fence.stdout_fd, 1)
                os.dup2(_Fence.stderr_fd, 2)
        for fd in (_Fence.stdout_fd, _Fence.stderr_fd, _Fence.cwd_fd):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        _Fence.stdout_fd = _Fence.stderr_fd = _Fence.cwd_fd = None
        _restore_environ(_Fence.environ)
        _Fence.added_exit_handlers |= _exit_handler_count() > _Fence.exit_handlers
        _Fence.left += [t for t in threading.enumerate()
                        if t not in _Fence.threads and not t.daemon and t.is_alive()]
        _Fence.threads = frozenset()


@contextlib.contextmanager
def fence():
    """Run a model's own code with wcopt's descriptors and working directory kept from it.

    While the block runs, descriptor 1 points to standard error, so that a
    model's ``os.write(1, ...)`` or C library cannot write into ``--json``;
    when the (outermost) block ends, buffered output is flushed and
    descriptor 1 is put back. The working directory is put back when any
    block ends, so that a model's ``os.chdir()`` cannot move the store, the
    log or the outputs. Non-daemon threads that the model's code started and
    left running are noted (:func:`lingering_threads`), and so are atexit
    handlers it registered (:func:`model_exit_handlers`). wcopt's own
    variables (``WCOPT_*``, ``NUMBA_CACHE_DIR``) are put back, and a child
    that the model's ``os.fork()`` made ends where it would leave the block.
    Blocks nest, and may run in several threads at once.
    """
    _enter_fence()
    try:
        yield
    finally:
        _leave_fence()


def lingering_threads() -> list:
    """Non-daemon threads that would keep the process alive, if a model's code left any running.

    Returns
    -------
    list of threading.Thread
        Empty when no model's code started a thread that outlived it;
        otherwise every live non-daemon thread but the main one (a model's
        thread may have started others).
    """
    if not _Fence.left:
        return []
    main = threading.main_thread()
    return [t for t in threading.enumerate() if t is not main and not t.daemon and t.is_alive()]


def model_exit_handlers() -> bool:
    """Whether a model's code registered atexit handlers (they may hang or print when Python exits).

    Returns
    -------
    bool
        True once any model's code, inside :func:`fence`, left more atexit
        handlers registered than there were before it ran.
    """
    return _Fence.added_exit_handlers


class _Capture(io.StringIO):
    """What a model's code prints: a model that closes ``sys.stdout`` closes nothing."""

    def close(self) -> None:
        pass


class _Expired(TimeoutError):
    """The model's time limit ran out (raised by the SIGALRM handler of :func:`_guarded`)."""


def _hard_deadline(limit: float, where: str) -> threading.Timer:
    """A started daemon timer that ends the process, exit 2, if the model's code outlives ``limit`` plus grace.

    Its one line goes to the standard error that wcopt had before the
    model's code ran; it is written with ``os.write`` (the main thread may
    hold the locks of Python's streams) and composed beforehand.
    """
    from wcopt.files.untrusted import printable
    text = (f"{where}: failed: TimeoutError: took more than {limit:g} s (WCOPT_MODEL_TIMEOUT) and did not stop "
            f"when told to (it caught or ignored the time limit); wcopt ended the process")
    line = f"wcopt: error: {printable(' '.join(text.split()))}\n".encode("utf-8", "backslashreplace")

    def stop():
        fd = _Fence.stderr_fd if _Fence.stderr_fd is not None else 2
        with contextlib.suppress(OSError):
            if _Fence.deadline_file is not None:     # in a worker: the driver tells it, as its one line
                fd = os.open(_Fence.deadline_file, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW, 0o600)
            os.write(fd, line)
        os._exit(2)

    timer = threading.Timer(min(limit + _grace_s(limit), 1e8), stop)
    timer.daemon = True
    timer.start()
    return timer


@contextlib.contextmanager
def _guarded(where: str):
    """Run a model's own code: a time limit, no stdout, and SystemExit or any error as one ModelError line.

    A model that prints would mix its text with ``--json``; one that calls
    ``exit(0)`` would end wcopt with success and nothing written. The code
    runs inside :func:`fence`. The limit is an exception first; a model that
    catches it or ignores SIGALRM meets a hard deadline (:func:`_grace_s`
    later) that ends the process with the same line, exit 2. Signal
    handlers and the signal mask that the model's code changed are put back.
    """
    out = _Capture()
    from wcopt.budget import env_limit
    limit = env_limit("WCOPT_MODEL_TIMEOUT", MODEL_TIMEOUT_S)
    alarm = hasattr(signal, "SIGALRM") and threading.current_thread() is threading.main_thread()

    def expire(signum, frame):
        raise _Expired(f"took more than {limit:g} s (WCOPT_MODEL_TIMEOUT)")

    handlers = {sig: signal.getsignal(sig) for sig in _OWN_SIGNALS} if alarm else {}
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, []) if alarm and hasattr(signal, "pthread_sigmask") else None
    old = signal.signal(signal.SIGALRM, expire) if alarm else None
    deadline = _hard_deadline(limit, where) if alarm else None
    try:
        try:
            with fence():
                if alarm:
                    signal.setitimer(signal.ITIMER_REAL, min(limit, 1e8))   # setitimer refuses larger
                with contextlib.redirect_stdout(out):
                    yield
        except (ModelError, _Expired, KeyboardInterrupt):
            raise
        except SystemExit as exc:
            raise ModelError(f"{where}: called exit({exc.code!r}); a model must return, not exit") from None
        except BaseException as exc:  # a model file's own bug (GeneratorExit, its own BaseException too): report
            raise ModelError(f"{where}: failed: {type(exc).__name__}: {' '.join(str(exc).split())}") from None
        finally:
            if alarm:
                signal.setitimer(signal.ITIMER_REAL, 0)
    except _Expired as exc:     # wherever it fired: in the model, or (a tiny limit) around it
        raise ModelError(f"{where}: failed: TimeoutError: {exc}") from None
    finally:
        if deadline is not None:
            deadline.cancel()
        if alarm:
            _restore_signals(handlers, mask)
            signal.signal(signal.SIGALRM, old)
    if out.getvalue():
        raise ModelError(f"{where}: printed to standard output ({out.getvalue()[:60]!r}...); a model must not "
                         "print (its text would mix with wcopt's output)")


def _restore_signals(handlers: dict, mask) -> None:
    """Put back the handlers of :data:`_OWN_SIGNALS` and the signal mask that a model's code changed."""
    for sig, handler in handlers.items():
        if handler is not None and signal.getsignal(sig) is not handler:
            signal.signal(sig, handler)
    if mask is not None and signal.pthread_sigmask(signal.SIG_BLOCK, []) != mask:
        signal.signal(signal.SIGALRM, signal.SIG_IGN)    # a time limit the model held back is dropped, not run
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)

