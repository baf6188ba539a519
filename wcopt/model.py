"""Model definitions and the loader for model files given by path.

A model file (for example ``models/paper_linear.py``) defines a function,
``build`` by default, that returns a :class:`LinearModel`. Campaigns and the
CLI name it as ``path/to/file.py`` or ``path/to/file.py:function``.
``wcopt`` never imports the ``models/`` folder as a package.
"""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import importlib.util
import io
import math
import os
import re
import signal
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from .errors import ModelError
from .filters import FilterBank
from .plant import Plant

__all__ = ["LinearModel", "load_model", "load_linear_model", "import_model_file", "model_bundle", "bundle_sha",
           "parse_model_ref", "split_model_ref", "fence", "lingering_threads", "model_exit_handlers"]


@dataclass(frozen=True, slots=True)
class LinearModel:
    """A parametrized linear plant and the residual filter bank that watches it.

    Parameters
    ----------
    name : str
        Label for reports.
    parameters : mapping of str to float
        Nominal parameter values (units in ``parameter_units``).
    parameter_units : mapping of str to str
        Unit of each parameter.
    make_plant : callable
        ``make_plant(**parameters) -> Plant``.
    make_filter : callable
        ``make_filter(**parameters) -> FilterBank``; always called with the
        nominal parameters, since the filter cannot know the true plant.
    designed : tuple of tuple of int
        Designed fault-signature matrix S-bar, shape (n_residuals, n_faults),
        entries in {-1, 0, 1}.
    alpha, beta, gamma : float
        Default Narendra evaluation weights (eq. 16); ``gamma`` in 1/s.
    thresholds : tuple of float
        Reference thresholds J_th, one per residual (in the residual's unit).
    noise_std : mapping of str to float
        Standard deviation of each noise input, in that input's unit.
    residual_units : tuple of str
        Unit of each residual.
    parameter_bounds : mapping of str to (float, float)
        Admissible [lower, upper] of a parameter a campaign may vary
        (default: any finite value).
    sample_time_s : float
        Sample time of the discretization and of the residuals [s].
    references : mapping of str to tuple of tuple of int
        Signature matrices to compare with the AFSM in ``wcopt signatures``
        (e.g. a paper's), by label; columns the plant's faults.
    """

    name: str
    parameters: Mapping[str, float]
    parameter_units: Mapping[str, str]
    make_plant: Callable[..., Plant] = field(repr=False)
    make_filter: Callable[..., FilterBank] = field(repr=False)
    designed: tuple
    alpha: float
    beta: float
    gamma: float
    thresholds: tuple
    noise_std: Mapping[str, float]
    residual_units: tuple
    parameter_bounds: Mapping[str, tuple] = field(default_factory=dict)
    sample_time_s: float = 0.01
    references: Mapping[str, tuple] = field(default_factory=dict)

    def __post_init__(self):
        check_parameters(self.parameters, known=self.parameters)

    def with_parameters(self, overrides: Mapping[str, float] | None) -> Mapping[str, float]:
        """Nominal parameters updated with validated overrides."""
        params = dict(self.parameters)
        if overrides:
            check_parameters(overrides, known=self.parameters)
            params.update({k: float(v) for k, v in overrides.items()})
        return params

    def plant(self, **overrides) -> Plant:
        """The plant at the nominal parameters with some overridden."""
        params = self.with_parameters(overrides)
        with fence():      # the model's own code
            return self.make_plant(**params)

    def filter_bank(self, **overrides) -> FilterBank:
        """The filter bank designed at the nominal parameters (with overrides)."""
        params = self.with_parameters(overrides)
        with fence():
            return self.make_filter(**params)


def check_parameters(values: Mapping[str, float], known: Mapping[str, float]) -> None:
    """Reject unknown names and non-finite values, naming the parameter."""
    for k, v in values.items():
        if k not in known:
            raise ModelError(f"unknown model parameter {k!r}; known: {sorted(known)}")
        try:
            fv = float(v)
        except (TypeError, ValueError):
            raise ModelError(f"model parameter {k!r} = {v!r} is not a number") from None
        if not math.isfinite(fv):
            raise ModelError(f"model parameter {k!r} = {v!r} is not finite")


