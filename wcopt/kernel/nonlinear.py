"""Batched nonlinear simulation: casadi model, generated lock-step kernel.

A :class:`NonlinearModel` is written once in casadi as three SX functions:

* ``init(p) -> (xc0, xd0)``: initial continuous and discrete states, a
  steady state (trim) of the nominal, fault-free, command-free loop;
* ``sample(xc, xd, e, p, t) -> (xd_next, hold, r)``: what the flight
  computer does every FDI frame at time ``t``: sample the sensors (with
  the standard normals ``e``, scaled by the model by ``noise_scale``), run
  the residual filter and the control law; ``hold`` are the inputs held on
  the plant until the next frame. A model that declares ``measured``
  signals returns them as a fourth output ``m``;
* ``substep(xc, hold, p, t) -> (xc_next, stall)``: one fixed integration step
  (RK4) of the continuous plant; ``stall`` counts stalled evaluations.

The evaluation of eq. (16) is wcopt's, not the model's: the kernels run
:func:`wcopt.kernel.evaluation.kernel_functions` of these, which append one
integral state per residual and compute theta from ``r`` with the
campaign's ``alpha``, ``beta``, ``gamma`` (added to the parameters when the
model does not name them). A model's ``p`` is the first
``sample.size1_in(3)`` kernel parameters.

:class:`BatchSimulator` generates Python from the SX graphs
(:mod:`wcopt.codegen`) and runs N scenarios through one time loop:
``n_frames`` frames of ``n_substeps`` substeps each. Three engines run the
same generated operations:

* ``"lanes"``: compiled SIMD lane kernel (:mod:`wcopt.lanes`): blocks of L
  scenarios as the lanes of packed vector instructions, parameter-only work
  hoisted out of the time loop, elementary functions from
  :mod:`wcopt.vecmath`; parallel over blocks; the default;
* ``"numba"``: the scalar kernel, parallel over scenarios (``prange``), one
  scenario's state in registers/stack, libm's elementary functions;
* ``"numpy"``: vectorized across scenarios (the reference; no numba needed).

The engines agree to about 1e-11 relative (``lanes`` differs from the other
two by the few ulp of its elementary functions); each is bit-identical run
to run, in every process, whatever the batch. :func:`kernel_identity`
names the code that computed a result, for the store's hash.

Noise is counter-based (:mod:`wcopt.rng`), keyed by (seed, frame, channel):
nothing grows with the horizon. Only per-scenario summaries are kept unless
traces are asked for.
"""

from __future__ import annotations

import hashlib
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import casadi as ca
import numpy as np

from wcopt.kernel.evaluation import (EVALUATION_PARAMETERS, KernelFunctions, check_weights, kernel_functions,
                                    structure_problems)
from wcopt.kernel.occupancy import KernelCalls, lane_calls, lane_split, note_calls
from wcopt.kernel.codegen import SOURCE_HEADER, compile_function, generate_source, import_source
from wcopt.errors import ModelError, SimulationError, SpecError
from wcopt.model.base import Model, positional
from wcopt.model.contract import (BatchOutput, Declaration, Scenario, check_batch, check_diverged,  # noqa: F401
                                  parameter_matrix)  # Declaration, parameter_matrix: importable here as before
from wcopt.kernel.rng import normal_array, normal_scalar

__all__ = ["NonlinearModel", "BatchSimulator", "BatchOutput", "Scenario", "kernel_identity", "ENGINES"]

#: The engines of :class:`BatchSimulator`, the default first.
ENGINES = ("lanes", "numba", "numpy")


@positional("name", "init", "sample", "substep", "param_names", "param_defaults", "param_units", "noise_names",
            "frame_s", "n_substeps", "residuals", "faults", "designed", "thresholds", "residual_units", "declaration",
            "validate")
