"""Campaign throughput: in-envelope SS episodes (issue 5: 10,000 in < 30 min).

    python benchmarks/bench_campaign.py [--episodes 200] [--jobs J] [--spec examples/campaigns/in_envelope_ss.yaml]
                                        [--full]

Runs the spec's first N draws through ``run_many`` on a local process pool and prints
episodes/s, per-core throughput, the projected wall time for 10,000 episodes on this machine and
the cores needed for 30 min; also the in-envelope collision count (must be 0 for ss).
``--full`` runs all 10,000. ``--engine-only`` replaces the simulator by a no-op episode to
measure the engine's own overhead per episode (task dispatch, pickling, fsync'ed append).
``--setup-only N`` times only the task list of N draws (validate + hash every draw, cold: the
first draws pay for v_max_safe and the detection ranges, cached by their inputs afterwards) and
then of N more draws (warm), and runs no episode; run it with ``PYTHONPATH`` on two checkouts
back to back for a before/after (docs/benchmarks.md).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def noop_episode(task, trace_dir):
    """A stand-in episode: measures the engine alone."""
    return {"experiment": task.experiment, "architecture": task.architecture, "seed": task.seed,
            "collided": False, "n_collisions": 0, "completed": True, "time_s": 10.0, "end_reason": "completed"}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--spec", default=str(REPO / "examples" / "campaigns" / "in_envelope_ss.yaml"))
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--full", action="store_true", help="run 10,000 draws")
    ap.add_argument("--out", default=None, help="results folder (default: temporary)")
    ap.add_argument("--engine-only", action="store_true", help="no-op episodes: the engine's overhead alone")
    ap.add_argument("--setup-only", type=int, default=None, metavar="N", help="time the task list of N draws only")
    args = ap.parse_args()
    os.environ.setdefault("MPLBACKEND", "Agg")
    if args.setup_only:
        return setup_only(args.spec, args.setup_only)

    from synsimplex.experiments.campaign import default_jobs, load_campaign_spec, run_many
    from synsimplex.experiments.report import campaign_summary

    n = 10_000 if args.full else args.episodes
    jobs = args.jobs or default_jobs()
    spec = load_campaign_spec(args.spec)
    tasks = spec.tasks(episodes=n)
    t0 = time.perf_counter()  # the task list of the full run (validate + hash every draw), warm
    spec.tasks(episodes=10_000)
    t_tasks = time.perf_counter() - t0
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench-campaign-"))
    t1 = time.perf_counter()
    first: list[float] = []
    records = run_many(tasks, out=out / "records.jsonl", jobs=jobs,
                       episode_fn=noop_episode if args.engine_only else None, warm=not args.engine_only,
                       progress=lambda d, total, r: first.append(time.perf_counter()) if d == 1 else None)
    wall = time.perf_counter() - t1
    startup = (first[0] - t1) if first else 0.0
    steady = wall - startup
    m = len(records)
    summary = campaign_summary(records, {})
    rate = m / wall
    steady_rate = (m - 1) / steady if steady > 0 and m > 1 else rate
    projected = 10_000 / steady_rate + startup + t_tasks
    cores_for_30min = math.ceil(10_000 / (steady_rate / jobs) / (1800 - startup))
    in_env = sum(g.get("in_envelope", {}).get("runs", 0) for g in summary["by_architecture"].values())
    if args.engine_only:
        print(f"bench_campaign --engine-only: {m} no-op episodes, {jobs} workers: {wall:.2f} s, "
              f"{steady_rate:.0f} episodes/s steady = {1000 / steady_rate:.2f} ms engine overhead per episode; "
              f"10,000 episodes add {10_000 / steady_rate:.0f} s; task list of 10,000 draws {t_tasks:.1f} s")
        return 0
    print(f"bench_campaign: {m} episodes of {Path(args.spec).name} ({spec.architectures}), {jobs} workers, "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}")
    print(f"  task list (validate + hash 10,000 draws) {t_tasks:4.1f} s")
    print(f"  pool start-up + warm-up (1st result)  {startup:7.1f} s")
    print(f"  wall time                             {wall:7.1f} s   {rate:.2f} episodes/s overall")
    print(f"  steady throughput                     {steady_rate:7.2f} episodes/s = {steady_rate / jobs:.2f} per core")
    print(f"  projection for 10,000 episodes        {projected / 60:7.1f} min on {jobs} workers "
          f"(target < 30 min: {'OK' if projected < 1800 else f'needs ~{cores_for_30min} cores'})")
    print(f"  in-envelope episodes                  {in_env:7d} of {m}")
    print(f"  in-envelope collisions                {summary['in_envelope_collisions']}")
    print(f"  results                               {out}")
    bad = {a: k for a, k in summary["in_envelope_collisions"].items() if k and a != "ml"}
    return 1 if bad else 0


def setup_only(spec_path: str, n: int) -> int:
    """Print the time to build the task list of n draws (cold) and of n other draws (the spec's seed + 1;
    warm caches)."""
    from synsimplex.experiments.campaign import load_campaign_spec

    spec = load_campaign_spec(spec_path)
    t0 = time.perf_counter()
    spec.tasks(episodes=n)
    cold = time.perf_counter() - t0
    t1 = time.perf_counter()
    warm = spec.model_copy(update={"seed": spec.seed + 1}).tasks(episodes=n)
    t_warm = time.perf_counter() - t1
    print(f"bench_campaign --setup-only: {Path(spec_path).name}, {n} draws cold {cold:.2f} s "
          f"({1000 * cold / n:.2f} ms/draw), {len(warm)} tasks of {n} other draws {t_warm:.2f} s "
          f"({1000 * t_warm / n:.2f} ms/draw; 10,000 draws ~ {10_000 * t_warm / n:.1f} s), "
          f"load average {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
