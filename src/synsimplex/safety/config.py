"""Safety-layer configuration: :class:`SafetyConfig` (frozen, validated) and the architecture
flags (paper §Application to AVs; docs/safety.md "Numbers and their sources")."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Literal

from synsimplex.errors import Error
from synsimplex.lidar.health.frame import DEFAULT_MAX_BEAM_OFF_SHARE, DEFAULT_MIN_BEAM_SHARE, sensor_noise_limit_m
from synsimplex.lidar.ground import ROAD_GRADE_CHANGE_BOUND
from synsimplex.lidar.road_model import (
    DEFAULT_GRADE_MAX, DEFAULT_PITCH_TOLERANCE_DEG, DEFAULT_RELATIVE_GRADE_MAX, RoadModel,
)
from synsimplex.lidar.sensors import LidarSpec
from synsimplex.safety.coverage import COVERAGE_BUDGET
from synsimplex.safety.envelope import (
    PS_ADJUST_OFFSET_M,
    PS_ADJUST_SCALE,
    PS_BRAKE_DECEL_MPS2,
    PS_CONTACT_TOLERANCE_M,
    PS_COVERAGE_LIMIT,
)
from synsimplex.validation import is_integer, is_real

#: a passenger car's full-throttle acceleration (0–100 km/h in ≈ 9 s), m/s²; = the simulator's vehicle
DEFAULT_MAX_ACCEL_MPS2 = 3.0

# the architectures and their (use_lanes, use_s2m) flags are defined once, in synsimplex.architectures
from synsimplex.architectures import FLAGS as _ARCH_FLAGS  # noqa: E402
from synsimplex.architectures import SAFETY_ARCHITECTURES  # noqa: E402


#: the obstacle model's default width (m): a passenger car (issue 18; docs/detectability.md)
DEFAULT_OBSTACLE_WIDTH_M = 1.8


class SafetyConfigError(Error, ValueError):
    """Invalid safety-layer configuration; the message names the field and the value."""


def _num(name: str, value: Any, *, lo: float = 0.0, lo_open: bool = False, hi: float | None = None) -> None:
    if not is_real(value):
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
        control_latency_s: any further latency not in the chain below, s (default 0; PS's 0.01 s
            "processing + actuation" is now split into ``detection_deadline_s`` and
            ``actuator_dead_time_s``).
        lidar_period_s: LiDAR sweep period, s; ``None`` = ``1 / spec.rotation_hz``: the
            worst-case frame age (an obstacle sensed just after the beam passed it waits one
            period for the next frame).
        control_period_s: the control tick, s (the decision on a frame can wait one tick; the
            simulator's ``sim.dt_s``, 0.05 s).
        detection_deadline_s: declared compute deadline of the detector, s (measured 3–12 ms per
            frame; docs/benchmarks.md); a frame whose measured processing exceeds it is stale.
        actuator_dead_time_s: time from the brake command until the deceleration starts, s.
        brake_ramp_s: then the deceleration ramps linearly (jerk-limited) from 0 to
            ``a_brake_mps2`` over this time, s.
        latency_includes_frame_age: τ includes the LiDAR period (True). A mutation switch only
            (the campaign's ``no-frame-latency`` mutant): False drops that term and is unsafe.
        ver_checks_fallback_path: Ver also sweeps the fallback's own path — the straight emergency
            stop from the plan's pose one control period on, at every heading between the ego's and
            the path's (True; docs/safety.md "Ver(x, plan)"). A mutation switch only (the campaign's
            ``no-fallback-path`` mutant): False verifies the plan as if the brake followed its path.
        decisions_use_graded_braking: the braking zone, latch release, coverage tolerance and Ver
            use the one D_b with the road model's downhill pull, at the zone speed (True). A
            mutation switch only (the campaign's ``flat-zone-braking`` mutant): False makes them
            brake with the nominal a_brake at the current speed — the layer before issue 18's one
            D_b — while v_max_safe stays graded; unsafe downhill.
            τ = frame age + detection deadline + control period + actuator dead time
            + control_latency_s (docs/safety.md "Latency chain and brake profile").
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
        speed_cap_mps: explicit speed cap, m/s; it can only lower the cap: the cap in force is
            min(speed_cap_mps, v_max_safe) (v_max_safe from ``h_min_m``).
        speed_cap_margin_mps: deprecated: **has no effect**. Nothing has read it since issue 18
            (it was the band above the cap in which the former limiter only cut the throttle; the
            governor's threshold does not use it). Still accepted and checked as a number >= 0,
            without a warning, so that existing scenario / agent files and ``--set`` options load
            (DESIGN.md Contracts: extend only).
        speed_cap_brake_gain_per_mps: the governor's brake command per m/s above its threshold
            (1/(m/s)), on top of the brake that holds the speed on the steepest downhill.
        lane_margin_m, lane_origin_tolerance_m: see :class:`~synsimplex.safety.zones.LaneZones`.
        coverage_depth_tolerance_m: depth-aware coverage: ``"budget"`` (default, the sound rule of
            issue 18.7) = an ML detection covers a verified obstacle only if its near range ≤ the
            obstacle's + the distance error the braking decision absorbs at the current speed
            (coverage.budget_depth_tolerance_m: 0 with adjust = identity), and a covered obstacle
            still counts as unseen when the ML plan's swept path enters its keep-out within the
            stopping horizon. A number (m) = the former fixed tolerance, without the plan check
            (1.0 = the rule before issue 18, the ``coverage-tolerance-1m`` mutant). None = bearing
            only (PS; the ``no-depth-coverage`` mutant).
        ver_step_m: arc-length sampling step of Ver's swept footprint, m.
        brake_latch_clear_frames: once the layer brakes for an uncovered critical obstacle it holds
            the brake until standstill or until that obstacle has been outside the braking zone
            (of the latch speed) for this many consecutive LiDAR frames (safety/latch.py); 0 = no
            latch (the re-decide-every-tick behaviour of PS).
        brake_latch_standstill_mps: the latch releases at or below this speed, m/s.
        health_check: judge every frame's health in the braking corridor (lidar/health.py); an
            unhealthy frame is not stored and the layer brakes until a healthy one arrives.
        health_corridor_half_width_m: half-width of the corridor ahead whose cells must return, m.
        health_min_valid_share: smallest share of valid returns there, (0, 1].
        health_max_dark_columns: widest run of dark corridor columns accepted.
        health_max_range_noise_m: largest robust range-noise estimate accepted, m; None (default) =
            the most that errors within the bound of the detection guarantee's ``noise_aware``
            derivation (``lidar.ground.range_noise_bound_m``) can produce, 2·bound·1.4826/√2
            (``lidar.health.frame.sensor_noise_limit_m``: one threshold, one source); a number overrides it.
        ego_height_m: the ego's height above the ground incl. roof load and sensor, m (2.0).
        overhead_clearance_m: an obstacle part provably above ego_height_m + this (bridges, signs,
            canopy; lidar/overhead.py: the beam below its lowest return passed under it) is
            outside the ego's swept volume and not tracked, m (0.5); None = off.
        health_self_occlusion_m: flat-ground hits nearer than this horizontal distance are hidden
            by the ego's own body (hood, roof edges) and not expected, m; a per-vehicle
            calibration (0 = none, as in the simulator; a real roof-mounted sensor needs it: the
            nuScenes car hides its lowest six HDL-32E beams, docs/safety.md "Sensor health").
        road_grade_max: the largest absolute road grade the guarantee covers, Δz/Δρ (default 0.06;
            lidar/road_model.py): it enters h_req and the braking deceleration.
        road_relative_grade_max: the largest road slope relative to the sensor's horizontal plane
            (a grade change ahead), Δz/Δρ (default 0.02); None = ``road_grade_max``.
        road_pitch_tolerance_deg: mount / vehicle pitch tolerance, degrees (default 0.5).
        road_grade_change_max: the largest change of the relative slope at a crest or sag ahead,
            Δz/Δρ (default None = min(2·tan γ, the ground walk's 5 % rise bound); 0 = constant
            slopes only; docs/detectability.md "Grade changes ahead").
        max_accel_mps2: the vehicle's acceleration at full throttle on a flat road, m/s² (throttle θ
            gives at most θ times it); the speed governor keeps v + (θ·this + downhill)·dt ≤ cap
            (response.SpeedGovernor). Default 3.0 m/s²: a passenger car's 0–100 km/h in ≈ 9 s, and
            the simulator's ``VehicleParams.max_accel_mps2``, which a scenario passes here (the
            layer's assumption = the vehicle's). Overestimating it only makes the governor cut
            the throttle earlier.
        health_beam_check: run the per-beam conformance monitor (lidar/health: every beam that must
            hit the modelled road in the corridor returns there, within the road model's range
            interval or nearer); False = the corridor-wide tests only (the issue-18 mutant).
        health_min_beam_share: a must-hit beam returning in fewer than this share of its corridor
            cells is dead, (0, 1].
        health_max_beam_off_share: largest share of a must-hit beam's corridor cells whose returns lie
            where the road model allows none (beyond its far plane, or ground above its near plane).
        obstacle_width_m: width of the smallest obstacle of interest, m (default 1.8: the
            narrowest passenger car body is ≈ 1.6–1.7 m wide without mirrors, so 1.8 m is a
            car, not a person: a pedestrian-sized target is 0.5 m × 1.5 m, docs/detectability.md
            gives its d_det / v_max_safe per preset). With h_min_m it sets d_det and v_max_safe;
            the face is assumed solid (a bicycle's wheels and frame are not: outside the
            guarantee). Independent of the detector (its config is the detector's).
        obstacle_gap_m: ground clearance of that obstacle's bottom, m (0: it stands on the road).
    """

    a_brake_mps2: float = PS_BRAKE_DECEL_MPS2
    control_latency_s: float = 0.0
    lidar_period_s: float | None = None
    control_period_s: float = 0.05
    detection_deadline_s: float = 0.02
    actuator_dead_time_s: float = 0.1
    brake_ramp_s: float = 0.2
    latency_includes_frame_age: bool = True
    decisions_use_graded_braking: bool = True
    ver_checks_fallback_path: bool = True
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
    speed_cap_margin_mps: float = 0.5  # deprecated, no effect (docstring)
    speed_cap_brake_gain_per_mps: float = 0.25
    lane_margin_m: float = 0.0
    lane_origin_tolerance_m: float = 1.0
    coverage_depth_tolerance_m: float | Literal["budget"] | None = COVERAGE_BUDGET
    ver_step_m: float = 0.5
    brake_latch_clear_frames: int = 3
    brake_latch_standstill_mps: float = 0.05
    health_check: bool = True
    health_corridor_half_width_m: float = 1.5
    health_min_valid_share: float = 0.8
    health_max_dark_columns: int = 2
    health_max_range_noise_m: float | None = None
    health_self_occlusion_m: float = 0.0
    ego_height_m: float = 2.0
    overhead_clearance_m: float | None = 0.5
    road_grade_max: float = DEFAULT_GRADE_MAX
    road_relative_grade_max: float | None = DEFAULT_RELATIVE_GRADE_MAX
    road_pitch_tolerance_deg: float = DEFAULT_PITCH_TOLERANCE_DEG
    road_grade_change_max: float | None = None
    # speed-cap invariant / sound coverage (issue 18)
    max_accel_mps2: float = DEFAULT_MAX_ACCEL_MPS2
    # per-beam monitor (issue 18)
    health_beam_check: bool = True
    health_min_beam_share: float = DEFAULT_MIN_BEAM_SHARE
    health_max_beam_off_share: float = DEFAULT_MAX_BEAM_OFF_SHARE
    # obstacle model (issue 18): the smallest obstacle of interest is h_min_m tall, this wide and
    # solid (every ray that meets its vertical face returns; docs/detectability.md "Obstacle model")
    obstacle_width_m: float = DEFAULT_OBSTACLE_WIDTH_M
    obstacle_gap_m: float = 0.0

    def __post_init__(self) -> None:
        _num("a_brake_mps2", self.a_brake_mps2, lo_open=True)
        _num("control_latency_s", self.control_latency_s)
        for name in ("control_period_s", "detection_deadline_s", "actuator_dead_time_s", "brake_ramp_s"):
            _num(name, getattr(self, name))
        if not isinstance(self.ver_checks_fallback_path, bool):
            raise SafetyConfigError("SafetyConfig.ver_checks_fallback_path must be a bool, "
                                    f"got {self.ver_checks_fallback_path!r}")
        if not isinstance(self.decisions_use_graded_braking, bool):
            raise SafetyConfigError("SafetyConfig.decisions_use_graded_braking must be a bool, "
                                    f"got {self.decisions_use_graded_braking!r}")
        if not isinstance(self.latency_includes_frame_age, bool):
            raise SafetyConfigError(
                f"SafetyConfig.latency_includes_frame_age must be a bool, got {self.latency_includes_frame_age!r}")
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
        _num("speed_cap_margin_mps", self.speed_cap_margin_mps)  # deprecated, no effect: checked as before
        _num("speed_cap_brake_gain_per_mps", self.speed_cap_brake_gain_per_mps)
        _num("lane_margin_m", self.lane_margin_m)
        _num("lane_origin_tolerance_m", self.lane_origin_tolerance_m)
        if self.coverage_depth_tolerance_m is not None and self.coverage_depth_tolerance_m != COVERAGE_BUDGET:
            if isinstance(self.coverage_depth_tolerance_m, str):
                raise SafetyConfigError(f"SafetyConfig.coverage_depth_tolerance_m must be {COVERAGE_BUDGET!r}, a number "
                                        f"or None, got {self.coverage_depth_tolerance_m!r}")
            _num("coverage_depth_tolerance_m", self.coverage_depth_tolerance_m)
        _num("ver_step_m", self.ver_step_m, lo_open=True)
        if not is_integer(self.brake_latch_clear_frames) or self.brake_latch_clear_frames < 0:
            raise SafetyConfigError(
                f"SafetyConfig.brake_latch_clear_frames must be an integer >= 0, got {self.brake_latch_clear_frames!r}")
        _num("brake_latch_standstill_mps", self.brake_latch_standstill_mps)
        if not isinstance(self.health_check, bool):
            raise SafetyConfigError(f"SafetyConfig.health_check must be a bool, got {self.health_check!r}")
        _num("health_corridor_half_width_m", self.health_corridor_half_width_m, lo_open=True)
        _num("health_min_valid_share", self.health_min_valid_share, lo_open=True, hi=1.0)
        if not is_integer(self.health_max_dark_columns) or self.health_max_dark_columns < 0:
            raise SafetyConfigError(
                f"SafetyConfig.health_max_dark_columns must be an integer >= 0, got {self.health_max_dark_columns!r}")
        if self.health_max_range_noise_m is not None:
            _num("health_max_range_noise_m", self.health_max_range_noise_m, lo_open=True)
        _num("health_self_occlusion_m", self.health_self_occlusion_m)
        _num("ego_height_m", self.ego_height_m, lo_open=True)
        if self.overhead_clearance_m is not None:
            _num("overhead_clearance_m", self.overhead_clearance_m)
        _num("road_grade_max", self.road_grade_max, hi=0.5)
        if self.road_relative_grade_max is not None:
            _num("road_relative_grade_max", self.road_relative_grade_max, hi=1.0)
        _num("road_pitch_tolerance_deg", self.road_pitch_tolerance_deg, hi=10.0)
        if self.road_grade_change_max is not None:
            _num("road_grade_change_max", self.road_grade_change_max, hi=ROAD_GRADE_CHANGE_BOUND)
        # speed-cap invariant / sound coverage (issue 18)
        _num("max_accel_mps2", self.max_accel_mps2, lo_open=True)
        # per-beam monitor (issue 18)
        if not isinstance(self.health_beam_check, bool):
            raise SafetyConfigError(f"SafetyConfig.health_beam_check must be a bool, got {self.health_beam_check!r}")
        _num("health_min_beam_share", self.health_min_beam_share, lo_open=True, hi=1.0)
        _num("health_max_beam_off_share", self.health_max_beam_off_share, hi=1.0)
        _num("obstacle_width_m", self.obstacle_width_m, lo_open=True, hi=50.0)
        _num("obstacle_gap_m", self.obstacle_gap_m, hi=5.0)

    @property
    def road_model(self) -> RoadModel:
        """The road the guarantee is stated for (lidar/road_model.py), from the ``road_*`` fields."""
        return RoadModel(grade_max=self.road_grade_max, relative_grade_max=self.road_relative_grade_max,
                         pitch_tolerance_rad=math.radians(self.road_pitch_tolerance_deg),
                         grade_change_max=self.road_grade_change_max)

    def health_range_noise_limit_m(self, spec: LidarSpec) -> float:
        """The range-noise σ the health check accepts for ``spec``'s sensor, m:
        ``health_max_range_noise_m``, else the largest estimate noise within the detection
        guarantee's bound can produce (``lidar.health.frame.sensor_noise_limit_m``)."""
        v = self.health_max_range_noise_m
        return sensor_noise_limit_m(spec) if v is None else float(v)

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

    def latency_terms(self, spec: LidarSpec) -> dict[str, float]:
        """The named terms of τ, s: ``frame_age_s`` (the LiDAR period; 0 when
        ``latency_includes_frame_age`` is False), ``detection_deadline_s``, ``control_period_s``,
        ``actuator_dead_time_s``, ``extra_latency_s`` (``control_latency_s``)."""
        return {
            "frame_age_s": self.lidar_period(spec) if self.latency_includes_frame_age else 0.0,
            "detection_deadline_s": float(self.detection_deadline_s),
            "control_period_s": float(self.control_period_s),
            "actuator_dead_time_s": float(self.actuator_dead_time_s),
            "extra_latency_s": float(self.control_latency_s),
        }

    def latency_s(self, spec: LidarSpec) -> float:
        """Total latency τ, s: the sum of :meth:`latency_terms` (docs/safety.md "Latency chain")."""
        return float(sum(self.latency_terms(spec).values()))

    def deadline_s(self, spec: LidarSpec) -> float:
        """The LiDAR frame deadline, s (default 2 periods + 0.05 s)."""
        if self.frame_deadline_s is not None:
            return float(self.frame_deadline_s)
        return 2.0 * self.lidar_period(spec) + 0.05


__all__ = ["SAFETY_ARCHITECTURES", "SafetyConfig", "SafetyConfigError"]
