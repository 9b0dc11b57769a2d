"""Scenario files of the closed-loop evaluation (paper §Evaluation Setup: Exp 1, Exp 2, S2M study).

A scenario is a YAML file (``examples/scenarios/*.yaml``) validated into a frozen
:class:`ScenarioConfig` (pydantic, unknown keys rejected). Every randomized quantity is a
*distribution*: a plain number (constant) or one of

``{dist: uniform, low: a, high: b}`` · ``{dist: normal, mean: m, std: s, low: a, high: b}``
(truncated to [low, high] by resampling; the bounds default to mean ± 3 std) ·
``{dist: choice, values: [...], weights: [...]}``.

:meth:`ScenarioConfig.sample` draws a concrete :class:`ScenarioInstance` for a seed (the same seed
gives the same instance for every architecture, so architectures are compared on identical
scenes and identical ML faults). :func:`load_scenario` reads a file or a name and applies
``--set key=value`` overrides (dotted keys, list indices as numbers, YAML-typed values)::

    load_scenario("exp2_near_lane", {"ego.cruise_speed_mps": "15", "obstacles.0.kind": "truck",
                                     "lidar.rate_hz": "10", "preset": "default"})

Presets: ``paper`` = the paper's CARLA set-up (LiDAR frames at 2 Hz — "LiDAR measurements are
collected at 2 Hz" — and an ML cruise speed above v_max_safe, which load_scenario checks);
``default`` = LiDAR frames at 10 Hz and no speed requirement. An explicit ``lidar.rate_hz`` wins.
See docs/simulator.md for the distributions of the shipped scenarios.
"""

from __future__ import annotations

import copy
import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal, Mapping, Union

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from synsimplex.errors import Error
from synsimplex.architectures import ARCHITECTURES  # defined once (re-exported here)
from synsimplex.lidar.sensors import LidarSpec, SpecError, get_sensor
from synsimplex.sim.world import OBSTACLE_KINDS, LidarMountConfig, ObstacleSpec, VehicleParams, WorldConfig

FAULT_TYPES: tuple[str, ...] = ("replay", "drop", "none", "crash")
PRESET_RATES_HZ: dict[str, float] = {"default": 10.0, "paper": 2.0}

#: where scenario names are looked up (the repository's examples/scenarios, then the working dir)
SCENARIO_DIRS: tuple[Path, ...] = (
    Path(__file__).resolve().parents[3] / "examples" / "scenarios",
    Path.cwd() / "examples" / "scenarios",
)
ALIASES: dict[str, str] = {"exp1": "exp1_in_lane", "exp2": "exp2_near_lane", "s2m": "s2m_planner"}


class ScenarioError(Error, ValueError):
    """An invalid scenario; the message names the field and the value."""


