"""Worst-case first detection (sim/world.py ObstacleSpec.reveal_distance_m): an obstacle hidden
from the simulated LiDAR until the sensor is within the reveal distance of its footprint."""

from __future__ import annotations

import math

import numpy as np
import pytest

from synsimplex.lidar.sensors import get_sensor
from synsimplex.mission.types import Control
from synsimplex.sim.world import LidarMountConfig, ObstacleSpec, World, WorldConfig, WorldError, point_polygon_distance

LANE_1_Y = -3.5  # the ego's lane centre (lane 1)


def _world(reveal_m, *, ego_x_m=0.0, y=LANE_1_Y, speed=20.0):
    car = ObstacleSpec(60.0, y, 4.5, 1.8, 1.5, reveal_distance_m=reveal_m)  # rear face at x = 57.75
    mount = LidarMountConfig(get_sensor("carla-64").with_(rotation_hz=20.0))
    return World(WorldConfig(lidar=mount), [car], ego_lane=1, initial_speed_mps=speed, ego_x_m=ego_x_m)


def _box_returns(world) -> int:
    """Returns of the frame above the ground plane near the obstacle (the box's, not the road's)."""
    frame = world.lidar_frame()
    xyz = frame.xyz.reshape(-1, 3)
    hit = frame.range_m.reshape(-1) > 0
    z_ground = -world.config.lidar.spec.mount_height_m
    return int(np.count_nonzero(hit & (xyz[:, 2] > z_ground + 0.2) & (xyz[:, 0] > 0)))


def test_a_hidden_obstacle_is_not_in_the_frame_until_the_reveal_distance_then_stays():
    w = _world(30.0, speed=20.0)
    seen = []
    for _ in range(80):  # 4 s at 20 m/s: from 57.75 m to under 0 m
        if w.lidar_due:
            d = w.sensor_distance_to(0)
            n = _box_returns(w)
            seen.append((d, n, len(w.lidar_boxes())))
        w.apply(Control(throttle=0.17))
        w.step()
        if w.sensor_distance_to(0) < 5.0:
            break
    hidden = [(d, n, b) for d, n, b in seen if d > 30.0]
    shown = [(d, n, b) for d, n, b in seen if d <= 30.0]
    assert hidden and shown
    assert all(n == 0 and b == 0 for _, n, b in hidden)  # no box returns, no box to ray-cast
    assert all(n > 0 and b == 1 for _, n, b in shown)
    first_t, first_d = w.first_frame_seen[1]
    assert first_d == pytest.approx(max(d for d, _, _ in shown))
    assert 30.0 - 20.0 * 0.05 - 1e-9 <= first_d <= 30.0  # the first frame within the distance (20 Hz = every tick)


def test_the_reveal_is_exactly_at_the_distance():
    # the sensor (ego-frame origin) 2.4 m ahead of the centre; the car's rear face at x = 57.75
    rear = 57.75
    for eps, visible in ((0.0, True), (1e-6, False), (-1e-6, True)):
        reveal = 30.0
        w = _world(reveal, ego_x_m=rear - reveal - eps)
        assert w.sensor_distance_to(0) == pytest.approx(reveal + eps, abs=1e-9)
        assert w.lidar_visible() == [visible]
        assert len(w.lidar_boxes()) == int(visible)


def test_the_distance_is_to_the_footprint_laterally_offset_too():
    w = _world(10.0, ego_x_m=57.75 - 8.0, y=LANE_1_Y + 2.9)  # footprint edge 2.0 m to the left
    assert w.sensor_distance_to(0) == pytest.approx(math.hypot(8.0, 2.0))
    assert point_polygon_distance(60.0, LANE_1_Y + 2.9, w.obstacles[0].corners()) == 0.0  # inside
    assert point_polygon_distance(60.0, LANE_1_Y, w.obstacles[0].corners()) == pytest.approx(2.0)


def test_without_a_reveal_distance_every_obstacle_is_always_visible():
    w = _world(None, ego_x_m=-200.0)
    assert w.lidar_visible() == [True] and len(w.lidar_boxes()) == 1
    assert not w.first_frame_seen  # only hidden obstacles are logged


@pytest.mark.parametrize("bad", [0.0, -1.0, math.inf, math.nan, "30"])
def test_a_bad_reveal_distance_is_refused_naming_the_field(bad):
    with pytest.raises(WorldError, match="reveal_distance_m"):
        ObstacleSpec(60.0, LANE_1_Y, 4.5, 1.8, 1.5, reveal_distance_m=bad)


def test_a_scenario_carries_the_reveal_distance_and_the_record_the_first_frame():
    from synsimplex.sim.scenarios import ScenarioError, load_scenario

    sc = load_scenario("exp1_in_lane", {"obstacles.0.reveal_distance_m": "40"})
    inst = sc.sample(0)
    assert inst.obstacles[0].reveal_distance_m == 40.0 and inst.values["obstacle0_reveal_distance_m"] == 40.0
    assert load_scenario("exp1_in_lane").sample(0).obstacles[0].reveal_distance_m is None
    with pytest.raises(ScenarioError, match="reveal_distance_m"):
        load_scenario("exp1_in_lane", {"obstacles.0.reveal_distance_m": "-3"})


def test_the_reveal_pre_check_never_changes_the_exact_rule():
    """``lidar_visible`` skips the exact footprint distance while the obstacle's centre is farther
    than reveal distance + bounding radius (issue 19): tick for tick it must reveal exactly when
    shapely's point-to-polygon distance (the oracle) first comes within the reveal distance, for
    obstacles ahead, beside and turned, the sensor passing just inside and just outside."""
    import shapely

    outcomes = set()
    for y, yaw, reveal in ((LANE_1_Y, 0.0, 12.0), (LANE_1_Y - 3.0, 0.7, 3.0), (LANE_1_Y + 2.6, -1.2, 1.7),
                           (LANE_1_Y - 4.2, 0.3, 2.0)):
        car = ObstacleSpec(40.0, y, 4.5, 1.8, 1.5, yaw_rad=yaw, reveal_distance_m=reveal)
        mount = LidarMountConfig(get_sensor("carla-64").with_(rotation_hz=20.0))
        w = World(WorldConfig(lidar=mount), [car], ego_lane=1, initial_speed_mps=15.0)
        footprint = shapely.Polygon(car.corners())
        revealed = False
        for _ in range(70):
            sx, sy = w.sensor_xy()
            revealed = revealed or shapely.distance(shapely.Point(sx, sy), footprint) <= reveal + 1e-9
            assert w.lidar_visible() == [revealed]
            w.apply(Control(throttle=0.0))
            w.step()
        outcomes.add(revealed)
    assert outcomes == {True, False}  # revealed on the way, and passed just too far to be
