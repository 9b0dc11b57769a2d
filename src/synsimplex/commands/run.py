"""`synsimplex run`: one closed-loop episode (the reproduce command a campaign lists).

    synsimplex run --scenario NAME|FILE --arch A --seed S [--set key=value ...]
                   [--trace out.json] [--gif out.gif] [--json]

Runs ``run_episode(load_scenario(scenario, overrides), arch, seed)`` and prints its result
(docs/design.md "Closed loop and experiments"). Unknown architecture, scenario or scenario key →
exit 2 with a message naming the field.
"""

from __future__ import annotations

import argparse
import json
import sys


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run one closed-loop episode and print its result",
        description="Run one episode of a scenario (examples/scenarios/<name>.yaml or a YAML file) under one "
        "architecture (ml, ps, ss-m2s, ss-s2m, ss) and seed. The same (scenario, --set, arch, seed) always "
        "gives the same episode: this is the reproduce command that campaign summaries list.",
    )
    p.add_argument("--scenario", required=True, help="scenario name or YAML file")
    p.add_argument("--arch", required=True, metavar="ARCH", help="ml | ps | ss-m2s | ss-s2m | ss")
    p.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario field (repeatable), e.g. --set ego.cruise_speed_mps=12 --set obstacles.0.kind=truck")
    p.add_argument("--trace", metavar="OUT.json", help="write the per-tick trace as JSON")
    p.add_argument("--gif", metavar="OUT.gif", help="render the episode with highway-env and write a GIF")
    p.add_argument("--fps", type=float, default=10.0, help="GIF frame rate (default 10)")
    p.add_argument("--json", action="store_true", help="print the result record as JSON")
    p.set_defaults(handler=_run)


def parse_overrides(items: list[str], field: str = "--set") -> list[tuple[str, str]] | str:
    """``["a=1", "b=x"]`` → ``[("a", "1"), ("b", "x")]``; an error message string on bad input."""
    pairs = []
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            return f"{field}: expected KEY=VALUE, got {item!r}"
        pairs.append((key.strip(), value.strip()))
    return pairs


def _run(args: argparse.Namespace) -> int:
    from synsimplex.commands import fail

    bad = _bad_argument(args)
    if bad:
        return fail(bad)
    overrides = parse_overrides(args.overrides)
    if isinstance(overrides, str):
        return fail(overrides)

    from synsimplex.experiments.campaign import _json_default
    from synsimplex.sim.scenarios import load_scenario

    try:
        config = load_scenario(args.scenario, dict(overrides) if overrides else None)
    except (ValueError, KeyError, FileNotFoundError, OSError) as exc:
        return fail(f"--scenario {args.scenario!r}: {exc}")
    for flag, target in (("--trace", args.trace), ("--gif", args.gif)):
        problem = _unwritable(target) if target else None
        if problem:
            return fail(f"{flag} {target!r}: {problem}")

    from synsimplex.sim.runner import RunnerError
    from synsimplex.sim.world import WorldError

    try:
        task, result, record = _run_episode(config, args, overrides)
    except (WorldError, RunnerError) as exc:  # load_scenario checks these first; a set-up it missed
        return fail(f"--scenario {args.scenario!r}: {exc}")
    try:
        failure = _write_outputs(args, task, result)
    except OSError as exc:  # disk full, read-only file system, permissions
        return fail(f"cannot write {exc.filename or args.trace or args.gif!r}: {exc.strerror or exc}")
    if failure:
        return fail(failure, 1)

    if args.json:
        print(json.dumps(record, indent=1, default=_json_default))
    else:
        _print_record(record, args)
    return 0


def _bad_argument(args: argparse.Namespace) -> str | None:
    """The message for the first invalid option (checked before the scenario is loaded), else None."""
    from synsimplex.sim.metrics import ARCHITECTURE_ORDER

    if args.arch not in ARCHITECTURE_ORDER:
        return f"--arch: unknown architecture {args.arch!r} (choose from {', '.join(ARCHITECTURE_ORDER)})"
    if args.seed < 0:
        return f"--seed must be >= 0, got {args.seed}"
    if not args.fps > 0:
        return f"--fps must be > 0, got {args.fps}"
    return None


