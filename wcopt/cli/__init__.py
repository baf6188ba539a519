"""The command line: ``wcopt run | simulate | signatures | gate | report | validate | detectability | migrate``.

:mod:`~wcopt.cli.parser` (argparse) -> :mod:`~wcopt.cli.commands` (one
``_cmd_<name>`` each, calling the Python API) inside the process guard of
:mod:`~wcopt.cli.process` (``main``: exit codes, one line per error,
signals); :mod:`~wcopt.cli.output` is where their text goes.
"""

from __future__ import annotations

from wcopt._package import forwarder
from wcopt.cli.parser import build_parser
from wcopt.cli.process import main

__all__ = ["main", "build_parser"]

#: Where each name that ``wcopt.cli`` had lives now; looked up on first use.
__getattr__ = forwarder("wcopt.cli", ("wcopt.cli.commands", "wcopt.cli.process", "wcopt.cli.parser",
                                      "wcopt.cli.output"))
