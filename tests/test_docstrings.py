"""numpydoc validation of the public API: every name in ``wcopt.__all__`` and the public methods of its classes.

The checks enforced are listed in ``ENFORCED`` (numpydoc's codes); the ones left out are named in
``NOT_ENFORCED`` with the reason. A class documents its constructor's parameters under ``Parameters``, or,
being a dataclass, its fields under ``Attributes`` (they are the same names); a pydantic model documents
them in each field's ``description``.
"""

import dataclasses
import inspect

import pytest
from numpydoc.docscrape import ClassDoc
from numpydoc.validate import ERROR_MSGS, validate

import wcopt

#: numpydoc checks that are not enforced, and why.
NOT_ENFORCED = {
    "ES01": "an extended summary: a short function says all in its summary",
    "SA01": "a See Also section: the stage table in wcopt/__init__.py maps the modules",
    "EX01": "an Examples section: the examples that exist run in tests/test_doctests.py",
}

#: Every other numpydoc check: summary present, one line, capitalised, ending in a period, in the
#: infinitive; every parameter documented with a type and a description, none unknown; a Returns
#: section with a description; sections in order; no docstring missing.
ENFORCED = sorted(set(ERROR_MSGS) - set(NOT_ENFORCED))


def _public_names() -> list[str]:
    names = []
    for name in wcopt.__all__:
        if name.startswith("__"):
            continue
        obj = getattr(wcopt, name)
        path = f"{obj.__module__}.{obj.__qualname__}"
        names.append(path)
        if inspect.isclass(obj):
            names += [f"{path}.{m}" for m, v in vars(obj).items() if not m.startswith("_") and
                      (callable(v) or isinstance(v, (property, classmethod, staticmethod)))]
    return names


def _documented_fields(obj) -> set[str]:
    """Constructor parameters a class documents as fields (``Attributes``; a pydantic field's description)."""
    names = set()
    if dataclasses.is_dataclass(obj):
        for item in ClassDoc(obj, config={"show_class_members": False})["Attributes"]:
            if item.desc:
                names.update(n.strip() for n in item.name.split(","))
    fields = getattr(obj, "model_fields", None)      # a pydantic model
    if isinstance(fields, dict):
        names.update(n for n, f in fields.items() if getattr(f, "description", None))
    return names


def _object(path: str):
    module, _, rest = path.partition(".")
    obj = __import__(module)
    for part in path.split(".")[1:]:
        obj = getattr(obj, part)
    return obj


def _errors(path: str) -> list[str]:
    found = []
    obj = _object(path)
    for code, message in validate(path)["errors"]:
        if code not in ENFORCED:
            continue
        if code == "PR01" and inspect.isclass(obj):
            sig = inspect.signature(obj)
            missing = {p for p in sig.parameters if p not in _documented_fields(obj)}
            params = {p.name for p in ClassDoc(obj, config={"show_class_members": False})["Parameters"]}
            if not missing - params:
                continue
        found.append(f"{path}: {code} {message}")
    return found


PUBLIC = _public_names()


def test_the_public_api_is_found():
    assert len(PUBLIC) >= 30 and "wcopt.api.run" in PUBLIC and "wcopt.thresholds.ThresholdSet.residual" in PUBLIC


@pytest.mark.parametrize("path", PUBLIC)
def test_docstring_is_valid_numpydoc(path):
    errors = _errors(path)
    assert not errors, "\n".join(errors)
