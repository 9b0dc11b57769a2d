"""Progress of long work, on stderr (docs/results.md "Progress").

:class:`Progress` shows ``done/total``, the rate and the remaining time of a job:

* on a terminal, a rich progress bar (redrawn in place);
* otherwise (a log file, CI, a pipe), plain lines, one when the job starts, then at most one every
  ``interval_s`` seconds, and one when it ends, e.g.
  ``paper: 120/256 episodes (46.9 %), 5.8 episodes/s, elapsed 0:00:21, eta 0:00:23``.

The rate and the ETA leave out the first finished item, which may carry a cold start (a worker's
imports and JIT compilation: a cold ``paper`` run's first episode took a minute, and its ETA read
5 h for a 6 min run, issue 21): the ETA appears once :data:`ETA_MIN_ITEMS` more items finished over
at least :data:`ETA_MIN_WINDOW_S` after the first (``eta ?`` before). Items a resumed job found
already done (:meth:`Progress.resume`) count in ``done/total``, not in the rate.

:func:`status` says, the same two ways, what a phase without a count is doing (e.g. drawing a
campaign's episodes). stdout stays free for the results.
"""

from __future__ import annotations

import math
import sys
import time

from synsimplex.validation import is_integer
from typing import IO, Any


def format_duration(seconds: float) -> str:
    """``h:mm:ss`` (``?`` when unknown)."""
    if not math.isfinite(seconds) or seconds < 0:
        return "?"
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


#: the ETA needs this many items finished after the first one ...
ETA_MIN_ITEMS = 3
#: ... over at least this long (s) after the first one finished
ETA_MIN_WINDOW_S = 5.0


def progress_line(label: str, done: int, total: int, elapsed_s: float, unit: str = "", note: str = "", *,
                  rate_per_s: float | None = None, eta_known: bool = True) -> str:
    """The plain progress line: done/total, percentage, rate (per s; ``rate_per_s``, default
    done / elapsed), elapsed, ETA (h:mm:ss from that rate; ``?`` when not ``eta_known``)."""
    unit_txt = f" {unit}" if unit else ""
    pct = f" ({100.0 * done / total:.1f} %)" if total > 0 else ""
    rate = rate_per_s if rate_per_s is not None else (done / elapsed_s if elapsed_s > 0 else 0.0)
    rate_txt = f"{rate:.3g}{unit_txt}/s" if rate > 0 else f"-{unit_txt}/s"
    eta = (total - done) / rate if eta_known and rate > 0 and total >= done else math.inf
    line = f"{label}: {done}/{total}{unit_txt}{pct}, {rate_txt}, elapsed {format_duration(elapsed_s)}, "
    line += f"eta {format_duration(eta) if done < total else '0:00:00'}"
    return f"{line}, {note}" if note else line


