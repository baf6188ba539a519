"""A :class:`~wcopt.model.LinearModel` seen through the model contract.

:class:`LinearAdapter` presents a linear model as every model of
:mod:`wcopt.contract`: declared parameters, manoeuvre and fault kinds, a
kernel parameter vector and a batched ``simulator().run``. Its kernel
parameters are

* every parameter of the linear model by its own name, absolute, in the
  model's units (default: nominal); the plant is built at these values, the
  filter bank always at the nominal ones;
* ``command_code`` (0 none, 1 step, 2 doublet), ``command_amplitude`` (unit
  of the command u), ``command_onset_s``, ``command_width_s``;
* ``fault_input`` (index into the plant's fault inputs), ``fault_code``
  (0 none, 1 bias, 2 step, 3 ramp, 4 drift: :func:`wcopt.signals.fault_signal`),
  ``fault_amplitude`` (fault unit; ramp: per s), ``fault_onset_s``,
  ``fault_duration_s`` (1e300: permanent), ``fault_time_constant_s``,
  ``fault_limit`` (1e300: no cap);
* the contract's ``alpha``, ``beta``, ``gamma`` and ``noise_scale``.

Each row of ``P`` becomes a :class:`wcopt.simulate.Scenario` with absolute
``parameters`` and is simulated exactly (zero-order hold) on the frames
``0, T, ..., duration_s`` (:func:`wcopt.simulate.time_grid`); theta is
:func:`wcopt.evaluate.narendra` and the summaries follow the nonlinear
kernel's rules (:func:`summarize`). Noise is ``numpy.random.default_rng(seed)``
as in :mod:`wcopt.simulate`. A scenario's result does not depend on the
batch it runs in.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from wcopt.kernel.occupancy import KernelCalls, note_calls
from wcopt.model.base import Model
from wcopt.model.contract import BatchOutput, Declaration, FaultInput, Kind, Parameter, check_batch, check_diverged
from wcopt.errors import ModelError, SpecError
from wcopt.model.evaluate import narendra
from wcopt.linear.model import LinearModel
from wcopt.linear.signals import FAULT_KINDS
from wcopt.linear import simulate as _simulate
from wcopt.linear.signals import command_signal, fault_signal
from wcopt.linear.simulate import Command, Fault, Scenario, Simulator, time_grid
from wcopt.model.evaluate import narendra_weights

__all__ = ["LinearAdapter", "LinearBatchSimulator", "summarize", "COMMAND_CODES", "FAULT_CODES"]

#: Command kind of each ``command_code``.
COMMAND_CODES = ("none", "step", "doublet")
#: Fault kind of each ``fault_code`` (0: no fault).
FAULT_CODES = ("none",) + FAULT_KINDS
#: "Never" for durations and caps: finite, so that it survives JSON and campaign files.
FOREVER = 1e300
#: Smallest positive float: an inclusive lower bound meaning "> 0".
_POSITIVE = math.ulp(0.0)
#: Bytes of the per-chunk work arrays above which a chunk is made smaller than ``chunk``.
_CHUNK_BYTES = 256e6


def _kernel_parameters(linear: LinearModel, command_unit: str) -> tuple:
    """(name, default, unit) of every kernel parameter, in column order."""
    rows = [(n, float(v), linear.parameter_units.get(n, "")) for n, v in linear.parameters.items()]
    rows += [("command_code", 0.0, "-"), ("command_amplitude", 0.0, command_unit),
             ("command_onset_s", 0.0, "s"), ("command_width_s", 1.0, "s"),
             ("fault_input", 0.0, "-"), ("fault_code", 0.0, "-"),
             ("fault_amplitude", 0.0, "fault unit (ramp: per s)"), ("fault_onset_s", 0.0, "s"),
             ("fault_duration_s", FOREVER, "s"), ("fault_time_constant_s", 1.0, "s"),
             ("fault_limit", FOREVER, "fault unit"),
             ("alpha", float(linear.alpha), "-"), ("beta", float(linear.beta), "1/s"),
             ("gamma", float(linear.gamma), "1/s"), ("noise_scale", 1.0, "-")]
    names = [n for n, _, _ in rows]
    clash = sorted({n for n in names if names.count(n) > 1})
    if clash:
        raise ModelError(f"model parameters {clash} clash with the linear adapter's kernel parameters")
    return tuple(rows)


def _maneuvers(command_unit: str, has_command: bool) -> tuple:
    """Manoeuvre kinds: none, and step and doublet when the plant has a command."""
    none = Kind("none", (("command_code", 0.0),), (), "no command")
    if not has_command:
        return (none,)
    amplitude = Parameter("amplitude", command_unit, 0.0, description="command amplitude",
                          kernel="command_amplitude")
    onset = Parameter("onset_s", "s", 0.0, 0.0, math.inf, "command start", kernel="command_onset_s")
    width = Parameter("width_s", "s", 1.0, _POSITIVE, math.inf, "doublet pulse width", kernel="command_width_s")
    return (none, Kind("step", (("command_code", 1.0),), (amplitude, onset), "step from onset_s on"),
            Kind("doublet", (("command_code", 2.0),), (amplitude, onset, width),
                 "+amplitude for width_s, then -amplitude for width_s"))


def _fault_kinds() -> tuple:
    """Fault kinds bias, step, ramp, drift (``fault_code`` 1..4) and their parameters."""
    def amplitude(unit):
        return Parameter("amplitude", unit, 0.0, description="size, times the family's sign",
                         kernel="fault_amplitude", signed=True)
    onset = Parameter("onset_s", "s", math.nan, 0.0, math.inf, "onset (required: no default)",
                      kernel="fault_onset_s")
    extra = {
        "duration_s": Parameter("duration_s", "s", FOREVER, _POSITIVE, math.inf,
                                "how long it lasts (1e300: permanent)", kernel="fault_duration_s"),
        "time_constant_s": Parameter("time_constant_s", "s", 1.0, _POSITIVE, math.inf, "drift time constant",
                                     kernel="fault_time_constant_s"),
        "limit": Parameter("limit", "fault unit", FOREVER, _POSITIVE, math.inf, "cap on |f| (1e300: none)",
                           kernel="fault_limit"),
    }
    spec = {"bias": ("fault unit", "duration_s"), "step": ("fault unit", "duration_s"),
            "ramp": ("fault unit/s", "limit"), "drift": ("fault unit", "time_constant_s")}
    return tuple(Kind(k, (("fault_code", float(FAULT_CODES.index(k))),), (amplitude(unit), onset, extra[x]))
                 for k, (unit, x) in spec.items())


def _declaration(linear: LinearModel, plant) -> Declaration:
    """What a campaign may name: the plant parameters, the command kinds, the plant's faults."""
    params = []
    for n, v in linear.parameters.items():
        lo, hi = linear.parameter_bounds.get(n, (-math.inf, math.inf))
        params.append(Parameter(n, linear.parameter_units.get(n, ""), float(v), float(lo), float(hi),
                                "plant parameter, absolute (the filter keeps the nominal)"))
    commands = plant.inputs["u"]
    unit = plant.units.get(commands[0], "") if commands else ""
    faults = tuple(FaultInput(f, plant.units.get(f, ""), f"input {f}", FAULT_KINDS, (("fault_input", float(i)),))
                   for i, f in enumerate(plant.inputs["f"]))
    return Declaration(tuple(params), _maneuvers(unit, bool(commands)), _fault_kinds(), faults, None)


