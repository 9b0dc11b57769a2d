"""Falsification by search vs uniform sampling: episodes to the first counterexample (issue 20).

    python benchmarks/bench_search.py [--spec examples/campaigns/search_decoy_ss.yaml] [--mutate NAME]
                                      [--methods random,cma,tpe,lhs] [--seeds 0,1,2,3,4] [--budget 300] [--jobs 1]

For every method and spec seed, runs ``synsimplex campaign SPEC --search METHOD`` (experiments/search
``run_search``) until the batch that finds the first in-envelope collision under a safety-backed
architecture (or the budget), and prints the episode at which it came, per seed, the median over
the seeds and the ratio of the ``random`` median (the campaign's own uniform draws) to each
method's. A seed without a counterexample within the budget counts as budget + 1 (a lower bound).
It also prints the episode of the first requirement violation (robustness < 0 in the envelope:
a collision, or an obstacle trusted to the ML layer on a depth error the brake does not absorb,
experiments/search/soundness.py), which can come before the first collision.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--spec", default=str(REPO / "examples" / "campaigns" / "search_decoy_ss.yaml"))
    ap.add_argument("--mutate", default=None)
    ap.add_argument("--methods", default="random,cma,tpe,lhs")
    ap.add_argument("--seeds", default="0,1,2,3,4")
    ap.add_argument("--budget", type=int, default=300)
    ap.add_argument("--batch", type=int, default=None)
    ap.add_argument("--jobs", type=int, default=1)
    args = ap.parse_args()
    os.environ.setdefault("MPLBACKEND", "Agg")

    from synsimplex.experiments.campaign import load_campaign_spec
    from synsimplex.experiments.search import SearchSettings, run_search
    from synsimplex.experiments.search.driver import envelope_exempt
    from synsimplex.experiments.search.robustness import episode_objective
    from synsimplex.experiments.search.summary import first_counterexample

    base = load_campaign_spec(args.spec, mutation=args.mutate)
    seeds = [int(s) for s in args.seeds.split(",")]
    rows: dict[str, list[int]] = {}
    violations: dict[str, list[int]] = {}
    t_all = time.perf_counter()
    for method in args.methods.split(","):
        firsts, firsts_v = [], []
        for seed in seeds:
            spec = base.model_copy(update={"seed": seed})
            settings = SearchSettings(method, args.budget, args.batch, stop_at_counterexample=True)
            with tempfile.TemporaryDirectory(prefix="bench-search-") as out:
                t0 = time.perf_counter()
                result = run_search(spec, settings, out, jobs=args.jobs)
                exempt = envelope_exempt(spec)
                first = first_counterexample(result.records, exempt)
                first_v = next((n for n, r in enumerate(result.records, 1)
                                if r.get("architecture") != "ml" and episode_objective(r, exempt) < 0.0), None)
            firsts.append(first if first is not None else args.budget + 1)
            firsts_v.append(first_v if first_v is not None else args.budget + 1)
            print(f"  {method} seed {seed}: first counterexample at episode {first or f'> {args.budget}'}, first "
                  f"violation at {first_v or f'> {args.budget}'} ({len(result.records)} run, "
                  f"{time.perf_counter() - t0:.0f} s)", flush=True)
        rows[method] = firsts
        violations[method] = firsts_v
    name = Path(args.spec).name + (f" --mutate {args.mutate}" if args.mutate else "")
    print(f"\nbench_search: {name}, budget {args.budget}, seeds {seeds}, {time.perf_counter() - t_all:.0f} s")
    for what, table in (("collision", rows), ("requirement violation (robustness < 0)", violations)):
        ref = statistics.median(table["random"]) if "random" in table else None
        print(f"| method | episodes to first {what} (per seed) | median | random median / median |")
        print("|:--|:--|--:|--:|")
        for method, firsts in table.items():
            med = statistics.median(firsts)
            shown = ", ".join(str(f) if f <= args.budget else f"> {args.budget}" for f in firsts)
            print(f"| {method} | {shown} | {med:g} | {ref / med:.2f} |" if ref else f"| {method} | {shown} | {med:g} | — |")
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
