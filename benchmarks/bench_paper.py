"""Wall time of the whole paper run (`synsimplex paper`): target < 2 min on 2 cores.

    python benchmarks/bench_paper.py [--runs 10] [--s2m-runs 39] [--jobs 2] [--out DIR]

Prints episodes, wall time, episodes/s and the CPU time of the run (this process + workers).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--s2m-runs", type=int, default=39)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=None, help="results folder (default: a temporary folder)")
    args = ap.parse_args()
    os.environ.setdefault("MPLBACKEND", "Agg")
    from synsimplex.cli import main as cli

    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench-paper-"))
    t0 = time.perf_counter()
    status = cli(["paper", "--runs", str(args.runs), "--s2m-runs", str(args.s2m_runs), "--jobs", str(args.jobs),
                  "--out", str(out)])
    wall = time.perf_counter() - t0
    if status != 0:
        print(f"paper run failed with status {status}", file=sys.stderr)
        return status
    meta = json.loads((out / "summary.json").read_text())["meta"]
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime
    n = meta["episodes"]
    print(f"bench_paper: {n} episodes, --runs {args.runs} --s2m-runs {args.s2m_runs}, {args.jobs} workers, "
          f"{os.cpu_count()} CPUs")
    print(f"  wall time           {wall:8.1f} s   (target < 120 s on 2 cores: {'OK' if wall < 120 else 'MISSED'})")
    print(f"  episodes phase      {meta['episodes_wall_s']:8.1f} s   ({n / meta['episodes_wall_s']:.2f} episodes/s)")
    print(f"  CPU time            {cpu:8.1f} s   ({cpu / n:.2f} CPU-s per episode incl. start-up)")
    print(f"  load average        {os.getloadavg()[0]:8.2f}     (other work on the machine slows the figures)")
    print(f"  results             {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