@dataclass(frozen=True, kw_only=True)
class NonlinearModel(Model):
    """A nonlinear closed-loop model for the batched simulator.

    The fields of every model (``name``, ``param_names``, ``param_defaults``,
    ``param_units``, ``frame_s``, ``residuals``, ``faults``, ``designed``,
    ``thresholds``, ``residual_units``, ``declaration``) are
    :class:`~wcopt.model.base.Model`'s; the constructor takes them, and
    those below, by keyword or in the order ``name, init, sample, substep,
    param_names, param_defaults, param_units, noise_names, frame_s,
    n_substeps, residuals, faults, designed, thresholds, residual_units,
    declaration, validate``.

    Attributes
    ----------
    init, sample, substep : casadi.Function
        The SX functions described in the module docstring.
    noise_names : tuple of str
        Channels of ``e`` (standard normals).
    n_substeps : int
        Plant integration steps per frame.
    validate : callable, optional
        ``validate(P, param_names, duration_s)`` raises
        :class:`~wcopt.errors.SpecError` naming the scenario for a
        scenario the model cannot run (e.g. a fault onset after the horizon).
    measured : tuple of str
        Signals the flight software measures, returned by ``sample`` as its
        fourth output (e.g. the command), for adaptive thresholds.
    measured_units : tuple of str
        Their units.
    rest_note : str
        Why a nominal, noise-free, fault-free, command-free run does not
        leave every residual at zero (empty: it must, checked at load).
    rest_tolerance : tuple of float, optional
        Largest ``|r_j|`` of that run that counts as zero, per residual, in
        its unit (default: :data:`wcopt.kernel.rest.REST_RELATIVE` of the
        reference threshold).
    adaptive : tuple of AdaptiveSlot
        Adapted residuals (``theta_j - c theta_rho``, :mod:`wcopt.kernel.evaluation`):
        an adapted model's ``residuals`` are these columns. Set by
        :func:`wcopt.adaptive.model.adapted`, never by a model file.
    base_residuals : tuple of str
        An adapted model's own residuals (what ``sample`` returns).

    Raises
    ------
    ModelError
        The functions disagree with each other or with the names (sizes of
        states, holds, noise, residuals; a residual that depends on no
        measurement; a ``sample`` that still returns theta).
    """

    init: ca.Function = field(repr=False)
    sample: ca.Function = field(repr=False)
    substep: ca.Function = field(repr=False)
    noise_names: tuple
    n_substeps: int
    validate: Callable | None = field(default=None, repr=False, compare=False)
    measured: tuple = ()
    measured_units: tuple = ()
    rest_note: str = ""
    rest_tolerance: tuple | None = None
    adaptive: tuple = ()
    base_residuals: tuple = ()

    def __post_init__(self):
        names, defaults, units = list(self.param_names), dict(self.param_defaults), dict(self.param_units)
        for name, default, unit in EVALUATION_PARAMETERS:
            if name not in names:
                names.append(name)
                defaults.setdefault(name, default)
                units.setdefault(name, unit)
        object.__setattr__(self, "param_names", tuple(names))
        object.__setattr__(self, "param_defaults", defaults)
        object.__setattr__(self, "param_units", units)
        base = self.base_residuals if self.adaptive else self.residuals      # the model's own residuals
        problems = structure_problems(self.init, self.sample, self.substep, names, self.noise_names,
                                      base, self.measured)
        if len(self.measured_units) != len(self.measured):
            problems.append(f"{len(self.measured_units)} measured_units for {len(self.measured)} measured signals")
        if problems:
            raise ModelError("; ".join(problems))

    @property
    def kernel_functions(self) -> KernelFunctions:
        """The functions the kernels run: the model's, with wcopt's evaluation (eq. 16) added."""
        fns = self.__dict__.get("_kernel_functions")
        if fns is None:
            fns = kernel_functions(self.init, self.sample, self.substep, self.param_names, self.frame_s,
                                   self.adaptive)
            self.__dict__["_kernel_functions"] = fns
        return fns

    def simulator(self, engine: str | None = None) -> "BatchSimulator":
        """The batched evaluation of the contract (:class:`BatchSimulator`)."""
        return BatchSimulator(self, engine)

    def kernel_identity(self, engine: str | None = None) -> str:
        """:func:`kernel_identity` of this model."""
        return kernel_identity(self, engine)


