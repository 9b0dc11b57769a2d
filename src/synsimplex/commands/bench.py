"""`synsimplex bench`: timing benchmarks (figures, not pass/fail tests).

``synsimplex bench lidar`` prints the median per-frame time of the detector's four stages
(projection, ground removal, clustering, obstacle extraction) after JIT warm-up, on the real
nuScenes sweep and on a simulated HDL-64E street scene, plus the ray-caster's rays per second.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from synsimplex.commands import fail

#: the simulated street scene: (name, x, y, length, width, height, yaw) in the sensor frame, m / rad
STREET_SCENE = (
    ("car ahead", 12.0, -1.5, 4.5, 1.9, 1.5, 0.0),
    ("car ahead left", 25.0, 3.5, 4.6, 1.9, 1.6, 0.2),
    ("parked car right", 18.0, -5.5, 4.4, 1.8, 1.5, 0.05),
    ("car behind", -15.0, 0.0, 4.5, 1.8, 1.45, 0.0),
    ("truck", 40.0, -2.0, 10.0, 2.6, 3.5, 0.0),
    ("pedestrian", 8.0, 4.0, 0.6, 0.6, 1.75, 0.0),
    ("wall left", 20.0, 10.0, 40.0, 0.3, 3.0, 0.0),
    ("wall right", 20.0, -10.0, 40.0, 0.3, 3.0, 0.0),
)


#: the ground methods timed per frame: the default first, then the two it is compared with
BENCH_METHODS = ("noise_aware", "verified", "smoothed")


def _default_scan() -> Path | None:
    rel = Path("shared") / "data" / "nuscenes-demo" / "LIDAR_TOP.pcd.bin"
    for base in (Path.cwd().parent, Path(__file__).resolve().parents[4], Path.cwd()):
        if (base / rel).is_file():
            return base / rel
    return None


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bench",
        help="timing benchmarks (LiDAR pipeline)",
        description="Timing benchmarks. Figures depend on the machine; they are not pass/fail tests.",
    )
    bsub = p.add_subparsers(dest="bench", metavar="BENCH")
    lid = bsub.add_parser(
        "lidar",
        help="per-frame time of the LiDAR detector and the ray-caster's rays per second",
        description="Median per-frame time of projection + ground removal + clustering + obstacle "
        "extraction after JIT warm-up, on the real nuScenes sweep (HDL-32E) and on a simulated HDL-64E "
        "street scene (64 x 2048: cars, a truck, a pedestrian-sized box, two walls), for the three ground "
        "methods (noise_aware = the default, verified, smoothed); plus the ray-caster's rays per second.",
    )
    lid.add_argument("--scan", metavar="FILE", help="real sweep (default: ../shared/data/nuscenes-demo/LIDAR_TOP.pcd.bin)")
    lid.add_argument("--sensor", default="hdl32", help="sensor of --scan (default hdl32)")
    lid.add_argument("--repeats", type=int, default=50, metavar="N", help="timed frames per case (default 50)")
    lid.add_argument("--noise", type=float, default=0.01, metavar="M", help="range noise of the simulated frame, m (default 0.01)")
    lid.add_argument("--json", action="store_true", help="print the figures as JSON")
    lid.set_defaults(handler=_run_lidar)
    p.set_defaults(handler=lambda args: (p.print_help(), 2)[1])


def street_boxes(spec) -> list:
    """The benchmark street scene as ray-caster boxes standing on the spec's ground plane."""
    from synsimplex.lidar.raycast import ground_box

    return [ground_box(spec.mount_height_m, x, y, ln, w, h, yaw_rad=yaw) for _, x, y, ln, w, h, yaw in STREET_SCENE]