class Progress:
    """Context manager reporting ``done`` of ``total`` items (see the module docstring).

    Args:
        total: number of items (>= 0).
        label: what the job is (``"paper"``, ``"study regions"``).
        unit: the items' name, plural (``"episodes"``, ``"rows"``).
        stream: where to write (default ``sys.stderr``).
        interval_s: the plain lines' minimum spacing in seconds (> 0).
        terminal: force the rich bar (True) or the plain lines (False); default: the rich bar
            exactly when ``stream`` is a terminal.
    """

    def __init__(self, total: int, label: str, unit: str = "", *, stream: IO[str] | None = None,
                 interval_s: float = 10.0, terminal: bool | None = None) -> None:
        if not is_integer(total) or total < 0:
            raise ValueError(f"Progress total must be an integer >= 0, got {total!r}")
        if not (isinstance(interval_s, (int, float)) and interval_s > 0):
            raise ValueError(f"Progress interval_s must be > 0 s, got {interval_s!r}")
        self.total, self.label, self.unit = total, label, unit
        self.stream = sys.stderr if stream is None else stream
        self.interval_s = float(interval_s)
        isatty = getattr(self.stream, "isatty", None)
        self.terminal = bool(isatty and isatty()) if terminal is None else terminal
        self.done = 0
        self.note = ""
        self._bar: Any = None
        self._task: Any = None
        self._t0 = self._last = 0.0
        self._written = -1  # the count of the last plain line written
        self._resumed = 0  # items found already done (not work of this run)
        self._first: tuple[float, int] | None = None  # (time, count) when the first new item finished
        self._defer_start = False

    def defer_start(self) -> Progress:
        """Write the plain start line at :meth:`resume` (or the first update) instead of on entry:
        for a job that learns first how many items a previous run already finished."""
        self._defer_start = True
        return self

    def resume(self, already_done: int) -> None:
        """``already_done`` of the items were finished by an earlier run: they count as done, not
        in the rate; the start line says how many are left."""
        self._resumed = self.done = int(already_done)
        if self._bar is not None:
            self._bar.reset(self._task, total=self.total, completed=self.done, rate="", note=self.note)
        elif self._defer_start:
            self._write_start()
            self._written = self.done

    def __enter__(self) -> Progress:
        self._t0 = time.perf_counter()
        self._last = self._t0
        if self.terminal:
            from rich.console import Console
            from rich.progress import (BarColumn, MofNCompleteColumn, Progress as RichProgress, TextColumn,
                                       TimeElapsedColumn, TimeRemainingColumn)

            self._bar = RichProgress(
                TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[rate]}"),
                TimeElapsedColumn(), TextColumn("eta"), TimeRemainingColumn(), TextColumn("{task.fields[note]}"),
                console=Console(file=self.stream, force_terminal=True), transient=False,
            )
            self._bar.start()
            self._task = self._bar.add_task(self.label, total=self.total, rate="", note="")
        elif not self._defer_start:
            self._write_start()
        return self

    def _write_start(self) -> None:
        self._defer_start = False
        unit = f" {self.unit}" if self.unit else ""
        left = self.total - self._resumed
        if self._resumed == 0:
            self._write(f"{self.label}: started, {self.total}{unit} to do")
        elif left <= 0:
            self._write(f"{self.label}: resumed, all {self.total}{unit} already done, nothing to run")
        else:
            self._write(f"{self.label}: resumed, {self._resumed} of {self.total}{unit} already done, {left} to do")

    def _rates(self, now: float) -> tuple[float, bool]:
        """(items per s, whether the ETA can be given): the rate after the first new item once
        ETA_MIN_ITEMS more finished over ETA_MIN_WINDOW_S, else the plain average of this run."""
        if self._first is None and self.done > self._resumed:
            self._first = (now, self.done)
        if self._first is not None:
            t1, n1 = self._first
            if self.done - n1 >= ETA_MIN_ITEMS and now - t1 >= ETA_MIN_WINDOW_S:
                return (self.done - n1) / (now - t1), True
        elapsed = now - self._t0
        return ((self.done - self._resumed) / elapsed if elapsed > 0 else 0.0), False

    def _line(self, now: float) -> str:
        rate, eta_known = self._rates(now)
        return progress_line(self.label, self.done, self.total, now - self._t0, self.unit, self.note,
                             rate_per_s=rate, eta_known=eta_known)

    def update(self, done: int, total: int | None = None, note: str | None = None) -> None:
        """Set the count of finished items (and optionally a new total or a short note)."""
        self.done = int(done)
        if total is not None:
            self.total = int(total)
        if note is not None:
            self.note = note
        now = time.perf_counter()
        if self._bar is not None:
            per_s, _ = self._rates(now)
            rate = f"{per_s:.3g} {self.unit}/s".strip() if per_s > 0 else ""
            self._bar.update(self._task, completed=self.done, total=self.total, rate=rate, note=self.note)
            return
        if self._defer_start:
            self._write_start()
        self._rates(now)  # notes when the first new item finished, also between lines
        if now - self._last >= self.interval_s:
            self._last = now
            self._write(self._line(now))
            self._written = self.done

    def advance(self, n: int = 1, note: str | None = None) -> None:
        """One more (or ``n`` more) finished items."""
        self.update(self.done + n, note=note)

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.stop()
        else:
            if self._defer_start:
                self._write_start()
            if exc[0] is not None or self._written != self.done:  # (not the line just written again)
                line = self._line(time.perf_counter())
                self._write(line + (" (stopped)" if exc[0] is not None else ""))

    def _write(self, line: str) -> None:
        print(line, file=self.stream, flush=True)


def status(message: str, stream: IO[str] | None = None) -> None:
    """Say what a phase without a count is doing, now (one line on stderr)."""
    print(f"{message}…", file=sys.stderr if stream is None else stream, flush=True)


__all__ = ["Progress", "format_duration", "progress_line", "status"]