class _Model(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


# --------------------------------------------------------------------------------------------
# distributions
# --------------------------------------------------------------------------------------------
class Uniform(_Model):
    """Uniform on [low, high]."""

    dist: Literal["uniform"]
    low: float
    high: float

    @model_validator(mode="after")
    def _order(self) -> "Uniform":
        if not (math.isfinite(self.low) and math.isfinite(self.high)) or self.low > self.high:
            raise ValueError(f"uniform needs finite low <= high, got low={self.low!r}, high={self.high!r}")
        return self


class Normal(_Model):
    """Normal(mean, std) truncated to [low, high] (default mean ± 3 std) by resampling."""

    dist: Literal["normal"]
    mean: float
    std: float = Field(ge=0.0)
    low: float | None = None
    high: float | None = None

    @model_validator(mode="after")
    def _bounds(self) -> "Normal":
        lo, hi = self.bounds()
        if not (math.isfinite(self.mean) and math.isfinite(self.std)) or not lo <= self.mean <= hi:
            raise ValueError(f"normal needs finite mean within [low, high], got mean={self.mean!r}, bounds=({lo}, {hi})")
        return self

    def bounds(self) -> tuple[float, float]:
        lo = self.mean - 3 * self.std if self.low is None else self.low
        hi = self.mean + 3 * self.std if self.high is None else self.high
        return float(lo), float(hi)


class Choice(_Model):
    """One of ``values`` (optionally weighted)."""

    dist: Literal["choice"]
    values: tuple[Any, ...] = Field(min_length=1)
    weights: tuple[float, ...] | None = None

    @model_validator(mode="after")
    def _weights(self) -> "Choice":
        if self.weights is not None:
            if len(self.weights) != len(self.values) or any(w < 0 for w in self.weights) or sum(self.weights) <= 0:
                raise ValueError(f"choice weights must be {len(self.values)} non-negative numbers with a positive sum, got {self.weights!r}")
        return self


Dist = Annotated[Union[Uniform, Normal, Choice], Field(discriminator="dist")]
Number = Union[float, Dist]


def support(d: Any) -> tuple[float, float]:
    """(min, max) a distribution can produce."""
    if isinstance(d, Uniform):
        return d.low, d.high
    if isinstance(d, Normal):
        return d.bounds()
    if isinstance(d, Choice):
        vals = [float(v) for v in d.values]
        return min(vals), max(vals)
    return float(d), float(d)


def draw(d: Any, rng: np.random.Generator) -> Any:
    """One sample of a distribution (a constant is returned as is)."""
    if isinstance(d, Uniform):
        return float(rng.uniform(d.low, d.high))
    if isinstance(d, Normal):
        lo, hi = d.bounds()
        if d.std == 0:
            return float(d.mean)
        for _ in range(10000):
            x = float(rng.normal(d.mean, d.std))
            if lo <= x <= hi:
                return x
        return float(min(max(d.mean, lo), hi))
    if isinstance(d, Choice):
        p = None if d.weights is None else np.asarray(d.weights, float) / sum(d.weights)
        return d.values[int(rng.choice(len(d.values), p=p))]
    return d


def _check_support(name: str, d: Any, *, lo: float | None = None, lo_open: bool = False, hi: float | None = None) -> None:
    try:
        a, b = support(d)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numeric, got {d!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ValueError(f"{name} must be finite, got {d!r}")
    if lo is not None and (a <= lo if lo_open else a < lo):
        raise ValueError(f"{name} must be {'>' if lo_open else '>='} {lo} for every value, but it can be {a!r}")
    if hi is not None and b > hi:
        raise ValueError(f"{name} must be <= {hi} for every value, but it can be {b!r}")


# --------------------------------------------------------------------------------------------
# sections
# --------------------------------------------------------------------------------------------
class RoadConfig(_Model):
    """The straight road."""

    n_lanes: int = Field(3, ge=1, le=8)
    lane_width_m: float = Field(3.5, gt=0.0, le=10.0)
    route_length_m: float = Field(200.0, gt=0.0)


class VehicleConfig(_Model):
    """The ego's body and actuators (:class:`synsimplex.sim.world.VehicleParams`)."""

    length_m: float = Field(4.8, gt=0.0)
    width_m: float = Field(2.0, gt=0.0)
    max_accel_mps2: float = Field(3.0, gt=0.0)
    brake_decel_mps2: float = Field(7.0, gt=0.0)
    coast_decel_mps2: float = Field(0.5, ge=0.0)
    max_steer_rad: float = Field(0.6, gt=0.0, lt=math.pi / 2)
    max_speed_mps: float = Field(40.0, gt=0.0)
    #: brake actuator (sim/world.py BrakeActuator; docs/simulator.md "Brake actuator")
    brake_dead_time_s: float = Field(0.1, ge=0.0, le=2.0)
    brake_ramp_s: float = Field(0.2, ge=0.0, le=2.0)

    def params(self) -> VehicleParams:
        return VehicleParams(**self.model_dump())


class EgoConfig(_Model):
    """The ego: start lane, the ML layer's cruise speed and the initial speed (None = cruise)."""

    lane: int = Field(1, ge=0)
    cruise_speed_mps: Number = 20.0
    initial_speed_mps: Number | None = None
    vehicle: VehicleConfig = VehicleConfig()

    @field_validator("cruise_speed_mps")
    @classmethod
    def _cruise(cls, v: Any) -> Any:
        _check_support("ego.cruise_speed_mps", v, lo=0.0, lo_open=True)
        return v

    @field_validator("initial_speed_mps")
    @classmethod
    def _initial(cls, v: Any) -> Any:
        if v is not None:
            _check_support("ego.initial_speed_mps", v, lo=0.0)
        return v


class LidarConfig(_Model):
    """The safety layer's LiDAR on the ego (``rate_hz`` None = the preset's rate)."""

    sensor: str = "carla-64"
    rate_hz: float | None = Field(None, gt=0.0, le=100.0)
    mount_height_m: float | None = Field(None, ge=0.0)
    x_offset_m: float = 0.0
    noise_std_m: float = Field(0.0, ge=0.0)
    dropout: float = Field(0.0, ge=0.0, lt=1.0)
    #: time of the first frame, s (frames every 1 / rate from then on; must be below one period)
    phase_s: float = Field(0.0, ge=0.0, lt=10.0)
    #: organized frames (range images) rather than point clouds: identical episodes, faster
    #: (sim/world.py LidarMountConfig.organized)
    organized: bool = True


class ObstacleConfig(_Model):
    """An obstacle: parked, or moving at a constant ``speed_mps`` (m/s, default 0) along
    ``heading_rad`` (world frame, rad, + = left; None = its yaw: 0 drives away along the road,
    pi/2 crosses the road to the left) — see docs/beyond-the-paper.md.

    ``distance_m``: from the ego's front bumper to the obstacle's rear face at t = 0 (m, > 0).
    Lateral placement, one of: ``lateral_offset_m`` (centre offset from its lane centre, + = left)
    or ``inner_edge_offset_m`` (for an obstacle in another lane than the ego's: distance of its
    edge nearest to the ego lane from the boundary on the ego's side of its lane, + = into its own
    lane, − = encroaching towards the ego lane). ``lane`` None = the ego's lane.
    """

    kind: str | Choice = "car"
    lane: int | None = Field(None, ge=0)
    distance_m: Number = 80.0
    lateral_offset_m: Number | None = None
    inner_edge_offset_m: Number | None = None
    yaw_rad: Number = 0.0
    length_m: float | None = Field(None, gt=0.0)
    width_m: float | None = Field(None, gt=0.0)
    height_m: float | None = Field(None, gt=0.0)
    speed_mps: Number = 0.0
    heading_rad: Number | None = None
    #: hidden from the LiDAR until the sensor is within this distance (m) of its footprint: the
    #: worst-case first detection (sim/world.py ObstacleSpec; None = always visible)
    reveal_distance_m: float | None = Field(None, gt=0.0, le=500.0)

    @field_validator("speed_mps")
    @classmethod
    def _speed(cls, v: Any) -> Any:
        _check_support("speed_mps", v, lo=0.0)
        return v

    @field_validator("heading_rad")
    @classmethod
    def _heading(cls, v: Any) -> Any:
        if v is not None:
            _check_support("heading_rad", v)
        return v

    @field_validator("distance_m")
    @classmethod
    def _distance(cls, v: Any) -> Any:
        _check_support("distance_m", v, lo=0.0, lo_open=True)
        return v

    @field_validator("kind")
    @classmethod
    def _kind(cls, v: Any) -> Any:
        kinds = v.values if isinstance(v, Choice) else (v,)
        for k in kinds:
            if k not in OBSTACLE_KINDS:
                raise ValueError(f"unknown obstacle kind {k!r}; use one of {sorted(OBSTACLE_KINDS)}")
        return v

    @model_validator(mode="after")
    def _lateral(self) -> "ObstacleConfig":
        if self.lateral_offset_m is not None and self.inner_edge_offset_m is not None:
            raise ValueError("give either lateral_offset_m or inner_edge_offset_m, not both")
        return self


class FaultConfig(_Model):
    """How the ML layer fails (paper §Fault Injection).

    ``replay``: the nominal actions recorded in the same scenario without the obstacles are
    replayed (the paper's injection); ``drop``: the obstacles' detections are dropped but the
    planner stays live (the S2M study); ``none``: nominal ML layer; ``crash``: the ML layer raises
    from ``crash_at_s`` on. ``object_ids`` None = every obstacle. ``replay_recompute``: what a
    replayed ML layer answers to S2M — ``none`` (the paper: an end-to-end policy takes no
    constraints) or ``live`` (a live planner, still blind to the obstacles, replans and takes over).
    """

    type: Literal["replay", "drop", "none", "crash"] = "replay"
    replay_recompute: Literal["none", "live"] = "none"
    object_ids: tuple[int, ...] | None = None
    crash_at_s: float = Field(2.0, ge=0.0)
    #: also report a decoy detection this far (m) behind each faulted obstacle, on its bearing, to
    #: the safety layer (mission/faults.py DecoyDetections); None = no decoys
    decoy_gap_m: float | None = Field(None, gt=0.0, le=200.0)


class SimConfig(_Model):
    """Episode protocol.

    ``end_when_passed``: end the episode (``"passed"``, not completed) once every obstacle lies
    behind the ego's rearmost point by ``passed_margin_m`` and none moves forward
    (:meth:`synsimplex.sim.world.World.obstacles_passed`): the rest of the route is an empty road,
    so the collision outcome is settled for a lane-keeping ML layer. For collision campaigns
    (docs/integrations.md); off by default because TC and RCR need the whole route.
    """

    dt_s: float = Field(0.05, gt=0.0, le=0.5)
    timeout_s: float = Field(40.0, gt=0.0)
    standstill_speed_mps: float = Field(0.05, gt=0.0)
    render_every: int = Field(2, ge=1)
    end_when_passed: bool = False
    passed_margin_m: float = Field(5.0, ge=0.0)
    #: a LiDAR frame reaches the safety layer this long after its capture (s; the first tick at or
    #: after it): the detector's compute time and the wait for the control tick, which τ budgets as
    #: detection deadline + control period (in the envelope while it is no longer). 0 = same tick.
    frame_delivery_delay_s: float = Field(0.0, ge=0.0, le=1.0)


class ScenarioConfig(_Model):
    """One scenario (see the module docstring and docs/simulator.md)."""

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
        ``brake_ramp_s`` from ``ego.vehicle``, the layer's assumption = the vehicle's), then the
        scenario's ``safety`` section, which wins (a mutant that lets the layer assume an ideal
        brake sets them there). A field the installed SafetyConfig does not have is left out."""
        vehicle = self.ego.vehicle
        timing = {"control_period_s": self.sim.dt_s, "actuator_dead_time_s": vehicle.brake_dead_time_s,
                  "brake_ramp_s": vehicle.brake_ramp_s}
        merged = {**timing, **self.safety}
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
        """Largest LiDAR range-noise σ (m) the detection guarantee's noise model covers: the
        safety layer's ``health_max_range_noise_m`` when its SafetyConfig has one, else 0 (the
        beam-geometry guarantee assumes exact ranges)."""
        import dataclasses

        from synsimplex.safety.layer import SafetyConfig

        known = {f.name: f for f in dataclasses.fields(SafetyConfig)}
        if "health_max_range_noise_m" not in known:
            return 0.0
        value = self.safety.get("health_max_range_noise_m", known["health_max_range_noise_m"].default)
        return 0.0 if value is None else float(value)

    @property
    def sensor_healthy(self) -> bool:
        """The LiDAR as the guarantee assumes it: no dropout and range noise within
        :meth:`range_noise_model_m` (issue 11: sensor health is part of the validity domain)."""
        return self.lidar.dropout == 0.0 and self.lidar.noise_std_m <= self.range_noise_model_m()

    def world_config(self) -> WorldConfig:
        lidar = LidarMountConfig(spec=self.lidar_spec(), x_offset_m=self.lidar.x_offset_m,
                                 noise_std_m=self.lidar.noise_std_m, dropout=self.lidar.dropout,
                                 organized=self.lidar.organized, phase_s=self.lidar.phase_s)
        return WorldConfig(n_lanes=self.road.n_lanes, lane_width_m=self.road.lane_width_m,
                           route_length_m=self.road.route_length_m, dt_s=self.sim.dt_s,
                           vehicle=self.ego.vehicle.params(), lidar=lidar)

    def without_obstacles(self) -> "ScenarioConfig":
        """The same scenario with no obstacles (the nominal run that the replay fault records)."""
        return self.model_copy(update={"obstacles": ()})

    def sample(self, seed: int) -> "ScenarioInstance":
        """Draw the concrete scene for ``seed`` (documented order: ego, then each obstacle)."""
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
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
        return ScenarioInstance(
            scenario=self, seed=int(seed), cruise_speed_mps=cruise, initial_speed_mps=initial,
            obstacles=tuple(obstacles), world_config=self.world_config(), v_max_safe_mps=v_max,
            v_max_terms=terms, values=values,
            mission_seed=int(s_mission.generate_state(1)[0]), world_seed=int(s_world.generate_state(1)[0]),
            user_speed_cap_mps=self.user_speed_cap_mps, sensor_healthy=self.sensor_healthy,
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

    @property
    def in_envelope(self) -> bool:
        """Inside the guarantee envelope: speeds ≤ the *computed* v_max_safe (never a user cap),
        every obstacle ≥ h_min and ≥ the width the detectability analysis assumes, lanes
        noise-free (the paper's Assumption 3), every obstacle parked or moving straight away along
        the road (Assumption "Static Obstacles"), a healthy LiDAR (no dropout, range noise within
        the guarantee's noise model: Assumption "no sensor failure"), frames delivered within the
        latency budget (:attr:`delivery_within_budget`)."""
        if not self.sensor_healthy:
            return False
        h_min = self.v_max_terms.get("h_min_m", 0.0)
        width = self.v_max_terms.get("width_m") or 0.0
        speeds_ok = max(self.cruise_speed_mps, self.initial_speed_mps) <= self.v_max_safe_mps
        lanes = (self.scenario.mission or {}).get("lanes", {}) or {}
        lanes_ok = float(lanes.get("offset_std_m", 0.0)) == 0.0 and float(lanes.get("point_noise_std_m", 0.0)) == 0.0
        obs_ok = all(o.height_m >= h_min and o.width_m >= width - 1e-9 for o in self.obstacles)
        return bool(speeds_ok and lanes_ok and obs_ok and self.delivery_within_budget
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


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------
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
def _safe_speed(spec: LidarSpec, safety_items: tuple, front_overhang_m: float) -> Any:
    from synsimplex.safety.layer import SafetyConfig, SafetyLayer

    config = SafetyConfig.for_architecture("ps", **dict(safety_items))
    return SafetyLayer(spec, config).safe_speed(front_overhang_m)


def _static_or_moving_away(o: ObstacleSpec) -> bool:
    """Parked, or moving straight along the road away from the ego (vx >= 0, no lateral motion):
    the motion the static-obstacle guarantee still covers (paper §Application, "Static Obstacles")."""
    vx, vy = o.velocity_xy()
    return vx >= 0.0 and abs(vy) <= 1e-9


def _obstacle_size(ob: ObstacleConfig, kind: str) -> tuple[float, float, float]:
    length, width, height = OBSTACLE_KINDS[kind]
    return (ob.length_m or length, ob.width_m or width, ob.height_m or height)


def _lateral_center_range(sc: ScenarioConfig, ob: ObstacleConfig, lane: int, width: float) -> tuple[float, float, str]:
    """World-y range of the obstacle centre over the lateral distribution's support."""
    w = sc.road.lane_width_m
    center = -lane * w
    if ob.inner_edge_offset_m is not None:
        lo, hi = support(ob.inner_edge_offset_m)
        ego = sc.ego.lane
        if lane > ego:  # right of the ego: the shared boundary is the lane's left edge
            edge = center + 0.5 * w
            return edge - hi - 0.5 * width, edge - lo - 0.5 * width, "inner_edge_offset_m"
        edge = center - 0.5 * w
        return edge + lo + 0.5 * width, edge + hi + 0.5 * width, "inner_edge_offset_m"
    lo, hi = support(ob.lateral_offset_m if ob.lateral_offset_m is not None else 0.0)
    return center + lo, center + hi, "lateral_offset_m"


def _check_obstacle(sc: ScenarioConfig, i: int, ob: ObstacleConfig) -> None:
    where = f"obstacles.{i}"
    lane = sc.ego.lane if ob.lane is None else ob.lane
    if lane >= sc.road.n_lanes:
        raise ValueError(f"{where}.lane {lane} is off the road (road.n_lanes = {sc.road.n_lanes})")
    if ob.inner_edge_offset_m is not None and lane == sc.ego.lane:
        raise ValueError(f"{where}.inner_edge_offset_m needs an obstacle lane other than the ego lane ({sc.ego.lane}); use lateral_offset_m")
    kinds = ob.kind.values if isinstance(ob.kind, Choice) else (ob.kind,)
    road_left = 0.5 * sc.road.lane_width_m
    road_right = road_left - sc.road.n_lanes * sc.road.lane_width_m
    for kind in kinds:
        length, width, _ = _obstacle_size(ob, kind)
        lo, hi, fname = _lateral_center_range(sc, ob, lane, width)
        if hi + 0.5 * width > road_left + 1e-9 or lo - 0.5 * width < road_right - 1e-9:
            raise ValueError(
                f"{where}.{fname}: a {kind} ({width} m wide) would be placed off the road: its footprint spans "
                f"y in [{lo - 0.5 * width:.2f}, {hi + 0.5 * width:.2f}] m, the road y in [{road_right:.2f}, {road_left:.2f}] m"
            )
        _, d_hi = support(ob.distance_m)
        if d_hi + length > sc.road.route_length_m:
            raise ValueError(
                f"{where}.distance_m can be {d_hi!r} m: a {kind} would end beyond the route "
                f"(road.route_length_m = {sc.road.route_length_m!r} m)"
            )
    y_lo, y_hi = support(ob.yaw_rad)
    if max(abs(y_lo), abs(y_hi)) > math.pi / 2:
        raise ValueError(f"{where}.yaw_rad must stay within ±pi/2, got support ({y_lo}, {y_hi})")


def _place(sc: ScenarioConfig, ob: ObstacleConfig, rng: np.random.Generator, overhang: float, *,
           object_id: int) -> tuple[ObstacleSpec, dict]:
    kind = str(draw(ob.kind, rng)) if isinstance(ob.kind, Choice) else ob.kind
    length, width, height = _obstacle_size(ob, kind)
    lane = sc.ego.lane if ob.lane is None else ob.lane
    distance = float(draw(ob.distance_m, rng))
    w = sc.road.lane_width_m
    center = -lane * w
    drawn: dict[str, Any] = {"kind": kind, "lane": lane, "distance_m": distance, "height_m": height}
    if ob.inner_edge_offset_m is not None:
        off = float(draw(ob.inner_edge_offset_m, rng))
        if lane > sc.ego.lane:
            y = center + 0.5 * w - off - 0.5 * width
        else:
            y = center - 0.5 * w + off + 0.5 * width
        drawn["inner_edge_offset_m"] = off
        drawn["encroaches"] = off < 0.0
    else:
        off = float(draw(ob.lateral_offset_m, rng)) if ob.lateral_offset_m is not None else 0.0
        y = center + off
        drawn["lateral_offset_m"] = off
    yaw = float(draw(ob.yaw_rad, rng))
    x = overhang + distance + 0.5 * length  # ego reference point at x = 0
    drawn.update({"x_m": x, "y_m": y, "yaw_rad": yaw})
    # drawn after everything else (constants draw nothing): parked scenes sample exactly as before
    speed = float(draw(ob.speed_mps, rng))
    heading = None if ob.heading_rad is None else float(draw(ob.heading_rad, rng))
    if speed > 0.0:
        drawn.update({"speed_mps": speed, "heading_rad": yaw if heading is None else heading})
    if ob.reveal_distance_m is not None:
        drawn["reveal_distance_m"] = float(ob.reveal_distance_m)
    return ObstacleSpec(x, y, length, width, height, yaw, kind, object_id, speed_mps=speed, heading_rad=heading,
                        reveal_distance_m=ob.reveal_distance_m), drawn


# --------------------------------------------------------------------------------------------
# loading
# --------------------------------------------------------------------------------------------
def scenario_names() -> list[str]:
    """Names of the scenarios shipped in examples/scenarios."""
    names: set[str] = set()
    for d in SCENARIO_DIRS:
        if d.is_dir():
            names.update(p.stem for p in d.glob("*.yaml"))
    return sorted(names)


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """A file path as given, or ``<examples/scenarios>/<name>.yaml`` (aliases exp1, exp2, s2m)."""
    p = Path(name_or_path)
    if p.suffix.lower() in (".yaml", ".yml"):
        if not p.exists():
            raise ScenarioError(f"scenario file {str(p)!r} does not exist")
        return p
    name = ALIASES.get(str(name_or_path), str(name_or_path))
    for d in SCENARIO_DIRS:
        cand = d / f"{name}.yaml"
        if cand.exists():
            return cand
    raise ScenarioError(f"unknown scenario {str(name_or_path)!r}: use a YAML file or one of {', '.join(scenario_names()) or '(none found)'}")


#: libyaml's safe loader when the wheel has it (the same YAML 1.1 resolution, ~10x faster: a
#: 10,000-draw campaign parses 100,000 override values up front)
_SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


#: deepest nesting of mappings/lists accepted in a scenario or campaign file (the shipped ones use 4)
MAX_YAML_DEPTH = 32


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate mapping keys (plain PyYAML keeps the last silently)."""


def _construct_unique_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    loader.flatten_mapping(node)
    out: dict = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            duplicate = key in out
        except TypeError:
            raise yaml.constructor.ConstructorError(None, None, f"unhashable mapping key {key!r}",
                                                    key_node.start_mark) from None
        if duplicate:
            raise yaml.constructor.ConstructorError(None, None, f"duplicate key {key!r}", key_node.start_mark)
        out[key] = loader.construct_object(value_node, deep=deep)
    return out


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_unique_mapping)


def _depth(obj: Any, limit: int) -> int:
    """Nesting depth of mappings/lists, counted up to ``limit + 1`` (iteratively: no recursion)."""
    deepest, stack = 0, [(obj, 1)]
    while stack:
        node, d = stack.pop()
        if isinstance(node, (dict, list, tuple)):
            deepest = max(deepest, d)
            if deepest > limit:
                return deepest
            stack.extend((v, d + 1) for v in (node.values() if isinstance(node, dict) else node))
    return deepest


def strict_yaml_load(text: str) -> Any:
    """Parse a scenario or campaign file: duplicate keys are an error (``yaml.YAMLError`` naming
    the key and line), and so is nesting deeper than :data:`MAX_YAML_DEPTH` (``ValueError``; a
    deeper document would exhaust the parser's recursion)."""
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)
    except RecursionError:
        raise ValueError(f"nested more than {MAX_YAML_DEPTH} levels deep") from None
    if _depth(data, MAX_YAML_DEPTH) > MAX_YAML_DEPTH:
        raise ValueError(f"nested more than {MAX_YAML_DEPTH} levels deep")
    return data


@functools.lru_cache(maxsize=32)
def _parsed_text(text: str) -> Any:
    """:func:`strict_yaml_load` of a scenario file's text, cached on the text (a campaign loads the
    same file once per draw; callers get a deep copy; errors are not cached)."""
    return strict_yaml_load(text)


def _parse_value(text: Any) -> Any:
    if not isinstance(text, str):
        return text
    try:
        value = yaml.load(text, Loader=_SAFE_LOADER) if text.strip() else ""
    except yaml.YAMLError as exc:
        raise ScenarioError(f"cannot parse override value {text!r} as YAML: {exc}") from None
    except RecursionError:
        raise ScenarioError(f"override value {text[:40]!r}… is nested more than {MAX_YAML_DEPTH} levels deep") from None
    if isinstance(value, (dict, list)) and _depth(value, MAX_YAML_DEPTH) > MAX_YAML_DEPTH:
        raise ScenarioError(f"override value {text[:40]!r}… is nested more than {MAX_YAML_DEPTH} levels deep")
    return value


def _model_for(annotation: Any) -> list[Any]:
    """BaseModel classes reachable from a field annotation (through Optional/Union/Annotated/tuple)."""
    import typing

    out: list[Any] = []
    origin = typing.get_origin(annotation)
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    for arg in typing.get_args(annotation):
        out.extend(_model_for(arg))
    if origin is Annotated:
        out.extend(_model_for(typing.get_args(annotation)[0]))
    return out


def _check_key(model: type[BaseModel], parts: list[str], full: str) -> None:
    """Raise ScenarioError if the dotted key does not name a field (free-form dicts accept anything)."""
    import typing

    if not parts:
        return
    head, rest = parts[0], parts[1:]
    fields_ = model.model_fields
    if head not in fields_:
        raise ScenarioError(f"--set {full}: unknown key {head!r}; known here: {', '.join(sorted(fields_))}")
    ann = fields_[head].annotation
    if not rest:
        return
    origin = typing.get_origin(ann)
    if ann is dict or origin is dict or (origin is Union and dict in [typing.get_origin(a) or a for a in typing.get_args(ann)]):
        return
    sub = _model_for(ann)
    if typing.get_origin(ann) is tuple or any(typing.get_origin(a) is tuple for a in typing.get_args(ann)):
        if not rest[0].isdigit():
            raise ScenarioError(f"--set {full}: {head} is a list; index it with a number (e.g. {head}.0.…)")
        rest = rest[1:]
        if not rest:
            return
    if not sub:
        raise ScenarioError(f"--set {full}: {head} is a value, it has no sub-key {rest[0]!r}")
    errors = []
    for m in sub:
        try:
            _check_key(m, rest, full)
            return
        except ScenarioError as exc:
            errors.append(str(exc))
    raise ScenarioError(errors[0])


def apply_overrides(raw: dict, overrides: Mapping[str, Any] | None) -> dict:
    """Apply ``{dotted.key: value}`` overrides to a raw scenario mapping (values parsed as YAML)."""
    data = dict(raw)
    for key, text in (overrides or {}).items():
        if not isinstance(key, str) or not key or any(not p for p in key.split(".")):
            raise ScenarioError(f"--set: malformed key {key!r}")
        parts = key.split(".")
        _check_key(ScenarioConfig, parts, key)
        value = _parse_value(text)
        node: Any = data
        for j, part in enumerate(parts[:-1]):
            where = ".".join(parts[: j + 1])
            if isinstance(node, list):
                idx = int(part)
                if not 0 <= idx < len(node):
                    raise ScenarioError(f"--set {key}: index {idx} out of range ({where} has {len(node)} entries)")
                node[idx] = dict(node[idx]) if isinstance(node[idx], dict) else node[idx]
                nxt = node[idx]
            elif isinstance(node, dict):
                cur = node.get(part)
                if cur is None:
                    cur = {}
                elif isinstance(cur, dict):
                    cur = dict(cur)
                elif isinstance(cur, (list, tuple)):
                    cur = list(cur)
                else:
                    raise ScenarioError(
                        f"--set {key}: {where} is {cur!r}, not a mapping; set {where} itself "
                        "(e.g. {dist: uniform, low: ..., high: ...})"
                    )
                node[part] = cur
                nxt = cur
            else:
                raise ScenarioError(f"--set {key}: {'.'.join(parts[:j])} is not a mapping")
            node = nxt
        last = parts[-1]
        if isinstance(node, list):
            idx = int(last)
            if not 0 <= idx < len(node):
                raise ScenarioError(f"--set {key}: index {idx} out of range")
            node[idx] = value
        else:
            node[last] = value
    return data


def _format_validation(exc: ValidationError, source: str) -> str:
    parts = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"] if not (isinstance(p, str) and p in ("uniform", "normal", "choice", "float")))
        msg = err["msg"].removeprefix("Value error, ")
        value = err.get("input")
        shown = "" if isinstance(value, dict) else f" (got {value!r})"
        parts.append(f"{loc or 'scenario'}: {msg}{shown}")
    # unions report one error per member: keep them distinct but short
    uniq = list(dict.fromkeys(parts))
    return f"{source}: " + "; ".join(uniq[:6]) + (" …" if len(uniq) > 6 else "")


def scenario_from_mapping(data: Mapping[str, Any], *, source: str = "scenario") -> ScenarioConfig:
    """Validate a mapping into a :class:`ScenarioConfig`, with the v_max_safe and preset checks."""
    if not isinstance(data, Mapping):
        raise ScenarioError(f"{source}: a scenario must be a mapping, got {type(data).__name__}")
    try:
        sc = ScenarioConfig.model_validate(dict(data))
    except ValidationError as exc:
        raise ScenarioError(_format_validation(exc, source)) from None
    try:
        spec = sc.lidar_spec()
    except SpecError as exc:
        raise ScenarioError(f"{source}: lidar.sensor: {exc}") from None
    try:
        from synsimplex.safety.layer import SafetyConfig

        SafetyConfig.for_architecture("ps", **sc.safety_overrides())
    except (ValueError, TypeError) as exc:
        raise ScenarioError(f"{source}: safety: {exc}") from None
    _check_vehicle_and_mission(sc, source)
    a_brake = float(sc.safety.get("a_brake_mps2", 7.0))
    if sc.ego.vehicle.brake_decel_mps2 < a_brake:
        raise ScenarioError(
            f"{source}: ego.vehicle.brake_decel_mps2 ({sc.ego.vehicle.brake_decel_mps2}) is below the guaranteed "
            f"deceleration safety.a_brake_mps2 ({a_brake}) the safety layer relies on"
        )
    try:
        v_max = sc.v_max_safe_mps()
    except ValueError as exc:
        raise ScenarioError(
            f"{source}: lidar.sensor {sc.lidar.sensor!r} at {sc.rate_hz:g} Hz (mount {spec.mount_height_m} m) gives no positive "
            f"v_max_safe for safety.h_min_m = {sc.safety.get('h_min_m', 1.0)!r}: {exc}"
        ) from None
    if not v_max > 0:
        raise ScenarioError(f"{source}: lidar.sensor {sc.lidar.sensor!r}: v_max_safe = {v_max!r} m/s is not positive")
    if sc.preset == "paper":
        lo, _ = support(sc.ego.cruise_speed_mps)
        if not lo > v_max:
            raise ScenarioError(
                f"{source}: preset 'paper' needs the ML cruise speed above v_max_safe = {v_max:.2f} m/s (as in the paper), "
                f"but ego.cruise_speed_mps can be {lo!r}; use preset: default for other speeds"
            )
    return sc


def _check_vehicle_and_mission(sc: ScenarioConfig, source: str) -> None:
    """What the world and the ML layer would refuse mid-episode, refused at load time
    (ScenarioError naming the field): speeds above ``ego.vehicle.max_speed_mps``, a world set-up
    ``WorldConfig`` rejects, unknown or ill-typed ``mission`` keys."""
    from synsimplex.sim.world import WorldError

    v_cap = sc.ego.vehicle.max_speed_mps
    for name, dist in (("ego.cruise_speed_mps", sc.ego.cruise_speed_mps), ("ego.initial_speed_mps", sc.ego.initial_speed_mps)):
        if dist is not None and support(dist)[1] > v_cap:
            raise ScenarioError(f"{source}: {name} can be {support(dist)[1]!r} m/s, above "
                                f"ego.vehicle.max_speed_mps = {v_cap!r} m/s")
    try:
        sc.world_config()
    except WorldError as exc:
        raise ScenarioError(f"{source}: {exc}") from None
    try:
        _check_mission(sc.model_dump_json(include={"mission", "ego"}))
    except (ValueError, TypeError) as exc:
        raise ScenarioError(f"{source}: {exc}") from None


@functools.lru_cache(maxsize=64)
def _check_mission(mission_and_ego_json: str) -> None:
    """Build the reference ML stack from a scenario's ``mission`` section (ValueError naming the key)."""
    import json

    from synsimplex.mission.stack import ReferenceStack, stack_config_for_vehicle

    data = json.loads(mission_and_ego_json)
    vehicle = VehicleConfig(**data["ego"]["vehicle"]).params()
    ReferenceStack(stack_config_for_vehicle(vehicle, data["mission"]), seed=0)


def load_scenario(name_or_path: str | Path, overrides: Mapping[str, Any] | None = None) -> ScenarioConfig:
    """Load a scenario by name (examples/scenarios/<name>.yaml) or path and apply ``--set`` overrides.

    Raises :class:`ScenarioError` naming the field for unknown keys, bad values, obstacles off the
    road, negative speeds or distances, and a sensor whose v_max_safe is not positive.
    """
    path = resolve_scenario_path(name_or_path)
    try:
        raw = copy.deepcopy(_parsed_text(path.read_text(encoding="utf-8")))
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{path}: malformed YAML: {exc}") from None
    except ValueError as exc:
        raise ScenarioError(f"{path}: {exc}") from None
    except OSError as exc:
        raise ScenarioError(f"cannot read scenario {str(path)!r}: {exc.strerror}") from None
    if raw is None:
        raise ScenarioError(f"{path}: empty scenario file")
    if not isinstance(raw, dict):
        raise ScenarioError(f"{path}: a scenario must be a mapping, got {type(raw).__name__}")
    data = apply_overrides(raw, overrides)
    return scenario_from_mapping(data, source=str(path.name))
