"""The valve model without a noise_std entry for the plant's noise input n2 (0.0 must be said, not implied)."""
import dataclasses
import importlib.util
from pathlib import Path

_spec = importlib.util.spec_from_file_location("valve_base", Path(__file__).parent / "own_model" / "valve.py")
valve = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(valve)


def build():
    return dataclasses.replace(valve.build(), noise_std={"n1": 0.01})


def build_explicit_zero():
    """n2 noise-free, said so: loads."""
    return dataclasses.replace(valve.build(), noise_std={"n1": 0.01, "n2": 0.0})
