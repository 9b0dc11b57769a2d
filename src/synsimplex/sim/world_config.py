"""The world's typed, frozen set-up (docs/simulator.md; paper §Evaluation Setup): the ego's body and
actuator capability (:class:`VehicleParams`), the LiDAR mount (:class:`LidarMountConfig`), the box
obstacles (:class:`ObstacleSpec`, :data:`OBSTACLE_KINDS`) and the road (:class:`WorldConfig`).

Frames and the actuator model are described in :mod:`synsimplex.sim.world` and
:mod:`synsimplex.sim.vehicle`. Invalid values raise :class:`WorldError` naming the field and the
value (checked with :mod:`synsimplex.validation`).
"""

from __future__ import annotations

from typing import Any
import math
from dataclasses import dataclass, field

import numpy as np

from synsimplex.errors import Error
from synsimplex.lidar.sensors import LidarSpec
from synsimplex.mission.types import Control
from synsimplex.safety.config import DEFAULT_MAX_ACCEL_MPS2
from synsimplex.sim.geometry import rect_corners
from synsimplex.validation import check_integer, check_real


class WorldError(Error, ValueError):
    """Invalid world set-up; the message names the field and the value."""


#: Footprint and height of the parked-object kinds, (length, width, height) in m. Heights are the
#: real ones (docs/design.md "parked obstacles as boxes with heights"): they decide LiDAR detectability.
OBSTACLE_KINDS: dict[str, tuple[float, float, float]] = {
    "car": (4.5, 1.8, 1.5),
    "suv": (4.8, 1.9, 1.8),
    "van": (5.2, 2.0, 2.2),
    "truck": (8.0, 2.5, 3.0),
    "bus": (12.0, 2.55, 3.2),
    "motorcycle": (2.2, 0.8, 1.2),
    "barrier": (2.0, 0.6, 1.0),
}


@dataclass(frozen=True)
class VehicleParams:
    """The ego's body and actuator capability.

    Attributes:
        length_m, width_m: body footprint, m (the bicycle's wheelbase is ``length_m``, as highway-env).
        max_accel_mps2: acceleration at full throttle, m/s² (> 0); the scenario hands it to the
            safety layer's speed governor (``SafetyConfig.max_accel_mps2``), and throttle θ gives θ times it.
        brake_decel_mps2: deceleration at full brake, m/s² — the guaranteed ``a_brake`` (paper: 7.0).
        coast_decel_mps2: deceleration with throttle and brake released while moving, m/s² (>= 0).
        max_steer_rad: front-wheel angle at ``steer = ±1``, rad.
        max_speed_mps: speed ceiling, m/s.
        brake_dead_time_s: time from a brake command (brake released before) to the first brake
            deceleration, s (>= 0; default 0.1 s).
        brake_ramp_s: time the brake deceleration takes to rise from 0 to ``brake_decel_mps2``
            (a linear, jerk-limited ramp), s (>= 0; default 0.2 s; 0 = a step).

    The brake defaults (0.1 s dead time + 0.2 s build-up = 0.3 s to full deceleration) sit at the
    upper end of the 0.1-0.3 s range issue 10 gives for a hydraulic brake's pressure build-up
    (docs/simulator.md "Brake actuator"); 0 and 0 give the ideal brake of the paper's equations.
    """

    length_m: float = 4.8
    width_m: float = 2.0
    max_accel_mps2: float = DEFAULT_MAX_ACCEL_MPS2  # the safety layer's assumption (SafetyConfig.max_accel_mps2)
    brake_decel_mps2: float = 7.0
    coast_decel_mps2: float = 0.5
    max_steer_rad: float = 0.6
    max_speed_mps: float = 40.0
    brake_dead_time_s: float = 0.1
    brake_ramp_s: float = 0.2

    def __post_init__(self) -> None:
        for name in ("length_m", "width_m", "max_accel_mps2", "brake_decel_mps2", "max_steer_rad", "max_speed_mps"):
            _positive(f"VehicleParams.{name}", getattr(self, name))
        for name in ("coast_decel_mps2", "brake_dead_time_s", "brake_ramp_s"):
            _positive(f"VehicleParams.{name}", getattr(self, name), allow_zero=True)
        if self.max_steer_rad >= math.pi / 2:
            raise WorldError(f"VehicleParams.max_steer_rad must be below pi/2, got {self.max_steer_rad!r}")

    def acceleration(self, control: Control, speed_mps: float) -> float:
        """Longitudinal acceleration (m/s²) an *ideal* brake (no dead time, no ramp) and the
        throttle produce for ``control`` at ``speed_mps``."""
        return self.total_acceleration(control.throttle * self.max_accel_mps2 - control.brake * self.brake_decel_mps2,
                                       speed_mps)

    def total_acceleration(self, drive_minus_brake_mps2: float, speed_mps: float) -> float:
        """Throttle acceleration minus brake deceleration (m/s²) plus the coast term while moving,
        clipped to the vehicle's capability: never more than full throttle, never harder than full brake."""
        a = drive_minus_brake_mps2 - (self.coast_decel_mps2 if speed_mps > 0.0 else 0.0)
        return min(max(a, -self.brake_decel_mps2), self.max_accel_mps2)

