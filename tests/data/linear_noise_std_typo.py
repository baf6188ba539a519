"""The valve model with a misspelled noise_std key: 'n_2' for the flow sensor's noise input n2.

Before issue 20 the flow sensor's noise was silently 0.
"""
import dataclasses
import importlib.util
from pathlib import Path

_spec = importlib.util.spec_from_file_location("valve_base", Path(__file__).parent / "own_model" / "valve.py")
valve = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(valve)


def build():
    return dataclasses.replace(valve.build(), noise_std={"n1": 0.01, "n_2": 0.02})
