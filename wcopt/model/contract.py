"""The model contract: what a model declares and what its batched evaluation returns.

Every model, linear or nonlinear, is seen by the engine through the same
contract; the engine, the campaign schema and the CLI know nothing else
of it. The contract is a type, :class:`wcopt.model.base.Model`; a model
(:class:`wcopt.kernel.nonlinear.NonlinearModel`, or a
:class:`wcopt.linear.model.LinearModel` through
:class:`wcopt.linear.adapter.LinearAdapter`) derives from it and has

* ``residuals``, ``residual_units``, ``thresholds`` (reference J_th),
  ``faults`` (names) and ``designed`` (S-bar, residuals x faults);
* ``param_names``, ``param_defaults``, ``param_units``: its *kernel*
  parameters, the columns of a batch ``P`` (shape (n_scenarios, n_params));
  four of them are the contract's own and must exist: ``alpha``, ``beta``,
  ``gamma`` (eq. 16) and ``noise_scale`` (multiplier of the sensor noise);
* ``frame_s``: the sample time of the residuals [s];
* ``declaration``, a :class:`Declaration`: what a campaign may name (its
  uncertain parameters, operating-point fields, manoeuvre kinds, fault
  inputs and fault kinds, each :class:`Parameter` with unit, nominal value
  and admissible bounds) and how each maps onto kernel parameters;
* ``simulator(engine=None)``: an object whose ``run(P, seeds, duration_s,
  window_s=None, thresholds=None, traces=False)`` returns a
  :class:`BatchOutput`;
* ``evaluate(scenarios)``: scenarios (:class:`Scenario`) of one horizon ->
  ``P`` -> ``simulator().run``, in one batch; ``kernel_identity()``: the code that
  computes its results; ``prove``: its proof method, or None.

A campaign value ``v`` of a declared parameter sets the kernel parameter
``kernel`` to ``factor * v`` (times the family's sign when ``signed``).
Every fault kind declares a parameter ``onset_s``: the detection window
starts from it.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field
from typing import Callable, Mapping

import numpy as np

from wcopt.errors import ModelError, SimulationError, SpecError

__all__ = ["designed_problems", "text_problems", "Parameter", "Kind", "FaultInput", "OperatingPoint", "Declaration", "Scenario", "BatchOutput",
           "CONTRACT_PARAMETERS", "Batch", "check_batch", "check_diverged", "window_frames", "parameter_matrix",
           "check_model"]

#: Kernel parameters every model has: the evaluation weights of eq. (16) and the noise multiplier.
CONTRACT_PARAMETERS = ("alpha", "beta", "gamma", "noise_scale")


@dataclass(frozen=True, slots=True)
class Parameter:
    """A parameter a campaign may set, fixed or as a range.

    Attributes
    ----------
    name : str
        Name in campaign files.
    unit : str
        Its unit.
    nominal : float
        Value when the campaign does not set it; ``math.nan``: required (a
        campaign that does not give it is an error naming the field).
    lower, upper : float
        Admissible bounds (inclusive).
    description : str
        One line for messages and docs.
    kernel : str
        Kernel parameter it sets (default: ``name``).
    factor : float
        Kernel value = ``factor * value`` (a unit change, e.g. a fraction of
        a nominal pressure to Pa).
    signed : bool
        Multiplied by the sign of the fault family (fault amplitudes).
    """

    name: str
    unit: str
    nominal: float
    lower: float = -math.inf
    upper: float = math.inf
    description: str = ""
    kernel: str = ""
    factor: float = 1.0
    signed: bool = False

    @property
    def target(self) -> str:
        """The kernel parameter this one sets."""
        return self.kernel or self.name


@dataclass(frozen=True, slots=True)
class Kind:
    """A manoeuvre or fault kind: kernel parameters it fixes and parameters it takes.

    Attributes
    ----------
    name : str
        Name in campaign files (``kind: doublet``).
    fixed : tuple of (str, float)
        Kernel parameters set by choosing it (e.g. a kind code).
    parameters : tuple of Parameter
        Its parameters, in the order the search varies them.
    description : str
        One line.
    """

    name: str
    fixed: tuple = ()
    parameters: tuple = ()
    description: str = ""


@dataclass(frozen=True, slots=True)
class FaultInput:
    """A fault of the designed S-bar (one column).

    Attributes
    ----------
    name : str
        Column name, e.g. ``fs1``.
    unit : str
        Unit of its size.
    enters : str
        Where it acts, in words (``"sensor y1"``, ``"servo current"``).
    kinds : tuple of str
        Fault kinds (``Declaration.fault_kinds``) it may take.
    fixed : tuple of (str, float)
        Kernel parameters that select it (e.g. a sensor code).
    """

    name: str
    unit: str
    enters: str
    kinds: tuple
    fixed: tuple = ()


@dataclass(frozen=True, slots=True)
class OperatingPoint:
    """The fields a model trims on, and its trim function.

    Attributes
    ----------
    fields : tuple of Parameter
        Numeric fields (``kernel`` and ``factor`` unused: ``trim`` maps them).
    choices : tuple of (str, tuple of str)
        Named options with their values; the first is the default.
    trim : callable
        ``trim(**fields, **choices) -> mapping of kernel parameter to float``.
    """

    fields: tuple
    choices: tuple = ()
    trim: Callable[..., Mapping[str, float]] | None = field(default=None, repr=False, compare=False)


@dataclass(frozen=True, slots=True)
class Declaration:
    """Everything a campaign may name, with units and admissible bounds.

    Attributes
    ----------
    parameters : tuple of Parameter
        Uncertain plant parameters (campaign ``parameters:``), in search order.
    maneuvers : tuple of Kind
        Manoeuvre (command) kinds.
    fault_kinds : tuple of Kind
        Fault kinds; each has a parameter ``onset_s``.
    faults : tuple of FaultInput
        One per S-bar column, in column order.
    operating_point : OperatingPoint or None
        None: the model has no operating point (a campaign may not give one).
    """

    parameters: tuple = ()
    maneuvers: tuple = ()
    fault_kinds: tuple = ()
    faults: tuple = ()
    operating_point: OperatingPoint | None = None

    def maneuver(self, name: str) -> Kind | None:
        """The manoeuvre kind called ``name`` (None if undeclared).

        Parameters
        ----------
        name : str
            The name the model declares.

        Returns
        -------
        Kind or None
            Its declaration, or None when the model declares none so called.
        """
        return next((k for k in self.maneuvers if k.name == name), None)

    def fault_kind(self, name: str) -> Kind | None:
        """The fault kind called ``name`` (None if undeclared).

        Parameters
        ----------
        name : str
            The name the model declares.

        Returns
        -------
        Kind or None
            Its declaration, or None when the model declares none so called.
        """
        return next((k for k in self.fault_kinds if k.name == name), None)

    def fault(self, name: str) -> FaultInput | None:
        """The fault input called ``name`` (None if undeclared).

        Parameters
        ----------
        name : str
            The name the model declares.

        Returns
        -------
        FaultInput or None
            Its declaration, or None when the model declares none so called.
        """
        return next((f for f in self.faults if f.name == name), None)


@dataclass(frozen=True, slots=True, eq=False)
class Scenario:
    """One scenario of any model: every kernel parameter and the seed (replays exactly).

    Attributes
    ----------
    parameters : tuple of (str, float)
        Overrides of the model's kernel parameter defaults, sorted by name.
    seed : int
        Noise seed.
    duration_s : float
        Horizon [s].
    window_s : tuple of float
        Detection window [s] (nan, nan when fault-free).
    """

    parameters: tuple
    seed: int
    duration_s: float
    window_s: tuple

    def to_dict(self) -> dict:
        """JSON/YAML-safe form (floats at repr precision).

        Returns
        -------
        dict
            ``parameters`` (name to value), ``seed``, ``duration_s`` [s] and
            ``window_s`` [s].
        """
        return {"parameters": {k: float(v) for k, v in self.parameters}, "seed": int(self.seed),
                "duration_s": float(self.duration_s), "window_s": [float(w) for w in self.window_s]}

    def _key(self) -> tuple:
        return (tuple(self.parameters), self.seed, self.duration_s, tuple(repr(float(w)) for w in self.window_s))

    def __eq__(self, other) -> bool:   # "no window" is (nan, nan): equal to itself here
        return isinstance(other, Scenario) and self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    @classmethod
    def from_dict(cls, d: dict) -> "Scenario":
        """Inverse of :meth:`to_dict`.

        Parameters
        ----------
        d : dict
            What :meth:`to_dict` returns.

        Returns
        -------
        Scenario
            The same scenario.
        """
        try:
            return cls(tuple(sorted((str(k), float(v)) for k, v in d["parameters"].items())), int(d["seed"]),
                       float(d["duration_s"]), tuple(float(w) for w in d["window_s"]))
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise SpecError(f"invalid scenario: {type(exc).__name__}: {exc}") from None

    def describe(self, names=None) -> str:
        """One line for messages: the given kernel parameters (default: all) and the seed.

        Parameters
        ----------
        names : iterable of str, optional
            The parameters to show (default: every one, by name).

        Returns
        -------
        str
            ``[name=value, ...; seed N]``.
        """
        p = dict(self.parameters)
        keys = [k for k in (names if names is not None else sorted(p)) if k in p]
        return "[" + ", ".join(f"{k}={p[k]:.6g}" for k in keys) + f"; seed {self.seed}]"


@dataclass(frozen=True, slots=True)
class BatchOutput:
    """Per-scenario results of a batch; all arrays have n_scenarios rows.

    Attributes
    ----------
    sup : ndarray, shape (n_scenarios, n_residuals)
        sup over the run of theta_j.
    sup_time_s : ndarray, shape (n_scenarios, n_residuals)
        When it is attained [s].
    window_min : ndarray, shape (n_scenarios, n_residuals)
        Smallest theta_j in the scenario's detection window (nan if none).
    window_min_time_s : ndarray, shape (n_scenarios, n_residuals)
        When it is attained, first time if repeated [s] (nan if no window).
    window_end : ndarray, shape (n_scenarios, n_residuals)
        theta_j at the end of the window (nan if none).
    first_fire_s : ndarray, shape (n_scenarios, n_residuals)
        First time theta_j >= J_th,j [s] (nan: never).
    detection_time_s : ndarray, shape (n_scenarios,)
        First time any residual fired (nan: never).
    stall_count : ndarray of int, shape (n_scenarios,)
        Substeps during which the actuator stalled (0 for linear models).
    diverged : ndarray of bool, shape (n_scenarios,)
        The state became non-finite (the scenario's other results are not
        valid).
    r, theta : ndarray, shape (n_scenarios, n_residuals, n_frames)
        Traces, only when asked for (else shape (0, 0, 0)).
    t : ndarray, shape (n_frames,)
        Frame times [s].
    """

    sup: np.ndarray
    sup_time_s: np.ndarray
    window_min: np.ndarray
    window_min_time_s: np.ndarray
    window_end: np.ndarray
    first_fire_s: np.ndarray
    detection_time_s: np.ndarray
    stall_count: np.ndarray
    diverged: np.ndarray
    r: np.ndarray
    theta: np.ndarray
    t: np.ndarray

    @classmethod
    def from_frames(cls, sup, sup_k, wmin, wmin_k, wend, first_k, stall, diverged, r, theta, dt: float,
                    n_frames: int) -> "BatchOutput":
        """From frame indices (-1: never) as the kernels record them; frames are ``dt`` [s] apart."""
        t = np.arange(n_frames) * dt
        wmin = np.where(np.isfinite(wmin), wmin, np.nan)
        first = np.where(first_k >= 0, first_k * dt, np.nan)
        det = np.where(np.isfinite(first).any(axis=1),
                       np.nanmin(np.where(np.isfinite(first), first, np.inf), axis=1), np.nan)
        wmin_t = np.where(wmin_k >= 0, wmin_k * dt, np.nan)
        return cls(sup, sup_k * dt, wmin, wmin_t, wend, first, det, stall, diverged, r, theta, t)


def window_frames(window_s, dt: float, n_frames: int, duration_s: float) -> tuple[np.ndarray, np.ndarray]:
    """First and last frame of each scenario's detection window (none: k0 > k1).

    Parameters
    ----------
    window_s : ndarray, shape (n_scenarios, 2)
        ``[start, end]`` [s]; nan: no window.
    dt : float
        Frame [s].
    n_frames : int
        Frames of the horizon.
    duration_s : float
        Horizon [s] (for the message).

    Returns
    -------
    k0, k1 : ndarray of int64, shape (n_scenarios,)
    """
    window_s = np.asarray(window_s, dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):     # a window of 1e308 s: clipped, not cast from inf
        k0 = np.where(np.isfinite(window_s[:, 0]), np.ceil(window_s[:, 0] / dt - 1e-9), n_frames + 1)
        k1 = np.where(np.isfinite(window_s[:, 1]), np.floor(window_s[:, 1] / dt + 1e-9), -1)
        k0 = np.clip(np.nan_to_num(k0, posinf=n_frames + 1), -1, n_frames + 1).astype(np.int64)
        k1 = np.clip(np.nan_to_num(k1, posinf=n_frames - 1), -1, n_frames - 1).astype(np.int64)
    late = np.isfinite(window_s[:, 0]) & (k0 > n_frames - 1)
    if late.any():
        raise SpecError(f"scenario {int(np.flatnonzero(late)[0])}: detection window starts after the horizon "
                        f"({window_s[late][0, 0]} s > {duration_s} s)")
    return k0, k1


@dataclass(frozen=True, slots=True)
class Batch:
    """The checked inputs of a batched evaluation (see :func:`check_batch`).

    Attributes
    ----------
    P : ndarray, shape (n_scenarios, n_params)
        Kernel parameters, C-ordered, writable, finite.
    seeds : ndarray of int64, shape (n_scenarios,)
        Noise seeds.
    thresholds : ndarray, shape (n_scenarios, n_residuals)
        J_th for the first-fire times.
    k0, k1 : ndarray of int64, shape (n_scenarios,)
        First and last frame of the detection window (none: k0 > k1).
    n_frames : int
        Frames of the horizon, ``round(duration_s / frame_s) + 1``.
    """

    P: np.ndarray
    seeds: np.ndarray
    thresholds: np.ndarray
    k0: np.ndarray
    k1: np.ndarray
    n_frames: int


def check_batch(model, P, seeds, duration_s: float, window_s=None, thresholds=None) -> Batch:
    """Check and shape the inputs of ``simulator().run`` (one line naming the scenario on error)."""
    names = model.param_names
    try:
        P = np.array(P, dtype=float, order="C", copy=True)
        seeds = np.array(np.asarray(seeds, dtype=np.int64).reshape(-1), order="C", copy=True)
    except (TypeError, ValueError, OverflowError) as exc:
        raise SpecError(f"P and seeds must be numeric arrays: {exc}") from None
    if P.ndim != 2 or P.shape[1] != len(names):
        raise SpecError(f"P must have shape (n_scenarios, {len(names)}), got {P.shape}")
    N, nr = P.shape[0], len(model.residuals)
    bad = ~np.all(np.isfinite(P), axis=1)
    if bad.any():
        b = int(np.flatnonzero(bad)[0])
        raise SpecError(f"scenario {b}: parameter {names[int(np.flatnonzero(~np.isfinite(P[b]))[0])]!r} is not finite")
    seeds = np.full(N, seeds[0], dtype=np.int64) if seeds.size == 1 else seeds
    if seeds.size != N or np.any(seeds < 0):
        raise SpecError("seeds: need one non-negative seed per scenario")
    dt = float(model.frame_s)
    n_frames = int(round(duration_s / dt)) + 1 if math.isfinite(duration_s) else 0
    if n_frames < 2:
        raise SpecError(f"duration_s {duration_s} must be finite and span at least one frame")
    given = model.thresholds if thresholds is None else thresholds
    try:
        thr = np.broadcast_to(np.asarray(given, dtype=float), (N, nr)).copy()
    except (TypeError, ValueError) as exc:
        raise SpecError(f"thresholds: expected shape ({nr},) (one per residual) or ({N}, {nr}) (n_scenarios, "
                        f"n_residuals), got {_shape_of(given)}: {exc}") from None
    try:
        window_s = np.full((N, 2), np.nan) if window_s is None else np.asarray(window_s, dtype=float).reshape(N, 2)
    except (TypeError, ValueError) as exc:
        raise SpecError(f"window_s: expected shape ({N}, 2) (n_scenarios, [start, end] in s), got "
                        f"{_shape_of(window_s)}: {exc}") from None
    k0, k1 = window_frames(window_s, dt, n_frames, duration_s)
    return Batch(P, seeds, thr, k0, k1, n_frames)


def _shape_of(value) -> str:
    """The shape of an array-like argument, in words (for an error message)."""
    try:
        return str(np.shape(value))
    except ValueError:     # ragged
        return f"a ragged {type(value).__name__}"


def check_diverged(output: BatchOutput, describe=lambda b: f"scenario {b}") -> None:
    """Raise :class:`~wcopt.errors.SimulationError` naming the first diverged scenario."""
    if output.diverged.any():
        bad = np.flatnonzero(output.diverged)
        raise SimulationError(f"{len(bad)} scenario(s) diverged (non-finite state), first: {describe(int(bad[0]))}")


def parameter_matrix(model, overrides) -> np.ndarray:
    """Kernel parameters, shape (n_scenarios, n_params), from per-scenario overrides.

    Parameters
    ----------
    model : a model of the contract
        Its ``param_names`` and ``param_defaults`` fill what is not overridden.
    overrides : sequence of mapping of str to float
        Kernel parameter values per scenario.

    Raises
    ------
    SpecError
        Naming the scenario index and the parameter, for an unknown name
        or a non-finite value.
    """
    base = np.array([float(model.param_defaults[n]) for n in model.param_names])
    index = {n: i for i, n in enumerate(model.param_names)}
    P = np.tile(base, (len(overrides), 1))
    for b, ov in enumerate(overrides):
        try:
            check_parameters(ov, known=index)
        except ModelError as exc:
            raise SpecError(f"scenario {b}: {exc}") from None
        for k, v in ov.items():
            P[b, index[k]] = float(v)
    return P


def check_model(model, where: str) -> None:
    """Raise :class:`~wcopt.errors.ModelError` if ``model`` breaks the contract.

    Checks the shapes of S-bar, thresholds and units, the contract's own
    kernel parameters, and that every declared parameter maps onto a kernel
    parameter with a nominal value inside its bounds.
    """
    names = set(model.param_names)
    nr, nf = len(model.residuals), len(model.faults)
    S = np.asarray(model.designed)
    problems = []
    if S.shape != (nr, nf):
        problems.append(f"designed matrix has shape {S.shape}, expected ({nr}, {nf})")
    if len(model.thresholds) != nr or len(model.residual_units) != nr:
        problems.append(f"{len(model.thresholds)} thresholds and {len(model.residual_units)} units "
                        f"for {nr} residuals")
    problems += [f"kernel parameter {n!r} (part of the contract) is missing" for n in CONTRACT_PARAMETERS
                 if n not in names]
    decl = model.declaration
    if tuple(f.name for f in decl.faults) != tuple(model.faults):
        problems.append(f"declared faults {[f.name for f in decl.faults]} are not the S-bar columns "
                        f"{list(model.faults)}")
    kinds = list(decl.maneuvers) + list(decl.fault_kinds)
    for p in list(decl.parameters) + [p for k in kinds for p in k.parameters]:
        if p.target not in names:
            problems.append(f"parameter {p.name!r} sets kernel parameter {p.target!r}, which does not exist")
        if not (math.isnan(p.nominal) or p.lower <= p.nominal <= p.upper):     # nan: required
            problems.append(f"parameter {p.name!r}: nominal {p.nominal} outside [{p.lower}, {p.upper}]")
    problems += [f"fault kind {k.name!r} has no parameter 'onset_s'" for k in decl.fault_kinds
                 if "onset_s" not in [p.name for p in k.parameters]]
    problems += designed_problems(model.designed)
    problems += _key_problems(model)
    problems += _name_problems(model)
    dt = getattr(model, "frame_s", None)
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not 0 < dt < math.inf:
        problems.append(f"frame_s must be a finite number > 0 [s], got {dt!r}")
    if problems:
        raise ModelError(f"{where}: " + "; ".join(problems))


def _key_problems(model) -> list:
    """Keys of param_defaults and param_units that name no kernel parameter, and parameters without them."""
    names, problems = list(model.param_names), []
    decl = model.declaration
    kinds = list(decl.maneuvers) + list(decl.fault_kinds)
    groups = [("param_names", names), ("residuals", list(model.residuals)), ("faults", list(model.faults)),
              ("noise_names", list(getattr(model, "noise_names", ()))),
              ("declared parameters", [p.name for p in decl.parameters]),
              ("manoeuvre kinds", [k.name for k in decl.maneuvers]), ("fault kinds", [k.name for k in decl.fault_kinds])]
    groups += [(f"parameters of kind {k.name!r}", [p.name for p in k.parameters]) for k in kinds]
    for what, seq in groups:
        if len(set(seq)) != len(seq):
            problems.append(f"{what} has duplicates: {sorted({n for n in seq if seq.count(n) > 1})}")
    for what, mapping in (("param_defaults", model.param_defaults), ("param_units", model.param_units)):
        for key in [k for k in mapping if k not in names][:3]:
            near = difflib.get_close_matches(str(key), names, n=1)
            problems.append(f"{what} key {key!r} is not a kernel parameter" + (f" (did you mean {near[0]!r}?)" if near
                                                                                 else ""))
        missing = [n for n in names if n not in mapping]
        if missing:
            problems.append(f"{what} has no entry for {', '.join(map(repr, missing[:5]))}")
    return problems


def _name_problems(model) -> list:
    """Names and units of a contract model that would not print as themselves."""
    decl = model.declaration
    kinds = list(decl.maneuvers) + list(decl.fault_kinds)
    texts = [("residual", n) for n in model.residuals] + [("unit", u) for u in model.residual_units]
    texts += [("fault", n) for n in model.faults] + [("kind", k.name) for k in kinds]
    for p in list(decl.parameters) + [p for k in kinds for p in k.parameters]:
        texts += [("parameter", p.name), ("unit", p.unit)]
    return text_problems(texts)


def designed_problems(designed) -> list:
    """The problem of an S-bar whose entries are not all the integers -1, 0 or 1 (empty list if none)."""
    ok = all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v in (-1, 0, 1)
             for v in np.asarray(designed, dtype=object).ravel())
    return [] if ok else ["designed matrix entries must be the integers -1, 0 or 1"]


def text_problems(texts) -> list:
    """Problems of ``(what, text)`` pairs: not text, empty (a unit may be), over 64 characters, control characters.

    A model's names and units reach the terminal, the report and the
    thresholds file as they are, so they are refused when they would not
    print as themselves.
    """
    bad = []
    for what, text in texts:
        if not isinstance(text, str) or len(text) > 64 or (what != "unit" and not text) or \
                any(not ch.isprintable() for ch in text):
            bad.append(f"{what} name {text!r} must be printable text of at most 64 characters")
    return bad[:3] + ([f"... and {len(bad) - 3} more"] if len(bad) > 3 else [])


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