def bench_lidar(
    scan: Path | None,
    scan_sensor: str = "hdl32",
    repeats: int = 50,
    noise_m: float = 0.01,
) -> dict[str, Any]:
    """Run the LiDAR benchmark; returns {"cases": [...], "raycast": {...}} (times in ms)."""
    import numpy as np

    from synsimplex.lidar.io import read_points
    from synsimplex.lidar.pipeline import DetectorConfig, LidarDetector, warm_kernels
    from synsimplex.lidar.raycast import cast, simulate
    from synsimplex.lidar.sensors import get_sensor

    from synsimplex.progress import Progress

    warm_kernels()
    cases = []
    frames = []
    if scan is not None:
        frames.append((f"{scan.name} ({scan_sensor})", get_sensor(scan_sensor), read_points(scan)))
    hdl64 = get_sensor("hdl64")
    boxes = street_boxes(hdl64)
    rng = np.random.default_rng(0)
    frames.append(
        (f"simulated street hdl64 64x2048, noise {noise_m:g} m", hdl64, simulate(hdl64, boxes, noise_std_m=noise_m, rng=rng))
    )
    with Progress(len(BENCH_METHODS) * len(frames) + 1, "bench lidar", "cases", interval_s=5.0) as progress:
        for name, spec, cloud in frames:
            for method in BENCH_METHODS:
                det = LidarDetector(spec, DetectorConfig(ground_method=method))
                median_ms, min_ms = _stage_stats(det, cloud, repeats)
                n_obs = len(det.detect(cloud).obstacles)
                cases.append(
                    {"frame": name, "points": len(cloud), "method": method, "obstacles": n_obs, "median_ms": median_ms,
                     "min_ms": min_ms}
                )
                progress.advance()
        cast(hdl64, boxes)  # compile
        times = []
        for _ in range(max(5, repeats // 5)):
            t0 = time.perf_counter()
            cast(hdl64, boxes)
            times.append(time.perf_counter() - t0)
        progress.advance()
    med = float(np.median(times))
    rays = hdl64.n_beams * hdl64.n_cols
    return {
        "cases": cases,
        "raycast": {"sensor": "hdl64", "rays": rays, "boxes": len(boxes), "median_ms": med * 1e3, "rays_per_s": rays / med},
    }


def _stage_stats(detector, cloud, repeats: int, warmup_runs: int = 3) -> tuple[dict[str, float], dict[str, float]]:
    """Per-stage median and min (ms) over the same ``repeats`` timed frames after ``warmup_runs``,
    so that no min can exceed its median."""
    import numpy as np

    from synsimplex.lidar.pipeline import STAGES

    for _ in range(warmup_runs):
        detector.detect(cloud)
    runs = [detector.detect(cloud).timing_ms for _ in range(repeats)]
    median = {k: float(np.median([r[k] for r in runs])) for k in STAGES}
    fastest = {k: float(np.min([r[k] for r in runs])) for k in STAGES}
    return median, fastest


def _run_lidar(args: argparse.Namespace) -> int:
    from synsimplex.lidar.io import PointCloudError
    from synsimplex.lidar.sensors import SpecError

    if args.repeats < 1:
        return fail(f"--repeats must be >= 1, got {args.repeats}")
    if not (args.noise >= 0):
        return fail(f"--noise must be >= 0 m, got {args.noise}")
    scan = Path(args.scan) if args.scan else _default_scan()
    try:
        res = bench_lidar(scan, args.sensor, args.repeats, args.noise)
    except (PointCloudError, SpecError) as exc:
        return fail(str(exc))
    if args.json:
        print(json.dumps(res, indent=1))
        return 0
    from rich.console import Console
    from rich.table import Table

    console = Console(width=160)
    table = Table(title=f"LiDAR detector, median ms per frame after warm-up ({args.repeats} frames)")
    cols = ("frame", "points", "ground", "obstacles", "projection", "ground ms", "clustering", "obstacles ms", "total", "min total")
    for col in cols:
        table.add_column(col, justify="left" if col == "frame" else "right")
    for c in res["cases"]:
        t = c["median_ms"]
        table.add_row(
            c["frame"], str(c["points"]), c["method"], str(c["obstacles"]),
            f"{t['projection']:.2f}", f"{t['ground']:.2f}", f"{t['clustering']:.2f}", f"{t['obstacles']:.2f}", f"{t['total']:.2f}",
            f"{c['min_ms']['total']:.2f}",
        )
    console.print(table)
    console.print("stage columns: per-stage medians (they need not add up to the median total); "
                  "min total: the fastest frame (least disturbed by other load)")
    if scan is None:
        console.print("real sweep not found (pass --scan FILE); only the simulated frame was timed")
    rc = res["raycast"]
    console.print(
        f"ray-caster: {rc['rays']} rays ({rc['sensor']}) x {rc['boxes']} boxes in {rc['median_ms']:.2f} ms "
        f"= {rc['rays_per_s'] / 1e6:.1f} M rays/s"
    )
    return 0
