"""The ego's bicycle step and pose readings in Python floats (issue 19, loop10) against the same
law in numpy arithmetic on the position array (how they were written before): bit for bit.

Oracle: ``position + dist * np.array([cos(mid), sin(mid)])`` with the exact longitudinal
integration of a constant acceleration (sim/vehicle.py's docstring), the lane from the new
lateral position, and the EgoState pose as ``float(position[i])`` plus the sensor offset.
Mutants caught (each tried by hand): the lane from the lateral position before the step, the
ego state's y without the frame's sign flip, the ego centre's x and y swapped."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from synsimplex.mission.types import Control
from synsimplex.sim.world import LidarMountConfig, World, WorldConfig
from synsimplex.lidar.sensors import get_sensor


def _reference_step(position, heading, speed, a, delta, dt, length, max_speed, lane_width, n_lanes):
    v0 = float(speed)
    if v0 + a * dt > max_speed:
        a = (max_speed - v0) / dt
    if v0 + a * dt < 0.0:
        t_stop = v0 / -a if a < 0 else 0.0
        dist, v1 = v0 * t_stop + 0.5 * a * t_stop * t_stop, 0.0
    else:
        dist, v1 = v0 * dt + 0.5 * a * dt * dt, v0 + a * dt
    beta = math.atan(0.5 * math.tan(delta))
    dpsi = dist * math.sin(beta) / (0.5 * length)
    mid = heading + 0.5 * dpsi + beta
    pos = position + dist * np.array([math.cos(mid), math.sin(mid)])
    lane = min(max(int(math.floor((pos[1] + 0.5 * lane_width) / lane_width)), 0), n_lanes - 1)
    return pos, heading + dpsi, v1, lane


@settings(max_examples=40, deadline=None)
@given(controls=st.lists(st.tuples(st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.floats(-1.0, 1.0)), min_size=1, max_size=6),
       speed=st.floats(0.0, 25.0), lane=st.integers(0, 2))
def test_step_and_pose_are_the_numpy_law_bit_for_bit(controls, speed, lane):
    mount = LidarMountConfig(get_sensor("carla-64"))
    w = World(WorldConfig(n_lanes=3, lidar=mount, route_length_m=500.0), (), ego_lane=lane, initial_speed_mps=speed)
    ego, vp = w.ego, w.config.vehicle
    for throttle, brake, steer in controls:
        for _ in range(8):  # each command held 8 ticks: enough steer to cross lane lines
            w.apply(Control(throttle=throttle, brake=brake if brake > 0.5 else 0.0, steer=steer))
            before = (ego.position.copy(), ego.heading, ego.speed)
            a, profile = float(ego.action["acceleration"]), ego.accel_profile
            w.step()
            if profile is not None:
                continue  # (the brake's ramp: integrate_profile, tested in test_world.py)
            pos, heading, v1, lane_i = _reference_step(*before, a, float(ego.action["steering"]), w.config.dt_s,
                                                       vp.length_m, vp.max_speed_mps, w.config.lane_width_m, 3)
            assert ego.position.tobytes() == pos.tobytes()
            assert (ego.heading, ego.speed, ego.lane_index[2]) == (heading, v1, lane_i)
            s = w.ego_state()
            h = -float(ego.heading)
            x_off = mount.x_offset_m
            assert (s.x_m, s.y_m) == (float(ego.position[0]) + x_off * math.cos(h),
                                      -float(ego.position[1]) + x_off * math.sin(h))
            assert w.ego_center() == (float(ego.position[0]), -float(ego.position[1]))
            assert w.sensor_xy() == (s.x_m, s.y_m)
