"""The report layer: witness replay (``replay``), figures (``figures``) and report.html (``html``).

``wcopt.report`` was a module before the package had layers; its names are
served from here.
"""

from __future__ import annotations

from wcopt._package import forwarder

#: Where each name that ``wcopt.report`` had lives now; looked up on first use.
__getattr__ = forwarder("wcopt.report", ("wcopt.report.replay", "wcopt.report.figures", "wcopt.report.html"))