@dataclass(frozen=True, slots=True, init=False)
class LinearAdapter(Model):
    """A linear model through the model contract (:class:`~wcopt.model.base.Model`).

    The fields of every model are derived from the linear model: its name,
    the filter bank's residuals and their units, the reference J_th, the
    plant's fault inputs (S-bar columns) and S-bar, the sample time [s], the
    kernel parameters of the module docstring (the columns of ``P``) with
    their defaults and units, and the declaration.

    Parameters
    ----------
    linear : LinearModel
        The model; everything else is derived from it (plant and filter bank
        built once at nominal).

    Attributes
    ----------
    linear : LinearModel
        The model.
    """

    linear: LinearModel

    def __init__(self, linear: LinearModel):
        m = linear
        if not isinstance(m, LinearModel):
            raise ModelError(f"LinearAdapter needs a wcopt.model.LinearModel, got {type(m).__name__}")
        plant, bank = m.plant(), m.filter_bank()
        commands = plant.inputs["u"]
        rows = _kernel_parameters(m, plant.units.get(commands[0], "") if commands else "-")
        object.__setattr__(self, "linear", m)
        Model.__init__(self, name=m.name, residuals=tuple(bank.residuals), residual_units=tuple(m.residual_units),
                       thresholds=tuple(float(x) for x in m.thresholds), faults=tuple(plant.inputs["f"]),
                       designed=tuple(tuple(int(x) for x in row) for row in m.designed),
                       frame_s=float(m.sample_time_s), param_names=tuple(n for n, _, _ in rows),
                       param_defaults={n: v for n, v, _ in rows}, param_units={n: u for n, _, u in rows},
                       declaration=_declaration(m, plant))

    @property
    def plant_parameters(self) -> tuple:
        """Names of the linear model's parameters (the first kernel parameters)."""
        return tuple(self.linear.parameters)

    def simulator(self, engine: str | None = None) -> "LinearBatchSimulator":
        """The batched evaluation of the contract (:class:`LinearBatchSimulator`)."""
        return LinearBatchSimulator(self, engine)

    def kernel_identity(self, engine: str | None = None) -> str:
        """``"linear-zoh"``: the exact zero-order-hold simulation gives the same bits on either engine."""
        return "linear-zoh"

    def prove(self, campaign, families, S, **options) -> tuple:
        """Proven brackets of the bounds: :func:`wcopt.linear.l1bound.prove_bracket` (``options``: its own)."""
        from wcopt.linear.l1bound import prove_bracket
        return prove_bracket(self, campaign, families, S, **options)


