"""The CLI's stderr is one line when it refuses its input, even when a library warned first
(issue 21: a KITTI scan in no laser order makes the reader raise a UserWarning before the bad
--self-returns is refused). Run as a subprocess: in-process, pytest captures warnings itself and
would hide the regression (the mutant: without cli._run_handler the warning's two lines,
"…/formats.py:NN: UserWarning: …" and the source line, come first)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from tests.data.bad_inputs.makers import make

REPO = Path(__file__).resolve().parents[1]


def _cli(*argv: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONWARNINGS": "default"}  # as a user's shell: warnings shown
    return subprocess.run([sys.executable, "-m", "synsimplex", *argv], capture_output=True, text=True,
                          cwd=REPO, env=env, timeout=600)


def test_a_refused_input_prints_one_line_even_after_a_warning(tmp_path):
    make(["shuffled.bin"], tmp_path)
    out = _cli("detect", str(tmp_path / "shuffled.bin"), "--sensor", "hdl64", "--self-returns", "1e9", "--json")
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert out.returncode == 2, out.stderr
    assert len(lines) == 1 and lines[0].startswith("error: --self-returns"), out.stderr


def test_a_successful_run_still_shows_the_warning_on_one_line(tmp_path):
    make(["shuffled.bin"], tmp_path)
    out = _cli("detect", str(tmp_path / "shuffled.bin"), "--sensor", "hdl64", "--json", "--no-image")
    assert out.returncode == 0, out.stderr
    warned = [ln for ln in out.stderr.splitlines() if "laser index not recoverable" in ln]
    assert len(warned) == 1 and warned[0].startswith("warning: kitti file"), out.stderr
    assert "UserWarning" not in out.stderr
