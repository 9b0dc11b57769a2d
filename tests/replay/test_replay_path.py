"""The planned path in replay (issue 22): a pole 11.6 m straight ahead at 15 m/s; the ML layer's
path turns left. The straight-line judgement brakes, the planned path does not, a path that runs
into the pole still brakes; unchanged where no path is logged; bad paths exit 2."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from synsimplex.cli import main
from synsimplex.lidar.raycast import Box, simulate
from synsimplex.lidar.sensors import get_sensor
from synsimplex.replay.jsonl import JsonlLog
from synsimplex.replay.runner import ReplayConfig, ReplayRunner, plan_path_xy
from synsimplex.replay.log import path_from_xy

POLE_X_M = 11.6  # from the sensor, as on the held-out sweep
SENSOR_XYZ = [1.2, 0.0, 1.73]  # the LiDAR 1.2 m ahead of the ego origin


def arc(radius_m: float, length_m: float, speed_mps: float, n: int = 40) -> list[dict]:
    """Poses of the ego origin along a left arc (radius m; inf = straight), at constant speed."""
    out = []
    for i in range(n):
        s = length_m * i / (n - 1)
        if math.isinf(radius_m):
            x, y, yaw = s, 0.0, 0.0
        else:
            yaw = s / radius_m
            x, y = radius_m * math.sin(yaw), radius_m * (1.0 - math.cos(yaw))
        out.append({"t": s / speed_mps, "xy": [x, y], "yaw": yaw})
    return out


@pytest.fixture(scope="module")
def pole_log(tmp_path_factory) -> callable:
    root = tmp_path_factory.mktemp("pole")
    spec = get_sensor("hdl64", mount_height_m=SENSOR_XYZ[2])
    cloud = simulate(spec, [Box((POLE_X_M + 0.15, 0.0, -SENSOR_XYZ[2] + 1.0), (0.3, 0.3, 2.0), 0.0)])
    np.save(root / "pole.npy", cloud.xyz.astype(np.float32))

    def make(path: list[dict] | None, name: str) -> Path:
        header = {"sensor": "hdl64", "sensor_to_ego": {"xyz": SENSOR_XYZ, "yaw_deg": 0.0},
                  "vehicle": {"width_m": 1.8, "front_m": SENSOR_XYZ[0] + 2.4}}
        ml = {"obstacles": []}
        if path is not None:
            ml["path"] = path
        frame = {"t": 0.0, "points": "pole.npy", "ego": {"speed_mps": 15.0}, "ml": ml}
        p = root / name
        p.write_text(json.dumps(header) + "\n" + json.dumps(frame) + "\n")
        return p

    return make


def _decide(log: Path, arch: str = "ss", speed_mps: float | None = None) -> tuple[str, str]:
    reader = JsonlLog(log)
    runner = ReplayRunner(reader.header, ReplayConfig(architecture=arch, speed_override_mps=speed_mps))
    (result,) = [runner.step(f) for f in reader]
    return result.decision, result.reason


def test_straight_judgement_brakes_for_the_pole(pole_log):
    decision, reason = _decide(pole_log(None, "straight.jsonl"))
    assert decision == "brake", reason


def test_turning_path_does_not_brake(pole_log):
    # at 6 m/s (what-if speed) the pole is in the S2M look-ahead only: the straight judgement
    # releases the throttle, the planned turn round it is verified
    decision, reason = _decide(pole_log(arc(12.0, 40.0, 15.0), "turn.jsonl"), speed_mps=6.0)
    assert decision == "none", reason
    assert "S2M accepted" in reason
    assert _decide(pole_log(None, "straight6.jsonl"), speed_mps=6.0)[0] == "throttle_release"


def test_a_turn_round_a_pole_inside_the_straight_stop_brakes(pole_log):
    """At 15 m/s the pole (11.6 m) is inside the brake's own stop: a_safe brakes with the wheel
    straight, so accepting the turn would leave a straight brake into the pole one tick on; Ver
    refuses it (docs/safety.md "Ver(x, plan)") and the layer brakes."""
    decision, reason = _decide(pole_log(arc(12.0, 40.0, 15.0), "turn15.jsonl"))
    assert decision == "brake", reason


def test_a_path_into_the_pole_still_brakes(pole_log):
    # logged straight, and a wide left arc whose swept body still meets the pole
    for path, name in ((arc(math.inf, 40.0, 15.0), "logged-straight.jsonl"), (arc(300.0, 40.0, 15.0), "wide.jsonl")):
        decision, reason = _decide(pole_log(path, name))
        assert decision == "brake", (name, reason)


def test_ps_takes_no_plan(pole_log):
    """Perception Simplex has no plan input: the whole view is zone 1, the path changes nothing."""
    assert _decide(pole_log(arc(12.0, 40.0, 15.0), "turn-ps.jsonl"), "ps")[0] == "brake"


def test_path_of_the_sensor_turns_with_the_ego():
    path = path_from_xy(np.array([0.0, 1.0]), np.array([[0.0, 0.0], [1.0, 1.0]]), np.array([0.0, math.pi / 2]))
    xy = plan_path_xy(path, np.array([1.2, 0.0]))
    assert np.allclose(xy, [[0.0, 0.0], [1.0 + 0.0 - 1.2, 1.0 + 1.2]])  # the sensor swung to +y


@pytest.mark.parametrize("bad, field", [
    ([{"t": 0.0, "xy": [0, 0]}], "ml.path"),
    ([{"t": 0.0, "xy": [0, 0]}, {"t": -1.0, "xy": [1, 0]}], "ml.path[1].t"),
    ([{"t": 0.0, "xy": [0, 0]}, {"t": 1.0, "xy": [1]}], "ml.path[1].xy"),
    ([{"t": 0.0, "xy": [0, 0], "yaw": 0.0}, {"t": 1.0, "xy": [1, 0]}], "yaw"),
    ([{"t": 0.0, "xy": [0, 0], "speed": 1}, {"t": 1.0, "xy": [1, 0]}], "ml.path[0]"),
])
def test_bad_paths_exit_2_naming_the_field(pole_log, capsys, bad, field):
    log = pole_log(bad, "bad.jsonl")
    assert main(["replay", str(log), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "line 2" in err and field in err


def _pole_mcap(path: Path, root: Path, trajectory: list[dict] | None) -> Path:
    """The pole sweep as an MCAP (ROS 2 profile): PointCloud2, Odometry with the ego at
    (100, 50) heading +y in the map, and Autoware's Trajectory in the map frame."""
    from synsimplex.lidar.io import read_points
    from synsimplex.replay.log import path_from_xy
    from synsimplex.ros2 import convert
    from synsimplex.ros2.cloud import cloud_message
    from synsimplex.ros2.record import McapRecorder

    ego = (100.0, 50.0, math.pi / 2)
    c, s = math.cos(ego[2]), math.sin(ego[2])
    rec = McapRecorder(path)
    ns = 1_700_000_000 * 10**9
    odom = convert.odometry_msg(ns, 15.0)
    odom.pose.pose = convert.pose_msg(ego[0], ego[1], 0.0, ego[2])
    rec.write("/odom", "nav_msgs/msg/Odometry", odom, ns)
    if trajectory is not None:
        xy = np.array([[ego[0] + c * p["xy"][0] - s * p["xy"][1], ego[1] + s * p["xy"][0] + c * p["xy"][1]] for p in trajectory])
        plan = path_from_xy(np.array([p["t"] for p in trajectory]), xy, np.array([p["yaw"] + ego[2] for p in trajectory]))
        rec.write("/planning/scenario_planning/trajectory", "autoware_planning_msgs/msg/Trajectory",
                  convert.trajectory_msg(ns, plan, 15.0, "map"), ns)
    rec.write("/points", "sensor_msgs/msg/PointCloud2", cloud_message(read_points(root / "pole.npy"), ns // 10**9, 0), ns)
    rec.close()
    return path


# at 6 m/s (what-if speed): the pole is in the S2M look-ahead, beyond the brake's own stop
@pytest.mark.parametrize("trajectory, expected", [(None, "throttle_release"), ("turn", "none"), ("wide", "throttle_release")])
def test_mcap_trajectory_in_the_map_frame(pole_log, trajectory, expected):
    from synsimplex.replay.mcap_log import McapLog

    root = pole_log(None, "x.jsonl").parent
    path = {None: None, "turn": arc(12.0, 40.0, 15.0), "wide": arc(300.0, 40.0, 15.0)}[trajectory]
    log = _pole_mcap(root / f"pole-{trajectory}.mcap", root, path)
    header = JsonlLog(pole_log(None, "h.jsonl")).header
    reader = McapLog(log, header)
    (frame,) = list(reader)
    assert (frame.path is None) == (trajectory is None)
    if path is not None:  # back in the ego frame: the logged poses
        assert np.allclose(frame.path.poses[:, :2], [p["xy"] for p in path], atol=1e-9)
    runner = ReplayRunner(header, ReplayConfig(architecture="ss", speed_override_mps=6.0))
    assert runner.step(frame).decision == expected
