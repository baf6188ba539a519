"""The valve model with a bank whose realization is not its Q(s): one entry of B changed by hand.

``FilterBank(Q, residuals, inputs, ss, realization)`` trusts the caller; the
load check compares ``C (jwI - A)^-1 B + D`` with Q(jw) and names rC, y2
and the frequency where they differ.
"""
import dataclasses
import importlib.util
from pathlib import Path

import numpy as np

from wcopt.linear.filters import FilterBank
from wcopt.linear.lti import StateSpace

_spec = importlib.util.spec_from_file_location("valve_base", Path(__file__).parent / "own_model" / "valve.py")
valve = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(valve)

#: The filter input whose column of B is altered, and by how much (relative).
WRONG_INPUT, FACTOR = "y2", 1.01


def bank(**p) -> FilterBank:
    good = valve.bank(**p)
    k = good.inputs.index(WRONG_INPUT)
    B = np.array(good.ss.B)
    B[:, k] *= FACTOR      # every residual fed by y2 now sees 1 % too much of it (through the states)
    return FilterBank(good.Q, good.residuals, good.inputs, StateSpace(good.ss.A, B, good.ss.C, good.ss.D), "by hand")


def build():
    return dataclasses.replace(valve.build(), make_filter=bank)
