"""The AV safety layer: verified LiDAR obstacles + fault handler + zone policy + response, and the
S2M link through Algorithm 1 (paper §Application to AVs; docs/safety.md spells out the behaviour).

One :meth:`SafetyLayer.step` per control tick, as a short sequence of named stages (each a method,
testable alone):

1. :meth:`~SafetyLayer._begin_tick` — validate time and ego state, reset the per-tick caches.
2. :meth:`~SafetyLayer._sense` — a new LiDAR frame runs the verifiable detector; its obstacles
   are kept with the ego pose (between frames they are moved by the ego's own motion, paper
   Assumption "Static Obstacles"; tracking.py). A detector error → emergency brake.
3. :meth:`~SafetyLayer._check_deadline` — no frame within ``frame_deadline_s`` → emergency brake.
4. :meth:`~SafetyLayer._check_proposal` — no ML proposal / not a Proposal → emergency brake.
5. :meth:`~SafetyLayer._assess` — coverage (unseen = coverage < ``coverage_limit``), zones,
   criticality (one path: :func:`~synsimplex.safety.envelope.critical_bands`), plan-path promotion.
6. :meth:`~SafetyLayer._decide` — Algorithm 1: as Perception Simplex (a_safe = the zone
   response), or with S2M (Ver = verify_plan, recompute, a_safe).
7. :meth:`~SafetyLayer._finish` — speed cap v_max_safe, interventions, reason.

The decision is recomputed every tick (no latch).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Literal

import numpy as np
from shapely.geometry import Polygon

from synsimplex.core.actions import Check, Constraint, Decision
from synsimplex.core.arbiter import select_action
from synsimplex.lidar.health import FrameHealth, frame_health
from synsimplex.lidar.range_image import RangeImage
from synsimplex.lidar.sensors import LidarSpec
from synsimplex.mission.types import (
    EMERGENCY_BRAKE,
    Control,
    EgoState,
    Guardrails,
    LaneEstimate,
    Proposal,
)
from synsimplex.safety.config import SAFETY_ARCHITECTURES, SafetyConfig, SafetyConfigError
from synsimplex.safety.envelope import critical_bands, speed_cap as v_max_safe_of
from synsimplex.safety.keep_out import keep_out_polygon, keep_out_polygons, polylines as _polylines
from synsimplex.safety.response import control_problem, limit_speed, meets, response_control, safe_proposal
from synsimplex.safety.tracking import Frame, ObstacleFields, TrackedObstacle, relative_transform, track_fields
from synsimplex.safety.verification import VerificationMixin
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




@dataclass
class _Tick:
    """What the stages of one tick share: its time, ego state and timings (ms)."""

    t_s: float
    ego: EgoState
    timing: dict[str, float]
    t_decide0: float = 0.0


@dataclass(frozen=True)
class Assessment:
    """The state of the world at a tick as the safety layer judges it (stage "assess").

    Attributes:
        tracked: every verified obstacle, with zone and criticality.
        unseen, critical: the obstacles not covered by the ML detections / of those the critical.
        zones: the zone assignment of the unseen obstacles (None if none).
        required: the strongest response of the critical obstacles.
        state: Algorithm 1's x.
        notes: remarks for the reason (ignored ML detections).
    """

    tracked: tuple[TrackedObstacle, ...]
    unseen: tuple[TrackedObstacle, ...]
    critical: tuple[TrackedObstacle, ...]
    zones: ZoneAssignment | None
    required: Level
    state: LayerState
    notes: tuple[str, ...]


@dataclass(frozen=True)
class Verdict:
    """Algorithm 1's outcome at a tick (stage "decide").

    Attributes:
        decision: the core Decision.
        level: the obstacle response applied.
        guardrails: the S2M guardrails sent (None if none).
        s2m: the S2M link acted this tick.
    """

    decision: Decision
    level: Level
    guardrails: Guardrails | None
    s2m: bool


def ego_problem(ego: Any) -> str | None:
    """Why ``ego`` cannot be trusted (None = valid): an :class:`EgoState` with finite pose, speed
    and body numbers, speed ≥ 0, length and width > 0, front overhang ≥ 0."""
    if not isinstance(ego, EgoState):
        return f"ego must be an EgoState, got {type(ego).__name__}"
    for name in ("x_m", "y_m", "heading_rad", "speed_mps", "length_m", "width_m", "front_overhang_m"):
        v = getattr(ego, name)
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v):
            return f"EgoState.{name} must be a finite number, got {v!r}"
    if ego.speed_mps < 0:
        return f"EgoState.speed_mps must be >= 0, got {ego.speed_mps!r}"
    if ego.length_m <= 0 or ego.width_m <= 0:
        return f"EgoState length_m/width_m must be > 0, got {ego.length_m!r}/{ego.width_m!r}"
    if ego.front_overhang_m < 0:
        return f"EgoState.front_overhang_m must be >= 0, got {ego.front_overhang_m!r}"
    return None


def time_problem(t_s: Any, last_t_s: float | None) -> str | None:
    """Why the tick time ``t_s`` (s) cannot be used (None = valid): finite, not decreasing."""
    if isinstance(t_s, bool) or not isinstance(t_s, (int, float, np.integer, np.floating)) or not math.isfinite(t_s):
        return f"t_s must be a finite number, got {t_s!r}"
    if last_t_s is not None and float(t_s) < last_t_s:
        return f"t_s must not decrease (got {t_s!r} after {last_t_s!r})"
    return None



class SafetyLayer(VerificationMixin):
    """The AV safety layer (paper §Application to AVs, "Safety Layer"; docs/safety.md).

    Args:
        spec: the LiDAR of the safety layer.
        config: :class:`SafetyConfig` (default: Perception Simplex).
        detector: anything with ``detect(cloud) -> Detection`` (``.obstacles`` with
            ``footprint``, ``z_max_m``, ``n_points``, ``label``); default
            ``LidarDetector(spec)`` with the ``verified`` ground method.
        zone_policy: override the zone policy (default from ``config.use_lanes``).
        clock: measures each frame's processing time (s, monotonic; default
            ``time.perf_counter``): a frame whose detection took longer than
            ``config.detection_deadline_s`` is stale → emergency brake. ``None`` = processing
            time not measured: for simulation, where time is virtual and τ already budgets the
            deadline (keeps closed-loop runs deterministic).
    """

    def __init__(
        self,
        spec: LidarSpec,
        config: SafetyConfig | None = None,
        detector: Any | None = None,
        *,
        zone_policy: ZonePolicy | None = None,
        clock: Callable[[], float] | None = time.perf_counter,
    ) -> None:
        if clock is not None and not callable(clock):
            raise TypeError(f"SafetyLayer clock must be callable or None, got {type(clock).__name__}")
        self.clock = clock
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
        """The speed cap in force for an ego with this front overhang (m): v_max_safe (a
        ``SafeSpeed`` with its terms) for ``config.h_min_m``, lowered to ``config.speed_cap_mps``
        (a float) when that is smaller — a user cap never raises the cap above v_max_safe; inf
        when neither is set."""
        computed = self.v_max_safe(front_overhang_m)
        user = self.config.speed_cap_mps
        if computed is None:
            return math.inf if user is None else float(user)
        if user is not None and float(user) < computed.v_max_mps:
            return float(user)
        return computed

    def v_max_safe(self, front_overhang_m: float) -> Any:
        """v_max_safe (a ``SafeSpeed`` with every term) for ``config.h_min_m`` and this front
        overhang (m), never a user cap; None when ``h_min_m`` is None. Computed once per
        overhang with the detector's ground/cluster settings."""
        cfg = self.config
        if cfg.h_min_m is None:
            return None
        key = float(front_overhang_m)
        if key not in self._safe_speed:
            det_cfg = getattr(self.detector, "config", None)
            kw: dict[str, Any] = {}
            for name, arg in (("ground_angle_deg", "ground_angle_deg"), ("ground_method", "ground_method"),
                              ("beta_deg", "beta_deg"), ("min_cluster_size", "min_points")):
                if det_cfg is not None and hasattr(det_cfg, name):
                    kw[arg] = getattr(det_cfg, name)
            # the braking zone's τ (every term named) and brake profile
            self._safe_speed[key] = v_max_safe_of(
                self.spec, cfg.h_min_m, cfg.a_brake_mps2, self.latency_s,
                front_overhang_m=key, scale=cfg.adjust_scale, offset_m=cfg.adjust_offset_m,
                include_period=False, ramp_s=cfg.brake_ramp_s, latency_terms=cfg.latency_terms(self.spec), **kw,
            )
        return self._safe_speed[key]

    def _cap_for(self, ego: EgoState) -> float:
        s = self.safe_speed(ego.front_overhang_m)
        return float(s) if isinstance(s, (int, float)) else float(s.v_max_mps)

    def reset(self) -> None:
        """Forget the stored frame (a new episode)."""
        self._frame: Frame | None = None
        self._last_t: float | None = None
        self._keep_out_cache: dict[int, tuple[Polygon, Polygon]] = {}
        self._clear_cache: dict[int, tuple[Any, Any, dict[int, bool]]] = {}
        self._ver_numbers: tuple[Any, float, tuple[float, ...] | None] | None = None
        self._health_fault: tuple[str, str] | None = None  # (fault, reason) of the last frame
        self.last_health: FrameHealth | None = None

    def _ingest(self, t_s: float, detection: Any, ego: EgoState) -> None:
        """Store a detection's obstacles as the current frame (with the ego pose and time)."""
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
        self._frame = Frame(tuple(fps), tuple(hs), tuple(ns), tuple(ls), (ego.x_m, ego.y_m, ego.heading_rad), t_s)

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
        try:
            out = self._run_stages(t_s, cloud, ego, proposal, recompute)
        except Exception as exc:  # the layer never raises at run time: it fails safe and says why
            out = self._fail(float("nan"), "internal error",
                             f"safety layer error ({type(exc).__name__}: {exc}): emergency brake", (), {})
        return self._validated(out)

    def _run_stages(self, t_s: Any, cloud: Any, ego: Any, proposal: Any, recompute: Any) -> SafetyStep:
        tick = self._begin_tick(t_s, ego)
        if isinstance(tick, SafetyStep):
            return tick
        failed = (self._sense(tick, cloud) or self._check_health(tick) or self._check_deadline(tick)
                  or self._check_proposal(tick, proposal))
        if failed is not None:
            return failed
        assessment = self._assess(tick, proposal)
        verdict = self._decide(assessment, proposal, recompute)
        return self._finish(tick, assessment, verdict, proposal)

    def _begin_tick(self, t_s: Any, ego: Any) -> _Tick | SafetyStep:
        """Stage "begin tick": validate the time and the ego state (invalid → emergency brake
        with the reason; a bad time does not advance the layer's clock); clear the per-tick
        caches; the speed cap for this ego."""
        why = time_problem(t_s, self._last_t)
        if why is not None:
            return self._fail(float("nan"), "bad time", f"{why}: emergency brake", (), {})
        t_s = float(t_s)
        why = ego_problem(ego)
        if why is not None:
            return self._fail(t_s, "bad ego state", f"{why}: emergency brake", (), {})
        self._last_t = t_s
        self._keep_out_cache = {}
        self._clear_cache = {}
        self.speed_cap_mps = self._cap_for(ego)
        return _Tick(t_s, ego, {})

    def _validated(self, out: SafetyStep) -> SafetyStep:
        """Every command is checked before it is returned, whatever branch produced it: an
        invalid one becomes the emergency brake, with the reason (docs/safety.md "Fail-safes")."""
        why = control_problem(out.control)
        if why is None:
            return out
        return replace(out, control=EMERGENCY_BRAKE, level="brake", branch="fallback", proposal_used=None,
                       fault="invalid control", reason=f"{why}: emergency brake; {out.reason}",
                       interventions=("brake",) + tuple(k for k in out.interventions if k != "brake"))

    def _sense(self, tick: _Tick, cloud: Any | None) -> SafetyStep | None:
        """Stage "sense": a new LiDAR frame runs the detector; a healthy frame replaces the
        stored one. A detector error → emergency brake (the frame is not stored); an unhealthy
        frame (blind, dropout, blackout, noisy: lidar/health.py) is not stored either — it never
        refreshes the frame deadline — and the layer brakes until a healthy frame arrives."""
        if cloud is not None:
            t0 = time.perf_counter()
            try:
                c0 = self.clock() if self.clock is not None else 0.0
                detection = self.detector.detect(cloud)
                took = (self.clock() - c0) if self.clock is not None else 0.0
                health = self._frame_health(detection, cloud)
                if self.clock is not None and not took <= self.config.detection_deadline_s:
                    # (not <=: a NaN from a broken clock is stale too)
                    self._health_fault = ("stale frame", f"stale frame: detection took {took * 1e3:.1f} ms "
                                          f"(> detection_deadline_s {self.config.detection_deadline_s * 1e3:.1f} ms)")
                    self.last_health = health
                elif health is not None and not health.ok:
                    self.last_health, self._health_fault = health, ("lidar health", f"lidar health: {health.reason}")
                else:
                    self.last_health, self._health_fault = health, None
                    self._ingest(tick.t_s, detection, tick.ego)
            except Exception as exc:  # the safety layer's own sensor path failed: fail safe
                tick.timing["detect"] = (time.perf_counter() - t0) * 1e3
                return self._fail(tick.t_s, "lidar error", f"LiDAR frame rejected ({type(exc).__name__}: {exc}): emergency brake",
                                  self._track(tick.ego, ()), tick.timing)
            tick.timing["detect"] = (time.perf_counter() - t0) * 1e3
        tick.t_decide0 = time.perf_counter()
        return None

    def _frame_health(self, detection: Any, cloud: Any) -> FrameHealth | None:
        """The frame's health in the braking corridor (None = no organized frame to judge, e.g.
        a custom detector without ``range_image``, or ``health_check=False``)."""
        cfg = self.config
        if not cfg.health_check:
            return None
        frame = getattr(detection, "range_image", None)
        if not isinstance(frame, RangeImage):
            frame = cloud if isinstance(cloud, RangeImage) else None
        if frame is None:
            return None
        return frame_health(frame, corridor_half_width_m=cfg.health_corridor_half_width_m,
                            min_valid_share=cfg.health_min_valid_share, max_dark_columns=cfg.health_max_dark_columns,
                            max_range_noise_m=cfg.health_max_range_noise_m)

    def _check_health(self, tick: _Tick) -> SafetyStep | None:
        """Stage "health": the last frame received was unhealthy (fault "lidar health") or stale
        (fault "stale frame") → the layer cannot see the corridor → emergency brake until a
        healthy, timely frame."""
        if self._health_fault is None:
            return None
        fault, why = self._health_fault
        return self._fail(tick.t_s, fault, f"{why}: cannot see the braking corridor: emergency brake",
                          self._track(tick.ego, ()), tick.timing)

    def _check_deadline(self, tick: _Tick) -> SafetyStep | None:
        """Stage "deadline": no frame yet, or the last one older than the deadline → brake."""
        if self._frame is None:
            return self._fail(tick.t_s, "lidar deadline", "lidar deadline: no LiDAR frame received yet", (), tick.timing)
        age = tick.t_s - self._frame.t_s
        if age > self.deadline_s:
            return self._fail(tick.t_s, "lidar deadline", f"lidar deadline: last frame {age:.3f} s ago (> {self.deadline_s:.3f} s)",
                              self._track(tick.ego, ()), tick.timing)
        return None

    def _check_proposal(self, tick: _Tick, proposal: Any) -> SafetyStep | None:
        """Stage "proposal check": not a Proposal, or none (the ML layer raised) → brake."""
        if proposal is not None and not isinstance(proposal, Proposal):
            return self._fail(tick.t_s, "bad proposal",
                              f"ML proposal is a {type(proposal).__name__}, not a Proposal: emergency brake",
                              self._track(tick.ego, ()), tick.timing)
        if proposal is not None and not isinstance(proposal.control, Control):
            return self._fail(tick.t_s, "bad proposal",
                              f"ML proposal's control is a {type(proposal.control).__name__}, not a Control: emergency brake",
                              self._track(tick.ego, ()), tick.timing)
        if proposal is None:
            tracked = self._track(tick.ego, ())
            state = LayerState(tick.t_s, tick.ego, tuple(o for o in tracked if not o.seen), (), "brake", self.speed_cap_mps)
            a_safe = safe_proposal(EMERGENCY_BRAKE, tick.ego, "a_safe")
            decision = select_action(state, None, lambda s, a: False, None, a_safe)
            tick.timing["decide"] = (time.perf_counter() - tick.t_decide0) * 1e3
            out = self._fail(tick.t_s, "no proposal", "no ML proposal (the ML layer raised or returned nothing): emergency brake",
                             tracked, tick.timing)
            return replace(out, decision=decision)
        return None

    def _assess(self, tick: _Tick, proposal: Proposal) -> Assessment:
        """Stage "assess": coverage of every verified obstacle by the ML detections, zones of the
        unseen ones (all of them: S2M keep-outs include obstacles beside the ego), criticality of
        those ahead of the front bumper, and the plan-path promotion (M2S)."""
        cfg = self.config
        ego = tick.ego
        detections, notes = self._detections(proposal)
        fields_of = track_fields(self._frame, ego, detections, cfg.coverage_limit, cfg.coverage_depth_tolerance_m)
        idx_unseen = [i for i, f in enumerate(fields_of) if not f.seen]
        zones: ZoneAssignment | None = None
        tracked = [f.tracked() for f in fields_of]
        if idx_unseen:
            # the lanes are the only ML output used for zoning (the admissible M2S input)
            lanes: LaneEstimate | None = proposal.lanes if cfg.use_lanes else None
            zones = self._classify([fields_of[i].footprint for i in idx_unseen], lanes)
            bands = self._criticality(ego, [fields_of[i] for i in idx_unseen])
            for i, z, (crit, band) in zip(idx_unseen, zones.zones, bands):
                tracked[i] = fields_of[i].tracked(int(z), crit, band)
            if cfg.use_lanes:
                tracked, zones = self._promote_entered(tracked, zones, idx_unseen, proposal, ego)
        tracked_t = tuple(tracked)
        unseen = tuple(o for o in tracked_t if not o.seen)
        critical = tuple(o for o in tracked_t if o.critical)
        required = strongest([ZONE_RESPONSE[o.zone] for o in critical])
        state = LayerState(tick.t_s, ego, unseen, critical, required, self.speed_cap_mps)
        return Assessment(tracked_t, unseen, critical, zones, required, state, tuple(notes))

    def _criticality(self, ego: EgoState, obstacles: list[ObstacleFields]) -> list[tuple[bool, bool]]:
        """(critical, in band) of each obstacle: ahead of the front bumper and within the braking
        zone D_b(v) (and + the S2M look-ahead band); obstacles not ahead are neither."""
        cfg = self.config
        v = float(ego.speed_mps)
        lookahead = cfg.s2m_lookahead_s * v if cfg.use_s2m else 0.0
        ahead = [o.distance_m for o in obstacles if o.ahead]
        if not ahead:
            return [(False, False)] * len(obstacles)
        it = iter(critical_bands(ahead, v, cfg.a_brake_mps2, self.latency_s, float(ego.front_overhang_m), lookahead,
                                 cfg.adjust_scale, cfg.adjust_offset_m, cfg.brake_ramp_s))
        return [next(it) if o.ahead else (False, False) for o in obstacles]

    def _decide(
        self, assessment: Assessment, proposal: Proposal, recompute: Callable[[Guardrails], Proposal | None] | None
    ) -> Verdict:
        """Stage "decide": Algorithm 1 — with S2M once an unseen zone-1/2 obstacle is in the band,
        else as Perception Simplex with the zone response as a_safe."""
        cfg = self.config
        ego = assessment.state.ego
        required = assessment.required
        s2m_obstacles = [o for o in assessment.unseen if o.zone in (1, 2)]
        # (critical ⊂ in_band, so with S2M every critical zone-1/2 obstacle goes through Algorithm 1
        # with Ver; zone-3 obstacles are never keep-outs and need no response)
        if cfg.use_s2m and any(o.in_band for o in s2m_obstacles):
            a_safe = safe_proposal(EMERGENCY_BRAKE, ego, "a_safe")
            if cfg.s2m_fallback == "brake":
                s2m_safe, s2m_level = a_safe, "brake"
            elif not self._plan_clear(proposal, ego, s2m_obstacles):
                # "response", but the ML plan itself enters an unseen obstacle within the
                # stopping horizon (no look-ahead): only the brake is in S(x)
                s2m_safe, s2m_level = a_safe, "brake"
            else:  # "response": what the layer does without S2M (PS / M2S zone response)
                s2m_safe = safe_proposal(response_control(required, proposal.control), ego, f"zone response: {required}")
                s2m_level = required
            decision, guardrails = self._s2m(assessment.state, proposal, recompute, s2m_obstacles, s2m_safe)
            return Verdict(decision, s2m_level if decision.branch == "fallback" else "none", guardrails, True)
        safe = safe_proposal(response_control(required, proposal.control), ego, f"zone response: {required}")

        def verify_response(_state: LayerState, action: Any) -> Check:
            if not isinstance(action, Proposal):
                return Check(False)
            if meets(action.control, required):
                return Check(True)
            return Check(False, (Constraint("braking_zone", f"unseen critical obstacle requires {required}", required),))

        decision = select_action(assessment.state, proposal, verify_response, None, safe)
        return Verdict(decision, required if decision.branch == "fallback" else "none", None, False)

    def _finish(self, tick: _Tick, assessment: Assessment, verdict: Verdict, proposal: Proposal) -> SafetyStep:
        """Stage "finish": the speed cap on the chosen control (on the plan whose control is
        applied; the ML's own plan on a fallback), interventions and the reason."""
        decision, level = verdict.decision, verdict.level
        chosen: Proposal = decision.action
        proposal_used = None if decision.branch == "fallback" else chosen
        cfg = self.config
        capped, control, cap_note = limit_speed(chosen.control, float(tick.ego.speed_mps), (proposal_used or proposal).plan,
                                                self.speed_cap_mps, cfg.speed_cap_margin_mps, cfg.speed_cap_brake_gain_per_mps)
        interventions = tuple(k for k in (level if level != "none" else None, "speed_cap" if capped else None) if k)
        tick.timing["decide"] = (time.perf_counter() - tick.t_decide0) * 1e3
        parts = [self._explain(decision, level, assessment.critical, assessment.zones, verdict.s2m)]
        if cap_note:
            parts.append(cap_note)
        parts.extend(assessment.notes)
        return SafetyStep(
            control=control,
            level=level,
            branch=decision.branch,
            proposal_used=proposal_used,
            verified_obstacles=assessment.tracked,
            unseen=assessment.unseen,
            critical=assessment.critical,
            guardrails=verdict.guardrails,
            decision=decision,
            reason="; ".join(parts),
            interventions=interventions,
            speed_capped=capped,
            speed_cap_mps=self.speed_cap_mps,
            fault=None,
            zones=assessment.zones,
            timing_ms=tick.timing,
        )

    # -- stage helpers -------------------------------------------------------------------------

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
        cfg = self.config
        return [f.tracked() for f in track_fields(self._frame, ego, detections, cfg.coverage_limit,
                                                  cfg.coverage_depth_tolerance_m)]

    def _limit_speed(self, control: Control, v: float, plan: Any) -> tuple[bool, Control, str]:
        """:func:`~synsimplex.safety.response.limit_speed` with this layer's cap and settings."""
        cfg = self.config
        return limit_speed(control, v, plan, self.speed_cap_mps, cfg.speed_cap_margin_mps, cfg.speed_cap_brake_gain_per_mps)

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

    def _explain(self, decision: Decision, level: str, critical: tuple, zones: ZoneAssignment | None, s2m: bool) -> str:
        if s2m:
            return f"S2M {decision.branch}: {decision.reason}" + (f" -> {level}" if level != "none" else "")
        if decision.branch == "accepted":
            if critical:
                return f"{len(critical)} unseen critical obstacle(s); ML control already respects the response"
            return "no unseen critical obstacle"
        zone_note = f" ({zones.reason})" if zones is not None else ""
        return f"{len(critical)} unseen critical obstacle(s) -> {level}{zone_note}"


_safe_proposal = safe_proposal  # private names of the former single-file layer
_meets = meets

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
