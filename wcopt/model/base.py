"""The model contract as a type: :class:`Model`, the base of every model the engine sees.

:mod:`wcopt.model.contract` says in words what a model declares; this module
makes it a class. Both kinds of model derive from :class:`Model`:

* :class:`wcopt.kernel.nonlinear.NonlinearModel` (casadi functions, the
  generated lock-step kernel);
* :class:`wcopt.linear.adapter.LinearAdapter` (a
  :class:`~wcopt.linear.model.LinearModel`, exact zero-order-hold simulation).

:class:`Model` declares the fields every model has (names, units, S-bar,
reference thresholds, frame, kernel parameters, the :class:`Declaration`)
and implements what follows from them once: :meth:`Model.parameters`
(overrides to the parameter matrix ``P``) and :meth:`Model.evaluate`
(scenarios to a :class:`BatchOutput`: Scenario -> ``P`` -> ``simulator().run``).
A kind of model supplies :meth:`Model.simulator` and
:meth:`Model.kernel_identity`, and, if it has one, a proof method
:attr:`Model.prove` (linear models: :func:`wcopt.linear.l1bound.prove_bracket`).
"""

from __future__ import annotations

import abc
import inspect
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, Callable, ClassVar, Mapping, Sequence

import numpy as np

from wcopt.errors import SpecError
from wcopt.model.contract import BatchOutput, Declaration, Scenario, parameter_matrix

__all__ = ["Model", "positional"]


@dataclass(frozen=True, slots=True, kw_only=True)
class Model(abc.ABC):
    """A model of the contract: what the engine, the campaign schema and the CLI know of any model.

    Attributes
    ----------
    name : str
        Label.
    residuals : tuple of str
        Residual names, in the order of every per-residual array.
    residual_units : tuple of str
        Units of r and theta, one per residual.
    thresholds : tuple of float
        Reference thresholds J_th, in each residual's unit.
    faults : tuple of str
        Fault names, the columns of S-bar.
    designed : tuple of tuple of int
        S-bar, shape (n_residuals, n_faults), entries -1, 0 or 1.
    frame_s : float
        Sample time of the residuals (FDI frame) [s].
    param_names : tuple of str
        Kernel parameters, the columns of ``P``.
    param_defaults : mapping of str to float
        Default of every kernel parameter (in its unit).
    param_units : mapping of str to str
        Unit of every kernel parameter.
    declaration : Declaration
        What campaigns may name (:mod:`wcopt.model.contract`).
    prove : callable or None
        Class attribute: the proof method of this kind of model,
        ``prove(campaign, families, S, p=..., ...) -> tuple of ProvenBound``
        (one per residual), or None when it has none (nonlinear models).
    """

    name: str
    residuals: tuple
    residual_units: tuple
    thresholds: tuple
    faults: tuple
    designed: tuple = field(repr=False)
    frame_s: float
    param_names: tuple = field(repr=False)
    param_defaults: Mapping[str, float] = field(repr=False)
    param_units: Mapping[str, str] = field(repr=False)
    declaration: Declaration = field(default_factory=Declaration, repr=False)

    prove: ClassVar[Callable[..., tuple] | None] = None

    @abc.abstractmethod
    def simulator(self, engine: str | None = None) -> Any:
        """The batched evaluation of this model's scenarios.

        Parameters
        ----------
        engine : str, optional
            The kernel to use where a model has several (a nonlinear model:
            ``lanes``, ``numba`` or ``numpy``); None: the model's default.

        Returns
        -------
        simulator
            An object whose ``run(P, seeds, duration_s, window_s=None,
            thresholds=None, traces=False)`` returns a :class:`BatchOutput`
            and whose ``model`` is this model.
        """

    @abc.abstractmethod
    def kernel_identity(self, engine: str | None = None) -> str:
        """Short name of the code that computes this model's results, for a store's hash.

        Two results computed under the same identity are bit-identical.

        Parameters
        ----------
        engine : str, optional
            The kernel it names (as for :meth:`simulator`); None: the default.

        Returns
        -------
        str
            E.g. ``"linear-zoh"`` or ``"lanes L64+8 vecmath-1 <cpu> <digest>"``.
        """

    def parameters(self, overrides: Sequence[Mapping[str, float]]) -> np.ndarray:
        """Parameter matrix, shape (n_scenarios, n_params), from per-scenario overrides.

        Parameters
        ----------
        overrides : sequence of mapping of str to float
            Kernel parameter values per scenario; the rest are
            ``param_defaults``.

        Returns
        -------
        ndarray, shape (n_scenarios, n_params)
            Columns in the order of ``param_names``.
        """
        return parameter_matrix(self, overrides)

    def evaluate(self, scenarios: Sequence[Scenario], thresholds=None, traces: bool = False,
                 simulator=None) -> BatchOutput:
        """Simulate scenarios of one horizon in a single batch: Scenario -> ``P`` -> ``simulator().run``.

        Parameters
        ----------
        scenarios : sequence of Scenario
            Scenarios sharing ``duration_s`` [s].
        thresholds : array_like, optional
            J_th per residual, shape (n_residuals,) or (n_scenarios,
            n_residuals), for the first-fire times (default: the model's).
        traces : bool
            Keep r(t) and theta(t).
        simulator : optional
            This model's simulator (:meth:`simulator`), when one is built
            already (building a compiled kernel costs seconds).

        Returns
        -------
        BatchOutput
            One row per scenario, in order.

        Raises
        ------
        SpecError
            Scenarios of several horizons (or none), or a parameter that is
            unknown or not finite (naming the scenario's index).
        """
        durations = {float(sc.duration_s) for sc in scenarios}
        if len(durations) != 1:
            raise SpecError(f"one batch needs one horizon, got {sorted(durations)} s")
        sim = self.simulator() if simulator is None else simulator
        return sim.run(self.parameters([dict(sc.parameters) for sc in scenarios]), [sc.seed for sc in scenarios],
                       durations.pop(), window_s=[list(sc.window_s) for sc in scenarios], thresholds=thresholds,
                       traces=traces)


