"""Exact text forms of floats, points and value trees: the one codec of stores and results.

Floats are written as :meth:`float.hex` strings (NaN with its bit pattern),
so what is read back is the value computed, bit for bit. Used by the
evaluation store (:mod:`wcopt.store`) and by optimizer results
(:meth:`wcopt.optimize.OptimizeResult.to_dict`).
"""

from __future__ import annotations

import json
import numbers
import struct
from collections.abc import Mapping
from typing import Any, Sequence

__all__ = ["encode_float", "decode_float", "point_key"]

_NAN = float("nan")
_NAN_BITS = struct.unpack("<Q", struct.pack("<d", _NAN))[0]


def encode_float(value: float | numbers.Real) -> str:
    """Exact text form of a float (``float.hex``; NaN keeps its bits).

    Parameters
    ----------
    value : float
        Any real number; integers and numpy scalars are converted with
        ``float()``.

    Returns
    -------
    str
        ``float.hex(value)`` (``'inf'``, ``'-inf'`` for infinities); the
        default NaN is ``'nan'``, any other NaN ``'nan:<16 hex digits>'``
        (its IEEE 754 bit pattern, so the sign and payload survive).

    Examples
    --------
    >>> encode_float(0.1), encode_float(-0.0), encode_float(float("inf"))
    ('0x1.999999999999ap-4', '-0x0.0p+0', 'inf')
    >>> decode_float(encode_float(5e-324)) == 5e-324
    True
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"expected a real number, got {type(value).__name__} {value!r}")
    v = float(value)
    if v != v:
        bits = struct.unpack("<Q", struct.pack("<d", v))[0]
        return "nan" if bits == _NAN_BITS else f"nan:{bits:016x}"
    return v.hex()


def decode_float(text: str) -> float:
    """Float from its :func:`encode_float` text, bit for bit.

    Parameters
    ----------
    text : str
        Output of :func:`encode_float`.

    Returns
    -------
    float
        The encoded value.

    Examples
    --------
    >>> decode_float("0x1.8p+1")
    3.0
    """
    try:
        if text.startswith("nan:"):
            value = struct.unpack("<d", struct.pack("<Q", int(text[4:], 16)))[0]
            if value == value:            # a bit pattern that is not a NaN: never written by encode_float
                raise ValueError(f"{text[:40]!r} is not a stored float (the bits of {value!r}, not of a NaN)")
            return value
        if text == "nan":
            return _NAN
        return float.fromhex(text)
    except (OverflowError, struct.error) as exc:    # an exponent or a NaN payload beyond 64 bits
        raise ValueError(f"{text[:40]!r} is not a stored float ({exc})") from None


def _encode_point(x: Sequence[float]) -> list[str]:
    if isinstance(x, (str, bytes, Mapping)):
        raise TypeError(f"x must be a sequence of floats, got {type(x).__name__}")
    try:
        items = list(x)
    except TypeError:
        raise TypeError(f"x must be a sequence of floats, got {type(x).__name__}") from None
    try:
        return [encode_float(v) for v in items]
    except TypeError as exc:
        raise TypeError(f"x must be a flat sequence of floats: {exc}") from None


def point_key(x: Sequence[float]) -> str:
    """Canonical lookup key of a point: JSON list of ``float.hex`` strings.

    Two points have the same key iff they are equal bit for bit (so ``0.0``
    and ``-0.0`` differ, as they may lead to different simulations).

    Parameters
    ----------
    x : sequence of float, shape (n_variables,)
        The point (a list, tuple or 1-D array; may be empty).

    Returns
    -------
    str
        Compact JSON, e.g. ``'["0x1.0000000000000p+0","-0x0.0p+0"]'``.

    Examples
    --------
    >>> point_key([1.0, -0.0])
    '["0x1.0000000000000p+0","-0x0.0p+0"]'
    """
    return json.dumps(_encode_point(x), separators=(",", ":"))


def _decode_point(key: str) -> tuple[float, ...]:
    items = json.loads(key)
    if not isinstance(items, list) or not all(isinstance(s, str) for s in items):
        raise ValueError("x is not a list of float.hex strings")
    return tuple(decode_float(s) for s in items)


def _encode_tree(value: Any, where: str = "values") -> Any:
    """Floats -> exact strings, ints kept, recursively (mappings and sequences)."""
    if isinstance(value, Mapping):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise TypeError(f"{where}: keys must be str, got {k!r}")
            out[k] = _encode_tree(v, f"{where}[{k!r}]")
        return out
    if isinstance(value, bool):
        raise TypeError(f"{where}: bool is not a number here, got {value!r}")
    if isinstance(value, numbers.Integral):
        return int(value)  # exact, and an int again when read
    if isinstance(value, numbers.Real):
        return encode_float(value)
    tolist = getattr(value, "tolist", None)  # numpy arrays of any shape
    if tolist is not None and not isinstance(value, (str, bytes)):
        return _encode_tree(tolist(), where)
    if isinstance(value, (list, tuple)):
        return [_encode_tree(v, f"{where}[{i}]") for i, v in enumerate(value)]
    raise TypeError(f"{where}: expected numbers, sequences or str-keyed mappings of them, "
                    f"got {type(value).__name__} {value!r}")


def _decode_tree(value: Any) -> Any:
    if isinstance(value, str):
        return decode_float(value)
    if isinstance(value, int) and not isinstance(value, bool):
        return value
    if isinstance(value, list):
        return [_decode_tree(v) for v in value]
    if isinstance(value, dict):
        return {k: _decode_tree(v) for k, v in value.items()}
    raise ValueError(f"unexpected {type(value).__name__} in stored values")


def _dumps(value: Any) -> str:
    return json.dumps(value, separators=(",", ":"))
