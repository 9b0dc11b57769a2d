"""`synsimplex detect`: run the verifiable LiDAR detector on one scan.

Prints the obstacles (rich table), writes a bird's-eye PNG, and with ``--json`` prints the
docs/design.md "Detect" contract in the file's sensor frame (x, y, z as stored).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from synsimplex.commands import fail
from synsimplex.commands._detector_args import add_command, add_detector_options, detector_config_from_args

_EPILOG = """\
examples:
  synsimplex detect ../shared/data/nuscenes-demo/LIDAR_TOP.pcd.bin --sensor hdl32
  synsimplex detect scan.bin --sensor hdl64 --json > obstacles.json
  synsimplex detect sweep.bin --format nuscenes --sensor hdl32 --ground-method smoothed --image bev.png

formats (from the suffix unless --format is given):
  kitti     .bin       float32 x, y, z, intensity
  nuscenes  .pcd.bin   float32 x, y, z, intensity, ring (ring 0 = bottom beam)
  pcd       .pcd       PCL PCD, DATA ascii or binary (x y z [intensity] [ring])
  npy       .npy       (N, 3..5) array: x, y, z [, intensity [, ring]]

--json prints {"obstacles": [{"id": n, "footprint": [[x, y], ...], "z_min": m, "z_max": m,
"points": n, "distance": m}], "timing_ms": {...}, "points": n, "dropped": {reason: n}}, the
obstacles nearest first. A warning goes to stderr when most points do not enter the range image
(wrong --format or --sensor). Coordinates are in the file's own sensor frame (nuScenes:
x right, y forward). The picture shows ground returns grey, clustered obstacles in colour, other
returns black, and annotated boxes (green = covered by an obstacle, red = not) when an
annotations JSON is given or lies next to the scan as annotations.json.
"""


_HELP = "detect obstacles in a LiDAR scan (KITTI, nuScenes, PCD, npy)"
_DESCRIPTION = ("Run the verifiable LiDAR obstacle detector (range image -> angle-based ground removal -> depth "
                "clustering -> obstacle footprints) on one scan and report the obstacles.")


def register(sub: argparse._SubParsersAction) -> None:
    p = add_command(sub, "detect", help=_HELP, description=_DESCRIPTION, epilog=_EPILOG)
    p.add_argument("file", help="point file (.bin, .pcd.bin, .pcd, .npy)")
    p.add_argument("--sensor", required=True, help="sensor preset (see `synsimplex sensors`) or a YAML/JSON spec file")
    p.add_argument("--format", choices=["kitti", "nuscenes", "pcd", "npy"], help="override the format guessed from the suffix")
    p.add_argument("--mount-height", type=float, metavar="M", help="sensor height above the ground, m (default: the preset's)")
    add_detector_options(p)
    p.add_argument("--json", action="store_true", help="print the obstacles as JSON (the detect contract) instead of a table")
    p.add_argument("--image", metavar="PNG", help="bird's-eye picture path (default: <stem>-bev.png in --out or the cwd)")
    p.add_argument("--out", metavar="DIR", help="folder for the default picture")
    p.add_argument("--no-image", action="store_true", help="do not write the picture")
    p.add_argument("--annotations", metavar="JSON", help="annotated boxes to draw (default: annotations.json next to the scan, if any)")
    p.add_argument("--view", type=float, default=50.0, metavar="M", help="half-width of the picture, m (default 50)")
    p.add_argument("--rows", type=int, default=40, metavar="N", help="table rows to print, nearest first (default 40)")
    p.add_argument("--forward", type=float, default=0.0, metavar="DEG",
                   help="azimuth of the vehicle's forward direction in the file's frame, deg, for the health "
                        "verdict's braking corridor (default 0 = +x; nuScenes LIDAR_TOP: 90)")
    p.add_argument("--self-occlusion", type=float, default=0.0, metavar="M",
                   help="flat-ground distance the vehicle body hides from the sensor, m, not expected to return "
                        "(default 0, or the --self-returns vehicle's; docs/safety.md \"Sensor health\")")
    p.add_argument("--self-returns", default="0", metavar="M|VEHICLE",
                   help="drop the recording car's own returns: those nearer than M metres of horizontal range, or "
                        "a recording vehicle's stated radius (kitti: 2.4 m; lidar/vehicles.py); never more than the "
                        "sensor-to-front-bumper distance (default 0: keep every return)")
    p.set_defaults(handler=_run)


def _stem(path: Path) -> str:
    name = path.name
    for suffix in (".pcd.bin", ".bin", ".pcd", ".npy"):
        if name.lower().endswith(suffix):
            return name[: -len(suffix)]
    return path.stem


def _default_annotations(scan: Path) -> Path | None:
    cand = scan.parent / "annotations.json"
    if not cand.is_file():
        return None
    try:
        meta = json.loads(cand.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None
    pf = meta.get("points_file") if isinstance(meta, dict) else None
    if pf is not None and Path(str(pf)).name != scan.name:
        return None  # annotations of another scan in the same folder
    return cand


def _run(args: argparse.Namespace) -> int:
    from synsimplex.lidar.io import PointCloudError
    from synsimplex.lidar.annotated_boxes import AnnotationError, covering_obstacle
    from synsimplex.lidar.pipeline import ConfigError
    from synsimplex.lidar.sensors import SpecError

    scan = Path(args.file)
    bad = _bad_argument(args)
    if bad:
        return fail(bad)
    try:
        spec, config, cloud, detection = _detect(args, scan)
    except (SpecError, ConfigError, PointCloudError) as exc:
        return fail(str(exc))
    try:
        boxes = _annotation_boxes(args, scan)
    except AnnotationError as exc:
        return fail(str(exc))
    covered = [covering_obstacle(b, detection.obstacles) is not None for b in boxes]
    health = _warn_and_assess(args, scan, spec, cloud, detection)
    if args.json:
        print(json.dumps(json_document(detection, len(cloud), health)))
    else:
        _print_table(args, scan, spec, detection, boxes, covered, health)
    if not args.no_image and (not args.json or args.image or args.out):
        out = Path(args.image) if args.image else Path(args.out or ".") / f"{_stem(scan)}-bev.png"
        try:
            from synsimplex.safe_load import check_output_path

            check_output_path(out, (scan,), "--image")  # never the scan, never a device node (issue 21)
            out.parent.mkdir(parents=True, exist_ok=True)
            _draw_bev(out, detection, boxes, covered, args.view, title=f"{scan.name} ({spec.name}, {config.ground_method})")
        except OSError as exc:
            return fail(f"cannot write the picture {str(out)!r}: {exc.strerror or exc}")
        print(f"bird's-eye view written to {out}", file=sys.stderr if args.json else sys.stdout)
    return 0


def _bad_argument(args: argparse.Namespace) -> str | None:
    """The message for the first invalid number (checked before the file is read), else None."""
    if args.mount_height is not None and not (math.isfinite(args.mount_height) and args.mount_height >= 0):
        return f"--mount-height must be a finite height >= 0 m, got {args.mount_height!r}"
    if not (math.isfinite(args.forward) and math.isfinite(args.self_occlusion) and args.self_occlusion >= 0):
        return (f"--forward must be finite and --self-occlusion a finite distance >= 0 m, got "
                f"{args.forward!r} / {args.self_occlusion!r}")
    if not (math.isfinite(args.view) and args.view > 0):
        return f"--view must be > 0 m, got {args.view!r}"
    if self_return_radius(args.self_returns) is None:
        return f"--self-returns must be a distance >= 0 m or a recording vehicle (kitti), got {args.self_returns!r}"
    return None


def self_return_radius(value: str) -> float | None:
    """``--self-returns``: a vehicle name's stated self-return radius or a distance (m, finite,
    ≥ 0); None when it is neither."""
    from synsimplex.lidar.vehicles import RECORDING_VEHICLES

    if value in RECORDING_VEHICLES:
        return RECORDING_VEHICLES[value].self_return_m
    try:
        radius = float(value)
    except ValueError:
        return None
    return radius if math.isfinite(radius) and radius >= 0 else None


def _detect(args: argparse.Namespace, scan: Path) -> tuple:
    """``(spec, config, cloud, detection)`` of the scan; SpecError, ConfigError or PointCloudError
    on a bad sensor, detector setting or file."""
    from synsimplex.lidar import precompile
    from synsimplex.lidar.io import read_points
    from synsimplex.lidar.pipeline import LidarDetector
    from synsimplex.lidar.sensors import get_sensor

    precompile.start()  # a cold cache: the hull kernel compiles beside this process (docs/benchmarks.md)
    spec = get_sensor(args.sensor, mount_height_m=args.mount_height)
    config = detector_config_from_args(args)
    cloud = read_points(scan, args.format)
    radius = self_return_radius(args.self_returns)
    if radius:
        from synsimplex.lidar.detectability_curve import coverage_start
        from synsimplex.lidar.io import PointCloudError
        from synsimplex.lidar.vehicles import drop_self_returns

        # issue 21: the help's cap, from the sensor: the bumper is not known here, the guarantee's near
        # limit is — a larger radius would drop returns the detectability claim covers
        near = coverage_start(spec, config)
        if radius > near:
            raise PointCloudError(f"--self-returns {radius:g} m exceeds {spec.name}'s first ground return "
                                  f"({near:.2f} m, where the guarantee starts): it would drop covered returns")

        cloud = drop_self_returns(cloud, radius)
    detector = LidarDetector(spec, config)
    # an untimed first pass compiles (or loads from numba's cache) only the kernels this
    # configuration runs, so the reported timings exclude JIT / cache loading
    detector.detect(cloud)
    return spec, config, cloud, detector.detect(cloud)


def _annotation_boxes(args: argparse.Namespace, scan: Path) -> list:
    """The ground-truth boxes of ``--annotations`` (or the scan's default file), [] without one."""
    from synsimplex.lidar.annotated_boxes import load_annotations

    ann_path = Path(args.annotations) if args.annotations else _default_annotations(scan)
    if ann_path is None:
        return []
    boxes, _ = load_annotations(str(ann_path))
    return boxes


def _warn_and_assess(args: argparse.Namespace, scan: Path, spec, cloud, detection):
    """Warn on stderr about dropped points and an unhealthy frame; returns the frame's health."""
    from synsimplex.lidar.health import frame_health
    from synsimplex.lidar.io import drop_warnings

    for warning in drop_warnings(len(cloud), detection.range_image.dropped, scan.name, n_beams=spec.n_beams, ring=cloud.ring):
        print(f"warning: {warning}", file=sys.stderr)
    from synsimplex.lidar.vehicles import RECORDING_VEHICLES

    vehicle = RECORDING_VEHICLES.get(args.self_returns)  # a named car also states its body's occlusion
    occlusion = max(args.self_occlusion, vehicle.self_occlusion_m if vehicle is not None else 0.0)
    health = frame_health(detection.range_image, forward_rad=math.radians(args.forward),
                          min_ground_distance_m=occlusion, ground=detection.ground)
    if not health.ok:
        print(f"warning: sensor health: {health.reason} (a safety layer would brake: it cannot see the "
              "braking corridor)", file=sys.stderr)
    return health


def json_document(detection, n_points: int, health=None) -> dict:
    """The ``detect --json`` document (docs/design.md "Contracts", Detect), with the additive keys:
    each obstacle's ``id`` (its cluster label, as in the table and picture), obstacles sorted by
    distance (nearest first), ``points`` (returns read), ``dropped`` (returns that did not
    enter the range image, per reason: a blind sensor shows here, not as an empty road) and
    ``health`` (lidar/health.py ``FrameHealth.to_dict()``: the braking corridor's verdict)."""
    doc = detection.to_dict()
    order = sorted(range(len(detection.obstacles)), key=lambda i: (detection.obstacles[i].distance_m, i))
    doc["obstacles"] = [{"id": int(detection.obstacles[i].label), **doc["obstacles"][i]} for i in order]
    doc["points"] = int(n_points)
    doc["dropped"] = {k: int(v) for k, v in detection.range_image.dropped.items()}
    if health is not None:
        doc["health"] = health.to_dict()
    return doc


def _print_table(args, scan, spec, detection, boxes, covered, health) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console(width=120)
    ri = detection.range_image
    obstacles = sorted(detection.obstacles, key=lambda o: o.distance_m)
    table = Table(title=f"{len(obstacles)} obstacles in {scan.name} (sensor {spec.name}, frame of the file)")
    for col, just in (
        ("id", "right"), ("distance m", "right"), ("centre x, y m", "right"), ("size m", "right"),
        ("z-range m", "right"), ("points", "right"),
    ):
        table.add_column(col, justify=just)
    for o in obstacles[: max(args.rows, 0)]:
        c = o.footprint.centroid
        rect = o.footprint.minimum_rotated_rectangle
        xs, ys = rect.exterior.coords.xy
        sides = sorted(math.hypot(xs[i + 1] - xs[i], ys[i + 1] - ys[i]) for i in range(2))
        table.add_row(
            str(o.label),
            f"{o.distance_m:.2f}",
            f"{c.x:.2f}, {c.y:.2f}",
            f"{sides[1]:.2f} x {sides[0]:.2f}",
            f"{o.z_min_m:.2f} .. {o.z_max_m:.2f}",
            str(o.n_points),
        )
    console.print(table)
    if len(obstacles) > args.rows:
        console.print(f"... and {len(obstacles) - args.rows} more (use --rows N or --json)")
    dropped = ", ".join(f"{k} {v}" for k, v in ri.dropped.items() if v)
    console.print(
        f"{len(detection.range_image.point_index[detection.range_image.point_index >= 0])} returns in the "
        f"{ri.shape[0]}x{ri.shape[1]} range image, {int(detection.ground.sum())} ground; dropped: {dropped or 'none'}"
    )
    console.print("timing ms: " + ", ".join(f"{k} {v:.2f}" for k, v in detection.timing_ms.items()))
    console.print(health_line(health, args.forward), highlight=False)
    if boxes:
        console.print(covered_line(sum(covered), len(boxes)), highlight=False)


def health_line(health, forward_deg: float) -> str:
    """The table's sensor-health verdict of the braking corridor (the ``--json`` ``health``;
    docs/safety.md "Sensor health")."""
    where = f"braking corridor ahead (--forward {forward_deg:g} deg)"
    if health.ok:
        return f"sensor health: ok, {where}: {health.reason}"
    return (f"sensor health: {health.verdict.upper()}, {where}: {health.reason}; a safety layer would brake "
            "(it cannot see the corridor)")


def covered_line(n_covered: int, n_boxes: int) -> str:
    """What the annotated-box count counts: every box of the file, at any distance and with any
    number of annotated returns, covered = an obstacle holds >= COVER_MIN_POINTS of its returns
    inside the box grown by COVER_MARGIN_M (lidar/annotated_boxes.py). The real-data recall
    (experiments/real_data.py, docs/real-data.md) counts a subset: the boxes with enough annotated
    returns, near enough, under the same covered test."""
    from synsimplex.lidar.annotated_boxes import COVER_MARGIN_M, COVER_MIN_POINTS

    return (f"annotated boxes covered: {n_covered}/{n_boxes}: every box in the file, at any distance and with any "
            f"number of annotated returns; covered = an obstacle has >= {COVER_MIN_POINTS} returns inside the box "
            f"grown by {COVER_MARGIN_M:g} m. The recall of experiments/real_data.py (docs/real-data.md) applies the "
            "same test to a subset (boxes with enough annotated returns, near the sensor), so it reads higher.")


def _draw_bev(path: Path, detection, boxes, covered, view_m: float, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    ri = detection.range_image
    valid = ri.valid
    xyz = ri.xyz
    ground = detection.ground
    labels = detection.labels
    other = valid & ~ground & (labels == 0)
    fig, ax = plt.subplots(figsize=(9, 9), dpi=110)
    g = xyz[ground]
    ax.scatter(g[:, 0], g[:, 1], s=0.3, c="0.7", linewidths=0, label="ground")
    o = xyz[other]
    ax.scatter(o[:, 0], o[:, 1], s=0.4, c="k", linewidths=0, label="unclustered")
    cl = labels > 0
    if cl.any():
        cmap = plt.get_cmap("tab20")
        colors = cmap((labels[cl] * 7 % 20) / 20.0)
        p = xyz[cl]
        ax.scatter(p[:, 0], p[:, 1], s=1.2, c=colors, linewidths=0)
        for ob in detection.obstacles:
            x, y = ob.footprint.exterior.xy
            ax.plot(x, y, lw=0.6, c=cmap((ob.label * 7 % 20) / 20.0))
    for box, ok in zip(boxes, covered):
        corners = np.vstack([box.corners_xy(), box.corners_xy()[:1]])
        ax.plot(corners[:, 0], corners[:, 1], lw=1.0, c="tab:green" if ok else "tab:red")
    if boxes:
        ax.plot([], [], c="tab:green", label="annotated box, covered")
        ax.plot([], [], c="tab:red", label="annotated box, missed")
    ax.plot([0], [0], marker="^", c="tab:blue", ms=6, ls="none", label="sensor")
    ax.set_xlim(-view_m, view_m)
    ax.set_ylim(-view_m, view_m)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, file frame)")
    ax.set_ylabel("y (m, file frame)")
    ax.set_title(f"{title}: {len(detection.obstacles)} obstacles")
    legend = ax.legend(loc="upper right", fontsize=7)
    for handle in legend.legend_handles[:2]:  # the scatter dots are tiny: enlarge them in the legend
        handle.set_sizes([12.0])
    ax.grid(lw=0.3, alpha=0.5)
    fig.tight_layout()
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    tmp.replace(path)
