"""Where work runs: serial, joblib (loky) or dask; the only place work is dispatched.

A runner is a callable in the pymoo/nevergrad style: ``runner(fn, items)``
returns an iterator of ``fn(item)``, in item order, or as they complete
with ``ordered=False``. It knows nothing of campaigns, models or stores:
``fn`` and the items carry everything a worker needs, so for the parallel
runners they must be picklable (a bound method of a picklable job, e.g.
:class:`wcopt.search.SearchJob`, which builds its model once per process).

* :class:`SerialRunner` calls ``fn`` here, one item after another, when
  the iterator is advanced (nothing is pickled);
* :class:`JoblibRunner` and :class:`DaskRunner` call it in worker
  processes, one task of a process at a time, numba on one thread: the
  workers are the one level of parallelism. A dask run sends ``fn`` (the
  big part: campaign, model files) to every worker once.

:attr:`parallel` says whether ``fn`` runs in other processes (the caller
then gives each item what it must know and commits what comes back);
``name`` and ``workers`` are for the progress lines and the provenance.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import sys
import tempfile
import threading
import time
import warnings
from typing import Callable, Iterable, Iterator

from wcopt.errors import SchedulerError, SimulationError, SpecError, WcoptError
from wcopt.model.guard import _Fence

__all__ = ["check_backend", "probe_scheduler", "SerialRunner", "JoblibRunner", "DaskRunner", "open_runner",
           "WORKER_TIMEOUT_S", "WorkerWatch", "quiet_machinery"]


def check_backend(workers: int, backend: str | None, scheduler: str | None) -> str:
    """Validate the execution options; returns the backend (default: serial, or joblib if workers > 1)."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise SpecError(f"--workers {workers}: need at least 1 (an integer)")
    from wcopt.budget import check_workers
    check_workers(workers, scheduler)
    if backend is None:
        backend = "dask" if scheduler else "serial" if workers == 1 else "joblib"
    if backend not in ("serial", "joblib", "dask"):
        raise SpecError(f"--backend {backend!r}: use serial, joblib or dask")
    if scheduler and backend != "dask":
        raise SpecError("--scheduler needs --backend dask")
    return backend


class SerialRunner:
    """Items one after another in this process, each when the caller asks for its result."""

    name = "serial"
    parallel = False

    def __init__(self) -> None:
        self.workers = 1

    def __call__(self, fn: Callable, items: Iterable, ordered: bool = True) -> Iterator:
        """``fn(item)`` for every item, in order, lazily (``ordered`` changes nothing here)."""
        return (fn(item) for item in items)

    def close(self) -> None:
        """Nothing to release."""


_WORKER_LOCK = threading.Lock()


def _in_worker(fn: Callable, item):
    """``fn(item)`` in a worker process: one task of the process at a time, numba on one thread.

    A dask worker with several threads would otherwise run the parallel
    kernel from two threads at once; the workers are the one level of
    parallelism.
    """
    with _WORKER_LOCK:
        try:
            import numba
            numba.set_num_threads(1)
        except (ImportError, ValueError):
            pass
        return fn(item)


def _held(obj):
    """``obj`` itself: a dask task whose result a lost worker's successor can recompute."""
    return obj


def _failures(backend: str, results):
    """Yield from ``results``; a failure that is not wcopt's own becomes one SimulationError line."""
    try:
        yield from results
    except WcoptError:
        raise
    except Exception as exc:   # KilledWorker, TerminatedWorkerError, a lost connection, ...
        raise SimulationError(f"{backend}: a family failed in a worker: {type(exc).__name__}: {exc}") from None


_WATCHING: list = []


def _end_with_parent(poll_s: float = 1.0) -> None:
    """In a loky worker: exit as soon as the process that started it is gone (once per process).

    A driver killed with SIGKILL cannot stop its workers; loky keeps idle
    workers alive for minutes, and a busy one would finish its family for
    nobody. A daemon thread watches the parent pid and ends the worker.
    """
    if _WATCHING:
        return
    parent = os.getppid()

    def watch():
        while os.getppid() == parent:
            time.sleep(poll_s)
        os._exit(70)

    _WATCHING.append(threading.Thread(target=watch, name="wcopt-parent-watch", daemon=True))
    _WATCHING[0].start()


_LEFTOVERS: list = []


