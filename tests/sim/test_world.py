"""The highway-env world: kinematic limits, exact braking, collisions, route end, LiDAR, frames."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon

from synsimplex.lidar.io import PointCloud
from synsimplex.lidar.range_image import RangeImage
from synsimplex.lidar.sensors import get_sensor
from synsimplex.mission.types import Control
from synsimplex.sim.world import (
    LidarMountConfig,
    ObstacleSpec,
    VehicleParams,
    World,
    WorldConfig,
    WorldError,
    convex_overlap,
    polygon_distance,
)


def make_world(obstacles=(), *, speed=10.0, lane=1, lidar=False, rate_hz=10.0, organized=True, **cfg):
    mount = LidarMountConfig(get_sensor("carla-64").with_(rotation_hz=rate_hz), organized=organized) if lidar else None
    return World(WorldConfig(lidar=mount, **cfg), obstacles, ego_lane=lane, initial_speed_mps=speed)


def drive(world, control, seconds):
    for _ in range(int(round(seconds / world.config.dt_s))):
        world.apply(control)
        world.step()


def test_full_throttle_is_limited_to_the_vehicle_capability():
    w = make_world(speed=5.0)
    drive(w, Control(throttle=1.0), 1.0)
    vp = w.config.vehicle
    assert w.ego_state().speed_mps == pytest.approx(5.0 + (vp.max_accel_mps2 - vp.coast_decel_mps2) * 1.0, abs=1e-9)
    assert w.ego_state().accel_mps2 <= vp.max_accel_mps2 + 1e-12


IDEAL_BRAKE = VehicleParams(brake_dead_time_s=0.0, brake_ramp_s=0.0)


def test_full_brake_stops_in_exactly_the_guaranteed_distance_and_never_reverses():
    # an ideal brake stops in d = v^2 / (2 a_brake); explicit Euler would overshoot by ~v dt / 2
    for v0 in (3.0, 13.7, 25.0):
        w = make_world(speed=v0, vehicle=IDEAL_BRAKE)
        x0 = w.ego_state().x_m
        drive(w, Control(brake=1.0), v0 / 7.0 + 1.0)
        e = w.ego_state()
        assert e.speed_mps == 0.0
        assert e.x_m - x0 == pytest.approx(v0 * v0 / (2 * 7.0), abs=1e-9)
        x_stop = e.x_m
        drive(w, Control(brake=1.0), 1.0)  # stays put: speed never negative
        drive(w, Control(), 1.0)
        assert w.ego_state().x_m == x_stop and w.ego_state().speed_mps == 0.0


def _stop_distance_closed_form(v: float, a: float, td: float, tr: float) -> float:
    """Independent oracle: distance to standstill for dead time td, then deceleration rising
    linearly from 0 to a over tr, then a (no coast), from speed v (m/s); derived by hand."""
    if v <= a * tr / 2:  # stops during the ramp: v = a t^2 / (2 tr) at t = sqrt(2 v tr / a)
        t = math.sqrt(2 * v * tr / a)
        return v * td + v * t - a * t ** 3 / (6 * tr)
    return v * td + v * tr - a * tr ** 2 / 6 + (v - a * tr / 2) ** 2 / (2 * a)


@settings(max_examples=40, deadline=None)
@given(v0=st.floats(0.5, 35.0), td=st.floats(0.0, 0.4), tr=st.floats(0.0, 0.5), dt=st.sampled_from([0.05, 0.02, 0.1]))
def test_brake_actuator_stopping_distance_is_the_closed_form_of_dead_time_plus_ramp(v0, td, tr, dt):
    vp = VehicleParams(coast_decel_mps2=0.0, brake_dead_time_s=td, brake_ramp_s=tr)
    w = make_world(speed=v0, vehicle=vp, dt_s=dt, route_length_m=400.0)
    x0 = w.ego_state().x_m
    drive(w, Control(brake=1.0), td + tr + v0 / 7.0 + 1.0)
    assert w.ego_state().speed_mps == 0.0
    assert w.ego_state().x_m - x0 == pytest.approx(_stop_distance_closed_form(v0, 7.0, td, tr), abs=1e-9)


def test_brake_actuator_dead_time_ramp_rate_and_release():
    vp = VehicleParams(coast_decel_mps2=0.0)  # defaults: 0.1 s dead time, 0.2 s ramp
    assert (vp.brake_dead_time_s, vp.brake_ramp_s) == (0.1, 0.2)
    w = make_world(speed=20.0, vehicle=vp)
    speeds = [w.ego_state().speed_mps]
    for _ in range(8):
        w.apply(Control(brake=1.0))
        w.step()
        speeds.append(w.ego_state().speed_mps)
    decel = [(a - b) / 0.05 for a, b in zip(speeds, speeds[1:])]
    assert decel[0] == 0.0 and decel[1] == 0.0  # dead time: the first 0.1 s brake nothing
    assert all(d2 >= d1 - 1e-12 for d1, d2 in zip(decel, decel[1:]))  # builds up, never jumps down
    assert all(d2 - d1 <= 7.0 / 0.2 * 0.05 + 1e-9 for d1, d2 in zip(decel, decel[1:]))  # jerk-limited
    assert decel[-1] == pytest.approx(7.0) and w.brake_decel_mps2 == 7.0  # full after 0.3 s
    w.apply(Control(brake=0.5))  # a lower command: at once
    w.step()
    assert w.brake_decel_mps2 == 3.5
    w.apply(Control())  # full release ...
    w.step()
    v = w.ego_state().speed_mps
    w.apply(Control(brake=1.0))  # ... so the next application pays the dead time again
    w.step()
    assert w.ego_state().speed_mps == v and w.brake_decel_mps2 == 0.0


def test_an_ideal_brake_is_the_constant_deceleration_arithmetic():
    a, b = make_world(speed=17.0, vehicle=IDEAL_BRAKE), make_world(speed=17.0, vehicle=IDEAL_BRAKE)
    for k in range(40):
        c = Control(throttle=0.3 if k < 5 else 0.0, brake=0.0 if k < 5 else 0.6)
        a.apply(c)
        a.step()
        b.ego.act({"acceleration": b.config.vehicle.acceleration(c, float(b.ego.speed)), "steering": 0.0})
        b.road.step(b.config.dt_s)
        assert (a.ego_state().x_m, a.ego_state().speed_mps) == (b.ego_state().x_m, b.ego_state().speed_mps)


@pytest.mark.parametrize("name", ["brake_dead_time_s", "brake_ramp_s"])
def test_bad_brake_actuator_values_name_the_field(name):
    for bad in (-0.1, math.nan, math.inf):
        with pytest.raises(WorldError, match=f"VehicleParams.{name}"):
            VehicleParams(**{name: bad})


def test_coasting_decelerates_but_stops_at_zero():
    w = make_world(speed=1.0)
    drive(w, Control(), 5.0)
    assert w.ego_state().speed_mps == 0.0


def test_positive_steer_turns_left_in_the_world_frame():
    w = make_world(speed=10.0)
    drive(w, Control(throttle=0.2, steer=0.1), 1.0)
    e = w.ego_state()
    assert e.heading_rad > 0.0
    assert e.y_m > w.config.lane_center_y(1)


def test_lane_geometry_lane0_leftmost():
    cfg = WorldConfig(n_lanes=3, lane_width_m=3.5)
    assert cfg.lane_center_y(0) == 0.0 and cfg.lane_center_y(2) == -7.0
    assert cfg.road_left_y == 1.75 and cfg.road_right_y == pytest.approx(-8.75)
    assert [cfg.lane_of(y) for y in (1.0, -1.0, -2.0, -5.0, -8.0)] == [0, 0, 1, 1, 2]


def test_collision_when_driving_into_a_parked_car_and_not_when_passing_beside():
    car = ObstacleSpec.of_kind("car", 40.0, -3.5)  # lane 1, rear face at x = 37.75
    w = make_world([car], speed=10.0, lane=1)
    hit_t = None
    for _ in range(200):
        w.apply(Control(throttle=0.17))
        info = w.step()
        if info.collided_ids:
            hit_t = info.t_s
            break
    assert hit_t is not None and w.n_collisions == 1 and w.collided_ids == {car.object_id}
    front = w.ego_state().x_m + w.ego_state().front_overhang_m
    assert 37.75 <= front < 37.75 + 10.0 * w.config.dt_s + 1e-6  # detected in the tick it happened

    w2 = make_world([car], speed=10.0, lane=0)  # lane 0 beside it: 3.5 - 1.0 - 0.9 = 1.6 m clearance
    drive(w2, Control(throttle=0.17), 8.0)
    assert w2.n_collisions == 0
    assert w2.distance_to_obstacles() > 1.5


def test_route_end():
    w = make_world(speed=20.0, route_length_m=50.0)
    steps = 0
    while not w.route_completed:
        w.apply(Control(throttle=0.2))
        w.step()
        steps += 1
    assert w.progress_m >= 50.0 and w.progress_m < 50.0 + 20.0 * w.config.dt_s + 0.1
    assert steps == pytest.approx(50 / 20 / w.config.dt_s, abs=1)


def test_lidar_frame_sees_the_box_at_the_right_distance_and_the_ground():
    car = ObstacleSpec.of_kind("car", 30.0 + 2.25, -3.5)  # rear face 30 m ahead of the sensor (x offset 0)
    w = make_world([car], lidar=True, lane=1, organized=False)
    spec = w.config.lidar.spec
    cloud = w.lidar_frame()
    assert isinstance(cloud, PointCloud)
    organized = make_world([car], lidar=True, lane=1).lidar_frame()
    assert isinstance(organized, RangeImage) and organized.spec == spec
    np.testing.assert_array_equal(organized.xyz[organized.valid], cloud.xyz)  # the same returns, row by row
    z = cloud.xyz[:, 2]
    ground = np.abs(z + spec.mount_height_m) < 1e-3
    assert ground.sum() > 1000
    box = (~ground) & (np.abs(cloud.xyz[:, 1]) < 1.0) & (cloud.xyz[:, 0] > 0)
    assert box.sum() >= 10
    assert cloud.xyz[box, 0].min() == pytest.approx(30.0, abs=0.01)
    assert z[box].max() <= -spec.mount_height_m + 1.5 + 1e-3  # a 1.5 m tall car


def test_lidar_frames_are_due_every_period():
    w = make_world(lidar=True, rate_hz=2.0)
    due = []
    for _ in range(41):
        if w.lidar_due:
            w.lidar_frame()
            due.append(round(w.t_s, 6))
        w.apply(Control(throttle=0.17))
        w.step()
    assert due == [0.0, 0.5, 1.0, 1.5, 2.0]


def test_lidar_boxes_follow_the_ego_pose():
    car = ObstacleSpec.of_kind("truck", 50.0, -3.5)
    w = make_world([car], lidar=True, lane=1)
    drive(w, Control(throttle=0.17, steer=0.05), 1.0)
    (box,) = w.lidar_boxes()
    e = w.ego_state()
    c, s = math.cos(e.heading_rad), math.sin(e.heading_rad)
    dx, dy = 50.0 - e.x_m, -3.5 - e.y_m
    assert box.center_xyz[0] == pytest.approx(c * dx + s * dy)
    assert box.center_xyz[1] == pytest.approx(-s * dx + c * dy)
    assert box.center_xyz[2] == pytest.approx(1.5 - w.config.lidar.spec.mount_height_m)  # truck 3.0 m tall
    assert box.yaw_rad == pytest.approx(-e.heading_rad)


def test_observation_in_the_ego_frame():
    car = ObstacleSpec.of_kind("car", 30.0, 0.0)  # lane 0
    w = make_world([car], lane=1)
    obs = w.observe()
    assert obs.n_lanes == 3 and obs.lane_width_m == 3.5 and obs.lanes.ego_lane == 1
    fp = np.asarray(obs.objects[0].footprint)
    assert fp[:, 0].min() == pytest.approx(30.0 - 2.25) and fp[:, 0].max() == pytest.approx(30.0 + 2.25)
    assert fp[:, 1].min() == pytest.approx(3.5 - 0.9) and fp[:, 1].max() == pytest.approx(3.5 + 0.9)
    ys = [np.asarray(b)[:, 1] for b in obs.lanes.boundaries]
    for j, y in enumerate(ys):  # boundaries from the leftmost: 1.75 + 3.5 - 3.5 j relative to the ego
        assert np.allclose(y, 1.75 + 3.5 - 3.5 * j)
    # rotate the ego: ground truth rotates with it
    drive(w, Control(throttle=0.17, steer=0.1), 0.5)
    e = w.ego_state()
    fp2 = np.asarray(w.observe().objects[0].footprint)
    expect = w.to_ego_frame(car.corners())
    assert np.allclose(fp2, expect)
    assert abs(e.heading_rad) > 0.01


def test_render_gives_an_rgb_frame():
    w = make_world([ObstacleSpec.of_kind("car", 30.0, -3.5)], lane=1)
    img = w.render(color=(220, 30, 30))
    assert img.dtype == np.uint8 and img.shape == (w.config.render_size_px[1], w.config.render_size_px[0], 3)
    assert img.std() > 5  # not a blank surface


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"n_lanes": 0}, "n_lanes"),
        ({"lane_width_m": -3.5}, "lane_width_m"),
        ({"dt_s": 0.0}, "dt_s"),
        ({"route_length_m": float("nan")}, "route_length_m"),
    ],
)
def test_bad_world_config_names_the_field(kwargs, field):
    with pytest.raises(WorldError, match=field):
        WorldConfig(**kwargs)


def test_bad_vehicle_and_obstacles_name_the_field():
    with pytest.raises(WorldError, match="brake_decel_mps2"):
        VehicleParams(brake_decel_mps2=0.0)
    with pytest.raises(WorldError, match="height_m"):
        ObstacleSpec(10.0, 0.0, 4.5, 1.8, -1.0)
    with pytest.raises(WorldError, match="kind"):
        ObstacleSpec.of_kind("spaceship", 10.0, 0.0)
    with pytest.raises(WorldError, match="ego_lane"):
        World(WorldConfig(n_lanes=2), (), ego_lane=2)
    with pytest.raises(WorldError, match="object_id"):
        World(WorldConfig(), (ObstacleSpec.of_kind("car", 10, 0), ObstacleSpec.of_kind("car", 20, 0)))


rect = st.tuples(
    st.floats(-20, 20), st.floats(-20, 20), st.floats(-math.pi, math.pi), st.floats(0.2, 8), st.floats(0.2, 4)
)


def _corners(cx, cy, yaw, length, width):
    return ObstacleSpec(cx, cy, length, width, 1.0, yaw).corners()


@settings(max_examples=300, deadline=None)
@given(rect, rect)
def test_overlap_and_distance_agree_with_shapely(a, b):
    pa, pb = _corners(*a), _corners(*b)
    ga, gb = Polygon(pa), Polygon(pb)
    d_ref = shapely.distance(ga, gb)
    d = polygon_distance(pa, pb)
    assert d == pytest.approx(d_ref, abs=1e-6)
    if d_ref > 1e-6:
        assert not convex_overlap(pa, pb)
    if ga.intersection(gb).area > 1e-6:
        assert convex_overlap(pa, pb)


def test_obstacles_passed_needs_every_obstacle_behind_and_none_moving_forward():
    car = ObstacleSpec.of_kind("car", 20.0, -3.5)  # ego lane 1 centre y = -3.5
    w = make_world([car], lane=0, speed=15.0)  # beside it, one lane to the left
    assert not w.obstacles_passed(5.0)
    drive(w, Control(throttle=0.3), 2.5)  # ~40 m: the ego is past the car
    rear = w.ego_corners()[:, 0].min()
    front = car.x_m + 0.5 * car.length_m
    assert rear > front  # the ego is past the car
    assert w.obstacles_passed(rear - front - 0.01) and not w.obstacles_passed(rear - front + 0.01)
    assert not make_world(speed=15.0).obstacles_passed(0.0)  # no obstacle: nothing to pass
    mover = ObstacleSpec(x_m=-30.0, y_m=-3.5, length_m=4.5, width_m=1.8, height_m=1.5, speed_mps=20.0)
    assert not make_world([mover], lane=1, speed=10.0).obstacles_passed(0.0)  # closing in from behind


def _numpy_ego_frame(w, xy):
    """The ego-frame transform as numpy array operations (what the plain-float path must equal)."""
    sx, sy = w.sensor_xy()
    c, s = math.cos(w.heading_rad), math.sin(w.heading_rad)
    d = np.asarray(xy, dtype=np.float64) - np.array([sx, sy])
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)


@settings(max_examples=60, deadline=None)
@given(st.floats(-0.4, 0.4), st.floats(0.0, 1.0), st.integers(1, 40), st.integers(0, 2**31 - 1))
def test_ego_frame_in_plain_floats_is_the_numpy_transform_bit_for_bit(steer, throttle, n, seed):
    rng = np.random.default_rng(seed)
    obstacles = [ObstacleSpec.of_kind("car", float(rng.uniform(10, 80)), float(rng.uniform(-7, 0)), yaw_rad=float(rng.uniform(-1, 1)),
                                      object_id=i) for i in range(3)]
    w = make_world(obstacles, lane=1)
    drive(w, Control(throttle=throttle, steer=steer), 0.3)
    pts = rng.uniform(-200, 200, size=(n, 2))
    assert w.to_ego_frame(pts).tobytes() == _numpy_ego_frame(w, pts).tobytes()
    fps = np.array([o.footprint for o in w.observe().objects])
    assert fps.tobytes() == np.stack([_numpy_ego_frame(w, o.corners()) for o in obstacles]).tobytes()
    assert w.to_ego_frame(np.zeros((0, 2))).shape == (0, 2)


@settings(max_examples=60, deadline=None)
@given(st.floats(-0.3, 0.3), st.floats(0.0, 1.0), st.floats(0.0, 4.0), st.floats(-3.0, 12.0))
def test_obstacles_passed_pre_check_never_changes_the_answer(steer, throttle, seconds, margin):
    car = ObstacleSpec.of_kind("car", 20.0, -3.5)
    w = make_world([car], lane=0, speed=15.0)
    drive(w, Control(throttle=throttle, steer=steer), seconds)
    exact = abs(w.heading_rad) <= 0.25 * math.pi and float(car.corners()[:, 0].max()) <= float(w.ego_corners()[:, 0].min()) - margin
    assert w.obstacles_passed(margin) == exact
