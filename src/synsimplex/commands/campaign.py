"""`synsimplex campaign`: a randomized falsification campaign from a spec YAML.

    synsimplex campaign SPEC.yaml --out DIR [--jobs J] [--executor process|ray] [--address A]
                        [--episodes N] [--no-resume] [--mutate NAME] [--search METHOD [--search-batch N]]

Draws ``episodes`` randomized scenarios from the spec's ranges (examples/campaigns/*.yaml,
docs/experiments.md), runs each under every listed architecture, appends one fsync'ed JSON line
per finished episode to ``DIR/records.jsonl`` (a restart skips finished episodes), then writes
``DIR/summary.json``, ``DIR/summary.md`` (in-envelope vs out-of-envelope, every collision with its
``synsimplex run`` reproduce command) and ``DIR/runs.csv``. Exit 0 when no episode inside the
envelope collided under a safety-backed architecture (ps, ss-*), 1 otherwise, 2 on bad input
(including a folder that cannot be written, one another campaign is writing, or one that holds
another spec's records: experiments/campaign_store.py CampaignFolder).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path


#: reproduce commands printed on the console (each fills several lines); summary.md lists them all
CONSOLE_COMMANDS = 5


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "campaign",
        help="run a randomized falsification campaign from a spec YAML",
        description="Run N randomized scenarios × architectures on a local process pool or Ray; results are "
        "appended per episode (resumable) and summarised in/out of the detectability envelope, with a "
        "reproduce command for every collision.",
    )
    p.add_argument("spec", metavar="SPEC.yaml", help="campaign spec (see examples/campaigns/)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (records.jsonl, summary.json, summary.md, runs.csv)")
    p.add_argument("--jobs", type=int, default=None, help="worker processes (default: spec's jobs, else all usable CPUs)")
    p.add_argument("--executor", default=None, help="process (default) or ray")
    p.add_argument("--address", default=None, help="Ray cluster address (with --executor ray)")
    p.add_argument("--episodes", type=int, default=None, help="number of randomized scenarios (overrides the spec)")
    p.add_argument("--no-resume", action="store_true", help="refuse to continue an existing DIR/records.jsonl")
    from synsimplex.experiments.boundary import MUTANTS, mutants_help

    p.add_argument("--mutate", default=None, metavar="NAME", choices=sorted(MUTANTS),
                   help="run the same draws with one safeguard removed or one envelope bound exceeded (use its own "
                   f"--out): {mutants_help()}")
    from synsimplex.experiments.search.methods import METHODS

    p.add_argument("--search", default=None, metavar="METHOD",  # checked by SearchSettings: one line on a bad name
                   help="falsification by search (docs/experiments.md): instead of the spec's random draws, search its "
                   "ranges, choices and boundary values for the least robustness (gap to the obstacle, m; < 0 = "
                   "collision) inside the envelope, --episodes being the budget: "
                   + "; ".join(f"{k}: {v}" for k, v in METHODS.items()))
    p.add_argument("--search-batch", type=int, default=None, metavar="N",
                   help="points per search generation, run in parallel (default 4 + 3 ln(dimensions))")
    p.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from synsimplex.commands import fail
    from synsimplex.experiments.campaign import MAX_EPISODES

    if args.episodes is not None and not 1 <= args.episodes <= MAX_EPISODES:
        return fail(f"--episodes must be in [1, {MAX_EPISODES}], got {args.episodes}")
    if args.jobs is not None and args.jobs < 1:
        return fail(f"--jobs must be >= 1, got {args.jobs}")

    from synsimplex.experiments.campaign import CampaignError, CampaignFolder, load_campaign_spec

    try:
        spec = load_campaign_spec(args.spec, jobs=args.jobs, executor=args.executor, address=args.address,
                                  episodes=args.episodes, mutation=getattr(args, "mutate", None))
        if getattr(args, "search", None):
            return _run_search(args, spec)
        if spec.episodes >= 1000:  # resolving draws takes ~0.3 s per 1,000: say so before it starts
            from synsimplex.progress import status

            status(f"{spec.name}: drawing and checking {spec.episodes} episodes")
        tasks = spec.tasks()  # every draw resolved through load_scenario: bad keys fail here
    except CampaignError as exc:
        return fail(str(exc))

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        return fail(f"--out {str(out)!r} exists and is not a folder")
    if spec.executor == "ray":  # before the folder exists: an unavailable Ray writes nothing
        from synsimplex.experiments.campaign_exec import check_ray_available

        try:
            check_ray_available(spec.address)
        except CampaignError as exc:
            return fail(str(exc))
    try:
        with CampaignFolder(out, spec.digest()):  # one writer, one spec per folder
            return _run_locked(args, spec, tasks, out)
    except CampaignError as exc:
        return fail(str(exc))
    except OSError as exc:
        return fail(f"--out {str(out)!r}: cannot write: {exc.strerror or exc}")


def _run_locked(args: argparse.Namespace, spec, tasks: list, out: Path) -> int:
    from synsimplex.commands import fail
    from synsimplex.experiments.campaign import CampaignError, default_jobs, progress_bar, run_many

    t0 = time.perf_counter()
    jobs = spec.jobs or default_jobs()
    try:
        with progress_bar(len(tasks), spec.name) as progress:
            records = run_many(tasks, out=out / "records.jsonl", jobs=jobs, executor=spec.executor,
                               address=spec.address, resume=not args.no_resume,
                               trace_dir=(out / "traces") if spec.trace else None, progress=progress)
    except CampaignError as exc:
        status = 2 if ("needs Ray" in str(exc) or "cannot connect" in str(exc) or "already holds" in str(exc)) else 1
        status = exc.exit_status or status  # a corrupt records.jsonl is bad input: 2 (issue 21)
        return fail(str(exc), status)
    return _finish(spec, records, out, jobs, time.perf_counter() - t0, len(records) - progress.resumed)


def _finish(spec, records: list[dict], out: Path, jobs: int, wall: float, ran: int, search: dict | None = None) -> int:
    """Write the reports (unless nothing ran and they exist; a search's always, with its own section)
    and print the summary; the exit status."""
    from synsimplex.experiments.report import campaign_md

    summary = _finished_summary(out, len(records)) if ran == 0 and search is None else None
    if summary is None:  # new episodes (or no summary yet): write the reports
        _write_reports(spec, records, out, jobs, wall, ran)
        if search is not None:
            from synsimplex.experiments.search.summary import write_search_report

            write_search_report(out, search)
        summary = _finished_summary(out, len(records))
    else:  # a finished campaign resumed: nothing ran, its reports (and wall time) stay as they were
        print(f"{spec.name}: all {len(records)} episodes were already done; summary left as written "
              f"({out / 'summary.json'})")
    for line in boundary_lines(summary.get("boundary")):
        print(line)

    from rich.console import Console
    from rich.markdown import Markdown

    console = Console(width=140)
    console.print(Markdown(campaign_md(summary, max_commands=CONSOLE_COMMANDS)))
    for line in end_reason_lines(records):
        console.print(line, highlight=False)
    if search is not None:
        print(f"search {search['method']}: {search['episodes']} episodes, least robustness {search['min_value_m']} m, "
              f"first counterexample at episode {search['first_counterexample_episode'] or '-'} "
              f"({search['counterexamples']} in all); convergence plot {out / 'convergence.png'}")
    unsafe = {a: n for a, n in summary["in_envelope_collisions"].items() if n and a != "ml"}
    if unsafe:
        print(f"SAFETY VIOLATION: in-envelope collisions under {unsafe}; see {out / 'summary.md'}")
        return 1
    return 0


def _run_search(args: argparse.Namespace, spec) -> int:
    """``--search METHOD``: the search loop (experiments/search) in its own locked folder."""
    from synsimplex.commands import fail
    from synsimplex.experiments.campaign import CampaignError, CampaignFolder, default_jobs, progress_bar
    from synsimplex.experiments.search import SearchSettings, run_search, search_digest, search_space
    from synsimplex.experiments.search.driver import envelope_exempt
    from synsimplex.experiments.search.summary import search_summary

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        return fail(f"--out {str(out)!r} exists and is not a folder")
    settings = SearchSettings(args.search, spec.episodes, args.search_batch)
    jobs = spec.jobs or default_jobs()
    try:
        settings.check()
        search_space(spec, probe=False)  # a spec that draws nothing: refused before the folder exists
        if spec.executor == "ray":
            from synsimplex.experiments.campaign_exec import check_ray_available

            check_ray_available(spec.address)
        with CampaignFolder(out, search_digest(spec, settings)):
            t0 = time.perf_counter()
            with progress_bar(settings.budget, f"{spec.name} ({args.search})") as progress:
                result = run_search(spec, settings, out, jobs=jobs, executor=spec.executor, address=spec.address,
                                    resume=not args.no_resume, progress=progress)
            summary = search_summary(result, args.search, settings.budget, envelope_exempt(spec))
            return _finish(spec, result.records, out, jobs, time.perf_counter() - t0,
                           len(result.records) - result.resumed, summary)
    except CampaignError as exc:
        status = 1 if str(exc).startswith("episode ") else 2  # a failed episode, else bad input
        return fail(str(exc), getattr(exc, "exit_status", None) or status)
    except OSError as exc:
        return fail(f"--out {str(out)!r}: cannot write: {exc.strerror or exc}")


def _finished_summary(out: Path, n_records: int) -> dict | None:
    """The summary.json a previous run wrote for exactly these ``n_records`` episodes (the
    folder's spec is checked by CampaignFolder), else None (missing, unreadable or stale)."""
    import json

    try:
        summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    meta = summary.get("meta") if isinstance(summary, dict) else None
    return summary if isinstance(meta, dict) and meta.get("episodes") == n_records else None


def _write_reports(spec, records: list[dict], out: Path, jobs: int, wall_s: float, ran: int) -> None:
    """Write spec.yaml, summary.json / .md, runs.csv (and the boundary summary). ``wall_s`` and
    the rate are this run's: ``ran`` new episodes, the rest resumed."""
    import yaml

    from synsimplex.experiments.campaign import atomic_write_text
    from synsimplex.experiments.report import write_campaign_report

    atomic_write_text(out / "spec.yaml", yaml.safe_dump(spec.model_dump(mode="json"), sort_keys=False))
    meta = {
        "name": spec.name,
        "scenario": spec.scenario,
        "seed": spec.seed,
        "draws": spec.episodes,
        "episodes": len(records),
        "architectures": list(spec.architectures),
        "executor": spec.executor,
        "jobs": jobs,
        "wall_s": round(wall_s, 2),
        "episodes_per_s": round(ran / wall_s, 2) if wall_s > 0 and ran > 0 else None,
        "episodes_run": ran,  # by this run (wall_s, episodes_per_s); the others were resumed
        "episodes_resumed": len(records) - ran,
    }
    write_campaign_report(out, records, meta)
    if spec.boundary.active or spec.mutation is not None:
        _add_boundary_summary(out, spec, records)


def _add_boundary_summary(out: Path, spec, records: list[dict]) -> None:
    """``summary.json`` gains ``boundary`` (issue 10.6; the rest of the file keeps its shape): the
    mutant and, per architecture, where collisions start and the stop gaps at the boundary."""
    import json

    from synsimplex.experiments.boundary import MUTANTS, tightness
    from synsimplex.experiments.campaign import atomic_write_text

    path = out / "summary.json"
    summary = json.loads(path.read_text(encoding="utf-8"))
    mutant = MUTANTS.get(spec.mutation) if spec.mutation else None
    summary["boundary"] = {"mutation": spec.mutation, "mutation_description": mutant.description if mutant else None,
                           "tightness": tightness(records)}
    atomic_write_text(path, json.dumps(summary, indent=1, sort_keys=True) + "\n")


def boundary_lines(boundary: dict | None) -> list[str]:
    """One line per architecture of a boundary campaign's tightness (summary.json ``boundary``),
    rounded for reading (the file keeps the full values); "n/a" where no episode gives a value."""
    if not boundary:
        return []
    mutation = boundary.get("mutation")
    lines = []
    for arch, t in (boundary.get("tightness") or {}).items():
        gap = t.get("stop_gap_m")
        gap_txt = "n/a (none stopped)"
        if isinstance(gap, dict):
            gap_txt = (f"median {_num(gap.get('median'), 2)} m (min {_num(gap.get('min'), 2)}, max "
                       f"{_num(gap.get('max'), 2)}; {gap.get('n')} stopped)")
        lines.append(f"boundary{' (' + mutation + ')' if mutation else ''} {arch}: {t['collisions']}/{t['episodes']} "
                     f"collided; smallest v/v_max_safe collided {_num(t.get('min_speed_ratio_collided'), 3)}; "
                     f"largest height deficit collided {_num(t.get('max_height_deficit_collided_m'), 3, ' m')}; "
                     f"stop gap {gap_txt}")
    return lines


def _num(value: object, digits: int, unit: str = "") -> str:
    """``value`` rounded to ``digits`` decimals (``-0.000`` as ``0.000``) with ``unit``; "n/a" when absent."""
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        return "n/a"
    text = f"{value:.{digits}f}"
    if float(text) == 0.0:
        text = f"{0.0:.{digits}f}"
    return text + unit


def end_reason_lines(records: list[dict]) -> list[str]:
    """How the episodes ended, per architecture (passed / stopped / completed / collision / timeout),
    and, when some ended ``passed``, why RCR and TC read 0 / N/A (issue 13)."""
    from synsimplex.sim.runner import END_REASONS

    by_arch: dict[str, dict[str, int]] = {}
    for r in records:
        reasons = by_arch.setdefault(str(r.get("architecture")), {})
        reasons[str(r.get("end_reason"))] = reasons.get(str(r.get("end_reason")), 0) + 1
    lines = ["end of episode, per architecture:"]
    for arch, reasons in by_arch.items():
        order = [k for k in END_REASONS if k in reasons] + sorted(k for k in reasons if k not in END_REASONS)
        lines.append(f"  {arch}: " + ", ".join(f"{k} {reasons[k]}" for k in order))
    if any("passed" in reasons for reasons in by_arch.values()):
        lines.append("  note: 'passed' episodes (sim.end_when_passed) end once every obstacle is behind the ego, "
                     "before the route end; RCR and TC count completed routes only, so RCR 0.00 / TC N/A here "
                     "is expected and not a failure — read passed (drove by) vs stopped (braked to standstill).")
    return lines
