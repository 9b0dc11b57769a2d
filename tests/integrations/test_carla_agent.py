"""CARLA leaderboard-style agent: frame conversion, half-sweep joining, safety response mapping.

No CARLA server is needed: the LiDAR frames are synthetic, made with the ray-caster in our
right-handed sensor frame and written as CARLA's left-handed float32 (x, y, z, intensity) arrays.
Tests that need the ``carla`` client package (its own ``VehicleControl``/``Transform`` types) are
skipped without it; everything else runs with the stand-in types.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from synsimplex.integrations import carla_agent as ca
from synsimplex.integrations.carla_agent import (
    CarlaAgentError,
    CarlaShieldConfig,
    SafetyShieldAgent,
    SweepJoiner,
    azimuth_coverage,
    carla_vehicle_to_ego_xy,
    control_from_carla,
    control_to_carla,
    make_vehicle_control,
    transform_points_2d,
)
from synsimplex.lidar.io import from_carla_buffer
from synsimplex.lidar.raycast import ground_box, simulate
from synsimplex.lidar.sensors import get_sensor
from synsimplex.mission.types import LaneEstimate, Plan

SPEC = get_sensor("carla-64")
H = SPEC.mount_height_m


def to_carla(xyz: np.ndarray) -> np.ndarray:
    """Right-handed sensor-frame points → CARLA's (N, 4) float32 buffer (y to the right)."""
    out = np.zeros((len(xyz), 4), dtype=np.float32)
    out[:, :3] = xyz
    out[:, 1] *= -1.0
    out[:, 3] = 0.5
    return out


def halves(boxes, *, split_deg: float = 0.0):
    """The two complementary half sweeps of one turn (azimuth [s, s+180) and the rest), CARLA format."""
    cloud = simulate(SPEC, boxes)
    az = (np.degrees(np.arctan2(cloud.xyz[:, 1], cloud.xyz[:, 0])) - split_deg) % 360.0
    first = az < 180.0
    return to_carla(cloud.xyz[first]), to_carla(cloud.xyz[~first]), cloud


def car(x: float, y: float = 0.0, height: float = 1.5):
    return ground_box(H, x, y, 4.5, 1.8, height)


class Inner:
    """A minimal inner agent: fixed control, optional exposed outputs."""

    def __init__(self, throttle=0.6, steer=0.1, brake=0.0, lanes=None, plan=None, detections=None, fail=False):
        self.control = (throttle, steer, brake)
        self.lanes, self.plan, self.detections, self.fail = lanes, plan, detections, fail
        self.calls = 0
        self.plan_set = None

    def sensors(self):
        return [{"type": "sensor.camera.rgb", "x": 1.3, "y": 0.0, "z": 2.3, "roll": 0.0, "pitch": 0.0, "yaw": 0.0,
                 "width": 400, "height": 300, "fov": 100, "id": "rgb"}]

    def run_step(self, input_data, timestamp):
        self.calls += 1
        if self.fail:
            raise RuntimeError("model crashed")
        t, s, b = self.control
        return make_vehicle_control(throttle=t, steer=s, brake=b)

    def set_global_plan(self, gps, world):
        self.plan_set = (gps, world)


class WithLanes(Inner):
    def safety_lanes(self):
        return self.lanes


def lanes_3(width=3.5) -> LaneEstimate:
    """The ego lane and one lane to its *left* only: an obstacle mirrored to the right (a wrong y
    sign anywhere) would be off the road (zone 3) instead of in the adjacent lane (zone 2)."""
    xs = np.linspace(-10.0, 100.0, 12)
    ys = (1.5 * width, 0.5 * width, -0.5 * width)
    return LaneEstimate(boundaries=tuple(tuple((float(x), y) for x in xs) for y in ys), ego_lane=1)