def _exit_despite_model_leftovers() -> None:
    """In a loky worker: when it is told to exit, exit at once if the model's code left threads or exit handlers.

    Python would wait for the threads, and run the handlers, which may
    hang: the worker would outlive the run and hold its standard output
    open, so that ``$(wcopt run ... --json)`` never returns. Once per process.
    """
    from wcopt.model.guard import lingering_threads, model_exit_handlers
    if _LEFTOVERS or not (lingering_threads() or model_exit_handlers()):
        return
    _LEFTOVERS.append(True)

    def leave() -> None:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        os._exit(0)
    with contextlib.suppress(Exception):    # run before Python joins the threads (concurrent.futures' hook)
        getattr(threading, "_register_atexit")(leave)


def _loky_task(fn: Callable, item, driver_pid: int, busy_dir: str | None = None):
    if os.getpid() == driver_pid:     # joblib runs n_jobs=1 in the driver itself
        return _in_worker(fn, item)
    _end_with_parent()
    try:
        if busy_dir is None:
            return _in_worker(fn, item)
        marker = os.path.join(busy_dir, str(os.getpid()))
        _Fence.deadline_file = f"{marker}.deadline"     # a model's hard deadline leaves its line there
        open(marker, "w").close()     # the driver watches this worker while the marker is there
        try:
            return _in_worker(fn, item)
        finally:
            with contextlib.suppress(OSError):
                os.unlink(marker)
    finally:
        _exit_despite_model_leftovers()


#: Seconds a busy worker may show no sign of life before the run ends (WCOPT_WORKER_TIMEOUT overrides).
WORKER_TIMEOUT_S = 300.0