def parse_model_ref(ref: str, base: Path | None = None) -> tuple[Path, str]:
    """Split ``path.py[:function]`` into an absolute path and a function name.

    A ``:`` may appear in the path (a folder ``run:2``): only the last one
    can start the function, when what follows is a Python name (no ``/``) and
    the whole text is not itself an existing file.

    Parameters
    ----------
    ref : str
        ``path/to/file.py`` or ``path/to/file.py:function``.
    base : Path, optional
        Folder that a relative path is taken from (default: the working dir).

    Returns
    -------
    path : Path
        The model file, absolute.
    function : str
        The function to call (default ``build``).
    """
    path_s, func = split_model_ref(ref, base)
    if not path_s.strip():     # '' or ':build': the working directory is no model file
        raise ModelError(f"{str(ref)!r}: no model file given (expected path/to/file.py[:function])")
    return _absolute(path_s, base), (func or "build")


def split_model_ref(ref: str, base: Path | None = None) -> tuple[str, str]:
    """``(path text, function or "")`` of ``path.py[:function]``, as :func:`parse_model_ref` splits it."""
    text = str(ref)
    head, sep, tail = text.rpartition(":")
    named = tail == "" or tail.isidentifier() or ("/" not in tail and _absolute(head, base).is_file())
    if not sep or not named:
        return text, ""               # no function: any ':' belongs to the path
    if tail and _absolute(text, base).is_file() and not _absolute(head, base).is_file():
        return text, ""               # a file named 'x.py:build' itself
    return head, tail


def _absolute(path_s: str, base: Path | None) -> Path:
    path = Path(path_s)
    if base is not None and not path.is_absolute():
        path = Path(base) / path
    return path.resolve()


def model_bundle(model_path: Path) -> tuple[tuple[str, str], ...]:
    """The model file and the sibling Python files it uses, as sorted ``(name, source)`` pairs.

    A model may import its siblings (``elevator_nonlinear.py`` loads
    ``rcam_aircraft.py``). A sibling ``name.py`` belongs to the bundle when
    ``name`` appears as a word in the source of a file already in it (an
    ``import name``, or a path string), so unrelated files in the folder do
    not. The bundle is what a worker needs to rebuild the model without the
    driver's files, and its hash is what ties a store to the model.
    """
    model_path = Path(model_path)
    siblings = {f.stem: f for f in model_path.parent.glob("*.py") if f != model_path}
    texts = {model_path.name: _source(model_path)}
    todo = [texts[model_path.name]]
    while todo:
        src = todo.pop()
        for stem, f in siblings.items():
            if f.name not in texts and re.search(rf"\b{re.escape(stem)}\b", src):
                texts[f.name] = _source(f)
                todo.append(texts[f.name])
    return tuple(sorted(texts.items()))


def _source(path: Path) -> str:
    """A model file's source: UTF-8 text of bounded size (:func:`wcopt.untrusted.read_text`), as ModelError."""
    from .errors import SpecError
    from .untrusted import read_text
    try:
        return read_text(path, "Python model file")
    except SpecError as exc:
        raise ModelError(str(exc)) from None


def bundle_sha(bundle) -> str:
    """SHA-256 of a :func:`model_bundle`."""
    h = hashlib.sha256()
    for name, text in bundle:
        h.update(name.encode() + b"\0" + text.encode() + b"\0")
    return h.hexdigest()


#: Longest a model file may take to import, or its function to build [s] (``WCOPT_MODEL_TIMEOUT``).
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
    from .untrusted import printable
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
    from .budget import env_limit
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


def import_model_file(path: Path):
    """Import a model file by path, once per content of its bundle (an edit imports it afresh)."""
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"{path}: model file not found")
    digest = hashlib.sha1(str(path).encode() + bundle_sha(model_bundle(path)).encode()).hexdigest()[:12]
    name = f"wcopt_model_{digest}"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, path)
        if spec is None or spec.loader is None:
            raise ModelError(f"{path}: not a Python file")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module   # before it runs: dataclasses look their module up
        keep, sys.dont_write_bytecode = sys.dont_write_bytecode, True    # no __pycache__ beside a model file
        try:
            with _guarded(f"{path}: import"):
                spec.loader.exec_module(module)
        except ModelError:
            del sys.modules[name]
            raise
        finally:
            sys.dont_write_bytecode = keep
    return sys.modules[name]