def drive(agent, cars, *, speed=15.0, ticks=4, t0=0.0, frame0=0):
    """Feed ``ticks`` leaderboard ticks (20 FPS) of alternating half sweeps of parked cars
    (``(x, y)`` at tick 0, sensor frame) approached straight at ``speed`` m/s."""
    out = None
    for k in range(ticks):
        shift = speed * 0.05 * k
        a, b, _ = halves([car(x - shift, y) for x, y in cars])
        data = {
            "synsimplex_lidar": (frame0 + k, a if k % 2 == 0 else b),
            "synsimplex_speed": (frame0 + k, {"speed": speed}),
            "synsimplex_imu": (frame0 + k, np.array([0.0, 0.0, 9.81, 0.0, 0.0, 0.0, 0.3])),
        }
        out = agent.run_step(data, t0 + 0.05 * k)
    return out


# --- frames and joining ------------------------------------------------------------------------
def test_carla_buffer_is_flipped_to_right_handed():
    # a car on the left (+y in our frame) shows up at negative y in CARLA's buffer and back at +y
    a, b, full = halves([car(12.0, 4.0)])
    both = np.concatenate([a, b])
    assert np.median(both[both[:, 2] > -H + 0.2, 1]) < -3.0
    cloud = from_carla_buffer(both)
    box_pts = cloud.xyz[cloud.xyz[:, 2] > -H + 0.2]
    assert np.median(box_pts[:, 1]) > 3.0


def test_two_complementary_half_sweeps_join_into_the_full_frame():
    a, b, full = halves([car(15.0), car(25.0, -3.5)], split_deg=37.0)
    joiner = SweepJoiner(2)
    r0 = joiner.push(7, from_carla_buffer(a))
    assert r0.cloud is None and r0.reason == "waiting" and 0.4 < r0.coverage < 0.6
    r1 = joiner.push(8, from_carla_buffer(b))
    assert r1.reason == "complete" and r1.coverage == 1.0 and r1.n_parts == 2
    got = np.sort(r1.cloud.xyz.view("f4,f4,f4"), axis=0)
    want = np.sort(full.xyz.view("f4,f4,f4"), axis=0)
    np.testing.assert_array_equal(got, want)
    # sliding window: the next half replaces the oldest one
    r2 = joiner.push(9, from_carla_buffer(a))
    assert r2.reason == "complete" and len(r2.cloud) == len(full)


def test_joiner_refuses_parts_that_leave_a_blind_sector():
    a, _, _ = halves([car(15.0)])
    joiner = SweepJoiner(2)
    joiner.push(1, from_carla_buffer(a))
    r = joiner.push(2, from_carla_buffer(a))  # the same half twice: the other half of the turn is blind
    assert r.cloud is None and r.reason == "gaps" and r.coverage < 0.6


def test_joiner_restarts_after_a_skipped_tick():
    a, b, _ = halves([car(15.0)])
    joiner = SweepJoiner(2)
    joiner.push(1, from_carla_buffer(a))
    r = joiner.push(3, from_carla_buffer(b))  # tick 2 lost: parts 1 and 3 are not one turn
    assert r.cloud is None and r.reason == "waiting" and r.n_parts == 1


def test_joiner_moves_the_older_half_by_the_ego_motion():
    # half A cast at pose 0, half B 1.5 m further; the joined frame must be the scene seen from B
    d = 1.5
    a, _, _ = halves([car(20.0, 0.0), car(30.0, 4.0)])
    _, b, full_at_b = halves([car(20.0 - d, 0.0), car(30.0 - d, 4.0)])
    joiner = SweepJoiner(2)
    joiner.push(0, from_carla_buffer(a))
    r = joiner.push(1, from_carla_buffer(b), motion=(d, 0.0, 0.0))
    assert r.reason == "complete"
    part_a = r.cloud.xyz[: len(a)]
    face = part_a[(part_a[:, 2] > -H + 0.2) & (np.abs(part_a[:, 1]) < 0.5)]
    assert face.size and abs(face[:, 0].min() - (20.0 - d - 2.25)) < 1e-3
    assert abs(face[:, 0].min() - full_at_b.xyz[(full_at_b.xyz[:, 2] > -H + 0.2) & (np.abs(full_at_b.xyz[:, 1]) < 0.5), 0].min()) < 1e-3


