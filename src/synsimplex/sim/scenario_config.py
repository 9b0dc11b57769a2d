"""A scenario, validated (:class:`ScenarioConfig`), and a scene drawn from it for a seed
(:class:`ScenarioInstance`); paper §Evaluation Setup, docs/simulator.md "Scenario files".

:meth:`ScenarioConfig.sample` draws a concrete :class:`ScenarioInstance` for a seed (the same seed
gives the same instance for every architecture, so architectures are compared on identical
scenes and identical ML faults). The sections live in :mod:`synsimplex.sim.scenario_sections`,
the obstacle placement in :mod:`synsimplex.sim.scenario_placement`, the file loading in
:mod:`synsimplex.sim.scenario_files`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from pydantic import Field, model_validator

from synsimplex.architectures import ARCHITECTURES
from synsimplex.errors import Error
from synsimplex.lidar.sensors import LidarSpec, get_sensor
from synsimplex.sim.distributions import FrozenModel, draw
from synsimplex.sim.scenario_placement import _check_obstacle, _place, _static_or_moving_away
from synsimplex.sim.scenario_sections import (EgoConfig, FaultConfig, LidarConfig, MutationConfig, ObstacleConfig,
                                             RoadConfig, SimConfig)
from synsimplex.sim.world_config import LidarMountConfig, ObstacleSpec, WorldConfig
from synsimplex.validation import is_integer

FAULT_TYPES: tuple[str, ...] = ("replay", "drop", "none", "crash")
PRESET_RATES_HZ: dict[str, float] = {"default": 10.0, "paper": 2.0}


class ScenarioError(Error, ValueError):
    """An invalid scenario; the message names the field and the value."""


class ScenarioConfig(FrozenModel):
    """One scenario (see :mod:`synsimplex.sim.scenarios` and docs/simulator.md)."""

    name: str
    experiment: str
    description: str = ""
    preset: Literal["default", "paper"] = "default"
    runs: int = Field(10, ge=1)
    architectures: tuple[Literal["ml", "ps", "ss-m2s", "ss-s2m", "ss"], ...] = ARCHITECTURES
    road: RoadConfig = RoadConfig()
    ego: EgoConfig = EgoConfig()
    lidar: LidarConfig = LidarConfig()
    obstacles: tuple[ObstacleConfig, ...] = ()
    safety: dict[str, Any] = Field(default_factory=dict)
    fault: FaultConfig = FaultConfig()
    mission: dict[str, Any] = Field(default_factory=dict)
    sim: SimConfig = SimConfig()
    #: mutation switches of the boundary campaign only (scenario_sections.py MutationConfig)
    mutation: MutationConfig = MutationConfig()

    @model_validator(mode="after")
    def _consistent(self) -> "ScenarioConfig":
        road = self.road
        if self.ego.lane >= road.n_lanes:
            raise ValueError(f"ego.lane {self.ego.lane} is off the road (road.n_lanes = {road.n_lanes})")
        if self.lidar.phase_s * self.rate_hz >= 1.0:
            raise ValueError(f"lidar.phase_s {self.lidar.phase_s} must be below one frame period ({1.0 / self.rate_hz:g} s)")
        if self.ego.vehicle.width_m >= road.lane_width_m:
            raise ValueError(f"ego.vehicle.width_m {self.ego.vehicle.width_m} does not fit road.lane_width_m {road.lane_width_m}")
        for i, ob in enumerate(self.obstacles):
            _check_obstacle(self, i, ob)
        return self

    # --- derived ------------------------------------------------------------------------
    @property
    def rate_hz(self) -> float:
        """LiDAR frame rate, Hz (explicit ``lidar.rate_hz`` or the preset's)."""
        return float(self.lidar.rate_hz) if self.lidar.rate_hz is not None else PRESET_RATES_HZ[self.preset]

    def lidar_spec(self) -> LidarSpec:
        """The LiDAR spec with the frame rate as its rotation rate (τ includes 1 / rate)."""
        return _lidar_spec(self.lidar.sensor, self.lidar.mount_height_m, self.rate_hz)

    def front_overhang_m(self) -> float:
        return 0.5 * self.ego.vehicle.length_m - self.lidar.x_offset_m

    def safety_overrides(self) -> dict[str, Any]:
        """``safety`` fields for :meth:`SafetyConfig.for_architecture`: the set-up's own timing
        (``control_period_s`` = ``sim.dt_s``; the brake actuator's ``actuator_dead_time_s`` and
        ``brake_ramp_s`` and the full-throttle ``max_accel_mps2`` from ``ego.vehicle``, the layer's
        assumption = the vehicle's), then the
        scenario's ``safety`` section, which wins (a mutant that lets the layer assume an ideal
        brake sets them there). A field the installed SafetyConfig does not have is left out."""
        vehicle = self.ego.vehicle
        timing = {"control_period_s": self.sim.dt_s, "actuator_dead_time_s": vehicle.brake_dead_time_s,
                  "brake_ramp_s": vehicle.brake_ramp_s}
        # the speed governor's vehicle: its full-throttle acceleration (issue 18)
        vehicle_bounds = {"max_accel_mps2": vehicle.max_accel_mps2} if "max_accel_mps2" in _safety_config_fields() else {}
        merged = {**timing, **vehicle_bounds, **self.safety}
        known = _safety_config_fields()
        if all(k in known for k in timing):
            return merged
        return _fold_timing_into_latency(merged, known)

    def safe_speed(self) -> Any:
        """The *computed* v_max_safe of this set-up (a ``SafeSpeed`` with its terms): a user
        ``safety.speed_cap_mps`` is left out (issue 11: a cap is what the user asks the layer to
        enforce, not what the guarantee supports; see :attr:`user_speed_cap_mps`)."""
        items = {k: v for k, v in self.safety_overrides().items() if k != "speed_cap_mps"}
        return _safe_speed(self.lidar_spec(), tuple(sorted(items.items(), key=lambda kv: kv[0])),
                           self.front_overhang_m())

    def v_max_safe_mps(self) -> float:
        s = self.safe_speed()
        return float(s) if isinstance(s, (int, float)) else float(s.v_max_mps)

    @property
    def user_speed_cap_mps(self) -> float | None:
        """``safety.speed_cap_mps`` as given (None: the layer caps at the computed v_max_safe)."""
        cap = self.safety.get("speed_cap_mps")
        return None if cap is None else float(cap)

    def range_noise_model_m(self) -> float:
        """Largest LiDAR range-noise σ (m) the detection guarantee's noise model covers: the σ the
        safety layer's health check accepts (``SafetyConfig.health_range_noise_limit_m``: its
        ``health_max_range_noise_m``, by default the sensor's bound the derivation uses)."""
        from synsimplex.safety.layer import SafetyConfig

        value = self.safety.get("health_max_range_noise_m")
        return SafetyConfig(health_max_range_noise_m=None if value is None else float(value)) \
            .health_range_noise_limit_m(self.lidar_spec())

    @property
    def sensor_healthy(self) -> bool:
        """The LiDAR as the guarantee assumes it: no dropout and range noise within
        :meth:`range_noise_model_m` (issue 11: sensor health is part of the validity domain)."""
        return (self.lidar.dropout == 0.0 and self.lidar.noise_std_m <= self.range_noise_model_m()
                and self.lidar.fault is None and self.bounded_noise_absorbed())

    def bounded_noise_absorbed(self) -> bool:
        """``lidar.noise_pattern`` (bounded noise at the sensor's stated bounds, inside the
        ``noise_aware`` model) is in the guarantee's domain when the layer's distance margin
        absorbs it: scale·d − offset ≤ d − (σ + d·σ_a) for every d up to d_det (a linear bound:
        checked at 0 and d_det; lidar/noise_patterns.py ``noise_distance_offset_m``)."""
        if self.lidar.noise_pattern is None:
            return True
        from synsimplex.lidar.ground import ANGLE_NOISE_BOUND_RAD, range_noise_bound_m
        from synsimplex.lidar.noise_patterns import noise_distance_offset_m

        safe = self.safe_speed()
        terms = {} if isinstance(safe, (int, float)) else dict(safe.terms)
        margin = terms.get("margin") or {}
        scale, offset = float(margin.get("scale", 1.0)), float(margin.get("offset_m", 0.0))
        d_det = float(terms.get("d_det_m", 0.0) or 0.0)
        sigma = range_noise_bound_m(self.lidar_spec())
        return all(d - scale * d + offset >= noise_distance_offset_m(sigma, ANGLE_NOISE_BOUND_RAD, d) - 1e-9
                   for d in (0.0, d_det))

    def road_model(self) -> Any:
        """The road model the safety layer states (``SafetyConfig.road_model`` of this set-up's
        safety fields, lidar/road_model.py): the bounds a graded world must stay within."""
        items = {k: v for k, v in self.safety_overrides().items() if k != "speed_cap_mps"}
        return _road_model(tuple(sorted(items.items(), key=lambda kv: kv[0])))

    def road_envelope_violation(self) -> str | None:
        """Why the simulated road is outside the layer's road model (None: inside): the grade
        beyond ``grade_max``, or the LiDAR's pitch relative to the road ahead beyond the model's
        ±γ = atan(relative_grade_max) + pitch_tolerance (docs/detectability.md "Road model")."""
        if self.road.grade == 0.0 and self.lidar.pitch_deg == 0.0:
            return None
        road = self.road_model()
        if abs(self.road.grade) > road.grade_max + 1e-12:
            return f"road.grade {self.road.grade!r} beyond the layer's road_grade_max {road.grade_max!r}"
        gamma_deg = math.degrees(road.slope_bound_rad)
        if abs(self.lidar.pitch_deg) > gamma_deg + 1e-12:
            return (f"lidar.pitch_deg {self.lidar.pitch_deg!r} beyond the layer's road model "
                    f"±{gamma_deg:.6g}° (atan(road_relative_grade_max) + road_pitch_tolerance_deg)")
        return None

    def world_config(self) -> WorldConfig:
        lidar = LidarMountConfig(spec=self.lidar_spec(), x_offset_m=self.lidar.x_offset_m,
                                 noise_std_m=self.lidar.noise_std_m, dropout=self.lidar.dropout,
                                 organized=self.lidar.organized, phase_s=self.lidar.phase_s,
                                 fault=None if self.lidar.fault is None else self.lidar.fault.fault(),
                                 noise_pattern=self.lidar.noise_pattern, pitch_rad=math.radians(self.lidar.pitch_deg))
        return WorldConfig(n_lanes=self.road.n_lanes, lane_width_m=self.road.lane_width_m,
                           route_length_m=self.road.route_length_m, dt_s=self.sim.dt_s,
                           vehicle=self.ego.vehicle.params(), lidar=lidar, road_grade=self.road.grade)

    def without_obstacles(self) -> "ScenarioConfig":
        """The same scenario with no obstacles (the nominal run that the replay fault records)."""
        return self.model_copy(update={"obstacles": ()})

    def sample(self, seed: int) -> "ScenarioInstance":
        """Draw the concrete scene for ``seed`` (documented order: ego, then each obstacle)."""
        if not is_integer(seed) or seed < 0:
            raise ScenarioError(f"seed must be an integer >= 0, got {seed!r}")
        ss = np.random.SeedSequence([int(seed), 0x5C3A])
        s_scene, s_mission, s_world = ss.spawn(3)
        rng = np.random.default_rng(s_scene)
        cruise = float(draw(self.ego.cruise_speed_mps, rng))
        initial = cruise if self.ego.initial_speed_mps is None else float(draw(self.ego.initial_speed_mps, rng))
        values: dict[str, Any] = {"cruise_speed_mps": cruise, "initial_speed_mps": initial}
        obstacles = []
        overhang = self.front_overhang_m()
        for i, ob in enumerate(self.obstacles):
            spec, drawn = _place(self, ob, rng, overhang, object_id=i + 1)
            obstacles.append(spec)
            values.update({f"obstacle{i}_{k}": v for k, v in drawn.items()})
        safe = self.safe_speed()
        v_max = float(safe) if isinstance(safe, (int, float)) else float(safe.v_max_mps)
        terms = {} if isinstance(safe, (int, float)) else dict(safe.terms)
        road_violation = self.road_envelope_violation()
        if self.road.grade != 0.0 or self.lidar.pitch_deg != 0.0:  # a graded world's records say why
            values["road_envelope"] = road_violation or "in"
        return ScenarioInstance(
            scenario=self, seed=int(seed), cruise_speed_mps=cruise, initial_speed_mps=initial,
            obstacles=tuple(obstacles), world_config=self.world_config(), v_max_safe_mps=v_max,
            v_max_terms=terms, values=values,
            mission_seed=int(s_mission.generate_state(1)[0]), world_seed=int(s_world.generate_state(1)[0]),
            user_speed_cap_mps=self.user_speed_cap_mps, sensor_healthy=self.sensor_healthy,
            road_violation=road_violation,
        )


@dataclass(frozen=True)
class ScenarioInstance:
    """A sampled scene: everything an episode needs, plus the drawn values for the records."""

    scenario: ScenarioConfig
    seed: int
    cruise_speed_mps: float
    initial_speed_mps: float
    obstacles: tuple[ObstacleSpec, ...]
    world_config: WorldConfig
    v_max_safe_mps: float
    v_max_terms: dict = field(default_factory=dict)
    values: dict = field(default_factory=dict)
    mission_seed: int = 0
    world_seed: int = 0
    user_speed_cap_mps: float | None = None
    sensor_healthy: bool = True
    #: why the road grade / LiDAR pitch is outside the layer's road model (None: inside)
    road_violation: str | None = None

    @property
    def in_envelope(self) -> bool:
        """Inside the guarantee envelope: speeds ≤ the *computed* v_max_safe (never a user cap),
        every obstacle ≥ h_min and ≥ the width the detectability analysis assumes, lanes
        noise-free (the paper's Assumption 3), every obstacle parked or moving straight away along
        the road (Assumption "Static Obstacles"), a healthy LiDAR (no dropout, range noise within
        the guarantee's noise model: Assumption "no sensor failure"), frames delivered within the
        latency budget (:attr:`delivery_within_budget`), no obstacle revealed nearer than d_det,
        the road grade and the LiDAR's pitch within the layer's road model (:attr:`road_violation`).
        The speeds are the drawn parameters
        (cruise, initial); a run's record judges the speed driven instead (:meth:`in_envelope_at`)."""
        return self.in_envelope_at(max(self.cruise_speed_mps, self.initial_speed_mps))

    def in_envelope_at(self, max_speed_mps: float) -> bool:
        """:attr:`in_envelope` with the ego's largest speed ``max_speed_mps`` (m/s; the speed an
        episode actually drove, issue 18) in place of the speed parameters; 1e-9 m/s of float slack."""
        if not self.sensor_healthy or self.road_violation is not None:
            return False
        h_min = self.v_max_terms.get("h_min_m", 0.0)
        width = self.v_max_terms.get("width_m") or 0.0
        speeds_ok = float(max_speed_mps) <= self.v_max_safe_mps + 1e-9
        lanes = (self.scenario.mission or {}).get("lanes", {}) or {}
        lanes_ok = float(lanes.get("offset_std_m", 0.0)) == 0.0 and float(lanes.get("point_noise_std_m", 0.0)) == 0.0
        obs_ok = all(o.height_m >= h_min and o.width_m >= width - 1e-9 for o in self.obstacles)
        # an obstacle hidden until it is nearer than the layer's d_det is outside the guarantee
        # (detected within d_det, Assumption "no occlusion"): a later reveal is not a counterexample
        d_det = float(self.v_max_terms.get("d_det_m") or 0.0)
        revealed_ok = all(o.reveal_distance_m is None or o.reveal_distance_m >= d_det - 1e-6 for o in self.obstacles)
        return bool(speeds_ok and lanes_ok and obs_ok and revealed_ok and self.delivery_within_budget
                    and all(_static_or_moving_away(o) for o in self.obstacles))

    @property
    def delivery_within_budget(self) -> bool:
        """``sim.frame_delivery_delay_s`` within what τ budgets from capture to the decision
        (detection deadline + control period; latency terms of v_max_safe)."""
        delay = self.scenario.sim.frame_delivery_delay_s
        if delay == 0.0:
            return True
        parts = self.v_max_terms.get("latency_terms") or {}
        budget = float(parts.get("detection_deadline_s", 0.0)) + float(parts.get("control_period_s", 0.0))
        return delay <= budget + 1e-9


@functools.lru_cache(maxsize=64)
def _lidar_spec(sensor: str, mount_height_m: float | None, rate_hz: float) -> LidarSpec:
    spec = get_sensor(sensor, mount_height_m=mount_height_m)
    return spec.with_(rotation_hz=float(rate_hz))


def _fold_timing_into_latency(merged: dict[str, Any], known: frozenset[str]) -> dict[str, Any]:
    """For a SafetyConfig without the separate timing fields: the control period, the dead time and
    half the ramp added to ``control_latency_s``. An ideal brake ``td + tr / 2`` s late stops
    ``a tr² / 24`` m *later* than the real profile (dead time ``td``, linear ramp ``tr`` to ``a``):
    ``v td + v tr - a tr²/6 + (v - a tr/2)²/(2a) = v²/(2a) + v (td + tr/2) - a tr²/24``, so the fold is
    conservative."""
    from synsimplex.safety.envelope import PS_CONTROL_LATENCY_S

    out = {k: v for k, v in merged.items() if k in known or k not in ("control_period_s", "actuator_dead_time_s",
                                                                       "brake_ramp_s")}
    extra = (float(merged.get("control_period_s", 0.0)) + float(merged.get("actuator_dead_time_s", 0.0))
             + 0.5 * float(merged.get("brake_ramp_s", 0.0)))
    out["control_latency_s"] = float(merged.get("control_latency_s", PS_CONTROL_LATENCY_S)) + extra
    return out


@functools.lru_cache(maxsize=1)
def _safety_config_fields() -> frozenset[str]:
    """Field names of the installed :class:`SafetyConfig`."""
    import dataclasses

    from synsimplex.safety.layer import SafetyConfig

    return frozenset(f.name for f in dataclasses.fields(SafetyConfig))


@functools.lru_cache(maxsize=64)
def _road_model(safety_items: tuple) -> Any:
    from synsimplex.safety.layer import SafetyConfig

    return SafetyConfig.for_architecture("ps", **dict(safety_items)).road_model


@functools.lru_cache(maxsize=64)
def _safe_speed(spec: LidarSpec, safety_items: tuple, front_overhang_m: float) -> Any:
    from synsimplex.safety.layer import SafetyConfig, SafetyLayer

    config = SafetyConfig.for_architecture("ps", **dict(safety_items))
    return SafetyLayer(spec, config, clock=None).safe_speed(front_overhang_m)  # simulated: no wall clock
