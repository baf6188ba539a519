"""Linear closed-loop simulation of plant, filter bank and evaluation inputs.

The plant is built at the scenario's parameters (a gain scaled by 0.75, or
set to 5.625 outright), the filter bank always at the nominal ones. Both are connected in
series (:func:`wcopt.filters.connect`) and discretized exactly for inputs
held over each sample interval (zero-order hold, ``scipy.linalg.expm`` of
the augmented matrix). Because the connection is discretized as one system,
an exact continuous-time decoupling (``u -> r`` identically zero) stays zero
to rounding.

Scenarios are simulated in batches: all scenarios with the same plant
parameters share one discretized system and one time loop over arrays of
shape ``(n_scenarios, n_states)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from scipy.linalg import expm

from wcopt.errors import SimulationError, SpecError
from wcopt.linear.filters import connect
from wcopt.linear.model import LinearModel
from wcopt.linear.signals import command_signal, fault_signal
from wcopt.linear.lti import StateSpace

__all__ = ["Command", "Fault", "Scenario", "Trajectory", "Simulator", "discretize",
           "simulate", "time_grid"]


@dataclass(frozen=True, slots=True)
class Command:
    """Command input of a scenario (see :func:`wcopt.signals.command_signal`).

    Attributes
    ----------
    kind : str
        ``none``, ``step``, ``doublet`` or ``samples``.
    amplitude : float
        In the command's unit (mm for the paper's actuator).
    onset_s : float
        Start [s].
    width_s : float
        Doublet pulse width [s].
    samples : tuple of float
        Values for ``kind="samples"``.
    sample_times_s : tuple of float
        Their times [s] (empty: one per sample time from 0).
    """

    kind: str = "none"
    amplitude: float = 0.0
    onset_s: float = 0.0
    width_s: float = 1.0
    samples: tuple = ()
    sample_times_s: tuple = ()

    def signal(self, t) -> np.ndarray:
        """u(t), shape (n_timepts,)."""
        return command_signal(self.kind, t, self.amplitude, self.onset_s, self.width_s,
                              self.samples or None, self.sample_times_s or None)[0]


@dataclass(frozen=True, slots=True)
class Fault:
    """One additive fault of a scenario (see :func:`wcopt.signals.fault_signal`).

    Attributes
    ----------
    name : str
        The plant's fault input, e.g. ``fs1`` or ``fa``.
    kind : str
        ``bias``, ``step``, ``ramp`` or ``drift``.
    amplitude : float
        In the fault's unit (``ramp``: unit/s).
    onset_s : float
        Onset time [s].
    duration_s : float
        ``bias``/``step``: duration [s] (inf: permanent).
    time_constant_s : float
        ``drift``: time constant [s].
    limit : float
        ``ramp``: cap on |f| in the fault's unit.
    """

    name: str
    kind: str
    amplitude: float
    onset_s: float
    duration_s: float = math.inf
    time_constant_s: float = 1.0
    limit: float = math.inf

    def signal(self, t) -> np.ndarray:
        """f(t), shape (n_timepts,)."""
        return fault_signal(self.kind, t, self.amplitude, self.onset_s, self.duration_s,
                            self.time_constant_s, self.limit)[0]


@dataclass(frozen=True, slots=True)
class Scenario:
    """One closed-loop scenario of the linear model.

    Attributes
    ----------
    scales : tuple of (str, float)
        Plant parameter scale factors, e.g. ``(("k", 1.25),)``; the filter
        keeps the nominal values.
    command : Command
        The command input.
    faults : tuple of Fault
        Faults acting (empty: fault-free).
    noise_seed : int
        Seed of the sensor noise (``numpy.random.default_rng``).
    noise_scale : float
        Multiplier of the model's noise standard deviations (0: no noise).
    parameters : tuple of (str, float)
        Plant parameters set to absolute values, e.g. ``(("k", 5.625),)``
        (in the model's units); a parameter may be scaled or set, not both.
    """

    scales: tuple = ()
    command: Command = field(default_factory=Command)
    faults: tuple = ()
    noise_seed: int = 0
    noise_scale: float = 0.0
    parameters: tuple = ()

    def describe(self) -> str:
        """One-line description for messages."""
        sc = ", ".join([f"{k}x{v:g}" for k, v in self.scales] + [f"{k}={v:.6g}" for k, v in self.parameters])
        sc = sc or "nominal"
        fl = "; ".join(f"{f.name} {f.kind} {f.amplitude:g} @ {f.onset_s:g}s" for f in self.faults) or "fault-free"
        return f"[{sc}; u {self.command.kind} {self.command.amplitude:g}; {fl}; noise x{self.noise_scale:g} seed {self.noise_seed}]"


def time_grid(duration_s: float, sample_time_s: float) -> np.ndarray:
    """Uniform grid ``0, T, ..., duration_s`` [s]."""
    if not (duration_s > 0 and sample_time_s > 0 and math.isfinite(duration_s)):
        raise SpecError(f"duration_s and sample_time_s must be > 0 (got {duration_s}, {sample_time_s})")
    n = int(round(duration_s / sample_time_s))
    if n < 1:
        raise SpecError("duration_s must be at least one sample_time_s")
    return np.arange(n + 1) * sample_time_s


def discretize(sys: StateSpace, sample_time_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretization ``(Ad, Bd)`` of ``x' = A x + B w``."""
    n, m = sys.n_states, sys.n_inputs
    M = np.zeros((n + m, n + m))
    M[:n, :n] = sys.A
    M[:n, n:] = sys.B
    E = expm(M * sample_time_s)
    return E[:n, :n], E[:n, n:]


@dataclass(frozen=True, slots=True)
class Trajectory:
    """Signals of one simulated scenario.

    Attributes
    ----------
    t : ndarray, shape (n_timepts,)
        Time [s].
    u : ndarray, shape (n_commands, n_timepts)
    f : ndarray, shape (n_faults, n_timepts)
    y : ndarray, shape (n_outputs, n_timepts)
    r : ndarray, shape (n_residuals, n_timepts)
    scenario : Scenario
    """

    t: np.ndarray
    u: np.ndarray
    f: np.ndarray
    y: np.ndarray
    r: np.ndarray
    scenario: Scenario


class Simulator:
    """Simulates scenarios of one model; caches plants and discretizations.

    Parameters
    ----------
    model : LinearModel
        The model (a :class:`wcopt.adapter.LinearAdapter` stands for its
        ``linear`` model).
    sample_time_s : float
        Sample time [s].
    engine : {"auto", "numba", "numpy"}
        Engine of the discrete simulation (the same bits either way; auto:
        numba when installed).
    """

    def __init__(self, model: LinearModel, sample_time_s: float, engine: str = "auto"):
        self.model = model if isinstance(model, LinearModel) else model.linear     # a LinearAdapter: its model
        self.dt = float(sample_time_s)
        self.engine = engine
        self.bank = self.model.filter_bank()
        self._cache: dict = {}

    def parameter_values(self, scales: tuple = (), parameters: tuple = ()) -> dict:
        """Nominal parameters, some scaled and some set to absolute values.

        Parameters
        ----------
        scales : tuple of (str, float)
            Factors on nominal values [-].
        parameters : tuple of (str, float)
            Absolute values, in the model's units.

        Returns
        -------
        dict of str to float
            Every model parameter.
        """
        params = dict(self.model.parameters)
        for k, v in scales:
            if k not in params:
                raise SpecError(f"cannot scale unknown model parameter {k!r}; known: {sorted(params)}")
            params[k] = params[k] * float(v)
        scaled = {k for k, _ in scales}
        for k, v in parameters:
            if k not in params:
                raise SpecError(f"cannot set unknown model parameter {k!r}; known: {sorted(params)}")
            if k in scaled:
                raise SpecError(f"model parameter {k!r} is both scaled and set")
            params[k] = float(v)
        return params

    def system(self, scales: tuple = (), parameters: tuple = ()):
        """Plant, connected system and its discretization at the given scales and values."""
        key = (tuple(scales), tuple(parameters))
        if key not in self._cache:
            if len(self._cache) > 1024:
                self._cache.clear()
            plant = self.model.make_plant(**self.parameter_values(scales, parameters))
            y_cols, u_cols = self.bank.check_against(plant)
            sys = connect(plant.ss, self.bank.ss, y_cols, u_cols, plant.indices("u"))
            Ad, Bd = discretize(sys, self.dt)
            self._cache[key] = (plant, sys, Ad, Bd)
        return self._cache[key]

    def inputs(self, plant, scenarios: Sequence[Scenario], t) -> np.ndarray:
        """Input samples, shape (n_scenarios, n_plant_inputs, n_timepts)."""
        names = plant.input_names
        W = np.zeros((len(scenarios), len(names), t.size))
        iu = plant.indices("u")
        i_f = plant.indices("f")
        i_n = plant.indices("n")
        std = np.array([float(self.model.noise_std.get(n, 0.0)) for n in plant.inputs["n"]])
        for b, sc in enumerate(scenarios):
            if iu:
                W[b, iu[0]] = sc.command.signal(t)
            for f in sc.faults:
                W[b, i_f[plant.fault_index(f.name)]] += f.signal(t)
            if sc.noise_scale and i_n:
                rng = np.random.default_rng(sc.noise_seed)
                W[b, i_n] = sc.noise_scale * std[:, None] * rng.standard_normal((len(i_n), t.size))
        return W

    def outputs(self, scenarios: Sequence[Scenario], t) -> np.ndarray:
        """Residuals then plant outputs, unchecked (a diverging scenario gives inf or nan).

        Parameters
        ----------
        scenarios : sequence of Scenario
            The scenarios.
        t : ndarray, shape (n_timepts,)
            Uniform time grid [s], ``sample_time_s`` apart.

        Returns
        -------
        ndarray, shape (n_scenarios, n_residuals + n_outputs, n_timepts)
            ``[r; y]`` per scenario; each scenario's values do not depend on
            the others in the batch.
        """
        groups: dict = {}
        for i, sc in enumerate(scenarios):
            groups.setdefault((tuple(sorted(sc.scales)), tuple(sorted(sc.parameters))), []).append(i)
        out = None
        for (scales, parameters), idx in groups.items():
            plant, sys, Ad, Bd = self.system(scales, parameters)
            if out is None:
                out = np.empty((len(scenarios), sys.C.shape[0], t.size))
            W = self.inputs(plant, [scenarios[i] for i in idx], t)
            out[idx] = _lsim_batch(Ad, Bd, sys.C, sys.D, W, self.engine)
        if out is None:
            out = np.empty((0, self.bank.n_residuals, t.size))
        return out

    def run(self, scenarios: Sequence[Scenario], t) -> tuple[np.ndarray, np.ndarray]:
        """Residuals and outputs, shapes (n_scenarios, n_residuals|n_outputs, n_timepts).

        Raises
        ------
        SimulationError
            Naming the first scenario whose signals are non-finite or exceed 1e12.
        """
        n_res = self.bank.n_residuals
        out = self.outputs(scenarios, t)
        bad = ~np.all(np.isfinite(out), axis=(1, 2))
        bad |= ~(np.abs(out).max(axis=(1, 2), initial=0.0) <= 1e12)
        if bad.any():
            worst = int(np.argmax(bad))
            raise SimulationError(f"simulation diverged or produced NaN for scenario {scenarios[worst].describe()}")
        return out[:, :n_res], out[:, n_res:]


def _lanes_matmul(M: np.ndarray, X: np.ndarray) -> np.ndarray:
    """``M @ x`` for every lane ``x = X[..., :]``, accumulated column by column.

    Only elementwise multiply-adds in a fixed order (the order of the
    compiled kernel), so every lane's result is bit-identical whatever the
    batch size; BLAS kernels are not.
    """
    out = np.zeros(X.shape[:-1] + (M.shape[0],))
    for j in range(M.shape[1]):
        out += X[..., j:j + 1] * M[:, j]
    return out


def _lsim_numpy(Ad, Bd, C, D, W) -> np.ndarray:
    """Pure-numpy fallback of :func:`_lsim_kernel`, vectorized across scenarios."""
    N, _, nt = W.shape
    CD, AB = np.hstack([C, D]), np.hstack([Ad, Bd])
    out = np.empty((N, C.shape[0], nt))
    x = np.zeros((N, Ad.shape[0]))
    for k in range(nt):
        xw = np.hstack([x, W[:, :, k]])
        out[:, :, k] = _lanes_matmul(CD, xw)
        x = _lanes_matmul(AB, xw)
    return out


def _lsim_loops(Ad, Bd, C, D, W, out):  # pragma: no cover - compiled by numba
    N, m, nt = W.shape
    n, p = Ad.shape[0], C.shape[0]
    x = np.zeros(n)
    xn = np.zeros(n)
    for b in range(N):
        x[:] = 0.0
        for k in range(nt):
            for i in range(p):
                acc = 0.0
                for j in range(n):
                    acc += C[i, j] * x[j]
                for j in range(m):
                    acc += D[i, j] * W[b, j, k]
                out[b, i, k] = acc
            for i in range(n):
                acc = 0.0
                for j in range(n):
                    acc += Ad[i, j] * x[j]
                for j in range(m):
                    acc += Bd[i, j] * W[b, j, k]
                xn[i] = acc
            x[:] = xn


_lsim_kernel: Callable[..., None] | None
try:  # numba compiles the scenario loop; without it the numpy fallback runs
    import numba as _numba
    _lsim_kernel = _numba.njit(cache=True, fastmath=False)(_lsim_loops)
except ImportError:  # pragma: no cover
    _lsim_kernel = None


def _lsim_batch(Ad, Bd, C, D, W, engine: str = "auto") -> np.ndarray:
    """Discrete simulation of a batch, ``W`` shape (n_scenarios, n_inputs, n_timepts).

    Both engines accumulate each output as ``((0 + c0 x0) + c1 x1) + ...`` over
    ``[x; w]`` in the same order, so they agree bit for bit.

    Returns
    -------
    ndarray, shape (n_scenarios, n_outputs, n_timepts)
    """
    if engine == "numpy" or (engine == "auto" and _lsim_kernel is None):
        return _lsim_numpy(Ad, Bd, C, D, W)
    if _lsim_kernel is None:
        raise SimulationError("engine 'numba' requested but numba is not installed")
    out = np.empty((W.shape[0], C.shape[0], W.shape[2]))
    _lsim_kernel(np.ascontiguousarray(Ad), np.ascontiguousarray(Bd), np.ascontiguousarray(C),
                 np.ascontiguousarray(D), np.ascontiguousarray(W), out)
    return out


def simulate(model: LinearModel, scenario: Scenario, duration_s: float,
             sample_time_s: float = 0.01) -> Trajectory:
    """Simulate one scenario and return all its signals.

    Parameters
    ----------
    model : LinearModel
        The model.
    scenario : Scenario
        The scenario.
    duration_s : float
        Horizon [s].
    sample_time_s : float
        Sample time [s].

    Returns
    -------
    Trajectory
    """
    t = time_grid(duration_s, sample_time_s)
    sim = Simulator(model, sample_time_s)
    r, y = sim.run([scenario], t)
    plant = sim.system(tuple(sorted(scenario.scales)), tuple(sorted(scenario.parameters)))[0]
    W = sim.inputs(plant, [scenario], t)[0]
    return Trajectory(t, W[plant.indices("u")], W[plant.indices("f")], y[0], r[0], scenario)


#: Scenarios one pass of :func:`_summary_loops` carries side by side (its lanes).
SUMMARY_LANES = 8


def _sparse_terms(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row and column of every entry of ``M`` (shape (n_systems, rows, cols)) nonzero in some system, by row
    then column: the order in which :func:`_lsim_loops` adds the terms of each row."""
    rows, cols = np.nonzero(np.any(M != 0, axis=0))
    return rows.astype(np.int64), cols.astype(np.int64)


def _summary_loops(M, ti, tj, system, U, iu, F, fcol, noise, nrow, nscale, ncol, weights,
                   k0, k1, thr, sup, sup_k, wmin, wmin_k, wend, first_k, diverged):  # pragma: no cover - numba
    """Simulation, theta and summaries of a batch, ``SUMMARY_LANES`` scenarios side by side.

    ``M[s]`` is ``[[C, D], [Ad, Bd]]`` of system ``s`` (the residual rows of
    C and D), ``(ti, tj)`` its terms that are nonzero in some system
    (:func:`_sparse_terms`). Every lane does the arithmetic of
    :func:`_lsim_loops`: each row of ``M [x; w]`` summed from 0 over
    ascending columns; the terms skipped are exact zeros, whose products
    ``0 * v`` leave a sum unchanged while every ``v`` is finite (a sum
    starting at +0 is never -0), and a lane stops at the first frame with a
    non-finite state or input (``sum(0 * v)`` is nan), where every residual
    of :func:`_lsim_loops` would be non-finite. Then
    :func:`wcopt.model.evaluate.narendra` (theta ``alpha |r| + beta z``,
    then ``z <- c |r| + w z``, the recursion of ``lfilter``) and
    :func:`wcopt.linear.adapter.summarize` (first maximum, first window
    minimum, window end, first crossing, alive while every theta has been
    finite). So the results are bit-identical to theirs, and lanes share
    only the loop, never values.
    """
    L = SUMMARY_LANES
    N, nt = U.shape
    rows, nv = M.shape[1], M.shape[2]
    nr = thr.shape[1]
    n = rows - nr
    T, nq = ti.shape[0], ncol.shape[0]
    coef = np.zeros((T, L))
    v = np.zeros((nv, L))
    acc = np.zeros((rows, L))
    z = np.zeros((nr, L))
    th = np.zeros((nr, L))
    lt = np.zeros((4, L))            # alpha, beta, decay, gain
    lk = np.zeros((2, L), dtype=np.int64)
    lthr = np.zeros((nr, L))
    s_sup = np.zeros((nr, L))
    s_supk = np.zeros((nr, L), dtype=np.int64)
    s_wmin = np.zeros((nr, L))
    s_wmink = np.zeros((nr, L), dtype=np.int64)
    s_wend = np.zeros((nr, L))
    s_first = np.zeros((nr, L), dtype=np.int64)
    alive = np.zeros(L, dtype=np.bool_)
    chk = np.zeros(L)
    for b0 in range(0, N, L):
        nl = min(L, N - b0)
        coef[:] = 0.0
        v[:] = 0.0
        z[:] = 0.0
        lt[:] = 0.0
        lthr[:] = 0.0
        lk[0, :] = 1
        lk[1, :] = -1
        s_sup[:] = -np.inf
        s_supk[:] = 0
        s_wmin[:] = np.inf
        s_wmink[:] = 0
        s_wend[:] = np.nan
        s_first[:] = -1
        for l in range(L):
            alive[l] = l < nl
        for l in range(nl):
            b, s = b0 + l, system[b0 + l]
            for t in range(T):
                coef[t, l] = M[s, ti[t], tj[t]]
            for q in range(4):
                lt[q, l] = weights[b, q]
            lk[0, l] = k0[b]
            lk[1, l] = k1[b]
            for i in range(nr):
                lthr[i, l] = thr[b, i]
        for k in range(nt):
            for j in range(n, nv):
                for l in range(L):
                    v[j, l] = 0.0
            for l in range(nl):
                b = b0 + l
                if iu >= 0:
                    v[n + iu, l] = U[b, k]
                if fcol[b] >= 0:
                    v[n + fcol[b], l] += F[b, k]
                if nrow[b] >= 0:
                    for q in range(nq):
                        v[n + ncol[q], l] = nscale[b, q] * noise[nrow[b], q, k]
            chk[:] = 0.0
            for j in range(nv):
                for l in range(L):
                    chk[l] += v[j, l] * 0.0
            acc[:] = 0.0
            for t in range(T):
                i, j = ti[t], tj[t]
                for l in range(L):
                    acc[i, l] += coef[t, l] * v[j, l]
            for i in range(n):
                for l in range(L):
                    v[i, l] = acc[nr + i, l]
            for i in range(nr):
                for l in range(L):
                    ar = abs(acc[i, l])
                    th[i, l] = lt[0, l] * ar + lt[1, l] * z[i, l]
                    z[i, l] = ar * lt[3, l] + z[i, l] * lt[2, l]
                    chk[l] += th[i, l] * 0.0
            for l in range(L):
                alive[l] = alive[l] and chk[l] == 0.0
            for i in range(nr):
                for l in range(L):
                    x = th[i, l]
                    up = alive[l] and x > s_sup[i, l]
                    s_sup[i, l] = x if up else s_sup[i, l]
                    s_supk[i, l] = k if up else s_supk[i, l]
                    inwin = alive[l] and lk[0, l] <= k and k <= lk[1, l]
                    up = inwin and x < s_wmin[i, l]
                    s_wmin[i, l] = x if up else s_wmin[i, l]
                    s_wmink[i, l] = k if up else s_wmink[i, l]
                    s_wend[i, l] = x if inwin and k == lk[1, l] else s_wend[i, l]
                    up = alive[l] and s_first[i, l] < 0 and x >= lthr[i, l]
                    s_first[i, l] = k if up else s_first[i, l]
        for l in range(nl):
            b = b0 + l
            diverged[b] = not alive[l]
            for i in range(nr):
                sup[b, i] = s_sup[i, l]
                sup_k[b, i] = s_supk[i, l]
                wmin[b, i] = s_wmin[i, l]
                wmin_k[b, i] = s_wmink[i, l] if s_wmin[i, l] < np.inf else -1
                wend[b, i] = s_wend[i, l]
                first_k[b, i] = s_first[i, l]


_summary_kernel: Callable[..., None] | None
try:
    import numba as _numba
    _summary_kernel = _numba.njit(cache=True, fastmath=False)(_summary_loops)
except ImportError:  # pragma: no cover
    _summary_kernel = None
