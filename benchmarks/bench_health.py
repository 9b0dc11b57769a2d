"""Frame health vs detection time, in one run (issue 19: the health check ≤ 10 % of detection).

    python benchmarks/bench_health.py [--scenario exp2_near_lane] [--arch ss] [--rate 10] [--runs 3]
                                      [--before /path/to/old/lidar/health.py]

Runs closed-loop episodes (as benchmarks/bench_episode.py) with the safety layer's detector and
health check timed per frame (``time.perf_counter`` around each call), then times the same
health check on the shared real sweeps next to their detection. ``--before`` loads an earlier
``lidar/health.py`` (e.g. the main checkout's) and times it on the same frames, so the before /
after ratio comes from one process on one machine load. Figures, not assertions.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import statistics
import sys
import time
from pathlib import Path


def _load_before(path: str):
    spec = importlib.util.spec_from_file_location("health_before", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["health_before"] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def _episodes(args, before) -> None:
    import synsimplex.safety.sensing as sensing
    from synsimplex.lidar.pipeline import LidarDetector
    from synsimplex.sim.runner import run_episode
    from synsimplex.sim.scenarios import load_scenario

    sc = load_scenario(args.scenario, {"preset": "default", "lidar.rate_hz": str(args.rate)})
    times = {"detect": [], "health": [], "before": []}
    frames = []
    orig_detect, orig_health = LidarDetector.detect, sensing.SensingMixin._frame_health

    def detect(self, cloud):
        t = time.perf_counter()
        out = orig_detect(self, cloud)
        times["detect"].append(time.perf_counter() - t)
        frames.append(out.range_image)
        return out

    def health(self, detection, cloud):  # the layer's health stage (its FrameMonitor call)
        t = time.perf_counter()
        out = orig_health(self, detection, cloud)
        times["health"].append(time.perf_counter() - t)
        return out

    run_episode(sc, args.arch, 0, trace=False)  # warm-up (JIT, caches)
    LidarDetector.detect, sensing.SensingMixin._frame_health = detect, health
    try:
        for seed in range(args.runs):
            run_episode(sc, args.arch, seed, trace=False)
    finally:
        LidarDetector.detect, sensing.SensingMixin._frame_health = orig_detect, orig_health
    if before is not None:
        before.frame_health(frames[0])
        for f in frames:
            t = time.perf_counter()
            before.frame_health(f)
            times["before"].append(time.perf_counter() - t)
    _report(f"{sc.name} {args.arch} ({sc.lidar.sensor}, {len(frames)} frames)", times)


def _report(name: str, times: dict) -> None:
    """Mean and median per frame (the median resists a loaded machine's outliers), as ratios."""
    det, det_med = sum(times["detect"]), statistics.median(times["detect"])
    line = f"{name}: detection {1e3 * det / len(times['detect']):.3f} ms/frame (median {1e3 * det_med:.3f})"
    for key in ("health", "before"):
        if times[key]:
            h, h_med = sum(times[key]), statistics.median(times[key])
            line += (f"; health{' (before)' if key == 'before' else ''} {1e3 * h / len(times[key]):.3f} ms/frame"
                     f" = {h / det:.1%} of detection (medians {h_med / det_med:.1%})")
    print(line)


def _real_sweeps(before, repeats: int) -> None:
    from synsimplex.lidar.health import frame_health
    from synsimplex.lidar.io import read_kitti_bin, read_points
    from synsimplex.lidar.pipeline import LidarDetector
    from synsimplex.lidar.sensors import get_sensor
    from synsimplex.lidar.vehicles import KITTI_PASSAT, drop_self_returns

    data = Path(__file__).resolve().parents[1].parent / "shared" / "data"
    sweeps = [("nuscenes", "hdl32", lambda: read_points(str(data / "nuscenes-demo" / "LIDAR_TOP.pcd.bin")), math.pi / 2, 5.4)]
    sweeps += [(f"kitti-{k}", "hdl64", (lambda k=k: drop_self_returns(read_kitti_bin(data / "kitti-sample" / f"{k}.bin"),
                                                                       KITTI_PASSAT.self_return_m)), 0.0,
                KITTI_PASSAT.self_occlusion_m) for k in ("000000", "000001", "000002")]
    for name, sensor, load, forward, occ in sweeps:
        det = LidarDetector(get_sensor(sensor))
        cloud = load()
        times = {"detect": [], "health": [], "before": []}
        for _ in range(repeats + 1):
            t = time.perf_counter()
            d = det.detect(cloud)
            t1 = time.perf_counter()
            frame_health(d.range_image, forward_rad=forward, min_ground_distance_m=occ, ground=d.ground)
            t2 = time.perf_counter()
            if before is not None:
                before.frame_health(d.range_image, forward_rad=forward, min_ground_distance_m=occ)
            t3 = time.perf_counter()
            times["detect"].append(t1 - t)
            times["health"].append(t2 - t1)
            times["before"].append(t3 - t2) if before is not None else None
        for k in times:  # drop the first (warm-up) run
            times[k] = times[k][1:]
        _report(name, times)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="exp2_near_lane")
    ap.add_argument("--arch", default="ss")
    ap.add_argument("--rate", type=float, default=10.0)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=10, help="timed detections per real sweep")
    ap.add_argument("--before", help="an earlier lidar/health.py to time on the same frames")
    args = ap.parse_args(argv)
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    before = _load_before(args.before) if args.before else None
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    _episodes(args, before)
    _real_sweeps(before, args.repeats)
    return 0


if __name__ == "__main__":
    sys.exit(main())
