"""The report layer: witness replay (``replay``), figures (``figures``) and report.html (``html``).

``wcopt.report`` was a module before the package had layers; its names are
served from here.
"""

from __future__ import annotations

from wcopt._package import forwarder

#: The public names of the report layer (those ``wcopt.report`` had as a module), served from their homes.
__all__ = ["WitnessTrace", "witness_traces", "FamilyIsolation", "family_isolation", "run_model",
           "witness_theta_figure", "plot_witness_theta", "convergence_figure", "plot_convergence",
           "write_report_html"]

#: Where each name that ``wcopt.report`` had lives now; looked up on first use.
__getattr__ = forwarder("wcopt.report", ("wcopt.report.replay", "wcopt.report.figures", "wcopt.report.html"))
