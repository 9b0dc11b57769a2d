"""Progress over the frames of a replay: a rich bar on a terminal, else a plain line on stderr
every ``interval_s`` seconds and at the end (done/total, rate, ETA), so logs show progress too."""

from __future__ import annotations

import sys
import time
from typing import IO, Any


class FrameProgress:
    """``with FrameProgress(total) as p: ... p.advance()``; ``enabled=False`` prints nothing."""

    def __init__(self, total: int, *, stream: IO[str] | None = None, interval_s: float = 5.0, enabled: bool = True,
                 label: str = "replay") -> None:
        self.total = max(int(total), 0)
        self.stream = sys.stderr if stream is None else stream
        self.interval_s = float(interval_s)
        self.enabled = enabled
        self.label = label
        self.done = 0
        self._rich: Any = None
        self._task: Any = None
        self._t0 = self._last = 0.0

    def __enter__(self) -> "FrameProgress":
        self._t0 = self._last = time.monotonic()
        if self.enabled and getattr(self.stream, "isatty", lambda: False)():
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self._rich = Progress(TextColumn(self.label), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                                  console=Console(file=self.stream), transient=True)
            self._rich.start()
            self._task = self._rich.add_task(self.label, total=self.total or None)
        return self

    def advance(self) -> None:
        self.done += 1
        if not self.enabled:
            return
        if self._rich is not None:
            self._rich.advance(self._task)
            return
        now = time.monotonic()
        if now - self._last >= self.interval_s:
            self._last = now
            self._line(now)

    def _line(self, now: float) -> None:
        elapsed = max(now - self._t0, 1e-9)
        rate = self.done / elapsed
        eta = (self.total - self.done) / rate if rate > 0 and self.total else float("nan")
        eta_s = f", ETA {eta:.0f} s" if eta == eta else ""
        print(f"{self.label}: {self.done}/{self.total or '?'} frames, {rate:.1f} frames/s{eta_s}", file=self.stream, flush=True)

    def __exit__(self, *exc: Any) -> None:
        if self._rich is not None:
            self._rich.stop()
        elif self.enabled and self.done:
            self._line(time.monotonic())


__all__ = ["FrameProgress"]
