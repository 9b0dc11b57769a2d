"""End-to-end: `synsimplex run` (errors, reproducing a campaign episode), `synsimplex campaign`
and `synsimplex paper --runs 1` with the real simulator."""

from __future__ import annotations

import csv
import json
import shlex
from pathlib import Path

import pytest
import yaml

from synsimplex.cli import main
from synsimplex.experiments.campaign import EpisodeTask, resolved_fingerprint, run_many
from tests.experiments.test_report import check_contract


def test_run_errors_name_the_field(capsys):
    assert main(["run", "--scenario", "exp1_in_lane", "--arch", "mlx"]) == 2
    assert "--arch: unknown architecture 'mlx'" in capsys.readouterr().err
    assert main(["run", "--scenario", "exp1_in_lane", "--arch", "ps", "--set", "ego.top_speed=3"]) == 2
    assert "ego.top_speed" in capsys.readouterr().err
    assert main(["run", "--scenario", "no_such_scenario", "--arch", "ps"]) == 2
    assert "no_such_scenario" in capsys.readouterr().err
    assert main(["run", "--scenario", "exp1_in_lane", "--arch", "ps", "--set", "novalue"]) == 2
    assert "--set: expected KEY=VALUE, got 'novalue'" in capsys.readouterr().err
    assert main(["run", "--scenario", "exp1_in_lane", "--arch", "ps", "--set", "obstacles.0.distance_m=-5"]) == 2
    assert "distance_m" in capsys.readouterr().err


def test_run_table_says_what_each_figure_is(capsys):
    """Issue 21: `run` printed 'speed_cap_mps None' beside 'interventions … speed_cap 60' and an
    unlabelled 'wall time 1.03 s' for a 6-s command."""
    from types import SimpleNamespace

    from synsimplex.commands.run import _print_record

    record = {"end_reason": "stopped", "interventions_none": 242, "interventions_brake": 158,
              "interventions_speed_cap": 60, "branches_accepted": 242, "param_v_max_safe_mps": 16.792,
              "param_speed_cap_mps": None, "param_fault": None, "wall_s": 1.03}
    _print_record(record, SimpleNamespace(scenario="s", arch="ss", seed=3, trace=None, gif=None))
    out = " ".join(capsys.readouterr().out.replace("│", " ").split())
    assert "interventions (control ticks) none 242, brake 158; speed_cap 60 (ticks the cap in force limited" in out
    assert "speed_cap_mps none set (the cap in force is v_max_safe 16.792)" in out
    assert "fault n/a" in out and "None" not in out
    assert "wall time 1.03 s the episode; " in out and "the whole command so far" in out  # (Linux /proc)


def test_reproduce_command_gives_the_same_episode(tmp_path, capsys):
    overrides = (("preset", "default"), ("obstacles.0.distance_m", "45.5"), ("ego.cruise_speed_mps", "17.25"))
    task = EpisodeTask("c", "exp1_in_lane", "ml", 5, overrides, resolved_fingerprint("exp1_in_lane", overrides))
    (record,) = run_many([task], jobs=1, warm=False, trace_dir=tmp_path)
    args = task.command().split()[1:]  # drop the program name
    assert main([*args, "--json", "--trace", str(tmp_path / "again.json")]) == 0
    again = json.loads(capsys.readouterr().out)
    for field in ("collided", "n_collisions", "completed", "time_s", "end_reason", "interventions_none",
                  "param_obstacle0_distance_m", "param_cruise_speed_mps"):
        assert again[field] == record[field], field
    assert record["param_obstacle0_distance_m"] == 45.5 and record["collided"]
    first = json.loads((tmp_path / record["trace_file"]).read_text())
    assert json.loads((tmp_path / "again.json").read_text())["trace"] == first["trace"]


def _set_pairs(command: str) -> list[tuple[str, str]]:
    words = shlex.split(command)
    return [tuple(words[i + 1].split("=", 1)) for i, w in enumerate(words) if w == "--set"]