def _proc_stat(pid: int) -> tuple[str, int] | None:
    """(state letter, CPU ticks of the process and its children) from ``/proc``; None if it is gone."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            fields = f.read().rsplit(b")", 1)[1].split()
    except (OSError, IndexError):
        return None
    # fields[0] is the state; utime, stime, cutime, cstime are fields 14-17 of stat(5)
    return fields[0].decode(), sum(int(v) for v in fields[11:15])


def _descendants(pid: int) -> list[int]:
    """Pids of the live children of ``pid``, recursively (``/proc/PID/task/*/children``)."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        try:
            tasks = os.listdir(f"/proc/{p}/task")
        except OSError:
            continue
        for t in tasks:
            try:
                with open(f"/proc/{p}/task/{t}/children") as f:
                    kids = [int(c) for c in f.read().split()]
            except (OSError, ValueError):
                continue
            out += kids
            todo += kids
    return out


def _sign_of_life(pid: int) -> tuple | None:
    """What changes while ``pid`` works: its CPU ticks and its children's (a compiler it waits for)."""
    own = _proc_stat(pid)
    if own is None:
        return None
    kids = tuple((c, st[1]) for c in _descendants(pid) if (st := _proc_stat(c)) is not None)
    return own[1], kids


class WorkerWatch:
    """A daemon thread that ends a local worker which has stopped answering.

    A worker holds a marker file (its pid) in :attr:`busy_dir` while it runs
    a task. Every second the thread reads each busy worker's CPU time (and
    that of the processes it started) from ``/proc``: a worker whose time has
    not moved for ``timeout_s`` (stopped by SIGSTOP, or blocked for good) is
    ended with SIGKILL, and :attr:`stalled` says which and why, so the
    driver can turn the broken pool into one line. Linux only; elsewhere
    nothing is watched.

    Parameters
    ----------
    backend : str
        The runner's name, for the message.
    timeout_s : float, optional
        Seconds without a sign of life (default :data:`WORKER_TIMEOUT_S`,
        or ``$WCOPT_WORKER_TIMEOUT``).
    poll_s : float
        Seconds between two looks.
    """

    def __init__(self, backend: str, timeout_s: float | None = None, poll_s: float = 1.0):
        if timeout_s is None:
            from wcopt.budget import env_limit
            timeout_s = env_limit("WCOPT_WORKER_TIMEOUT", WORKER_TIMEOUT_S)
        self.backend, self.timeout_s, self.poll_s = backend, timeout_s, min(poll_s, timeout_s / 4)
        self.stalled: str | None = None
        self._tmp = tempfile.TemporaryDirectory(prefix="wcopt-workers-")
        self.busy_dir = self._tmp.name
        self._stop = threading.Event()
        self._thread = None
        if os.path.isdir("/proc/self/task"):
            self._thread = threading.Thread(target=self._watch, name="wcopt-worker-watch", daemon=True)
            self._thread.start()

    def _watch(self) -> None:
        seen: dict = {}      # pid -> (last sign of life, when it last changed)
        while not self._stop.wait(self.poll_s):
            now = time.monotonic()
            try:
                busy = {int(n) for n in os.listdir(self.busy_dir) if n.isdigit()}
            except OSError:
                return
            seen = {p: v for p, v in seen.items() if p in busy}
            for pid in sorted(busy):
                life = _sign_of_life(pid)
                if life is None:
                    continue      # gone: the pool reports a dead worker itself
                if pid not in seen or seen[pid][0] != life:
                    seen[pid] = (life, now)
                elif now - seen[pid][1] >= self.timeout_s:
                    self._end(pid)
                    return

    def _end(self, pid: int) -> None:
        st = _proc_stat(pid)
        how = "stopped" if st and st[0] in "Tt" else "no CPU time used"
        self.stalled = (f"{self.backend} worker pid {pid} has not answered for {self.timeout_s:g} s ({how}; "
                        f"WCOPT_WORKER_TIMEOUT={self.timeout_s:g}): the run ends here; every family that "
                        "finished is in the store, and the same command resumes the run")
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGKILL)

    def close(self) -> None:
        """Stop watching and remove the marker folder."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        self._tmp.cleanup()


def _watched(watch: WorkerWatch, results):
    """Yield from ``results``; once ``watch`` has ended a worker, its one line instead of the pool's error."""
    try:
        yield from results
    except Exception:
        if watch.stalled:
            raise SimulationError(watch.stalled) from None
        raise


#: Where joblib's and dask's own code lives, by the name a warning line gives it.
_MACHINERY = (("joblib", ("/joblib/", "/loky/")), ("dask", ("/distributed/", "/dask/")))

#: Prefixed to the code of loky's resource tracker process: it prints nothing (its driver's warning
#: says that it died and was relaunched; a relaunched tracker then meets names it never saw).
_QUIET_TRACKER = "import sys, warnings; sys.excepthook = lambda *a: None; warnings.simplefilter('ignore'); "


def _source(filename: str) -> str | None:
    """``joblib`` or ``dask`` if ``filename`` is their code, else None."""
    path = filename.replace(os.sep, "/")
    return next((name for name, parts in _MACHINERY if any(p in path for p in parts)), None)


class _OneLine:
    """At most one ``wcopt: warning:`` line per source for what joblib's or dask's machinery says."""

    def __init__(self):
        self.said: set = set()
        self.lock = threading.Lock()

    def say(self, source: str, text: str) -> None:
        with self.lock:
            if source in self.said:
                return
            self.said.add(source)
        first = " ".join((text.strip().splitlines() or ["(no message)"])[0].split())[:300]
        with contextlib.suppress(OSError, ValueError):
            print(f"wcopt: warning: {source}'s own machinery (not the campaign): {first}; the run goes on, "
                  "more such messages are not shown", file=sys.stderr, flush=True)


def _quiet_tracker() -> None:
    """Make loky's resource tracker process silent (installed once per process)."""
    try:
        from joblib.externals.loky.backend import resource_tracker as rt
    except ImportError:
        return
    spawn = rt.spawnv_passfds
    if getattr(spawn, "_wcopt", False):
        return

    def quiet_spawn(path, args, passfds):
        args = list(args)
        if "-c" in args:
            i = args.index("-c") + 1
            args[i] = _QUIET_TRACKER + args[i]
        return spawn(path, args, passfds)

    setattr(quiet_spawn, "_wcopt", True)
    rt.spawnv_passfds = quiet_spawn


@contextlib.contextmanager
def quiet_machinery():
    """While joblib or dask run: their warnings, thread tracebacks and error logs become one line.

    A traceback from their own machinery (loky's resource tracker or
    executor manager thread, distributed's logging) is not about the user's
    campaign, and the results do not depend on it: it becomes one
    ``wcopt: warning:`` line per library. Everything else passes through.
    """
    _quiet_tracker()
    out = _OneLine()
    show, hook = warnings.showwarning, threading.excepthook

    def showwarning(message, category, filename, lineno, file=None, line=None):
        source = _source(filename)
        if source is None:
            return show(message, category, filename, lineno, file, line)
        out.say(source, f"{category.__name__}: {message}")

    def excepthook(args):
        tb, source = args.exc_traceback, None
        while tb is not None:
            source = _source(tb.tb_frame.f_code.co_filename) or source
            tb = tb.tb_next
        if source is None or args.exc_type is SystemExit:
            return hook(args)
        out.say(source, f"{args.exc_type.__name__}: {args.exc_value}")

    handler = _LogLine(out)
    dask_log = logging.getLogger("distributed")
    warnings.showwarning, threading.excepthook = showwarning, excepthook
    saved = dask_log.handlers[:], dask_log.propagate
    dask_log.handlers, dask_log.propagate = [handler], False
    try:
        yield
    finally:
        warnings.showwarning, threading.excepthook = show, hook
        dask_log.handlers, dask_log.propagate = saved


class _LogLine(logging.Handler):
    """distributed's log records of level ERROR and above, as one warning line."""

    def __init__(self, out: _OneLine):
        super().__init__(logging.ERROR)
        self.out = out

    def emit(self, record) -> None:
        with contextlib.suppress(Exception):
            self.out.say("dask", f"{record.name}: {record.getMessage()}")


class JoblibRunner:
    """Items in ``workers`` local loky processes."""

    name = "joblib"
    parallel = True

    def __init__(self, workers: int) -> None:
        self.workers = workers

    def __call__(self, fn: Callable, items: Iterable, ordered: bool = True) -> Iterator:
        """``fn(item)`` for every item in the workers; results in item order, or as they come.

        ``fn`` and the items are pickled for the workers. A worker that shows
        no sign of life for ``WCOPT_WORKER_TIMEOUT`` seconds while it holds a
        task ends the run in one line (:class:`WorkerWatch`).
        """
        import joblib
        watch = WorkerWatch(self.name)
        try:
            with quiet_machinery():
                run = joblib.Parallel(n_jobs=self.workers, backend="loky",
                                      return_as="generator" if ordered else "generator_unordered")
                results = run(joblib.delayed(_loky_task)(fn, it, os.getpid(), watch.busy_dir) for it in items)
                try:
                    yield from _failures(self.name, _watched(watch, results))
                except SimulationError:
                    _raise_deadline(watch.busy_dir)
                    raise
        finally:
            watch.close()

    def close(self) -> None:
        """Nothing to release (loky's pool ends with its idle timeout, or with this process)."""


def _raise_deadline(busy_dir: str) -> None:
    """Raise the one line a worker's model left when its hard deadline ended the worker (if one did)."""
    from wcopt.errors import ModelError
    for name in sorted(os.listdir(busy_dir)):
        if name.endswith(".deadline"):
            with contextlib.suppress(OSError, UnicodeDecodeError):
                with open(os.path.join(busy_dir, name), encoding="utf-8") as f:
                    text = f.read(4000).strip().removeprefix("wcopt: error:").strip()
                if text:
                    raise ModelError(f"{text} (in joblib worker pid {name.split('.')[0]})")


#: Seconds a dask scheduler has to send its handshake (WCOPT_DASK_HANDSHAKE_S overrides).
HANDSHAKE_S = 10.0


def _tcp_address(scheduler: str) -> tuple[str, int] | None:
    """(host, port) of a ``tcp://`` (or bare ``host:port``) address; None for other protocols."""
    rest = scheduler[len("tcp://"):] if scheduler.startswith("tcp://") else scheduler
    if "://" in rest:
        return None
    host, _, port = rest.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise SchedulerError(f"--scheduler {scheduler}: expected tcp://HOST:PORT")
    return host.strip("[]"), int(port)


def probe_scheduler(scheduler: str, timeout_s: float | None = None) -> int | None:
    """Check that a dask scheduler answers on ``scheduler`` before a client trusts it.

    A dask server sends its handshake as soon as it accepts a connection: an
    8-byte little-endian length, then a small message. A service that says
    nothing (a plain TCP listener, an HTTP server) or says something else
    (an SSH banner) is refused here, in one line; dask's own client would wait
    without a limit, or read the banner as a length of exabytes.

    Parameters
    ----------
    scheduler : str
        ``tcp://HOST:PORT`` or ``HOST:PORT`` (other protocols are not probed).
    timeout_s : float, optional
        Seconds for the connection and the handshake (default
        :data:`HANDSHAKE_S`, or ``$WCOPT_DASK_HANDSHAKE_S``).

    Returns
    -------
    int or None
        Bytes of the handshake message received; None for a protocol that
        is not probed.

    Raises
    ------
    SpecError
        Nothing listens, nothing is said in time, or what is said is not a
        dask handshake.
    """
    import socket
    import struct
    address = _tcp_address(scheduler)
    if address is None:
        return None
    if timeout_s is None:
        from wcopt.budget import env_limit
        timeout_s = env_limit("WCOPT_DASK_HANDSHAKE_S", HANDSHAKE_S)
    try:
        with socket.create_connection(address, timeout=timeout_s) as sock:
            sock.settimeout(timeout_s)
            head = _recv_exactly(sock, 8)
            (size,) = struct.unpack("<Q", head)
            if not 8 <= size <= 1 << 20:
                raise SchedulerError(f"--scheduler {scheduler}: the service there is not a dask scheduler "
                                f"(it began with {head!r})")
            _recv_exactly(sock, size)
            return size
    except (socket.timeout, TimeoutError):
        raise SchedulerError(f"--scheduler {scheduler}: no dask handshake within {timeout_s:g} s "
                        "(is it a dask scheduler?)") from None
    except OSError as exc:
        raise SchedulerError(f"--scheduler {scheduler}: cannot connect to a dask scheduler: "
                        f"{exc.strerror or exc}") from None


def _recv_exactly(sock, n: int) -> bytes:
    data = b""
    while len(data) < n:
        chunk = sock.recv(n - len(data))
        if not chunk:
            raise ConnectionError(0, "the connection closed during the handshake")
        data += chunk
    return data


class DaskRunner:
    """Families as dask.distributed tasks: a scheduler's workers, or a LocalCluster of ``workers``."""

    name = "dask"
    parallel = True

    def __init__(self, workers: int, scheduler: str | None):
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise SchedulerError("--backend dask needs dask.distributed: pip install 'wcopt[dask]' "
                            "(or pip install 'dask[distributed]')") from None
        self.cluster, self.workers = None, workers
        if scheduler:
            probe_scheduler(scheduler)
            try:
                self.client = Client(scheduler, timeout="20s")
            except (OSError, ValueError, TypeError) as exc:   # TimeoutError is an OSError
                raise SchedulerError(f"--scheduler {scheduler}: cannot connect to a dask scheduler: "
                                f"{type(exc).__name__}: {exc}") from None
        else:
            self.cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                        dashboard_address=None, silence_logs=logging.ERROR)
            self.client = Client(self.cluster)

    def __call__(self, fn: Callable, items: Iterable, ordered: bool = True) -> Iterator:
        """``fn(item)`` for every item as dask tasks; results in item order, or as they come.

        ``fn`` (with what it is bound to: the campaign, the model's files) is
        sent once, as the result of a task of its own, and each task carries
        only its item. Scattered data would be lost with the worker that holds
        it (the tasks that need it are then cancelled); a task's result is
        recomputed by the scheduler from the task it came from.
        """
        from dask.distributed import as_completed
        items = list(items)
        try:
            self.client.wait_for_workers(1, timeout=60)
        except (TimeoutError, OSError):
            raise SchedulerError(f"dask scheduler {self.client.scheduler.address}: no worker joined within 60 s") from None
        self.workers = len(self.client.scheduler_info().get("workers", {}))
        fn_f = self.client.submit(_held, fn, pure=False)
        # a task whose worker dies is rescheduled by the scheduler (its allowed-failures setting);
        # a task that raises is not retried: the error is deterministic, and reported once
        futures = self.client.map(_in_worker, [fn_f] * len(items), items, pure=False)
        with quiet_machinery():
            yield from _failures(self.name, (f.result() for f in (futures if ordered else as_completed(futures))))

    def close(self) -> None:
        """Close the client and the LocalCluster this runner started."""
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def open_runner(workers: int, backend: str | None, scheduler: str | None):
    """The runner for these options (a bad dask address fails here, before anything is written)."""
    backend = check_backend(workers, backend, scheduler)
    if backend == "serial":
        return SerialRunner()
    return JoblibRunner(workers) if backend == "joblib" else DaskRunner(workers, scheduler)
