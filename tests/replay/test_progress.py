"""Replay progress: a rich bar on a terminal, plain periodic lines otherwise."""

from __future__ import annotations

import io

from synsimplex.replay.progress import FrameProgress


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_plain_lines_when_not_a_terminal() -> None:
    out = io.StringIO()
    with FrameProgress(4, stream=out, interval_s=0.0) as p:
        for _ in range(4):
            p.advance()
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("replay: 1/4 frames") and lines[-1].startswith("replay: 4/4 frames")
    assert "frames/s" in lines[-1] and "ETA" in lines[0]


def test_rich_bar_on_a_terminal_and_silence_when_disabled() -> None:
    out = _Tty()
    with FrameProgress(3, stream=out) as p:
        assert p._rich is not None
        for _ in range(3):
            p.advance()
    assert "replay: 3/3 frames" not in out.getvalue()  # the bar, not the plain lines
    quiet = io.StringIO()
    with FrameProgress(3, stream=quiet, interval_s=0.0, enabled=False) as p:
        p.advance()
    assert quiet.getvalue() == "" and p.done == 1
