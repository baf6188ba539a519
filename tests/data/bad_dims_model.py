"""A model whose plant has mismatched dimensions (B has 2 columns, 3 input names)."""
from wcopt.model import LinearModel
from wcopt.plant import Plant


def build():
    def plant(**p):
        return Plant.from_state_space([[-1.0]], [[1.0, 1.0]], [[1.0]], [[0.0, 0.0]],
                                      inputs={"u": ["u"], "f": ["f1", "f2"]}, outputs=["y"])
    return LinearModel("bad", {"a": 1.0}, {"a": "-"}, plant, plant, ((1,),), 0.2, 0.2, 0.2, (1.0,), {}, ("-",))