@settings(max_examples=40, deadline=None)
@given(
    dx=st.floats(-5, 5), dy=st.floats(-5, 5), dyaw=st.floats(-1.0, 1.0),
    pts=st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50)), min_size=1, max_size=20),
)
def test_transform_points_2d_matches_a_rigid_motion(dx, dy, dyaw, pts):
    # a static point seen from the moved sensor: rotating back and adding t recovers it
    xyz = np.array([(x, y, 0.3) for x, y in pts], dtype=np.float64)
    moved = transform_points_2d(xyz, dx, dy, dyaw).astype(np.float64)
    c, s = math.cos(dyaw), math.sin(dyaw)
    back = np.column_stack([c * moved[:, 0] - s * moved[:, 1] + dx, s * moved[:, 0] + c * moved[:, 1] + dy])
    np.testing.assert_allclose(back, xyz[:, :2], atol=1e-3)
    np.testing.assert_allclose(moved[:, 2], 0.3, atol=1e-6)


def test_azimuth_coverage_sectors():
    cov = azimuth_coverage(np.array([[1.0, 0.01, 0.0], [-1.0, 0.01, 0.0], [np.nan, 0.0, 0.0]]), 90.0)
    assert cov.tolist() == [True, True, False, False]


def test_joiner_rejects_bad_arguments():
    with pytest.raises(CarlaAgentError, match="parts_per_sweep"):
        SweepJoiner(0)
    j = SweepJoiner(2)
    a, _, _ = halves([])
    with pytest.raises(CarlaAgentError, match="motion"):
        j.push(0, from_carla_buffer(a), motion=(math.nan, 0.0, 0.0))


# --- controls ---------------------------------------------------------------------------------
def test_control_sign_conventions_round_trip():
    vc = make_vehicle_control(throttle=0.4, steer=0.25, brake=0.0)  # CARLA: + steer = right
    c = control_from_carla(vc)
    assert (c.throttle, c.brake, c.steer) == pytest.approx((0.4, 0.0, -0.25))  # ours: + steer = left
    back = control_to_carla(c, vc)
    assert (back.throttle, back.steer, back.brake) == pytest.approx((0.4, 0.25, 0.0))


def test_control_from_carla_names_the_bad_field():
    bad = ca.VehicleControl(throttle=float("nan"))
    with pytest.raises(CarlaAgentError, match="throttle"):
        control_from_carla(bad)


def test_vehicle_frame_to_ego_frame():
    # CARLA vehicle frame: 10 m ahead and 2 m to the right of the centre; LiDAR 1.3 m ahead
    got = carla_vehicle_to_ego_xy(np.array([[10.0, 2.0]]), lidar_x_m=1.3)
    np.testing.assert_allclose(got, [[8.7, -2.0]])


# --- configuration and leaderboard protocol ------------------------------------------------------
def test_sensors_include_the_leaderboard_lidar():
    agent = SafetyShieldAgent.around(Inner())
    sensors = agent.sensors()
    lidar = next(s for s in sensors if s["type"] == "sensor.lidar.ray_cast")
    assert lidar == {
        "type": "sensor.lidar.ray_cast", "x": 0.0, "y": 0.0, "z": 2.5, "roll": 0.0, "pitch": 0.0, "yaw": 0.0,
        "channels": 64, "upper_fov": 10.0, "lower_fov": -30.0, "range": 85.0, "rotation_frequency": 10.0,
        "points_per_second": 600000, "id": "synsimplex_lidar",
    }
    assert {s["id"] for s in sensors} == {"rgb", "synsimplex_lidar", "synsimplex_speed", "synsimplex_imu"}
    assert agent.config.parts_per_sweep == 2


def test_sensors_reuse_an_inner_sensor_with_the_configured_id():
    class InnerWithLidar(Inner):
        def sensors(self):
            return [{"type": "sensor.lidar.ray_cast", "x": 0.0, "y": 0.0, "z": 2.5, "id": "lidar"},
                    {"type": "sensor.speedometer", "reading_frequency": 20, "id": "speed"}]

    agent = SafetyShieldAgent.around(InnerWithLidar(), {"lidar_id": "lidar", "speed_id": "speed"})
    types = [s["type"] for s in agent.sensors()]
    assert types.count("sensor.lidar.ray_cast") == 1 and types.count("sensor.speedometer") == 1


