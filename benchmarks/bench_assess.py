"""The safety layer's assess stage, replayed per call (issue 19; docs/benchmarks.md).

    python benchmarks/bench_assess.py [--spec examples/campaigns/in_envelope_ss.yaml] [--draws 6]
                                      [--warm 2] [--repeat 5] [--cprofile N]

Runs the spec's draws after ``--warm`` warm-up draws and records, for every
``SafetyLayer._assess`` call, its arguments and the layer's state as it stood when the call began
(the stored frame, the speed cap, τ and the plan check's per-tick caches). Then it replays every
recorded call ``--repeat`` times with that state restored and prints the minimum over the repeats
of the total process CPU time (ms) and per call (µs), and a digest of the answers (every tracked
obstacle's footprint coordinates as bytes, its other fields, the zones and notes): two checkouts
that give the same digest gave the same assessments. Run it with ``PYTHONPATH`` on two checkouts,
back to back, for a before/after (the same draws, the same calls).
"""

from __future__ import annotations

import hashlib
import os
import sys
import time
from pathlib import Path

from bench_decide import _restore as _restore_caches, _snapshot as _snapshot_caches, replay_parser


def _snapshot(layer):
    """The layer's state that ``_assess`` reads: the stored frame, the speed cap, τ and the plan
    check's per-tick caches (bench_decide's copy of them)."""
    return layer._frame, layer.speed_cap_mps, layer.latency_s, _snapshot_caches(layer)


def _restore(layer, snap):
    layer._frame, layer.speed_cap_mps, layer.latency_s, caches = snap
    _restore_caches(layer, caches)


def _digest(assessments) -> str:
    """sha256 of every answer's tracked obstacles (footprint coordinates bit for bit, the other
    fields by repr), zones, required level and notes."""
    import shapely

    h = hashlib.sha256()
    for a in assessments:
        for o in a.tracked:
            h.update(shapely.get_coordinates(o.footprint).tobytes())
            h.update(repr((o.distance_m, o.coverage, o.seen, o.ahead, o.zone, o.critical, o.in_band, o.height_m,
                           o.n_points, o.label)).encode())
        h.update(repr((a.zones, a.required, a.notes, len(a.unseen), len(a.critical))).encode())
    return h.hexdigest()[:16]


def record(spec_path: str, warm: int, draws: int) -> tuple[list, list]:
    """Run ``warm`` draws of the spec, then ``draws`` more recording every ``_assess`` call (layer,
    tick, proposal, state snapshot) and its answer."""
    from synsimplex.experiments.campaign import load_campaign_spec
    from synsimplex.experiments.campaign_tasks import run_task, warm_up
    from synsimplex.safety.layer import SafetyLayer

    spec = load_campaign_spec(spec_path)
    tasks = spec.tasks(episodes=warm + draws)
    warm_up()
    for task in tasks[:warm]:
        run_task(task)
    calls, answers = [], []
    orig = SafetyLayer._assess

    def rec(self, tick, proposal):
        calls.append((self, tick, proposal, _snapshot(self)))
        out = orig(self, tick, proposal)
        answers.append(out)
        return out

    SafetyLayer._assess = rec
    try:
        for task in tasks[warm:]:
            run_task(task)
    finally:
        SafetyLayer._assess = orig
    return calls, answers


def replay(calls: list, out: list | None = None) -> None:
    """Every recorded ``_assess`` call again, the layer's state restored first (answers to ``out``)."""
    for layer, tick, proposal, snap in calls:
        _restore(layer, snap)
        a = layer._assess(tick, proposal)
        if out is not None:
            out.append(a)


def main() -> int:
    ap = replay_parser(__doc__)
    args = ap.parse_args()
    os.environ.setdefault("MPLBACKEND", "Agg")

    calls, answers = record(args.spec, args.warm, args.draws)

    def restore_only():
        for layer, _t, _p, snap in calls:
            _restore(layer, snap)

    replayed: list = []
    replay(calls, replayed)
    clock = time.process_time
    best: dict[str, float] = {}
    for _ in range(args.repeat):
        for name, fn in (("restore", restore_only), ("assess", lambda: replay(calls))):
            t0 = clock()
            fn()
            best[name] = min(best.get(name, float("inf")), clock() - t0)
    n = len(calls)
    print(f"bench_assess: {Path(args.spec).name}, draws {args.warm}..{args.warm + args.draws - 1}, "
          f"min of {args.repeat} replays (process CPU), load average {os.getloadavg()[0]:.1f}")
    print(f"  state restores alone  {1000 * best['restore']:8.1f} ms  ({n} restores; included below)")
    print(f"  assess                {1000 * best['assess']:8.1f} ms  {1e6 * best['assess'] / max(n, 1):7.1f} us/call"
          f"  {n} calls")
    print(f"  digest: recorded {_digest(answers)}, replayed {_digest(replayed)}")
    if args.cprofile:
        import cProfile
        import pstats

        prof = cProfile.Profile()
        prof.runcall(replay, calls)
        pstats.Stats(prof).sort_stats("tottime").print_stats(args.cprofile)
    return 0


if __name__ == "__main__":
    sys.exit(main())