# The batched kernel, as module source: written next to the model's generated
# functions into one file of the kernel cache, so numba's on-disk cache serves
# it to every later process (dask and loky workers, the report, a resume)
# instead of a fresh 8-s compile. error_model="numpy": no zero-division branches
# in the straight-line code; fastmath contract/arcp/nsz only (fused
# multiply-adds, reciprocals), never nnan/ninf, so a diverging state still
# shows as non-finite.
# Its text names wcopt.rng, the flat path of before the layers (served by wcopt._package): the text is
# part of the kernel's identity and so of every store's hash, and nonlinear stores keep resuming.
_KERNEL_SOURCE = """
import numba
from wcopt.rng import normal_scalar as _rng

_jit = numba.njit(cache=True, error_model="numpy", fastmath={"contract", "arcp", "nsz"})
init_j = _jit(init_f)
sample_j = _jit(sample_f)
substep_j = _jit(substep_f)


@numba.njit(parallel=True, error_model="numpy", cache=True)
def kernel(P, seeds, n_frames, n_sub, dt, h, k_win0, k_win1, thr, traces,
           sup, sup_k, wmin, wmin_k, wend, first_k, stall, diverged, tr_r, tr_th):
    N = P.shape[0]
    for b in numba.prange(N):
        p = P[b].copy()
        xc = np.zeros(NC)
        xd = np.zeros(ND)
        xc2 = np.zeros(NC)
        xd2 = np.zeros(ND)
        hold = np.zeros(NH)
        e = np.zeros(NE)
        r = np.zeros(NR)
        th = np.zeros(NR)
        st = np.zeros(1)
        tt = np.zeros(1)
        init_j(p, xc, xd)
        for j in range(NR):
            sup[b, j] = -np.inf
            wmin[b, j] = np.inf
            wmin_k[b, j] = -1
            wend[b, j] = np.nan
            first_k[b, j] = -1
        n_stall = 0
        bad = False
        for k in range(n_frames):
            for c in range(NE):
                e[c] = _rng(seeds[b], k, c)
            tt[0] = k * dt
            sample_j(xc, xd, e, p, tt, xd2, hold, r, th)
            for j in range(NR):
                v = th[j]
                if v > sup[b, j]:
                    sup[b, j] = v
                    sup_k[b, j] = k
                if k >= k_win0[b] and k <= k_win1[b]:
                    if v < wmin[b, j]:
                        wmin[b, j] = v
                        wmin_k[b, j] = k
                    if k == k_win1[b]:
                        wend[b, j] = v
                if first_k[b, j] < 0 and v >= thr[b, j]:
                    first_k[b, j] = k
                if traces:
                    tr_r[b, j, k] = r[j]
                    tr_th[b, j, k] = v
            xd[:] = xd2
            for i in range(n_sub):
                tt[0] = k * dt + i * h
                substep_j(xc, hold, p, tt, xc2, st)
                n_stall += int(st[0])
                xc[:] = xc2
            finite = True
            for i in range(NC):
                if not math.isfinite(xc[i]):
                    finite = False
            if not finite:
                bad = True
                break
        stall[b] = n_stall
        diverged[b] = bad
"""


def _dims(model: NonlinearModel) -> tuple:
    """(n_xc, n_xd, n_hold, n_noise, n_residuals)."""
    k = model.kernel_functions
    return (k.init.size1_out(0), k.init.size1_out(1), k.sample.size1_out(1), k.sample.size1_in(2),
            k.sample.size1_out(2))


def _file_digest(module) -> str:
    return hashlib.sha256(Path(module.__file__).read_bytes()).hexdigest()[:16]


