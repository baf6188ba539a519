"""Small helpers shared by the casadi signal libraries (manoeuvres, faults).

They let one function accept plain numbers (checked at once) or casadi
symbols (left to the compiled kernel).
"""

from __future__ import annotations

import numbers

import casadi as ca
import numpy as np

from wcopt.errors import SpecError

__all__ = ["numeric_value", "kind_code"]


def numeric_value(v) -> float | None:
    """The value of ``v`` if it is a numeric scalar, else None (symbolic).

    Examples
    --------
    >>> numeric_value(2), numeric_value(ca.SX.sym("x")) is None
    (2.0, True)
    """
    if isinstance(v, (bool, np.bool_, numbers.Real)):
        return float(v)
    if isinstance(v, np.ndarray) and v.size == 1:
        return float(v.reshape(-1)[0])
    if isinstance(v, ca.DM) and v.numel() == 1:
        return float(v)
    if isinstance(v, ca.SX) and v.numel() == 1 and v.is_constant():
        return float(ca.evalf(v))
    return None


def kind_code(kind, kinds: tuple, what: str) -> int:
    """Index of ``kind`` (a name or a numeric code) in ``kinds``, with a clear error.

    Examples
    --------
    >>> kind_code("b", ("a", "b"), "thing")
    1
    """
    if isinstance(kind, str):
        if kind not in kinds:
            raise SpecError(f"unknown {what} kind {kind!r}; use one of {list(kinds)}")
        return kinds.index(kind)
    v = numeric_value(kind)
    if v is None or v != int(v) or not 0 <= v < len(kinds):
        raise SpecError(f"{what} code {kind!r} is not one of 0..{len(kinds) - 1}")
    return int(v)
