"""A model with a non-finite nominal parameter."""
import importlib.util
from pathlib import Path

from wcopt.model import LinearModel

_spec = importlib.util.spec_from_file_location("paper", Path(__file__).parents[2] / "models" / "paper_linear.py")
_paper = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_paper)


def build():
    m = _paper.build()
    return LinearModel(**{**{f: getattr(m, f) for f in m.__dataclass_fields__},
                          "parameters": {**m.parameters, "ka": float("nan")}})
