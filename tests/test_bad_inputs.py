"""Every case of tests/bad_inputs.yaml: the command exits with the stated status and says the
stated thing on stderr (issue 11: bad input is a clear error naming the field, never a traceback;
issue 21: an exit-2 case prints exactly one line, and hostile files are built by the case's
``make`` list, tests/data/bad_inputs/makers.py)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from synsimplex.cli import main
from tests.data.bad_inputs.makers import MAKERS, make

REPO_ROOT = Path(__file__).resolve().parents[1]
CASES = yaml.safe_load((REPO_ROOT / "tests" / "bad_inputs.yaml").read_text(encoding="utf-8"))


def test_the_cases_have_the_documented_shape():
    required = {"argv", "exit", "stderr_contains"}
    assert CASES and all(required <= set(c) <= required | {"make"} for c in CASES), CASES
    assert all(set(c.get("make", ())) <= set(MAKERS) for c in CASES)


@pytest.mark.parametrize("case", CASES, ids=[" ".join(map(str, c["argv"]))[:80] for c in CASES])
def test_bad_input_gives_its_exit_status_and_message(case, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(REPO_ROOT)
    make(case.get("make", []), tmp_path)
    argv = [str(a).replace("{tmp}", str(tmp_path)) for a in case["argv"]]
    try:
        status = main(argv)
    except SystemExit as exc:  # argparse's own usage errors
        status = exc.code
    err = capsys.readouterr().err
    assert status == case["exit"], err
    assert case["stderr_contains"] in err, err
    assert "Traceback" not in err
    if status == 2:  # one line naming the input (issue 21): no warning, no parser's second line
        lines = [ln for ln in err.splitlines() if ln.strip() and not _PROGRESS.match(ln)]
        assert len(lines) == 1, err


#: progress output a run prints before it meets the bad input (a campaign's start line and bar,
#: a kernel-compile notice) is not part of the error
_PROGRESS = re.compile(r"^(compiling |[\w. -]+?: (started, |\d+/\d+ episodes))")
