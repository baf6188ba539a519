"""Branch-free elementary functions: ulp bounds against numpy over the whole range, special values."""

import math

import numpy as np
import pytest

numba = pytest.importorskip("numba")
from wcopt import vecmath as vm  # noqa: E402


@numba.njit
def _apply(code, x, y):
    out = np.empty_like(x)
    for i in range(x.size):
        if code == 0:
            out[i] = vm.sin(x[i])
        elif code == 1:
            out[i] = vm.cos(x[i])
        elif code == 2:
            out[i] = vm.exp(x[i])
        elif code == 3:
            out[i] = vm.expm1(x[i])
        elif code == 4:
            out[i] = vm.log(x[i])
        elif code == 5:
            out[i] = vm.atan2(y[i], x[i])
        else:
            out[i] = vm.floor(x[i])
    return out


_CODES = {"sin": (0, np.sin), "cos": (1, np.cos), "exp": (2, np.exp), "expm1": (3, np.expm1),
          "log": (4, np.log), "atan2": (5, None), "floor": (6, np.floor)}
_RNG = np.random.default_rng(20260511)


def _log_uniform(lo, hi, n, signed=True):
    x = np.exp(_RNG.uniform(np.log(lo), np.log(hi), n))
    return x * _RNG.choice([-1.0, 1.0], n) if signed else x


def _ulps(got, ref):
    with np.errstate(all="ignore"):
        spacing = np.spacing(np.abs(ref))
        err = np.abs(got - ref) / np.where(spacing == 0, 5e-324, spacing)
    same = (got == ref) | (np.isnan(got) & np.isnan(ref))
    return np.where(same, 0.0, err)


_RANGES = {
    "sin": [np.linspace(-10, 10, 20001), _log_uniform(1e-310, 2.0**40, 40000)],
    "cos": [np.linspace(-10, 10, 20001), _log_uniform(1e-310, 2.0**40, 40000)],
    "exp": [np.linspace(-745.2, 709.78, 40001), _log_uniform(1e-320, 709.0, 20000), _RNG.uniform(-1, 1, 10000)],
    "expm1": [np.linspace(-50, 50, 40001), _log_uniform(1e-320, 709.0, 20000), _RNG.uniform(-1, 1, 10000)],
    "log": [_log_uniform(5e-324, 1.7e308, 40000, signed=False), np.linspace(0.5, 2.0, 20001),
            1.0 + _RNG.uniform(-1e-6, 1e-6, 10000)],
    "floor": [_log_uniform(1e-310, 1e300, 20000), _RNG.uniform(-10, 10, 10000)],
}


@pytest.mark.parametrize("name", sorted(_RANGES))
def test_unary_within_stated_ulp_of_numpy(name):
    code, ref = _CODES[name]
    x = np.concatenate(_RANGES[name])
    with np.errstate(all="ignore"):
        err = _ulps(_apply(code, x, x), ref(x))
    assert err.max() <= vm.ULP_BOUNDS[name], (name, x[err.argmax()], err.max())


def test_atan2_within_stated_ulp_of_numpy():
    y = np.concatenate([_RNG.normal(size=40000) * 10, _log_uniform(1e-310, 1e308, 40000)])
    x = np.concatenate([_RNG.normal(size=40000) * 10, _log_uniform(1e-310, 1e308, 40000)])
    _RNG.shuffle(x)
    err = _ulps(_apply(5, x, y), np.arctan2(y, x))
    assert err.max() <= vm.ULP_BOUNDS["atan2"], (y[err.argmax()], x[err.argmax()], err.max())


def test_also_close_to_glibc():
    x = np.linspace(-20, 20, 4001)
    for name, f in (("sin", math.sin), ("cos", math.cos), ("exp", math.exp), ("expm1", math.expm1)):
        ref = np.array([f(v) for v in x])
        assert _ulps(_apply(_CODES[name][0], x, x), ref).max() <= vm.ULP_BOUNDS[name], name


_SPECIAL = np.array([0.0, -0.0, np.inf, -np.inf, np.nan, 5e-324, -5e-324, 1e-310, 1e300, -1e300, 1.0, -1.0])


@pytest.mark.parametrize("name", ["sin", "cos", "exp", "expm1", "log", "floor"])
def test_special_values_as_numpy(name):
    code, ref = _CODES[name]
    got = _apply(code, _SPECIAL, _SPECIAL)
    with np.errstate(all="ignore"):
        want = ref(_SPECIAL)
    if name in ("sin", "cos"):     # beyond 2**40 only finite and in [-1, 1] (no Payne-Hanek reduction)
        big = np.abs(_SPECIAL) > 2.0**40
        assert np.all(np.isfinite(got[big & np.isfinite(_SPECIAL)]))
        assert np.all(np.abs(got[big & np.isfinite(_SPECIAL)]) <= 1.0)
        got, want = got[~big | ~np.isfinite(_SPECIAL)], want[~big | ~np.isfinite(_SPECIAL)]
    assert np.array_equal(np.isnan(got), np.isnan(want)) and np.array_equal(np.isinf(got), np.isinf(want))
    assert _ulps(got, want).max() <= vm.ULP_BOUNDS[name]


def test_atan2_special_values_as_numpy():
    Y, X = np.meshgrid(_SPECIAL, _SPECIAL)
    got, want = _apply(5, X.ravel(), Y.ravel()), np.arctan2(Y.ravel(), X.ravel())
    assert np.array_equal(np.isnan(got), np.isnan(want))
    assert _ulps(got, want).max() <= vm.ULP_BOUNDS["atan2"]


def test_huge_arguments_of_sin_cos_stay_bounded():
    x = _log_uniform(2.0**40, 1.7e308, 5000)
    for code in (0, 1):
        y = _apply(code, x, x)
        assert np.all(np.isfinite(y)) and np.all(np.abs(y) <= 1.0)
