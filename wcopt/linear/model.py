"""The linear model: a parametrized plant and the residual filter bank that watches it.

A model file returns a :class:`LinearModel` from its ``build`` function;
:func:`wcopt.model.loader.load_model` checks it and wraps it in
:class:`wcopt.linear.adapter.LinearAdapter`, which the engine sees through
the model contract.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Mapping

from wcopt.linear.filters import FilterBank
from wcopt.linear.plant import Plant
from wcopt.model.contract import check_parameters
from wcopt.model.guard import fence

__all__ = ["LinearModel"]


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
    rest_note : str
        Why the residuals do not decouple the commands at nominal parameters
        (a fault-free, noise-free run with a command moves them), when they
        do not; empty (the default): they do, and loading the model checks
        it (:func:`wcopt.linear.checks.decoupling_problems`). A non-empty note
        skips that check and is shown with the model.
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
    rest_note: str = ""

    def __post_init__(self):
        check_parameters(self.parameters, known=self.parameters)

    def with_parameters(self, overrides: Mapping[str, float] | None) -> Mapping[str, float]:
        """Nominal parameters updated with validated overrides.

        Parameters
        ----------
        overrides : mapping of str to float, or None
            Values of declared parameters, in their units; None or empty:
            the nominal ones.

        Returns
        -------
        mapping of str to float
            Every parameter of the model, by name.

        Raises
        ------
        ModelError
            A name the model does not declare, or a value that is not a
            finite number.
        """
        params = dict(self.parameters)
        if overrides:
            check_parameters(overrides, known=self.parameters)
            params.update({k: float(v) for k, v in overrides.items()})
        return params

    def plant(self, **overrides) -> Plant:
        """The plant at the nominal parameters with some overridden.

        Parameters
        ----------
        **overrides : float
            Values of declared parameters (:meth:`with_parameters`).

        Returns
        -------
        Plant
            What the model's ``make_plant`` builds at those parameters.
        """
        params = self.with_parameters(overrides)
        with fence():      # the model's own code
            return self.make_plant(**params)

    def filter_bank(self, **overrides) -> FilterBank:
        """The filter bank designed at the nominal parameters (with overrides).

        Parameters
        ----------
        **overrides : float
            Values of declared parameters (:meth:`with_parameters`).

        Returns
        -------
        FilterBank
            What the model's ``make_filter`` designs at those parameters.
        """
        params = self.with_parameters(overrides)
        with fence():
            return self.make_filter(**params)

