"""The valve model whose residual rB uses a wrong command model, G = 5/(s + 5) for the plant's 4/(s + 4).

rB = h (y1 - G u) then moves with every command at nominal parameters, fault-free
and noise-free: the load check refuses it. ``build_noted`` says why it is meant
(a residual that is meant to see the command), and loads.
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


def bank(g=4.0, k=2.0, a=10.0) -> FilterBank:
    k_, a_ = rational(k), rational(a)
    h, G, G_wrong = a_ / (s + a_), rational(g) / (s + rational(g)), sp.Integer(5) / (s + 5)
    Q = sp.Matrix([[k_ * h, -h, 0], [h, 0, -h * G_wrong], [0, h / k_, -h * G]])
    return FilterBank.from_transfer(Q, residuals=["rA", "rB", "rC"], inputs=["y1", "y2", "u"], realization="minimal")


def build():
    return dataclasses.replace(valve.build(), make_filter=bank)


def build_noted():
    return dataclasses.replace(build(), rest_note="rB compares y1 with a deliberately detuned command model")