@pytest.mark.slow
def test_boundary_reproduce_commands_set_each_key_once_and_reproduce_the_record(tmp_path, capsys):
    """Issue 21: a boundary campaign's (mutant's) reproduce commands set
    obstacles.0.distance_m and safety.coverage_depth_tolerance_m twice. Each command now sets
    every key once, to the value in force (what the episode applied), and reproduces it."""
    from synsimplex.experiments.campaign import load_campaign_spec

    spec = load_campaign_spec("examples/campaigns/boundary_ss.yaml", episodes=3, mutation="no-depth-coverage")
    tasks = spec.tasks()
    assert any(len({k for k, _ in t.overrides}) < len(t.overrides) for t in tasks)  # the case arises
    for task in tasks:
        pairs = _set_pairs(task.command())
        keys = [k for k, _ in pairs]
        assert len(keys) == len(set(keys)), task.command()
        assert dict(pairs) == dict(task.overrides)  # the value in force, for every key
    task = tasks[0]
    (record,) = run_many([task], jobs=1, warm=False)
    assert main([*shlex.split(task.command())[1:], "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert dict(_set_pairs(task.command()))["safety.coverage_depth_tolerance_m"] == "null"
    for field in ("collided", "n_collisions", "time_s", "end_reason", "stop_gap_m", "interventions_brake",
                  "param_obstacle0_distance_m", "param_cruise_speed_mps", "param_obstacle0_height_m"):
        assert again[field] == record[field], field


def test_campaign_command_end_to_end(tmp_path, capsys):
    spec = {"name": "smoke", "scenario": "exp1_in_lane", "episodes": 2, "seed": 11, "architectures": ["ml", "ps"],
            "set": {"preset": "default"}, "ranges": {"ego_speed_mps": [12.0, 15.0], "obstacle_distance_m": [45.0, 60.0]},
            "choices": {"fault": ["replay"]}}
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump(spec))
    out = tmp_path / "out"
    assert main(["campaign", str(path), "--out", str(out), "--jobs", "1"]) == 0  # ml collisions are not violations
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["by_architecture"]) == {"ml", "ps"}
    ps = summary["by_architecture"]["ps"]
    assert ps["all"]["runs"] == 2 and ps["all"]["collisions"] == 0
    assert ps["in_envelope"]["runs"] == 2  # 12-15 m/s < v_max_safe (15.60), car 1.5 m high: inside the envelope
    assert summary["in_envelope_collisions"] == {"ml": 2, "ps": 0}
    commands = [c["command"] for c in summary["collisions"]]
    assert len(commands) == 2 and all(c.startswith("synsimplex run --scenario exp1_in_lane --arch ml --seed 1") for c in commands)
    md = (out / "summary.md").read_text()
    assert "## Collisions (2)" in md and commands[0] in md
    rows = list(csv.DictReader((out / "runs.csv").read_text().splitlines()))
    assert len(rows) == 4
    assert yaml.safe_load((out / "spec.yaml").read_text())["name"] == "smoke"
    assert summary["meta"]["episodes_run"] == 4 and summary["meta"]["episodes_resumed"] == 0
    # resumed: nothing to do, same records, and the summary (its wall time) left as it was (issue 21)
    before = (out / "records.jsonl").read_bytes()
    reports = {name: (out / name).read_bytes() for name in ("summary.json", "summary.md", "runs.csv")}
    capsys.readouterr()
    assert main(["campaign", str(path), "--out", str(out), "--jobs", "1"]) == 0
    assert (out / "records.jsonl").read_bytes() == before
    assert {name: (out / name).read_bytes() for name in reports} == reports
    captured = capsys.readouterr()
    assert "smoke: all 4 episodes were already done; summary left as written" in captured.out
    assert "Collisions (2)" in captured.out  # the table is still printed
    assert captured.err.splitlines() == ["smoke: resumed, all 4 episodes already done, nothing to run"]
    assert main(["campaign", str(path), "--out", str(out), "--no-resume"]) == 2


def test_campaign_ray_unavailable_is_exit_2_and_writes_nothing(tmp_path, capsys):
    pytest.importorskip("synsimplex.sim.runner")
    spec = {"scenario": "exp1_in_lane", "episodes": 1, "architectures": ["ps"], "set": {"preset": "default"}}
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump(spec))
    out = tmp_path / "out"
    assert main(["campaign", str(path), "--out", str(out), "--executor", "ray", "--address", "127.0.0.1:1"]) == 2
    assert "Ray" in capsys.readouterr().err
    assert not out.exists()


def test_paper_runs_1_smoke(tmp_path, capsys):
    out = tmp_path / "results"
    assert main(["paper", "--runs", "1", "--s2m-runs", "1", "--out", str(out), "--jobs", "1"]) == 0
    printed = capsys.readouterr().out
    assert "Exp 1 CR" in printed and "episodes in" in printed
    summary = json.loads((out / "summary.json").read_text())
    check_contract(summary)
    assert set(summary["exp1"]) == {"ml", "ps", "ss-m2s", "ss-s2m", "ss"}
    assert all(g["runs"] == 1 for g in summary["exp1"].values())
    assert summary["meta"]["runs"] == 1 and summary["meta"]["episodes"] == len(summary["meta"]["architectures"]["s2m"]) + 10
    # the paper's shape: ML collides in Exp 1, the safety-backed stacks never do
    assert summary["exp1"]["ml"]["CR"] == 1.0
    assert all(summary[e][a]["CR"] == 0.0 for e in ("exp1", "exp2", "s2m") for a in summary[e] if a != "ml")
    for name in ("table.md", "runs.csv", "records.jsonl", "exp2_runs.png", "exp2_interventions.png", "animation.gif"):
        assert (out / name).stat().st_size > 0, name
    assert len(list((out / "traces").glob("*.json"))) == summary["meta"]["episodes"]
    rows = list(csv.DictReader((out / "runs.csv").read_text().splitlines()))
    assert len(rows) == summary["meta"]["episodes"]
    assert {"experiment", "architecture", "seed", "collided", "completed", "time_s", "end_reason",
            "interventions_brake", "param_v_max_safe_mps"} <= set(rows[0])
    table = (out / "table.md").read_text()
    assert "| ML | 1.00 | N/A | 0.00 |" in table
    # --resume reuses every finished episode
    before = (out / "records.jsonl").read_bytes()
    assert main(["paper", "--runs", "1", "--s2m-runs", "1", "--out", str(out), "--resume", "--no-gif"]) == 0
    assert (out / "records.jsonl").read_bytes() == before


