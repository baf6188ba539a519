import numpy as np
import pytest
import sympy as sp

from wcopt.errors import ModelError
from wcopt.lti import s
from wcopt.plant import Plant


def test_paper_plant_closes_the_loop_on_y1(paper_model):
    """Hand derivation: x' = -k x + k u - k fs1 + ka fa, y = [1, kf, 1]' x + fs."""
    p = paper_model.plant()
    k, ka, kf = 15, sp.Rational(15, 2), sp.Rational(13, 10)
    G = p.tf
    expected_u = sp.Matrix([k / (s + k), kf * k / (s + k), k / (s + k)])
    expected_fs1 = sp.Matrix([s / (s + k), -kf * k / (s + k), -k / (s + k)])
    expected_fa = sp.Matrix([ka / (s + k), kf * ka / (s + k), ka / (s + k)])
    for got, exp in ((p.tf_of("u")[:, 0], expected_u), (p.tf_of("f")[:, 0], expected_fs1),
                     (p.tf_of("f")[:, 3], expected_fa)):
        assert sp.simplify(got - exp) == sp.zeros(3, 1)
    assert p.tf_of("f")[:, 1] == sp.Matrix([0, 1, 0])
    assert G.shape == (3, 8)


def test_plant_groups_and_units(paper_model):
    p = paper_model.plant()
    assert p.inputs["u"] == ("u",)
    assert p.inputs["f"] == ("fs1", "fs2", "fs3", "fa")
    assert p.units["fs2"] == "deg" and p.units["fa"] == "mA"
    assert p.indices("f") == [1, 2, 3, 4]
    with pytest.raises(ModelError, match="no fault named 'fs9'"):
        p.fault_index("fs9")


def test_plant_validation_errors():
    ok = dict(A=[[-1.0]], B=[[1.0, 1.0]], C=[[1.0]], D=[[0.0, 0.0]])
    Plant.from_state_space(**ok, inputs={"u": ["u"], "f": ["f1"]}, outputs=["y"])
    with pytest.raises(ModelError, match="2 columns but 3 input names"):
        Plant.from_state_space(**ok, inputs={"u": ["u"], "f": ["f1", "f2"]}, outputs=["y"])
    with pytest.raises(ModelError, match="duplicate"):
        Plant.from_state_space(**ok, inputs={"u": ["u"], "f": ["u"]}, outputs=["y"])
    with pytest.raises(ModelError, match="non-finite"):
        Plant.from_state_space(A=[[np.nan]], B=ok["B"], C=ok["C"], D=ok["D"],
                               inputs={"u": ["u"], "f": ["f1"]}, outputs=["y"])
    with pytest.raises(ModelError, match="fault input"):
        Plant.from_state_space(**ok, inputs={"u": ["u"], "n": ["n1"]}, outputs=["y"])
    with pytest.raises(ModelError, match="unknown input groups"):
        Plant.from_state_space(**ok, inputs={"u": ["u"], "x": ["f1"]}, outputs=["y"])


def test_plant_from_transfer_realizes_it():
    G = sp.Matrix([[3 / (s + 3), 1]])
    p = Plant.from_transfer(G, inputs={"u": ["u"], "f": ["f"]}, outputs=["y"])
    assert p.ss.n_states == 1
    assert np.allclose(p.ss.D, [[0.0, 1.0]])
    with pytest.raises(ModelError, match="free symbols"):
        Plant.from_transfer(sp.Matrix([[sp.Symbol("k") / (s + 1), 1]]), inputs={"u": ["u"], "f": ["f"]}, outputs=["y"])
