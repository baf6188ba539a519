import numpy as np
from scipy import stats

from wcopt.rng import _normal_py, normal_array, normal_scalar


def test_numpy_equals_python_reference_and_numba():
    keys = [(0, 0, 0), (1, 5, 2), (123456789, 2**40, 7), (2**62, 3, 1)]
    for s, k, c in keys:
        ref = _normal_py(s, k, c)
        assert float(normal_array(s, k, c)) == ref
        if normal_scalar is not None:
            assert normal_scalar(s, k, c) == ref


def test_distribution_is_standard_normal():
    x = normal_array(7, np.arange(200_000), 3)
    assert abs(x.mean()) < 0.01 and abs(x.std() - 1) < 0.01
    assert stats.kstest(x, "norm").pvalue > 1e-3


def test_channels_and_seeds_are_independent():
    k = np.arange(100_000)
    a, b, c = normal_array(1, k, 0), normal_array(1, k, 1), normal_array(2, k, 0)
    assert abs(np.corrcoef(a, b)[0, 1]) < 0.02 and abs(np.corrcoef(a, c)[0, 1]) < 0.02
    assert abs(np.corrcoef(a[:-1], a[1:])[0, 1]) < 0.02       # no serial correlation


def test_lane_generator_draws_the_same_normals_to_a_few_ulp():
    """normal_lane hashes the same keys; only its log and cos (wcopt.vecmath) differ from libm's."""
    import pytest
    pytest.importorskip("numba")
    import numba
    from wcopt.rng import normal_lane, seed_key

    @numba.njit
    def draw(seed, steps, channel):
        key = seed_key(seed)
        out = np.empty(steps.size)
        for i in range(steps.size):
            out[i] = normal_lane(key, steps[i], channel)
        return out

    k = np.arange(50_000)
    for seed, c in ((1, 0), (2**62 + 7, 5)):
        np.testing.assert_allclose(draw(seed, k, c), normal_array(seed, k, c), rtol=0, atol=4e-15)


def test_float53_is_float_exactly_for_every_53_bit_integer_shape():
    """The packable conversion of the lane kernel equals the hardware's int -> float, bit for bit."""
    import numba
    from wcopt.rng import float53

    @numba.njit
    def both(v):
        out = np.empty((v.size, 2))
        for i in range(v.size):
            out[i, 0] = float53(v[i])
            out[i, 1] = float(v[i])
        return out

    edges = [0, 1, 2**31, 2**32 - 1, 2**32, 2**32 + 1, 2**52 - 1, 2**52, 2**52 + 1, 2**53 - 2, 2**53 - 1]
    rand = np.random.default_rng(7).integers(0, 2**53, 100_000, dtype=np.uint64)
    v = np.concatenate([np.array(edges, dtype=np.uint64), rand])
    out = both(v)
    assert np.array_equal(out[:, 0].view(np.uint64), out[:, 1].view(np.uint64))
    assert out[-len(rand) - 1, 0] == 2.0**53 - 1
