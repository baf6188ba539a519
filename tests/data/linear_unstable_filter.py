"""The valve model (own_model/valve.py) with residual rB filtered by 1/(tau s - 1): an unstable residual filter.

Before issue 20 it ran to the end with max |r| 3e195; ``FilterBank.from_transfer``
now refuses it, naming rB and its pole +2 1/s.
"""
import dataclasses
import importlib.util
from pathlib import Path

import sympy as sp

from wcopt.linear.filters import FilterBank
from wcopt.linear.lti import rational, s

_spec = importlib.util.spec_from_file_location("valve_base", Path(__file__).parent / "own_model" / "valve.py")
valve = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(valve)

TAU_S = 0.5


def bank(g=4.0, k=2.0, a=10.0) -> FilterBank:
    g_, k_, a_ = rational(g), rational(k), rational(a)
    h, G, bad = a_ / (s + a_), g_ / (s + g_), 1 / (rational(TAU_S) * s - 1)
    Q = sp.Matrix([[k_ * h, -h, 0], [bad, 0, -bad * G], [0, h / k_, -h * G]])
    return FilterBank.from_transfer(Q, residuals=["rA", "rB", "rC"], inputs=["y1", "y2", "u"], realization="minimal")


def build():
    return dataclasses.replace(valve.build(), make_filter=bank)