@dataclass(frozen=True)
class LidarMountConfig:
    """The simulated LiDAR on the ego.

    Attributes:
        spec: the beam geometry (:class:`LidarSpec`); its ``rotation_hz`` is the frame rate.
        x_offset_m: sensor position ahead of the vehicle centre, m (0 = roof centre).
        noise_std_m: Gaussian range noise, m.
        dropout: probability that a return is lost.
        organized: frames are organized (:class:`~synsimplex.lidar.range_image.RangeImage`, one
            cell per ray, as a ring- and azimuth-indexed driver delivers them) rather than point
            clouds the detector projects; both give identical arrays (tests/lidar/test_raycast.py)
            and identical episodes (tests/sim/test_runner.py); organized skips the point list and
            its projection (~1-2 ms per 64-beam frame).
        phase_s: frame clock offset, s (in [0, period)): the first frame at t = 0 (the layer starts
            with a frame), the next at ``phase_s`` (or one period when 0), then every period, so a
            campaign can place the frame clock anywhere relative to the obstacle's approach.
    """

    spec: LidarSpec
    x_offset_m: float = 0.0
    noise_std_m: float = 0.0
    dropout: float = 0.0
    organized: bool = True
    phase_s: float = 0.0
    fault: Any = None  # a sim.lidar_faults.SensorFault applied to every frame (issue 18); None = none
    #: bounded worst-case noise at the spec's stated bounds with this sign pattern
    #: (lidar/noise_patterns.py); None = exact returns (besides ``noise_std_m``)
    noise_pattern: str | None = None
    #: the sensor's pitch relative to the road ahead, rad (+ = nose down; mount pitch + relative
    #: grade): simulated frames only, never the layer's spec (sim/lidar_pitch.py)
    pitch_rad: float = 0.0

    def __post_init__(self) -> None:
        check_real("LidarMountConfig.pitch_rad", self.pitch_rad, lo=-0.2, hi=0.2, error=WorldError)

    @property
    def rate_hz(self) -> float:
        return float(self.spec.rotation_hz)


@dataclass(frozen=True)
class ObstacleSpec:
    """A box obstacle in the world frame, parked unless ``speed_mps > 0``.

    Attributes:
        x_m, y_m: footprint centre at t = 0, world frame (m, y + = left).
        length_m, width_m, height_m: box size, m (length along the road at yaw 0).
        yaw_rad: heading in the world frame, rad (+ = left).
        kind: label (``OBSTACLE_KINDS`` key or free text).
        object_id: identifier carried into observations (fault injectors select by it).
        speed_mps: constant speed, m/s (>= 0; 0 = parked).
        heading_rad: direction of motion in the world frame, rad (+ = left); None = ``yaw_rad``
            (the box keeps its yaw whatever the direction, e.g. a car sliding sideways).
        reveal_distance_m: worst-case first detection (docs/experiments.md "Boundary
            falsification"): the box is hidden from the simulated LiDAR (an occlusion, e.g. by a
            vehicle that pulls out) until the horizontal distance from the sensor to its footprint
            is <= this (m), then visible for good; None = always visible. Only the LiDAR is
            affected (the ML layer's ground truth and the collision check see the box throughout).
    """

    x_m: float
    y_m: float
    length_m: float
    width_m: float
    height_m: float
    yaw_rad: float = 0.0
    kind: str = "car"
    object_id: int = 1
    speed_mps: float = 0.0
    heading_rad: float | None = None
    reveal_distance_m: float | None = None

    def __post_init__(self) -> None:
        if self.reveal_distance_m is not None:
            _positive("ObstacleSpec.reveal_distance_m", self.reveal_distance_m)
        for name in ("length_m", "width_m", "height_m"):
            _positive(f"ObstacleSpec.{name}", getattr(self, name))
        for name in ("x_m", "y_m", "yaw_rad"):
            check_real(f"ObstacleSpec.{name}", getattr(self, name), error=WorldError)
        _positive("ObstacleSpec.speed_mps", self.speed_mps, allow_zero=True)
        if self.heading_rad is not None:
            check_real("ObstacleSpec.heading_rad", self.heading_rad, error=WorldError)

    def velocity_xy(self) -> tuple[float, float]:
        """World-frame velocity (vx, vy), m/s (0, 0 when parked)."""
        if self.speed_mps == 0.0:
            return 0.0, 0.0
        h = self.yaw_rad if self.heading_rad is None else float(self.heading_rad)
        return self.speed_mps * math.cos(h), self.speed_mps * math.sin(h)

    @classmethod
    def of_kind(cls, kind: str, x_m: float, y_m: float, *, yaw_rad: float = 0.0, object_id: int = 1) -> "ObstacleSpec":
        """An obstacle with the size of a known kind (``OBSTACLE_KINDS``)."""
        if kind not in OBSTACLE_KINDS:
            raise WorldError(f"ObstacleSpec.kind {kind!r} is unknown; use one of {sorted(OBSTACLE_KINDS)}")
        length, width, height = OBSTACLE_KINDS[kind]
        return cls(x_m, y_m, length, width, height, yaw_rad, kind, object_id)

    def corners(self) -> np.ndarray:
        """(4, 2) footprint corners in the world frame, counter-clockwise, m."""
        return rect_corners(self.x_m, self.y_m, self.yaw_rad, self.length_m, self.width_m)