#: Lanes of the second lane kernel, which runs what is left of a batch after its blocks of
#: :data:`wcopt.lanes.LANES` (a search evaluates a point or two at a time: 64 lanes would be
#: mostly padding). Its results are bit-identical to the wide kernel's (tested): one vector of
#: 8 doubles per statement, the same instructions per lane. Narrower kernels are not (LLVM then
#: emits scalar code, with other contractions).
SMALL_LANES = 8


#: What a lane kernel's header says of wcopt.codegen: the digest its file had when its generator last
#: changed. The kernel's text carries every change of the generator (a kernel calls nothing in
#: wcopt.codegen when it runs), so later edits of that file that leave the text as it was (its cache
#: code, issue 18) keep the kernel's identity, and stores keyed by it resume.
_CODEGEN_MARK = "66c31bd3f103881d"


def _kernel_text(model: NonlinearModel, engine: str, lanes_n: int | None = None) -> tuple:
    """(module source, file stem, LLVM options) of a model's compiled kernel (``lanes_n``: lane width)."""
    import numba

    from wcopt.kernel import lanes
    from wcopt.kernel import rng
    from wcopt.kernel import vecmath
    dims = _dims(model)
    fns = model.kernel_functions
    # numba does not see edits to functions a cached one calls: the sources of the noise generator
    # and the elementary functions and the numba version are part of the file's hash; one file per
    # kind of CPU, so that a kernel cache shared by a cluster's nodes never serves a node code
    # built for another CPU (numba would recompile it in-process)
    label = "batched" if engine == "numba" else engine     # the scalar kernel's file as it always was
    head = (f"# wcopt {label} kernel of model {model.name!r}; wcopt.rng {_file_digest(rng)}; "
            f"numba {numba.__version__}; cpu {_host_cpu()}\n")
    if engine == "lanes":
        head += (f"# {vecmath.VERSION} {_file_digest(vecmath)}; codegen {_CODEGEN_MARK}; "
                 f"llvm {' '.join(lanes.LLVM_OPTIONS)}\n")
        n = lanes.LANES if lanes_n is None else int(lanes_n)
        return head + lanes.lane_kernel_source(model, dims, n), f"lanes{n}", lanes.LLVM_OPTIONS
    text = (head + SOURCE_HEADER + "NC, ND, NH, NE, NR = {}, {}, {}, {}, {}\n".format(*dims)
            + f"NP = {len(model.param_names)}\n\n"
            + "\n".join(generate_source(f, "scalar", name=n) for f, n in
                        ((fns.init, "init_f"), (fns.sample, "sample_f"), (fns.substep, "substep_f")))
            + _KERNEL_SOURCE)
    return text, "batch", ()


def kernel_identity(model: NonlinearModel, engine: str | None = None) -> str:
    """Short name of the code that computes a model's results, for a store's hash.

    Two results computed under the same identity are bit-identical; a change
    of engine, lane width, elementary functions, generated code, numba or CPU
    changes it (without compiling anything).

    Parameters
    ----------
    model : NonlinearModel
        The model.
    engine : {"lanes", "numba", "numpy"}, optional
        Default: :class:`BatchSimulator`'s default on this machine.

    Returns
    -------
    str
        E.g. ``"lanes L64 vecmath-1 sapphirerapids 3f2a9c01d4e5b6a7"``: engine, lane
        width, elementary functions, CPU, digest of the kernel's source.
    """
    engine = _engine(engine)
    if engine == "numpy":
        from wcopt.kernel import rng
        k = model.kernel_functions
        src = "".join(generate_source(f, "numpy") for f in (k.init, k.sample, k.substep))
        digest = hashlib.sha256((src + _file_digest(rng) + np.__version__).encode()).hexdigest()[:16]
        return f"numpy libm numpy-{np.__version__} {_host_cpu().split()[0]} {digest}"
    from wcopt.kernel import lanes
    from wcopt.kernel import vecmath
    text = _kernel_text(model, engine)[0]
    if engine == "lanes":
        text += _kernel_text(model, engine, SMALL_LANES)[0]
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    what = f"L{lanes.LANES}+{SMALL_LANES} {vecmath.VERSION}" if engine == "lanes" else "scalar libm"
    return f"{engine} {what} {_host_cpu().split()[0]} {digest}"


