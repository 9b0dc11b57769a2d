"""The README's tour runs as written (issue 13).

Every command of the "A short tour" table must parse with the CLI as written (a required option
the table forgets, or a renamed flag, fails here), every file it names inside the repository must
exist, and the quick commands (a few seconds each) are run for real in a scratch folder, with the
exit code the README promises. The long ones (paper, campaigns, studies, bench, the shield
example) are run by ``python benchmarks/bench_tour.py``, whose timings docs/benchmarks.md quotes.
"""

from __future__ import annotations

import importlib.util
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from synsimplex.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"

_spec = importlib.util.spec_from_file_location("bench_tour", ROOT / "benchmarks" / "bench_tour.py")
bench_tour = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench_tour)

COMMANDS = bench_tour.tour_commands(ROOT / "README.md")
CLI_COMMANDS = [c for c in COMMANDS if c.startswith("synsimplex ")]
# run for real: seconds each once the kernels are compiled
QUICK = ("synsimplex sensors", "synsimplex detect ", "synsimplex detectability ", "synsimplex graph check ",
         "synsimplex run ", "synsimplex replay ")


def test_tour_lists_the_main_commands():
    # the parser must find the table: a README reshuffle that hides it must not pass vacuously
    assert len(COMMANDS) >= 12
    for word in ("detect", "detectability", "graph check", "paper", "campaign", "replay", "study", "bench"):
        assert any(f"synsimplex {word}" in c for c in COMMANDS), word


@pytest.mark.parametrize("command", CLI_COMMANDS)
def test_tour_command_parses_as_written(command):
    argv = shlex.split(command)[1:]
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # argparse: exit 2 on a missing/unknown option
        pytest.fail(f"{command!r} does not parse (exit {exc.code})")
    assert getattr(args, "handler", None) is not None


@pytest.mark.parametrize("command", COMMANDS)
def test_tour_files_exist(command):
    for token in shlex.split(command):
        if token.startswith(("examples/", "benchmarks/")) or token.endswith((".yaml", ".jsonl", ".py")):
            if "/" in token and not token.startswith("-"):
                assert (ROOT / token).is_file(), f"{command!r} names {token}, which is not in the repository"


@pytest.mark.parametrize("command", [c for c in COMMANDS if c.startswith("python ")])
def test_tour_python_scripts_accept_their_options(command):
    argv = shlex.split(command)
    script = ROOT / argv[1] if argv[1].endswith(".py") else None
    if script is None:  # python -m module: the module must be importable
        assert importlib.util.find_spec(argv[2]) is not None, command
        return
    proc = subprocess.run([sys.executable, str(script), *argv[2:], "--help"], cwd=ROOT, capture_output=True,
                          text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr[-1500:]


def _absolute(token: str) -> str:
    if token.startswith("../shared/"):
        return str(SHARED / token[len("../shared/"):])
    if (ROOT / token).exists():
        return str(ROOT / token)
    return token


@pytest.mark.parametrize("command", [c for c in CLI_COMMANDS if c.startswith(QUICK)])
def test_quick_tour_command_runs(command, tmp_path, monkeypatch, capsys):
    argv = [_absolute(t) for t in shlex.split(command)[1:]]
    if any(t.startswith(str(SHARED)) for t in argv) and not SHARED.is_dir():
        pytest.skip("../shared/data is not beside this checkout")
    monkeypatch.chdir(tmp_path)  # what the command writes lands here, as it would in the user's folder
    monkeypatch.setenv("MPLBACKEND", "Agg")
    code = main(argv)
    assert code in bench_tour.expected_exits(command), capsys.readouterr().err[-1500:]
