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

``--outcomes FILE`` compares what every call decided (:func:`_outcome`: the branch, the action, the
level, the guardrails, every Ver verdict with its reason, the faults; floats by their repr, so bit
for bit) with FILE, or writes FILE where it does not exist: run it first with ``PYTHONPATH`` on the
base tree, then on the changed one (this script from either tree). The first replay is checked
against the recorded run as well. Exit status 1 where an outcome differs.
"""

from __future__ import annotations

import argparse
import hashlib
import json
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


def _outcome(verdict) -> str:
    """A digest of what one ``_decide`` call decided (the Verdict's decision, level, guardrails,
    S2M flag; the Decision's branch, action, verdicts, faults, reason): sha1 of their reprs."""
    d = verdict.decision
    g = verdict.guardrails
    a = d.action
    parts = (d.branch, repr(getattr(a, "control", a)), repr(getattr(a, "plan", None)), repr(getattr(a, "meta", None)),
             verdict.level, verdict.s2m, d.reason, d.faults,
             [(v.subject, v.ok, v.violated, v.error) for v in d.verdicts],
             None if g is None else (g.keep_out, g.speed_cap_mps, g.reason),
             None if d.constraints_sent is None else d.constraints_sent.keep_out,
             repr(getattr(d.recomputed, "plan", None)))
    return hashlib.sha1(repr(parts).encode()).hexdigest()


def _compare_outcomes(path: str, recorded: list[str], replayed: list[str]) -> int:
    """Write or compare the outcome digests (``--outcomes``); 1 where one differs."""
    status = 0
    if replayed != recorded:
        bad = sum(a != b for a, b in zip(recorded, replayed)) + abs(len(recorded) - len(replayed))
        print(f"  outcomes: the replay differs from the recorded run in {bad} of {len(recorded)} calls")
        status = 1
    out = Path(path)
    if not out.exists():
        out.write_text(json.dumps(recorded))
        print(f"  outcomes: {len(recorded)} written to {out}")
        return status
    base = json.loads(out.read_text())
    same = sum(a == b for a, b in zip(base, recorded))
    print(f"  outcomes: {same} of {len(base)} calls as in {out} ({len(recorded)} calls here)"
          + ("" if same == len(base) == len(recorded) else "  ** DIFFERENT **"))
    return status if same == len(base) == len(recorded) else 1


def replay_parser(doc: str) -> argparse.ArgumentParser:
    """The options of a stage replay benchmark (this one, bench_assess.py): the spec, its draws,
    the warm-up draws, the replays and a cProfile of one replay."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--spec", default=str(REPO / "examples" / "campaigns" / "in_envelope_ss.yaml"))
    ap.add_argument("--draws", type=int, default=6)
    ap.add_argument("--warm", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--cprofile", type=int, default=0, metavar="N", help="then one replay under cProfile: top N by own time")
    return ap


def main() -> int:
    ap = replay_parser(__doc__)
    ap.add_argument("--outcomes", metavar="FILE", help="compare every call's outcome with FILE (written if absent)")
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
    recorded: list[str] = []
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
        recorded.append(_outcome(out))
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

    def replay_decides(s2m=None, outcomes=None):
        for layer, assessment, proposal, has_rc, answers, snap, was_s2m in decides:
            if s2m is not None and was_s2m != s2m:
                continue
            _restore(layer, snap)
            it = iter(answers)
            out = layer._decide(assessment, proposal, (lambda _g, it=it: next(it)) if has_rc else None)
            if outcomes is not None:
                outcomes.append(_outcome(out))

    def replay_checks():
        for layer, proposal, ego, obstacles, prefilter, snap in checks:
            _restore(layer, snap)
            layer._plan_clear_each(proposal, ego, obstacles, prefilter)

    def restore_only():
        for rec in decides:
            _restore(rec[0], rec[5])
        for rec in checks:
            _restore(rec[0], rec[-1])

    status = 0
    if args.outcomes:
        replayed: list[str] = []
        replay_decides(outcomes=replayed)
        status = _compare_outcomes(args.outcomes, recorded, replayed)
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
    return status


if __name__ == "__main__":
    sys.exit(main())
