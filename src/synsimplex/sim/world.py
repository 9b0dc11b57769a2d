"""The closed-loop world on highway-env (docs/design.md "Closed loop and experiments"; paper §Evaluation Setup).

A straight multi-lane road built from highway-env ``StraightLane`` s, the ego as a highway-env
kinematic bicycle (:class:`highway_env.vehicle.kinematics.Vehicle`) driven directly by our loop
(``act`` + ``Road.step(dt)``, no gymnasium env and no discrete action space), parked obstacles as
highway-env :class:`~highway_env.vehicle.objects.Obstacle` s carrying a height (3D boxes), a
simulated LiDAR (:func:`synsimplex.lidar.raycast.simulate`) mounted on the ego, collision detection
and the route end. Rendering uses highway-env's own road/vehicle graphics on an off-screen pygame
surface.

Obstacles are parked by default; an :class:`ObstacleSpec` with ``speed_mps > 0`` moves at that
constant speed along ``heading_rad`` (world frame; default = its yaw), advanced every tick before
the collision check — for the "beyond static obstacles" studies (paper Assumption "Static
Obstacles"; docs/beyond-the-paper.md).

Frames (see docs/simulator.md):

* **world frame** (ours, = ``docs/interfaces.md``): x along the road (m), y lateral with + = left,
  lane 0 = leftmost lane, lane ``i`` centred at ``y = -i * lane_width_m``; heading + = to the left
  (counter-clockwise).
* **highway-env frame**: x along the road, y grows to the *right* (screen down); lane ``i`` at
  ``+i * lane_width_m``; heading + = to the right. Conversion: ``(x_h, y_h) = (x, -y)``,
  ``heading_h = -heading``, front-wheel angle ``delta_h = -delta``.
* **ego frame** (mission/safety): the LiDAR's x/y axes, origin on the ground under the sensor
  (``LidarMountConfig.x_offset_m`` ahead of the vehicle centre). ``EgoState.x_m / y_m`` are the
  world coordinates of that origin.

Vehicle model: highway-env's bicycle (slip angle ``beta = atan(tan(delta) / 2)``, yaw rate
``v sin(beta) / (L / 2)``) with the longitudinal motion integrated *exactly* for the tick's constant
acceleration and clamped at standstill. highway-env's own ``Vehicle.step`` uses explicit Euler
(position with the speed before the update) which lengthens every braking distance by about
``v * dt / 2`` (0.5 m at 20 m/s and dt = 0.05 s) and lets the speed go negative — both would make the
safety layer's stopping-distance guarantee untestable, hence the override in :class:`EgoVehicle`.

Actuators: ``a = throttle * max_accel_mps2 - d_brake(t) - coast_decel_mps2`` clipped to
``[-brake_decel_mps2, max_accel_mps2]`` (the coast term — engine braking, rolling resistance and drag
lumped into a constant — acts only while moving); full brake gives at most the guaranteed
deceleration ``a_brake`` the safety layer assumes, never more. The brake is not ideal
(:class:`BrakeActuator`, issue 10.2): after a brake command from a released brake nothing happens
for ``brake_dead_time_s``, then the brake deceleration ``d_brake`` rises linearly (jerk-limited, at
``brake_decel_mps2 / brake_ramp_s``) to the commanded ``brake * brake_decel_mps2``; a release (a
lower command) takes effect at once, and a new application after a full release pays the dead time
again. Within a tick the deceleration profile is piecewise linear and integrated exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from highway_env.road.lane import LineType, StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.kinematics import Vehicle
from highway_env.vehicle.objects import Obstacle

from synsimplex.errors import Error
from synsimplex.lidar.io import PointCloud
from synsimplex.lidar.range_image import RangeImage
from synsimplex.lidar.sensors import LidarSpec
from synsimplex.mission.types import (
    Control,
    DetectedObject,
    EgoState,
    LaneEstimate,
    Observation,
)


#: up to this many points, ``World.to_ego_frame`` transforms in plain floats (numpy's per-call
#: overhead dominates for an obstacle's corners); the results are the same either way
_SCALAR_TRANSFORM_MAX_POINTS = 32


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


# --------------------------------------------------------------------------------------------
# configuration
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class VehicleParams:
    """The ego's body and actuator capability.

    Attributes:
        length_m, width_m: body footprint, m (the bicycle's wheelbase is ``length_m``, as highway-env).
        max_accel_mps2: acceleration at full throttle, m/s² (> 0).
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
    max_accel_mps2: float = 3.0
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


class BrakeActuator:
    """The brake's state: dead time, then a linear ramp of deceleration (module docstring; issue 10.2).

    ``profile(brake, t_s, dt_s)`` takes the brake command (0..1) held over ``[t_s, t_s + dt_s)`` and
    returns the brake deceleration over that tick as breakpoints ``[(t_rel, d), ...]`` (s from the
    tick start, m/s²; linear in between, ``t_rel`` from 0 to ``dt_s``), advancing the state.

    Release: a command below the delivered deceleration takes effect at once (the model never
    brakes harder than commanded, so it never helps the safety layer's guarantee), and a command of
    0 releases the brake fully: the next application waits the dead time again.
    """

    def __init__(self, params: VehicleParams) -> None:
        self.decel_max = float(params.brake_decel_mps2)
        self.dead_s = float(params.brake_dead_time_s)
        self.rate = math.inf if params.brake_ramp_s == 0.0 else self.decel_max / float(params.brake_ramp_s)
        self.decel_mps2 = 0.0  # delivered brake deceleration at the tick start, m/s²
        self.onset_t_s: float | None = None  # when the pressure build-up starts (after the dead time), s

    def profile(self, brake: float, t_s: float, dt_s: float) -> list[tuple[float, float]]:
        target = min(max(float(brake), 0.0), 1.0) * self.decel_max
        if target <= 0.0:
            self.decel_mps2, self.onset_t_s = 0.0, None
            return [(0.0, 0.0), (dt_s, 0.0)]
        if target <= self.decel_mps2:  # release to a lower command, or hold: at once
            self.decel_mps2 = target
            return [(0.0, target), (dt_s, target)]
        if self.decel_mps2 == 0.0 and self.onset_t_s is None:
            self.onset_t_s = t_s + self.dead_s  # a fresh application: the dead time starts now
        start = 0.0 if self.decel_mps2 > 0.0 else max(0.0, self.onset_t_s - t_s)
        points = [(0.0, self.decel_mps2)]
        if start >= dt_s:  # still dead over the whole tick
            points.append((dt_s, self.decel_mps2))
            return points
        if start > 0.0:
            points.append((start, self.decel_mps2))
        t_full = start + (target - self.decel_mps2) / self.rate
        if t_full <= 0.0:  # no dead time and no ramp: the ideal brake
            self.decel_mps2 = target
            return [(0.0, target), (dt_s, target)]
        if t_full < dt_s:
            points += [(t_full, target), (dt_s, target)]
            self.decel_mps2 = target
        else:
            self.decel_mps2 = self.decel_mps2 + self.rate * (dt_s - start)
            points.append((dt_s, self.decel_mps2))
        return points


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
            if not math.isfinite(self.reveal_distance_m):
                raise WorldError(f"ObstacleSpec.reveal_distance_m must be finite, got {self.reveal_distance_m!r}")
        for name in ("length_m", "width_m", "height_m"):
            _positive(f"ObstacleSpec.{name}", getattr(self, name))
        for name in ("x_m", "y_m", "yaw_rad"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise WorldError(f"ObstacleSpec.{name} must be finite, got {v!r}")
        _positive("ObstacleSpec.speed_mps", self.speed_mps, allow_zero=True)
        if self.heading_rad is not None and not (isinstance(self.heading_rad, (int, float)) and math.isfinite(self.heading_rad)):
            raise WorldError(f"ObstacleSpec.heading_rad must be a finite number or None, got {self.heading_rad!r}")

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
        return _rect_corners(self.x_m, self.y_m, self.yaw_rad, self.length_m, self.width_m)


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

    def __post_init__(self) -> None:
        if isinstance(self.n_lanes, bool) or not isinstance(self.n_lanes, (int, np.integer)) or self.n_lanes < 1:
            raise WorldError(f"WorldConfig.n_lanes must be an integer >= 1, got {self.n_lanes!r}")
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
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise WorldError(f"{name} must be a number, got {value!r}")
    ok = value >= 0 if allow_zero else value > 0
    if not math.isfinite(float(value)) or not ok:
        raise WorldError(f"{name} must be finite and {'>= 0' if allow_zero else '> 0'}, got {value!r}")


# --------------------------------------------------------------------------------------------
# geometry kernels (numpy, no shapely in the per-tick path)
# --------------------------------------------------------------------------------------------
def _rect_corners(cx: float, cy: float, yaw: float, length: float, width: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    hl, hw = 0.5 * length, 0.5 * width
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    rot = np.array([[c, -s], [s, c]])
    return local @ rot.T + np.array([cx, cy])


def convex_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Do two convex polygons ((N, 2), (M, 2) vertices in order) overlap or touch? (separating axes)."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        normals = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
        pa = a @ normals.T
        pb = b @ normals.T
        if np.any(pa.max(axis=0) < pb.min(axis=0)) or np.any(pb.max(axis=0) < pa.min(axis=0)):
            return False
    return True


def polygon_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Euclidean distance between two convex polygons (0 when they overlap), m."""
    if convex_overlap(a, b):
        return 0.0
    return min(_points_to_edges(a, b), _points_to_edges(b, a))


def point_polygon_distance(x: float, y: float, poly: np.ndarray) -> float:
    """Euclidean distance (m) from the point (x, y) to a convex polygon ((N, 2) vertices in
    counter-clockwise order), 0 inside or on it."""
    pts = np.asarray(poly, dtype=np.float64)
    edges = np.roll(pts, -1, axis=0) - pts
    rel = np.array([x, y]) - pts
    if np.all(edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0] >= 0.0):
        return 0.0
    return _points_to_edges(np.array([[x, y]]), pts)


def _points_to_edges(points: np.ndarray, poly: np.ndarray) -> float:
    p0 = poly
    p1 = np.roll(poly, -1, axis=0)
    e = p1 - p0  # (M, 2)
    rel = points[:, None, :] - p0[None, :, :]  # (N, M, 2)
    t = np.clip((rel * e).sum(-1) / np.maximum((e * e).sum(-1), 1e-12), 0.0, 1.0)
    nearest = p0[None] + t[..., None] * e[None]
    return float(np.sqrt(((points[:, None, :] - nearest) ** 2).sum(-1)).min())


# --------------------------------------------------------------------------------------------
# highway-env objects
# --------------------------------------------------------------------------------------------
def clip_profile(points: list[tuple[float, float]], lo: float, hi: float) -> list[tuple[float, float]]:
    """A piecewise-linear function (breakpoints ``[(t, y), ...]``, t non-decreasing) clipped to
    [lo, hi], with breakpoints added where a piece crosses a bound."""
    out = [(points[0][0], min(max(points[0][1], lo), hi))]
    for (t0, y0), (t1, y1) in zip(points, points[1:]):
        for bound in (lo, hi):
            if t1 > t0 and (y0 - bound) * (y1 - bound) < 0.0:
                tc = t0 + (bound - y0) / (y1 - y0) * (t1 - t0)
                out.append((tc, bound))
        out.append((t1, min(max(y1, lo), hi)))
    out.sort(key=lambda p: p[0])  # the crossings of one piece lie inside it: a stable sort keeps jumps in order
    return out


def integrate_profile(v0_mps: float, points: list[tuple[float, float]]) -> tuple[float, float]:
    """Exact distance (m) and end speed (m/s) under a piecewise-linear acceleration (breakpoints
    ``[(t_s, a_mps2), ...]``), from ``v0_mps``, stopping at standstill (no reversing)."""
    v, x = float(v0_mps), 0.0
    for (t0, a0), (t1, a1) in zip(points, points[1:]):
        h = t1 - t0
        if h <= 0.0:
            continue
        j = (a1 - a0) / h
        v_end = v + a0 * h + 0.5 * j * h * h
        if v_end < 0.0 or (v <= 0.0 and a0 <= 0.0):
            tau = _first_stop(v, a0, j, h)
            x += v * tau + 0.5 * a0 * tau * tau + j * tau ** 3 / 6.0
            if a1 <= 0.0:  # the acceleration never rises within a tick (the brake only builds up)
                return x, 0.0
            v = 0.0
            continue
        x += v * h + 0.5 * a0 * h * h + j * h ** 3 / 6.0
        v = v_end
    return x, max(v, 0.0)


def _first_stop(v: float, a0: float, j: float, h: float) -> float:
    """First time in [0, h] (s) at which v + a0 t + j t²/2 reaches 0 (h if none, 0 if v <= 0)."""
    if v <= 0.0:
        return 0.0
    if abs(j) < 1e-12:
        return min(h, v / -a0) if a0 < 0.0 else h
    disc = a0 * a0 - 2.0 * j * v
    if disc < 0.0:
        return h
    roots = [r for r in ((-a0 - math.sqrt(disc)) / j, (-a0 + math.sqrt(disc)) / j) if 0.0 <= r <= h]
    return min(roots) if roots else h


class EgoVehicle(Vehicle):
    """highway-env's kinematic bicycle with exact longitudinal integration and no reversing.

    The action is highway-env's ``{"acceleration": m/s², "steering": rad}`` (highway-env frame:
    + steering = to the right). See the module docstring for why ``step`` is overridden.
    """

    def __init__(self, road: Road, position, heading: float, speed: float, *, length_m: float, width_m: float,
                 max_speed_mps: float, lane_width_m: float, n_lanes: int) -> None:
        self.LENGTH = float(length_m)
        self.WIDTH = float(width_m)
        self.MAX_SPEED = float(max_speed_mps)
        self._lane_width = float(lane_width_m)
        self._n_lanes = int(n_lanes)
        super().__init__(road, position, heading, speed)
        self.diagonal = math.hypot(self.LENGTH, self.WIDTH)
        self.color = (50, 200, 0)
        self.last_accel_mps2 = 0.0

    #: the tick's acceleration as breakpoints [(t_rel_s, a_mps2), ...] (linear in between) while
    #: the brake builds up, else None (constant ``action["acceleration"]``); set by ``World.apply``
    accel_profile: list[tuple[float, float]] | None = None

    def step(self, dt: float) -> None:
        a = float(self.action["acceleration"])
        delta = float(self.action["steering"])
        v0 = float(self.speed)
        if self.accel_profile is not None:
            dist, v1 = integrate_profile(v0, self.accel_profile)
            v1 = min(v1, self.MAX_SPEED)
        else:
            if v0 + a * dt > self.MAX_SPEED:
                a = (self.MAX_SPEED - v0) / dt
            if v0 + a * dt < 0.0:
                # stops within the tick: integrate only until standstill (no reversing)
                t_stop = v0 / -a if a < 0 else 0.0
                dist = v0 * t_stop + 0.5 * a * t_stop * t_stop
                v1 = 0.0
            else:
                dist = v0 * dt + 0.5 * a * dt * dt
                v1 = v0 + a * dt
        beta = math.atan(0.5 * math.tan(delta))
        dpsi = dist * math.sin(beta) / (0.5 * self.LENGTH)
        mid = self.heading + 0.5 * dpsi + beta
        # = position + dist * [cos, sin] element by element (one array instead of three)
        px, py = self.position
        self.position = np.array([px + dist * math.cos(mid), py + dist * math.sin(mid)])
        self.heading += dpsi
        self.speed = v1
        self.last_accel_mps2 = (v1 - v0) / dt
        lane = int(math.floor((self.position[1] + 0.5 * self._lane_width) / self._lane_width))
        lane = min(max(lane, 0), self._n_lanes - 1)
        self.lane_index = ("0", "1", lane)
        self.lane = self.road.network.graph["0"]["1"][lane]


@dataclass
class StepInfo:
    """What one world tick produced."""

    t_s: float
    collided_ids: tuple[int, ...]
    route_completed: bool


class World:
    """One episode's world: road, ego, parked obstacles, LiDAR, collisions, route end.

    Args:
        config: the road/ego/sensor set-up.
        obstacles: obstacles (world frame; parked unless ``speed_mps > 0``).
        ego_lane: lane the ego starts centred in.
        initial_speed_mps: ego speed at t = 0, m/s.
        ego_x_m: world x of the ego's reference point (LiDAR) at t = 0, m.
        seed: seeds the LiDAR noise/dropout.
    """

    def __init__(self, config: WorldConfig, obstacles: Sequence[ObstacleSpec] = (), *, ego_lane: int = 0,
                 initial_speed_mps: float = 0.0, ego_x_m: float = 0.0, seed: int = 0) -> None:
        if isinstance(ego_lane, bool) or not isinstance(ego_lane, (int, np.integer)) or not 0 <= ego_lane < config.n_lanes:
            raise WorldError(f"ego_lane must be in [0, {config.n_lanes - 1}], got {ego_lane!r}")
        _positive("initial_speed_mps", initial_speed_mps, allow_zero=True)
        if initial_speed_mps > config.vehicle.max_speed_mps:
            raise WorldError(
                f"initial_speed_mps {initial_speed_mps!r} exceeds VehicleParams.max_speed_mps {config.vehicle.max_speed_mps!r}"
            )
        self.config = config
        self.t_s = 0.0
        self.tick = 0
        self._rng = np.random.default_rng(seed)
        self._x_offset = config.lidar.x_offset_m if config.lidar is not None else 0.0
        self.start_x_m = float(ego_x_m)
        self.route_end_x_m = self.start_x_m + config.route_length_m
        self.obstacles = tuple(obstacles)
        ids = [o.object_id for o in self.obstacles]
        if len(set(ids)) != len(ids):
            raise WorldError(f"obstacle object_id values must be unique, got {ids}")

        w, n = config.lane_width_m, config.n_lanes
        x0 = self.start_x_m - config.road_margin_m
        length = config.route_length_m + 2 * config.road_margin_m
        net = RoadNetwork()
        for lane in range(n):  # as RoadNetwork.straight_road_network, with our lane width
            line_types = (
                LineType.CONTINUOUS_LINE if lane == 0 else LineType.STRIPED,
                LineType.CONTINUOUS_LINE if lane == n - 1 else LineType.NONE,
            )
            net.add_lane("0", "1", StraightLane([x0, lane * w], [x0 + length, lane * w], width=w, line_types=line_types,
                                                speed_limit=config.vehicle.max_speed_mps))
        self.road = Road(network=net, np_random=np.random.RandomState(seed), record_history=False)
        vp = config.vehicle
        center_x = self.start_x_m - self._x_offset
        self.ego = EgoVehicle(self.road, [center_x, -config.lane_center_y(ego_lane)], 0.0, float(initial_speed_mps),
                              length_m=vp.length_m, width_m=vp.width_m, max_speed_mps=vp.max_speed_mps,
                              lane_width_m=w, n_lanes=n)
        self.ego.check_collisions = False  # we detect contact ourselves (exact, no highway-env "impact" push)
        self.road.vehicles.append(self.ego)
        self._he_obstacles: list[Obstacle] = []
        for spec in self.obstacles:
            o = Obstacle(self.road, [spec.x_m, -spec.y_m], heading=-spec.yaw_rad)
            o.LENGTH, o.WIDTH = spec.length_m, spec.width_m
            o.diagonal = math.hypot(spec.length_m, spec.width_m)
            o.check_collisions = False
            o.height_m = spec.height_m  # our metadata: highway-env objects are 2D
            o.object_id = spec.object_id
            self.road.objects.append(o)
            self._he_obstacles.append(o)
        self._obstacle_corners = [o.corners() for o in self.obstacles]
        self._obstacle_centers = np.array([[o.x_m, o.y_m] for o in self.obstacles]).reshape(-1, 2)
        self._obstacle_radius = np.array([0.5 * math.hypot(o.length_m, o.width_m) for o in self.obstacles])
        self._radius_list = self._obstacle_radius.tolist()
        self._obstacles_moved()
        self._obstacle_velocity = np.array([o.velocity_xy() for o in self.obstacles], dtype=np.float64).reshape(-1, 2)
        self._moving = np.flatnonzero(np.any(self._obstacle_velocity != 0.0, axis=1))
        #: per obstacle: visible to the LiDAR (no reveal distance, or revealed); see ObstacleSpec
        self._revealed = [o.reveal_distance_m is None for o in self.obstacles]
        #: object_id -> (t_s, sensor-to-footprint distance m) of the first frame that showed a
        #: hidden obstacle (the worst-case first detection's actual frame)
        self.first_frame_seen: dict[int, tuple[float, float]] = {}
        self.collided_ids: set[int] = set()
        self.n_collisions = 0
        self._next_frame_t = 0.0
        self._control = Control()
        self.brake = BrakeActuator(vp)
        self._surface = None
        self._lanes_cache: tuple[tuple, LaneEstimate] | None = None
        # the lane-boundary sampling offsets along the road and the boundaries' world y, m (fixed)
        self._lane_sample_dx = np.arange(-config.lane_behind_m, config.lane_ahead_m + 1e-9, config.lane_sample_step_m)
        self._boundary_y = config.road_left_y - np.arange(config.n_lanes + 1) * config.lane_width_m

    # --- state --------------------------------------------------------------------------
    @property
    def heading_rad(self) -> float:
        """Ego heading in the world frame, rad (+ = left)."""
        return -float(self.ego.heading)

    def ego_center(self) -> tuple[float, float]:
        """World position of the ego's vehicle centre, m."""
        return float(self.ego.position[0]), -float(self.ego.position[1])

    def sensor_xy(self) -> tuple[float, float]:
        """World position of the ego-frame origin (the LiDAR's ground projection), m."""
        cx, cy = self.ego_center()
        h = self.heading_rad
        return cx + self._x_offset * math.cos(h), cy + self._x_offset * math.sin(h)

    def ego_corners(self) -> np.ndarray:
        """(4, 2) ego footprint corners, world frame, m."""
        cx, cy = self.ego_center()
        return _rect_corners(cx, cy, self.heading_rad, self.config.vehicle.length_m, self.config.vehicle.width_m)

    @property
    def progress_m(self) -> float:
        """Distance the reference point has travelled along the road since the start, m."""
        return self.sensor_xy()[0] - self.start_x_m

    @property
    def route_completed(self) -> bool:
        return self.sensor_xy()[0] >= self.route_end_x_m

    def ego_state(self) -> EgoState:
        """The ego's :class:`EgoState` (world frame; x, y = the ego-frame origin)."""
        ego = self.ego
        h = -float(ego.heading)
        # sensor_xy() inlined (the same operations)
        x = float(ego.position[0]) + self._x_offset * math.cos(h)
        y = -float(ego.position[1]) + self._x_offset * math.sin(h)
        vp = self.config.vehicle
        return EgoState(
            x_m=x,
            y_m=y,
            heading_rad=h,
            speed_mps=float(self.ego.speed),
            accel_mps2=float(self.ego.last_accel_mps2),
            lane_index=self.config.lane_of(y),
            length_m=vp.length_m,
            width_m=vp.width_m,
            front_overhang_m=0.5 * vp.length_m - self._x_offset,
        )

    def obstacles_passed(self, margin_m: float = 5.0) -> bool:
        """Is every obstacle behind the ego: its footprint wholly ``margin_m`` (m) or more behind the
        ego's rearmost corner along the road (world x), none of them moving forward (vx > 0), and
        the ego heading within ±45° of the road? False without obstacles.

        The ego never reverses (speed >= 0), so from here a collision needs a turn of more than
        90° on the straight road; the episode's outcome is settled for a lane-keeping ML layer
        (``sim.end_when_passed``; the campaign test compares such episodes with full-route runs).
        """
        if not self.obstacles or abs(self.heading_rad) > 0.25 * math.pi:
            return False
        if self._moving.size and (self._obstacle_velocity[self._moving, 0] > 0.0).any():
            return False
        # the ego's rearmost corner is never ahead of its centre (1 µm for rounding): while some
        # corner is not margin_m behind the centre, the exact test below cannot pass
        if self._max_corner_x > self.ego_center()[0] + 1e-6 - margin_m:
            return False
        rear_x = float(self.ego_corners()[:, 0].min())
        return all(float(c[:, 0].max()) <= rear_x - margin_m for c in self._obstacle_corners)

    def distance_to_obstacles(self) -> float:
        """Smallest footprint-to-footprint distance from the ego to any obstacle, m (inf if none)."""
        if not self.obstacles:
            return math.inf
        ego = self.ego_corners()
        return min(polygon_distance(ego, c) for c in self._obstacle_corners)

    # --- frames -------------------------------------------------------------------------
    def to_ego_frame(self, xy: np.ndarray) -> np.ndarray:
        """World (N, 2) points → ego frame (x forward, y left, origin under the sensor), m."""
        pts = np.asarray(xy, dtype=np.float64)
        if pts.ndim == 2 and pts.shape[1] == 2 and 0 < len(pts) <= _SCALAR_TRANSFORM_MAX_POINTS:
            return np.array(self._to_ego_frame_list(pts.tolist()))
        sx, sy = self.sensor_xy()
        h = self.heading_rad
        c, s = math.cos(h), math.sin(h)
        d = pts - np.array([sx, sy])
        return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)

    def _to_ego_frame_list(self, points: list) -> list[tuple[float, float]]:
        """:meth:`to_ego_frame` of a few world points given as [x, y] pairs of floats, as (x, y)
        tuples: the same float operations in the same order, without the per-call numpy overhead."""
        sx, sy = self.sensor_xy()
        h = self.heading_rad
        c, s = math.cos(h), math.sin(h)
        out = []
        for px, py in points:
            dx, dy = px - sx, py - sy
            out.append((c * dx + s * dy, -s * dx + c * dy))
        return out

    # --- LiDAR --------------------------------------------------------------------------
    @property
    def lidar_due(self) -> bool:
        """Is a LiDAR frame due at the current time (the first at t = 0, then every 1 / rate_hz s from
        ``phase_s``, see :class:`LidarMountConfig`)?"""
        return self.config.lidar is not None and self.t_s >= self._next_frame_t - 1e-9

    def sensor_distance_to(self, index: int) -> float:
        """Horizontal distance (m) from the sensor (ego-frame origin) to obstacle ``index`` 's
        current footprint (0 inside it)."""
        sx, sy = self.sensor_xy()
        return point_polygon_distance(sx, sy, self._obstacle_corners[index])

    def lidar_visible(self) -> list[bool]:
        """Which obstacles the LiDAR can see now: those without a reveal distance, and those whose
        footprint has come within it of the sensor (then for good: the occlusion is released)."""
        for i, o in enumerate(self.obstacles):
            if not self._revealed[i] and self.sensor_distance_to(i) <= o.reveal_distance_m:
                self._revealed[i] = True
        return list(self._revealed)

    def lidar_boxes(self) -> list:
        """The obstacles the LiDAR can see now (:meth:`lidar_visible`) as
        :class:`synsimplex.lidar.raycast.Box` es in the sensor frame."""
        from synsimplex.lidar.raycast import Box

        lidar = self.config.lidar
        if lidar is None:
            raise WorldError("this world has no LiDAR (WorldConfig.lidar is None)")
        mount = lidar.spec.mount_height_m
        h = self.heading_rad
        centers = self._to_ego_frame_list(self._center_points) if self.obstacles else []
        visible = self.lidar_visible() if self.obstacles else []
        return [
            Box(center_xyz=(c[0], c[1], 0.5 * o.height_m - mount),
                size_xyz=(o.length_m, o.width_m, o.height_m), yaw_rad=o.yaw_rad - h)
            for o, c, seen in zip(self.obstacles, centers, visible) if seen
        ]

    def lidar_frame(self) -> PointCloud | RangeImage:
        """Ray-cast one sweep (ground + every box) in the sensor frame and schedule the next one.

        The sweep is an instantaneous snapshot at the current time (no motion distortion): a
        :class:`RangeImage` when ``config.lidar.organized`` (default), else a :class:`PointCloud`.
        """
        from synsimplex.lidar.raycast import simulate, simulate_range_image

        lidar = self.config.lidar
        if lidar is None:
            raise WorldError("this world has no LiDAR (WorldConfig.lidar is None)")
        sweep = simulate_range_image if lidar.organized else simulate
        cloud = sweep(lidar.spec, self.lidar_boxes(), noise_std_m=lidar.noise_std_m, dropout=lidar.dropout,
                      rng=self._rng, ground=True)
        for i, o in enumerate(self.obstacles):
            if o.reveal_distance_m is not None and self._revealed[i] and o.object_id not in self.first_frame_seen:
                self.first_frame_seen[o.object_id] = (self.t_s, self.sensor_distance_to(i))
        period = 1.0 / lidar.rate_hz
        if self._next_frame_t == 0.0 and lidar.phase_s > 0.0:
            self._next_frame_t = float(lidar.phase_s)  # the frame at t = 0 taken: the clock starts at the phase
        while self._next_frame_t <= self.t_s + 1e-9:
            self._next_frame_t += period
        return cloud

    # --- observation --------------------------------------------------------------------
    def observe(self, cloud: PointCloud | RangeImage | None = None) -> Observation:
        """Ground truth for the ML layer: every obstacle as a footprint and the lane boundaries, ego frame."""
        ego = self.ego_state()
        cfg = self.config
        objects = ()
        if self.obstacles:
            local = self._to_ego_frame_list(self._corner_points)
            objects = tuple(
                DetectedObject(footprint=tuple(local[4 * i: 4 * i + 4]), label=o.kind, object_id=o.object_id)
                for i, o in enumerate(self.obstacles)
            )
        return Observation(t_s=self.t_s, ego=ego, objects=objects, lanes=self._lanes_seen_from(ego),
                           lane_width_m=cfg.lane_width_m, n_lanes=cfg.n_lanes, cloud=cloud)

    def _lanes_seen_from(self, ego: EgoState) -> LaneEstimate:
        """The lane boundaries in the ego frame, sampled every ``lane_sample_step_m`` from
        ``-lane_behind_m`` to ``lane_ahead_m`` along the road. Computed from the offsets to the
        sensor (no cancellation of the absolute x), so the estimate only depends on the ego's
        lateral position and heading; it is reused while those stay the same (lane keeping), and
        consumers that cache on it (zones, planner fits) then hit their caches."""
        key = (ego.y_m, ego.heading_rad, ego.lane_index)
        if self._lanes_cache is not None and self._lanes_cache[0] == key:
            return self._lanes_cache[1]
        dx, boundary_y = self._lane_sample_dx, self._boundary_y
        dy = boundary_y - ego.y_m
        c, s = math.cos(ego.heading_rad), math.sin(ego.heading_rad)
        lx = c * dx[None, :] + s * dy[:, None]
        ly = -s * dx[None, :] + c * dy[:, None]
        boundaries = tuple(tuple(zip(bx, by)) for bx, by in zip(lx.tolist(), ly.tolist()))
        lanes = LaneEstimate(boundaries=boundaries, ego_lane=ego.lane_index)
        self._lanes_cache = (key, lanes)
        return lanes

    # --- dynamics -----------------------------------------------------------------------
    def apply(self, control: Control) -> None:
        """Set the actuator command held over the next tick (the brake through :class:`BrakeActuator`)."""
        vp = self.config.vehicle
        self._control = control
        speed = float(self.ego.speed)
        drive = control.throttle * vp.max_accel_mps2
        brake = self.brake.profile(control.brake, self.t_s, self.config.dt_s)
        delta = control.steer * vp.max_steer_rad  # + = left (world frame)
        if all(d == brake[0][1] for _, d in brake):
            # a constant brake over the tick (released, or fully built up): the ideal-brake arithmetic
            self.ego.accel_profile = None
            a = vp.total_acceleration(drive - brake[0][1], speed)
        else:
            coast = vp.coast_decel_mps2 if speed > 0.0 else 0.0
            self.ego.accel_profile = clip_profile([(t, drive - d - coast) for t, d in brake],
                                                  -vp.brake_decel_mps2, vp.max_accel_mps2)
            a = self.ego.accel_profile[0][1]
        self.ego.act({"acceleration": a, "steering": -delta})

    @property
    def brake_decel_mps2(self) -> float:
        """Brake deceleration the actuator delivers now (at the end of the last applied tick), m/s²."""
        return self.brake.decel_mps2

    def step(self) -> StepInfo:
        """Advance one tick: highway-env ``Road.step(dt)`` then the collision check."""
        self.road.step(self.config.dt_s)
        self._move_obstacles(self.config.dt_s)
        self.tick += 1
        self.t_s = self.tick * self.config.dt_s
        new = self._check_collisions()
        return StepInfo(t_s=self.t_s, collided_ids=new, route_completed=self.route_completed)

    def obstacle_centers(self) -> np.ndarray:
        """(N, 2) current footprint centres of the obstacles, world frame, m (moving ones move)."""
        return self._obstacle_centers.copy()

    def _move_obstacles(self, dt: float) -> None:
        """Advance the moving obstacles by their constant velocity over ``dt`` s."""
        for i in self._moving:
            c = self._obstacle_centers[i] + self._obstacle_velocity[i] * dt
            self._obstacle_centers[i] = c
            o = self.obstacles[i]
            self._obstacle_corners[i] = _rect_corners(float(c[0]), float(c[1]), o.yaw_rad, o.length_m, o.width_m)
            self._he_obstacles[i].position = np.array([c[0], -c[1]])  # highway-env frame (drawing)
        if self._moving.size:
            self._obstacles_moved()

    def _obstacles_moved(self) -> None:
        """Refresh what derives from the obstacles' current corners and centres: every corner as an
        [x, y] pair of floats (observations), the largest corner x, m (the cheap pre-check of
        ``obstacles_passed``) and the centres as [x, y] floats (the collision pre-filter)."""
        self._corner_points = [p for c in self._obstacle_corners for p in c.tolist()]
        self._center_points = self._obstacle_centers.tolist()
        self._max_corner_x = max((p[0] for p in self._corner_points), default=-math.inf)

    def _check_collisions(self) -> tuple[int, ...]:
        if not self.obstacles:
            return ()
        cx, cy = self.ego_center()
        # bounding-circle pre-filter (conservative by 1 µm, so the exact test below decides alone)
        reach = 0.5 * self.ego.diagonal + 1e-6
        near = [i for i, (ox, oy) in enumerate(self._center_points)
                if math.hypot(ox - cx, oy - cy) <= self._radius_list[i] + reach]
        if not near:
            return ()
        ego = self.ego_corners()
        new = []
        for i in near:
            if convex_overlap(ego, self._obstacle_corners[i]):
                oid = self.obstacles[i].object_id
                if oid not in self.collided_ids:
                    self.collided_ids.add(oid)
                    self.n_collisions += 1
                    new.append(oid)
                self._he_obstacles[i].crashed = True  # drawn red
                self.ego.crashed = True
        return tuple(new)

    # --- rendering ----------------------------------------------------------------------
    def render(self, *, color: tuple[int, int, int] | None = None) -> np.ndarray:
        """An RGB frame (H, W, 3) uint8 from highway-env's road and vehicle graphics, off-screen.

        ``color`` recolours the ego (e.g. by the safety layer's response level).
        """
        import pygame
        from highway_env.road.graphics import RoadGraphics, WorldSurface

        w_px, h_px = self.config.render_size_px
        if self._surface is None:
            self._surface = WorldSurface((w_px, h_px), 0, pygame.Surface((w_px, h_px)))
            self._surface.scaling = self.config.render_scaling
            self._surface.centering_position = [0.3, 0.5]
        if color is not None:
            self.ego.color = color
        surf = self._surface
        # centre the view laterally on the road, longitudinally on the ego
        road_mid_h = 0.5 * (self.config.n_lanes - 1) * self.config.lane_width_m
        surf.move_display_window_to(np.array([self.ego.position[0], road_mid_h]))
        RoadGraphics.display(self.road, surf)
        RoadGraphics.display_road_objects(self.road, surf, offscreen=True)
        RoadGraphics.display_traffic(self.road, surf, offscreen=True)
        return np.ascontiguousarray(np.moveaxis(pygame.surfarray.array3d(surf), 0, 1))