def _load_kernel(model: NonlinearModel, engine: str, lanes_n: int | None = None) -> Callable:
    """A model's compiled kernel, always as loaded from numba's disk cache.

    Freshly compiled and cache-loaded ``parallel=True`` code are optimized
    differently by numba and can differ in the last bit (measured on the
    elevator model; numba issue 10617), and a process that has compiled the
    kernel keeps running its fresh code even after reloading it. So that
    every process (each worker, every resume, a witness replay) computes the
    same bits, the kernel is compiled only in a short-lived child process,
    which writes the cache; this process then loads it. That compile takes
    tens of seconds: it is announced on stderr with its expected duration
    (from the seconds per 1,000 characters of kernel source that the last
    compile into this cache measured, else 0.24 s, as measured on a 2-core
    machine: elevator model 70,000 characters, 15 s; EMA 33,000, 9 s), and
    its actual one.
    """
    import warnings

    text, stem, options = _kernel_text(model, engine, lanes_n)
    module = import_source(text, stem)
    if not module.kernel.signatures and not _kernel_is_cached(module):
        _compile_announced(model, module, stem, text, options, engine)
    if not _warm(module):
        warnings.warn("numba could not cache the batched kernel (is the kernel cache folder writable? see "
                      "WCOPT_CACHE); this process runs freshly compiled code, which may differ in the last bit "
                      "from processes that load it from a cache", RuntimeWarning, stacklevel=3)
    return module.kernel


def _compile_announced(model: NonlinearModel, module, stem: str, text: str, options, engine: str) -> None:
    """Compile a kernel in a child, announcing it on stderr (unless ``WCOPT_QUIET`` is set) with its expected duration."""
    import os
    import time

    quiet = bool(os.environ.get("WCOPT_QUIET"))
    rate_file = Path(module.__file__).parent / "compile_s_per_kchar.txt"
    try:
        rate = float(rate_file.read_text())
        measured = 0 < rate < 1e3
    except (OSError, ValueError):
        measured = False
    rate = rate if measured else 0.24
    what = f"{stem.removeprefix('lanes')}-lane" if engine == "lanes" else "batched"
    if not quiet:
        print(f"wcopt: compiling the {what} kernel of model {model.name!r} (once; about "
              f"{max(1.0, rate * len(text) / 1000):.0f} s{' on this machine' if measured else ''}) ...",
              file=sys.stderr, flush=True)
    start = time.perf_counter()
    _compile_in_child(module.__file__, stem, text, options)
    took = time.perf_counter() - start
    if not quiet:
        print(f"wcopt: ... done in {took:.0f} s", file=sys.stderr, flush=True)
    try:
        rate_file.write_text(f"{1000 * took / len(text):.4g}\n")
    except OSError:
        pass      # the next estimate is wcopt's own figure


def _host_cpu() -> str:
    """This machine's CPU name and a digest of its features, as numba's code generator sees them."""
    try:
        import llvmlite.binding as llvm
        features = llvm.get_host_cpu_features().flatten()
        return f"{llvm.get_host_cpu_name()} {hashlib.sha256(features.encode()).hexdigest()[:12]}"
    except Exception:   # pragma: no cover - an llvmlite without these calls
        import platform
        return platform.machine()


def _kernel_is_cached(module) -> bool:
    """Whether numba's disk cache holds an index for the module's kernel."""
    path = getattr(getattr(module.kernel, "_cache", None), "cache_path", None)
    tag = f"py{sys.version_info.major}{sys.version_info.minor}"
    if not path:
        return False
    return any(Path(path).glob(f"{Path(module.__file__).stem}.kernel-*.{tag}.nbi"))


