"""False alarms of the verified layer on real sweeps, with the annotations as a perfect ML layer
(docs/real-data.md; issue 12 item 6).

For every shared real sweep (nuScenes HDL-32E, three KITTI HDL-64E) and every ground method:
the detector's obstacles that no annotation explains (no annotated box holds half of its returns;
PS's bearing coverage, ``synsimplex.safety.coverage``, is reported beside it), those ahead of the sensor and those in the ego lane
(|lateral| ≤ 1.75 m), sorted by kind, and the lowest ego speed at which the safety layer would
brake for them open-loop (``synsimplex.safety.envelope.is_critical`` with the PS defaults: PS
brakes for an unseen obstacle anywhere ahead, SS(M2S) only in the ego lane — zone 1). Recall:
annotated boxes with ≥ 15 annotated returns within 40 m covered by an obstacle
(``covering_obstacle``), overall and per class (vehicle, pedestrian, bicycle, other:
:data:`RECALL_CLASSES`); a recall over no box is ``n/a`` (issue 18).

Kinds (height above the local ground = median z of the method's ground returns within 3 m of
the obstacle's closest point, else the nominal plane): **overhead** lowest return ≥ 2.0 m above
it (``proven`` when :func:`synsimplex.lidar.overhead.obstacle_overhead` proves ego height 1.6 m +
0.3 m clearance); **road surface** top ≤ 0.15 m; **curb** top ≤ 0.35 m; **vegetation/other** the rest
(poles, walls, bushes, unannotated objects — no semantics are available to split them).
Obstacles nearer than the front overhang (2.4 m) lie on the ego itself and are counted apart as
``ego body``; the KITTI sweeps are read without their car's own returns
(``lidar.vehicles.KITTI_PASSAT``: horizontal range < 2.4 m, :func:`~synsimplex.lidar.vehicles.drop_self_returns`).

Data: nuScenes (CC BY-NC-SA 4.0) and KITTI (CC BY-NC-SA 3.0), non-commercial use only.
Run: ``python -m synsimplex.experiments.real_data [--data DIR] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from shapely.geometry import Polygon, box as shapely_box

from synsimplex.lidar.io import read_kitti_bin, read_points
from synsimplex.lidar.annotated_boxes import AnnotatedBox, covering_obstacle, load_annotations
from synsimplex.lidar.overhead import obstacle_overhead
from synsimplex.lidar.pipeline import Detection, DetectorConfig, LidarDetector
from synsimplex.lidar.sensors import get_sensor
from synsimplex.lidar.vehicles import KITTI_PASSAT, RecordingVehicle, drop_self_returns
from synsimplex.safety.coverage import is_seen
from synsimplex.safety.envelope import is_critical
from synsimplex.safety.layer import SafetyConfig

METHODS = ("verified", "noise_aware", "smoothed")
KINDS = ("road surface", "curb", "vegetation/other", "overhead")
LANE_HALF_WIDTH_M = 1.75  # ego lane 3.5 m
FRONT_OVERHANG_M = 2.4  # sensor → front bumper (the EgoState default)
EGO_HEIGHT_M, CLEARANCE_M = 1.6, 0.3
RECALL_MIN_POINTS, RECALL_MAX_DIST_M = 15, 40.0
CHECK_SPEED_MPS = 15.0
EXPLAIN_MARGIN_M = 0.25
DEFAULT_DATA = Path(__file__).resolve().parents[3] / ".." / "shared" / "data"


@dataclass(frozen=True)
class Sweep:
    """One real sweep: file, sensor preset, annotations, and its frame's forward/left axes."""

    name: str
    points: Path
    sensor: str
    annotations: Path
    forward_left: tuple[tuple[float, float], tuple[float, float]]  # (forward, left) as sensor (x, y) vectors
    vehicle: RecordingVehicle | None = None  # its own returns are dropped before detection
    self_occlusion_m: float | None = None  # sensor health (issue 18): None = the vehicle's


def shared_sweeps(data_dir: Path = DEFAULT_DATA) -> list[Sweep]:
    """The shared real sweeps present under ``data_dir`` (nuscenes-demo, kitti-sample)."""
    out = []
    nus = data_dir / "nuscenes-demo"
    if (nus / "LIDAR_TOP.pcd.bin").exists():  # nuScenes LIDAR_TOP: x right, y forward
        # self-occlusion 5.4 m: the ray over the nuScenes car's bonnet (replay.log.Vehicle, README)
        out.append(Sweep("nuscenes", nus / "LIDAR_TOP.pcd.bin", "hdl32", nus / "annotations.json", ((0, 1), (-1, 0)),
                         self_occlusion_m=5.4))
    for k in ("000000", "000001", "000002"):
        p = data_dir / "kitti-sample" / f"{k}.bin"
        if p.exists():  # KITTI velodyne: x forward, y left
            out.append(Sweep(f"kitti-{k}", p, "hdl64", p.with_suffix(".json"), ((1, 0), (0, 1)), KITTI_PASSAT))
    return out


