"""One writer per output folder, and folders that cannot be written (wcopt.outdir)."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from wcopt.errors import SpecError
from wcopt.outdir import LOCK_FILE, acquire_lock, prepare, release_lock, writer

DATA = Path(__file__).resolve().parent / "data"


def test_a_second_lock_on_one_file_is_refused_with_the_holder(tmp_path):
    fd = acquire_lock(tmp_path / "x.lock", "thing T")
    try:
        with pytest.raises(SpecError, match=rf"thing T is in use by another wcopt process \(pid {os.getpid()}\)"):
            acquire_lock(tmp_path / "x.lock", "thing T")
    finally:
        release_lock(fd)
    release_lock(acquire_lock(tmp_path / "x.lock", "thing T"))     # free again once released


def test_writer_holds_the_folder_and_a_second_command_is_one_line(tmp_path):
    out = tmp_path / "run"
    with writer(out):
        (out / "thresholds.yaml").write_text("x: 1\n")
        for argv in (["report", str(out)], ["run", str(DATA / "tiny.yaml"), "--out", str(out), "--quick"]):
            p = subprocess.run([sys.executable, "-m", "wcopt.cli", *argv], capture_output=True, text=True,
                               timeout=120)
            assert p.returncode == 2, p.stderr
            lines = p.stderr.strip().splitlines()
            assert len(lines) == 1 and "in use by another wcopt process" in lines[0], p.stderr
            assert f"pid {os.getpid()}" in lines[0]
    assert (out / "thresholds.yaml").read_text() == "x: 1\n"


def test_a_folder_created_and_left_empty_is_removed(tmp_path):
    out = tmp_path / "a" / "b"
    with pytest.raises(SpecError, match="refused"):
        with writer(out):
            raise SpecError("refused before the first write")
    assert not (tmp_path / "a").exists()               # the parent it made too (`wcopt run` without --out: out/)
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "other").write_text("")
    with pytest.raises(SpecError, match="refused"):
        with writer(out):
            raise SpecError("refused before the first write")
    assert not out.exists() and (tmp_path / "a" / "other").exists()     # a parent it did not make is kept
    with writer(out):
        (out / "f").write_text("kept")
    assert (out / "f").read_text() == "kept" and (out / LOCK_FILE).exists()


def test_an_existing_folder_is_kept_even_when_nothing_is_written(tmp_path):
    with writer(tmp_path):
        pass
    assert tmp_path.is_dir()


def test_missing_folder_without_create_and_a_file_as_folder(tmp_path):
    with pytest.raises(SpecError, match="no such output folder"):
        with writer(tmp_path / "nope", create=False):
            pass
    (tmp_path / "f").write_text("")
    with pytest.raises(SpecError, match="exists and is not a folder"):
        prepare(tmp_path / "f")


def _unprivileged() -> list:
    """A command prefix under which permission bits apply (root drops its override capabilities)."""
    if os.getuid() != 0:
        return []
    if shutil.which("setpriv") is None:     # pragma: no cover
        pytest.skip("root without setpriv: permission bits do not apply")
    return ["setpriv", "--bounding-set=-dac_override,-dac_read_search"]


@pytest.mark.skipif(sys.platform != "linux", reason="Linux permission bits and capabilities")
@pytest.mark.parametrize("command", ["run", "run-below", "report", "validate"])
def test_a_read_only_folder_is_one_line_and_left_alone(tmp_path, command):
    prefix = _unprivileged()
    ro = tmp_path / "ro"
    ro.mkdir()
    (ro / "thresholds.yaml").write_text("kept: 1\n")
    os.chmod(ro, 0o555)
    argv = {"run": ["run", str(DATA / "tiny.yaml"), "--quick", "--out", str(ro)],
            "run-below": ["run", str(DATA / "tiny.yaml"), "--quick", "--out", str(ro / "new" / "run")],
            "report": ["report", str(ro)], "validate": ["validate", str(ro)]}[command]
    p = subprocess.run([*prefix, sys.executable, "-m", "wcopt.cli", *argv], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("wcopt: error:") and "cannot write there" in lines[0], p.stderr
    assert sorted(x.name for x in ro.iterdir()) == ["thresholds.yaml"]
    assert (ro / "thresholds.yaml").read_text() == "kept: 1\n"


@pytest.mark.parametrize("name", [LOCK_FILE, "run.log", "store.sqlite", "store.sqlite-wal", "store.sqlite.lock",
                                  "thresholds.yaml", "report.md"])
def test_a_planted_link_never_carries_a_write_outside_the_folder(tmp_path, name):
    """An output folder is data: a symbolic link in it is refused in one line, or replaced, never written through."""
    out = tmp_path / "out"
    out.mkdir()
    target = tmp_path / "victim"
    target.write_text("precious\n")
    (out / name).symlink_to(target)
    p = subprocess.run([sys.executable, "-m", "wcopt.cli", "run", str(DATA / "tiny.yaml"), "--out", str(out),
                        "--quick", "--no-report", "--quiet"], capture_output=True, text=True, timeout=300)
    assert target.read_text() == "precious\n", f"{name}: written through the link"
    lines = p.stderr.strip().splitlines()
    if p.returncode == 0:      # an output file is written whole beside the link, then renamed over it
        assert not (out / name).is_symlink() and name in ("thresholds.yaml", "report.md")
    else:
        assert p.returncode == 2 and len(lines) == 1 and "symbolic link" in lines[0] and name in lines[0], p.stderr


def test_a_link_planted_at_the_temporary_name_is_not_followed(tmp_path):
    from wcopt.export import write_text_atomic
    target = tmp_path / "victim"
    target.write_text("precious\n")
    (tmp_path / f".f.txt.{os.getpid()}.tmp").symlink_to(target)
    write_text_atomic(tmp_path / "f.txt", "new\n")
    assert target.read_text() == "precious\n" and (tmp_path / "f.txt").read_text() == "new\n"
