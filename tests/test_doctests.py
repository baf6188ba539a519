"""The examples in wcopt's docstrings run, in the default test step: one test per module that has any.

An example that needs a whole campaign (``wcopt.run``) is marked ``# doctest: +SKIP`` where it stands;
every other one runs and must print what its docstring says. The slowest (``prove_bracket`` on the valve
model of ``tests/data/own_model``) takes a few seconds.
"""

import doctest
import importlib
import pkgutil
from pathlib import Path

import pytest

import wcopt

FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE

#: The examples name files as from the repository's root (``tests/data/own_model/valve.py``).
ROOT = Path(__file__).resolve().parent.parent


def _modules() -> list[str]:
    names = ["wcopt"] + [m.name for m in pkgutil.walk_packages(wcopt.__path__, "wcopt.")]
    return [n for n in names if not n.endswith("__main__")]     # ``python -m`` entry points run the CLI


def _examples(name: str) -> list[doctest.DocTest]:
    module = importlib.import_module(name)
    return [t for t in doctest.DocTestFinder().find(module, name) if t.examples]


MODULES = _modules()


def test_the_examples_are_many_and_found_in_the_subpackages():
    """A finder that stopped looking (a module renamed, a package without __init__) would pass silently."""
    found = {n: sum(len(t.examples) for t in _examples(n)) for n in MODULES}
    with_examples = [n for n, k in found.items() if k]
    assert len(with_examples) >= 15 and sum(found.values()) >= 60, found
    assert {"wcopt.store", "wcopt.linear.l1bound", "wcopt.library.turbulence", "wcopt.files.codec"} <= set(
        with_examples)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name, monkeypatch):
    monkeypatch.chdir(ROOT)
    tests = _examples(name)
    if not tests:
        return
    failures = []
    for test in tests:
        runner = doctest.DocTestRunner(optionflags=FLAGS)
        runner.run(test, out=failures.append)
    assert not failures, "\n".join(failures)