@dataclass
class FalseAlarm:
    """One unexplained obstacle ahead: distance (m), kind, in the ego lane, lowest braking speed."""

    distance_m: float
    kind: str
    in_lane: bool
    brake_speed_mps: float
    points: int
    top_m: float
    proven_overhead: bool = False
    ps_coverage_seen: bool = False  # PS's bearing coverage would call it seen (an annotation behind it)


@dataclass
class SweepResult:
    """Per sweep and method: false alarms ahead, recall and its counts."""

    sweep: str
    method: str
    n_obstacles: int
    alarms: list[FalseAlarm] = field(default_factory=list)
    recall: float | None = None  # None: no annotated box qualifies (printed n/a, not 1.000)
    n_recall_boxes: int = 0
    recall_by_class: dict = field(default_factory=dict)  # class → (covered, boxes)
    sparse_by_class: dict = field(default_factory=dict)  # the same with ≥ SPARSE_MIN_POINTS returns
    ego_body: int = 0  # unexplained obstacles nearer than the front overhang (self-returns)
    health: str = "ok"  # the sensor-health verdict of the braking corridor (lidar/health, issue 18)

    def lowest_brake(self, lane_only: bool) -> float:
        v = [a.brake_speed_mps for a in self.alarms if a.in_lane or not lane_only]
        return min(v) if v else math.inf

    def road_surface_within(self, speed_mps: float, cfg: SafetyConfig, tau_s: float) -> list[FalseAlarm]:
        """Road-surface alarms in the ego lane that are critical at ``speed_mps``."""
        return [a for a in self.alarms if a.in_lane and a.kind == "road surface" and bool(
            is_critical(a.distance_m, speed_mps, cfg.a_brake_mps2, tau_s, FRONT_OVERHANG_M,
                        scale=cfg.adjust_scale, offset_m=cfg.adjust_offset_m))]


def lowest_brake_speed(distance_m: float, cfg: SafetyConfig, tau_s: float) -> float:
    """Smallest v (m/s) with adjust(d) − overhang ≤ D_b(v) (``envelope.is_critical``'s rule):
    the root of v²/(2a) + vτ = adjust(d) − overhang, 0 when the obstacle is already inside."""
    room = cfg.adjust_scale * distance_m - cfg.adjust_offset_m - FRONT_OVERHANG_M
    if room <= 0.0:
        return 0.0
    a = cfg.a_brake_mps2
    return a * (-tau_s + math.sqrt(tau_s * tau_s + 2.0 * room / a))


def _local_ground_z(det: Detection, xy: np.ndarray, fallback: float) -> float:
    ri = det.range_image
    g = det.ground
    pts = ri.xyz[g]
    near = np.hypot(pts[:, 0] - xy[0], pts[:, 1] - xy[1]) < 3.0
    return float(np.median(pts[near, 2])) if near.sum() >= 3 else fallback


def _kind(bottom_m: float, top_m: float) -> str:
    if bottom_m >= 2.0:
        return "overhead"
    if top_m <= 0.15:
        return "road surface"
    if top_m <= 0.35:
        return "curb"
    return "vegetation/other"


def _explained(o, boxes: list[AnnotatedBox]) -> bool:
    """An annotation explains an obstacle when it holds at least half of its returns (box grown by
    :data:`EXPLAIN_MARGIN_M`) — not PS's bearing coverage, which an annotated object farther out
    on the same bearings satisfies (the issue's nuScenes strips in front of a truck)."""
    return any(np.count_nonzero(b.contains(o.points, EXPLAIN_MARGIN_M)) * 2 >= o.n_points for b in boxes)


#: the annotation label → the recall class it is counted in (nuScenes / KITTI names)
RECALL_CLASSES = {"car": "vehicle", "truck": "vehicle", "bus": "vehicle", "construction_vehicle": "vehicle",
                  "trailer": "vehicle", "van": "vehicle", "pedestrian": "pedestrian", "person_sitting": "pedestrian",
                  "bicycle": "bicycle", "cyclist": "bicycle", "motorcycle": "bicycle"}
