"""The valve model with an unstable bank built by hand: ``FilterBank(Q, ..., ss, ...)``, no from_transfer.

rB = (y1 - G u) / (tau s - 1) realized as one block per residual; the load
check discretizes the realization and finds the pole +2 1/s in rB.
"""
import dataclasses
import importlib.util
from pathlib import Path

import sympy as sp

from wcopt.linear.filters import FilterBank
from wcopt.linear.lti import rational, s, tf_to_ss

_spec = importlib.util.spec_from_file_location("valve_base", Path(__file__).parent / "own_model" / "valve.py")
valve = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(valve)


def bank(g=4.0, k=2.0, a=10.0) -> FilterBank:
    g_, k_, a_ = rational(g), rational(k), rational(a)
    h, G, bad = a_ / (s + a_), g_ / (s + g_), 1 / (s / 2 - 1)
    Q = sp.Matrix([[k_ * h, -h, 0], [bad, 0, -bad * G], [0, h / k_, -h * G]])
    return FilterBank(Q, ("rA", "rB", "rC"), ("y1", "y2", "u"), tf_to_ss(Q, minimal=False), "by hand")


def build():
    return dataclasses.replace(valve.build(), make_filter=bank)
