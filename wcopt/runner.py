"""Where families run: serial, joblib (loky) or dask; the only place work is dispatched.

A runner is called as ``runner(tasks, on_result)`` with ``tasks`` a list of
``(family_index, subproblem_ids, known)`` and yields, per family as it
completes, ``(family_index, rows, results, n_reused)``: the family's new
store rows (to commit), its best result per subproblem and the points it
answered from what was known. The orchestration (:mod:`wcopt.worstcase`)
is the same for every runner.

* :class:`SerialRunner` solves in this process against the store itself:
  each batch is committed as it is simulated (``rows`` is then empty) and
  each subproblem is reported as it finishes;
* :class:`JoblibRunner` and :class:`DaskRunner` send each family to a
  worker with the campaign, the model's source files and the family's
  committed evaluations (no shared disk); the worker builds the simulator
  once per process and returns the new rows.
"""

from __future__ import annotations

import logging
import os
import threading
import time

from .errors import SimulationError, SpecError, WcoptError
from .model import bundle_sha, load_model
from .scenarios import expand
from .search import run_points, solve_family

__all__ = ["check_backend", "probe_scheduler", "SerialRunner", "JoblibRunner", "DaskRunner", "open_runner"]


def check_backend(workers: int, backend: str | None, scheduler: str | None) -> str:
    """Validate the execution options; returns the backend (default: serial, or joblib if workers > 1)."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise SpecError(f"--workers {workers}: need at least 1 (an integer)")
    from .budget import check_workers
    check_workers(workers, scheduler)
    if backend is None:
        backend = "dask" if scheduler else "serial" if workers == 1 else "joblib"
    if backend not in ("serial", "joblib", "dask"):
        raise SpecError(f"--backend {backend!r}: use serial, joblib or dask")
    if scheduler and backend != "dask":
        raise SpecError("--scheduler needs --backend dask")
    return backend


class SerialRunner:
    """Families one after another in this process, committing every batch to the store."""

    name = "serial"

    def __init__(self):
        self.workers = 1
        self.spec = self.state = self.store = None

    def __call__(self, tasks, on_result):
        for fam_index, sub_ids, _ in tasks:
            results, ev = solve_family(self.state, fam_index, sub_ids, self.spec["quick"], self.store.lookup,
                                       self.store.record_many, on_result)
            yield fam_index, [], results, ev.n_reused


_WORKER_CACHE: dict = {}
_WORKER_LOCK = threading.Lock()


def _worker_state(spec: dict):
    """(campaign, families, subproblems by id, simulator) for a task spec, built once per worker."""
    key = spec["store_hash"]
    if key not in _WORKER_CACHE:
        from .codegen import cache_root
        # the driver's model files, written where this worker can import them (content-addressed)
        folder = cache_root() / "models" / bundle_sha(spec["bundle"])[:20]
        folder.mkdir(parents=True, exist_ok=True)
        for name, text in spec["bundle"]:
            target = folder / name
            if not target.exists() or target.read_text(encoding="utf-8") != text:
                tmp = target.with_suffix(f".{os.getpid()}.tmp")
                tmp.write_text(text, encoding="utf-8")
                os.replace(tmp, target)
        campaign = spec["campaign"]
        model = load_model(f"{folder / spec['model_name']}:{spec['model_function']}")
        families, subs, _ = expand(campaign, model)
        if [f.id for f in families] != spec["family_ids"]:
            raise SpecError("worker: the campaign expands to other families than on the driver "
                            "(different wcopt versions?)")
        _WORKER_CACHE.clear()
        _WORKER_CACHE[key] = (campaign, families, {s.id: s for s in subs}, model.simulator())
    return _WORKER_CACHE[key]


def in_worker(spec: dict, fn, *args):
    """``fn(state, *args)`` in a worker, with the state of :func:`_worker_state` for ``spec``.

    Tasks of one process run one at a time (a dask worker with several
    threads would otherwise run the parallel kernel from two threads at
    once), and numba runs one thread: the workers are the one level of
    parallelism.
    """
    with _WORKER_LOCK:
        try:
            import numba
            numba.set_num_threads(1)
        except (ImportError, ValueError):
            pass
        return fn(_worker_state(spec), *args)


def _solve_family(state, spec: dict, task):
    fam_index, sub_ids, known = task
    fam_id = state[1][fam_index].id
    mem = {(fam_id, tuple(float(v) for v in x), int(seed)): vals for x, seed, vals in known}
    rows_out: list = []

    def sink(rows):
        for r in rows:
            mem[(r[0], tuple(r[1]), int(r[3]))] = r[2]
        rows_out.extend(rows)

    results, ev = solve_family(state, fam_index, sub_ids, spec["quick"],
                               lambda fid, x, seed: mem.get((fid, tuple(x), int(seed))), sink)
    return fam_index, rows_out, results, ev.n_reused


def solve_family_task(spec: dict, task):
    """Worker: all pending subproblems of one family; returns its new rows and results.

    Picklable plain data in and out, for joblib (loky) and dask workers alike.
    ``spec`` describes the campaign and carries the model's source files, so
    a worker needs neither the driver's files nor a shared disk; ``task =
    (family_index, subproblem_ids, known)``, where ``known`` holds the family's
    committed evaluations as ``[(x, seed, values), ...]`` so a worker never opens
    the store (which only the driver writes) and never recomputes a committed
    point.
    """
    return in_worker(spec, _solve_family, spec, task)


def _simulate(state, duration_s: float, draws, thresholds):
    """The batch output of ``(family index, x, seed)`` draws; ``state`` as :func:`in_worker` gives it."""
    _, families, _, sim = state
    return run_points(sim, duration_s, [(families[f], x, seed) for f, x, seed in draws], thresholds)[0]


def _simulate_task(spec: dict, draws):
    """Worker (joblib or dask): simulate draws with the simulator built once per process."""
    return in_worker(spec, _simulate, spec["campaign"].duration_s, draws, spec["thresholds"])


def simulate_draws(runner, setup, campaign, batches, thresholds=None):
    """Batch outputs (:class:`~wcopt.contract.BatchOutput`) of batches of draws, in order.

    Parameters
    ----------
    runner : SerialRunner, JoblibRunner or DaskRunner
        Where they run: here (serial) or in the runner's workers.
    setup : wcopt.worstcase._Setup
        The campaign expanded against its model.
    campaign : Campaign
        Its campaign.
    batches : sequence of list of (int, sequence of float, int)
        ``(family index, point, noise seed)`` draws.
    thresholds : array_like, optional
        J_th per residual, for the first-crossing times.
    """
    if runner.name == "serial":
        sim = runner.state[3] if runner.state else setup.model.simulator()
        state = (campaign, setup.families, None, sim)
        return (_simulate(state, campaign.duration_s, b, thresholds) for b in batches)
    runner.spec = {"store_hash": setup.store_hash, "campaign": campaign, "model_name": setup.model_path.name,
                   "model_function": setup.model_func, "bundle": setup.bundle, "thresholds": thresholds,
                   "family_ids": [f.id for f in setup.families]}
    return runner.map(_simulate_task, batches)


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


def _loky_task(fn, spec, item, driver_pid: int):
    if os.getpid() != driver_pid:     # joblib runs n_jobs=1 in the driver itself
        _end_with_parent()
    return fn(spec, item)


class JoblibRunner:
    """Families in ``workers`` local loky processes."""

    name = "joblib"

    def __init__(self, workers: int):
        self.workers = workers
        self.spec = None

    def __call__(self, tasks, on_result):
        return self.map(solve_family_task, tasks, ordered=False)

    def map(self, fn, items, ordered: bool = True):
        """``fn(spec, item)`` for every item in the workers; results in item order, or as they come."""
        import joblib
        run = joblib.Parallel(n_jobs=self.workers, backend="loky",
                              return_as="generator" if ordered else "generator_unordered")
        yield from _failures(self.name, run(joblib.delayed(_loky_task)(fn, self.spec, it, os.getpid()) for it in items))


#: Seconds a dask scheduler has to send its handshake (WCOPT_DASK_HANDSHAKE_S overrides).
HANDSHAKE_S = 10.0


def _tcp_address(scheduler: str) -> tuple[str, int] | None:
    """(host, port) of a ``tcp://`` (or bare ``host:port``) address; None for other protocols."""
    rest = scheduler[len("tcp://"):] if scheduler.startswith("tcp://") else scheduler
    if "://" in rest:
        return None
    host, _, port = rest.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise SpecError(f"--scheduler {scheduler}: expected tcp://HOST:PORT")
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
        from .budget import env_limit
        timeout_s = env_limit("WCOPT_DASK_HANDSHAKE_S", HANDSHAKE_S)
    try:
        with socket.create_connection(address, timeout=timeout_s) as sock:
            sock.settimeout(timeout_s)
            head = _recv_exactly(sock, 8)
            (size,) = struct.unpack("<Q", head)
            if not 8 <= size <= 1 << 20:
                raise SpecError(f"--scheduler {scheduler}: the service there is not a dask scheduler "
                                f"(it began with {head!r})")
            _recv_exactly(sock, size)
            return size
    except (socket.timeout, TimeoutError):
        raise SpecError(f"--scheduler {scheduler}: no dask handshake within {timeout_s:g} s "
                        "(is it a dask scheduler?)") from None
    except OSError as exc:
        raise SpecError(f"--scheduler {scheduler}: cannot connect to a dask scheduler: "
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

    def __init__(self, workers: int, scheduler: str | None):
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise SpecError("--backend dask needs dask.distributed: pip install 'wcopt[dask]' "
                            "(or pip install 'dask[distributed]')") from None
        self.spec, self.cluster, self.workers = None, None, workers
        if scheduler:
            probe_scheduler(scheduler)
            try:
                self.client = Client(scheduler, timeout="20s")
            except (OSError, ValueError, TypeError) as exc:   # TimeoutError is an OSError
                raise SpecError(f"--scheduler {scheduler}: cannot connect to a dask scheduler: "
                                f"{type(exc).__name__}: {exc}") from None
        else:
            self.cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                        dashboard_address=None, silence_logs=logging.ERROR)
            self.client = Client(self.cluster)

    def __call__(self, tasks, on_result):
        return self.map(solve_family_task, tasks, ordered=False)

    def map(self, fn, items, ordered: bool = True):
        """``fn(spec, item)`` for every item as dask tasks; results in item order, or as they come."""
        from dask.distributed import as_completed
        try:
            self.client.wait_for_workers(1, timeout=60)
        except (TimeoutError, OSError):
            raise SpecError(f"dask scheduler {self.client.scheduler.address}: no worker joined within 60 s") from None
        self.workers = len(self.client.scheduler_info().get("workers", {}))
        spec_f = self.client.scatter(self.spec, broadcast=True)
        # a task whose worker dies is rescheduled by the scheduler (its allowed-failures setting);
        # a task that raises is not retried: the error is deterministic, and reported once
        futures = self.client.map(fn, [spec_f] * len(items), items, pure=False)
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
