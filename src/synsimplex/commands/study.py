"""`synsimplex study`: the two "beyond the paper" closed-loop studies (docs/beyond-the-paper.md).

    synsimplex study regions --runs N --out DIR [--jobs J] [--seed S] [--architectures ml,ps,ss-m2s,ss]
                             [--experiments exp1,exp2]
                             [--regions r1,r2,r3] [--kinds shift,drift,heading] [--channels m2s,planner]
                             [--trace] [--no-resume]
    synsimplex study regions --reproduce CELL/ARCH/SEED [--channels …]
    synsimplex study dynamic --runs N --out DIR [--jobs J] [--seed S] [--architectures …] [--trace] [--no-resume]

``regions`` measures the paper's ML fault regions (Fig. "ML fault regions": r1 obstacle-detection
fault only, r2 lane + obstacle faults, r3 lane fault only) with
:mod:`synsimplex.experiments.fault_regions`; ``dynamic`` runs obstacles moving away from the ego
and crossing its lane (:mod:`synsimplex.experiments.dynamic`). Episodes go through
:func:`synsimplex.experiments.campaign.run_many` (process pool; ``DIR/records.jsonl`` is appended per
finished episode and a restart resumes), then ``DIR/summary.json``, ``DIR/table.md`` and
``DIR/runs.csv`` are written and the table is printed.

Exit status: 0; 1 when an episode inside the guarantee (regions: r1 with an in-envelope scene;
dynamic: in-envelope) collided under a safety-backed architecture (ps, ss-*) — a safety bug — or
an episode failed; 2 on bad input.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


def _csv(text: str) -> tuple[str, ...]:
    return tuple(x.strip() for x in str(text).split(",") if x.strip())


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "study",
        help="beyond-the-paper studies: ML fault regions, moving and crossing obstacles",
        description="Closed-loop studies beyond the paper: 'regions' measures collisions per ML fault region "
        "(paper Fig. 'ML fault regions') and checks PS <= SS <= ML (Theorem 4); 'dynamic' runs obstacles "
        "moving away from the ego and crossing its lane (paper Assumption 'Static Obstacles').",
    )
    p.add_argument("which", choices=("regions", "dynamic"), help="the study")
    p.add_argument("--runs", type=int, default=30, help="seeds per cell / scenario (default 30)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output folder: records.jsonl, summary.json, table.md, runs.csv (default runs/study-WHICH, "
                        "e.g. runs/study-regions)")
    p.add_argument("--jobs", type=int, default=None, help="worker processes (default: all usable CPUs)")
    p.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    p.add_argument("--architectures", default="ml,ps,ss-m2s,ss", help="architectures (default ml,ps,ss-m2s,ss)")
    p.add_argument("--experiments", default="exp1,exp2", help="regions: experiments (default exp1,exp2)")
    p.add_argument("--regions", default="r1,r2,r3", help="regions: regions to run (default r1,r2,r3)")
    p.add_argument("--kinds", default="shift,drift,heading", help="regions: lane-fault kinds (default shift,drift,heading)")
    p.add_argument("--channels", default="m2s,planner",
                   help="regions: consumers of the faulty lanes: m2s (safety-layer zones), planner (ML lane semantics) "
                        "(default m2s,planner)")
    p.add_argument("--reproduce", default=None, metavar="CELL/ARCH/SEED",
                   help="regions: run one episode (e.g. exp1-r2-shift/ss-m2s/4) and print its record as JSON")
    p.add_argument("--trace", action="store_true", help="write per-episode traces to DIR/traces")
    p.add_argument("--no-resume", action="store_true", help="refuse to continue an existing DIR/records.jsonl")
    p.set_defaults(handler=_run)


def code_state() -> dict | None:
    """The git commit of the package source and the files modified against it (results depend on
    the code that produced them); None when git is not available."""
    import subprocess

    root = Path(__file__).resolve().parents[3]
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True,
                              timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "src", "examples"], cwd=root, capture_output=True,
                               text=True, timeout=10, check=True).stdout.splitlines()
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": head, "modified": sorted(line[3:] for line in dirty if line.strip())}


def _regions_study(args: argparse.Namespace, runs: int, seed: int):
    from synsimplex.experiments.fault_regions import LaneFaultModel, RegionsStudy

    model = LaneFaultModel(channels=_csv(args.channels))
    return RegionsStudy(runs=runs, seed=seed, experiments=_csv(args.experiments), regions=_csv(args.regions),
                        kinds=_csv(args.kinds), architectures=_csv(args.architectures), model=model)


def _reproduce(args: argparse.Namespace) -> int:
    from synsimplex.commands import fail
    from synsimplex.experiments.fault_regions import ZONES_ONLY, StudyError, parse_cell, run_region_episode, task_architecture

    if args.which != "regions":
        return fail("--reproduce is for 'study regions'; a dynamic episode is reproduced with the "
                    "'synsimplex run' command in its record")
    parts = str(args.reproduce).split("/")
    if len(parts) != 3 or not parts[2].isdigit():
        return fail(f"--reproduce must be CELL/ARCH/SEED (e.g. exp1-r2-shift/ss-m2s/4), got {args.reproduce!r}")
    cell, arch, seed = parts[0], parts[1], int(parts[2])
    try:
        exp, region, kind = parse_cell(cell)
        study = _regions_study(args, 1, seed)
        study = type(study)(runs=1, seed=seed, experiments=(exp,), regions=(region,), kinds=(kind,) if kind else (),
                            architectures=("ss-m2s",) if arch == ZONES_ONLY else (arch,), model=study.model,
                            ablation_regions=(region,) if arch == ZONES_ONLY else ())
        matching = [t for t in study.tasks() if task_architecture(t) == arch]
        if not matching:
            raise StudyError(f"--reproduce: no {arch} episode in cell {cell}")
        task = matching[0]
        record, _ = run_region_episode(task, trace=False)
        record["experiment"] = task.experiment
    except StudyError as exc:
        return fail(str(exc))
    keep = ("experiment", "architecture", "seed", "region", "lane_fault", "lane_fault_channels", "obstacle_fault",
            "collided", "completed", "end_reason", "time_s", "first_critical_level", "first_critical_t_s")
    print(json.dumps({k: record.get(k) for k in keep} | {k: v for k, v in record.items() if k.startswith("param_")},
                     indent=2, default=str))
    return 0


def _run(args: argparse.Namespace) -> int:
    from synsimplex.commands import fail

    bad = _bad_argument(args)
    if bad:
        return fail(bad)
    if args.reproduce is not None:
        return _reproduce(args)
    if args.out is not None and not str(args.out).strip():
        return fail(f"--out must name a folder, got {args.out!r}")
    out = Path(args.out) if args.out is not None else Path("runs") / f"study-{args.which}"
    if out.exists() and not out.is_dir():
        return fail(f"--out {str(out)!r} exists and is not a folder")

    from synsimplex.experiments.campaign import CampaignError, default_jobs, progress_bar, run_many
    from synsimplex.experiments.fault_regions import StudyError

    t0 = time.perf_counter()
    try:
        study, (fn, write, summarize, table) = _study_and_steps(args)
        tasks = study.tasks()
    except (StudyError, ValueError, OSError) as exc:
        return fail(str(exc))

    jobs = args.jobs or default_jobs()
    try:
        with progress_bar(len(tasks), f"study {args.which}") as progress:
            records = run_many(tasks, out=out / "records.jsonl", jobs=jobs, resume=not args.no_resume,
                               trace_dir=(out / "traces") if args.trace else None, progress=progress, episode_fn=fn)
    except CampaignError as exc:
        status = 2 if "already holds" in str(exc) else 1
        status = exc.exit_status or status  # a corrupt records.jsonl is bad input: 2 (issue 21)
        return fail(str(exc), status)

    meta = _study_meta(args, study, records, out, jobs, t0)
    write(out, records, meta)
    _print_table(table(summarize(records, meta)), records, meta, jobs, out)
    return _safety_status(records)


def _bad_argument(args: argparse.Namespace) -> str | None:
    """The message for the first invalid number (checked before anything runs), else None."""
    for flag, value, lowest in (("--runs", args.runs, 1), ("--jobs", args.jobs, 1), ("--seed", args.seed, 0)):
        if value is not None and value < lowest:  # --jobs None = all CPUs
            return f"{flag} must be >= {lowest}, got {value}"
    return None


def _study_and_steps(args: argparse.Namespace):
    """The study of ``args.which`` and its steps ``(episode_fn, write_report, summarize, table_md)``."""
    if args.which == "regions":
        from synsimplex.experiments.fault_regions import regions_table_md, run_region_task, summarize_regions, write_regions_report

        study = _regions_study(args, args.runs, args.seed)
        return study, (run_region_task, write_regions_report, summarize_regions, regions_table_md)
    from synsimplex.experiments.dynamic import (
        DynamicStudy,
        dynamic_table_md,
        run_dynamic_task,
        summarize_dynamic,
        write_dynamic_report,
    )

    study = DynamicStudy(runs=args.runs, seed=args.seed, architectures=_csv(args.architectures))
    return study, (run_dynamic_task, write_dynamic_report, summarize_dynamic, dynamic_table_md)


def _study_meta(args: argparse.Namespace, study, records: list[dict], out: Path, jobs: int, t0: float) -> dict:
    """The run facts of summary.json: the command that reproduces the study, counts, timing, code."""
    command = (f"synsimplex study {args.which} --runs {args.runs} --out {out} --seed {args.seed} --jobs {jobs}"
               f" --architectures {args.architectures}")
    if args.which == "regions":
        command += f" --experiments {args.experiments} --regions {args.regions} --kinds {args.kinds} --channels {args.channels}"
    meta = {
        "command": command,
        "runs": args.runs,
        "seed": args.seed,
        "episodes": len(records),
        "jobs": jobs,
        "wall_s": round(time.perf_counter() - t0, 1),
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "code": code_state(),
    }
    if args.which == "regions":
        meta["lane_fault_model"] = study.model.to_dict()
    return meta


def _print_table(table_text: str, records: list[dict], meta: dict, jobs: int, out: Path) -> None:
    """Print table.md (rendered) and the one-line run summary."""
    from rich.console import Console
    from rich.markdown import Markdown

    Console(width=160).print(Markdown(table_text))
    print(f"{len(records)} episodes in {meta['wall_s']:.1f} s with {jobs} worker(s) -> {out}/")


def _safety_status(records: list[dict]) -> int:
    """1 (and a SAFETY VIOLATION line) when an in-envelope episode collided under a safety layer, else 0."""
    unsafe = [r for r in records if r["architecture"] != "ml" and r.get("collided") in (True, "true", "True")
              and r.get("param_in_envelope") in (True, "true", "True")]
    if unsafe:
        print(f"SAFETY VIOLATION: {len(unsafe)} in-envelope collision(s) under a safety layer, e.g. {unsafe[0].get('command')}")
        return 1
    return 0
