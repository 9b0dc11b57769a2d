"""synsimplex.cli: unknown commands and options are named by the command they were given to,
with suggestions from that command's own names (issue 21)."""

from __future__ import annotations

import pytest

from synsimplex.cli import build_parser, check_options, main


def _error(capsys, argv: list[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    return capsys.readouterr().err


def test_a_flag_typo_is_suggested_from_the_subcommand_options(capsys):
    err = _error(capsys, ["detectability", "--plto", "x.png"])  # before the missing --sensor
    assert "usage: synsimplex detectability" in err
    # the closest of detectability's own options first (--flat is one edit further)
    assert err.splitlines()[-1].startswith("synsimplex detectability: error: unrecognized option --plto; did you mean --plot")
    err = _error(capsys, ["detectability", "--sensor", "hdl32", "--plto=x.png"])
    assert "did you mean --plot" in err
    # run's own options, not detectability's: --seed exists only there
    assert "did you mean --seed" in _error(capsys, ["run", "--scenario", "s", "--arch", "ss", "--sed", "3"])
    # a nested command: its own options
    assert _error(capsys, ["graph", "check", "x.yaml", "--jsno"]).splitlines()[-1] == (
        "synsimplex graph check: error: unrecognized option --jsno; did you mean --json?")
    # nothing close: point to the command's help
    assert "see `synsimplex detect --help`" in _error(capsys, ["detect", "f.bin", "--sensor", "hdl32", "--qqqq"])


def test_an_unknown_command_is_suggested(capsys):
    assert _error(capsys, ["detetc"]).splitlines()[-1] == (
        "synsimplex: error: unknown command 'detetc'; did you mean detect or detectability?")


@pytest.mark.parametrize("argv", [
    ["detect", "f.bin", "--sensor", "hdl32", "--forward", "-90", "--self-occlusion", "5.4"],  # negative number
    ["detectability", "--sensor", "hdl32", "--plo", "x.png"],  # an unambiguous prefix, as argparse allows
    ["run", "--scenario", "s", "--arch", "ss", "--set", "ego.cruise_speed_mps=-1", "--", "--anything"],
    ["--version"], [],
])
def test_known_options_pass_the_check(argv):
    check_options(build_parser(), argv)  # no SystemExit
