"""Model definitions and the loader for model files given by path.

A model file (for example ``models/paper_linear.py``) defines a function,
``build`` by default, that returns a :class:`LinearModel`. Campaigns and the
CLI name it as ``path/to/file.py`` or ``path/to/file.py:function``.
``wcopt`` never imports the ``models/`` folder as a package.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from .errors import ModelError
from .filters import FilterBank
from .plant import Plant

__all__ = ["LinearModel", "load_model", "parse_model_ref"]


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
        return self.make_plant(**self.with_parameters(overrides))

    def filter_bank(self, **overrides) -> FilterBank:
        """The filter bank designed at the nominal parameters (with overrides)."""
        return self.make_filter(**self.with_parameters(overrides))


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
    """Split ``path.py[:function]`` into an absolute path and a function name."""
    path_s, _, func = str(ref).partition(":")
    path = Path(path_s)
    if base is not None and not path.is_absolute():
        path = Path(base) / path
    return path.resolve(), (func or "build")


def load_model(ref: str, base: Path | None = None) -> LinearModel:
    """Load a model from ``path/to/file.py[:function]``.

    Parameters
    ----------
    ref : str
        File path, optionally followed by ``:function`` (default ``build``).
    base : Path, optional
        Folder that a relative path is taken from (default: the working dir).

    Returns
    -------
    LinearModel

    Raises
    ------
    ModelError
        With the path named, if the file is missing, does not import, lacks
        the function or returns something that is not a model.
    """
    path, func = parse_model_ref(ref, base)
    if not path.is_file():
        raise ModelError(f"{path}: model file not found")
    mod_name = f"wcopt_model_{abs(hash(str(path)))}"
    spec = importlib.util.spec_from_file_location(mod_name, path)
    if spec is None or spec.loader is None:
        raise ModelError(f"{path}: not a Python file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[mod_name] = module
    try:
        spec.loader.exec_module(module)
    except ModelError as exc:
        raise ModelError(f"{path}: {exc}") from None
    except Exception as exc:  # a model file's own bug: report, don't trace
        raise ModelError(f"{path}: failed to import: {type(exc).__name__}: {exc}") from None
    builder = getattr(module, func, None)
    if not callable(builder):
        raise ModelError(f"{path}: has no function {func!r}")
    try:
        model = builder()
    except ModelError as exc:
        raise ModelError(f"{path}:{func}: {exc}") from None
    if not isinstance(model, LinearModel):
        raise ModelError(f"{path}:{func} returned {type(model).__name__}, expected wcopt.model.LinearModel")
    try:  # build once at nominal so that a broken model fails here, by name
        plant = model.plant()
        bank = model.filter_bank()
        bank.check_against(plant)
    except ModelError as exc:
        raise ModelError(f"{path}:{func}: {exc}") from None
    designed = np.asarray(model.designed)
    if designed.shape != (bank.n_residuals, len(plant.inputs["f"])):
        raise ModelError(
            f"{path}:{func}: designed matrix has shape {designed.shape}, expected "
            f"({bank.n_residuals}, {len(plant.inputs['f'])})"
        )
    if len(model.thresholds) != bank.n_residuals:
        raise ModelError(f"{path}:{func}: {len(model.thresholds)} thresholds for {bank.n_residuals} residuals")
    return model
