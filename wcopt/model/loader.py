"""The one loader of model files given by path.

A model file (for example ``models/paper_linear.py``) defines a function,
``build`` by default, that returns a :class:`~wcopt.linear.model.LinearModel`
or a :class:`~wcopt.kernel.nonlinear.NonlinearModel`. Campaigns and the CLI
name it as ``path/to/file.py`` or ``path/to/file.py:function``. ``wcopt``
never imports the ``models/`` folder as a package.
"""

from __future__ import annotations

import hashlib
import importlib.util
import math
import re
import sys
from pathlib import Path

import numpy as np

from wcopt.errors import ModelError
from wcopt.kernel.nonlinear import NonlinearModel
from wcopt.linear.adapter import LinearAdapter
from wcopt.linear.checks import linear_problems
from wcopt.linear.model import LinearModel
from wcopt.model.contract import check_model, designed_problems, text_problems
from wcopt.kernel.rest import rest_problems
from wcopt.model.guard import _guarded

__all__ = ["load_model", "load_linear_model", "import_model_file", "model_bundle", "bundle_sha",
           "parse_model_ref", "split_model_ref"]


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
    from wcopt.errors import SpecError
    from wcopt.files.untrusted import read_text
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
    """``model`` built once at nominal and checked (:mod:`wcopt.linear.checks`), so that a broken one fails here, by name."""
    try:
        with _guarded(where):      # the model's own code: its plant and its filters
            plant = model.plant()
            bank = model.filter_bank()
        bank.check_against(plant)
    except ModelError as exc:
        text = str(exc)
        raise ModelError(text if text.startswith(where) else f"{where}: {text}") from None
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
    problems = linear_problems(model, plant, bank)
    if problems:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise ModelError(f"{where}: {problems[0]}{more}")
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
    model, where = _build(ref, base)
    if isinstance(model, LinearModel):
        model = LinearAdapter(_checked_linear(model, where))
    elif not isinstance(model, NonlinearModel):
        raise ModelError(f"{where} returned {type(model).__name__}, expected a wcopt.model.LinearModel or "
                         f"wcopt.nonlinear.NonlinearModel")
    check_model(model, where)
    if isinstance(model, NonlinearModel):
        with _guarded(where):
            problems = rest_problems(model)
        if problems:
            raise ModelError(f"{where}: " + "; ".join(problems))
    return model
