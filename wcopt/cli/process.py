"""The process around a ``wcopt`` command: its exit code, one line per error, signals, threads.

Exit codes: 0 success; 1 the command ran and its check failed (``run --strict``
found a residual without a threshold, ``gate`` a margin regression, ``simulate
--witness`` a replay that is not bit-identical, ``validate`` a scenario that
crosses J_th); 2 bad input or a failed run
(one line on stderr naming the file and the field, the scenario or the
scheduler, never a traceback); 130 interrupted (128 + the signal for SIGTERM, SIGHUP).

:func:`main` guards the process around the command: Ctrl-C, SIGTERM and
SIGHUP, closed standard streams, text from files made printable, ``--json``
kept clean of a model's prints, exceptions in threads and finalizers, and
threads or exit handlers that a model's code left behind.
"""

from __future__ import annotations

import contextlib
import errno
import io
import os
import signal
import sys
import threading
from pathlib import Path

from wcopt.cli.output import _JSON_OUT, _error
from wcopt.cli.parser import _UsageExit, build_parser
from wcopt.errors import WcoptError

__all__ = ["main"]


@contextlib.contextmanager
def _quiet_kernels(quiet: bool):
    """``--quiet``: no compile announcements either (``WCOPT_QUIET``, inherited by workers), restored after."""
    if not quiet:
        yield
        return
    before = os.environ.get("WCOPT_QUIET")
    os.environ["WCOPT_QUIET"] = "1"
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("WCOPT_QUIET", None)
        else:
            os.environ["WCOPT_QUIET"] = before


def main(argv=None) -> int:
    """Entry point; returns the exit code.

    Called without ``argv``, as the program (the ``wcopt`` script,
    ``python -m wcopt.cli``), it reports an exception in a thread or in a
    ``__del__`` as one warning line (:func:`_one_line_hooks`), and it ends
    the process itself, with that code, when a model's code left threads
    running or registered exit handlers: they would keep it alive after its
    results are written, or write after them (:func:`_end_despite_threads`).
    """
    if argv is None:
        _one_line_hooks()
    code = _main(argv)
    if argv is None:
        if code in _SIGNAL_CODES:
            _end_after_signal(code)
        _end_despite_threads(code)
    return code


#: The exit codes of a run stopped by SIGINT, SIGTERM or SIGHUP (128 + the signal).
_SIGNAL_CODES = frozenset(128 + int(getattr(signal, n)) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))


def _end_after_signal(code: int) -> None:
    """End a process a signal stopped now: exit handlers, flushed output, then ``os._exit``.

    Everything it committed is on disk by then (the store commits each
    batch; files are written whole or not at all). Python's own teardown is
    skipped: a daemon thread of a C library (nlopt's callback, a compiled
    kernel's pool) interrupted mid-call can crash it ("Fatal Python error:
    PyThreadState_Get ... finalizing"), a second stderr line after the one
    that says the run stopped.
    """
    guard = sys.modules.get("wcopt.model.guard")
    if guard is not None and (guard.lingering_threads() or guard.model_exit_handlers()):
        return                     # a model's threads or handlers: _end_despite_threads ends it its way
    _flush_std()
    with contextlib.suppress(BaseException):
        threading._shutdown()      # type: ignore[attr-defined]  # Python's first step at exit: executors' hooks
    with contextlib.suppress(BaseException):
        import atexit
        atexit._run_exitfuncs()
    _flush_std()
    os._exit(code)


#: Longest that the exit handlers may take once a model's code registered some [s].
EXIT_HANDLERS_S = 10.0


def _one_line_hooks() -> None:
    """Make an exception in a thread, or one Python ignores (``__del__``, atexit), one ``wcopt: warning:`` line."""
    import traceback
    from wcopt.files.untrusted import printable     # imported now: Python may be shutting down when a hook runs

    def warn(what: str, exc, tb) -> None:
        frames = traceback.extract_tb(tb) if tb is not None else []
        where = f" at {frames[-1].filename}:{frames[-1].lineno}" if frames else ""
        text = " ".join(str(exc).split())[:300]
        with contextlib.suppress(Exception):
            print(printable(f"wcopt: warning: {what} raised {type(exc).__name__}{': ' + text if text else ''}"
                            f"{where} (ignored)"), file=sys.stderr, flush=True)

    def thread_hook(args) -> None:
        if args.exc_type is not SystemExit:
            warn(f"thread {args.thread.name if args.thread is not None else '?'}", args.exc_value,
                 args.exc_traceback)

    def unraisable_hook(args) -> None:
        if isinstance(args.exc_value, KeyboardInterrupt):
            return      # wcopt's own signal, raised inside a finalizer: main() still ends as interrupted
        with contextlib.suppress(Exception):
            what = args.err_msg or "Exception ignored in"
            obj = getattr(args.object, "__qualname__", None) or type(args.object).__name__
            warn(f"{what.rstrip(': ').lower()} {obj}", args.exc_value, args.exc_traceback)
    threading.excepthook, sys.unraisablehook = thread_hook, unraisable_hook