def positional(*names: str):
    """Class decorator: a dataclass of keyword-only fields that also takes ``names`` positionally, in that order.

    A model's shared fields live in :class:`Model`, so a subclass's generated
    constructor takes them by keyword only; this keeps the positional order
    its constructor had before (``NonlinearModel("toy", init, sample, ...)``).

    Parameters
    ----------
    *names : str
        Field names, in positional order (those with defaults last).
    """
    def wrap(cls):
        init = cls.__init__
        given = {f.name: f for f in fields(cls) if f.init}

        def __init__(self, *args, **kwargs):
            if len(args) > len(names):
                raise TypeError(f"{cls.__name__}() takes {len(names)} positional arguments but {len(args)} were given")
            for name, value in zip(names, args):
                if name in kwargs:
                    raise TypeError(f"{cls.__name__}() got multiple values for argument {name!r}")
                kwargs[name] = value
            init(self, **kwargs)

        def _parameter(name, kind):
            f = given[name]
            default = f.default if f.default is not MISSING else (
                f.default_factory() if f.default_factory is not MISSING else inspect.Parameter.empty)
            return inspect.Parameter(name, kind, default=default)

        params = [inspect.Parameter("self", inspect.Parameter.POSITIONAL_OR_KEYWORD)]
        params += [_parameter(n, inspect.Parameter.POSITIONAL_OR_KEYWORD) for n in names]
        params += [_parameter(n, inspect.Parameter.KEYWORD_ONLY) for n in given if n not in names]
        __init__.__signature__ = inspect.Signature(params)
        __init__.__qualname__ = f"{cls.__qualname__}.__init__"
        __init__.__doc__ = init.__doc__
        cls.__init__ = __init__
        return cls
    return wrap
