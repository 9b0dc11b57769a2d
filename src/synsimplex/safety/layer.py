"""The AV safety layer: verified LiDAR obstacles + fault handler + zone policy + response, and the
S2M link through Algorithm 1 (paper §Application to AVs; docs/safety.md spells out the behaviour).

One :meth:`SafetyLayer.step` per control tick, as a short sequence of named stages (each a method,
testable alone):

1. :meth:`~SafetyLayer._begin_tick` — validate time and ego state (invalid → brake), reset caches.
2. :meth:`~SafetyLayer._sense` — a new LiDAR frame runs the verifiable detector; a healthy
   (lidar/health.py), timely frame replaces the stored one (between frames obstacles are moved by
   the ego's own motion, paper Assumption "Static Obstacles"; tracking.py). A detector error → brake.
3. :meth:`~SafetyLayer._check_health` — last frame unhealthy or stale → brake until a good one.
4. :meth:`~SafetyLayer._check_deadline` — no frame within ``frame_deadline_s`` → emergency brake.
5. :meth:`~SafetyLayer._check_proposal` — no ML proposal / not a Proposal / no Control → brake.
6. :meth:`~SafetyLayer._assess` (assessment.py) — coverage (unseen = coverage <
   ``coverage_limit``, depth-aware), zones, criticality (one path:
   :func:`~synsimplex.safety.braking.critical_bands`), promotion.
7. :meth:`~SafetyLayer._update_latch` — release the latched brake (standstill / obstacle clear).
8. :meth:`~SafetyLayer._decide` — Algorithm 1: as Perception Simplex (a_safe = the zone
   response), or with S2M (Ver = verify_plan, recompute, verified a_safe); :meth:`_latched`
   while the brake is latched.
9. :meth:`~SafetyLayer._finish` — latch engagement, speed cap, interventions, reason; then
   :meth:`~SafetyLayer._validated` checks the command.

A brake for an uncovered critical obstacle is latched (latch.py); every returned control is
validated (invalid → emergency brake), and ``step`` never raises: any stage error fails safe.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Any, Callable

import numpy as np
from shapely.geometry import Polygon

from synsimplex.core.actions import CHECK_OK, Check, Constraint, Decision
from synsimplex.core.arbiter import select_action
from synsimplex.lidar.health import FrameHealth
from synsimplex.lidar.sensors import LidarSpec
from synsimplex.safety.interface import (
    EMERGENCY_BRAKE,
    Control,
    EgoState,
    Guardrails,
    Plan,
    Proposal,
)
from synsimplex.safety.config import SAFETY_ARCHITECTURES, SafetyConfig, SafetyConfigError
from synsimplex.safety.envelope import speed_cap as v_max_safe_of
from synsimplex.safety.latch import BrakeLatch
from synsimplex.safety.keep_out import keep_out_polygon, keep_out_polygons, polylines as _polylines
from synsimplex.safety.response import (
    SpeedGovernor,
    control_problem,
    limit_speed,
    meets,
    response_control,
    safe_proposal,
)
from synsimplex.safety.tracking import Frame, TrackedObstacle, relative_transform
from synsimplex.safety.step_types import (
    Assessment,
    Branch,  # noqa: F401 - re-exported
    LayerState,
    SafetyStep,
    Tick,
    Verdict,
    ego_problem,
    time_problem,
)
from synsimplex.safety.assessment import AssessmentMixin
from synsimplex.safety.sensing import SensingMixin
from synsimplex.safety.verification import VerificationMixin
from synsimplex.safety.zones import (
    ZONE_RESPONSE,
    LaneZones,
    Level,
    PerceptionSimplexZones,
    ZoneAssignment,
    ZonePolicy,
)

class SafetyLayer(SensingMixin, AssessmentMixin, VerificationMixin):
    """The AV safety layer (paper §Application to AVs, "Safety Layer"; docs/safety.md).

    Args:
        spec: the LiDAR of the safety layer.
        config: :class:`SafetyConfig` (default: Perception Simplex).
        detector: anything with ``detect(cloud) -> Detection`` (``.obstacles`` with
            ``footprint``, ``z_max_m``, ``n_points``, ``label``); default
            ``LidarDetector(spec)`` with the default ``DetectorConfig()`` (ground method ``noise_aware``).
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

            # with a clock the first frame's processing time counts: load the kernels now, so
            # that JIT compilation / cache loading is not mistaken for a stale frame
            # the detector's default ground rule (noise_aware: the verified column scan robust to
            # the preset's stated range-noise bound; docs/detectability.md)
            detector = LidarDetector(spec, DetectorConfig(), warmup=clock is not None)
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
        self._governor: tuple[SafetyConfig, float, SpeedGovernor] | None = None
        self._cap_memo: tuple[SafetyConfig, float, float] | None = None  # (config, overhang m, cap m/s): _cap_for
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
            from synsimplex.lidar.pipeline import DetectorConfig

            det_cfg = getattr(self.detector, "config", None)
            # the guarantee of the detector that runs (its ground rule, thresholds, cluster size);
            # a custom detector without a DetectorConfig gets the analysis defaults
            kw: dict[str, Any] = {"config": det_cfg} if isinstance(det_cfg, DetectorConfig) else {}
            # the braking zone's τ (every term named) and brake profile
            self._safe_speed[key] = v_max_safe_of(
                self.spec, cfg.h_min_m, cfg.a_brake_mps2, self.latency_s,
                front_overhang_m=key, scale=cfg.adjust_scale, offset_m=cfg.adjust_offset_m,
                include_period=False, ramp_s=cfg.brake_ramp_s, latency_terms=cfg.latency_terms(self.spec),
                # the graded guarantee of the road and the obstacle the config states (issue 18)
                road=cfg.road_model, width_m=cfg.obstacle_width_m, gap_m=cfg.obstacle_gap_m, **kw,
            )
        return self._safe_speed[key]

    def _cap_for(self, ego: EgoState) -> float:
        """The speed cap for ``ego`` (m/s): :meth:`safe_speed` of its front overhang, a function of the
        (frozen) config and the overhang alone, so kept with the two it was made for (issue 19;
        tests/safety/test_begin_tick_fast.py)."""
        oh = ego.front_overhang_m
        memo = self._cap_memo
        if memo is not None and memo[0] is self.config and type(oh) is float and memo[1] == oh:
            return memo[2]
        s = self.safe_speed(oh)
        cap = float(s) if isinstance(s, (int, float)) else float(s.v_max_mps)
        self._cap_memo = (self.config, oh, cap) if type(oh) is float else None
        return cap

    def reset(self) -> None:
        """Forget the stored frame (a new episode)."""
        self._frame: Frame | None = None
        self._last_t: float | None = None
        self._keep_out_cache: dict[int, tuple[Polygon, Polygon]] = {}
        self._clear_cache: dict[tuple, tuple[Any, Any, dict[int, bool]]] = {}
        self._ver_geoms: dict[int, tuple[Polygon, Any]] = {}
        self._ver_numbers: tuple[Any, float, tuple[float, ...] | None] | None = None
        self._health_fault: tuple[str, str] | None = None  # (fault, reason) of the last frame
        self.latch = BrakeLatch(int(self.config.brake_latch_clear_frames), float(self.config.brake_latch_standstill_mps))
        self.last_health: FrameHealth | None = None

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
        self._update_latch(tick, assessment)
        verdict = self._latched(assessment, proposal) if self.latch.active else self._decide(assessment, proposal, recompute)
        return self._finish(tick, assessment, verdict, proposal)

    def _update_latch(self, tick: Tick, assessment: Assessment) -> None:
        """Stage "latch": release the latched brake at standstill or once its obstacle has been
        outside the braking zone (at the latch speed) for ``brake_latch_clear_frames`` frames."""
        if not self.latch.active:  # (BrakeLatch.update does nothing then)
            tick.latch_note = ""
            return
        cfg = self.config
        ego = tick.ego
        oh = float(ego.front_overhang_m)
        self._downhill_mps2()  # (an invalid road model raises here, before the latch moves: as before)

        def in_zone(o: TrackedObstacle, v: float) -> bool:  # (critical_bands with no look-ahead: assessment._bands)
            return o.ahead and self._bands([o.distance_m], self._zone_speed(v), oh, 0.0)[0][0]

        safe = self.v_max_safe(oh)
        band = [None if safe is None else float(safe.terms.get(k, math.nan)) for k in ("x_min_m", "d_det_m")]
        x_min, d_det = (b if b is not None and math.isfinite(b) else None for b in band)
        # issue 18 item 11: only a frame the health monitor judged in the domain can show "clear"
        in_domain = tick.new_frame and self.last_health is not None and self.last_health.ok
        note = self.latch.update(ego, tick.new_frame, assessment.tracked, in_zone, x_min, d_det, in_domain, cfg.h_min_m)
        tick.latch_note = note or ""

    def _latched(self, assessment: Assessment, proposal: Proposal) -> Verdict:
        """Stage "decide" while the brake is latched: Algorithm 1 with a verifier that accepts
        only a full brake and a_safe = the emergency brake."""
        why = (f"latched emergency brake (engaged at {self.latch.v_latch_mps:.2f} m/s; "
               f"{self.latch.frames_clear}/{self.latch.clear_frames} frames clear)")

        def verify_latched(_state: LayerState, action: Any) -> Check:
            if isinstance(action, Proposal) and meets(action.control, "brake"):
                return Check(True)
            return Check(False, (Constraint("brake_latch", why, "brake"),))

        a_safe = safe_proposal(EMERGENCY_BRAKE, assessment.state.ego, why)
        decision = select_action(assessment.state, proposal, verify_latched, None, a_safe)
        return Verdict(decision, "brake" if decision.branch == "fallback" else "none", None, False, why)

    def _begin_tick(self, t_s: Any, ego: Any) -> Tick | SafetyStep:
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
        self._ver_geoms = {}
        self.speed_cap_mps = self._cap_for(ego)
        return Tick(t_s, ego, {})

    def _validated(self, out: SafetyStep) -> SafetyStep:
        """Every command is checked before it is returned, whatever branch produced it: an
        invalid one becomes the emergency brake, with the reason (docs/safety.md "Fail-safes")."""
        why = control_problem(out.control)
        if why is None:
            return out
        return replace(out, control=EMERGENCY_BRAKE, level="brake", branch="fallback", proposal_used=None,
                       fault="invalid control", override=True, reason=f"{why}: emergency brake; {out.reason}",
                       interventions=("brake",) + tuple(k for k in out.interventions if k != "brake"))

    def _check_proposal(self, tick: Tick, proposal: Any) -> SafetyStep | None:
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
        if cfg.use_s2m and any([o.in_band for o in s2m_obstacles]):
            a_safe = safe_proposal(EMERGENCY_BRAKE, ego, "a_safe")
            decision, guardrails = self._s2m(assessment.state, proposal, recompute, s2m_obstacles, a_safe)
            if decision.branch != "fallback":
                return Verdict(decision, "none", guardrails, True)
            # a_safe is a function of the tick's inputs alone (not of Ver's or the ML layer's answers),
            # so it is worked out only where Algorithm 1 falls back to it: the same action as
            # if it had been handed to select_action (issue 19)
            if cfg.s2m_fallback == "brake":
                s2m_safe, s2m_level = a_safe, "brake"
            elif not self._plan_clear(proposal, ego, s2m_obstacles):
                # "response", but the ML plan itself enters an unseen obstacle within the
                # stopping horizon (no look-ahead): only the brake is in S(x)
                s2m_safe, s2m_level = a_safe, "brake"
            else:  # "response": what the layer does without S2M, itself verified
                s2m_safe, s2m_level = self._verified_response(required, proposal, ego, s2m_obstacles, a_safe)
            return Verdict(decision.with_action(s2m_safe), s2m_level, guardrails, True)
        safe = safe_proposal(response_control(required, proposal.control), ego, f"zone response: {required}")

        def verify_response(_state: LayerState, action: Any) -> Check:
            if not isinstance(action, Proposal):
                return Check(False)
            if meets(action.control, required):
                return CHECK_OK
            return Check(False, (Constraint("braking_zone", f"unseen critical obstacle requires {required}", required),))

        decision = select_action(assessment.state, proposal, verify_response, None, safe)
        return Verdict(decision, required if decision.branch == "fallback" else "none", None, False)

    def _verified_response(
        self, required: Level, proposal: Proposal, ego: EgoState, obstacles: list[TrackedObstacle], brake: Proposal
    ) -> tuple[Proposal, Level]:
        """a_safe of ``s2m_fallback="response"``, which must itself pass Ver's criterion (issue 10):
        the zone response — at least a throttle release, never the ML control that just failed
        Ver — on the ML's own path with the target speed limited to the cap; the path must keep
        clear of the keep-outs over the stopping horizon (no look-ahead, PS's criterion) and the
        speed limiter acts on top. If that cannot be shown, a_safe is the emergency brake."""
        level: Level = "throttle_release" if required == "none" else required
        if level == "brake":
            return brake, "brake"
        plan = proposal.plan
        if not isinstance(plan, Plan) or not isinstance(plan.target_speed_mps, (int, float)):
            return brake, "brake"
        capped_plan = replace(plan, target_speed_mps=min(float(plan.target_speed_mps), self.speed_cap_mps))
        candidate = Proposal(control=response_control(level, proposal.control), plan=capped_plan,
                             meta={"source": "safety", "why": f"zone response: {level} (a_safe)"})
        if not self._plan_clear(candidate, ego, obstacles):
            return brake, "brake"
        return candidate, level

    def _finish(self, tick: Tick, assessment: Assessment, verdict: Verdict, proposal: Proposal) -> SafetyStep:
        """Stage "finish": the speed cap on the chosen control (on the plan whose control is
        applied; the ML's own plan on a fallback), interventions and the reason."""
        decision, level = verdict.decision, verdict.level
        braking_for = [o for o in assessment.critical if ZONE_RESPONSE[o.zone] == "brake"] if level == "brake" else ()
        if braking_for:  # an uncovered critical obstacle: latch the brake
            self.latch.engage([o.footprint for o in braking_for], tick.ego, [o.height_m for o in braking_for])
        chosen: Proposal = decision.action
        proposal_used = None if decision.branch == "fallback" else chosen
        capped, control, cap_note = limit_speed(chosen.control, float(tick.ego.speed_mps), (proposal_used or proposal).plan,
                                                self.governor())
        interventions = ((level,) if level != "none" else ()) + (("speed_cap",) if capped else ())
        tick.timing["decide"] = (time.perf_counter() - tick.t_decide0) * 1e3
        parts = [verdict.latched or self._explain(decision, level, assessment.critical, assessment.zones, verdict.s2m)]
        if tick.latch_note:
            parts.append(tick.latch_note)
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
            override=control is not proposal.control and control != proposal.control,  # (eq is reflexive)
        )

    # -- stage helpers -------------------------------------------------------------------------

    def governor(self) -> SpeedGovernor:
        """The speed governor of the cap in force (docs/safety.md "Speed cap"): the control
        period, the vehicle's full-throttle acceleration, the road model's downhill gravity and
        the brake profile the braking zone assumes (one source each). Built once per (frozen)
        config and cap: the cap changes only with the ego's front overhang."""
        cfg = self.config
        cached = self._governor
        if cached is not None and cached[0] is cfg and cached[1] == self.speed_cap_mps:
            return cached[2]
        gov = SpeedGovernor(
            cap_mps=float(self.speed_cap_mps), period_s=float(cfg.control_period_s),
            accel_max_mps2=float(cfg.max_accel_mps2), downhill_mps2=cfg.road_model.downhill_decel_loss_mps2(),
            brake_decel_mps2=float(cfg.a_brake_mps2), dead_time_s=float(cfg.actuator_dead_time_s),
            ramp_s=float(cfg.brake_ramp_s), brake_gain_per_mps=float(cfg.speed_cap_brake_gain_per_mps))
        self._governor = (cfg, self.speed_cap_mps, gov)
        return gov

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