def _compile_in_child(path: str, stem: str, text: str, llvm_options=()) -> None:
    """Compile a kernel file in a child process, which writes numba's disk cache.

    ``llvm_options`` (e.g. ``-force-vector-width=8``) are set in the child
    only: they shape the cached machine code and nothing else in this process.
    The child gets the kernel's source ``text`` on its stdin (never the
    file's bytes), imports it as this process did (:func:`wcopt.codegen.import_source`:
    same cache, same file, same module name: numba's cache records the module
    by name), and writes its cache files with mode 0600 (umask 077).
    """
    import os
    import subprocess

    root = str(Path(__file__).resolve().parents[2])
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([root, os.environ.get("PYTHONPATH", "")]),
               WCOPT_CACHE=str(Path(path).parents[1]))
    code = ("import os, sys\nos.umask(0o077)\nimport llvmlite.binding as llvm\n"
            "for o in sys.argv[2:]:\n    llvm.set_option('', o)\n"
            "from wcopt.kernel.codegen import import_source\n"
            "from wcopt.kernel.nonlinear import _warm\n"
            "_warm(import_source(sys.stdin.buffer.read().decode('utf-8'), sys.argv[1]))\n")
    res = subprocess.run([sys.executable, "-c", code, stem, *llvm_options], env=env, input=text.encode("utf-8"),
                         capture_output=True)
    if res.returncode != 0:
        raise SimulationError(f"compiling the batched kernel {path} failed:\n"
                              f"{res.stderr.decode('utf-8', 'replace')[-3000:]}")


def _warm(module) -> bool:
    """Call the kernel once on an empty horizon; True if it came from the disk cache."""
    kernel, NR = module.kernel, module.NR
    if not kernel.signatures:
        i64, f64 = np.zeros(1, dtype=np.int64), np.zeros((1, NR))
        i64_2 = np.zeros((1, NR), dtype=np.int64)
        kernel(np.zeros((1, module.NP)), i64.copy(), 0, 1, 0.01, 0.001, i64.copy(), i64.copy(), f64.copy(), False,
               f64.copy(), i64_2.copy(), f64.copy(), i64_2.copy(), f64.copy(), i64_2.copy(), i64.copy(),
               np.zeros(1, dtype=np.bool_), np.zeros((0, 0, 0)), np.zeros((0, 0, 0)))
    return sum(kernel.stats.cache_hits.values()) > 0


def _engine(engine: str | None) -> str:
    """The engine asked for, or the default; refuses unknown ones and numba engines without numba."""
    if engine is None:
        engine = "lanes" if normal_scalar is not None else "numpy"
    if engine not in ENGINES:
        raise SpecError(f"unknown engine {engine!r}; use one of {', '.join(ENGINES)}")
    if engine != "numpy" and normal_scalar is None:
        raise SpecError(f"engine {engine!r} needs numba installed (pip install numba)")
    return engine


def _threads() -> int:
    """Threads numba runs the lane kernels' blocks on (1 without numba)."""
    try:
        import numba
        return int(numba.get_num_threads())
    except ImportError:
        return 1


