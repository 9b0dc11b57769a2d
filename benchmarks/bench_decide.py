"""The safety layer's decide stage and its plan checks, replayed per call (issue 19; docs/benchmarks.md).

    python benchmarks/bench_decide.py [--spec examples/campaigns/in_envelope_ss.yaml] [--draws 6]
                                      [--warm 2] [--repeat 5]

Runs the spec's draws after ``--warm`` warm-up draws and records, for every ``SafetyLayer._decide``
call, its arguments and the layer's per-tick caches as they stood when it began (what assess left in
them), and for every ``_plan_clear_each`` call made by assess (the covered check, the promotion) the
same; the ML layer's ``recompute`` answers are recorded and replayed. Then it replays every recorded
call ``--repeat`` times with the caches restored as recorded and prints the minimum over the repeats
of the total process CPU time (ms) and per call (µs): decide, and assess's plan checks. Run it with
``PYTHONPATH`` on two checkouts, back to back, for a before/after (the same draws, the same calls).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _snapshot(layer):
    """A copy of the layer's per-tick caches (the verdict dicts inside the clear cache copied too)."""
    clear = {k: (e[0], e[1], dict(e[2])) for k, e in layer._clear_cache.items()}
    return dict(layer._keep_out_cache), clear, dict(layer._ver_geoms)


def _restore(layer, snap):
    ko, clear, geoms = snap
    layer._keep_out_cache = dict(ko)
    layer._clear_cache = {k: (e[0], e[1], dict(e[2])) for k, e in clear.items()}
    layer._ver_geoms = dict(geoms)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--spec", default=str(REPO / "examples" / "campaigns" / "in_envelope_ss.yaml"))
    ap.add_argument("--draws", type=int, default=6)
    ap.add_argument("--warm", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--cprofile", type=int, default=0, metavar="N", help="then one replay under cProfile: top N by own time")
    args = ap.parse_args()
    os.environ.setdefault("MPLBACKEND", "Agg")

    from synsimplex.experiments.campaign import load_campaign_spec
    from synsimplex.experiments.campaign_tasks import run_task, warm_up
    from synsimplex.safety.layer import SafetyLayer

    spec = load_campaign_spec(args.spec)
    tasks = spec.tasks(episodes=args.warm + args.draws)
    warm_up()
    for task in tasks[:args.warm]:
        run_task(task)

    decides, checks = [], []
    orig_decide, orig_each, orig_s2m = SafetyLayer._decide, SafetyLayer._plan_clear_each, SafetyLayer._s2m
    inside = [False]
    s2m_calls = [0]

    def rec_s2m(self, *a):
        s2m_calls[0] += 1
        return orig_s2m(self, *a)

    def rec_decide(self, assessment, proposal, recompute):
        answers = []

        def rc(g):
            answers.append(None if recompute is None else recompute(g))
            return answers[-1]

        snap = _snapshot(self)
        before = s2m_calls[0]
        inside[0] = True
        try:
            out = orig_decide(self, assessment, proposal, None if recompute is None else rc)
        finally:
            inside[0] = False
        decides.append((self, assessment, proposal, recompute is not None, answers, snap, s2m_calls[0] > before))
        return out

    def rec_each(self, proposal, ego, obstacles, prefilter=True):
        if not inside[0]:
            checks.append((self, proposal, ego, list(obstacles), prefilter, _snapshot(self)))
        return orig_each(self, proposal, ego, obstacles, prefilter)

    SafetyLayer._decide, SafetyLayer._plan_clear_each, SafetyLayer._s2m = rec_decide, rec_each, rec_s2m
    try:
        for task in tasks[args.warm:]:
            run_task(task)
    finally:
        SafetyLayer._decide, SafetyLayer._plan_clear_each, SafetyLayer._s2m = orig_decide, orig_each, orig_s2m

    def replay_decides(s2m=None):
        for layer, assessment, proposal, has_rc, answers, snap, was_s2m in decides:
            if s2m is not None and was_s2m != s2m:
                continue
            _restore(layer, snap)
            it = iter(answers)
            layer._decide(assessment, proposal, (lambda _g, it=it: next(it)) if has_rc else None)

    def replay_checks():
        for layer, proposal, ego, obstacles, prefilter, snap in checks:
            _restore(layer, snap)
            layer._plan_clear_each(proposal, ego, obstacles, prefilter)

    def restore_only():
        for rec in decides:
            _restore(rec[0], rec[5])
        for rec in checks:
            _restore(rec[0], rec[-1])

    clock = time.process_time
    best: dict[str, float] = {}
    for _ in range(args.repeat):
        for name, fn in (("restore", restore_only), ("decide", replay_decides), ("checks", replay_checks),
                         ("s2m", lambda: replay_decides(True)), ("ps", lambda: replay_decides(False))):
            t0 = clock()
            fn()
            best[name] = min(best.get(name, float("inf")), clock() - t0)
    n_d, n_c = len(decides), len(checks)
    print(f"bench_decide: {Path(args.spec).name}, draws {args.warm}..{args.warm + args.draws - 1}, "
          f"min of {args.repeat} replays (process CPU), load average {os.getloadavg()[0]:.1f}")
    print(f"  cache restores alone  {1000 * best['restore']:8.1f} ms  ({n_d + n_c} restores; included below)")
    print(f"  decide                {1000 * best['decide']:8.1f} ms  {1e6 * best['decide'] / max(n_d, 1):7.1f} us/call"
          f"  {n_d} calls")
    n_s = sum(rec[-1] for rec in decides)
    print(f"    of which with S2M   {1000 * best['s2m']:8.1f} ms  {1e6 * best['s2m'] / max(n_s, 1):7.1f} us/call"
          f"  {n_s} calls")
    print(f"    without S2M         {1000 * best['ps']:8.1f} ms  {1e6 * best['ps'] / max(n_d - n_s, 1):7.1f} us/call"
          f"  {n_d - n_s} calls")
    print(f"  assess's plan checks  {1000 * best['checks']:8.1f} ms  {1e6 * best['checks'] / max(n_c, 1):7.1f} us/call"
          f"  {n_c} calls")
    if args.cprofile:
        import cProfile
        import pstats

        prof = cProfile.Profile()
        prof.runcall(replay_decides)
        pstats.Stats(prof).sort_stats("tottime").print_stats(args.cprofile)
    return 0


if __name__ == "__main__":
    sys.exit(main())
