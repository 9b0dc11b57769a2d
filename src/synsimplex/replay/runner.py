"""The safety layer open-loop over a recorded drive, frame by frame (docs/design.md "Replay of a
recorded drive"; docs/replay.md).

Per frame, with the public :class:`~synsimplex.safety.SafetyLayer` API:

* the cloud is rotated by ``sensor_to_ego.yaw_deg`` about the sensor (ego-aligned axes, origin
  at the LiDAR: the safety layer's ego frame measures from its sensor); the detector runs on it;
* the ML obstacles and lanes (ego frame) are shifted by the sensor's position in the ego frame;
* the ego is at the origin with the frame's speed (or ``--speed``); the front overhang is
  ``vehicle.front_m − sensor_to_ego.xyz[0]``;
* the ML layer is taken to **keep driving** (throttle 0.3, no brake, at its speed) along its
  logged planned path (``ml.path`` / the Trajectory topic: the path of the sensor, which is the
  layer's reference point, :func:`plan_path_xy`), a straight path where none is logged: the
  decision is what the safety layer would have demanded (``none`` / ``throttle_release`` /
  ``brake``). The plan is the action Ver checks (``ss``: the ego's body swept along it; ``ss-m2s``:
  zone-2/3 obstacles it enters become zone 1; ``ps`` uses no plan). Every frame carries a new
  sweep, so stored obstacles are never moved by odometry.

``critical`` lists the verified obstacles ahead of the front bumper within the braking zone
(adjust(d) − overhang ≤ D_b(v), envelope.py), covered by the ML layer or not: ``covered``
(coverage ≥ the limit) says why such an obstacle did not trigger a response; ``zone`` is the
zone of an uncovered one (null when covered). Distances are from the sensor, m. A frame whose
projection loses most of its points (wrong format or sensor, :func:`~synsimplex.lidar.io.drop_warnings`)
carries ``warnings``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from synsimplex.lidar.io import PointCloud, drop_warnings
from synsimplex.lidar.pipeline import DetectorConfig, LidarDetector
from synsimplex.mission.types import Control, DetectedObject, EgoState, LaneEstimate, Plan, Proposal, as_polyline
from synsimplex.replay.log import PlannedPath, ReplayFrame, ReplayHeader, ReplayLogError
from synsimplex.safety import SafetyConfig, SafetyLayer, SafetyStep, TrackedObstacle, is_critical
from synsimplex.validation import is_finite_real

REPLAY_ARCHITECTURES = ("ps", "ss-m2s", "ss")
ML_THROTTLE = 0.3  # the "ML keeps driving" command; any throttle > 0 gives the same decisions
DECISIONS = ("none", "throttle_release", "brake")


@dataclass(frozen=True)
class ReplayConfig:
    """Replay options: the safety architecture, and an optional what-if speed (m/s) replacing
    every frame's ego speed; ``detection_deadline_s`` (s) replaces SafetyConfig's declared
    detector deadline (a term of τ: the live node's frame-age budget, docs/ros2.md)."""

    architecture: str = "ps"
    speed_override_mps: float | None = None
    detection_deadline_s: float | None = None

    def __post_init__(self) -> None:
        if self.architecture not in REPLAY_ARCHITECTURES:
            raise ReplayLogError(f"--arch must be one of {', '.join(REPLAY_ARCHITECTURES)}, got {self.architecture!r}")
        v = self.speed_override_mps
        if v is not None and (not is_finite_real(v) or v < 0):
            raise ReplayLogError(f"--speed must be a finite speed >= 0 m/s, got {v!r}")


@dataclass(frozen=True, eq=False)
class ObstacleView:
    """A verified obstacle of a frame, as replay reports and draws it (ego-aligned, sensor origin)."""

    obstacle_id: int
    footprint_xy: np.ndarray
    distance_m: float
    z_min_m: float
    z_max_m: float
    coverage: float
    covered: bool
    zone: int | None
    in_braking_zone: bool
    triggered: bool

    def to_dict(self) -> dict[str, Any]:
        """The contract's ``critical`` record (+ ``id``, ``coverage``, additive)."""
        return {
            "distance": round(self.distance_m, 3),
            "z_min": round(self.z_min_m, 3),
            "z_max": round(self.z_max_m, 3),
            "zone": self.zone,
            "covered": self.covered,
            "id": self.obstacle_id,
            "coverage": round(self.coverage, 3),
        }


@dataclass(frozen=True, eq=False)
class FrameResult:
    """What the layer would have done at one frame, plus what the Foxglove writer draws."""

    t_s: float
    decision: str
    speed_mps: float
    reason: str
    fault: str | None
    speed_cap_mps: float
    speed_capped: bool
    obstacles: tuple[ObstacleView, ...]
    points_xyz: np.ndarray = field(repr=False)
    point_class: np.ndarray = field(repr=False)
    ml_footprints: tuple[np.ndarray, ...] = ()
    lanes: dict[str, tuple[np.ndarray, np.ndarray]] | None = None
    warnings: tuple[str, ...] = ()
    control: Control | None = None  # the layer's command (the node maps it onto the bus)
    proposed: Control | None = None  # the ML command it judged

    @property
    def critical(self) -> tuple[ObstacleView, ...]:
        return tuple(o for o in self.obstacles if o.in_braking_zone)

    def to_dict(self) -> dict[str, Any]:
        """The contract's per-frame record (``reason``, ``fault``, speeds additive)."""
        return {
            "t": self.t_s,
            "decision": self.decision,
            "obstacles": len(self.obstacles),
            "critical": [o.to_dict() for o in self.critical],
            "speed_mps": self.speed_mps,
            "speed_cap_mps": None if math.isinf(self.speed_cap_mps) else round(self.speed_cap_mps, 3),
            "speed_capped": self.speed_capped,
            "fault": self.fault,
            "reason": self.reason,
            "warnings": list(self.warnings),
        }


class _RecordingDetector:
    """The verified detector, keeping the last Detection (z range and labels for the report)."""

    def __init__(self, detector: LidarDetector) -> None:
        self.inner = detector
        self.config = detector.config  # SafetyLayer.safe_speed reads the detector's settings
        self.last: Any = None

    def detect(self, cloud: Any) -> Any:
        self.last = None
        self.last = self.inner.detect(cloud)
        return self.last


class ReplayRunner:
    """One :meth:`SafetyLayer.step` per logged frame (see the module docstring)."""

    def __init__(self, header: ReplayHeader, config: ReplayConfig | None = None) -> None:
        self.header = header
        self.config = ReplayConfig() if config is None else config
        self.detector = _RecordingDetector(LidarDetector(header.spec, DetectorConfig()))
        occlusion = header.vehicle.self_occlusion(header.sensor_to_ego, header.spec.mount_height_m)
        self.layer = SafetyLayer(
            header.spec,
            SafetyConfig.for_architecture(self.config.architecture, health_self_occlusion_m=occlusion,
                                          **({} if self.config.detection_deadline_s is None
                                             else {"detection_deadline_s": self.config.detection_deadline_s})),
            detector=self.detector,
            # offline: this machine's detection time says nothing about the vehicle's computer, so
            # the stale-frame check is off (the latency chain still budgets the declared deadline)
            clock=None,
        )
        self.sensor_xy = np.array(header.sensor_to_ego.xyz[:2], dtype=np.float64)
        self.overhang_m = header.vehicle.front_overhang_m(header.sensor_to_ego)

    def step(self, frame: ReplayFrame, control: Control | None = None) -> FrameResult:
        """Run the layer on one frame (raises :class:`ReplayLogError` only for a missing speed);
        ``control`` = the ML's command (default: it keeps driving, throttle :data:`ML_THROTTLE`)."""
        v = self.config.speed_override_mps if self.config.speed_override_mps is not None else frame.speed_mps
        if v is None:
            raise ReplayLogError(f"{frame.where}: ego.speed_mps is missing; log it or pass --speed V (m/s)")
        ego = EgoState(x_m=0.0, y_m=0.0, heading_rad=0.0, speed_mps=float(v),
                       width_m=self.header.vehicle.width_m, front_overhang_m=self.overhang_m)
        cloud = self._aligned(frame.cloud)
        proposal = self._proposal(frame, float(v))
        if control is not None:
            proposal = replace(proposal, control=control)
        self.detector.last = None  # set again if the layer's detector runs on this frame
        step = self.layer.step(frame.t_s, cloud, ego, proposal)
        return replace(self._result(frame, float(v), step), control=step.control, proposed=proposal.control)

    def _aligned(self, cloud: PointCloud) -> PointCloud:
        xyz = cloud.xyz.astype(np.float64)
        xy = self.header.sensor_to_ego.rotate_xy(xyz[:, :2])
        return PointCloud(xyz=np.column_stack([xy, xyz[:, 2]]), intensity=cloud.intensity, ring=cloud.ring,
                          ring_order=cloud.ring_order, source=cloud.source)

    def _proposal(self, frame: ReplayFrame, v: float) -> Proposal:
        dets = tuple(DetectedObject(footprint=as_polyline(fp - self.sensor_xy), object_id=i)
                     for i, fp in enumerate(frame.ml_footprints or ()))
        return Proposal(
            control=Control(throttle=ML_THROTTLE, brake=0.0, steer=0.0),
            plan=self._plan(frame.path, v),
            detections=dets,
            lanes=self._lanes(frame.lanes),
            ego_speed_mps=v,
        )

    def _plan(self, path: PlannedPath | None, v: float) -> Plan:
        """The ML plan at speed ``v``: along the logged path, else straight ahead (3 s, ≥ 1 m)."""
        if path is None:
            return Plan(target_speed_mps=v, target_lane=0, path=((0.0, 0.0), (max(3.0 * v, 1.0), 0.0)))
        xy = plan_path_xy(path, self.sensor_xy)
        return Plan(target_speed_mps=v, target_lane=0, path=tuple(map(tuple, xy.tolist())),
                    horizon_s=float(path.times_s[-1]) if len(path.times_s) else 3.0)

    def _lanes(self, lanes: dict[str, tuple[np.ndarray, np.ndarray]] | None) -> LaneEstimate | None:
        """Left-to-right boundaries: [left lane's left], ego left, ego right, [right lane's right]
        (the ego lane's own boundaries are the shared ones)."""
        if not lanes:
            return None
        shift = self.sensor_xy
        bounds = []
        if "left" in lanes:
            bounds.append(lanes["left"][0] - shift)
        bounds += [lanes["ego"][0] - shift, lanes["ego"][1] - shift]
        if "right" in lanes:
            bounds.append(lanes["right"][1] - shift)
        return LaneEstimate(boundaries=tuple(as_polyline(b) for b in bounds), ego_lane=1 if "left" in lanes else 0)

    def _result(self, frame: ReplayFrame, v: float, step: SafetyStep) -> FrameResult:
        # this frame's detection, also when the layer then refused the frame (health, deadline):
        # its points and drop warnings show why
        detection = self.detector.last
        by_label = {int(o.label): o for o in detection.obstacles} if detection is not None else {}
        views = tuple(self._view(o, v, by_label.get(int(o.label))) for o in step.verified_obstacles)
        pts, cls = self._points(detection, views)
        warnings = () if detection is None else tuple(drop_warnings(
            len(frame.cloud), detection.range_image.dropped, frame.where, n_beams=self.header.spec.n_beams,
            ring=frame.cloud.ring))
        return FrameResult(
            t_s=frame.t_s, decision=step.level, speed_mps=v, reason=step.reason, fault=step.fault,
            speed_cap_mps=float(step.speed_cap_mps), speed_capped=bool(step.speed_capped), obstacles=views,
            points_xyz=pts, point_class=cls,
            ml_footprints=tuple(fp - self.sensor_xy for fp in frame.ml_footprints or ()),
            lanes={r: (a - self.sensor_xy, b - self.sensor_xy) for r, (a, b) in frame.lanes.items()} if frame.lanes else None,
            warnings=warnings,
        )

    def _view(self, o: TrackedObstacle, v: float, raw: Any) -> ObstacleView:
        cfg = self.layer.config
        if o.seen:  # the layer does not classify covered obstacles: the same criterion, for the report
            in_zone = bool(o.ahead) and bool(is_critical(o.distance_m, v, cfg.a_brake_mps2, self.layer.latency_s,
                                                          self.overhang_m, scale=cfg.adjust_scale, offset_m=cfg.adjust_offset_m))
        else:
            in_zone = bool(o.critical)
        ground_z = -float(self.header.spec.mount_height_m)
        z_min = float(raw.z_min_m) if raw is not None else ground_z
        z_max = float(raw.z_max_m) if raw is not None else float(o.height_m) + ground_z
        return ObstacleView(
            obstacle_id=int(o.label), footprint_xy=np.asarray(o.footprint.exterior.coords, dtype=np.float64)[:-1],
            distance_m=float(o.distance_m), z_min_m=z_min, z_max_m=z_max, coverage=float(o.coverage),
            covered=bool(o.seen), zone=None if o.seen else int(o.zone), in_braking_zone=in_zone,
            triggered=in_zone and not o.seen and o.zone in (1, 2),
        )

    @staticmethod
    def _points(detection: Any, views: tuple[ObstacleView, ...]) -> tuple[np.ndarray, np.ndarray]:
        """Returns in the range image (ego-aligned, sensor origin) and their class: 0 other,
        1 ground, 2 obstacle, 3 obstacle in the braking zone."""
        if detection is None:
            return np.zeros((0, 3), np.float32), np.zeros(0, np.uint8)
        ri = detection.range_image
        valid = ri.valid
        labels = detection.labels[valid]
        cls = np.zeros(labels.shape, np.uint8)
        cls[detection.ground[valid]] = 1
        cls[labels > 0] = 2
        hot = [o.obstacle_id for o in views if o.in_braking_zone]
        if hot:
            cls[np.isin(labels, hot)] = 3
        return ri.xyz[valid].astype(np.float32), cls


def plan_path_xy(path: PlannedPath, sensor_xy: np.ndarray) -> np.ndarray:
    """The sensor's path (N, 2) in the layer's frame (ego-aligned axes, origin at the sensor now)
    from the ego origin's poses: p_i + R(yaw_i)·s − s, s = the sensor's position in the ego frame
    (m). A turning ego carries its sensor around with it; the layer sweeps its body from there."""
    x, y, yaw = path.poses[:, 0], path.poses[:, 1], path.poses[:, 2]
    c, s = np.cos(yaw), np.sin(yaw)
    sx, sy = float(sensor_xy[0]), float(sensor_xy[1])
    return np.column_stack([x + c * sx - s * sy - sx, y + s * sx + c * sy - sy])


def summarize(results: list[FrameResult]) -> dict[str, Any]:
    """The contract's ``summary`` (counts per decision) + ``first_brake_t`` (additive)."""
    counts = {d: sum(1 for r in results if r.decision == d) for d in DECISIONS}
    brakes = [r.t_s for r in results if r.decision == "brake"]
    return {"frames": len(results), **counts, "first_brake_t": brakes[0] if brakes else None}


__all__ = ["DECISIONS", "FrameResult", "ObstacleView", "REPLAY_ARCHITECTURES", "ReplayConfig", "ReplayRunner", "plan_path_xy",
           "summarize"]
