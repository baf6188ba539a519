import io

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
    p.update(1, 2, "a", "b")
    p.update(2, 2, "a", "b")
    p.close()
    out = s.getvalue()
    assert out.count("\r\x1b[2K") == 2 and "[" + "#" * 24 + "]" in out and out.endswith("\n")


def test_quiet_still_logs(tmp_path):
    s = io.StringIO()
    p = Progress(stream=s, quiet=True, log_path=tmp_path / "run.log")
    p("hello")
    p.update(1, 1, "done")
    p.close()
    assert s.getvalue() == "" and "hello" in (tmp_path / "run.log").read_text()


def test_format_eta():
    assert format_eta(75.2) == "1:15" and format_eta(3725) == "1:02:05" and format_eta(float("nan")) == "?"
