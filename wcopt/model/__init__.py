"""The model layer: the contract every model meets, its evaluation, the fence around its code, the loader.

=================  ==========================================================
module             what it owns
=================  ==========================================================
contract           declarations, Scenario, BatchOutput, check_model
base               Model: the contract as a base class (NonlinearModel, LinearAdapter)
evaluate           Narendra evaluation (eq. 16), decision (17), isolation (19)
guard              the fence around a model's own code (output, time limit)
loader             the one importer of model files: ``load_model``
=================  ==========================================================

``wcopt.model`` was a module before the package had layers; the names it
had (``LinearModel``, ``load_model``, ``fence``, ...) are served from here.
"""

from __future__ import annotations

from wcopt._package import forwarder

#: The names ``wcopt.model`` had as a module (served from their homes), and the contract's base class.
__all__ = ["LinearModel", "load_model", "load_linear_model", "import_model_file", "model_bundle", "bundle_sha",
           "parse_model_ref", "split_model_ref", "fence", "lingering_threads", "model_exit_handlers", "Model"]

#: Where each name that ``wcopt.model`` had lives now; looked up on first use.
__getattr__ = forwarder("wcopt.model", ("wcopt.model.loader", "wcopt.model.guard", "wcopt.linear.model", "wcopt.model.contract",
                                       "wcopt.model.base"))
