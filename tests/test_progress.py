import io
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from wcopt.progress import Progress, format_eta


class FakeTTY(io.StringIO):
    def isatty(self):
        return True


def test_plain_lines_without_control_characters_when_piped(tmp_path):
    s = io.StringIO()
    p = Progress(stream=s, log_path=tmp_path / "run.log")
    p("starting")
    p.update(1, 4, "first", "J^f r1 0.1")
    p.update(4, 4, "last")
    p.close()
    out = s.getvalue()
    assert "\x1b" not in out and "\r" not in out
    assert out.splitlines()[1].startswith("wcopt: [1/4]  25% ETA")
    log = (tmp_path / "run.log").read_text()
    assert "starting" in log and "[4/4] 100%" in log


def test_bar_redrawn_in_place_on_a_terminal():
    s = FakeTTY()
    p = Progress(stream=s)
    p("starting")
    p.update(1, 2, "a", "r1 0.1/1.7")
    p.update(2, 2, "a", "r1 0.1/1.6")
    p.close()
    out = s.getvalue()
    assert "\r" in out and "wcopt: starting\n" in out
    last = out.split("\r")[-1]
    assert "2/2" in last and "100%" in last and "r1 0.1/1.6" in last and out.endswith("\n")


def test_eta_counts_only_this_runs_work(tmp_path):
    """A resumed run starts at 100 of 200 done; its ETA must not credit those to its own speed."""
    p = Progress(stream=io.StringIO(), log_path=tmp_path / "run.log")
    p.start(100, 200)
    p.t0 -= 10.0                     # this run's first two subproblems took 10 s
    p.update(102, 200, "second")
    p.close()
    last = (tmp_path / "run.log").read_text().splitlines()[-1]
    assert "[102/200]" in last and "ETA 8:10" in last     # 98 left at 5 s each, not at 0.1 s


def test_eta_when_work_arrives_in_blocks(tmp_path):
    """Parallel runs report a whole family (7 subproblems) at once: the first block is timed too."""
    p = Progress(stream=io.StringIO(), log_path=tmp_path / "run.log")
    p.start(0, 21)
    p.t0 -= 7.0
    p.update(7, 21, "family done")
    p.close()
    assert "ETA 0:14" in (tmp_path / "run.log").read_text().splitlines()[-1]


def test_quiet_still_logs(tmp_path):
    s = io.StringIO()
    p = Progress(stream=s, quiet=True, log_path=tmp_path / "run.log")
    p("hello")
    p.update(1, 1, "done")
    p.close()
    assert s.getvalue() == "" and "hello" in (tmp_path / "run.log").read_text()


def test_format_eta():
    assert format_eta(75.2) == "1:15" and format_eta(3725) == "1:02:05" and format_eta(float("nan")) == "?"


DATA = Path(__file__).parent / "data"


def _run_cli(out_dir, stdout, stderr):
    return subprocess.Popen([sys.executable, "-m", "wcopt.cli", "run", str(DATA / "nl_tiny.yaml"), "--quick",
                             "--no-report", "--out", str(out_dir)], stdout=stdout, stderr=stderr,
                            env=dict(os.environ, COLUMNS="100"))


@pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a pseudo-terminal")
@pytest.mark.parametrize("size", [(24, 100), (0, 0)], ids=["sized", "no-size"])
def test_cli_draws_a_bar_on_a_terminal(tmp_path, size):
    """On a pseudo-terminal, like a user's (with a window size) or a bare one (none)."""
    import fcntl
    import struct
    import termios
    master, slave = os.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", size[0], size[1], 0, 0))
    proc = _run_cli(tmp_path / "tty", slave, slave)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 65536)
        except OSError:       # the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    assert proc.wait(timeout=300) == 0
    out = b"".join(chunks).decode("utf-8", "replace")
    assert "\r" in out                                  # redrawn in place
    assert re.search(r"\d+%\|[^|\r\n]*\| *\d+/\d+", out)   # a tqdm bar: "42%|####   | 9/21"
    assert "J^f/J^d" in out                          # the running bounds ride along


def test_cli_writes_clean_lines_when_piped(tmp_path):
    log = tmp_path / "stderr.txt"
    with open(log, "wb") as f:
        proc = _run_cli(tmp_path / "pipe", subprocess.DEVNULL, f)
        assert proc.wait(timeout=300) == 0
    text = log.read_bytes().decode()
    assert text and not re.search(r"[\x00-\x08\x0b-\x1f\x7f]", text)   # no \r, no escapes: only \n and \t
    lines = text.splitlines()
    assert any(re.match(r"wcopt: \[\d+/\d+\] +\d+% ETA", ln) for ln in lines)
    assert lines == [ln for ln in lines if ln.startswith("wcopt: ")]


def test_a_hard_link_as_the_log_is_refused_and_its_other_name_untouched(tmp_path):
    """A hard link planted as run.log is a file outside the folder under a second name: never appended to."""
    from wcopt.errors import SpecError
    victim = tmp_path / "victim"
    victim.write_text("precious\n")
    os.link(victim, tmp_path / "run.log")
    p = Progress(stream=io.StringIO(), log_path=tmp_path / "run.log")
    with pytest.raises(SpecError, match=r"run\.log \(the run log\): is a hard link"):
        p("starting")
    p.close()
    assert victim.read_text() == "precious\n"


def test_a_fifo_as_the_log_is_one_line_never_a_hang(tmp_path):
    """Opening a FIFO for writing waits for a reader: the log is opened without waiting (in a child, so a
    regression fails at the timeout instead of hanging the suite)."""
    os.mkfifo(tmp_path / "run.log")
    code = ("import io, sys\nfrom wcopt.progress import Progress\nfrom wcopt.errors import SpecError\n"
            f"p = Progress(stream=io.StringIO(), log_path={str(tmp_path / 'run.log')!r})\n"
            "try:\n    p('starting')\nexcept SpecError as exc:\n    print(exc)\n    sys.exit(2)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2, res.stderr
    assert re.search(r"run\.log \(the run log\): is a FIFO, not a regular file", res.stdout), res.stdout
    assert (tmp_path / "run.log").is_fifo()
