"""`synsimplex paper`: the paper's whole closed-loop evaluation in one command.

    synsimplex paper [--runs 10] [--out results] [--seed 0] [--jobs J] [--s2m-runs 39]
                     [--preset paper|default] [--resume] [--no-gif]

Runs Exp 1 (in-lane obstacle) and Exp 2 (near-lane obstacle) for the five architectures
(ml, ps, ss-m2s, ss-s2m, ss) × ``--runs`` seeds, plus the S2M planner study (in-lane obstacle,
responsive planner, ``--s2m-runs`` seeds) through :func:`synsimplex.experiments.campaign.run_many`
on a process pool, then writes ``summary.json`` (docs/design.md "Contracts" / Paper run),
``table.md`` (paper Table I layout), ``runs.csv``, ``records.jsonl``, ``traces/``, the plots and
an animation, and prints the table and the wall time (paper §Evaluation, §Results).
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

#: Study → scenario (examples/scenarios/<name>.yaml). Each scenario file lists the architectures
#: it is run with (``architectures``): all five for Exp 1 / Exp 2, the S2M study without ss-m2s.
STUDY_SCENARIOS: dict[str, str] = {"exp1": "exp1_in_lane", "exp2": "exp2_near_lane", "s2m": "s2m_planner"}
#: ``--preset``: ``paper`` = the paper's CARLA set-up (LiDAR at 2 Hz, ML cruise above v_max_safe);
#: ``default`` = LiDAR at 10 Hz (sim/scenarios.py PRESET_RATES_HZ). Applied as ``--set preset=…``
#: when it differs from the scenario file's own preset.
PRESETS: tuple[str, ...] = ("paper", "default")
#: The run rendered to animation.gif: Exp 2 under SS(M2S), the paper's example figure.
ANIMATION_RUN = ("exp2", "ss-m2s")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "paper",
        help="reproduce the paper's evaluation (Table I + S2M study) and write results/",
        description="Run Exp 1 and Exp 2 for ml, ps, ss-m2s, ss-s2m and ss (--runs seeds each) and the S2M "
        "planner study (--s2m-runs seeds), then write summary.json, table.md, runs.csv, traces/, plots and "
        "an animation into --out, and print the table.",
    )
    p.add_argument("--runs", type=int, default=10, help="runs per experiment and architecture (default 10, as the paper)")
    p.add_argument("--out", default="results", help="output folder (default results/)")
    p.add_argument("--seed", type=int, default=0, help="first seed; runs use seed, seed+1, … (default 0)")
    p.add_argument("--jobs", type=int, default=None, help="worker processes (default: all usable CPUs)")
    p.add_argument("--s2m-runs", type=int, default=39, help="runs per architecture of the S2M study (default 39, as the paper)")
    p.add_argument("--preset", default="paper",
                   help="paper (default: LiDAR at 2 Hz, ML cruise above v_max_safe, as the paper's CARLA set-up) "
                        "or default (LiDAR at 10 Hz)")
    p.add_argument("--resume", action="store_true",
                   help="reuse finished episodes from OUT/records.jsonl (same scenarios and seeds) instead of starting afresh")
    p.add_argument("--no-gif", action="store_true", help="skip the rendered animation")
    p.set_defaults(handler=_run)


def _versions() -> dict[str, str]:
    from importlib import metadata

    out = {"python": platform.python_version()}
    for dist in ("synergistic-simplex", "numpy", "numba", "shapely", "highway-env", "gymnasium", "pydantic"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def build_tasks(preset: str, runs: int, s2m_runs: int, seed: int):
    """The paper's task list: for each study, its scenario's architectures × seeds
    ``seed … seed + n − 1`` (n = ``runs``, or ``s2m_runs`` for the S2M study), seed-major so the
    architectures of one seed run close together (they share the recorded nominal run).
    Returns ``(tasks, {study: (scenario name, overrides, architectures)})``."""
    from synsimplex.experiments.campaign import EpisodeTask, resolved_fingerprint
    from synsimplex.sim.scenarios import load_scenario

    tasks = []
    studies = {}
    for study, scenario in STUDY_SCENARIOS.items():
        n = s2m_runs if study == "s2m" else runs
        base = load_scenario(scenario)
        overrides = (("preset", preset),) if base.preset != preset else ()
        config = load_scenario(scenario, dict(overrides)) if overrides else base
        archs = tuple(config.architectures)
        studies[study] = (scenario, overrides, archs)
        if n == 0:
            continue
        digest = resolved_fingerprint(scenario, overrides)
        for s in range(seed, seed + n):
            for arch in archs:
                tasks.append(EpisodeTask(study, scenario, arch, s, overrides, digest))
    return tasks, studies


def _scenario_file(name: str) -> str:
    from synsimplex.sim.scenarios import resolve_scenario_path

    path = resolve_scenario_path(name)
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _run(args: argparse.Namespace) -> int:
    from synsimplex.commands import fail

    bad = _bad_argument(args)
    if bad:
        return fail(bad)
    from synsimplex.experiments.campaign import CampaignError, default_jobs, progress_bar, run_many
    from synsimplex.experiments.report import write_gif, write_report

    t0 = time.perf_counter()
    try:
        tasks, studies = build_tasks(args.preset, args.runs, args.s2m_runs, args.seed)
    except (ValueError, KeyError, OSError) as exc:
        return fail(f"--preset {args.preset!r}: cannot load its scenarios: {exc}")

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        return fail(f"--out {str(out)!r} exists and is not a folder")
    records_path = out / "records.jsonl"
    trace_dir = out / "traces"
    if not args.resume:
        _clear_previous(records_path, trace_dir)
    jobs = args.jobs or default_jobs()

    try:
        with progress_bar(len(tasks), "paper") as progress:
            records = run_many(tasks, out=records_path, jobs=jobs, trace_dir=trace_dir, progress=progress)
    except CampaignError as exc:
        return fail(str(exc), exc.exit_status or 1)  # a corrupt records.jsonl is bad input: 2 (issue 21)
    episodes_wall = time.perf_counter() - t0

    gif_path = None if args.no_gif else _animation(out, tasks, write_gif)
    meta = _run_meta(args, studies, records, jobs, episodes_wall, gif_path)
    meta["wall_s"] = round(time.perf_counter() - t0, 2)
    write_report(out, records, meta)
    _print_table(records, meta, jobs, out)
    return 0


def _bad_argument(args: argparse.Namespace) -> str | None:
    """The message for the first invalid argument (checked before anything runs), else None."""
    for flag, value, lowest in (("--runs", args.runs, 1), ("--s2m-runs", args.s2m_runs, 0),
                                ("--jobs", args.jobs, 1), ("--seed", args.seed, 0)):
        if value is not None and value < lowest:  # --jobs None = all CPUs
            return f"{flag} must be >= {lowest}, got {value}"
    if args.preset not in PRESETS:
        return f"--preset: unknown preset {args.preset!r} (choose from {', '.join(PRESETS)})"
    if args.out.strip() == "":
        return "--out must not be empty"
    return None


def _run_meta(args: argparse.Namespace, studies: dict, records: list[dict], jobs: int, episodes_wall_s: float,
              gif_path: Path | None) -> dict:
    """The run facts of summary.json: command, seeds, scenarios, versions, timing (wall_s is added
    by the caller once the animation is rendered)."""
    v_caps = sorted({round(float(r["param_v_max_safe_mps"]), 4) for r in records
                     if r.get("param_v_max_safe_mps") is not None})
    return {
        "command": f"synsimplex paper --runs {args.runs} --out {args.out} --seed {args.seed} "
                   f"--s2m-runs {args.s2m_runs} --preset {args.preset} --jobs {jobs}",
        "preset": args.preset,
        "runs": args.runs,
        "s2m_runs": args.s2m_runs,
        "seed": args.seed,
        "seeds": {study: list(range(args.seed, args.seed + (args.s2m_runs if study == "s2m" else args.runs)))
                  for study in studies},
        "architectures": {study: list(archs) for study, (_, _, archs) in studies.items()},
        "scenarios": {study: {"name": name, "file": _scenario_file(name), "overrides": dict(ov)}
                      for study, (name, ov, _) in studies.items()},
        "episodes": len(records),
        "jobs": jobs,
        "episodes_wall_s": round(episodes_wall_s, 2),
        "v_max_safe_mps": v_caps[0] if len(v_caps) == 1 else (v_caps or None),
        "versions": _versions(),
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "animation": str(gif_path.name) if gif_path else None,
    }


def _print_table(records: list[dict], meta: dict, jobs: int, out: Path) -> None:
    """Print table.md (rendered) and the one-line run summary."""
    from rich.console import Console
    from rich.markdown import Markdown

    from synsimplex.experiments.report import build_summary, table_md

    console = Console(width=120)
    console.print(Markdown(table_md(build_summary(records, meta))))
    console.print(f"[bold]{len(records)} episodes in {meta['wall_s']:.1f} s[/] with {jobs} worker(s) → {out}/")


def _clear_previous(records_path: Path, trace_dir: Path) -> None:
    """Start afresh: remove only the files this command writes (records, traces)."""
    if records_path.exists():
        records_path.unlink()
    if trace_dir.is_dir():
        for f in trace_dir.glob("*.json"):
            f.unlink()


def _animation(out: Path, tasks, write_gif) -> Path | None:
    """Render the ANIMATION_RUN episode with highway-env into OUT/animation.gif, each frame
    labelled with the experiment, the architecture, the time (s) and the safety-layer level, and
    the legend of the ego's colour (= that level)."""
    from synsimplex.experiments.plots import ARCH_LABELS
    from synsimplex.progress import status
    from synsimplex.sim.runner import LEVEL_COLORS, run_episode
    from synsimplex.sim.scenarios import load_scenario

    study, arch = ANIMATION_RUN
    task = next((t for t in tasks if t.experiment == study and t.architecture == arch), None)
    if task is None:
        return None
    status(f"rendering the animation ({study}, {arch}, seed {task.seed})")
    scenario = load_scenario(task.scenario, dict(task.overrides) or None)
    result = run_episode(scenario, arch, task.seed, trace=True, render=True)
    frames = getattr(result, "frames", None)
    if not frames:
        print("warning: highway-env returned no frames; animation skipped", file=sys.stderr)
        return None
    captions = _frame_captions(result.trace, len(frames), scenario.sim.render_every)
    title = f"{study}, {ARCH_LABELS.get(arch, arch)} ({arch}), seed {task.seed}: {task.scenario}"
    legend = [(level.replace("_", " "), LEVEL_COLORS[level]) for level in ("none", "throttle_release", "brake")]
    return write_gif(frames, out / "animation.gif", fps=max(1.0, len(frames) / max(result.time_s, 1e-6)),
                     title=title, captions=captions, legend=legend)


def _frame_captions(trace: dict | None, n_frames: int, render_every: int) -> list[str] | None:
    """"t = 3.20 s   safety layer: brake" per frame: frame k is tick k * render_every, the last one
    the final tick (sim/runner.py renders so)."""
    if not trace or not trace.get("t"):
        return None
    ts, levels = trace["t"], trace.get("level") or ["?"] * len(trace["t"])
    rows = [min(k * render_every, len(ts) - 1) for k in range(n_frames - 1)] + [len(ts) - 1]
    return [f"t = {float(ts[i]):5.2f} s   safety layer: {str(levels[i]).replace('_', ' ')}" for i in rows]
