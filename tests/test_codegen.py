"""casadi SX -> Python source: agreement with casadi, and the on-disk kernel cache."""

import casadi as ca
import numpy as np
import pytest

from wcopt.codegen import compile_function, generate_source, import_source


def _mixed_function():
    x = ca.SX.sym("x", 3)
    y = ca.vertcat(
        ca.sin(x[0]) * ca.exp(-x[1] ** 2) + ca.atan2(x[2], x[0]),
        ca.fmin(x[0], x[1]) - ca.fmax(x[1], x[2]) + ca.sqrt(ca.fabs(x[2])),
        ca.if_else(x[0] > x[1], ca.tanh(x[2]), ca.log(1 + x[1] ** 2)),
        ca.erf(x[0]) + ca.fmod(x[1], 0.7) + x[2] ** 3 / (1 + x[0] ** 2),
    )
    return ca.Function("mixed", [x], [y])


@pytest.mark.parametrize("dialect", ["scalar", "numpy"])
def test_generated_code_matches_casadi(dialect):
    f = _mixed_function()
    g = compile_function(f, dialect)
    rng = np.random.default_rng(3)
    X = rng.normal(size=(3, 50)) * 2
    ref = np.hstack([np.asarray(f(X[:, i])) for i in range(X.shape[1])])
    if dialect == "scalar":
        got = np.empty_like(ref)
        for i in range(X.shape[1]):
            out = np.empty(4)
            g(X[:, i].copy(), out)
            got[:, i] = out
    else:
        got = np.empty((4, X.shape[1]))
        g(X, got)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-14)


def test_non_sx_function_is_refused():
    x = ca.MX.sym("x")
    with pytest.raises(TypeError, match="not an SX function"):
        generate_source(ca.Function("m", [x], [2 * x]))


def test_import_source_is_keyed_by_content(tmp_path, monkeypatch):
    monkeypatch.setenv("WCOPT_CACHE", str(tmp_path))
    a = import_source("VALUE = 1\n", "t")
    b = import_source("VALUE = 1\n", "t")
    c = import_source("VALUE = 2\n", "t")
    assert a is b and a.VALUE == 1 and c.VALUE == 2
    assert len(list((tmp_path / "kernels").glob("t_*.py"))) == 2


def test_broken_source_is_not_left_importable(tmp_path, monkeypatch):
    monkeypatch.setenv("WCOPT_CACHE", str(tmp_path))
    with pytest.raises(ZeroDivisionError):
        import_source("X = 1 / 0\n", "bad")
    with pytest.raises(ZeroDivisionError):   # not a half-initialized module from sys.modules
        import_source("X = 1 / 0\n", "bad")


def test_an_unwritable_cache_is_passed_over(tmp_path, monkeypatch):
    from wcopt.codegen import cache_root
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv("WCOPT_CACHE", str(blocker / "cache"))      # cannot be created under a file
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_root() == tmp_path / "xdg" / "wcopt"
    assert (tmp_path / "xdg" / "wcopt" / "kernels").is_dir()


def test_another_users_cache_is_passed_over(tmp_path, monkeypatch):
    """Kernels are code: a cache folder that another user owns (say a shared /tmp) is never used."""
    import os
    from wcopt.codegen import cache_root
    if os.getuid() != 0:
        pytest.skip("needs root to give a folder to another user")
    theirs = tmp_path / "theirs"
    (theirs / "kernels").mkdir(parents=True)
    os.chown(theirs, 12345, 12345)
    monkeypatch.setenv("WCOPT_CACHE", str(theirs))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_root() == tmp_path / "xdg" / "wcopt"
