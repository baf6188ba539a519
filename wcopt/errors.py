"""Exception hierarchy of wcopt.

Every error a user can cause by bad input derives from :class:`WcoptError`;
the CLI turns it into one line and exit code 2, whatever its kind.

The kinds::

    WcoptError
    ├── SpecError            a flag, an argument or a file's content is invalid
    │   ├── CampaignError    a campaign file is invalid, or too large to run
    │   ├── StoreError       the evaluation store or its run folder cannot be used
    │   ├── DiskError        the operating system refused a read or a write
    │   └── SchedulerError   the dask scheduler (or its workers) cannot be used
    ├── ModelError           a plant, filter or model file is invalid
    └── SimulationError      a simulation diverged, or a worker failed

:class:`CampaignError`, :class:`StoreError`, :class:`DiskError` and
:class:`SchedulerError` derive from :class:`SpecError` because wcopt raised a
SpecError for each of them before they had a class of their own: an
``except SpecError`` keeps catching them, and ``except StoreError`` (say)
tells one kind from the others. Like SpecError, each is also a
:class:`ValueError`.

Examples
--------
>>> from wcopt.errors import DiskError, SpecError, WcoptError
>>> issubclass(DiskError, SpecError) and issubclass(SpecError, WcoptError)
True
>>> str(DiskError("out/report.md: cannot write: No space left on device"))
'out/report.md: cannot write: No space left on device'
"""

__all__ = ["WcoptError", "SpecError", "CampaignError", "StoreError", "DiskError", "SchedulerError",
           "ModelError", "SimulationError"]


class WcoptError(Exception):
    """Base class of all errors raised by wcopt on bad input or bad data."""


class SpecError(WcoptError, ValueError):
    """A command-line flag, an argument or a file's content is invalid (names the flag or field).

    The base of the kinds below, which were SpecErrors before they had a
    class of their own.
    """


class CampaignError(SpecError):
    """A campaign file is invalid, or the campaign it describes is too large to run.

    Not a mapping, a version-1 campaign, an unknown or ill-typed field, a
    name the model does not declare (names the file, line and field), or
    more simulations, memory or families than the limits allow (names the
    figure and the limit). A file that cannot be read or parsed as YAML is
    a plain SpecError, as any untrusted file is.
    """


class StoreError(SpecError):
    """The evaluation store, or the run folder it belongs to, cannot be used.

    Not a store, corrupt, another campaign's (a different store hash),
    locked by another wcopt process, or a run folder whose files come from
    different runs. The store is left as it was; the line says what to do.
    """


class DiskError(SpecError):
    """The operating system refused a read or a write: a full disk, no permission, an I/O error.

    Names the file and the system's reason. What was committed or written
    before is intact; the same command resumes once the cause is fixed.
    """


class SchedulerError(SpecError):
    """The dask scheduler cannot be used: a bad address, no scheduler or no handshake there, no worker.

    Also dask.distributed not installed, and workers that expand the
    campaign otherwise than the driver (other wcopt versions).
    """


class ModelError(WcoptError, ValueError):
    """A plant, filter or model file is invalid (dimensions, names, values)."""


class SimulationError(WcoptError, RuntimeError):
    """A simulation diverged or produced non-finite values (names the scenario)."""