def _run_episode(config, args: argparse.Namespace, overrides) -> tuple:
    """Run the episode; ``(task, result, record)`` with the record finished as a campaign's is."""
    import time

    from synsimplex.experiments.campaign import EpisodeTask, finish_record
    from synsimplex.sim.runner import run_episode

    t0 = time.perf_counter()
    result = run_episode(config, args.arch, args.seed, trace=bool(args.trace), render=bool(args.gif))
    wall = time.perf_counter() - t0
    task = EpisodeTask(str(getattr(result, "experiment", "") or args.scenario), args.scenario, args.arch, args.seed,
                       tuple(overrides))
    return task, result, finish_record(task, dict(result.to_record()), wall)


def _write_outputs(args: argparse.Namespace, task, result) -> str | None:
    """Write ``--trace`` and ``--gif`` (OSError when the disk refuses); the reason when there is
    nothing to draw (no frames), else None."""
    from synsimplex.experiments.campaign import _json_default, atomic_write_text, trace_payload

    if args.trace:
        atomic_write_text(_path(args.trace), json.dumps(trace_payload(task, result), default=_json_default))
    if args.gif:
        from synsimplex.experiments.report import write_gif

        frames = getattr(result, "frames", None) or []
        if not frames:
            return "--gif: the episode produced no frames (is highway-env rendering available?)"
        write_gif(frames, _path(args.gif), fps=args.fps)
    return None


def _unwritable(target: str) -> str | None:
    """Why ``target`` cannot be written (None if it can): a folder, a missing or read-only parent."""
    import os
    from pathlib import Path

    path = Path(target)
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        return "is a folder"
    if not parent.is_dir():
        return f"folder {str(parent)!r} does not exist"
    if not os.access(parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        return "not writable (permission denied or read-only file system)"
    return None


def _path(text: str):
    from pathlib import Path

    return Path(text)


def _print_record(record: dict, args: argparse.Namespace) -> None:
    from rich.console import Console
    from rich.table import Table

    from synsimplex.sim.metrics import counts

    table = Table(title=f"{args.scenario} · {args.arch} · seed {args.seed}", show_header=False)
    table.add_column("field", style="bold")
    table.add_column("value")
    for key in ("end_reason", "collided", "n_collisions", "completed", "time_s"):
        if key in record:
            value = record[key]
            table.add_row(key, f"{value:.2f}" if isinstance(value, float) else str(value))
    for prefix, label in (("interventions", "interventions (control ticks)"), ("branches", "branches (control ticks)")):
        found = counts(record, prefix)
        if found:
            text = ", ".join(f"{k} {v:g}" for k, v in found.items() if k != "speed_cap")
            if "speed_cap" in found:  # not a level: the ticks where the cap in force limited the command
                text += f"; speed_cap {found['speed_cap']:g} (ticks the cap in force limited the command)"
            table.add_row(label, text)
    for k, v in record.items():  # the sampled scene and set-up (param_*), without the v_max_safe terms
        if k.startswith("param_") and (not k.startswith("param_v_max_") or k == "param_v_max_safe_mps"):
            table.add_row(k[len("param_"):], _param_text(k, v, record))
    table.add_row("wall time", _wall_time_text(record["wall_s"]))
    if args.trace:
        table.add_row("trace", args.trace)
    if args.gif:
        table.add_row("gif", args.gif)
    Console(width=120, file=sys.stdout).print(table)


def _param_text(key: str, value: object, record: dict) -> str:
    """A record parameter for the table; an unset one says what applies instead of ``None``."""
    if value is None:
        if key == "param_speed_cap_mps":  # no explicit cap: the cap in force is v_max_safe (SafetyConfig)
            v_max = record.get("param_v_max_safe_mps")
            return "none set (the cap in force is v_max_safe" + (f" {v_max:.3f})" if isinstance(v_max, float) else ")")
        return "n/a"
    return f"{value:.3f}" if isinstance(value, float) else str(value)


def _wall_time_text(episode_s: float) -> str:
    """The episode's wall time (the record's ``wall_s``) and, where the OS tells, the whole
    command's so far (start-up, imports and kernel loading included)."""
    text = f"{episode_s:.2f} s the episode"
    command_s = _process_elapsed_s()
    if command_s is not None and command_s >= episode_s:
        text += f"; {command_s:.2f} s the whole command so far (with start-up and kernel loading)"
    return text


def _process_elapsed_s() -> float | None:
    """Wall time since this process started, s (Linux /proc; None elsewhere or when unreadable)."""
    import os

    try:
        with open("/proc/self/stat", encoding="ascii") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        with open("/proc/uptime", encoding="ascii") as f:
            uptime_s = float(f.read().split()[0])
        return uptime_s - int(fields[19]) / os.sysconf("SC_CLK_TCK")  # field 22 of stat: start time, ticks
    except (OSError, ValueError, IndexError):
        return None
