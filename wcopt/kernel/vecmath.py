"""Branch-free elementary functions that LLVM can vectorize.

A call to libm (``math.sin``, ``math.exp``, ...) inside a loop stops LLVM's
loop vectorizer, and numba has no vector math library here. These are
numba-jittable replacements written as straight-line arithmetic: Cody-Waite
argument reduction, polynomial kernels (fdlibm's minimax coefficients, or
Taylor series where those converge fast enough) and every branch a select.
Inside a lane loop they compile to packed AVX-512/AVX2 instructions.

Accuracy, measured against numpy over the whole double range and stated in
units in the last place (ulp) of the reference (``tests/test_vecmath.py``
holds them to these bounds):

========  =====================================================  =====
function  range of the bound                                     ulp
========  =====================================================  =====
sin, cos  ``|x| <= 2**40`` (beyond: finite, in [-1, 1], inexact)   2
exp       all doubles (denormal results included)                2
expm1     all doubles                                            3
log       all doubles (denormal arguments included)              2
atan2     all pairs of doubles                                   3
floor     exact (``llvm.floor``)                                 0
========  =====================================================  =====

Special values follow C99: NaN in gives NaN out; ``exp(inf) = inf``,
``exp(-inf) = 0``, ``log(0) = -inf``, ``log(x < 0) = NaN``,
``sin(inf) = NaN``, ``atan2(+-inf, +-inf) = +-pi/4, +-3pi/4``; a denormal
argument is handled as any other number (no flush to zero). The sign of a
zero result is not guaranteed (the kernel runs with ``nsz``).

The functions are compiled without fast-math flags; LLVM inlines them into
the caller keeping their own (strict) instruction flags.
"""

from __future__ import annotations

import math

import numba
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

__all__ = ["VERSION", "ULP_BOUNDS", "sin", "cos", "exp", "expm1", "log", "atan2", "floor", "fma", "as_int64",
           "as_float64"]

#: Name of this set of implementations: part of the kernel's identity (a change here changes stored bits).
VERSION = "vecmath-1"

#: The ulp bound each function is tested to (see the module docstring for the ranges).
ULP_BOUNDS = {"sin": 2.0, "cos": 2.0, "exp": 2.0, "expm1": 3.0, "log": 2.0, "atan2": 3.0, "floor": 0.0}

_f64 = ir.DoubleType()
_i64 = ir.IntType(64)