def _end_despite_threads(code: int) -> None:
    """End the process with ``code`` now if a model left non-daemon threads running or exit handlers (else return).

    Python would wait for the threads at exit, possibly forever, and run
    the handlers, which may hang or write to standard output after
    ``--json``. Standard output and error are flushed first (``os._exit``
    does not), the threads are named on stderr unless the command already
    failed with its line, and the exit handlers run with descriptor 1
    pointing to standard error, for :data:`EXIT_HANDLERS_S` at most.
    """
    model = sys.modules.get("wcopt.model.guard")
    threads = model.lingering_threads() if model is not None else []
    handlers = model is not None and model.model_exit_handlers()
    if not threads and not handlers:
        return
    if threads and code != 2:
        names = ", ".join(t.name for t in threads[:3]) + (", ..." if len(threads) > 3 else "")
        print(f"wcopt: warning: the model's code left {len(threads)} thread(s) running ({names}); wcopt does not "
              "wait for them", file=sys.stderr)
    _flush_std()
    if handlers:
        _run_exit_handlers(code)
    os._exit(code)


def _flush_std() -> None:
    """Flush Python's standard output and error, whatever became of them."""
    for stream in (sys.stdout, sys.stderr, sys.__stdout__, sys.__stderr__):
        with contextlib.suppress(Exception):
            if stream is not None:          # no console: sys.__stdout__ is None
                stream.flush()


def _run_exit_handlers(code: int) -> None:
    """Run the atexit handlers now, their output sent to stderr, and end the process if they outlast the limit."""
    import atexit
    with contextlib.suppress(OSError):
        os.dup2(2, 1)     # whatever they write to standard output would follow --json

    def stop() -> None:
        with contextlib.suppress(OSError):
            os.write(2, f"wcopt: warning: exit handlers that the model's code registered did not finish in "
                        f"{EXIT_HANDLERS_S:g} s; wcopt ended the process\n".encode())
        os._exit(code)
    timer = threading.Timer(EXIT_HANDLERS_S, stop)
    timer.daemon = True
    timer.start()
    with contextlib.suppress(BaseException):
        atexit._run_exitfuncs()
    _flush_std()


def _main(argv) -> int:
    """The command of ``argv``, and its exit code."""
    _reserve_std_fds()
    sys.stdout, sys.stderr = _writable(sys.stdout), _writable(sys.stderr)
    interrupted: list[int] = []         # the signals received (_watch_signals)
    stdout, depth = sys.stdout, len(_JSON_OUT)
    for stream in (sys.stdout, sys.stderr):     # a terminal that cannot show theta gets \u03b8, not an error
        with contextlib.suppress(AttributeError, ValueError, OSError):
            stream.reconfigure(errors="backslashreplace")
    previous = _watch_signals(interrupted)
    try:
        args = build_parser().parse_args(argv)
        with _quiet_kernels(bool(getattr(args, "quiet", False))):
            if getattr(args, "json", False):     # a model that prints cannot break --json: its text goes to stderr
                _JSON_OUT.append(stdout)
                with contextlib.redirect_stdout(_Printable(sys.stderr)):
                    code = int(args.func(args) or 0)
            else:
                with contextlib.redirect_stdout(_Printable(stdout)):   # names and units from files, never raw
                    code = int(args.func(args) or 0)
        if interrupted:     # its KeyboardInterrupt was swallowed on the way (a finalizer, a library): still honoured
            return _failed(KeyboardInterrupt(), interrupted)
        return code
    except BrokenPipeError:  # output piped into `head`: not an error of ours
        sys.stderr.close()
        return 0
    except _UsageExit:
        raise
    except BaseException as exc:
        if isinstance(exc, (KeyboardInterrupt, SystemExit)) and os.environ.get("WCOPT_TRACEBACK"):
            raise
        return _failed(exc, interrupted)
    finally:
        sys.stdout = stdout
        del _JSON_OUT[depth:]
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _reserve_std_fds() -> None:
    """Give a closed descriptor 0, 1 or 2 to the null device, so that no file wcopt opens later (the store)
    gets its number and receives what C code writes to "standard error"."""
    for fd in (0, 1, 2):
        try:
            os.fstat(fd)
        except OSError:
            null = os.open(os.devnull, os.O_RDWR)
            if null != fd:
                os.dup2(null, fd)
                os.close(null)


