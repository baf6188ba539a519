"""The package itself: its version, and the import paths its modules had before it had layers (issue 19).

Model files and scripts written against the flat package (``wcopt.plant``,
``wcopt.filters``, ``wcopt.lti``, ``wcopt.nonlinear``, ``wcopt.contract``,
...) still import: each old name is the same module object as its new home
(so ``monkeypatch`` and ``isinstance`` see one module), served by a finder
on :data:`sys.meta_path`. ``wcopt.model``, ``wcopt.report`` and
``wcopt.cli`` are packages now; their ``__init__`` serves the old names.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys

__version__ = "0.1.0"

__all__ = ["__version__", "MOVED", "MovedFinder", "install", "forwarder"]

#: Old flat module -> its module now.
MOVED = {
    "contract": "wcopt.model.contract", "evaluate": "wcopt.model.evaluate",
    "lti": "wcopt.linear.lti", "plant": "wcopt.linear.plant", "filters": "wcopt.linear.filters",
    "signals": "wcopt.linear.signals", "simulate": "wcopt.linear.simulate", "adapter": "wcopt.linear.adapter",
    "detectability": "wcopt.linear.detectability", "l1bound": "wcopt.linear.l1bound",
    "signatures": "wcopt.linear.signatures",
    "nonlinear": "wcopt.kernel.nonlinear", "codegen": "wcopt.kernel.codegen", "lanes": "wcopt.kernel.lanes",
    "vecmath": "wcopt.kernel.vecmath", "rng": "wcopt.kernel.rng",
    "maneuvers": "wcopt.library.maneuvers", "turbulence": "wcopt.library.turbulence",
    "symbolic": "wcopt.library.symbolic",
    "export": "wcopt.files.export", "schemas": "wcopt.files.schemas", "migrate": "wcopt.files.migrate",
    "untrusted": "wcopt.files.untrusted", "outdir": "wcopt.files.outdir", "runrecord": "wcopt.files.runrecord",
    "codec": "wcopt.files.codec",
    "gate": "wcopt.checks.gate", "validate": "wcopt.checks.validate",
}


class _Alias(importlib.abc.Loader):
    """Loads an old name as the module that now lives elsewhere."""

    def __init__(self, target: str):
        self.target = target

    def create_module(self, spec):
        return importlib.import_module(self.target)

    def exec_module(self, module) -> None:
        """Nothing to run: the target module ran when it was imported."""

    def get_code(self, fullname: str):
        """The target's code, for ``python -m wcopt.<old name>`` (runpy runs it as ``__main__``)."""
        import importlib.util
        spec = importlib.util.find_spec(self.target)
        loader = spec.loader if spec is not None else None
        return loader.get_code(self.target) if isinstance(loader, importlib.abc.InspectLoader) else None

    def is_package(self, fullname: str) -> bool:
        """An old flat name is a module, never a package."""
        return False


class MovedFinder(importlib.abc.MetaPathFinder):
    """Finds ``wcopt.<old name>`` for every entry of :data:`MOVED`."""

    def find_spec(self, fullname, path=None, target=None):
        head, _, leaf = fullname.partition(".")
        if head != "wcopt" or leaf not in MOVED:
            return None
        return importlib.machinery.ModuleSpec(fullname, _Alias(MOVED[leaf]))


def install() -> None:
    """Put the finder on :data:`sys.meta_path` once."""
    if not any(isinstance(f, MovedFinder) for f in sys.meta_path):
        sys.meta_path.append(MovedFinder())


def forwarder(package: str, homes: tuple):
    """A module ``__getattr__`` (PEP 562) for a package that was a module: each name from its first home that has it.

    Parameters
    ----------
    package : str
        The package's name, for the AttributeError.
    homes : tuple of str
        Modules to look in, in order; imported on first use.
    """
    def __getattr__(name: str):
        if not name.startswith("__"):
            for home in homes:
                module = importlib.import_module(home)
                if hasattr(module, name):
                    return getattr(module, name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")
    return __getattr__
