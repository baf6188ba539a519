"""Progress of long runs: a bar on a terminal, clean lines elsewhere, and a log file.

On a terminal, one status line is redrawn in place (bar, counts, ETA and the
current best bounds per residual). When the output is not a terminal (piped
to a file, CI), plain lines are written with no control characters. Every
message also goes, time-stamped, to ``run.log`` in the output folder, even
with ``quiet``.
"""

from __future__ import annotations

import sys
import time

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


class Progress:
    """Reports a run's progress.

    Parameters
    ----------
    stream : file, optional
        Where status goes (default: stderr).
    quiet : bool
        Nothing on the stream (the log file still gets everything).
    log_path : path, optional
        Log file, appended to.
    width : int
        Bar width in characters.
    """

    def __init__(self, stream=None, quiet: bool = False, log_path=None, width: int = 24):
        self.stream = stream if stream is not None else sys.stderr
        self.quiet = quiet
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.width = width
        self.t0 = time.monotonic()
        self._log = open(log_path, "a", encoding="utf-8") if log_path else None
        self._drawn = False

    def _to_log(self, text: str) -> None:
        if self._log is not None:
            self._log.write(time.strftime("%Y-%m-%d %H:%M:%S ") + text + "\n")
            self._log.flush()

    def __call__(self, text: str) -> None:
        """One informational message."""
        self._to_log(text)
        if self.quiet:
            return
        if self._drawn:
            self.stream.write("\r\x1b[2K")
            self._drawn = False
        self.stream.write(f"wcopt: {text}\n")
        self.stream.flush()

    def update(self, done: int, total: int, text: str, bounds: str = "") -> None:
        """Overall progress after a step: ``done`` of ``total`` units of work."""
        elapsed = time.monotonic() - self.t0
        eta = elapsed / done * (total - done) if done else float("nan")
        head = f"[{done}/{total}] {100 * done / max(total, 1):3.0f}% ETA {format_eta(eta)}"
        self._to_log(f"{head} {text}" + (f" | {bounds}" if bounds else ""))
        if self.quiet:
            return
        if self.tty:
            filled = int(self.width * done / max(total, 1))
            bar = "#" * filled + "." * (self.width - filled)
            line = f"[{bar}] {head[head.index(']') + 2:]} {done}/{total} | {bounds}"
            cols = 200
            self.stream.write("\r\x1b[2K" + line[:cols])
            self._drawn = True
        else:
            self.stream.write(f"wcopt: {head} {text}" + (f" | {bounds}" if bounds else "") + "\n")
        self.stream.flush()

    def close(self) -> None:
        """End the status line and close the log."""
        if self._drawn and not self.quiet:
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = False
        if self._log is not None:
            self._log.close()
            self._log = None
