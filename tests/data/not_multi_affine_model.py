"""A first-order valve whose pole is written with its time constant: x' = (u - x) / tau (1/tau is not affine).

The L1 proof needs plant matrices multi-affine in the searched parameters;
searching ``tau`` makes ``wcopt run`` say so on the terminal
(tests/test_messages.py).
"""

import sympy as sp

from wcopt.filters import FilterBank
from wcopt.lti import rational, s
from wcopt.model import LinearModel
from wcopt.plant import Plant


def plant(tau=0.25) -> Plant:
    # columns: u | f1 | n1
    return Plant.from_state_space(
        [[-1.0 / tau]], [[1.0 / tau, 0.0, 0.0]], [[1.0]], [[0.0, 1.0, 1.0]],
        inputs={"u": ["u"], "f": ["f1"], "n": ["n1"]}, outputs=["y1"],
        units={"u": "mm", "f1": "mm", "n1": "mm", "y1": "mm"}, name="valve_tau")


def bank(tau=0.25) -> FilterBank:
    G = 1 / (rational(tau) * s + 1)
    h = 10 / (s + 10)
    return FilterBank.from_transfer(sp.Matrix([[h, -h * G]]), residuals=["r1"], inputs=["y1", "u"],
                                    realization="minimal")


def build() -> LinearModel:
    return LinearModel(name="valve_tau", parameters={"tau": 0.25}, parameter_units={"tau": "s"},
                       make_plant=plant, make_filter=bank, designed=((1,),), alpha=0.5, beta=0.5, gamma=0.5,
                       thresholds=(0.3,), noise_std={"n1": 0.01}, residual_units=("mm",),
                       parameter_bounds={"tau": (0.1, 1.0)})