CLASS_ORDER = ("vehicle", "pedestrian", "bicycle", "other")


def recall_class(label: str) -> str:
    """The recall class of an annotation label (:data:`RECALL_CLASSES`; anything else: "other")."""
    return RECALL_CLASSES.get(label.lower(), "other")


#: the per-class table also counts the sparse objects: every annotated box within 40 m with at
#: least this many returns (pedestrians and bicycles rarely reach 15 on the shared sweeps)
SPARSE_MIN_POINTS = 1


def _recall_boxes(boxes: list[AnnotatedBox], min_points: int = RECALL_MIN_POINTS) -> list[AnnotatedBox]:
    return [b for b in boxes if b.label != "ignored" and b.valid and b.num_lidar_pts >= min_points
            and b.distance_m <= RECALL_MAX_DIST_M]


def _recall(boxes: list[AnnotatedBox], det: Detection,
            min_points: int = RECALL_MIN_POINTS) -> tuple[float | None, int, dict[str, tuple[int, int]]]:
    """(recall or None when no box qualifies, boxes counted, class → (covered, boxes))."""
    want = _recall_boxes(boxes, min_points)
    per: dict[str, list[int]] = {}
    for b in want:
        c = per.setdefault(recall_class(b.label), [0, 0])
        c[0] += covering_obstacle(b, det.obstacles) is not None
        c[1] += 1
    hit = sum(h for h, _ in per.values())
    return (hit / len(want) if want else None), len(want), {k: (h, n) for k, (h, n) in per.items()}


def analyse(sweep: Sweep, method: str, cfg: SafetyConfig | None = None) -> SweepResult:
    """Detect ``sweep`` with ``method`` and list the unexplained obstacles ahead (module doc)."""
    cfg = SafetyConfig() if cfg is None else cfg
    spec = get_sensor(sweep.sensor)
    tau = cfg.latency_s(spec)
    cloud = read_kitti_bin(sweep.points) if sweep.sensor == "hdl64" else read_points(sweep.points)
    if sweep.vehicle is not None:
        cloud = drop_self_returns(cloud, sweep.vehicle.self_return_m)
    boxes, _ = load_annotations(str(sweep.annotations))
    ml = [b.footprint() for b in boxes]
    det = LidarDetector(spec, DetectorConfig(ground_method=method)).detect(cloud)
    (fx, fy), (lx, ly) = sweep.forward_left
    lane = Polygon(shapely_box(0.0, -LANE_HALF_WIDTH_M, 200.0, LANE_HALF_WIDTH_M))
    out = SweepResult(sweep.name, method, len(det.obstacles))
    for o in det.obstacles:
        cx, cy = o.closest_point[0], o.closest_point[1]
        if cx * fx + cy * fy <= 0.0 or _explained(o, boxes):
            continue
        if o.distance_m <= FRONT_OVERHANG_M:  # behind the front bumper: the ego's own body
            out.ego_body += 1
            continue
        fl = Polygon([(x * fx + y * fy, x * lx + y * ly) for x, y in o.footprint.exterior.coords])
        g = _local_ground_z(det, np.array([cx, cy]), -spec.mount_height_m)
        kind = _kind(o.z_min_m - g, o.z_max_m - g)
        proven = kind == "overhead" and obstacle_overhead(
            det.range_image, det.labels, o.label, EGO_HEIGHT_M, CLEARANCE_M).overhead
        out.alarms.append(FalseAlarm(o.distance_m, kind, fl.intersects(lane), lowest_brake_speed(o.distance_m, cfg, tau),
                                     o.n_points, o.z_max_m - g, proven, is_seen(o.footprint, ml, cfg.coverage_limit)))
    out.recall, out.n_recall_boxes, out.recall_by_class = _recall(boxes, det)
    out.sparse_by_class = _recall(boxes, det, SPARSE_MIN_POINTS)[2]
    out.health = _health(sweep, det, cfg)
    return out


def _health(sweep: Sweep, det: Detection, cfg: SafetyConfig) -> str:
    """The safety layer's health verdict of the sweep's braking corridor (lidar/health)."""
    from synsimplex.lidar.health import frame_health

    occlusion = sweep.self_occlusion_m
    if occlusion is None:
        occlusion = sweep.vehicle.self_occlusion_m if sweep.vehicle is not None else 0.0
    (fx, fy), _ = sweep.forward_left
    h = frame_health(det.range_image, forward_rad=math.atan2(fy, fx), min_ground_distance_m=occlusion,
                     road=cfg.road_model, ground=det.ground)
    return h.verdict


