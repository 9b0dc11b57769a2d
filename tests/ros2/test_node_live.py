"""`synsimplex node` and `synsimplex play` as two processes on real DDS (loopback, one domain per
test): the node's decisions equal `synsimplex replay` on the same log, frame for frame (JSONL and
MCAP input); a LiDAR publisher killed mid-run → the fail-safe command with the diagnostic naming
the input; SIGTERM → a last brake, exit 0. Asserts on message content and order, never on
wall-clock timing (every wait bounded, generously)."""

from __future__ import annotations

import json
import math
import shutil
import signal
from pathlib import Path

import numpy as np
import pytest

from synsimplex.replay.runner import ReplayConfig, ReplayRunner
from tests.ros2.live import NUSCENES_ARGS, Listener, kill, params_file, start, wait_for_text

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parents[2]
EXAMPLE = REPO / "examples" / "replay" / "nuscenes-demo.jsonl"
LOADED = dict(qos__points_reliable=True, max_age__points_s=120.0, sync__wait_s=10.0, timeout__points_s=30.0,
              timeout__odom_s=30.0, timeout__objects_s=30.0, timeout__control_in_s=30.0)


def _key(d: dict) -> tuple:
    crit = tuple((c["distance"], c["zone"], c["covered"], c["id"]) for c in d["critical"])
    return (round(d["t"], 6), d["decision"], d["fault"], d["reason"], d["obstacles"], crit)


def _replay(reader) -> list[dict]:
    runner = ReplayRunner(reader.header, ReplayConfig())
    return [runner.step(f).to_dict() for f in reader]


def _run_node_and_play(tmp_path: Path, log: Path, play_args: list[str], n_frames: int) -> tuple[list[dict], Listener, int]:
    params = params_file(tmp_path / "node.param.yaml", **LOADED)
    node = player = None
    listener = Listener()
    try:
        node = start(["node", *NUSCENES_ARGS, "--params", str(params)], tmp_path / "node.log")
        wait_for_text(tmp_path / "node.log", "node ready", node, 300)
        player = start(["play", str(log), "--wait", "120", *play_args], tmp_path / "play.log")
        assert player.wait(timeout=300) == 0, (tmp_path / "play.log").read_text()
        listener.wait(lambda: len(listener.records("frame")) >= n_frames, 300, f"{n_frames} frame decisions")
        node.send_signal(signal.SIGTERM)
        code = node.wait(timeout=60)
        listener.wait(lambda: listener.records("shutdown"), 30, "the shutdown record")
        return listener.records("frame"), listener, code
    finally:
        kill(player, node)
        listener.close()


def test_node_decisions_equal_replay_jsonl(tmp_path, dds_env):
    from synsimplex.replay.jsonl import JsonlLog

    expected = _replay(JsonlLog(EXAMPLE))
    got, listener, code = _run_node_and_play(tmp_path, EXAMPLE, [], len(expected))
    assert [_key(d) for d in got] == [_key(d) for d in expected]
    assert {d["decision"] for d in got} == {"none", "brake"}  # both kinds of decision, compared
    assert code == 0
    # the last command before the node left the bus is the guaranteed-deceleration brake
    last = [m for k, m in listener.events if k == "control"][-1]
    assert last.longitudinal.velocity == 0.0 and last.longitudinal.acceleration == pytest.approx(-7.0)


