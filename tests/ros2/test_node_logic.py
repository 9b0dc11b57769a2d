"""The node's checks under an injected clock (no DDS, deterministic): a silent LiDAR → the
fail-safe command within the frame deadline + one control period; a stamp going backwards, a
frame with no odometry near its stamp, a stale frame → the fail-safe naming the input; the
command mapping; the parameter file's errors exit 2 naming the key."""

from __future__ import annotations

import json
import math
import threading
import time

import numpy as np
import pytest

from synsimplex.cli import main
from synsimplex.lidar.raycast import Box, simulate
from synsimplex.lidar.sensors import get_sensor
from synsimplex.mission.types import EMERGENCY_BRAKE, Control
from synsimplex.replay.log import ReplayHeader, SensorToEgo, Vehicle
from synsimplex.ros2 import convert
from synsimplex.ros2.cloud import PointCloud2, cloud_message
from synsimplex.ros2.node import SafetyNode
from synsimplex.ros2.params import ParamsError, load_params
from tests.ros2.fakebus import FakeBus

A_BRAKE = 7.0


class Clock:
    def __init__(self, t: float = 1000.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


@pytest.fixture(scope="module")
def sweep():
    spec = get_sensor("hdl64")
    return spec, simulate(spec, [Box((30.0, 0.0, -spec.mount_height_m + 0.8), (1.0, 1.0, 1.6), 0.0)])


def _node(sweep, **overrides):
    spec, _cloud = sweep
    clock = Clock()
    bus = FakeBus(clock)
    header = ReplayHeader(spec=spec, sensor_to_ego=SensorToEgo(), vehicle=Vehicle())
    node = SafetyNode(header, "ps", load_params(None, overrides), bus, clock=clock, log=lambda _m: None)
    return node, bus, clock


def _feed(node, bus, clock, sweep, *, cloud=True, odom=True, stamp_s=None):
    """One frame's messages stamped ``stamp_s`` (default: now)."""
    ns = int(round((clock.t if stamp_s is None else stamp_s) * 1e9))
    p = node.params
    if odom:
        bus.readers[p.topic("odom")].queue.append(convert.odometry_msg(ns, 5.0))
    bus.readers[p.topic("objects")].queue.append(convert.predicted_objects_msg(ns, ()))
    bus.readers[p.topic("control_in")].queue.append(convert.keep_driving_msg(ns, 5.0))
    if cloud:
        msg = cloud_message(sweep[1], ns // 10**9, ns % 10**9)
        bus.readers[p.topic("points")].queue.append(PointCloud2.deserialize(msg.serialize()))


def _records(bus, node):
    return [json.loads(m.data) for _t, m in bus.writers[node.params.topic("decision")].sent]


def _brakes(bus, node):
    return [(t, m) for t, m in bus.writers[node.params.topic("control_out")].sent
            if m.longitudinal.velocity == 0.0 and m.longitudinal.acceleration == pytest.approx(-A_BRAKE)]


def test_silent_lidar_fails_safe_within_deadline_plus_one_period(sweep):
    node, bus, clock = _node(sweep)
    period, deadline = node.period_s, node.frame_deadline_s
    for _ in range(3):  # three good frames at 10 Hz
        _feed(node, bus, clock, sweep)
        node.spin_once()
        clock.t += 0.1
    frames = [r for r in _records(bus, node) if r["source"] == "frame"]
    assert [r["decision"] for r in frames] == ["none"] * 3
    last_cloud = node.monitor.inputs["points"].last_arrival_s
    n_before = len(_brakes(bus, node))
    while clock.t < last_cloud + 5 * deadline:  # the LiDAR is silent, everything else keeps coming
        if round(clock.t * 1000) % 50 == 0:
            _feed(node, bus, clock, sweep, cloud=False)
        node.spin_once()
        clock.t = round(clock.t + 0.01, 6)
    brakes = _brakes(bus, node)[n_before:]
    assert brakes, "no fail-safe command for a silent LiDAR"
    first = brakes[0][0]
    assert deadline < first - last_cloud <= deadline + period + 0.01
    fail = [r for r in _records(bus, node) if r["source"] == "watchdog"][-1]
    assert fail["fault"] == "points timeout" and node.params.topic("points") in fail["reason"]


def test_stamp_going_backwards_fails_safe(sweep):
    node, bus, clock = _node(sweep)
    _feed(node, bus, clock, sweep)
    node.spin_once()
    clock.t += 0.1
    _feed(node, bus, clock, sweep, stamp_s=clock.t - 0.5)  # older than the last frame
    node.spin_once()
    rec = _records(bus, node)[-1]
    assert (rec["decision"], rec["fault"]) == ("brake", "points stamp")
    assert "went backwards" in rec["reason"] and node.params.topic("points") in rec["reason"]


def test_frame_without_odometry_fails_safe_naming_it(sweep):
    node, bus, clock = _node(sweep, **{"sync.wait_s": 0.01})
    _feed(node, bus, clock, sweep, odom=False)
    node.spin_once()
    clock.t += 0.05
    node.spin_once()
    rec = [r for r in _records(bus, node) if r["source"] == "frame"][-1]
    assert (rec["decision"], rec["fault"]) == ("brake", "odom missing")
    assert node.params.topic("odom") in rec["reason"]


def test_stale_frame_fails_safe(sweep):
    node, bus, clock = _node(sweep)
    _feed(node, bus, clock, sweep, stamp_s=clock.t - 1.0)  # 1 s old on arrival
    node.spin_once()
    rec = _records(bus, node)[-1]
    assert (rec["decision"], rec["fault"]) == ("brake", "points stale")


def test_shutdown_sends_a_last_brake_and_leaves(sweep):
    node, bus, clock = _node(sweep)
    node.shutdown()
    assert _brakes(bus, node) and bus.closed
    assert _records(bus, node)[-1]["source"] == "shutdown"


def test_command_mapping():
    ns = 5 * 10**9
    brake = convert.layer_to_control(EMERGENCY_BRAKE, 10.0, 8.0, ns, 3.0, A_BRAKE, 0.6)
    assert (brake.longitudinal.velocity, brake.longitudinal.acceleration) == (0.0, -A_BRAKE)
    release = convert.layer_to_control(Control(throttle=0.0, brake=0.0, steer=0.5), 10.0, 8.0, ns, 3.0, A_BRAKE, 0.6)
    assert (release.longitudinal.velocity, release.longitudinal.acceleration) == (8.0, 0.0)
    assert release.lateral.steering_tire_angle == pytest.approx(0.3)
    back = convert.control_to_layer(brake, 3.0, A_BRAKE, 0.6)
    assert (back.throttle, back.brake) == (0.0, 1.0)
    drive = convert.control_to_layer(convert.keep_driving_msg(ns, 5.0), 3.0, A_BRAKE, 0.6)
    assert drive.throttle > 0 and drive.brake == 0.0


def test_map_frame_trajectory_is_moved_into_the_ego_frame():
    from synsimplex.replay.log import path_from_xy

    ego = (100.0, 50.0, math.pi / 2)  # the ego in the map, heading +y
    xy = np.array([[100.0, 50.0], [100.0, 60.0]])  # 10 m ahead of it, in map coordinates
    msg = convert.trajectory_msg(0, path_from_xy(np.array([0.0, 1.0]), xy, np.array([math.pi / 2] * 2)), 5.0, "map")
    path = convert.trajectory_path(msg, ("map", ego), "t")
    assert np.allclose(path.poses, [[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]], atol=1e-9)


@pytest.mark.parametrize("text, key", [
    ("synsimplex_node:\n  ros__parameters:\n    timeout:\n      odom_s: -1\n", "timeout.odom_s"),
    ("synsimplex_node:\n  ros__parameters:\n    topics:\n      points: no-slash\n", "topics.points"),
    ("synsimplex_node:\n  ros__parameters:\n    bogus: 1\n", "bogus"),
    ("other_node:\n  ros__parameters: {}\n", "other_node"),
    ("synsimplex_node:\n  ros__parameters:\n    inputs:\n      required: [lidar]\n", "inputs.required"),
    ("synsimplex_node:\n  ros__parameters:\n    qos:\n      points_reliable: 1\n", "qos.points_reliable"),
])
def test_bad_parameter_file_exits_2_naming_the_key(tmp_path, capsys, text, key):
    f = tmp_path / "node.param.yaml"
    f.write_text(text)
    assert main(["node", "--sensor", "hdl32", "--params", str(f)]) == 2
    err = capsys.readouterr().err
    assert key in err and err.count("\n") == 1


def test_parameter_file_and_remaps(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("/**:\n  ros__parameters:\n    timeout:\n      odom_s: 0.2\n    topics:\n      odom: /my/odom\n")
    from synsimplex.commands.node import remaps

    p = load_params(f, remaps(["control_out:=/control/command/control_cmd", "/synsimplex/ml:=/ml"]))
    assert p["timeout.odom_s"] == 0.2 and p.topic("odom") == "/my/odom"
    assert p.topic("control_out") == "/control/command/control_cmd" and p.topic("ml") == "/ml"
    with pytest.raises(ParamsError, match="--remap"):
        remaps(["nothing:=/x"])


def test_bad_domain_id_exits_2(monkeypatch, capsys):
    monkeypatch.setenv("ROS_DOMAIN_ID", "999")
    assert main(["node", "--sensor", "hdl32"]) == 2
    assert "ROS_DOMAIN_ID" in capsys.readouterr().err


def test_recording_replays_to_the_same_decisions(sweep, tmp_path):
    """--record: the node's inputs and outputs as MCAP (ROS 2 profile); `replay` on it gives the
    node's decisions; its outputs are there for Foxglove."""
    from mcap.reader import make_reader

    from synsimplex.replay.mcap_log import McapLog
    from synsimplex.replay.runner import ReplayConfig, ReplayRunner

    out = tmp_path / "run.mcap"
    node, bus, clock = _node(sweep, record=str(out))
    for _ in range(3):
        _feed(node, bus, clock, sweep)
        node.spin_once()
        clock.t += 0.1
    node.shutdown()
    decided = [r["decision"] for r in _records(bus, node) if r["source"] == "frame"]
    header = node.runner.header
    reader = McapLog(out, header, points_topic=node.params.topic("points"), odom_topic=node.params.topic("odom"))
    runner = ReplayRunner(header, ReplayConfig())
    assert [runner.step(f).decision for f in reader] == decided == ["none"] * 3
    with out.open("rb") as fh:
        topics = {c.topic for c in make_reader(fh).get_summary().channels.values()}
    assert {node.params.topic(n) for n in ("control_out", "decision", "markers", "diagnostics", "objects")} <= topics


def test_frame_age_limit_is_the_latency_chains_budget(sweep):
    """One source: the node's default max age is τ's frame age + detection deadline; declaring a
    longer detector deadline moves both (a longer τ: the braking zone grows); a max age above
    the budget is reported as not covered."""
    node, _bus, _clock = _node(sweep)
    terms = node.runner.layer.config.latency_terms(node.runner.header.spec)
    assert node.max_age_s == pytest.approx(terms["frame_age_s"] + terms["detection_deadline_s"])
    slow, _b, _c = _node(sweep, **{"layer.detection_deadline_s": 0.3})
    assert slow.max_age_s == pytest.approx(terms["frame_age_s"] + 0.3)
    assert slow.runner.layer.latency_s == pytest.approx(node.runner.layer.latency_s + 0.3 - terms["detection_deadline_s"])
    loose, bus, clock = _node(sweep, **{"max_age.points_s": 5.0})
    _feed(loose, bus, clock, sweep)
    loose.spin_once()
    status = {s.name: s for s in bus.writers[loose.params.topic("diagnostics")].sent[-1][1].status}
    assert status["synsimplex: detection deadline"].level == 1
    assert "not covered" in status["synsimplex: detection deadline"].message


@pytest.mark.parametrize("argv, text", [
    (["play", "no-such-log.jsonl"], "no-such-log.jsonl"),
    (["play", "x.jsonl", "--rate", "0"], "--rate"),
    (["play", "x.jsonl", "--wait", "-1"], "--wait"),
    (["play", "x.jsonl", "--only", "points,lidar"], "lidar"),
    (["play", "x.mcap"], "--sensor"),
])
def test_play_bad_input_exits_2(capsys, argv, text, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "x.mcap").write_bytes(b"")
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert text in err and err.startswith("error:")


def test_guard_brakes_while_the_loop_is_busy(sweep):
    """No command for longer than the frame deadline (the loop stuck in a long frame) → the guard
    thread's brake every control period; none while commands keep coming."""
    node, bus, clock = _node(sweep)
    node._last_command_s = clock.t
    stop = threading.Event()
    t = threading.Thread(target=node.guard, args=(stop,), daemon=True)
    t.start()
    try:
        end = time.monotonic() + 30
        while not node.busy_brakes and time.monotonic() < end:
            clock.t += 0.01  # the loop published nothing: time passes
            time.sleep(0.01)
    finally:
        stop.set()
        t.join(timeout=10)
    assert node.busy_brakes >= 1 and _brakes(bus, node)
    assert clock.t - 1000.0 > node.frame_deadline_s  # not before the deadline (the injected clock)
