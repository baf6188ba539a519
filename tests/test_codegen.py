"""casadi SX -> Python source: agreement with casadi, and the on-disk kernel cache."""

import os
from pathlib import Path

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


# --- a kernel cache is verified by content, and used only if no one else can write it -------------------------------

def _marker_line(marker) -> str:
    """A line that, if it ever ran, would leave a file behind."""
    return f"\nopen({str(marker)!r}, 'w').close()\n"


def _one_warning(capsys, *words) -> str:
    lines = [line for line in capsys.readouterr().err.splitlines() if line.startswith("wcopt: warning:")]
    assert len(lines) == 1, lines
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def _planted_cache(tmp_path, monkeypatch, case):
    """A cache holding the kernel of a small function, then edited to create a marker file when run.

    Returns (casadi function, kernel file, marker); the kernel is dropped from ``sys.modules``, as in
    a new process.
    """
    import hashlib
    import sys
    monkeypatch.setenv("WCOPT_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    x = ca.SX.sym("x", 2)
    f = ca.Function("planted_" + hashlib.sha256(case.encode()).hexdigest()[:12], [x], [ca.vertcat(ca.sin(x[0]) * x[1], x[0] - ca.exp(x[1]))])
    g = compile_function(f, "scalar")
    path = Path(sys.modules[g.__module__].__file__)
    assert path.parent == tmp_path / "cache" / "kernels"
    monkeypatch.delitem(sys.modules, g.__module__)
    marker = tmp_path / "planted-code-ran"
    path.write_text(path.read_text() + _marker_line(marker))
    return f, path, marker


def _same_as_casadi(f, g):
    x = np.array([0.3, -1.2])
    out = np.empty(2)
    g(x.copy(), out)
    np.testing.assert_allclose(out, np.asarray(f(x)).ravel(), rtol=1e-14)


_SHARED = {
    "cache folder 0777": (lambda path: path.parents[1].chmod(0o777), "writable by its group and others (mode 777)"),
    "kernels folder 0777": (lambda path: path.parent.chmod(0o777), "writable by its group and others (mode 777)"),
    "kernels folder 0775": (lambda path: path.parent.chmod(0o775), "writable by its group (mode 775)"),
    "__pycache__ 0777": (lambda path: (path.parent / "__pycache__").chmod(0o777), "(mode 777)"),
}


@pytest.mark.parametrize("case", sorted(_SHARED))
def test_a_planted_kernel_in_a_cache_others_can_write_is_not_run(case, tmp_path, monkeypatch, capsys):
    """A kernel file edited in a cache folder that others can write is not imported: the kernel is
    compiled into a private cache instead, with one warning line that names the cache and the reason."""
    import sys
    f, path, marker = _planted_cache(tmp_path, monkeypatch, case)
    make_shared, reason = _SHARED[case]
    make_shared(path)
    capsys.readouterr()
    g = compile_function(f, "scalar")
    assert not marker.exists()
    _same_as_casadi(f, g)
    line = _one_warning(capsys, "passed over", reason)
    assert str(tmp_path / "cache") in line
    used = Path(sys.modules[g.__module__].__file__)
    assert used != path and marker.name not in used.read_text()
    assert used.stat().st_mode & 0o077 == 0 and used.parent.stat().st_mode & 0o022 == 0


_BAD_FILES = {
    "group-writable": (lambda path: path.chmod(0o664), "writable by its group (mode 664)"),
    "world-writable": (lambda path: path.chmod(0o646), "writable by others (mode 646)"),
    "another user's": (lambda path: os.chown(path, 65534, 65534), "belongs to another user (uid 65534)"),
    "edited, private": (lambda path: None, "does not hold the generated source"),
}


@pytest.mark.parametrize("case", sorted(_BAD_FILES))
def test_a_planted_kernel_file_is_not_run(case, tmp_path, monkeypatch, capsys):
    """In a private cache, a kernel file that does not hold the generated source, or that someone else
    could write, is never run: it is written anew (the code run is the generated text), with a warning."""
    import sys
    if case == "another user's" and os.geteuid() != 0:
        pytest.skip("needs root to give a file to another user")
    f, path, marker = _planted_cache(tmp_path, monkeypatch, "file " + case)
    make_bad, reason = _BAD_FILES[case]
    make_bad(path)
    capsys.readouterr()
    g = compile_function(f, "scalar")
    assert not marker.exists()
    _same_as_casadi(f, g)
    _one_warning(capsys, str(path), reason, "written anew")
    assert Path(sys.modules[g.__module__].__file__) == path
    assert marker.name not in path.read_text()
    st = path.stat()
    assert st.st_uid == os.geteuid() and st.st_mode & 0o077 == 0


def test_an_unchanged_private_kernel_is_reused_silently(tmp_path, monkeypatch, capsys):
    """The checks cost nothing for valid input: the same file, no warning, not rewritten."""
    import sys
    monkeypatch.setenv("WCOPT_CACHE", str(tmp_path / "cache"))
    x = ca.SX.sym("x", 1)
    f = ca.Function("reused", [x], [2 * x])
    g = compile_function(f, "scalar")
    path = Path(sys.modules[g.__module__].__file__)
    before = path.stat()
    monkeypatch.delitem(sys.modules, g.__module__)
    g2 = compile_function(f, "scalar")
    assert g2 is not g and Path(sys.modules[g2.__module__].__file__) == path
    assert path.stat().st_ino == before.st_ino and path.stat().st_mtime_ns == before.st_mtime_ns
    assert "wcopt: warning" not in capsys.readouterr().err
    assert (tmp_path / "cache").stat().st_mode & 0o777 == 0o700


def test_another_users_kernels_folder_is_passed_over(tmp_path, monkeypatch, capsys):
    from wcopt.codegen import cache_root
    if os.geteuid() != 0:
        pytest.skip("needs root to give a folder to another user")
    (tmp_path / "cache" / "kernels").mkdir(parents=True, mode=0o700)
    os.chown(tmp_path / "cache" / "kernels", 65534, 65534)
    monkeypatch.setenv("WCOPT_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_root() == tmp_path / "xdg" / "wcopt"
    _one_warning(capsys, str(tmp_path / "cache"), "belongs to another user (uid 65534)")


def test_with_every_cache_shared_a_private_one_is_made(tmp_path, monkeypatch, capsys):
    import tempfile
    from wcopt import codegen
    for name in ("env", "xdg/wcopt", "tmp/wcopt-cache-0", f"tmp/wcopt-cache-{os.getuid()}"):
        (tmp_path / name / "kernels").mkdir(parents=True, exist_ok=True)
        (tmp_path / name).chmod(0o777)
    (tmp_path / "tmp").chmod(0o700)
    monkeypatch.setenv("WCOPT_CACHE", str(tmp_path / "env"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    monkeypatch.setattr(codegen, "_PRIVATE_ROOT", None)
    root = codegen.cache_root()
    assert root.parent == tmp_path / "tmp" and root.name.startswith("wcopt-private-cache-")
    assert root.stat().st_mode & 0o777 == 0o700 and (root / "kernels").is_dir()
    assert codegen.cache_root() == root
    lines = [line for line in capsys.readouterr().err.splitlines() if line.startswith("wcopt: warning:")]
    assert len(lines) == 3 and all("passed over" in line and "(mode 777)" in line for line in lines)


class _Plant:
    """Unpickling it leaves a file behind: the code that a planted numba index would run."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def _numba_kernel(tmp_path, monkeypatch, tag):
    """A numba kernel imported through import_source and run once (its index written), then dropped."""
    import sys
    pytest.importorskip("numba")
    text = f"import numba\n# {tag}\n\n\n@numba.njit(cache=True)\ndef kernel(x):\n    return x + 1.5\n"
    mod = import_source(text, "nb")
    assert mod.kernel(1.0) == 2.5
    index = next(Path(mod.kernel._cache.cache_path).glob(f"{Path(mod.__file__).stem}.kernel-*.nbi"))
    monkeypatch.delitem(sys.modules, mod.__name__)
    return text, index


def _plant_index(index, marker):
    import pickle
    planted = pickle.dumps(_Plant(marker))
    pickle.loads(planted)                 # the plant is live: loading it runs code
    assert marker.exists()
    marker.unlink()
    index.write_bytes(planted)


@pytest.mark.parametrize("case", ["group-writable", "another user's"])
def test_a_planted_numba_index_is_not_loaded(case, tmp_path, monkeypatch, capsys):
    """numba's index is a pickle: one that someone else could write sends the kernel to a private cache."""
    import sys
    if case == "another user's" and os.geteuid() != 0:
        pytest.skip("needs root to give a file to another user")
    monkeypatch.setenv("WCOPT_CACHE", str(tmp_path / "cache"))
    text, index = _numba_kernel(tmp_path, monkeypatch, f"{tmp_path} {case}")
    marker = tmp_path / "planted-pickle-ran"
    _plant_index(index, marker)
    index.chmod(0o664) if case == "group-writable" else os.chown(index, 65534, 65534)
    capsys.readouterr()
    mod = import_source(text, "nb")
    assert mod.kernel(2.0) == 3.5 and not marker.exists()
    _one_warning(capsys, "kernel cache", "passed over", str(index))
    assert Path(mod.__file__).parents[1] != tmp_path / "cache"
    del sys.modules[mod.__name__]


def test_a_numba_cache_dir_others_can_write_is_not_used(tmp_path, monkeypatch, capsys):
    """With NUMBA_CACHE_DIR set, numba's cache of a kernel is there: it must be private as well."""
    import sys
    numba_config = pytest.importorskip("numba.core.config")
    (tmp_path / "numba").mkdir(mode=0o700)
    monkeypatch.setattr(numba_config, "CACHE_DIR", str(tmp_path / "numba"))
    monkeypatch.setenv("WCOPT_CACHE", str(tmp_path / "cache"))
    text, index = _numba_kernel(tmp_path, monkeypatch, f"{tmp_path} NUMBA_CACHE_DIR")
    assert (tmp_path / "numba") in index.parents
    marker = tmp_path / "planted-pickle-ran"
    _plant_index(index, marker)
    (tmp_path / "numba").chmod(0o777)
    capsys.readouterr()
    mod = import_source(text, "nb")
    assert mod.kernel(2.0) == 3.5 and not marker.exists()
    _one_warning(capsys, "numba cache", "passed over", str(tmp_path / "numba"), "(mode 777)")
    del sys.modules[mod.__name__]


def test_a_planted_bytecode_file_is_not_run(tmp_path, monkeypatch):
    """Python's own cache is not used either: a .pyc stamped with the kernel file's size and time (which
    Python's loader would run in place of the source) is ignored; the code run is the generated text."""
    import importlib.util
    import sys
    from importlib._bootstrap_external import _code_to_timestamp_pyc
    monkeypatch.setenv("WCOPT_CACHE", str(tmp_path / "cache"))
    mod = import_source(f"# {tmp_path}\nVALUE = 1\n", "pyc")
    path = Path(mod.__file__)
    monkeypatch.delitem(sys.modules, mod.__name__)
    marker = tmp_path / "planted-bytecode-ran"
    st = path.stat()
    planted = compile(f"VALUE = 2\nopen({str(marker)!r}, 'w').close()\n", str(path), "exec")
    pyc = Path(importlib.util.cache_from_source(str(path)))
    pyc.parent.mkdir(exist_ok=True)
    pyc.write_bytes(_code_to_timestamp_pyc(planted, st.st_mtime, st.st_size))
    again = import_source(f"# {tmp_path}\nVALUE = 1\n", "pyc")
    assert again.VALUE == 1 and not marker.exists()


@pytest.mark.parametrize("sub, mode, owner", [
    ("models", 0o755, 65534), ("models", 0o1777, None), ("proofs", 0o777, None), ("proofs", 0o775, None),
    ("trusted", 0o775, None)])
def test_a_cache_whose_models_proofs_or_trusted_folder_others_can_write_is_passed_over(tmp_path, monkeypatch, capsys,
                                                                                        sub, mode, owner):
    """models/ holds code the workers import, proofs/ results reported as proven: private, like kernels/."""
    from wcopt.codegen import CACHE_SUBFOLDERS, cache_root
    if owner is not None and os.geteuid() != 0:
        pytest.skip("needs root to give a folder to another user")
    cache = tmp_path / "cache"
    (cache / sub).mkdir(parents=True, mode=0o700)
    cache.chmod(0o755)
    (cache / sub).chmod(mode)
    if owner is not None:
        os.chown(cache / sub, owner, owner)
    monkeypatch.setenv("WCOPT_CACHE", str(cache))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_root() == tmp_path / "xdg" / "wcopt"
    _one_warning(capsys, str(cache / sub), "passed over")
    assert all((tmp_path / "xdg" / "wcopt" / s).stat().st_mode & 0o777 == 0o700 for s in CACHE_SUBFOLDERS)


def test_a_cache_below_a_folder_others_can_write_is_passed_over(tmp_path, monkeypatch, capsys):
    """In a 0777 folder without the sticky bit anyone could rename the cache away and put theirs in its place."""
    from wcopt.codegen import cache_root
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    monkeypatch.setenv("WCOPT_CACHE", str(shared / "cache"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_root() == tmp_path / "xdg" / "wcopt"
    _one_warning(capsys, str(shared), "without the sticky bit", "(mode 777)")
    assert not (shared / "cache").exists()
    shared.chmod(0o1777)                # sticky, like /tmp: only the owner may rename what is in it
    assert cache_root() == shared / "cache"


@pytest.mark.parametrize("value, why", [("relative/cache", "not an absolute path"), ("/dev/null", "not a folder"),
                                        ("FILE", "not a folder")])
def test_a_wcopt_cache_that_cannot_be_used_is_named_in_a_warning(tmp_path, monkeypatch, capsys, value, why):
    from wcopt.codegen import cache_root
    if value == "FILE":
        value = str(tmp_path / "a-file")
        Path(value).write_text("")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("WCOPT_CACHE", value)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_root() == tmp_path / "xdg" / "wcopt"
    _one_warning(capsys, value, "passed over", why)
    assert not (tmp_path / "relative").exists()