def _writable(stream):
    """``stream``, or the null device if it was closed before wcopt started (``>&-``, ``2>&-``): what would be
    written there is lost, and the exit code is still the command's."""
    if stream is not None:
        try:
            os.fstat(stream.fileno())
            return stream
        except (AttributeError, ValueError, io.UnsupportedOperation):   # not a file (pytest's capture): usable
            return stream
        except OSError:
            pass
    return open(os.devnull, "w", encoding="utf-8")


class _Printable:
    """A text stream that shows control characters (escape, bell...) as ``?``: text from files never
    reaches the terminal raw."""

    def __init__(self, stream):
        self._stream = stream

    def write(self, text: str) -> int:
        from wcopt.files.untrusted import printable
        return self._stream.write(printable(text))

    def __getattr__(self, name):
        return getattr(self._stream, name)


def _failed(exc: BaseException, interrupted: list) -> int:
    """The exit code of a command that raised ``exc``, with its one line on stderr."""
    if interrupted:      # a Ctrl-C or a kill, whatever it broke on its way (numba's loader, nlopt's callback...)
        sig = interrupted[0]
        if sig == signal.SIGINT:
            print("wcopt: interrupted", file=sys.stderr)
        else:
            print(f"wcopt: stopped by {signal.Signals(sig).name}; every committed evaluation is kept, and the "
                  "same command resumes a run", file=sys.stderr)
        return 128 + sig
    if isinstance(exc, WcoptError):
        _error(str(exc))
    elif isinstance(exc, (MemoryError, RecursionError)):
        _error(f"out of {'memory' if isinstance(exc, MemoryError) else 'stack'} ({type(exc).__name__}); "
               "nothing more was written")
    elif isinstance(exc, OSError) and exc.filename is not None:     # the environment: a path too long, gone...
        _error(f"{exc.filename}: {exc.strerror or exc}")
    elif isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EIO, errno.EBADF):   # >/dev/full
        _error(f"cannot write the output: {exc.strerror or exc}")
    elif os.environ.get("WCOPT_TRACEBACK"):
        raise exc
    else:     # a model's exit() or KeyboardInterrupt, or a case no check foresaw: still one line
        _error(_unforeseen(exc))
    return 2


def _unforeseen(exc: BaseException) -> str:
    """One line for an exception no check caught: the model's code that raised it, or an internal error."""
    text = " ".join(str(exc).split())[:300]
    kind = type(exc).__name__ if not isinstance(exc, SystemExit) else f"exit({exc.code!r})"
    frame = _model_frame(exc)
    if frame is not None:
        return (f"{frame.filename}:{frame.lineno}: the model's code (in {frame.name}) raised {kind}"
                + (f": {text}" if text and not isinstance(exc, SystemExit) else ""))
    return f"internal error {kind}: {text} (please report it; WCOPT_TRACEBACK=1 shows where)"


def _model_frame(exc: BaseException):
    """The frame of the model's code that raised ``exc``, or None when wcopt's own code raised it.

    The innermost frame that is neither Python's nor an installed package's
    decides: in a file of wcopt, the error is wcopt's; anywhere else (the
    model file, a module it imports), the model's.
    """
    import sysconfig
    import traceback
    own = Path(__file__).resolve().parents[1]     # the wcopt package
    libs = {Path(sysconfig.get_paths()[k]).resolve() for k in ("stdlib", "platstdlib", "purelib", "platlib")}
    for frame in reversed(traceback.extract_tb(exc.__traceback__)):
        if frame.filename.startswith("<"):
            continue
        path = Path(frame.filename).resolve()
        if any(lib in path.parents for lib in libs) and own not in path.parents:
            continue
        return None if own in path.parents else frame
    return None


def _watch_signals(seen: list) -> dict:
    """Turn SIGINT (Ctrl-C), SIGTERM and SIGHUP into KeyboardInterrupt, noting which came.

    Only signals at their default handling are taken (``nohup`` keeps its
    SIGHUP ignored). Returns the previous handlers, to restore.
    """
    if threading.current_thread() is not threading.main_thread():
        return {}

    def on_signal(signum, frame):
        seen.append(signum)
        raise KeyboardInterrupt
    defaults = {signal.SIGINT: signal.default_int_handler}
    previous = {}
    for name in ("SIGINT", "SIGTERM", "SIGHUP"):
        sig = getattr(signal, name, None)
        if sig is not None and signal.getsignal(sig) is defaults.get(sig, signal.SIG_DFL):
            previous[sig] = signal.signal(sig, on_signal)
    return previous


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
