"""The command line: ``wcopt run | simulate | signatures | gate | report | validate | detectability | migrate``."""

from __future__ import annotations

from wcopt._package import forwarder
from wcopt.cli.commands import build_parser, main

__all__ = ["main", "build_parser"]

#: Where each name that ``wcopt.cli`` had lives now; looked up on first use.
__getattr__ = forwarder("wcopt.cli", ("wcopt.cli.commands",))