def test_paper_bad_arguments(tmp_path, capsys):
    assert main(["paper", "--runs", "0", "--out", str(tmp_path / "r")]) == 2
    assert "--runs must be >= 1" in capsys.readouterr().err
    assert main(["paper", "--preset", "carla", "--out", str(tmp_path / "r")]) == 2
    assert "--preset: unknown preset 'carla'" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


@pytest.mark.slow
def test_real_episodes_in_the_spawn_pool_match_inline_runs(tmp_path):
    """The real simulator through the spawn process pool (warm-up in each worker) gives the
    same records as running the same tasks in this process."""
    overrides = (("preset", "default"), ("ego.cruise_speed_mps", "14.0"))
    digest = resolved_fingerprint("exp2_near_lane", overrides)
    tasks = [EpisodeTask("p", "exp2_near_lane", a, s, overrides, digest) for s in (0, 1) for a in ("ml", "ps", "ss-m2s")]
    pooled = run_many(tasks, out=tmp_path / "pool.jsonl", jobs=2)
    inline = run_many(tasks, out=tmp_path / "inline.jsonl", jobs=1, warm=False)
    drop = ("wall_s",)
    assert [{k: v for k, v in r.items() if k not in drop} for r in pooled] == \
           [{k: v for k, v in r.items() if k not in drop} for r in inline]


def _options_hiding_their_default(parser, path=()):
    """(command, option, default) of every option whose --help does not show its default."""
    import argparse

    flags = (argparse._StoreTrueAction, argparse._StoreFalseAction, argparse._HelpAction, argparse._VersionAction)
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _options_hiding_their_default(sub, (*path, name))
        elif action.option_strings and action.default not in (None, argparse.SUPPRESS) and not isinstance(action, flags):
            text = (action.help or "").lower()
            shown = "default" in text or f"({str(action.default).lower()})" in text
            if not shown and not issubclass(parser.formatter_class, argparse.ArgumentDefaultsHelpFormatter):
                yield " ".join(path), action.option_strings[-1], action.default


# `run` is left out: its --set help (example and default) is being rewritten with the scenario keys
HELP_COMMANDS = ("paper", "study", "bench", "detectability", "graph", "detect", "sensors", "campaign")


@pytest.mark.parametrize("command", HELP_COMMANDS)
def test_every_help_shows_its_defaults(command):
    from synsimplex.cli import build_parser

    hidden = [h for h in _options_hiding_their_default(build_parser()) if h[0].split(" ")[0] == command]
    assert hidden == []


def test_help_default_check_can_fail():
    import argparse

    p = argparse.ArgumentParser()
    p.add_argument("--gap", type=float, default=0.0, help="ground clearance, m")
    p.add_argument("--step", type=float, default=0.1, help="spacing, m (0.1)")
    assert list(_options_hiding_their_default(p)) == [("", "--gap", 0.0)]


def test_boundary_lines_round_for_reading_and_say_n_a():
    """Issue 21: 'largest height deficit collided -0.0020000000000000018 m; stop gap m None'."""
    from synsimplex.commands.campaign import boundary_lines

    boundary = {"mutation": "no-depth-coverage", "tightness": {
        "ss": {"episodes": 40, "collisions": 40, "min_speed_ratio_collided": 0.9712345,
               "max_height_deficit_collided_m": -0.0020000000000000018, "stop_gap_m": None},
        "ps": {"episodes": 5, "collisions": 0, "min_speed_ratio_collided": None, "max_height_deficit_collided_m": None,
               "stop_gap_m": {"n": 5, "min": 0.41, "p05": 0.5, "median": 1.234, "max": 2.0, "p95": 1.9}}}}
    assert boundary_lines(boundary) == [
        "boundary (no-depth-coverage) ss: 40/40 collided; smallest v/v_max_safe collided 0.971; largest height "
        "deficit collided -0.002 m; stop gap n/a (none stopped)",
        "boundary (no-depth-coverage) ps: 0/5 collided; smallest v/v_max_safe collided n/a; largest height deficit "
        "collided n/a; stop gap median 1.23 m (min 0.41, max 2.00; 5 stopped)",
    ]
    assert boundary_lines(None) == []
