"""Where a campaign episode spends its CPU (issue 19's fourth pass): serial, in one process.

    python benchmarks/profile_campaign.py [--spec examples/campaigns/in_envelope_ss.yaml] [--draws 20]
                                          [--warm 3] [--stages] [--by-kind] [--cprofile 40] [--cpu-split]

Runs the spec's first ``--warm`` draws (numba's cache, the layer and v_max_safe caches: what a
campaign worker has after its first episode), then the next ``--draws`` draws exactly as a campaign
worker does (``run_task``: load the scenario, run the episode, stamp the record), and prints per
episode: process CPU time, control ticks, CPU per tick and the runner's own split
(``EpisodeResult.timing_s``: lidar = the ray cast, world, mission = the ML layer incl. the replay
fault's nominal run, safety = ``SafetyLayer.step`` incl. detection). ``--stages`` adds the safety
layer's stage breakdown (bench_episode.py's timers, on a second run of each episode; the own-logic
line from the first, where only the step and the detector are timed); ``--by-kind`` adds the own
logic per tick by kind of tick (``tick_kinds.py``, a further run of each episode); ``--cprofile N`` adds the N functions with the
most own time under cProfile (which roughly doubles the cost of Python-heavy code: compare rows
with each other, not with the unprofiled figures); ``--cpu-split`` times the runner's split in
process CPU time instead of wall time (on a loaded machine the wall split is mostly waiting). Run
it with ``PYTHONPATH`` on two checkouts for a before/after; on a shared machine take ratios of
runs made back to back.
"""

from __future__ import annotations

import argparse
import collections
import cProfile
import os
import pstats
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--spec", default=str(REPO / "examples" / "campaigns" / "in_envelope_ss.yaml"))
    ap.add_argument("--draws", type=int, default=20)
    ap.add_argument("--warm", type=int, default=3)
    ap.add_argument("--stages", action="store_true", help="the safety layer's stage breakdown")
    ap.add_argument("--by-kind", action="store_true", help="own logic per tick by kind of tick (tick_kinds.py)")
    ap.add_argument("--cprofile", type=int, default=0, metavar="N", help="top N functions by own time")
    # (issue 19, sixth pass) the runner's clock made the process CPU clock: on a loaded machine a wall split is mostly waiting
    ap.add_argument("--cpu-split", action="store_true", help="the runner's split in process CPU time, not wall time")
    args = ap.parse_args()
    os.environ.setdefault("MPLBACKEND", "Agg")

    from synsimplex.experiments.campaign import load_campaign_spec
    from synsimplex.experiments.campaign_tasks import run_task, warm_up
    from synsimplex.sim.runner import run_episode
    from synsimplex.sim.scenarios import load_scenario

    if args.cpu_split:
        import types

        from synsimplex.sim import runner

        runner.time = types.SimpleNamespace(perf_counter=time.process_time)
    spec = load_campaign_spec(args.spec)
    tasks = spec.tasks(episodes=args.warm + args.draws)
    warm_up()
    for task in tasks[:args.warm]:
        run_task(task)
    measured = tasks[args.warm:]
    timer = headline = None
    if args.stages:
        from bench_episode import HEADLINE, StageTimer

        timer, headline = StageTimer(), StageTimer(HEADLINE)
    kinds = None
    if args.by_kind:
        from tick_kinds import TickKinds

        kinds = TickKinds()
    prof = cProfile.Profile() if args.cprofile else None
    parts: collections.Counter = collections.Counter()
    ticks = 0
    cpu = 0.0
    for task in measured:
        config = load_scenario(task.scenario, dict(task.overrides) if task.overrides else None)
        c0 = time.process_time()
        if prof is not None:
            prof.enable()
        if headline is not None:
            with headline.installed():
                result = run_episode(config, task.architecture, task.seed, trace=False)
        else:
            result = run_episode(config, task.architecture, task.seed, trace=False)
        if prof is not None:
            prof.disable()
        cpu += time.process_time() - c0
        if timer is not None:  # the same episode again, every stage timed (the breakdown)
            with timer.installed():
                run_episode(config, task.architecture, task.seed, trace=False)
        if kinds is not None:  # and again, each tick timed whole
            with kinds.installed():
                run_episode(config, task.architecture, task.seed, trace=False)
        ticks += sum(result.interventions[k] for k in ("none", "throttle_release", "brake"))
        parts.update(result.timing_s)
    n = len(measured)
    print(f"profile_campaign: {Path(args.spec).name}, draws {args.warm}..{args.warm + n - 1} after {args.warm} warm-up "
          f"draws, load average {os.getloadavg()[0]:.1f}")
    print(f"  CPU per episode {1000 * cpu / n:.1f} ms, {ticks / n:.0f} control ticks per episode, "
          f"{1000 * cpu / max(ticks, 1):.2f} ms per tick")
    print(f"  runner's split ({'CPU' if args.cpu_split else 'wall'} ms per episode): " + ", ".join(f"{k} {1000 * v / n:.1f}" for k, v in parts.items()
                                                                 if v > 0.0))
    if timer is not None:
        timer.report(timer.calls.get("<detect>", 0), ticks, headline)  # (frames: the detector's calls)
    if kinds is not None:
        kinds.report()
    if prof is not None:
        pstats.Stats(prof).sort_stats("tottime").print_stats(args.cprofile)
    return 0


if __name__ == "__main__":
    sys.exit(main())