def run(data_dir: Path = DEFAULT_DATA) -> list[SweepResult]:
    """Every shared sweep × every method."""
    return [analyse(s, m) for s in shared_sweeps(data_dir) for m in METHODS]


def _fmt_speed(v: float) -> str:
    return "—" if math.isinf(v) else f"{v:.1f} m/s ({3.6 * v:.0f} km/h)"


def markdown(results: list[SweepResult]) -> str:
    """The docs/real-data.md tables."""
    lines = ["| sweep | ground | obstacles | unexplained ahead (lane) | " + " | ".join(f"{k} (lane)" for k in KINDS)
             + " | proven overhead | ego body | PS brakes from | SS(M2S) brakes from | recall (boxes) | health |",
             "|---|---|--:|--:|" + "--:|" * len(KINDS) + "--:|--:|---|---|---|---|"]
    for r in results:
        kinds = []
        for k in KINDS:
            a = [x for x in r.alarms if x.kind == k]
            kinds.append(f"{len(a)} ({sum(x.in_lane for x in a)})")
        lane = sum(a.in_lane for a in r.alarms)
        lines.append(f"| {r.sweep} | {r.method} | {r.n_obstacles} | {len(r.alarms)} ({lane}) | " + " | ".join(kinds)
                     + f" | {sum(a.proven_overhead for a in r.alarms)} | {r.ego_body} | {_fmt_speed(r.lowest_brake(False))} | {_fmt_speed(r.lowest_brake(True))} | "
                     f"{_fmt_recall(r.recall, r.n_recall_boxes)} | {r.health} |")
    return "\n".join(lines)


def _fmt_recall(recall: float | None, n: int) -> str:
    """``0.900 (10)``; ``n/a (0)`` for a recall over no box (not ``1.000 (0)``)."""
    return f"n/a ({n})" if recall is None or n == 0 else f"{recall:.3f} ({n})"


def class_markdown(results: list[SweepResult]) -> str:
    """Recall per class, per sweep and method: of the boxes with ≥ 15 returns within 40 m, and (after
    the slash) of every box with ≥ :data:`SPARSE_MIN_POINTS` return within 40 m."""
    lines = ["| sweep | ground | " + " | ".join(f"{c} (≥ {RECALL_MIN_POINTS} / ≥ {SPARSE_MIN_POINTS} returns)"
                                                 for c in CLASS_ORDER) + " |",
             "|---|---|" + "---|" * len(CLASS_ORDER)]
    for r in results:
        cells = []
        for c in CLASS_ORDER:
            parts = []
            for table in (r.recall_by_class, r.sparse_by_class):
                h, n = table.get(c, (0, 0))
                parts.append(_fmt_recall(h / n if n else None, n))
            cells.append(" / ".join(parts))
        lines.append(f"| {r.sweep} | {r.method} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def to_json(results: list[SweepResult]) -> list[dict]:
    """Plain records (alarms with distance, kind, lane flag, braking speed)."""
    return [{"sweep": r.sweep, "method": r.method, "obstacles": r.n_obstacles, "recall": r.recall,
             "recall_boxes": r.n_recall_boxes, "ego_body": r.ego_body, "health": r.health,
             "recall_by_class": {c: {"covered": h, "boxes": n, "recall": h / n if n else None}
                                 for c, (h, n) in r.recall_by_class.items()},
             "sparse_recall_by_class": {c: {"covered": h, "boxes": n, "recall": h / n if n else None}
                                        for c, (h, n) in r.sparse_by_class.items()},
             "alarms": [vars(a) for a in r.alarms]} for r in results]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m synsimplex.experiments.real_data", description=__doc__.split("\n")[0])
    p.add_argument("--data", type=Path, default=DEFAULT_DATA, help="the shared data folder")
    p.add_argument("--json", action="store_true", help="print JSON records instead of the table")
    args = p.parse_args(argv)
    if not args.data.is_dir():
        print(f"error: --data {str(args.data)!r} is not a directory", file=sys.stderr)
        return 2
    results = run(args.data)
    if not results:
        print(f"error: --data {str(args.data)!r} holds no shared sweep (nuscenes-demo, kitti-sample)", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(to_json(results), indent=1, default=float))
    else:
        print(markdown(results))
        print()
        print(class_markdown(results))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
