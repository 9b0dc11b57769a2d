"""The AV safety layer: verified LiDAR obstacles + fault handler + zone policy + response, and the
S2M link through Algorithm 1 (paper §Application to AVs; DESIGN.md "Safety layer"; the
behaviour is spelled out in docs/safety.md).

One :meth:`SafetyLayer.step` per control tick:

1. a new LiDAR frame (``cloud``) runs the verifiable detector; its obstacles are kept in the ego
   frame of that instant together with the ego pose. Between frames the stored footprints are
   moved by the ego's own displacement (paper Assumption "Static Obstacles").
2. fail-safes: no frame within ``frame_deadline_s`` → emergency brake ("lidar deadline"); a
   detector error → emergency brake; no ML proposal (``None``) → emergency brake (fault).
3. *unseen* = verified obstacles whose coverage by the ML detections is < ``coverage_limit``;
   an unseen obstacle ahead of the front bumper is *critical* when
   adjust(d) − overhang ≤ D_b(v) (envelope.py).
4. without S2M: the zone policy (PS: all zone 1; M2S: lanes) maps each critical obstacle to a
   response, the strongest wins; Algorithm 1 runs as Perception Simplex (no recomputation):
   a proposal that does not already respect the response is replaced by it (branch "fallback").
5. with S2M: once an unseen obstacle (zone 1 or 2) is within the braking zone plus the
   look-ahead band, guardrails (keep-out polygons, speed cap) are sent and Algorithm 1 runs with
   Ver = :func:`~synsimplex.safety.envelope.verify_plan`, recompute = the caller's callable and
   a_safe = emergency brake (``s2m_fallback="brake"``) or the step-4 response (``"response"``).
6. the speed cap v_max_safe limits the final command (intervention kind ``"speed_cap"``).

The decision is recomputed every tick (no latch).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, fields, replace
from typing import Any, Callable, Literal, Sequence

import numpy as np
import shapely
from shapely.geometry import Polygon

from synsimplex.core.actions import Check, Constraint, Decision
from synsimplex.core.arbiter import select_action
from synsimplex.lidar.sensors import LidarSpec
from synsimplex.mission.types import (
    EMERGENCY_BRAKE,
    Control,
    EgoState,
    Guardrails,
    LaneEstimate,
    Plan,
    Proposal,
)
from synsimplex.safety.coverage import coverage as coverage_of
from synsimplex.safety.envelope import (
    PATH_START_TOLERANCE_M,
    SPEED_TOLERANCE_MPS,
    PS_ADJUST_OFFSET_M,
    PS_ADJUST_SCALE,
    PS_BRAKE_DECEL_MPS2,
    PS_CONTACT_TOLERANCE_M,
    PS_CONTROL_LATENCY_S,
    PS_COVERAGE_LIMIT,
    _as_polygon,
    _check_number,
    _critical_bands,
    _plan_path,
    _plan_sweep,
    _stopping_horizon,
    _stopping_reach,
    _swept_first_hits,
    _verify_plan_validated,
    is_critical,
    speed_cap as v_max_safe_of,
    verify_plan,
)
from synsimplex.safety.zones import (
    ZONE_RESPONSE,
    LaneZones,
    Level,
    PerceptionSimplexZones,
    ZoneAssignment,
    ZonePolicy,
    strongest,
)

Branch = Literal["accepted", "recomputed", "fallback"]
SAFETY_ARCHITECTURES: tuple[str, ...] = ("ps", "ss-m2s", "ss-s2m", "ss")
_ARCH_FLAGS: dict[str, tuple[bool, bool]] = {
    "ps": (False, False),
    "ss-m2s": (True, False),
    "ss-s2m": (False, True),
    "ss": (True, True),
}


class SafetyConfigError(ValueError):
    """Invalid safety-layer configuration; the message names the field and the value."""


def _num(name: str, value: Any, *, lo: float = 0.0, lo_open: bool = False, hi: float | None = None) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise SafetyConfigError(f"SafetyConfig.{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or ((v <= lo) if lo_open else (v < lo)) or (hi is not None and v > hi):
        rng = f"{'>' if lo_open else '>='} {lo}" + (f" and <= {hi}" if hi is not None else "")
        raise SafetyConfigError(f"SafetyConfig.{name} must be finite and {rng}, got {value!r}")


@dataclass(frozen=True)
class SafetyConfig:
    """Safety-layer parameters (frozen, validated). Defaults: Perception Simplex's override
    decision (``data/sensors/apollo-lgsvl-32.json``) unless said otherwise; see docs/safety.md.

    Attributes:
        a_brake_mps2: guaranteed braking deceleration a, m/s² (PS: 7.0).
        control_latency_s: processing + actuation latency, s (PS: 0.01).
        lidar_period_s: LiDAR sweep period, s; ``None`` = ``1 / spec.rotation_hz``. The total
            latency τ = lidar_period_s + control_latency_s (DESIGN.md "Braking zone").
        coverage_limit: an obstacle is seen by the ML layer when its coverage ≥ this (PS: 0.75).
        adjust_scale, adjust_offset_m: adjust(d) = scale·d − offset (PS: 0.95, 0.1 m).
        contact_tolerance_m: Ver's minimum clearance to a keep-out polygon, m (PS: 0.1).
        use_lanes: M2S — zones from ``Proposal.lanes`` (else PS: the whole view is zone 1).
        use_s2m: S2M — guardrails + Algorithm 1 with recomputation.
        s2m_lookahead_s: S2M look-ahead band, s: the link acts once an unseen obstacle is within
            D_b(v) + s2m_lookahead_s·v (this project's choice: 2.0 s).
        s2m_fallback: a_safe when Algorithm 1 falls back: ``"response"`` (default) = the response
            the layer would give without S2M (brake / throttle release for critical obstacles, else
            the ML control, which PS's own criterion verifies safe at this state), so S2M only ever
            removes interventions; ``"brake"`` = emergency brake, also in the look-ahead band before
            any obstacle is critical (the literal reading of Algorithm 1 with a_safe = brake; it
            makes S2M more conservative than PS whenever the planner cannot replan, e.g. under the
            replay fault of Exp 2).
        keep_out_margin_m: keep-out polygons are the footprints buffered by this, m.
        keep_out_shadow_m: and extended radially (away from the sensor) by this much, m, to
            cover the occluded body behind the visible face (a vehicle length, 5.0 m).
        frame_deadline_s: fail-safe deadline since the last LiDAR frame, s; ``None`` =
            2 LiDAR periods + 0.05 s.
        h_min_m: smallest obstacle height of interest for v_max_safe, m (this project's
            default 1.0 m: a car body, an upright child); ``None`` = no detectability-based cap
            (only ``speed_cap_mps`` if set).
        speed_cap_mps: explicit speed cap, m/s (overrides the v_max_safe computation).
        speed_cap_margin_mps: above cap + margin the limiter brakes proportionally, m/s.
        speed_cap_brake_gain_per_mps: brake command per m/s above cap + margin (1/(m/s)).
        lane_margin_m, lane_origin_tolerance_m: see :class:`~synsimplex.safety.zones.LaneZones`.
        coverage_depth_tolerance_m: optional depth gate of the coverage test, m (PS: None).
        ver_step_m: arc-length sampling step of Ver's swept footprint, m.
    """

    a_brake_mps2: float = PS_BRAKE_DECEL_MPS2
    control_latency_s: float = PS_CONTROL_LATENCY_S
    lidar_period_s: float | None = None
    coverage_limit: float = PS_COVERAGE_LIMIT
    adjust_scale: float = PS_ADJUST_SCALE
    adjust_offset_m: float = PS_ADJUST_OFFSET_M
    contact_tolerance_m: float = PS_CONTACT_TOLERANCE_M
    use_lanes: bool = False
    use_s2m: bool = False
    s2m_lookahead_s: float = 2.0
    s2m_fallback: Literal["brake", "response"] = "response"
    keep_out_margin_m: float = 0.2
    keep_out_shadow_m: float = 5.0
    frame_deadline_s: float | None = None
    h_min_m: float | None = 1.0
    speed_cap_mps: float | None = None
    speed_cap_margin_mps: float = 0.5
    speed_cap_brake_gain_per_mps: float = 0.25
    lane_margin_m: float = 0.0
    lane_origin_tolerance_m: float = 1.0
    coverage_depth_tolerance_m: float | None = None
    ver_step_m: float = 0.5

    def __post_init__(self) -> None:
        _num("a_brake_mps2", self.a_brake_mps2, lo_open=True)
        _num("control_latency_s", self.control_latency_s)
        if self.lidar_period_s is not None:
            _num("lidar_period_s", self.lidar_period_s, lo_open=True)
        _num("coverage_limit", self.coverage_limit, lo_open=True, hi=1.0)
        _num("adjust_scale", self.adjust_scale, lo_open=True, hi=1.0)
        _num("adjust_offset_m", self.adjust_offset_m)
        _num("contact_tolerance_m", self.contact_tolerance_m)
        for flag in ("use_lanes", "use_s2m"):
            if not isinstance(getattr(self, flag), bool):
                raise SafetyConfigError(f"SafetyConfig.{flag} must be a bool, got {getattr(self, flag)!r}")
        _num("s2m_lookahead_s", self.s2m_lookahead_s)
        if self.s2m_fallback not in ("brake", "response"):
            raise SafetyConfigError(f"SafetyConfig.s2m_fallback must be 'brake' or 'response', got {self.s2m_fallback!r}")
        _num("keep_out_margin_m", self.keep_out_margin_m)
        _num("keep_out_shadow_m", self.keep_out_shadow_m)
        if self.frame_deadline_s is not None:
            _num("frame_deadline_s", self.frame_deadline_s, lo_open=True)
        if self.h_min_m is not None:
            _num("h_min_m", self.h_min_m, lo_open=True)
        if self.speed_cap_mps is not None:
            _num("speed_cap_mps", self.speed_cap_mps, lo_open=True)
        _num("speed_cap_margin_mps", self.speed_cap_margin_mps)
        _num("speed_cap_brake_gain_per_mps", self.speed_cap_brake_gain_per_mps)
        _num("lane_margin_m", self.lane_margin_m)
        _num("lane_origin_tolerance_m", self.lane_origin_tolerance_m)
        if self.coverage_depth_tolerance_m is not None:
            _num("coverage_depth_tolerance_m", self.coverage_depth_tolerance_m)
        _num("ver_step_m", self.ver_step_m, lo_open=True)

    @classmethod
    def for_architecture(cls, architecture: str, **overrides: Any) -> "SafetyConfig":
        """The flags of an architecture: ``"ps"`` (none), ``"ss-m2s"`` (lanes), ``"ss-s2m"``
        (S2M), ``"ss"`` (both); other fields from ``overrides``. Unknown → SafetyConfigError."""
        if architecture not in _ARCH_FLAGS:
            raise SafetyConfigError(
                f"unknown safety architecture {architecture!r}; expected one of {', '.join(SAFETY_ARCHITECTURES)}"
            )
        known = {f.name for f in fields(cls)}
        unknown = set(overrides) - known
        if unknown:
            raise SafetyConfigError(f"unknown SafetyConfig field(s) {sorted(unknown)}")
        use_lanes, use_s2m = _ARCH_FLAGS[architecture]
        return cls(**{**overrides, "use_lanes": use_lanes, "use_s2m": use_s2m})

    @property
    def architecture(self) -> str:
        """The architecture name these flags correspond to."""
        return {v: k for k, v in _ARCH_FLAGS.items()}[(self.use_lanes, self.use_s2m)]

    def lidar_period(self, spec: LidarSpec) -> float:
        """The LiDAR period used (s)."""
        return float(self.lidar_period_s) if self.lidar_period_s is not None else float(spec.period_s)

    def latency_s(self, spec: LidarSpec) -> float:
        """Total latency τ = LiDAR period + processing + actuation, s."""
        return self.lidar_period(spec) + float(self.control_latency_s)

    def deadline_s(self, spec: LidarSpec) -> float:
        """The LiDAR frame deadline, s (default 2 periods + 0.05 s)."""
        if self.frame_deadline_s is not None:
            return float(self.frame_deadline_s)
        return 2.0 * self.lidar_period(spec) + 0.05


@dataclass(frozen=True, eq=False)
class TrackedObstacle:
    """A verified obstacle at the current tick, in the current ego frame.

    Attributes:
        footprint: polygon, m (ego frame now).
        distance_m: horizontal distance sensor → footprint, m.
        coverage: by the ML detections, [0, 1].
        seen: coverage ≥ coverage_limit.
        ahead: part of the footprint lies ahead of the front bumper (braking can matter).
        zone: 1, 2 or 3 for unseen obstacles (0 = seen, not classified).
        critical: unseen, ahead and within the braking zone.
        in_band: unseen, ahead and within the braking zone + S2M look-ahead.
        height_m: top of the returns above the ground, m.
        n_points: LiDAR returns in the cluster.
        label: cluster label in its frame.
    """

    footprint: Polygon
    distance_m: float
    coverage: float
    seen: bool
    ahead: bool
    zone: int
    critical: bool
    in_band: bool
    height_m: float
    n_points: int
    label: int


@dataclass(frozen=True, eq=False)
class SafetyStep:
    """The safety layer's output for one tick (docs/interfaces.md).

    Attributes:
        control: the command to apply.
        level: obstacle response applied: ``"none"``, ``"throttle_release"`` or ``"brake"``.
        branch: Algorithm 1's branch: ``"accepted"`` (ML control passes), ``"recomputed"``
            (S2M replanned), ``"fallback"`` (the safety layer overrode).
        proposal_used: the proposal whose control is applied (None on fallback).
        verified_obstacles: every verified obstacle, tracked into the current ego frame.
        unseen: those not covered by the ML detections.
        critical: unseen obstacles ahead within the braking zone.
        guardrails: the S2M guardrails sent this tick (None if none).
        decision: the core Decision (None when a fail-safe acted before Algorithm 1).
        reason: one line: why.
        interventions: kinds applied this tick: a subset of ``("throttle_release", "brake",
            "speed_cap")`` (empty = none); ``"speed_cap"`` is counted apart from the level.
        speed_capped: the speed cap limited the command.
        speed_cap_mps: the cap in force (inf = none), m/s.
        fault: the fail-safe that fired (``"lidar deadline"``, ``"no proposal"``, ...) or None.
        zones: the zone assignment of the unseen obstacles, in their order (None if none).
        timing_ms: wall time of ``detect`` and ``decide``, ms.
    """

    control: Control
    level: Level
    branch: Branch
    proposal_used: Proposal | None
    verified_obstacles: tuple[TrackedObstacle, ...]
    unseen: tuple[TrackedObstacle, ...]
    critical: tuple[TrackedObstacle, ...]
    guardrails: Guardrails | None
    decision: Decision | None
    reason: str
    interventions: tuple[str, ...] = ()
    speed_capped: bool = False
    speed_cap_mps: float = math.inf
    fault: str | None = None
    zones: ZoneAssignment | None = None
    timing_ms: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class LayerState:
    """The state x handed to Algorithm 1's callables (for logs and custom verifiers)."""

    t_s: float
    ego: EgoState
    unseen: tuple[TrackedObstacle, ...]
    critical: tuple[TrackedObstacle, ...]
    required_level: Level
    speed_cap_mps: float


@dataclass(frozen=True, eq=False)
class _Frame:
    footprints: tuple[Polygon, ...]
    heights_m: tuple[float, ...]
    n_points: tuple[int, ...]
    labels: tuple[int, ...]
    pose: tuple[float, float, float]
    t_s: float


_ORIGIN = shapely.points(0.0, 0.0)  # the sensor, ego frame (geometries are immutable)


def _check_ego(ego: Any) -> EgoState:
    if not isinstance(ego, EgoState):
        raise TypeError(f"SafetyLayer.step: ego must be an EgoState, got {type(ego).__name__}")
    for name in ("x_m", "y_m", "heading_rad", "speed_mps", "length_m", "width_m", "front_overhang_m"):
        v = getattr(ego, name)
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v):
            raise ValueError(f"EgoState.{name} must be a finite number, got {v!r}")
    if ego.speed_mps < 0:
        raise ValueError(f"EgoState.speed_mps must be >= 0, got {ego.speed_mps!r}")
    if ego.length_m <= 0 or ego.width_m <= 0:
        raise ValueError(f"EgoState length_m/width_m must be > 0, got {ego.length_m!r}/{ego.width_m!r}")
    return ego


def relative_transform(
    footprints: tuple[Polygon, ...], pose_then: tuple[float, float, float], pose_now: tuple[float, float, float]
) -> list[Polygon]:
    """Move ego-frame polygons from the frame at ``pose_then`` to the frame at ``pose_now`` (poses
    = world x, y (m), heading (rad) of the ego-frame origin): p_now = R(−h1)(R(h0)·p + t0 − t1)."""
    x0, y0, h0 = pose_then
    x1, y1, h1 = pose_now
    if (x0, y0, h0) == (x1, y1, h1) or not footprints:
        return list(footprints)
    dh = h0 - h1
    c, s = math.cos(dh), math.sin(dh)
    c1, s1 = math.cos(h1), math.sin(h1)
    dx, dy = x0 - x1, y0 - y1
    tx, ty = c1 * dx + s1 * dy, -s1 * dx + c1 * dy
    rot = np.array([[c, -s], [s, c]])
    shift = np.array([tx, ty])
    return list(shapely.transform(np.asarray(footprints, dtype=object), lambda xy: xy @ rot.T + shift))


def keep_out_polygon(footprint: Polygon, margin_m: float, shadow_m: float) -> Polygon:
    """Keep-out region of a verified obstacle (ego frame, m): the convex hull of the footprint and
    its copy pushed radially away from the sensor by ``shadow_m`` (the occluded part behind the
    visible face), buffered by ``margin_m``."""
    pts = np.asarray(footprint.exterior.coords, dtype=np.float64)
    if shadow_m > 0:
        r = np.hypot(pts[:, 0], pts[:, 1])
        r = np.where(r > 1e-9, r, 1.0)
        pts = np.vstack([pts, pts + pts / r[:, None] * shadow_m])
    hull = shapely.convex_hull(shapely.multipoints(pts))
    return hull.buffer(margin_m) if margin_m > 0 else hull


def keep_out_polygons(footprints: Sequence[Polygon], margin_m: float, shadow_m: float) -> list[Polygon]:
    """:func:`keep_out_polygon` of every footprint, with one vectorised shapely call per step
    (same points in the same order per polygon, so the same hulls and buffers)."""
    if not footprints:
        return []
    rings = shapely.get_exterior_ring(np.asarray(footprints, dtype=object))
    if shapely.get_num_coordinates(rings).min() < 2:  # degenerate input: one by one
        return [keep_out_polygon(fp, margin_m, shadow_m) for fp in footprints]
    pts, idx = shapely.get_coordinates(rings, return_index=True)
    if shadow_m > 0:
        r = np.hypot(pts[:, 0], pts[:, 1])
        r = np.where(r > 1e-9, r, 1.0)
        # per polygon: its vertices, then their pushed copies (the per-polygon vstack order)
        order = np.argsort(np.concatenate([idx, idx]), kind="stable")
        pts = np.vstack([pts, pts + pts / r[:, None] * shadow_m])[order]
        idx = np.concatenate([idx, idx])[order]
    # a linestring is only a cheap container of the points for the hull (GEOS takes the hull of
    # the same coordinate list as for a multipoint, without building one Point per vertex)
    hulls = shapely.convex_hull(shapely.linestrings(pts, indices=idx))
    # quad_segs=16: the default of Polygon.buffer, which the per-polygon version used
    return list(shapely.buffer(hulls, margin_m, quad_segs=16) if margin_m > 0 else hulls)


def _polylines(polygons: Sequence[Polygon]) -> tuple:
    """Exterior rings (without the closing vertex) as tuple-of-tuples polylines (= ``as_polyline``
    of each ring's coordinates), converted in one pass."""
    if not polygons:
        return ()
    rings = shapely.get_exterior_ring(np.asarray(polygons, dtype=object))
    pts = shapely.get_coordinates(rings)
    xs, ys = pts[:, 0].tolist(), pts[:, 1].tolist()
    out, start = [], 0
    for n in shapely.get_num_coordinates(rings).tolist():
        if not n:  # no exterior ring (a degenerate hull): no polyline, as before
            continue
        end = start + n - 1  # each ring's closing vertex
        out.append(tuple(zip(xs[start:end], ys[start:end])))
        start = end + 1
    return tuple(out)


def _safe_proposal(control: Control, ego: EgoState, why: str) -> Proposal:
    return Proposal(
        control=control,
        plan=Plan(target_speed_mps=0.0, target_lane=int(ego.lane_index), path=((0.0, 0.0),), horizon_s=0.0),
        meta={"source": "safety", "why": why},
    )


def _meets(control: Control, level: str) -> bool:
    """Does ``control`` already respect the response ``level``?"""
    if level == "brake":
        return control.throttle == 0.0 and control.brake >= 1.0
    if level == "throttle_release":
        return control.throttle == 0.0
    return True


def response_control(level: str, ml_control: Control | None) -> Control:
    """The safety layer's command for a response level: brake = EMERGENCY_BRAKE; throttle release
    = throttle 0 with the ML's own brake and steering (the layer adds no brake)."""
    if level == "brake" or ml_control is None:
        return EMERGENCY_BRAKE
    if level == "throttle_release":
        return Control(throttle=0.0, brake=ml_control.brake, steer=ml_control.steer)
    return ml_control


class SafetyLayer:
    """The AV safety layer (paper §Application to AVs, "Safety Layer"; docs/safety.md).

    Args:
        spec: the LiDAR of the safety layer.
        config: :class:`SafetyConfig` (default: Perception Simplex).
        detector: anything with ``detect(cloud) -> Detection`` (``.obstacles`` with
            ``footprint``, ``z_max_m``, ``n_points``, ``label``); default
            ``LidarDetector(spec)`` with the ``verified`` ground method.
        zone_policy: override the zone policy (default from ``config.use_lanes``).
    """

    def __init__(
        self,
        spec: LidarSpec,
        config: SafetyConfig | None = None,
        detector: Any | None = None,
        *,
        zone_policy: ZonePolicy | None = None,
    ) -> None:
        if not isinstance(spec, LidarSpec):
            raise TypeError(f"SafetyLayer needs a LidarSpec, got {type(spec).__name__}")
        self.spec = spec
        self.config = SafetyConfig() if config is None else config
        if not isinstance(self.config, SafetyConfig):
            raise TypeError(f"SafetyLayer config must be a SafetyConfig, got {type(self.config).__name__}")
        if detector is None:
            from synsimplex.lidar.pipeline import DetectorConfig, LidarDetector

            detector = LidarDetector(spec, DetectorConfig(ground_method="verified"))
        if not callable(getattr(detector, "detect", None)):
            raise TypeError(f"SafetyLayer detector must have a detect(cloud) method, got {type(detector).__name__}")
        self.detector = detector
        if zone_policy is None:
            zone_policy = (
                LaneZones(margin_m=self.config.lane_margin_m, origin_tolerance_m=self.config.lane_origin_tolerance_m)
                if self.config.use_lanes
                else PerceptionSimplexZones()
            )
        self.zone_policy = zone_policy
        self.latency_s = self.config.latency_s(spec)
        self.deadline_s = self.config.deadline_s(spec)
        self._safe_speed: dict[float, Any] = {}
        self.speed_cap_mps = math.inf
        self.reset()

    def safe_speed(self, front_overhang_m: float) -> Any:
        """The speed cap for an ego with this front overhang (m): ``config.speed_cap_mps`` if
        set, else v_max_safe (a ``SafeSpeed`` with its terms) for ``config.h_min_m``, else inf.
        Computed once per overhang with the detector's ground/cluster settings."""
        cfg = self.config
        if cfg.speed_cap_mps is not None:
            return float(cfg.speed_cap_mps)
        if cfg.h_min_m is None:
            return math.inf
        key = float(front_overhang_m)
        if key not in self._safe_speed:
            det_cfg = getattr(self.detector, "config", None)
            kw: dict[str, Any] = {}
            for name, arg in (("ground_angle_deg", "ground_angle_deg"), ("ground_method", "ground_method"),
                              ("beta_deg", "beta_deg"), ("min_cluster_size", "min_points")):
                if det_cfg is not None and hasattr(det_cfg, name):
                    kw[arg] = getattr(det_cfg, name)
            # same τ as the braking zone: spec period (or the configured one) + control latency
            own_period = cfg.lidar_period_s is None
            self._safe_speed[key] = v_max_safe_of(
                self.spec, cfg.h_min_m, cfg.a_brake_mps2,
                cfg.control_latency_s if own_period else self.latency_s,
                front_overhang_m=key, scale=cfg.adjust_scale, offset_m=cfg.adjust_offset_m,
                include_period=own_period, **kw,
            )
        return self._safe_speed[key]

    def _cap_for(self, ego: EgoState) -> float:
        s = self.safe_speed(ego.front_overhang_m)
        return float(s) if isinstance(s, (int, float)) else float(s.v_max_mps)

    def reset(self) -> None:
        """Forget the stored frame (a new episode)."""
        self._frame: _Frame | None = None
        self._last_t: float | None = None
        self._keep_out_cache: dict[int, tuple[Polygon, Polygon]] = {}
        self._clear_cache: dict[int, tuple[Any, Any, dict[int, bool]]] = {}
        self._ver_numbers: tuple[Any, float, tuple[float, ...] | None] | None = None

    def _ver_constants(self) -> tuple[float, ...] | None:
        """Ver's configuration numbers (a, τ, contact tolerance, step, scale, offset) validated
        once per config / latency with verify_plan's own checks; None if one fails (every call
        then goes through the public verify_plan, which raises its error)."""
        cfg = self.config
        cached = self._ver_numbers
        if cached is not None and cached[0] is cfg and cached[1] == self.latency_s:
            return cached[2]
        try:
            consts: tuple[float, ...] | None = (
                _check_number("a_brake_mps2", cfg.a_brake_mps2, lo_open=True),
                _check_number("latency_s", self.latency_s),
                _check_number("contact_tolerance_m", cfg.contact_tolerance_m),
                _check_number("step_m", cfg.ver_step_m, lo_open=True),
                _check_number("scale", cfg.adjust_scale, lo_open=True),
                _check_number("offset_m", cfg.adjust_offset_m),
            )
        except ValueError:
            consts = None
        self._ver_numbers = (cfg, self.latency_s, consts)
        return consts

    def _ver_fast(self, ego: EgoState, cap: float, lookahead_m: float) -> tuple[float, ...] | None:
        """The validated numbers of one Ver call (cap, v_ego, oh, lookahead + the constants), or
        None when one of them would fail verify_plan's checks (then the public path is taken)."""
        consts = self._ver_constants()
        if consts is None:
            return None
        oh = float(ego.front_overhang_m)
        la = float(lookahead_m)
        # (ego speed: finite and >= 0 by _check_ego; cap: inf or finite)
        if not (oh >= 0.0 and 0.0 <= la < math.inf and cap >= 0.0):
            return None
        return (float(cap), float(ego.speed_mps), oh, la) + consts

    def _keep_outs(self, obstacles: Sequence[TrackedObstacle]) -> list[Polygon]:
        """Keep-out polygons of ``obstacles`` (:func:`keep_out_polygon`), each computed once per
        tick (cached by footprint object; the cache is cleared at every :meth:`step`)."""
        cfg = self.config
        cache = self._keep_out_cache
        missing = [o.footprint for o in obstacles if id(o.footprint) not in cache]
        if missing:
            for fp, poly in zip(missing, keep_out_polygons(missing, cfg.keep_out_margin_m, cfg.keep_out_shadow_m)):
                cache[id(fp)] = (fp, poly)  # the footprint is held so that its id stays unique
        return [cache[id(o.footprint)][1] for o in obstacles]

    # -- helpers -----------------------------------------------------------------------------

    def _ingest(self, t_s: float, cloud: Any, ego: EgoState) -> None:
        detection = self.detector.detect(cloud)
        ground_z = -float(self.spec.mount_height_m)
        fps, hs, ns, ls = [], [], [], []
        for o in detection.obstacles:
            fp = o.footprint
            if not isinstance(fp, Polygon) or fp.is_empty:
                raise ValueError(f"detector returned an obstacle without a polygon footprint: {fp!r}")
            fps.append(fp)
            hs.append(float(o.z_max_m) - ground_z)
            ns.append(int(o.n_points))
            ls.append(int(o.label))
        self._frame = _Frame(tuple(fps), tuple(hs), tuple(ns), tuple(ls), (ego.x_m, ego.y_m, ego.heading_rad), t_s)

    def _fail(self, t_s: float, fault: str, reason: str, obstacles: Any, timing: dict) -> SafetyStep:
        obstacles = tuple(obstacles)
        return SafetyStep(
            control=EMERGENCY_BRAKE,
            level="brake",
            branch="fallback",
            proposal_used=None,
            verified_obstacles=obstacles,
            unseen=tuple(o for o in obstacles if not o.seen),
            critical=(),
            guardrails=None,
            decision=None,
            reason=reason,
            interventions=("brake",),
            speed_cap_mps=self.speed_cap_mps,
            fault=fault,
            timing_ms=timing,
        )

    @staticmethod
    def _detections(proposal: Proposal) -> tuple[list[Any], list[str]]:
        good, bad = [], []
        for k, det in enumerate(proposal.detections or ()):
            try:
                pts = np.asarray(getattr(det, "footprint", det), dtype=np.float64)
                if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 1 or not np.all(np.isfinite(pts)):
                    raise ValueError
            except (TypeError, ValueError):
                bad.append(f"detection {k} ignored (malformed footprint)")
                continue
            good.append(pts)
        return good, bad

    # -- the tick ----------------------------------------------------------------------------

    def step(
        self,
        t_s: float,
        cloud: Any | None,
        ego: EgoState,
        proposal: Proposal | None,
        recompute: Callable[[Guardrails], Proposal | None] | None = None,
    ) -> SafetyStep:
        """One control tick (docs/interfaces.md "Safety-layer behaviour"; docs/safety.md).

        Args:
            t_s: simulation time, s (non-decreasing).
            cloud: a new LiDAR sweep (PointCloud, or a RangeImage in the detector's layout) or None (no new frame this tick).
            ego: the ego's state (world pose of the ego-frame origin, speed, body size).
            proposal: the ML layer's proposal; None = the ML layer raised / produced nothing.
            recompute: S2M: ``recompute(guardrails) -> Proposal | None`` (e.g. a bound
                ``MissionLayer.recompute``); None = no recomputation possible.
        """
        if isinstance(t_s, bool) or not isinstance(t_s, (int, float, np.integer, np.floating)) or not math.isfinite(t_s):
            raise ValueError(f"SafetyLayer.step: t_s must be a finite number, got {t_s!r}")
        t_s = float(t_s)
        if self._last_t is not None and t_s < self._last_t:
            raise ValueError(f"SafetyLayer.step: t_s must not decrease (got {t_s!r} after {self._last_t!r})")
        self._last_t = t_s
        self._keep_out_cache = {}
        self._clear_cache = {}
        ego = _check_ego(ego)
        cfg = self.config
        timing: dict[str, float] = {}
        self.speed_cap_mps = self._cap_for(ego)

        # 1. new LiDAR frame
        if cloud is not None:
            t0 = time.perf_counter()
            try:
                self._ingest(t_s, cloud, ego)
            except Exception as exc:  # the safety layer's own sensor path failed: fail safe
                timing["detect"] = (time.perf_counter() - t0) * 1e3
                tracked = self._track(ego, ())
                return self._fail(
                    t_s, "lidar error", f"LiDAR frame rejected ({type(exc).__name__}: {exc}): emergency brake", tracked, timing
                )
            timing["detect"] = (time.perf_counter() - t0) * 1e3

        t1 = time.perf_counter()
        # 2. fail-safe: LiDAR deadline
        if self._frame is None:
            return self._fail(t_s, "lidar deadline", "lidar deadline: no LiDAR frame received yet", (), timing)
        age = t_s - self._frame.t_s
        if age > self.deadline_s:
            tracked = self._track(ego, ())
            return self._fail(
                t_s, "lidar deadline", f"lidar deadline: last frame {age:.3f} s ago (> {self.deadline_s:.3f} s)", tracked, timing
            )

        # 3. fail-safe: no ML proposal
        if proposal is not None and not isinstance(proposal, Proposal):
            tracked = self._track(ego, ())
            return self._fail(
                t_s, "bad proposal", f"ML proposal is a {type(proposal).__name__}, not a Proposal: emergency brake", tracked, timing
            )
        detections, notes = self._detections(proposal) if proposal is not None else ([], [])
        fields_of = self._track_fields(ego, detections)
        a_safe = _safe_proposal(EMERGENCY_BRAKE, ego, "a_safe")
        if proposal is None:
            tracked = [TrackedObstacle(fp, d, c, seen, ahead, 0, False, False, h, n, lab)
                       for fp, d, c, seen, ahead, h, n, lab in fields_of]
            state = LayerState(t_s, ego, tuple(o for o in tracked if not o.seen), (), "brake", self.speed_cap_mps)
            decision = select_action(state, None, lambda s, a: False, None, a_safe)
            timing["decide"] = (time.perf_counter() - t1) * 1e3
            step = self._fail(t_s, "no proposal", "no ML proposal (the ML layer raised or returned nothing): emergency brake", tracked, timing)
            return replace(step, decision=decision)

        # 4. zones of the unseen obstacles (all of them: S2M keep-outs include obstacles beside
        # the ego); criticality only for those ahead of the front bumper
        v = float(ego.speed_mps)
        oh = float(ego.front_overhang_m)
        idx_unseen = [i for i, f in enumerate(fields_of) if not f[3]]
        zones: ZoneAssignment | None = None
        # (zone, critical, in_band) of the unseen obstacles; seen ones keep (0, False, False)
        status: dict[int, tuple[int, bool, bool]] = {}
        if idx_unseen:
            # the lanes are the only ML output used for zoning (the admissible M2S input)
            lanes: LaneEstimate | None = proposal.lanes if cfg.use_lanes else None
            zones = self._classify([fields_of[i][0] for i in idx_unseen], lanes)
            lookahead = cfg.s2m_lookahead_s * v if cfg.use_s2m else 0.0
            # criticality of every unseen obstacle ahead, both bands:
            # the braking zone (no look-ahead), and + the S2M look-ahead band
            idx_ahead = [i for i in idx_unseen if fields_of[i][4]]
            crit_of: dict[int, tuple[bool, bool]] = {}
            if idx_ahead:
                dists = [fields_of[i][1] for i in idx_ahead]
                consts = self._ver_constants()
                if consts is not None and oh >= 0.0 and 0.0 <= lookahead < math.inf and all(0.0 <= d < math.inf for d in dists):
                    a, tau, _tol, _step, sc, off = consts
                    crit_of = dict(zip(idx_ahead, _critical_bands(dists, v, a, tau, oh, lookahead, sc, off)))
                else:  # a number is_critical rejects: its error
                    bands = is_critical(
                        np.array(dists, dtype=np.float64)[None, :], v, cfg.a_brake_mps2, self.latency_s, oh,
                        np.array([[0.0], [lookahead]]), scale=cfg.adjust_scale, offset_m=cfg.adjust_offset_m,
                    )
                    crit_of = {i: (bool(c), bool(b)) for i, c, b in zip(idx_ahead, bands[0], bands[1])}
            for i, z in zip(idx_unseen, zones.zones):
                crit, band = crit_of.get(i, (False, False))
                status[i] = (int(z), crit, band)
        tracked = []
        for i, (fp, d, c, seen, ahead, h, n, lab) in enumerate(fields_of):
            zone, crit, band = status.get(i, (0, False, False))
            tracked.append(TrackedObstacle(fp, d, c, seen, ahead, zone, crit, band, h, n, lab))
        if idx_unseen and cfg.use_lanes:
            tracked, zones = self._promote_entered(tracked, zones, idx_unseen, proposal, ego)
        tracked_t = tuple(tracked)
        unseen = tuple(o for o in tracked_t if not o.seen)
        critical = tuple(o for o in tracked_t if o.critical)
        required = strongest([ZONE_RESPONSE[o.zone] for o in critical])
        state = LayerState(t_s, ego, unseen, critical, required, self.speed_cap_mps)

        guardrails: Guardrails | None = None
        s2m_obstacles = [o for o in unseen if o.zone in (1, 2)]
        s2m_trigger = cfg.use_s2m and any(o.in_band for o in s2m_obstacles)
        # (critical ⊂ in_band, so with S2M every critical zone-1/2 obstacle goes through Algorithm 1
        # with Ver; zone-3 obstacles are never keep-outs and need no response)
        if s2m_trigger:
            if cfg.s2m_fallback == "brake":
                s2m_safe, s2m_level = a_safe, "brake"
            elif not self._plan_clear(proposal, ego, s2m_obstacles):
                # "response", but the ML plan itself enters an unseen obstacle within the
                # stopping horizon (no look-ahead): only the brake is in S(x)
                s2m_safe, s2m_level = a_safe, "brake"
            else:  # "response": what the layer does without S2M (PS / M2S zone response)
                s2m_safe = _safe_proposal(response_control(required, proposal.control), ego, f"zone response: {required}")
                s2m_level = required
            decision, guardrails = self._s2m(state, proposal, recompute, s2m_obstacles, s2m_safe)
            level = s2m_level if decision.branch == "fallback" else "none"
        else:
            safe = _safe_proposal(response_control(required, proposal.control), ego, f"zone response: {required}")

            def verify_response(_state: LayerState, action: Any) -> Check:
                if not isinstance(action, Proposal):
                    return Check(False)
                if _meets(action.control, required):
                    return Check(True)
                return Check(False, (Constraint("braking_zone", f"unseen critical obstacle requires {required}", required),))

            decision = select_action(state, proposal, verify_response, None, safe)
            level = required if decision.branch == "fallback" else "none"

        chosen: Proposal = decision.action
        control = chosen.control
        proposal_used = None if decision.branch == "fallback" else chosen

        # 6. speed cap (on the plan whose control is applied; the ML's own plan on a fallback)
        capped, control, cap_note = self._limit_speed(control, v, (proposal_used or proposal).plan)
        interventions = tuple(k for k in (level if level != "none" else None, "speed_cap" if capped else None) if k)
        timing["decide"] = (time.perf_counter() - t1) * 1e3

        parts = [self._explain(decision, level, critical, zones, s2m_trigger)]
        if cap_note:
            parts.append(cap_note)
        parts.extend(notes)
        return SafetyStep(
            control=control,
            level=level,
            branch=decision.branch,
            proposal_used=proposal_used,
            verified_obstacles=tracked_t,
            unseen=unseen,
            critical=critical,
            guardrails=guardrails,
            decision=decision,
            reason="; ".join(parts),
            interventions=interventions,
            speed_capped=capped,
            speed_cap_mps=self.speed_cap_mps,
            fault=None,
            zones=zones,
            timing_ms=timing,
        )

    def _classify(self, footprints: list[Polygon], lanes: LaneEstimate | None) -> ZoneAssignment:
        """The zone policy's answer; any failure of the policy (or a wrong answer length) falls
        back to Perception Simplex zones (everything zone 1) — the safe default."""
        try:
            zones = self.zone_policy.classify(footprints, lanes)
            if len(zones.zones) != len(footprints) or any(z not in ZONE_RESPONSE for z in zones.zones):
                raise ValueError(f"returned zones {zones.zones!r} for {len(footprints)} obstacles")
            return zones
        except Exception as exc:  # a zone policy must never disable the layer: PS behaviour
            return ZoneAssignment(
                (1,) * len(footprints), False, f"zone policy failed ({type(exc).__name__}: {exc}): PS fallback (zone 1)"
            )

    def _track(self, ego: EgoState, detections: list[Any]) -> list[TrackedObstacle]:
        """The stored frame's obstacles in the current ego frame, with coverage and 'ahead'."""
        return [TrackedObstacle(fp, d, c, seen, ahead, 0, False, False, h, n, lab)
                for fp, d, c, seen, ahead, h, n, lab in self._track_fields(ego, detections)]

    def _track_fields(self, ego: EgoState, detections: list[Any]) -> list[tuple]:
        """:meth:`_track`'s obstacles as field tuples (footprint, distance_m, coverage, seen,
        ahead, height_m, n_points, label): the tick builds each TrackedObstacle once, with its
        zone and criticality."""
        frame = self._frame
        if frame is None or not frame.footprints:
            return []
        cfg = self.config
        fps = relative_transform(frame.footprints, frame.pose, (ego.x_m, ego.y_m, ego.heading_rad))
        geoms = np.asarray(fps, dtype=object)
        dist = shapely.distance(geoms, _ORIGIN).tolist()
        x_max = shapely.bounds(geoms)[:, 2].tolist()
        oh = ego.front_overhang_m
        limit = cfg.coverage_limit
        out = []
        for k, fp in enumerate(fps):
            cov = float(coverage_of(fp, detections, depth_tolerance_m=cfg.coverage_depth_tolerance_m)) if detections else 0.0
            out.append((fp, dist[k], cov, bool(cov >= limit), bool(x_max[k] > oh), frame.heights_m[k], frame.n_points[k],
                        frame.labels[k]))
        return out

    def _plan_clear(self, proposal: Proposal, ego: EgoState, obstacles: Sequence[TrackedObstacle]) -> bool:
        """Ver with no look-ahead: the ML plan's swept footprint over the stopping horizon keeps
        clear of the keep-outs of ``obstacles`` (the speed cap is enforced separately).

        Ver's hits are per keep-out, so the verdict on a set is the AND of the verdicts on its
        members: the plan's sweep and each keep-out's verdict are computed once per tick and
        shared by every call (the zone promotion and the S2M response check)."""
        if not obstacles:
            return True
        cfg = self.config
        polys = self._keep_outs(obstacles)
        nums = self._ver_fast(ego, math.inf, 0.0)
        if nums is None:
            try:
                ok, _why = verify_plan(
                    proposal.plan, ego, polys, math.inf, cfg.a_brake_mps2, self.latency_s,
                    lookahead_m=0.0, contact_tolerance_m=cfg.contact_tolerance_m,
                    scale=cfg.adjust_scale, offset_m=cfg.adjust_offset_m, step_m=cfg.ver_step_m,
                )
            except Exception:  # an unverifiable plan is not clear
                return False
            return bool(ok)
        try:
            plan = proposal.plan
            entry = self._clear_cache.get(id(plan))
            if entry is None:
                entry = (plan, self._clear_sweep(plan, ego, nums), {})
                self._clear_cache[id(plan)] = entry  # the plan is held so that its id stays unique
            _plan, pairs, verdicts = entry
            if pairs is None:  # the plan itself fails Ver (or cannot be verified)
                return False
            missing = list({id(p): p for p in polys if id(p) not in verdicts}.values())
            if missing:
                geoms = []
                for p in missing:
                    try:
                        geoms.append(_as_polygon(p, 0))
                    except Exception:  # verify_plan raises on this keep-out: not clear
                        verdicts[id(p)] = False
                        geoms.append(None)
                good = [(p, g) for p, g in zip(missing, geoms) if g is not None]
                if good:
                    hit = _swept_first_hits(pairs, np.asarray([g for _p, g in good], dtype=object), nums[6]) >= 0
                    for (p, _g), h in zip(good, hit):
                        verdicts[id(p)] = not bool(h)
            return all(verdicts[id(p)] for p in polys)
        except Exception:  # an unverifiable plan is not clear
            return False

    @staticmethod
    def _clear_sweep(plan: Any, ego: EgoState, nums: tuple[float, ...]) -> np.ndarray | None:
        """The corner pairs of the plan's swept footprint over the stopping horizon with no
        look-ahead and no speed cap (verify_plan's steps), or None if the plan fails on its own."""
        cap, v_ego, oh, la, a, tau, _tol, step, sc, off = nums
        if not isinstance(plan, Plan):
            raise TypeError(f"verify_plan: plan must be a Plan, got {type(plan).__name__}")
        pts = _plan_path(plan, cap, PATH_START_TOLERANCE_M, SPEED_TOLERANCE_MPS)
        if not isinstance(pts, np.ndarray):
            return None
        v = max(v_ego, float(plan.target_speed_mps))
        horizon = _stopping_horizon(_stopping_reach(v, a, tau, oh, la), oh, sc, off)
        return _plan_sweep(pts, horizon, step, ego.length_m, ego.width_m, oh)[1]

    def _promote_entered(
        self,
        tracked: list[TrackedObstacle],
        zones: ZoneAssignment,
        idx_unseen: list[int],
        proposal: Proposal,
        ego: EgoState,
    ) -> tuple[list[TrackedObstacle], ZoneAssignment]:
        """M2S zones assume the ego stays in its lane. When the action being checked (the ML
        plan) sweeps a critical zone-2/3 obstacle within the stopping horizon, that obstacle is in
        the ego's path: it becomes zone 1 (brake). The plan is the action under verification, not
        an M2S input, so this reads no further ML output (docs/safety.md "Zones")."""
        promoted = []
        # keep-outs of every candidate in one batch (each _plan_clear below then hits the cache)
        self._keep_outs([tracked[i] for i in idx_unseen if tracked[i].critical and tracked[i].zone in (2, 3)])
        for i in idx_unseen:
            o = tracked[i]
            if o.critical and o.zone in (2, 3) and not self._plan_clear(proposal, ego, [o]):
                tracked[i] = replace(o, zone=1)
                promoted.append(i)
        if not promoted:
            return tracked, zones
        new_zones = tuple(tracked[i].zone for i in idx_unseen)
        note = f"{len(promoted)} zone-2/3 obstacle(s) in the ML plan's path -> zone 1"
        return tracked, replace(zones, zones=new_zones, reason=f"{zones.reason}; {note}" if zones.reason else note)

    def _s2m(
        self,
        state: LayerState,
        proposal: Proposal,
        recompute: Callable[[Guardrails], Proposal | None] | None,
        obstacles: list[TrackedObstacle],
        a_safe: Proposal,
    ) -> tuple[Decision, Guardrails]:
        """Algorithm 1 with Ver = verify_plan over the keep-outs of the unseen zone-1/2 obstacles."""
        cfg = self.config
        ego = state.ego
        v = float(ego.speed_mps)
        lookahead = cfg.s2m_lookahead_s * v
        # keep-outs: every unseen zone-1/2 obstacle (Ver only looks within its stopping horizon)
        polys = self._keep_outs(obstacles)
        guardrails = Guardrails(
            keep_out=_polylines(polys),
            speed_cap_mps=self.speed_cap_mps,
            reason=f"{sum(o.in_band for o in obstacles)} unseen verified obstacle(s) within the braking zone + {cfg.s2m_lookahead_s:g} s look-ahead",
        )

        nums = self._ver_fast(ego, self.speed_cap_mps, lookahead)
        ver_polys = None
        if nums is not None:
            try:
                ver_polys = np.asarray([_as_polygon(p, i) for i, p in enumerate(polys)], dtype=object)
            except Exception:  # verify_plan raises its own error on this keep-out (below)
                ver_polys = None

        def verify(_state: LayerState, action: Any) -> Check:
            if not isinstance(action, Proposal):
                return Check(False, (Constraint("proposal", f"not a Proposal: {type(action).__name__}"),))
            if ver_polys is not None:
                cap, v_ego, oh, la, a, tau, tol, step, sc, off = nums
                ok, why = _verify_plan_validated(
                    action.plan, v_ego, ego.length_m, ego.width_m, oh, ver_polys, cap, a, tau, la, tol, step, sc, off
                )
            else:
                ok, why = verify_plan(
                    action.plan, ego, polys, self.speed_cap_mps, cfg.a_brake_mps2, self.latency_s,
                    lookahead_m=lookahead, contact_tolerance_m=cfg.contact_tolerance_m,
                    scale=cfg.adjust_scale, offset_m=cfg.adjust_offset_m, step_m=cfg.ver_step_m,
                )
            return Check(True) if ok else Check(False, (Constraint("ver_plan", why),))

        rc = None if recompute is None else (lambda _s, g: recompute(g))
        decision = select_action(state, proposal, verify, rc, a_safe, lambda _s, _a: guardrails)
        return decision, guardrails

    def _limit_speed(self, control: Control, v: float, plan: Plan | None) -> tuple[bool, Control, str]:
        """Speed governor: throttle 0 when v > cap (or the plan asks for more than the cap and
        v ≥ cap − margin); above cap + margin a proportional brake (DESIGN.md "Speed cap")."""
        cfg = self.config
        cap = self.speed_cap_mps
        if not math.isfinite(cap) or (control.throttle == 0.0 and control.brake >= 1.0):
            return False, control, ""
        target = plan.target_speed_mps if plan is not None else 0.0
        plan_over = target > cap
        over = v > cap or (plan_over and v >= cap - cfg.speed_cap_margin_mps)
        note = f"plan target {target:.2f} m/s > speed cap {cap:.2f} m/s" if plan_over else ""
        if not over:
            return False, control, note
        brake = control.brake
        if v > cap + cfg.speed_cap_margin_mps:
            brake = max(brake, min(1.0, cfg.speed_cap_brake_gain_per_mps * (v - cap - cfg.speed_cap_margin_mps)))
        new = Control(throttle=0.0, brake=brake, steer=control.steer)
        if new == control:
            return False, control, note
        msg = f"speed_cap: {v:.2f} m/s vs cap {cap:.2f} m/s -> throttle 0" + (f", brake {brake:.2f}" if brake > control.brake else "")
        return True, new, msg if not note else f"{msg} ({note})"

    def _explain(self, decision: Decision, level: str, critical: tuple, zones: ZoneAssignment | None, s2m: bool) -> str:
        if s2m:
            return f"S2M {decision.branch}: {decision.reason}" + (f" -> {level}" if level != "none" else "")
        if decision.branch == "accepted":
            if critical:
                return f"{len(critical)} unseen critical obstacle(s); ML control already respects the response"
            return "no unseen critical obstacle"
        zone_note = f" ({zones.reason})" if zones is not None else ""
        return f"{len(critical)} unseen critical obstacle(s) -> {level}{zone_note}"


__all__ = [
    "LayerState",
    "SAFETY_ARCHITECTURES",
    "SafetyConfig",
    "SafetyConfigError",
    "SafetyLayer",
    "SafetyStep",
    "TrackedObstacle",
    "keep_out_polygon",
    "keep_out_polygons",
    "relative_transform",
    "response_control",
]
