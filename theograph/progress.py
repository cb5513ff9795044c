"""Progress on stderr: timestamped messages, and a bar with a count and an estimate of the time left.

Library code takes a ``progress`` callable (``progress("solving")``) and, for work counted in steps,
opens a bar through :func:`counting`, which works with any such callable:

    with counting(progress, len(trials), "trials") as bar:
        for trial in trials:
            ...
            bar.advance()

On a terminal the bar is redrawn in place (at most ten times a second); into a file or a pipe (a log) it
writes its final state, and before that a line only for work that goes on: at a new quarter of the work once
``LINE_INTERVAL_S`` seconds have passed since its last line, and after ``QUIET_LINES`` such intervals without
one (at most a few lines, and a long step never goes silent; work of a few seconds writes one line).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable

BAR_WIDTH = 24
REDRAW_INTERVAL_S = 0.1
LINE_INTERVAL_S = 5.0
QUIET_LINES = 12  # a log line at least every QUIET_LINES * LINE_INTERVAL_S seconds (a minute)
LOG_MARKS = 4  # the quarters of the work: at most one log line each, besides the final one and the quiet ones


def _clock(seconds: float) -> str:
    seconds = int(round(max(seconds, 0.0)))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


class Bar:
    """A count of ``total`` steps named ``label``, written through ``write(line, final)``.

    ``write`` receives the whole bar line each time; ``final`` is True for the last one.  ``in_place``
    chooses the terminal behaviour (redraw often) over the log behaviour (the final line, and a few before it
    for work that lasts: see the module's docstring)."""

    def __init__(self, total: int, label: str, write: Callable[[str, bool], None], in_place: bool,
                 clock: Callable[[], float] = time.perf_counter):
        self.total = max(int(total), 0)
        self.label = label
        self.done = 0
        self.detail = ""
        self._write = write
        self._in_place = in_place
        self._clock = clock
        self._t0 = clock()
        self._last_t = -1e9 if in_place else self._t0  # a log's first line waits for the work to last
        self._last_mark = 0
        self._closed = False

    def advance(self, steps: int = 1, detail: str = "") -> None:
        """Count ``steps`` more as done; ``detail`` (e.g. the current level) is shown after the count."""
        self.done = min(self.done + steps, self.total) if self.total else self.done + steps
        if detail:
            self.detail = detail
        now = self._clock()
        mark = (LOG_MARKS * self.done // self.total) if self.total else 0
        quiet = now - self._last_t
        if self._in_place:
            due = quiet >= REDRAW_INTERVAL_S
        else:
            due = (mark != self._last_mark and quiet >= LINE_INTERVAL_S) or quiet >= QUIET_LINES * LINE_INTERVAL_S
        if due and self.done < self.total:
            self._emit(now, final=False)
            self._last_mark = mark

    def line(self, now: float | None = None) -> str:
        """The bar as text: ``label [#####-----] 12/66  0:03 elapsed, 0:11 left  detail``."""
        now = self._clock() if now is None else now
        elapsed = now - self._t0
        if self.total:
            filled = int(round(BAR_WIDTH * self.done / self.total))
            bar = "[" + "#" * filled + "-" * (BAR_WIDTH - filled) + "]"
            count = f"{self.done}/{self.total}"
        else:
            bar, count = "", f"{self.done}"
        if self.done >= self.total or not self.total:
            timing = f"{_clock(elapsed)} elapsed"
        elif self.done:
            timing = f"{_clock(elapsed)} elapsed, {_clock(elapsed * (self.total - self.done) / self.done)} left"
        else:
            timing = f"{_clock(elapsed)} elapsed"
        text = f"{self.label} {bar} {count}  {timing}" if bar else f"{self.label} {count}  {timing}"
        return f"{text}  {self.detail}" if self.detail else text

    def _emit(self, now: float, final: bool) -> None:
        self._last_t = now
        self._write(self.line(now), final)

    def close(self) -> None:
        """Write the final line (once)."""
        if not self._closed:
            self._closed = True
            self._emit(self._clock(), final=True)

    def __enter__(self) -> Bar:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _Silent(Bar):
    def __init__(self, total: int, label: str):
        super().__init__(total, label, lambda line, final: None, in_place=False)


def counting(progress, total: int, label: str) -> Bar:
    """A bar of ``total`` steps for a ``progress`` callable: the command line's :class:`Progress` draws it
    on its stream; any other callable gets the log lines; ``None`` (no progress wanted) a silent bar."""
    if progress is None:
        return _Silent(total, label)
    make = getattr(progress, "bar", None)
    if callable(make):
        return make(total, label)
    return Bar(total, label, lambda line, final: progress(line), in_place=False)


class Progress:
    """Progress messages on stderr with the elapsed time (``progress("solving")``), and bars
    (``progress.bar(total, label)``); ``quiet`` silences both."""

    def __init__(self, quiet: bool = False, stream=None):
        self.quiet = quiet
        self.stream = stream
        self.t0 = time.perf_counter()
        self._open_line = False  # a bar is drawn in place on the current terminal line

    def _out(self):
        return self.stream or sys.stderr

    def _stamp(self) -> str:
        return f"[{time.perf_counter() - self.t0:6.1f} s]"

    def __call__(self, message: str) -> None:
        if self.quiet:
            return
        stream = self._out()
        if self._open_line:
            stream.write("\n")
            self._open_line = False
        for line in str(message).splitlines() or [""]:
            stream.write(f"{self._stamp()} {line}\n")
        stream.flush()

    def bar(self, total: int, label: str) -> Bar:
        if self.quiet:
            return _Silent(total, label)
        stream = self._out()
        in_place = bool(getattr(stream, "isatty", lambda: False)())

        def write(line: str, final: bool) -> None:
            if in_place:
                stream.write(f"\r{self._stamp()} {line}\x1b[K" + ("\n" if final else ""))
                self._open_line = not final
            else:
                stream.write(f"{self._stamp()} {line}\n")
            stream.flush()

        return Bar(total, label, write, in_place)
