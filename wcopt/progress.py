"""Progress of long runs: a bar on a terminal, clean lines elsewhere, and a log file.

On a terminal, a tqdm bar is redrawn in place (bar, counts, rate, ETA and the
current best bounds per residual), fitted to the terminal's width. When the output is not a terminal (piped
to a file, CI), plain lines are written with no control characters. Every
message also goes, time-stamped, to ``run.log`` in the output folder, even
with ``quiet``.
Some lines go to ``run.log`` only (:meth:`Progress.log`): the kernel calls
of each family, next to the run's totals that the stream gets too.
"""

from __future__ import annotations

import os
import shutil
import sys
import time
from pathlib import Path
from typing import Any, TextIO

__all__ = ["Progress", "format_eta"]


def format_eta(seconds: float) -> str:
    """``m:ss`` (or ``h:mm:ss``) for a duration in seconds; ``?`` if unknown.

    Examples
    --------
    >>> format_eta(75.2)
    '1:15'
    """
    if not seconds == seconds or seconds < 0 or seconds == float("inf"):
        return "?"
    s = int(round(seconds))
    h, m = divmod(s, 3600)
    m, s = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


def _terminal_size(stream) -> tuple[int, int]:
    """(columns, lines) of the terminal behind ``stream``; (0, 0) if unknown."""
    try:
        size = os.get_terminal_size(stream.fileno())
        return size.columns, size.lines
    except (AttributeError, OSError, ValueError):
        return 0, 0


class Progress:
    """Reports a run's progress.

    Parameters
    ----------
    stream : file, optional
        Where status goes (default: stderr).
    quiet : bool
        Nothing on the stream (the log file still gets everything).
    log_path : path, optional
        Log file, appended to. It must be a regular file with one link
        (:func:`wcopt.outdir.open_output`): a symbolic or hard link, a
        FIFO or a device there is one SpecError line at the first message.

    Notes
    -----
    The ETA counts only the work done by this run: a resumed run starts
    with the finished subproblems already done, and they do not make it look
    faster than it is.
    """

    def __init__(self, stream=None, quiet: bool = False, log_path=None):
        self.stream = stream if stream is not None else sys.stderr
        self.quiet = quiet
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.monotonic()
        self._log_path = log_path   # opened at the first message: a run refused up front writes nothing
        self._log: TextIO | None = None
        self._bar: Any = None               # a tqdm bar on a terminal
        self._first_done: int | None = None

    def _to_log(self, text: str) -> None:
        if self._log is None and self._log_path is not None:
            from wcopt.files.outdir import open_output
            path = Path(self._log_path)
            path.parent.mkdir(parents=True, exist_ok=True)
            # a regular file with one link, or one line: never a write through a link, never a FIFO waited on
            fd = open_output(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, "the run log")
            self._log = open(fd, "a", encoding="utf-8")
        if self._log is not None:
            self._log.write(time.strftime("%Y-%m-%d %H:%M:%S ") + text + "\n")
            self._log.flush()

    def __call__(self, text: str) -> None:
        """One informational message."""
        self._to_log(text)
        if self.quiet:
            return
        if self._bar is not None:
            self._bar.write(f"wcopt: {text}", file=self.stream)
        else:
            self.stream.write(f"wcopt: {text}\n")
            self.stream.flush()

    def log(self, text: str) -> None:
        """A message for ``run.log`` only (e.g. a family's kernel calls): nothing on the stream."""
        self._to_log(text)

    def start(self, done: int, total: int) -> None:
        """The work begins: ``done`` of ``total`` units are already finished (a resume)."""
        self._first_done = done
        self.t0 = time.monotonic()
        if self.tty and not self.quiet:
            self._make_bar(total)

    def _make_bar(self, total: int) -> None:
        from tqdm import tqdm
        if self._bar is not None:
            self._bar.close()
        # a terminal that reports no size (a bare pty) would make tqdm hide the bar: fall back
        # to $COLUMNS/$LINES or 100 x 24
        dynamic = _terminal_size(self.stream)[0] > 0
        cols, rows = shutil.get_terminal_size((100, 24))
        self._bar = tqdm(total=total, initial=self._first_done or 0, file=self.stream, dynamic_ncols=dynamic,
                         ncols=None if dynamic else cols, nrows=None if dynamic else rows,
                         unit="subproblem", desc="wcopt", leave=True, mininterval=0.2)
        self._bar.refresh()

    def update(self, done: int, total: int, text: str, bounds: str = "") -> None:
        """Overall progress after a step: ``done`` of ``total`` units of work."""
        if self._first_done is None:   # start() was not called: nothing was done before
            self._first_done = 0
        elapsed = time.monotonic() - self.t0
        worked = done - self._first_done
        eta = elapsed / worked * (total - done) if worked > 0 else float("nan")
        head = f"[{done}/{total}] {100 * done / max(total, 1):3.0f}% ETA {format_eta(eta)}"
        self._to_log(f"{head} {text}" + (f" | {bounds}" if bounds else ""))
        if self.quiet:
            return
        if self.tty:
            if self._bar is None:
                self._make_bar(total)
            self._bar.total = total
            self._bar.set_postfix_str(bounds, refresh=False)
            self._bar.update(done - self._bar.n)
        else:
            self.stream.write(f"wcopt: {head} {text}" + (f" | {bounds}" if bounds else "") + "\n")
            self.stream.flush()

    def close(self) -> None:
        """End the status line and close the log."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        if self._log is not None:
            self._log.close()
            self._log = None
        self._log_path = None