class BatchSimulator:
    """Runs many scenarios of a :class:`NonlinearModel` in lock-step.

    Parameters
    ----------
    model : NonlinearModel
        The model.
    engine : {"lanes", "numba", "numpy"}, optional
        ``lanes`` (SIMD lane kernel; default when numba is installed),
        ``numba`` (scalar compiled kernel) or the numpy reference vectorized
        across scenarios (default without numba).

    Attributes
    ----------
    identity : str
        :func:`kernel_identity` of the model and engine.
    kernel_calls : KernelCalls
        What :meth:`run` ran so far: calls, scenarios, full blocks of
        :data:`wcopt.kernel.lanes.LANES`, scenarios on the
        :data:`SMALL_LANES` kernel and their padding
        (:mod:`wcopt.kernel.occupancy`; counted only, never changes a result).
    """

    def __init__(self, model: NonlinearModel, engine: str | None = None):
        self.model = model
        self.engine = _engine(engine)
        self.dims = _dims(model)
        self._fns: tuple | None              # the numpy engine's three functions
        if self.engine == "numpy":
            k = model.kernel_functions
            self._fns = tuple(compile_function(f, "numpy") for f in (k.init, k.sample, k.substep))
            self._kernel = None
        else:
            self._fns = None
            self._kernel = _load_kernel(model, self.engine)
        self._small = _load_kernel(model, "lanes", SMALL_LANES) if self.engine == "lanes" else None
        self._identity: str | None = None
        self.kernel_calls = KernelCalls()

    @property
    def identity(self) -> str:
        """Short name of the code computing this simulator's results (:func:`kernel_identity`)."""
        if self._identity is None:
            self._identity = kernel_identity(self.model, self.engine)
        return self._identity

    def run(self, P: np.ndarray, seeds, duration_s: float, window_s=None, thresholds=None,
            traces: bool = False) -> BatchOutput:
        """Simulate a batch.

        Parameters
        ----------
        P : ndarray, shape (n_scenarios, n_params)
            Parameters (see :meth:`NonlinearModel.parameters`).
        seeds : array_like of int, shape (n_scenarios,)
            Noise seeds (scenarios with the same seed see the same noise).
        duration_s : float
            Horizon [s]; ``round(duration_s / frame_s) + 1`` frames.
        window_s : ndarray, shape (n_scenarios, 2), optional
            Detection window ``[start, end]`` [s] per scenario (nan: none).
        thresholds : array_like, shape (n_residuals,) or (n_scenarios, n_residuals)
            J_th for the first-fire times (default: the model's).
        traces : bool
            Keep r(t) and theta(t).

        Returns
        -------
        BatchOutput
        """
        m = self.model
        batch = check_batch(m, P, seeds, duration_s, window_s, thresholds)
        P, seeds, thr, k0, k1, n_frames = batch.P, batch.seeds, batch.thresholds, batch.k0, batch.k1, batch.n_frames
        check_weights(P, m.param_names)
        if m.validate is not None:
            m.validate(P, m.param_names, duration_s)
        N, nr, dt = P.shape[0], self.dims[4], float(m.frame_s)
        out = dict(sup=np.empty((N, nr)), sup_k=np.zeros((N, nr), dtype=np.int64), wmin=np.empty((N, nr)),
                   wmin_k=np.full((N, nr), -1, dtype=np.int64),
                   wend=np.empty((N, nr)), first_k=np.empty((N, nr), dtype=np.int64),
                   stall=np.zeros(N, dtype=np.int64), diverged=np.zeros(N, dtype=np.bool_))
        shape = (N, nr, n_frames) if traces else (0, 0, 0)
        tr_r, tr_th = np.zeros(shape), np.zeros(shape)
        h = dt / m.n_substeps
        if self._kernel is not None:
            for kernel, rows in self._blocks(N):
                tr = (tr_r[rows], tr_th[rows]) if traces else (tr_r, tr_th)
                kernel(P[rows], seeds[rows], n_frames, int(m.n_substeps), dt, h, k0[rows], k1[rows], thr[rows],
                       bool(traces), *(out[k][rows] for k in ("sup", "sup_k", "wmin", "wmin_k", "wend", "first_k",
                                                              "stall", "diverged")), *tr)
        else:
            self._run_numpy(P, seeds, n_frames, dt, h, k0, k1, thr, traces, out, tr_r, tr_th)
        self._count(N)
        return BatchOutput.from_frames(out["sup"], out["sup_k"], out["wmin"], out["wmin_k"], out["wend"],
                                       out["first_k"], out["stall"], out["diverged"], tr_r, tr_th, dt,
                                       n_frames)

    def _count(self, n: int) -> None:
        """Count a call of n scenarios: the blocks :meth:`_blocks` gave the lane kernels (else one call)."""
        from wcopt.kernel.lanes import LANES
        calls = lane_calls(n, LANES, SMALL_LANES, _threads()) if self._small is not None else KernelCalls(1, n)
        self.kernel_calls = self.kernel_calls + calls
        note_calls(calls)

    def _blocks(self, n: int):
        """(kernel, rows) covering a batch of n: wide blocks (:func:`lane_split`), then the rest on the narrow kernel."""
        from wcopt.kernel.lanes import LANES
        if self._small is None:
            return [(self._kernel, slice(0, n))]
        wide = lane_split(n, LANES, SMALL_LANES, _threads())
        return [(k, r) for k, r in ((self._kernel, slice(0, wide)), (self._small, slice(wide, n)))
                if r.stop > r.start]

    def _run_numpy(self, P, seeds, n_frames, dt, h, k0, k1, thr, traces, out, tr_r, tr_th):
        init_f, sample_f, substep_f = self._fns
        nc, nd, nh, ne, nr = self.dims
        N = P.shape[0]
        PT = np.ascontiguousarray(P.T)
        xc, xd = np.zeros((nc, N)), np.zeros((nd, N))
        init_f(PT, xc, xd)
        xc2, xd2, hold = np.zeros((nc, N)), np.zeros((nd, N)), np.zeros((nh, N))
        r, th, st = np.zeros((nr, N)), np.zeros((nr, N)), np.zeros((1, N))
        chan = np.arange(ne, dtype=np.uint64)[:, None]
        with np.errstate(all="ignore"):   # a diverging scenario is flagged below, not warned about
            self._numpy_loop(P, PT, seeds, n_frames, dt, h, k0, k1, thr, traces, out, tr_r, tr_th, chan,
                             xc, xd, xc2, xd2, hold, r, th, st)

    def _numpy_loop(self, P, PT, seeds, n_frames, dt, h, k0, k1, thr, traces, out, tr_r, tr_th, chan,
                    xc, xd, xc2, xd2, hold, r, th, st):
        _, sample_f, substep_f = self._fns
        N, nr = P.shape[0], self.dims[4]
        sup = np.full((N, nr), -np.inf)
        sup_k = np.zeros((N, nr), dtype=np.int64)
        wmin = np.full((N, nr), np.inf)
        wmin_k = np.full((N, nr), -1, dtype=np.int64)
        wend = np.full((N, nr), np.nan)
        first = np.full((N, nr), -1, dtype=np.int64)
        stall = np.zeros(N, dtype=np.int64)
        alive = np.ones(N, dtype=bool)
        for k in range(n_frames):
            e = normal_array(seeds[None, :], k, chan)
            sample_f(xc, xd, e, PT, np.full((1, N), k * dt), xd2, hold, r, th)
            v = th.T
            better = (v > sup) & alive[:, None]
            sup = np.where(better, v, sup)
            sup_k = np.where(better, k, sup_k)
            inwin = ((k >= k0) & (k <= k1) & alive)[:, None]
            lower = inwin & (v < wmin)
            wmin_k = np.where(lower, k, wmin_k)
            wmin = np.where(lower, v, wmin)
            wend = np.where(inwin & (k == k1)[:, None], v, wend)
            first = np.where((first < 0) & (v >= thr) & alive[:, None], k, first)
            if traces:
                tr_r[:, :, k] = r.T
                tr_th[:, :, k] = v
            xd, xd2 = xd2.copy(), xd
            for i in range(self.model.n_substeps):
                substep_f(xc, hold, PT, np.full((1, N), k * dt + i * h), xc2, st)
                stall += np.where(alive, st[0].astype(np.int64), 0)
                xc, xc2 = xc2.copy(), xc
            alive &= np.all(np.isfinite(xc), axis=0)
        out.update(sup=sup, sup_k=sup_k, wmin=wmin, wmin_k=wmin_k, wend=wend, first_k=first, stall=stall,
                   diverged=~alive)

    def check(self, output: BatchOutput, describe=lambda b: f"scenario {b}") -> None:
        """Raise :class:`SimulationError` naming the first diverged scenario."""
        check_diverged(output, describe)