def summarize(theta: np.ndarray, k0: np.ndarray, k1: np.ndarray, thresholds: np.ndarray) -> dict:
    """Per-scenario summaries of theta, in frames, by the nonlinear kernel's rules.

    A frame counts while every residual of the scenario has been finite
    since frame 0 (the kernel stops recording at a non-finite state). The
    sup keeps the first maximum (strict ``>``), the window minimum the first
    minimum (strict ``<``) over frames ``k0..k1``, the window end is theta at
    frame ``k1``, and a residual fires at the first frame with
    ``theta >= J_th``.

    Parameters
    ----------
    theta : ndarray, shape (n_scenarios, n_residuals, n_frames)
        Evaluated residuals, in each residual's unit.
    k0, k1 : ndarray of int, shape (n_scenarios,)
        First and last frame of the detection window (none: ``k0 > k1``),
        as :func:`wcopt.contract.window_frames` gives them.
    thresholds : ndarray, shape (n_scenarios, n_residuals)
        J_th, in each residual's unit.

    Returns
    -------
    dict
        ``sup``, ``sup_k``, ``wmin`` (inf: no window), ``wmin_k``, ``wend``
        (nan: no window), ``first_k``, each shape (n_scenarios,
        n_residuals), frame indices -1 for never; ``diverged``, shape
        (n_scenarios,), the arguments of :meth:`BatchOutput.from_frames`.

    Examples
    --------
    >>> th = np.array([[[0.0, 2.0, 2.0, 1.0, 1.0]]])
    >>> s = summarize(th, np.array([2]), np.array([4]), np.array([[1.5]]))
    >>> s["sup_k"], s["wmin_k"], s["first_k"]
    (array([[1]]), array([[3]]), array([[1]]))
    """
    n, _, nt = theta.shape
    frames = np.arange(nt)
    alive = np.logical_and.accumulate(np.isfinite(theta).all(axis=1), axis=1)[:, None, :]
    live = np.where(alive, theta, -np.inf)
    sup_k = np.argmax(live, axis=2)
    inwin = alive & ((frames >= k0[:, None]) & (frames <= k1[:, None]))[:, None, :]
    win = np.where(inwin, theta, np.inf)
    wmin_k = np.argmin(win, axis=2)
    wmin = np.take_along_axis(win, wmin_k[..., None], axis=2)[..., 0]
    last = np.clip(k1, 0, nt - 1)
    rows = np.arange(n)
    at_end = (k1 >= 0) & inwin[rows, 0, last]
    fired = alive & (theta >= thresholds[:, :, None])
    return dict(sup=np.take_along_axis(live, sup_k[..., None], axis=2)[..., 0], sup_k=sup_k, wmin=wmin,
                wmin_k=np.where(wmin < np.inf, wmin_k, -1),
                wend=np.where(at_end[:, None], theta[rows, :, last], np.nan),
                first_k=np.where(fired.any(axis=2), np.argmax(fired, axis=2), -1), diverged=~alive[:, 0, -1])


def _bad_code(x: np.ndarray, n: int) -> np.ndarray:
    """Entries of ``x`` that are not one of the integers 0..n-1."""
    return (x < 0) | (x >= n) | (x != np.round(x))