def test_config_errors_name_the_field(tmp_path):
    with pytest.raises(CarlaAgentError, match="architecture"):
        CarlaShieldConfig(architecture="ml")
    with pytest.raises(CarlaAgentError, match=r"unknown field\(s\) \['brake'\]"):
        CarlaShieldConfig.from_mapping({"brake": 1})
    with pytest.raises(CarlaAgentError, match="carla_fps"):
        CarlaShieldConfig(carla_fps=15.0)  # 1.5 ticks per turn: halves would not tile the sweep
    with pytest.raises(CarlaAgentError, match="inner_agent is empty"):
        SafetyShieldAgent().setup(None)
    p = tmp_path / "bad.yaml"
    p.write_text("architecture: [unclosed\n")
    with pytest.raises(CarlaAgentError, match="malformed"):
        CarlaShieldConfig.from_file(p)


def test_setup_from_a_leaderboard_style_config_file(tmp_path):
    (tmp_path / "my_agent.py").write_text(textwrap.dedent(
        """
        from synsimplex.integrations.carla_agent import make_vehicle_control

        def get_entry_point():
            return "MyAgent"

        class MyAgent:
            def __init__(self, *args, **kwargs):
                self.args = args
            def setup(self, path_to_conf_file):
                self.conf = path_to_conf_file
            def sensors(self):
                return []
            def run_step(self, input_data, timestamp):
                return make_vehicle_control(throttle=0.5)
        """
    ))
    conf = tmp_path / "shield.yaml"
    conf.write_text("inner_agent: my_agent.py\ninner_config: model_dir\narchitecture: ps\na_brake_mps2: 6.0\n")
    agent = SafetyShieldAgent("localhost", 2000, False)
    agent.setup(str(conf))
    assert type(agent.inner).__name__ == "MyAgent"
    assert agent.inner.args == ("localhost", 2000, False)
    assert agent.inner.conf == str(tmp_path / "model_dir")
    assert agent.safety_config.architecture == "ps" and agent.safety_config.a_brake_mps2 == 6.0
    assert ca.get_entry_point() == "SafetyShieldAgent"


def test_global_plan_is_forwarded():
    inner = Inner()
    agent = SafetyShieldAgent.around(inner)
    agent.set_global_plan([1], [2])
    assert inner.plan_set == ([1], [2])


# --- the safety response -----------------------------------------------------------------------
def test_no_frame_yet_brakes_then_a_far_obstacle_lets_the_inner_control_pass():
    inner = Inner(throttle=0.6, steer=0.1)
    agent = SafetyShieldAgent.around(inner, {"architecture": "ps"})
    a, b, _ = halves([car(60.0)])
    first = agent.run_step({"synsimplex_lidar": (0, a), "synsimplex_speed": (0, {"speed": 15.0})}, 0.0)
    assert (first.throttle, first.brake) == (0.0, 1.0)  # half a turn only: fail-safe
    assert agent.last_record.joined == "waiting"
    out = agent.run_step({"synsimplex_lidar": (1, b), "synsimplex_speed": (1, {"speed": 15.0})}, 0.05)
    assert (out.throttle, out.steer, out.brake) == pytest.approx((0.6, 0.1, 0.0))
    assert agent.last_record.level == "none" and not agent.last_record.modified
    assert agent.last_record.n_points > 30000 and inner.calls == 2


def test_in_lane_obstacle_within_the_braking_zone_gives_full_brake():
    # v = 15 m/s: D_b = 15·0.11 + 15²/14 ≈ 17.7 m; the car's face at 17.75 m is critical
    agent = SafetyShieldAgent.around(Inner(throttle=0.6, steer=0.1), {"architecture": "ps"})
    out = drive(agent, [(20.0, 0.0)], speed=15.0)
    assert (out.throttle, out.brake) == (0.0, 1.0)
    rec = agent.last_record
    assert rec.level == "brake" and rec.modified and any(crit for _, _, crit in rec.obstacles)
    # tracked with the dead-reckoned motion: the face is 3 ticks · 0.75 m closer than at tick 0
    assert min(d for d, _, _ in rec.obstacles) == pytest.approx(17.75 - 3 * 0.75, abs=0.05)
    assert not out.reverse