@dataclass(frozen=True)
class WorldConfig:
    """Road, ego and sensor set-up of one episode.

    Attributes:
        n_lanes, lane_width_m: the straight road (lane 0 leftmost), m.
        route_length_m: distance the ego's reference point must travel to complete the route, m.
        road_margin_m: road drawn behind the start and beyond the route end, m.
        dt_s: control tick, s.
        vehicle: ego body and actuators.
        lidar: the mounted LiDAR (None = no LiDAR, e.g. for the ML-only loop).
        lane_sample_step_m, lane_behind_m, lane_ahead_m: lane-boundary polylines of an observation
            (ego frame, from ``-lane_behind_m`` to ``lane_ahead_m`` every ``lane_sample_step_m``).
        render_size_px, render_scaling: off-screen frame size (w, h) in pixels and pixels per metre.
        road_grade: the road's constant grade, Δz/Δx along the direction of travel (negative =
            downhill, |grade| < 1; default 0 = flat): gravity's −g·sin(atan(grade)) acts on the
            ego's longitudinal motion (sim/vehicle.py); the road stays straight in plan and x is
            the distance along it. The ego and the obstacles stand on the same grade, so the
            LiDAR sees no relative slope from it (that is ``LidarMountConfig.pitch_rad``).
    """

    n_lanes: int = 3
    lane_width_m: float = 3.5
    route_length_m: float = 150.0
    road_margin_m: float = 60.0
    dt_s: float = 0.05
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    lidar: LidarMountConfig | None = None
    lane_sample_step_m: float = 10.0
    lane_behind_m: float = 10.0
    lane_ahead_m: float = 100.0
    render_size_px: tuple[int, int] = (720, 160)
    render_scaling: float = 5.0
    road_grade: float = 0.0

    def __post_init__(self) -> None:
        check_real("WorldConfig.road_grade", self.road_grade, lo=-1.0, hi=1.0, lo_open=True, hi_open=True,
                   error=WorldError)
        check_integer("WorldConfig.n_lanes", self.n_lanes, lo=1, error=WorldError)
        for name in ("lane_width_m", "route_length_m", "dt_s", "lane_sample_step_m", "lane_ahead_m", "render_scaling"):
            _positive(f"WorldConfig.{name}", getattr(self, name))
        _positive("WorldConfig.road_margin_m", self.road_margin_m, allow_zero=True)
        _positive("WorldConfig.lane_behind_m", self.lane_behind_m, allow_zero=True)

    def lane_center_y(self, lane: int) -> float:
        """World y of lane ``lane`` 's centre line, m."""
        return -lane * self.lane_width_m

    @property
    def road_left_y(self) -> float:
        """World y of the road's left edge, m."""
        return 0.5 * self.lane_width_m

    @property
    def road_right_y(self) -> float:
        """World y of the road's right edge, m."""
        return 0.5 * self.lane_width_m - self.n_lanes * self.lane_width_m

    def lane_of(self, y_m: float) -> int:
        """Lane index under world lateral position ``y_m`` (clamped to the road)."""
        lane = int(math.floor((self.road_left_y - y_m) / self.lane_width_m))
        return min(max(lane, 0), self.n_lanes - 1)


def _positive(name: str, value: float, *, allow_zero: bool = False) -> None:
    """WorldError unless ``value`` is a finite number > 0 (>= 0 with ``allow_zero``)."""
    check_real(name, value, lo=0.0, lo_open=not allow_zero, error=WorldError)
