"""Closed-loop episode speed: simulated time / wall time (target >= 20x real time on one core).

    python benchmarks/bench_episode.py [--scenario exp2_near_lane] [--arch ss] [--rate 10] [--runs 3]
                                       [--threads 1] [--set key=value ...]

Runs ``run_episode`` (trace off, no rendering) after one warm-up episode (numba compilation, the
v_max_safe analysis and the nominal replay record are cached per process) and prints, per
architecture, the real-time factor and where the wall time goes (ray casting, world, ML layer,
safety layer). ``--threads`` sets numba's thread count (1 = the "one core" figure).
``x cpu`` is simulated time / the process's CPU time: on a machine shared with other jobs it is
the steadier estimate of the one-core figure (wall time then includes waiting for a core).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="exp2_near_lane")
    ap.add_argument("--arch", default="ml,ps,ss-m2s,ss-s2m,ss", help="comma-separated architectures")
    ap.add_argument("--rate", type=float, default=10.0, help="LiDAR frame rate, Hz (default 10)")
    ap.add_argument("--runs", type=int, default=3, help="timed episodes per architecture (seeds 0..runs-1)")
    ap.add_argument("--threads", type=int, default=1, help="numba threads (default 1: one core)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)

    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    import numba

    numba.set_num_threads(max(1, min(args.threads, numba.config.NUMBA_NUM_THREADS)))
    from synsimplex.sim.runner import run_episode
    from synsimplex.sim.scenarios import load_scenario

    overrides = {"preset": "default", "lidar.rate_hz": str(args.rate)}
    for item in args.overrides:
        key, _, value = item.partition("=")
        overrides[key] = value
    sc = load_scenario(args.scenario, overrides)
    print(f"scenario {sc.name}: sensor {sc.lidar.sensor} at {sc.rate_hz:g} Hz, dt {sc.sim.dt_s} s, "
          f"numba threads {numba.get_num_threads()}, v_max_safe {sc.v_max_safe_mps():.2f} m/s")
    print(f"{'arch':8s} {'sim s':>7s} {'wall s':>7s} {'x real':>7s} {'frames':>6s} {'ms/frame':>8s} "
          f"{'lidar':>6s} {'world':>6s} {'ML':>6s} {'safety':>6s} {'x cpu':>6s}  (shares of wall time)")
    for arch in args.arch.split(","):
        run_episode(sc, arch, 0, trace=False)  # warm-up: JIT, caches
        sims, walls, cpus, parts = [], [], [], []
        for seed in range(args.runs):
            t0, c0 = time.perf_counter(), time.process_time()
            r = run_episode(sc, arch, seed, trace=False)
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
            sims.append(r.time_s)
            parts.append(r.timing_s)
        sim, wall = sum(sims), sum(walls)
        share = {k: sum(p[k] for p in parts) / wall for k in ("lidar", "world", "mission", "safety")}
        frames = sum(int(s * sc.rate_hz) + 1 for s in sims) if arch != "ml" else 0
        per_frame = (sum(p["lidar"] for p in parts) * 1e3 / frames) if frames else 0.0
        print(f"{arch:8s} {sim:7.2f} {wall:7.2f} {sim / wall:7.1f} {frames:6d} {per_frame:8.2f} "
              f"{share['lidar']:6.0%} {share['world']:6.0%} {share['mission']:6.0%} {share['safety']:6.0%}"
              f" {sim / sum(cpus):6.1f}"
              f"  (median {statistics.median(s / w for s, w in zip(sims, walls)):.1f}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
