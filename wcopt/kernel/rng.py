"""Counter-based normal random numbers keyed by (seed, step, channel).

No generator state is carried: the k-th sample of channel c for seed s is
a pure function ``normal(s, k, c)``, so memory does not grow with the
horizon, scenarios can run in any order or batch, and a witness replays
exactly. Construction: SplitMix64 finalizers chain the three keys into two
independent 64-bit words, turned into uniforms on (0, 1) with 53 bits and
then into one standard normal by Box-Muller.

The numba (scalar) and numpy (vectorized) forms perform the same integer
and floating-point operations and agree bit for bit. The lane form
(:data:`normal_lane`, for the SIMD lane kernel) draws from the same keys
with the same integer hashing, but takes its log and cos from
:mod:`wcopt.vecmath`, so it vectorizes; it agrees with the others to a few
ulp (not bit for bit).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["normal_scalar", "normal_array", "normal_lane", "seed_key", "float53"]

_M1 = 0xBF58476D1CE4E5B9
_M2 = 0x94D049BB133111EB
_GOLDEN = 0x9E3779B97F4A7C15
_MASK = (1 << 64) - 1
_TWO_PI = 2.0 * math.pi
_INV53 = 1.0 / 9007199254740992.0  # 2**-53
_TWO52 = 4503599627370496.0         # 2**52


def _mix_py(z: int) -> int:
    z &= _MASK
    z = ((z ^ (z >> 30)) * _M1) & _MASK
    z = ((z ^ (z >> 27)) * _M2) & _MASK
    return z ^ (z >> 31)


def _normal_py(seed: int, step: int, channel: int) -> float:
    """Reference implementation on Python integers (for tests)."""
    h = _mix_py(_mix_py(_mix_py(seed * _GOLDEN + 1) + step * _GOLDEN) + channel)
    h2 = _mix_py(h + _GOLDEN)
    u1 = ((h >> 11) + 0.5) * _INV53
    u2 = ((h2 >> 11) + 0.5) * _INV53
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(_TWO_PI * u2)


def _build_scalar():
    try:
        import numba
    except ImportError:  # pragma: no cover
        return None
    M1, M2, G = np.uint64(_M1), np.uint64(_M2), np.uint64(_GOLDEN)
    s30, s27, s31, s11, one = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11), np.uint64(1)

    @numba.njit(cache=True, inline="always")
    def mix(z):
        z = (z ^ (z >> s30)) * M1
        z = (z ^ (z >> s27)) * M2
        return z ^ (z >> s31)

    @numba.njit(cache=True)
    def normal_scalar(seed, step, channel):
        h = mix(mix(mix(np.uint64(seed) * G + one) + np.uint64(step) * G) + np.uint64(channel))
        h2 = mix(h + G)
        u1 = (float(h >> s11) + 0.5) * _INV53
        u2 = (float(h2 >> s11) + 0.5) * _INV53
        return math.sqrt(-2.0 * math.log(u1)) * math.cos(_TWO_PI * u2)

    return normal_scalar


#: ``normal_scalar(seed, step, channel) -> float``, numba-compiled (None without numba).
normal_scalar = _build_scalar()


def _build_lane():
    try:
        import numba
    except ImportError:  # pragma: no cover
        return None, None, None
    from . import vecmath
    M1, M2, G = np.uint64(_M1), np.uint64(_M2), np.uint64(_GOLDEN)
    s30, s27, s31, s11, one = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11), np.uint64(1)

    # not cached: the lane kernel links their IR and LLVM inlines them (cached code cannot be)
    @numba.njit(inline="always")
    def mix(z):
        z = (z ^ (z >> s30)) * M1
        z = (z ^ (z >> s27)) * M2
        return z ^ (z >> s31)

    @numba.njit
    def seed_key(seed):
        return mix(np.uint64(seed) * G + one)

    magic, low32, s32 = np.uint64(0x4330000000000000), np.uint64(0xFFFFFFFF), np.uint64(32)

    @numba.njit(inline="always")
    def float53(v):
        """float(v) for v < 2**53, exactly, in instructions that pack without AVX-512 (which alone
        converts 64-bit integers in vectors): each 32-bit half is the mantissa of 2**52 + half,
        and hi * 2**32 + lo is an integer below 2**53, so every step is exact."""
        hi = vecmath.as_float64(np.int64((v >> s32) | magic)) - _TWO52
        lo = vecmath.as_float64(np.int64((v & low32) | magic)) - _TWO52
        return hi * 4294967296.0 + lo

    @numba.njit
    def normal_lane(key, step, channel):
        h = mix(mix(key + np.uint64(step) * G) + np.uint64(channel))
        h2 = mix(h + G)
        u1 = (float53(h >> s11) + 0.5) * _INV53
        u2 = (float53(h2 >> s11) + 0.5) * _INV53
        return math.sqrt(-2.0 * vecmath.log(u1)) * vecmath.cos(_TWO_PI * u2)

    return seed_key, normal_lane, float53


#: ``seed_key(seed) -> uint64``: the seed's part of the key, computed once per scenario (None without numba).
#: ``normal_lane(seed_key(seed), step, channel) -> float``: branch-free, vectorizable (None without numba).
#: ``float53(v) -> float``: float(v) of a uint64 below 2**53, exact, in packable instructions (None without numba).
seed_key, normal_lane, float53 = _build_lane()


def _mix_np(z: np.ndarray) -> np.ndarray:
    z = (z ^ (z >> np.uint64(30))) * np.uint64(_M1)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(_M2)
    return z ^ (z >> np.uint64(31))


def normal_array(seed, step, channel) -> np.ndarray:
    """Standard normals for broadcast arrays of (seed, step, channel).

    Parameters
    ----------
    seed, step, channel : int or array_like of int (0 <= key < 2**63)
        Keys; broadcast against each other.

    Returns
    -------
    ndarray of float
        Same broadcast shape; ``normal_array(s, k, c) == normal_scalar(s, k, c)``.

    Examples
    --------
    >>> float(normal_array(1, 0, 0)) == float(normal_array(1, 0, 0))
    True
    """
    with np.errstate(over="ignore"):
        s = np.asarray(seed, dtype=np.uint64)
        k = np.asarray(step, dtype=np.uint64)
        c = np.asarray(channel, dtype=np.uint64)
        G = np.uint64(_GOLDEN)
        h = _mix_np(_mix_np(_mix_np(s * G + np.uint64(1)) + k * G) + c)
        h2 = _mix_np(h + G)
        u1 = ((h >> np.uint64(11)).astype(np.float64) + 0.5) * _INV53
        u2 = ((h2 >> np.uint64(11)).astype(np.float64) + 0.5) * _INV53
        return np.sqrt(-2.0 * np.log(u1)) * np.cos(_TWO_PI * u2)
