"""Exception hierarchy of wcopt.

Every error a user can cause by bad input derives from :class:`WcoptError`;
the CLI turns it into one line and exit code 2.
"""

__all__ = ["WcoptError", "SpecError", "ModelError", "SimulationError"]


class WcoptError(Exception):
    """Base class of all errors raised by wcopt on bad input or bad data."""


class SpecError(WcoptError, ValueError):
    """A campaign or command-line specification is invalid (names the field)."""


class ModelError(WcoptError, ValueError):
    """A plant, filter or model file is invalid (dimensions, names, values)."""


class SimulationError(WcoptError, RuntimeError):
    """A simulation diverged or produced non-finite values (names the scenario)."""
