"""One writer per output folder, and folders that cannot be written (wcopt.outdir)."""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from wcopt.errors import SpecError
from wcopt.outdir import LOCK_FILE, acquire_lock, check_output, open_output, prepare, release_lock, writer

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
    """An output folder is data: a symbolic link in it is refused in one line, never written through nor
    replaced (an output file's rename would replace only the link, but a link there is a mistake to report)."""
    out = tmp_path / "out"
    out.mkdir()
    target = tmp_path / "victim"
    target.write_text("precious\n")
    (out / name).symlink_to(target)
    p = subprocess.run([sys.executable, "-m", "wcopt.cli", "run", str(DATA / "tiny.yaml"), "--out", str(out),
                        "--quick", "--no-report", "--quiet"], capture_output=True, text=True, timeout=300)
    assert target.read_text() == "precious\n", f"{name}: written through the link"
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1 and "symbolic link" in lines[0] and name in lines[0], p.stderr
    assert (out / name).is_symlink() and os.readlink(out / name) == str(target)


def _wcopt(*argv, timeout: float = 120) -> tuple[int, list[str]]:
    """Exit code and stderr lines of ``wcopt ARGV`` in a child (a hang fails the test at ``timeout``)."""
    p = subprocess.run([sys.executable, "-m", "wcopt.cli", *map(str, argv)], capture_output=True, text=True,
                       timeout=timeout, stdin=subprocess.DEVNULL)
    return p.returncode, p.stderr.strip().splitlines()


def _refused(code: int, lines: list[str], name: str, kind: str) -> None:
    assert code == 2 and len(lines) == 1, (code, lines)
    assert lines[0].startswith("wcopt: error:") and name in lines[0] and kind in lines[0], lines


@pytest.mark.parametrize("name", [LOCK_FILE, "store.sqlite.lock", "run.log"])
def test_a_planted_hard_link_is_refused_and_its_other_name_untouched(tmp_path, name):
    """A hard link is the file outside the folder under a second name: the lock's pid or the log would
    land in it. It is refused before anything is locked, truncated or written."""
    out = tmp_path / "out"
    out.mkdir()
    victim = tmp_path / "victim"
    victim.write_text("precious\n")
    os.link(victim, out / name)
    code, lines = _wcopt("run", DATA / "tiny.yaml", "--out", out, "--quick", "--no-report", "--quiet")
    _refused(code, lines, name, "hard link")
    assert victim.read_text() == "precious\n" and os.stat(victim).st_nlink == 2
    assert not (out / "thresholds.yaml").exists()


@pytest.mark.parametrize("name", [LOCK_FILE, "store.sqlite.lock", "run.log", "thresholds.yaml"])
def test_a_fifo_where_a_file_is_expected_is_one_line_never_a_hang(tmp_path, name):
    """Opening a FIFO for writing waits for a reader: wcopt opens without waiting and refuses it."""
    out = tmp_path / "out"
    out.mkdir()
    os.mkfifo(out / name)
    code, lines = _wcopt("run", DATA / "tiny.yaml", "--out", out, "--quick", "--no-report", "--quiet",
                         timeout=300)
    _refused(code, lines, name, "FIFO")
    assert (out / name).is_fifo()


def test_the_lock_file_must_be_a_regular_file_with_one_link(tmp_path):
    victim = tmp_path / "victim"
    victim.write_text("precious\n")
    os.link(victim, tmp_path / "hard.lock")
    (tmp_path / "sym.lock").symlink_to(victim)
    (tmp_path / "dir.lock").mkdir()
    os.mkfifo(tmp_path / "fifo.lock")
    for name, kind in (("hard.lock", "hard link"), ("sym.lock", "symbolic link"), ("dir.lock", "folder"),
                       ("fifo.lock", "FIFO")):
        with pytest.raises(SpecError, match=rf"{name} \(the lock file of thing T\): is a {kind}"):
            acquire_lock(tmp_path / name, "thing T")
    assert victim.read_text() == "precious\n"
    release_lock(acquire_lock(tmp_path / "new.lock", "thing T"))        # a new one is created, one link
    assert (tmp_path / "new.lock").read_text() == f"{os.getpid()}\n"


def test_check_output_names_what_is_in_the_way(tmp_path):
    victim = tmp_path / "victim"
    victim.write_text("precious\n")
    check_output(tmp_path / "missing")          # nothing there, or a file of its own: fine
    check_output(victim)
    os.link(victim, tmp_path / "hard")
    (tmp_path / "sym").symlink_to(victim)
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    os.mkfifo(tmp_path / "fifo")
    for name, kind in (("hard", "a hard link (one file with 2 names"), ("sym", "a symbolic link"),
                       ("dangling", "a symbolic link"), ("fifo", "a FIFO"), ("", "a folder")):
        with pytest.raises(SpecError, match=re.escape(f"{tmp_path / name} (--out): is {kind}")):
            check_output(tmp_path / name, "--out")


def test_open_output_never_waits_on_a_fifo_nor_follows_a_link(tmp_path):
    victim = tmp_path / "victim"
    victim.write_text("precious\n")
    (tmp_path / "sym").symlink_to(victim)
    os.mkfifo(tmp_path / "fifo")
    flags = os.O_WRONLY | os.O_APPEND | os.O_CREAT
    for name, kind in (("sym", "symbolic link"), ("fifo", "FIFO")):     # a write-only FIFO without a reader
        with pytest.raises(SpecError, match=rf"{name} \(the log\): is a {kind}"):
            open_output(tmp_path / name, flags, "the log")
    fd = open_output(tmp_path / "new", flags, "the log")
    try:
        assert os.get_blocking(fd) and os.write(fd, b"x") == 1
    finally:
        os.close(fd)
    assert victim.read_text() == "precious\n" and (tmp_path / "new").read_bytes() == b"x"


@pytest.mark.skipif(os.getuid() != 0, reason="creating a device node needs root")
def test_a_device_where_a_file_is_expected_is_refused(tmp_path):
    import stat
    os.mknod(tmp_path / "null", 0o666 | stat.S_IFCHR, os.makedev(1, 3))      # a second /dev/null
    with pytest.raises(SpecError, match="null: is a device"):
        check_output(tmp_path / "null")
    with pytest.raises(SpecError, match=r"null \(the log\): is a device"):
        os.close(open_output(tmp_path / "null", os.O_WRONLY, "the log"))


def test_a_link_planted_at_the_temporary_name_is_not_followed(tmp_path):
    from wcopt.export import write_text_atomic
    target = tmp_path / "victim"
    target.write_text("precious\n")
    (tmp_path / f".f.txt.{os.getpid()}.tmp").symlink_to(target)
    write_text_atomic(tmp_path / "f.txt", "new\n")
    assert target.read_text() == "precious\n" and (tmp_path / "f.txt").read_text() == "new\n"


def test_out_as_a_link_to_a_folder_is_used_and_a_dangling_link_is_one_line(tmp_path):
    """--out names a link the user made: its folder is the output folder; a link to nowhere is named, not followed."""
    from wcopt.outdir import prepare
    (tmp_path / "real").mkdir()
    (tmp_path / "out").symlink_to(tmp_path / "real")
    with writer(tmp_path / "out"):
        pass
    assert (tmp_path / "real" / LOCK_FILE).is_file()
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    with pytest.raises(SpecError) as err:
        prepare(tmp_path / "dangling")
    msg = str(err.value)
    assert "\n" not in msg and "symbolic link" in msg and str(tmp_path / "nowhere") in msg, msg
    assert not (tmp_path / "nowhere").exists()