@intrinsic
def fma(typingctx, a, b, c):
    """``a * b + c`` with one rounding (``llvm.fma``; a vfmadd on FMA hardware)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(_f64, [_f64, _f64, _f64])
        return builder.call(builder.module.declare_intrinsic("llvm.fma", [_f64], fnty), args)
    return sig, codegen


def _unary_intrinsic(llvm_name):
    @intrinsic
    def f(typingctx, x):
        sig = types.float64(types.float64)

        def codegen(context, builder, signature, args):
            return builder.call(builder.module.declare_intrinsic(llvm_name, [_f64]), args)
        return sig, codegen
    return f


#: ``floor(x)`` as a float (``llvm.floor``: vrndscalepd, exact).
floor = _unary_intrinsic("llvm.floor")
_rint = _unary_intrinsic("llvm.rint")    # nearest, ties to even


@intrinsic
def as_int64(typingctx, x):
    """The bits of a float64 as an int64 (a bitcast)."""
    sig = types.int64(types.float64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], _i64)
    return sig, codegen


@intrinsic
def as_float64(typingctx, i):
    """The bits of an int64 as a float64 (a bitcast)."""
    sig = types.float64(types.int64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], _f64)
    return sig, codegen


_jit = numba.njit(error_model="numpy")   # not cached: callers link (and inline) the IR
_INF = math.inf
_NAN = math.nan

# ---------------------------------------------------------------- exp, expm1
_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01     # 32 significant bits: n * _LN2_HI is exact for |n| < 2**20
_LN2_LO = 1.90821492927058770002e-10
_EXP_MAX = 709.782712893384              # exp overflows above
_EXP_MIN = -745.1332191019412            # exp underflows to 0 below


@_jit
def _pow2(n):
    """2**n for an integer-valued float n in [-1022, 1023], built from its bits."""
    return as_float64((int(n) + 1023) << 52)


@_jit
def _exp_poly(r):
    """exp(r) for |r| <= ln(2)/2: Taylor to degree 13 (truncation < 1e-17)."""
    p = 1.0 / 6227020800.0
    p = p * r + 1.0 / 479001600.0
    p = p * r + 1.0 / 39916800.0
    p = p * r + 1.0 / 3628800.0
    p = p * r + 1.0 / 362880.0
    p = p * r + 1.0 / 40320.0
    p = p * r + 1.0 / 5040.0
    p = p * r + 1.0 / 720.0
    p = p * r + 1.0 / 120.0
    p = p * r + 1.0 / 24.0
    p = p * r + 1.0 / 6.0
    p = p * r + 0.5
    p = p * r + 1.0
    return p * r + 1.0


@_jit
def exp(x):
    """e**x, branch-free (2 ulp)."""
    xc = x if x < 710.0 else 710.0
    xc = xc if xc > -746.0 else -746.0          # also maps NaN to -746 (fixed below)
    fn = _rint(xc * _LOG2E)
    r = (xc - fn * _LN2_HI) - fn * _LN2_LO
    n1 = floor(fn * 0.5)                         # 2**n = 2**n1 * 2**n2, each a normal number
    y = (_exp_poly(r) * _pow2(n1)) * _pow2(fn - n1)
    y = _INF if x > _EXP_MAX else y
    y = 0.0 if x < _EXP_MIN else y
    return x if x != x else y


@_jit
def _expm1_poly(r):
    """exp(r) - 1 for |r| <= ln(2)/2: Taylor to degree 14."""
    p = 1.0 / 87178291200.0
    p = p * r + 1.0 / 6227020800.0
    p = p * r + 1.0 / 479001600.0
    p = p * r + 1.0 / 39916800.0
    p = p * r + 1.0 / 3628800.0
    p = p * r + 1.0 / 362880.0
    p = p * r + 1.0 / 40320.0
    p = p * r + 1.0 / 5040.0
    p = p * r + 1.0 / 720.0
    p = p * r + 1.0 / 120.0
    p = p * r + 1.0 / 24.0
    p = p * r + 1.0 / 6.0
    p = p * r + 0.5
    return (p * r) * r + r


@_jit
def expm1(x):
    """e**x - 1, accurate near 0, branch-free (3 ulp)."""
    xc = x if x < 40.0 else 40.0
    xc = xc if xc > -40.0 else -40.0
    fn = _rint(xc * _LOG2E)
    r = (xc - fn * _LN2_HI) - fn * _LN2_LO
    s = _pow2(fn)
    y = s * _expm1_poly(r) + (s - 1.0)
    y = exp(x) if x > 40.0 else y               # e**x - 1 rounds to e**x there
    y = -1.0 if x < -40.0 else y
    return x if x != x else y


# ---------------------------------------------------------------- log (fdlibm e_log.c)
_LG1 = 6.666666666666735130e-01
_LG2 = 3.999999999940941908e-01
_LG3 = 2.857142874366239149e-01
_LG4 = 2.222219843214978396e-01
_LG5 = 1.818357216161805012e-01
_LG6 = 1.531383769920937332e-01
_LG7 = 1.479819860511658591e-01
_SQRT2 = 1.4142135623730951
_TINY = 2.2250738585072014e-308               # smallest normal
_TWO54 = 18014398509481984.0
_MANT = (1 << 52) - 1
_ONE_BITS = 0x3FF0000000000000


@_jit
def log(x):
    """Natural logarithm, branch-free (2 ulp); denormal arguments scaled first."""
    sub = x < _TINY
    xs = x * _TWO54 if sub else x
    xs = 1.0 if not (xs > 0.0) else xs           # zero, negative, NaN: fixed below
    xs = 1.0 if xs == _INF else xs
    i = as_int64(xs)
    e = float((i >> 52) - 1023) - (54.0 if sub else 0.0)
    m = as_float64((i & _MANT) | _ONE_BITS)       # [1, 2)
    big = m > _SQRT2
    m = m * 0.5 if big else m                    # [sqrt(2)/2, sqrt(2))
    e = e + 1.0 if big else e
    f = m - 1.0
    s = f / (2.0 + f)
    z = s * s
    w = z * z
    t1 = w * (_LG2 + w * (_LG4 + w * _LG6))
    t2 = z * (_LG1 + w * (_LG3 + w * (_LG5 + w * _LG7)))
    R = t2 + t1
    hfsq = 0.5 * f * f
    y = e * _LN2_HI - ((hfsq - (s * (hfsq + R) + e * _LN2_LO)) - f)
    y = _INF if x == _INF else y
    y = -_INF if x == 0.0 else y
    y = _NAN if x < 0.0 else y
    return x if x != x else y


# ---------------------------------------------------------------- sin, cos (fdlibm kernels)
_S1 = -1.66666666666666324348e-01
_S2 = 8.33333333332248946124e-03
_S3 = -1.98412698298579493134e-04
_S4 = 2.75573137070700676789e-06
_S5 = -2.50507602534068634195e-08
_S6 = 1.58969099521155010221e-10
_C1 = 4.16666666666666019037e-02
_C2 = -1.38888888888741095749e-03
_C3 = 2.48015872894767294178e-05
_C4 = -2.75573143513906633035e-07
_C5 = 2.08757232129817482790e-09
_C6 = -1.13596475577881948265e-11
_TWO_OVER_PI = 0.6366197723675814
# pi/2 = _PIO2_1 + _PIO2_2 + _PIO2_3 to 159 bits (each the rounding of the remainder)
_PIO2_1 = 1.5707963267948966
_PIO2_2 = 6.123233995736766e-17
_PIO2_3 = -1.4973849048591698e-33


@_jit
def _sin_kernel(r):
    z = r * r
    v = z * r
    p = _S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))
    return r + v * (_S1 + z * p)


@_jit
def _cos_kernel(r):
    z = r * r
    p = z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))
    hz = 0.5 * z
    w = 1.0 - hz
    return w + (((1.0 - w) - hz) + z * p)


@_jit
def _reduce(x):
    """(r, q): x = (4k + q) pi/2 + r, |r| <= pi/4, q in {0, 1, 2, 3} (a float); FMA Cody-Waite."""
    xs = x if abs(x) < _INF else 0.0             # inf, NaN: fixed by the caller
    fn = _rint(xs * _TWO_OVER_PI)
    r = fma(-fn, _PIO2_1, xs)
    r = fma(-fn, _PIO2_2, r)
    r = fma(-fn, _PIO2_3, r)
    r = r if abs(xs) < 4503599627370496.0 else 0.0   # |x| >= 2**52: no Payne-Hanek; stay in [-1, 1]
    q = fn - 4.0 * floor(fn * 0.25)
    return r, q


@_jit
def sin(x):
    """Sine, branch-free (2 ulp for |x| <= 2**40)."""
    r, q = _reduce(x)
    s, c = _sin_kernel(r), _cos_kernel(r)
    odd = (q == 1.0) | (q == 3.0)
    y = c if odd else s
    y = -y if q >= 2.0 else y
    return x - x if not (abs(x) < _INF) else y   # inf - inf, NaN: NaN


@_jit
def cos(x):
    """Cosine, branch-free (2 ulp for |x| <= 2**40)."""
    r, q = _reduce(x)
    s, c = _sin_kernel(r), _cos_kernel(r)
    odd = (q == 1.0) | (q == 3.0)
    y = s if odd else c
    y = -y if (q == 1.0) | (q == 2.0) else y
    return x - x if not (abs(x) < _INF) else y


# ---------------------------------------------------------------- atan2 (fdlibm s_atan.c kernel)
_AT = (3.33333333333329318027e-01, -1.99999999998764832476e-01, 1.42857142725034663711e-01,
       -1.11111104054623557880e-01, 9.09088713343650656196e-02, -7.69187620504482999495e-02,
       6.66107313738753120669e-02, -5.83357013379057348645e-02, 4.97687799461593236017e-02,
       -3.65315727442169155270e-02, 1.62858201153657823623e-02)
_AT0, _AT1, _AT2, _AT3, _AT4, _AT5, _AT6, _AT7, _AT8, _AT9, _AT10 = _AT
_ATAN_HALF_HI, _ATAN_HALF_LO = 4.63647609000806093515e-01, 2.26987774529616870924e-17
_ATAN_ONE_HI, _ATAN_ONE_LO = 7.85398163397448278999e-01, 3.06161699786838301793e-17
_PIO2_HI, _PIO2_LO = 1.57079632679489655800e+00, 6.12323399573676603587e-17
_PI_HI, _PI_LO = 3.1415926535897931160e+00, 1.2246467991473531772e-16
_SIGN = -(1 << 63)


@_jit
def _atan01(t):
    """atan(t) for t in [0, 1]: fdlibm's three intervals and minimax polynomial."""
    mid = t >= 0.4375
    top = t >= 0.6875
    u = (2.0 * t - 1.0) / (2.0 + t) if mid else t
    u = (t - 1.0) / (t + 1.0) if top else u
    hi = _ATAN_HALF_HI if mid else 0.0
    hi = _ATAN_ONE_HI if top else hi
    lo = _ATAN_HALF_LO if mid else 0.0
    lo = _ATAN_ONE_LO if top else lo
    z = u * u
    w = z * z
    s1 = z * (_AT0 + w * (_AT2 + w * (_AT4 + w * (_AT6 + w * (_AT8 + w * _AT10)))))
    s2 = w * (_AT1 + w * (_AT3 + w * (_AT5 + w * (_AT7 + w * _AT9))))
    return hi - ((u * (s1 + s2) - lo) - u)


@_jit
def atan2(y, x):
    """Angle of (x, y) in [-pi, pi], branch-free (3 ulp)."""
    ax, ay = abs(x), abs(y)
    swap = ay > ax
    num = ax if swap else ay
    den = ay if swap else ax
    t = num / den if den > 0.0 else 0.0
    t = 1.0 if (ax == _INF) & (ay == _INF) else t
    t = t if t == t else 0.0
    a = _atan01(t)
    neg_x = as_int64(x) < 0                                   # x < 0, and x = -0
    # a = (base_hi +- a) + base_lo: 0 + a, pi/2 - a, pi - a or pi/2 + a
    base_hi = (_PIO2_HI if swap else _PI_HI) if neg_x else (_PIO2_HI if swap else 0.0)
    base_hi = _PIO2_HI if swap else base_hi
    base_lo = _PIO2_LO if swap else (_PI_LO if neg_x else 0.0)
    a = (base_hi + (a if swap == neg_x else -a)) + base_lo if (swap | neg_x) else a
    a = as_float64(as_int64(a) | (as_int64(y) & _SIGN))         # a >= 0: the sign of y
    return x + y if (x != x) | (y != y) else a
