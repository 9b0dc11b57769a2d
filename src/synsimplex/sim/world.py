"""The closed-loop world on highway-env (docs/design.md "Closed loop and experiments"; paper §Evaluation Setup).

A straight multi-lane road built from highway-env ``StraightLane`` s, the ego as a highway-env
kinematic bicycle (:class:`~synsimplex.sim.vehicle.EgoVehicle`) driven directly by our loop
(``act`` + ``Road.step(dt)``, no gymnasium env and no discrete action space), parked obstacles as
highway-env :class:`~highway_env.vehicle.objects.Obstacle` s carrying a height (3D boxes), a
simulated LiDAR (:func:`synsimplex.lidar.raycast.simulate`) mounted on the ego, collision detection
and the route end. Rendering uses highway-env's own road/vehicle graphics on an off-screen pygame
surface.

Where the pieces live (this module re-exports every name it exported before the split):
:mod:`synsimplex.sim.world_config` (the frozen set-up: ``VehicleParams``, ``LidarMountConfig``,
``ObstacleSpec``, ``WorldConfig``, ``WorldError``, ``OBSTACLE_KINDS``),
:mod:`synsimplex.sim.vehicle` (the bicycle with exact longitudinal integration and the brake
actuator), :mod:`synsimplex.sim.geometry` (footprints, overlap, distances), :mod:`synsimplex.sim.road` (the
straight road and the start checks) and here the
:class:`World` itself (state, frames, LiDAR glue, observation, the tick, collisions, rendering).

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

The vehicle model and the actuators (exact integration, brake dead time and ramp) are described
in :mod:`synsimplex.sim.vehicle`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from highway_env.vehicle.objects import Obstacle

from synsimplex.lidar.io import PointCloud
from synsimplex.lidar.raycast import simulate, simulate_box_array_frame, simulate_range_image
from synsimplex.sim.lidar_faults import as_delivered
from synsimplex.sim.lidar_pitch import cast_spec
from synsimplex.lidar.range_image import RangeImage
from synsimplex.mission.types import Control, DetectedObject, EgoState, LaneEstimate, Observation
from synsimplex.sim.geometry import (  # noqa: F401  (re-exported: the names' home before the split)
    _points_to_edges,
    convex_overlap,
    point_polygon_distance,
    polygon_distance,
    rect_corners,
)
from synsimplex.sim.vehicle import (BrakeActuator, EgoVehicle, _first_stop, clip_profile,  # noqa: F401
                                    gravity_acceleration_mps2, integrate_profile, tick_acceleration)
from synsimplex.sim.road import _check_start, _straight_road
from synsimplex.sim.world_config import (  # noqa: F401
    OBSTACLE_KINDS,
    LidarMountConfig,
    ObstacleSpec,
    VehicleParams,
    WorldConfig,
    WorldError,
    _positive,
)


#: the old private name of :func:`synsimplex.sim.geometry.rect_corners`
_rect_corners = rect_corners

#: up to this many points, ``World.to_ego_frame`` transforms in plain floats (numpy's per-call
#: overhead dominates for an obstacle's corners); the results are the same either way
_SCALAR_TRANSFORM_MAX_POINTS = 32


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
        _check_start(config, ego_lane, initial_speed_mps)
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
        self.road = _straight_road(config, self.start_x_m, seed)
        self.ego = self._add_ego(ego_lane, initial_speed_mps)
        self._he_obstacles: list[Obstacle] = [self._add_obstacle(spec) for spec in self.obstacles]
        self._init_obstacle_state()
        self.collided_ids: set[int] = set()
        self.n_collisions = 0
        self._next_frame_t = 0.0
        self._control = Control()
        self.brake = BrakeActuator(config.vehicle)
        self._gravity_mps2 = gravity_acceleration_mps2(config.road_grade)  # -0.0 on the flat road: not added
        self._surface = None
        self._lanes_cache: tuple[tuple, LaneEstimate] | None = None
        # the lane-boundary sampling offsets along the road and the boundaries' world y, m (fixed)
        self._lane_sample_dx = np.arange(-config.lane_behind_m, config.lane_ahead_m + 1e-9, config.lane_sample_step_m)
        self._boundary_y = config.road_left_y - np.arange(config.n_lanes + 1) * config.lane_width_m
        #: the spec the LiDAR's rays are cast with (pitched: sim/lidar_pitch.py), one object per world
        self._cast_spec = cast_spec(config.lidar.spec, config.lidar.pitch_rad) if config.lidar is not None else None

    def _add_ego(self, ego_lane: int, initial_speed_mps: float) -> EgoVehicle:
        """The ego centred in ``ego_lane`` with its sensor at ``start_x_m``, on the road."""
        config, vp = self.config, self.config.vehicle
        center_x = self.start_x_m - self._x_offset
        ego = EgoVehicle(self.road, [center_x, -config.lane_center_y(ego_lane)], 0.0, float(initial_speed_mps),
                         length_m=vp.length_m, width_m=vp.width_m, max_speed_mps=vp.max_speed_mps,
                         lane_width_m=config.lane_width_m, n_lanes=config.n_lanes)
        ego.check_collisions = False  # we detect contact ourselves (exact, no highway-env "impact" push)
        self.road.vehicles.append(ego)
        return ego

    def _add_obstacle(self, spec: ObstacleSpec) -> Obstacle:
        """``spec`` as a highway-env :class:`Obstacle` on the road (drawn; our collision check)."""
        o = Obstacle(self.road, [spec.x_m, -spec.y_m], heading=-spec.yaw_rad)
        o.LENGTH, o.WIDTH = spec.length_m, spec.width_m
        o.diagonal = math.hypot(spec.length_m, spec.width_m)
        o.check_collisions = False
        o.height_m = spec.height_m  # our metadata: highway-env objects are 2D
        o.object_id = spec.object_id
        self.road.objects.append(o)
        return o

    def _init_obstacle_state(self) -> None:
        """The obstacles' per-tick state: corners, centres, bounding radii, velocities, reveal flags."""
        self._obstacle_corners = [o.corners() for o in self.obstacles]
        self._obstacle_centers = np.array([[o.x_m, o.y_m] for o in self.obstacles]).reshape(-1, 2)
        self._obstacle_radius = np.array([0.5 * math.hypot(o.length_m, o.width_m) for o in self.obstacles])
        self._radius_list = self._obstacle_radius.tolist()
        self._obstacles_moved()
        self._obstacle_velocity = np.array([o.velocity_xy() for o in self.obstacles], dtype=np.float64).reshape(-1, 2)
        self._moving = np.flatnonzero(np.any(self._obstacle_velocity != 0.0, axis=1))
        #: per obstacle: visible to the LiDAR (no reveal distance, or revealed); see ObstacleSpec
        self._revealed = [o.reveal_distance_m is None for o in self.obstacles]
        self._hidden_obstacles = not all(self._revealed)
        #: object_id -> (t_s, sensor-to-footprint distance m) of the first frame that showed a
        #: hidden obstacle (the worst-case first detection's actual frame)
        self.first_frame_seen: dict[int, tuple[float, float]] = {}

    # --- state --------------------------------------------------------------------------
    @property
    def heading_rad(self) -> float:
        """Ego heading in the world frame, rad (+ = left)."""
        return -float(self.ego.heading)

    def ego_center(self) -> tuple[float, float]:
        """World position of the ego's vehicle centre, m."""
        x, y = self.ego.position.tolist()  # (the floats of the array's two elements)
        return x, -y

    def sensor_xy(self) -> tuple[float, float]:
        """World position of the ego-frame origin (the LiDAR's ground projection), m."""
        cx, cy = self.ego_center()
        h = self.heading_rad
        return cx + self._x_offset * math.cos(h), cy + self._x_offset * math.sin(h)

    def ego_corners(self) -> np.ndarray:
        """(4, 2) ego footprint corners, world frame, m."""
        cx, cy = self.ego_center()
        return rect_corners(cx, cy, self.heading_rad, self.config.vehicle.length_m, self.config.vehicle.width_m)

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
        px, py = ego.position.tolist()
        x = px + self._x_offset * math.cos(h)
        y = -py + self._x_offset * math.sin(h)
        vp = self.config.vehicle
        return EgoState(
            x_m=x,
            y_m=y,
            heading_rad=h,
            speed_mps=float(ego.speed),
            accel_mps2=float(ego.last_accel_mps2),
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
        if not self._hidden_obstacles:
            return list(self._revealed)
        sx, sy = self.sensor_xy()
        for i, o in enumerate(self.obstacles):
            if self._revealed[i]:
                continue
            # the footprint lies within its bounding radius of its centre: while the centre is farther
            # than reveal distance + radius (1 µm spare for rounding) the exact distance is too
            cx, cy = self._center_points[i]
            if math.hypot(cx - sx, cy - sy) > o.reveal_distance_m + self._radius_list[i] + 1e-6:
                continue
            if self.sensor_distance_to(i) <= o.reveal_distance_m:
                self._revealed[i] = True
        return list(self._revealed)

    def lidar_boxes(self) -> list:
        """The obstacles the LiDAR can see now (:meth:`lidar_visible`) as
        :class:`synsimplex.lidar.raycast.Box` es in the sensor frame."""
        from synsimplex.lidar.raycast import Box

        return [Box(center_xyz=row[:3], size_xyz=row[3:6], yaw_rad=row[6]) for row in self._lidar_box_rows()]

    def _lidar_box_rows(self) -> list[tuple[float, ...]]:
        """:meth:`lidar_boxes` as rows (cx, cy, cz, length, width, height, yaw), m and rad: the
        ray-caster's box-array layout (``simulate_box_array_frame``), the same floats."""
        lidar = self.config.lidar
        if lidar is None:
            raise WorldError("this world has no LiDAR (WorldConfig.lidar is None)")
        if not self.obstacles:
            return []
        mount = lidar.spec.mount_height_m
        h = self.heading_rad
        centers = self._to_ego_frame_list(self._center_points)
        return [(c[0], c[1], 0.5 * o.height_m - mount, o.length_m, o.width_m, o.height_m, o.yaw_rad - h)
                for o, c, seen in zip(self.obstacles, centers, self.lidar_visible()) if seen]

    def lidar_frame(self) -> PointCloud | RangeImage:
        """Ray-cast one sweep (ground + every box) in the sensor frame and schedule the next one.

        The sweep is an instantaneous snapshot at the current time (no motion distortion): a
        :class:`RangeImage` when ``config.lidar.organized`` (default), else a :class:`PointCloud`;
        a pitched sensor's rays are cast pitched and reported at the nominal beams (sim/lidar_pitch.py).
        """
        lidar = self.config.lidar
        if lidar is None:
            raise WorldError("this world has no LiDAR (WorldConfig.lidar is None)")
        spec = self._cast_spec
        if lidar.organized and not (lidar.noise_std_m > 0 or lidar.dropout > 0):
            # noise-free (simulate_range_image's own branch): the boxes as an array, no Box objects
            boxes = np.array(self._lidar_box_rows(), dtype=np.float64).reshape(-1, 7)
            cloud = simulate_box_array_frame(spec, boxes, ground=True)
        else:
            sweep = simulate_range_image if lidar.organized else simulate
            cloud = sweep(spec, self.lidar_boxes(), noise_std_m=lidar.noise_std_m, dropout=lidar.dropout,
                          rng=self._rng, ground=True)
        cloud = as_delivered(cloud, lidar)  # pitch as reported, bounded noise, a fault (sim/lidar_faults.py)
        if self._hidden_obstacles:
            self._note_first_frames()
        period = 1.0 / lidar.rate_hz
        if self._next_frame_t == 0.0 and lidar.phase_s > 0.0:
            self._next_frame_t = float(lidar.phase_s)  # the frame at t = 0 taken: the clock starts at the phase
        while self._next_frame_t <= self.t_s + 1e-9:
            self._next_frame_t += period
        return cloud

    def _note_first_frames(self) -> None:
        """Record the first frame that shows each hidden obstacle (:attr:`first_frame_seen`)."""
        for i, o in enumerate(self.obstacles):
            if o.reveal_distance_m is not None and self._revealed[i] and o.object_id not in self.first_frame_seen:
                self.first_frame_seen[o.object_id] = (self.t_s, self.sensor_distance_to(i))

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
        # (the points as one array too: the safety layer's zone kernels read them, LaneEstimate.of_points)
        lanes = LaneEstimate.of_points(np.stack((lx, ly), axis=-1).reshape(-1, 2),
                                       np.arange(lx.shape[0] + 1) * lx.shape[1], ego.lane_index)
        self._lanes_cache = (key, lanes)
        return lanes

    # --- dynamics -----------------------------------------------------------------------
    def apply(self, control: Control) -> None:
        """Set the actuator command held over the next tick (the brake through :class:`BrakeActuator`;
        on a graded road gravity's constant added: sim/vehicle.py ``tick_acceleration``)."""
        vp = self.config.vehicle
        self._control = control
        brake = self.brake.profile(control.brake, self.t_s, self.config.dt_s)
        a, self.ego.accel_profile = tick_acceleration(vp, control.throttle * vp.max_accel_mps2, brake,
                                                      float(self.ego.speed), self._gravity_mps2)
        delta = control.steer * vp.max_steer_rad  # + = left (world frame)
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
        if not self._moving.size:
            return
        for i in self._moving:
            c = self._obstacle_centers[i] + self._obstacle_velocity[i] * dt
            self._obstacle_centers[i] = c
            o = self.obstacles[i]
            self._obstacle_corners[i] = rect_corners(float(c[0]), float(c[1]), o.yaw_rad, o.length_m, o.width_m)
            self._he_obstacles[i].position = np.array([c[0], -c[1]])  # highway-env frame (drawing)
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
