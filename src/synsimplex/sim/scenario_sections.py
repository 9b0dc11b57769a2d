"""The sections of a scenario file (docs/simulator.md "Scenario files"): ``road``, ``ego`` (and its
``vehicle``), ``lidar``, ``obstacles``, ``fault`` and ``sim``, each a frozen pydantic model with
unknown keys rejected. :class:`~synsimplex.sim.scenario_config.ScenarioConfig` holds them and
checks what spans sections.
"""

from __future__ import annotations

import math
from typing import Any, Literal

from pydantic import Field, field_validator, model_validator

from synsimplex.sim.distributions import Choice, FrozenModel, Number, support_validator
from synsimplex.sim.world_config import OBSTACLE_KINDS, VehicleParams


class RoadConfig(FrozenModel):
    """The straight road."""

    n_lanes: int = Field(3, ge=1, le=8)
    lane_width_m: float = Field(3.5, gt=0.0, le=10.0)
    route_length_m: float = Field(200.0, gt=0.0)
    #: constant grade, Δz/Δx along the direction of travel (negative = downhill): gravity on the
    #: ego's longitudinal motion (sim/vehicle.py; docs/simulator.md "Road grade and sensor pitch")
    grade: float = Field(0.0, gt=-1.0, lt=1.0)


class VehicleConfig(FrozenModel):
    """The ego's body and actuators (:class:`synsimplex.sim.world_config.VehicleParams`)."""

    length_m: float = Field(4.8, gt=0.0)
    width_m: float = Field(2.0, gt=0.0)
    max_accel_mps2: float = Field(3.0, gt=0.0)
    brake_decel_mps2: float = Field(7.0, gt=0.0)
    coast_decel_mps2: float = Field(0.5, ge=0.0)
    max_steer_rad: float = Field(0.6, gt=0.0, lt=math.pi / 2)
    max_speed_mps: float = Field(40.0, gt=0.0)
    #: brake actuator (sim/vehicle.py BrakeActuator; docs/simulator.md "Brake actuator")
    brake_dead_time_s: float = Field(0.1, ge=0.0, le=2.0)
    brake_ramp_s: float = Field(0.2, ge=0.0, le=2.0)

    def params(self) -> VehicleParams:
        return VehicleParams(**self.model_dump())


class EgoConfig(FrozenModel):
    """The ego: start lane, the ML layer's cruise speed and the initial speed (None = cruise)."""

    lane: int = Field(1, ge=0)
    cruise_speed_mps: Number = 20.0
    initial_speed_mps: Number | None = None
    vehicle: VehicleConfig = VehicleConfig()

    _cruise = support_validator("cruise_speed_mps", "ego.cruise_speed_mps", lo=0.0, lo_open=True)
    _initial = support_validator("initial_speed_mps", "ego.initial_speed_mps", lo=0.0)


class LidarFaultConfig(FrozenModel):
    """An injected sensor fault (``lidar.fault``; sim/lidar_faults.py, issue 18): dead beam rows,
    every return within ±``max_range_sector_deg`` of ahead moved to ``max_range_m``, a range bias
    (m) and a range scale."""

    dead_rows: tuple[int, ...] = ()
    max_range_sector_deg: float | None = Field(None, gt=0.0, le=180.0)
    max_range_m: float = Field(95.0, gt=0.0)
    range_bias_m: float = 0.0
    range_scale: float = Field(1.0, gt=0.0)

    def fault(self):
        from synsimplex.sim.lidar_faults import SensorFault

        return SensorFault(dead_rows=tuple(self.dead_rows), max_range_sector_deg=self.max_range_sector_deg,
                           max_range_m=self.max_range_m, range_bias_m=self.range_bias_m, range_scale=self.range_scale)


class LidarConfig(FrozenModel):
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
    #: (sim/world_config.py LidarMountConfig.organized)
    organized: bool = True
    #: an injected sensor fault (None: a healthy sensor)
    fault: LidarFaultConfig | None = None
    #: bounded worst-case noise: every return's range off by ±σ and its inclination by ±σ_a (the
    #: sensor's stated bounds, lidar/ground.py) with this sign pattern (lidar/noise_patterns.py
    #: PATTERNS, e.g. "rows/rows-inv"); organized frames only; None = exact returns
    noise_pattern: str | None = None
    #: the sensor's pitch relative to the road ahead, ° (+ = nose down; mount pitch + the road's
    #: relative grade ahead): the simulated rays leave pitched, the frame is reported at the
    #: nominal beams (sim/lidar_pitch.py); the layer's own spec is not pitched
    pitch_deg: float = Field(0.0, ge=-10.0, le=10.0)

    @field_validator("noise_pattern")
    @classmethod
    def _pattern(cls, v: str | None) -> str | None:
        from synsimplex.lidar.noise_patterns import PATTERNS

        if v is not None and v not in PATTERNS:
            raise ValueError(f"unknown lidar.noise_pattern {v!r}; use one of {', '.join(PATTERNS)}")
        return v

    @model_validator(mode="after")
    def _pattern_needs_organized(self) -> "LidarConfig":
        if self.noise_pattern is not None and not self.organized:
            raise ValueError(f"lidar.noise_pattern {self.noise_pattern!r} needs lidar.organized: true (per-cell signs)")
        return self


class MutationConfig(FrozenModel):
    """Mutation switches of the boundary campaign (experiments/boundary.py MUTANTS), never a
    configuration to drive with: the detector that *runs* gets these DetectorConfig values while
    the layer's guarantee (d_det, v_max_safe, the reveal) stays derived for the stated detector
    (the default DetectorConfig). None = unchanged."""

    detector_min_cluster_size: int | None = Field(None, ge=1)
    detector_ground_angle_deg: float | None = Field(None, gt=0.0, lt=90.0)
    detector_beta_deg: float | None = Field(None, gt=0.0, lt=90.0)
    detector_lowest_ground_tol_m: float | None = Field(None, ge=0.0, le=5.0)

    def detector_changes(self) -> dict[str, Any]:
        """The DetectorConfig fields the mutation sets (field name without ``detector_``)."""
        return {k.removeprefix("detector_"): v for k, v in self.model_dump().items() if v is not None}


class ObstacleConfig(FrozenModel):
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
    #: worst-case first detection (sim/world_config.py ObstacleSpec; None = always visible)
    reveal_distance_m: float | None = Field(None, gt=0.0, le=500.0)

    _speed = support_validator("speed_mps", lo=0.0)
    _heading = support_validator("heading_rad")
    _distance = support_validator("distance_m", lo=0.0, lo_open=True)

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


class FaultConfig(FrozenModel):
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


class SimConfig(FrozenModel):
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