def _check_values(P: np.ndarray, col: Mapping[str, int], duration_s: float, n_faults: int,
                  has_command: bool) -> None:
    """Raise :class:`SpecError` naming the first scenario with an invalid value."""
    c = {n: P[:, i] for n, i in col.items()}
    code, fcode = c["command_code"], c["fault_code"]
    on = fcode > 0
    n_cmd = len(COMMAND_CODES) if has_command else 1
    checks = (
        ("command_code", _bad_code(code, n_cmd),
         "unknown command code (0 none, 1 step, 2 doublet)" if has_command else
         "unknown command code (the plant has no command input: 0 none)"),
        ("fault_code", _bad_code(fcode, len(FAULT_CODES)),
         "unknown fault code (0 none, 1 bias, 2 step, 3 ramp, 4 drift)"),
        ("fault_input", on & _bad_code(c["fault_input"], n_faults),
         f"no such fault input (the plant has {n_faults}: 0..{n_faults - 1})"),
        ("command_width_s", (code == 2) & ~(c["command_width_s"] > 0), "doublet width must be > 0 s"),
        ("fault_duration_s", ((fcode == 1) | (fcode == 2)) & ~(c["fault_duration_s"] > 0),
         "fault duration must be > 0 s"),
        ("fault_limit", (fcode == 3) & ~(c["fault_limit"] > 0), "ramp limit must be > 0"),
        ("fault_time_constant_s", (fcode == 4) & ~(c["fault_time_constant_s"] > 0),
         "drift time constant must be > 0 s"),
        ("fault_onset_s", on & (c["fault_onset_s"] >= duration_s),
         f"fault onset is at or after the horizon ({duration_s} s)"),
        ("alpha", c["alpha"] < 0, "alpha must be >= 0"),
        ("beta", c["beta"] < 0, "beta must be >= 0"),
        ("gamma", ~(c["gamma"] > 0), "gamma must be > 0"),
        ("noise_scale", c["noise_scale"] < 0, "noise_scale must be >= 0"),
    )
    for name, bad, msg in checks:
        if bad.any():
            b = int(np.flatnonzero(bad)[0])
            raise SpecError(f"scenario {b}: {name} = {P[b, col[name]]:g}: {msg}")