def test_same_obstacle_is_not_critical_at_low_speed():
    agent = SafetyShieldAgent.around(Inner(throttle=0.6, steer=0.1), {"architecture": "ps"})
    out = drive(agent, [(20.0, 0.0)], speed=5.0)
    assert (out.throttle, out.brake) == pytest.approx((0.6, 0.0))


def test_m2s_adjacent_lane_obstacle_is_throttle_release_ps_brakes():
    boxes = [(19.0, 3.5)]  # parked in the lane to the left, within the braking zone
    m2s = SafetyShieldAgent.around(WithLanes(throttle=0.6, steer=0.1, brake=0.2, lanes=lanes_3()), {"architecture": "ss-m2s"})
    out = drive(m2s, boxes, speed=15.0)
    assert m2s.last_record.level == "throttle_release"
    assert (out.throttle, out.steer, out.brake) == pytest.approx((0.0, 0.1, 0.2))  # inner brake and steer kept
    ps = SafetyShieldAgent.around(WithLanes(throttle=0.6, steer=0.1, brake=0.2, lanes=lanes_3()), {"architecture": "ps"})
    out_ps = drive(ps, boxes, speed=15.0)
    assert ps.last_record.level == "brake" and (out_ps.throttle, out_ps.brake) == (0.0, 1.0)


def test_m2s_without_lanes_falls_back_to_perception_simplex():
    agent = SafetyShieldAgent.around(WithLanes(lanes=None), {"architecture": "ss-m2s"})
    out = drive(agent, [(19.0, 3.5)], speed=15.0)
    assert agent.last_record.level == "brake" and out.brake == 1.0


def test_s2m_accepts_a_plan_that_keeps_out_of_the_obstacle():
    class Planner(Inner):
        def safety_plan(self):
            return self.plan

    # at 15 m/s the car ahead in the ego lane becomes critical (face 19.5 m away at the last
    # tick); a plan swerving to the left lane keeps its own sweep clear, but the emergency brake
    # (wheel straight) from the next tick's pose would stop in the car: Ver refuses it and the
    # layer brakes (docs/safety.md "Ver(x, plan)"); with Ver blind to the fallback's path (the
    # mutant) the swerve passes and the inner control is applied; a plan straight at it fails Ver
    # either way and Algorithm 1 falls back to the brake
    swerve = Plan(target_speed_mps=15.0, target_lane=0,
                  path=((0.0, 0.0), (6.0, 1.0), (12.0, 3.5), (80.0, 3.5)), horizon_s=3.0)
    strict = SafetyShieldAgent.around(Planner(throttle=0.3, steer=-0.1, plan=swerve), {"architecture": "ss-s2m"})
    out = drive(strict, [(24.0, 0.0)], speed=15.0)
    assert strict.last_record.branch == "fallback" and (out.throttle, out.brake) == (0.0, 1.0)
    ok = SafetyShieldAgent.around(Planner(throttle=0.3, steer=-0.1, plan=swerve),
                                  {"architecture": "ss-s2m", "safety": {"ver_checks_fallback_path": False}})
    out = drive(ok, [(24.0, 0.0)], speed=15.0)
    assert any(crit for _, _, crit in ok.last_record.obstacles)
    assert ok.last_record.branch == "accepted" and out.brake == 0.0 and out.throttle == pytest.approx(0.3)
    straight = Plan(target_speed_mps=15.0, target_lane=1, path=((0.0, 0.0), (80.0, 0.0)), horizon_s=3.0)
    bad = SafetyShieldAgent.around(Planner(throttle=0.3, plan=straight), {"architecture": "ss-s2m"})
    out_bad = drive(bad, [(24.0, 0.0)], speed=15.0)
    assert bad.last_record.branch == "fallback" and (out_bad.throttle, out_bad.brake) == (0.0, 1.0)


def test_inner_agent_failure_brakes():
    agent = SafetyShieldAgent.around(Inner(fail=True), {"architecture": "ps"})
    out = drive(agent, [(60.0, 0.0)], speed=10.0)
    assert (out.throttle, out.brake) == (0.0, 1.0)
    assert "model crashed" in agent.last_record.reason