def _nuscenes_mcap(path: Path, shared: Path) -> Path:
    """3 sweeps at 20 Hz with Odometry and the ML JSON (annotations + a lane), ROS 2 profile."""
    from synsimplex.lidar.io import read_points
    from synsimplex.ros2 import convert
    from synsimplex.ros2.cloud import cloud_message
    from synsimplex.ros2.record import McapRecorder

    first = json.loads(EXAMPLE.read_text().splitlines()[1])
    ml = {"obstacles": first["ml"]["obstacles"], "lanes": first["ml"]["lanes"]}
    cloud = read_points(shared / "nuscenes-demo" / "LIDAR_TOP.pcd.bin")
    rec = McapRecorder(path)
    base = 1_700_000_000 * 10**9
    for i, speed in enumerate((4.0, 8.0, 12.0)):
        ns = base + i * 50_000_000
        rec.write("/odom", "nav_msgs/msg/Odometry", convert.odometry_msg(ns, speed), ns)
        rec.write("/synsimplex/ml", "std_msgs/msg/String", convert.string_msg(json.dumps(ml)), ns)
        rec.write("/points", "sensor_msgs/msg/PointCloud2", cloud_message(cloud, ns // 10**9, ns % 10**9), ns)
    rec.close()
    return path


def test_node_decisions_equal_replay_mcap(tmp_path, dds_env, shared_data):
    from synsimplex.commands.node import header_from_args
    from synsimplex.replay.mcap_log import McapLog
    from synsimplex.cli import build_parser

    log = _nuscenes_mcap(tmp_path / "drive.mcap", shared_data)
    args = build_parser().parse_args(["node", *NUSCENES_ARGS])
    expected = _replay(McapLog(log, header_from_args(args)))
    got, _listener, code = _run_node_and_play(tmp_path, log, NUSCENES_ARGS, len(expected))
    assert [_key(d) for d in got] == [_key(d) for d in expected]
    assert code == 0


def _long_log(tmp_path: Path, shared: Path, n: int) -> Path:
    """``n`` sweeps at 10 Hz, 5 m/s, a lane and no ML boxes (a fast frame)."""
    shutil.copy(shared / "nuscenes-demo" / "LIDAR_TOP.pcd.bin", tmp_path / "LIDAR_TOP.pcd.bin")
    head = json.loads(EXAMPLE.read_text().splitlines()[0])
    lanes = json.loads(EXAMPLE.read_text().splitlines()[1])["ml"]["lanes"]
    frames = [{"t": 0.1 * i, "points": "LIDAR_TOP.pcd.bin", "format": "nuscenes", "ego": {"speed_mps": 5.0},
               "ml": {"lanes": lanes}} for i in range(n)]
    path = tmp_path / "long.jsonl"
    path.write_text("\n".join(json.dumps(d) for d in [head, *frames]) + "\n")
    return path


def test_killed_lidar_publisher_fails_safe_naming_the_input(tmp_path, dds_env, shared_data):
    log = _long_log(tmp_path, shared_data, 600)  # 60 s of drive: the LiDAR player is killed long before its end
    params = params_file(tmp_path / "node.param.yaml", qos__points_reliable=True, max_age__points_s=120.0,
                         timeout__points_s=1.0, timeout__odom_s=30.0, timeout__objects_s=30.0,
                         timeout__control_in_s=30.0, sync__wait_s=10.0)
    node = lidar = rest = None
    listener = Listener()
    try:
        node = start(["node", *NUSCENES_ARGS, "--params", str(params)], tmp_path / "node.log")
        wait_for_text(tmp_path / "node.log", "node ready", node, 300)
        rest = start(["play", str(log), "--wait", "120", "--only", "odom,objects,ml,control_in"], tmp_path / "rest.log")
        lidar = start(["play", str(log), "--wait", "120", "--only", "points"], tmp_path / "lidar.log")
        listener.wait(lambda: len(listener.records("frame")) >= 3, 300, "3 frame decisions")
        lidar.kill()
        lidar.wait(timeout=30)
        n_frames = len(listener.records("frame"))
        def failed_safe_after_frames() -> bool:
            # the fail-safe record, a command after it and the LiDAR's ERROR diagnostics: each arrives on
            # its own topic, so wait for all three (waiting for the record alone raced the command: seen
            # once, 2026-12-25, in a suite on an empty numba cache — 'after' was empty)
            seen = list(listener.events)
            decisions = [k for k, (kind, d) in enumerate(seen) if kind == "decision"]
            last = max(k for k in decisions if seen[k][1]["source"] == "frame")
            fail = next((k for k in decisions if k > last and seen[k][1]["fault"] == "points timeout"), None)
            diag = any(st.name == "synsimplex: input points" and st.level == 2
                       for arr in list(listener.diagnostics) for st in arr.status)
            return fail is not None and diag and any(kind == "control" for kind, _ in seen[fail + 1:])

        listener.wait(failed_safe_after_frames, 120,
                      "the LiDAR timeout fail-safe after the last frame, a command after it and its diagnostics")
        events = list(listener.events)
    finally:
        kill(lidar, rest, node)
        listener.close()
    recs = [d for k, d in events if k == "decision"]
    i_last = max(i for i, d in enumerate(recs) if d["source"] == "frame")
    assert len([d for d in recs[:i_last + 1] if d["source"] == "frame"]) >= n_frames >= 3
    # after the last frame the next record is the fail-safe for the silent LiDAR, naming it
    fail = recs[i_last + 1]
    assert (fail["source"], fail["fault"], fail["decision"]) == ("watchdog", "points timeout", "brake"), fail
    assert "/sensing/lidar/concatenated/pointcloud" in fail["reason"] and "points silent" in fail["reason"]
    assert "odom" not in fail["reason"]  # the other inputs were alive: only the LiDAR is named
    # every command after the fail-safe record is the guaranteed-deceleration brake
    k_fail = next(k for k, (kind, d) in enumerate(events) if kind == "decision" and d is fail)
    after = [m for kind, m in events[k_fail:] if kind == "control"]
    assert after and all(m.longitudinal.velocity == 0.0 and m.longitudinal.acceleration == pytest.approx(-7.0) for m in after)
    # the diagnostics say which input: the LiDAR's status is ERROR, naming its topic
    lidar_diag = [s for arr in listener.diagnostics for s in arr.status if s.name == "synsimplex: input points" and s.level == 2]
    assert lidar_diag and "/sensing/lidar/concatenated/pointcloud" in lidar_diag[-1].message


def test_node_follows_the_planned_path_like_replay(tmp_path, dds_env):
    """`--arch ss`, the pole 11.6 m ahead at 6 m/s (in the S2M look-ahead, beyond the brake's own stop:
    at 15 m/s a turn round it is refused, a_safe straightening the wheel): the planned path reaches the
    node as an Autoware Trajectory (published by play from the log's ml.path); turning frames → none,
    the frame without a path (straight judgement) → throttle release, as replay says."""
    from synsimplex.lidar.raycast import Box, simulate
    from synsimplex.lidar.sensors import get_sensor
    from synsimplex.replay.jsonl import JsonlLog
    from tests.replay.test_replay_path import POLE_X_M, SENSOR_XYZ, arc

    spec = get_sensor("hdl64", mount_height_m=SENSOR_XYZ[2])
    cloud = simulate(spec, [Box((POLE_X_M + 0.15, 0.0, -SENSOR_XYZ[2] + 1.0), (0.3, 0.3, 2.0), 0.0)])
    np.save(tmp_path / "pole.npy", cloud.xyz.astype(np.float32))
    header = {"sensor": "hdl64", "sensor_to_ego": {"xyz": SENSOR_XYZ, "yaw_deg": 0.0},
              "vehicle": {"width_m": 1.8, "front_m": SENSOR_XYZ[0] + 2.4}}
    turn = arc(12.0, 40.0, 15.0)
    frames = [{"t": 0.5 * i, "points": "pole.npy", "ego": {"speed_mps": 6.0},
               "ml": {"obstacles": [], **({"path": turn} if i < 2 else {})}} for i in range(3)]
    log = tmp_path / "pole.jsonl"
    log.write_text("\n".join(json.dumps(d) for d in [header, *frames]) + "\n")
    reader = JsonlLog(log)
    runner = ReplayRunner(reader.header, ReplayConfig(architecture="ss"))
    expected = [runner.step(f).to_dict() for f in reader]
    assert [d["decision"] for d in expected] == ["none", "none", "throttle_release"]

    params = params_file(tmp_path / "node.param.yaml", **LOADED)
    node_args = ["node", "--arch", "ss", "--sensor", "hdl64", "--sensor-to-ego", *map(str, SENSOR_XYZ), "0",
                 "--vehicle-width", "1.8", "--vehicle-front", str(SENSOR_XYZ[0] + 2.4), "--params", str(params)]
    node = player = None
    listener = Listener()
    try:
        node = start(node_args, tmp_path / "node.log")
        wait_for_text(tmp_path / "node.log", "node ready", node, 300)
        player = start(["play", str(log), "--wait", "120"], tmp_path / "play.log")
        assert player.wait(timeout=300) == 0, (tmp_path / "play.log").read_text()
        listener.wait(lambda: len(listener.records("frame")) >= 3, 300, "3 frame decisions")
        got = listener.records("frame")
    finally:
        kill(player, node)
        listener.close()
    assert [_key(d) for d in got] == [_key(d) for d in expected]
