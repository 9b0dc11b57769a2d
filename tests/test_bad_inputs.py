"""Every case of tests/bad_inputs.yaml: the command exits with the stated status and says the
stated thing on stderr (issue 11: bad input is a clear error naming the field, never a traceback)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from synsimplex.cli import main

REPO_ROOT = Path(__file__).resolve().parents[1]
CASES = yaml.safe_load((REPO_ROOT / "tests" / "bad_inputs.yaml").read_text(encoding="utf-8"))


def test_the_cases_have_the_documented_shape():
    assert CASES and all(set(c) == {"argv", "exit", "stderr_contains"} for c in CASES), CASES


@pytest.mark.parametrize("case", CASES, ids=[" ".join(map(str, c["argv"]))[:80] for c in CASES])
def test_bad_input_gives_its_exit_status_and_message(case, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(REPO_ROOT)
    argv = [str(a).replace("{tmp}", str(tmp_path)) for a in case["argv"]]
    try:
        status = main(argv)
    except SystemExit as exc:  # argparse's own usage errors
        status = exc.code
    err = capsys.readouterr().err
    assert status == case["exit"], err
    assert case["stderr_contains"] in err, err
    assert "Traceback" not in err