def _build(ref: str, base: Path | None):
    path, func = parse_model_ref(ref, base)
    builder = getattr(import_model_file(path), func, None)
    if not callable(builder):
        raise ModelError(f"{path}: has no function {func!r}")
    try:
        with _guarded(f"{path}:{func}"):
            model = builder()
    except ModelError as exc:
        text = str(exc)
        raise ModelError(text if text.startswith(f"{path}:{func}") else f"{path}:{func}: {text}") from None
    return model, f"{path}:{func}"


def load_linear_model(ref: str, base: Path | None = None, command: str = "this command") -> LinearModel:
    """Load a :class:`LinearModel` from ``path/to/file.py[:function]`` (default ``build``).

    Raises
    ------
    ModelError
        With the path named, if the file is missing, does not import, lacks
        the function, returns something else or is inconsistent.
    """
    model, where = _build(ref, base)
    if not isinstance(model, LinearModel):
        raise ModelError(f"{where} returned {type(model).__name__}: {command} needs a linear model "
                         f"(a function returning wcopt.model.LinearModel; name it as FILE.py:function)")
    return _checked_linear(model, where)


def _checked_linear(model: LinearModel, where: str) -> LinearModel:
    """``model`` built once at nominal, so that a broken one fails here, by name."""
    from .contract import designed_problems, text_problems
    with _guarded(where):      # the model's own code: its plant and its filters
        plant = model.plant()
        bank = model.filter_bank()
    try:
        bank.check_against(plant)
    except ModelError as exc:
        raise ModelError(f"{where}: {exc}") from None
    designed = np.asarray(model.designed, dtype=object)
    if designed_problems(designed):
        raise ModelError(f"{where}: {designed_problems(designed)[0]}")
    if designed.shape != (bank.n_residuals, len(plant.inputs["f"])):
        raise ModelError(f"{where}: designed matrix has shape {designed.shape}, expected "
                         f"({bank.n_residuals}, {len(plant.inputs['f'])})")
    if len(model.thresholds) != bank.n_residuals:
        raise ModelError(f"{where}: {len(model.thresholds)} thresholds for {bank.n_residuals} residuals")
    ts = model.sample_time_s
    if isinstance(ts, bool) or not isinstance(ts, (int, float)) or not 0 < ts < math.inf:
        raise ModelError(f"{where}: sample_time_s must be a finite number > 0 [s], got {ts!r}")
    bad_std = {k: v for k, v in dict(model.noise_std).items()
               if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or not 0 <= v < math.inf}
    if bad_std:
        raise ModelError(f"{where}: noise_std must be finite numbers >= 0, got {bad_std}")
    problems = text_problems([("residual", n) for n in bank.residuals] + [("fault", n) for n in plant.inputs["f"]]
                             + [("unit", u) for u in model.residual_units])
    if problems:
        raise ModelError(f"{where}: " + "; ".join(problems))
    return model


def load_model(ref: str, base: Path | None = None):
    """Load any model through the contract (:mod:`wcopt.contract`).

    Parameters
    ----------
    ref : str
        ``path/to/file.py[:function]`` (default function ``build``).
    base : Path, optional
        Folder that a relative path is taken from (default: the working dir).

    Returns
    -------
    NonlinearModel or LinearAdapter
        A :class:`~wcopt.model.LinearModel` comes wrapped in
        :class:`wcopt.adapter.LinearAdapter` (its ``linear`` attribute).

    Raises
    ------
    ModelError
        Naming the file, for a missing file, an import error, a missing
        function or a model that breaks the contract.
    """
    from .contract import check_model
    from .nonlinear import NonlinearModel
    model, where = _build(ref, base)
    if isinstance(model, LinearModel):
        from .adapter import LinearAdapter
        model = LinearAdapter(_checked_linear(model, where))
    elif not isinstance(model, NonlinearModel):
        raise ModelError(f"{where} returned {type(model).__name__}, expected a wcopt.model.LinearModel or "
                         f"wcopt.nonlinear.NonlinearModel")
    check_model(model, where)
    return model