def test_missing_speed_brakes():
    agent = SafetyShieldAgent.around(Inner(), {"architecture": "ps"})
    a, b, _ = halves([car(60.0)])
    agent.run_step({"synsimplex_lidar": (0, a)}, 0.0)
    out = agent.run_step({"synsimplex_lidar": (1, b)}, 0.05)
    assert out.brake == 1.0 and "no valid speed" in agent.last_record.reason


def test_lidar_silence_past_the_deadline_brakes():
    agent = SafetyShieldAgent.around(Inner(), {"architecture": "ps"})
    drive(agent, [(60.0, 0.0)], speed=10.0, ticks=2)
    assert agent.last_record.level == "none"
    out = agent.run_step({"synsimplex_speed": (2, {"speed": 10.0})}, 0.10)
    assert out.brake == 0.0  # within the deadline (2 periods + 0.05 s) the last frame still counts
    out = agent.run_step({"synsimplex_speed": (9, {"speed": 10.0})}, 0.40)
    assert out.brake == 1.0 and agent.last_record.fault == "lidar deadline"


def test_malformed_lidar_buffer_is_refused_not_guessed():
    agent = SafetyShieldAgent.around(Inner(), {"architecture": "ps"})
    out = agent.run_step({"synsimplex_lidar": (0, np.zeros(10, dtype=np.float32)),
                          "synsimplex_speed": (0, {"speed": 1.0})}, 0.0)
    assert out.brake == 1.0 and agent.last_record.joined.startswith("error:")


def test_not_set_up_is_an_error():
    with pytest.raises(CarlaAgentError, match="not set up"):
        SafetyShieldAgent().run_step({}, 0.0)


# --- with the carla client package ---------------------------------------------------------------
def test_with_carla_value_types():
    carla = pytest.importorskip("carla", reason="the carla client package (extra 'carla') is not installed")
    agent = SafetyShieldAgent.around(Inner(throttle=0.6), {"architecture": "ps"})
    out = drive(agent, [(20.0, 0.0)], speed=15.0)
    assert isinstance(out, carla.VehicleControl)
    assert (out.throttle, out.brake) == (0.0, 1.0)
    vc = carla.VehicleControl(throttle=0.3, steer=-0.2, brake=0.1, hand_brake=False, reverse=False)
    c = control_from_carla(vc)
    assert (c.throttle, c.brake, c.steer) == pytest.approx((0.3, 0.1, 0.2))
    tf = agent.config.lidar_transform()
    assert isinstance(tf, carla.Transform) and tf.location.z == pytest.approx(2.5)
    # a point 10 m ahead / 2 m right of the hero, as carla.Location, lands 2 m to the *right* (−y)
    pts = ca.points_from_carla([carla.Location(x=10.0, y=2.0, z=0.0)])
    np.testing.assert_allclose(carla_vehicle_to_ego_xy(pts), [[10.0, -2.0]])


def test_the_entry_point_file_loads_by_path_as_the_leaderboard_does():
    # the leaderboard imports the --agent file by its path and asks get_entry_point(); the module
    # must stay a plain file that re-exports the agent from synsimplex.integrations.carla_shield
    import importlib.util

    path = Path(ca.__file__)
    assert path.name == "carla_agent.py"
    spec = importlib.util.spec_from_file_location("leaderboard_loaded_agent", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    cls = getattr(module, module.get_entry_point())
    assert cls is ca.SafetyShieldAgent


def test_synchronous_mode_decides_the_stale_frame_check():
    """The leaderboard's synchronous CARLA waits for the agent: the detector's wall time does not
    age a frame (no clock, deterministic); in asynchronous mode it does (the stale-frame check)."""
    import time

    assert SafetyShieldAgent.around(Inner()).safety.clock is None
    assert SafetyShieldAgent.around(Inner(), {"synchronous": False}).safety.clock is time.perf_counter
    with pytest.raises(CarlaAgentError, match="synchronous must be a bool"):
        CarlaShieldConfig(synchronous=1)