class LinearBatchSimulator:
    """Runs batches of scenarios of a :class:`LinearAdapter`.

    Parameters
    ----------
    model : LinearAdapter
        The model.
    engine : {"numba", "numpy"}, optional
        Engine of the discrete simulation (the same bits either way;
        default: numba when installed).
    chunk : int
        Most scenarios simulated at once (bounds memory; smaller for long
        horizons).

    Attributes
    ----------
    kernel_calls : KernelCalls
        What :meth:`run` ran so far: calls and scenarios (no lane kernel;
        :mod:`wcopt.kernel.occupancy`).
    """

    def __init__(self, model: LinearAdapter, engine: str | None = None, chunk: int = 256):
        from wcopt.linear import simulate
        if engine not in (None, "numba", "numpy"):
            raise SpecError(f"unknown engine {engine!r}; use 'numba' or 'numpy'")
        if engine == "numba" and simulate._lsim_kernel is None:
            raise SpecError("engine 'numba' needs numba installed (pip install numba)")
        self.model = model
        self.engine = engine or ("numba" if simulate._lsim_kernel is not None else "numpy")
        self.chunk = int(chunk)
        self._sim = Simulator(model.linear, model.frame_s, self.engine)
        plant, sys, _, _ = self._sim.system()
        self._has_command = bool(plant.inputs["u"])
        self._lanes = len(plant.input_names) + sys.C.shape[0] + 2 * len(model.residuals)
        self._col = {n: i for i, n in enumerate(model.param_names)}
        self.kernel_calls = KernelCalls()
        self.fused = self.engine == "numba" and os.environ.get("WCOPT_LINEAR_FUSED", "1") != "0"
        self._fused = FusedRunner(model, self._sim, self._col, self._cannot_build)

    @staticmethod
    def _cannot_build(b: int, values: tuple, exc: Exception) -> SpecError:
        """The one-line error of scenario ``b`` whose plant the model refuses to build at ``values``."""
        return SpecError(f"scenario {b}: the plant cannot be built at "
                         f"{', '.join(f'{k}={v:.6g}' for k, v in values)}: {type(exc).__name__}: {exc}")

    def run(self, P: np.ndarray, seeds, duration_s: float, window_s=None, thresholds=None,
            traces: bool = False) -> BatchOutput:
        """Simulate a batch: the arguments and results of :meth:`wcopt.nonlinear.BatchSimulator.run`.

        ``stall_count`` is zero; ``diverged`` flags non-finite results. A
        wrong shape, a non-finite value, an unknown code or an invalid value
        is a :class:`SpecError` naming the scenario and the parameter.
        """
        m = self.model
        batch = check_batch(m, P, seeds, duration_s, window_s, thresholds)
        P, seeds, thr, k0, k1 = batch.P, batch.seeds, batch.thresholds, batch.k0, batch.k1
        N, nr, dt = P.shape[0], len(m.residuals), m.frame_s
        t = time_grid(duration_s, dt)
        _check_values(P, self._col, duration_s, len(m.faults), self._has_command)
        out = dict(sup=np.empty((N, nr)), sup_k=np.zeros((N, nr), dtype=np.int64), wmin=np.empty((N, nr)),
                   wmin_k=np.zeros((N, nr), dtype=np.int64), wend=np.empty((N, nr)),
                   first_k=np.zeros((N, nr), dtype=np.int64), diverged=np.zeros(N, dtype=np.bool_))
        shape = (N, nr, t.size) if traces else (0, 0, 0)
        tr_r, tr_th = np.zeros(shape), np.zeros(shape)
        if traces or not self.fused:
            for idx in self._chunks(P, t.size):
                r, theta = self._evaluate(P, idx, seeds, t)
                for k, v in summarize(theta, k0[idx], k1[idx], thr[idx]).items():
                    out[k][idx] = v
                if traces:
                    tr_r[idx], tr_th[idx] = r, theta
        else:
            self._fused.run(P, seeds, t, k0, k1, thr, out)
        self.kernel_calls = self.kernel_calls + KernelCalls(1, N)
        note_calls(KernelCalls(1, N))
        return BatchOutput.from_frames(out["sup"], out["sup_k"], out["wmin"], out["wmin_k"], out["wend"],
                                       out["first_k"], np.zeros(N, dtype=np.int64), out["diverged"], tr_r, tr_th,
                                       dt, t.size)

    def _chunks(self, P: np.ndarray, n_frames: int):
        """Index arrays of scenarios sharing plant parameters and (alpha, beta, gamma), in chunks."""
        cols = [self._col[n] for n in self.model.plant_parameters + ("alpha", "beta", "gamma")]
        keys = np.ascontiguousarray(P[:, cols] + 0.0)      # + 0.0: -0.0 and 0.0 are one key
        groups: dict = {}
        for b in range(P.shape[0]):
            groups.setdefault(keys[b].tobytes(), []).append(b)
        size = max(1, min(self.chunk, int(_CHUNK_BYTES // (8 * n_frames * self._lanes))))
        for idx in groups.values():
            for i in range(0, len(idx), size):
                yield np.array(idx[i:i + size], dtype=np.int64)

    def _evaluate(self, P: np.ndarray, idx: np.ndarray, seeds: np.ndarray, t: np.ndarray):
        """r and theta, shape (n_chunk, n_residuals, n_frames), of scenarios sharing the plant."""
        c, m = self._col, self.model
        row = P[idx[0]] + 0.0
        values = tuple(sorted((n, float(row[c[n]])) for n in m.plant_parameters))
        try:
            self._sim.system((), values)
        except Exception as exc:   # a model's own refusal of these values, named by scenario
            raise self._cannot_build(int(idx[0]), values, exc) from None
        scenarios = [self._scenario(P[b], int(seeds[b]), values) for b in idx]
        with np.errstate(all="ignore"):     # a diverging scenario is flagged, not warned about
            r = self._sim.outputs(scenarios, t)[:, :len(m.residuals)]
            theta = narendra(r, row[c["alpha"]], row[c["beta"]], row[c["gamma"]], m.frame_s)
        return r, theta

    def _scenario(self, p: np.ndarray, seed: int, values: tuple) -> Scenario:
        """The :class:`wcopt.simulate.Scenario` of one row of P."""
        c = self._col
        command = Command(COMMAND_CODES[int(p[c["command_code"]])], float(p[c["command_amplitude"]]),
                          float(p[c["command_onset_s"]]), float(p[c["command_width_s"]]))
        code = int(p[c["fault_code"]])
        faults = () if code == 0 else (
            Fault(self.model.faults[int(p[c["fault_input"]])], FAULT_CODES[code], float(p[c["fault_amplitude"]]),
                  float(p[c["fault_onset_s"]]), float(p[c["fault_duration_s"]]),
                  float(p[c["fault_time_constant_s"]]), float(p[c["fault_limit"]])),)
        return Scenario(command=command, faults=faults, noise_seed=seed, noise_scale=float(p[c["noise_scale"]]),
                        parameters=values)

    def check(self, output: BatchOutput, describe=lambda b: f"scenario {b}") -> None:
        """Raise :class:`SimulationError` naming the first diverged scenario."""
        check_diverged(output, describe)


#: Bytes of noise records :class:`FusedRunner` keeps by seed (confirmation draws each seed at every point).
_NOISE_CACHE_BYTES = 64e6


class FusedRunner:
    """The summaries of a batch in one compiled pass (:func:`wcopt.linear.simulate._summary_loops`).

    Bit-identical to :meth:`LinearBatchSimulator._evaluate` then
    :func:`summarize` (the same sums in the same order), without the
    per-scenario Python: inputs are built per kind for the whole batch, each
    noise record once per seed, each plant discretization once per
    parameter values (:meth:`wcopt.linear.simulate.Simulator.system`), and
    scenarios with different plants share the compiled loop's lanes.

    Parameters
    ----------
    model : LinearAdapter
        The model.
    sim : Simulator
        Its simulator (plants and discretizations, cached by values).
    col : dict of str to int
        Column of each kernel parameter in ``P``.
    cannot_build : callable
        ``cannot_build(b, values, exc) -> SpecError`` for a plant the model refuses.
    """

    def __init__(self, model: "LinearAdapter", sim: Simulator, col: Mapping[str, int], cannot_build):
        self.model, self.sim, self.col, self.cannot_build = model, sim, col, cannot_build
        plant = sim.system()[0]
        iu, self.i_f, self.i_n = plant.indices("u"), plant.indices("f"), plant.indices("n")
        self.iu = iu[0] if iu else -1
        self.fault_cols = np.array([self.i_f[plant.fault_index(f)] for f in model.faults], dtype=np.int64)
        self.std = np.array([float(model.linear.noise_std.get(n, 0.0)) for n in plant.inputs["n"]])
        self._noise: dict = {}

    def run(self, P, seeds, t, k0, k1, thr, out: dict) -> None:
        """Fill ``out`` (the arrays of :func:`summarize`) for every scenario of ``P``."""
        n_frames, nr = t.size, len(self.model.residuals)
        size = max(1, int(_CHUNK_BYTES // (8 * 2 * n_frames)))
        for a in range(0, P.shape[0], size):
            idx = np.arange(a, min(a + size, P.shape[0]))
            res = [np.empty((idx.size, nr)), np.zeros((idx.size, nr), dtype=np.int64), np.empty((idx.size, nr)),
                   np.zeros((idx.size, nr), dtype=np.int64), np.empty((idx.size, nr)),
                   np.zeros((idx.size, nr), dtype=np.int64), np.zeros(idx.size, dtype=np.bool_)]
            self._chunk(P[idx], seeds[idx], t, k0[idx], k1[idx], thr[idx], res, a)
            for k, v in zip(("sup", "sup_k", "wmin", "wmin_k", "wend", "first_k", "diverged"), res):
                out[k][idx] = v

    def _chunk(self, P, seeds, t, k0, k1, thr, res: list, offset: int) -> None:
        """One chunk: systems, inputs, noise, then the compiled pass."""
        M, system = self._systems(P, offset)
        ti, tj = _simulate._sparse_terms(M)
        U, F, fcol = self._signals(P, t)
        noise, nrow, nscale = self._noise_of(P, seeds, t.size)
        c = self.col
        weights = np.empty((P.shape[0], 4))
        for g in np.unique(P[:, c["gamma"]]):
            decay, gain = narendra_weights(float(g), self.model.frame_s)
            weights[P[:, c["gamma"]] == g, 2:] = decay, gain
        weights[:, 0], weights[:, 1] = P[:, c["alpha"]], P[:, c["beta"]]
        kernel = _simulate._summary_kernel
        assert kernel is not None      # the fused path runs with numba only (LinearBatchSimulator.fused)
        kernel(M, ti, tj, system, U, self.iu, F, fcol, noise, nrow, nscale,
               np.asarray(self.i_n, dtype=np.int64), weights, np.ascontiguousarray(k0, dtype=np.int64),
               np.ascontiguousarray(k1, dtype=np.int64), np.ascontiguousarray(thr), *res)

    def _systems(self, P, offset: int):
        """``M[s] = [[C, D], [Ad, Bd]]`` (C, D: residual rows) of each distinct plant, and each scenario's ``s``."""
        c, names, nr = self.col, self.model.plant_parameters, len(self.model.residuals)
        keys = np.ascontiguousarray(P[:, [c[n] for n in names]] + 0.0)      # -0.0 and 0.0: one key
        uniq, first, system = np.unique(keys, axis=0, return_index=True, return_inverse=True)
        mats = []
        for row, b in zip(uniq, first):
            values = tuple(sorted((n, float(v)) for n, v in zip(names, row)))
            try:
                _, sys, Ad, Bd = self.sim.system((), values)
            except Exception as exc:   # a model's own refusal of these values, named by scenario
                raise self.cannot_build(int(b) + offset, values, exc) from None
            mats.append(np.block([[sys.C[:nr], sys.D[:nr]], [Ad, Bd]]))
        if len({mt.shape for mt in mats}) != 1:
            raise ModelError("the plant's number of states changes with its parameters")
        return np.ascontiguousarray(np.stack(mats)), np.ascontiguousarray(system.reshape(-1), dtype=np.int64)

    def _signals(self, P, t):
        """Command and fault samples, shape (n, n_frames) each, built per kind, and each fault's input column."""
        c, N = self.col, P.shape[0]
        U, F = np.zeros((N, t.size)), np.zeros((N, t.size))
        code = P[:, c["command_code"]].astype(np.int64)
        for k in np.unique(code[code > 0]):
            rows = np.flatnonzero(code == k)
            U[rows] = command_signal(COMMAND_CODES[k], t, P[rows, c["command_amplitude"]],
                                     P[rows, c["command_onset_s"]], P[rows, c["command_width_s"]])
        fcode = P[:, c["fault_code"]].astype(np.int64)
        ramp = FAULT_CODES.index("ramp")
        limit = np.where(fcode == ramp, P[:, c["fault_limit"]], 0.0)     # a ramp's cap is a scalar of its call
        for k, lim in {(int(k), float(v)) for k, v in zip(fcode[fcode > 0], limit[fcode > 0])}:
            rows = np.flatnonzero((fcode == k) & (limit == lim))
            F[rows] = fault_signal(FAULT_CODES[k], t, P[rows, c["fault_amplitude"]], P[rows, c["fault_onset_s"]],
                                   P[rows, c["fault_duration_s"]], P[rows, c["fault_time_constant_s"]],
                                   lim if k == ramp else FOREVER)
        fcol = np.where(fcode > 0, self.fault_cols[np.where(fcode > 0, P[:, c["fault_input"]], 0).astype(np.int64)],
                        -1)
        return U, F, np.ascontiguousarray(fcol, dtype=np.int64)

    def _noise_of(self, P, seeds, n_frames: int):
        """Noise records by seed (shape (n_seeds, n_noise, n_frames)), each scenario's row (-1: none) and scale."""
        scale = P[:, self.col["noise_scale"]]
        on = (scale != 0) & (len(self.i_n) > 0)
        uniq, inverse = np.unique(seeds[on], return_inverse=True)
        noise = np.zeros((max(1, uniq.size), len(self.i_n), n_frames))
        for i, s in enumerate(uniq):
            noise[i] = self._record(int(s), n_frames)
        nrow = np.full(P.shape[0], -1, dtype=np.int64)
        nrow[on] = inverse.reshape(-1)
        nscale = scale[:, None] * self.std[None, :]          # the noise input is (scale * std) * N(0, 1)
        return noise, nrow, np.ascontiguousarray(nscale)

    def _record(self, seed: int, n_frames: int) -> np.ndarray:
        """``default_rng(seed).standard_normal((n_noise, n_frames))``, as :meth:`Simulator.inputs` draws it."""
        key = (seed, n_frames)
        rec = self._noise.get(key)
        if rec is None:
            if len(self._noise) * 8 * len(self.i_n) * n_frames > _NOISE_CACHE_BYTES:
                self._noise.clear()
            rec = self._noise[key] = np.random.default_rng(seed).standard_normal((len(self.i_n), n_frames))
        return rec
