"""`synsimplex replay` on MCAP files with sensor_msgs/PointCloud2 written from the shared
nuScenes sweep (mcap-ros2-support's writer): same answers as the JSONL reader; topic errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from synsimplex.cli import main
from synsimplex.lidar.io import read_points
from synsimplex.replay.mcap_log import McapLog, pointcloud2_to_cloud
from synsimplex.replay.log import ReplayHeader, ReplayLogError
from synsimplex.lidar.sensors import get_sensor

MCAP_ARGS = ["--sensor", "hdl32", "--sensor-to-ego", "0.9437", "0", "1.8402", "-90",
             "--vehicle-width", "1.73", "--vehicle-front", "3.4"]


def _run(capsys, *args: str) -> tuple[int, dict | None, str]:
    code = main(["replay", *args, "--json", "--no-progress"])
    cap = capsys.readouterr()
    return code, (json.loads(cap.out) if code == 0 else None), cap.err


def test_mcap_pointcloud2_gives_the_jsonl_answers(nuscenes_mcap, nuscenes_log, capsys) -> None:
    code, from_mcap, _ = _run(capsys, str(nuscenes_mcap(2)), *MCAP_ARGS)
    assert code == 0
    code, from_jsonl, _ = _run(capsys, str(nuscenes_log(2)))
    assert code == 0
    assert [f["t"] for f in from_mcap["frames"]] == pytest.approx([0.0, 0.05])
    for a, b in zip(from_mcap["frames"], from_jsonl["frames"]):
        assert a["decision"] == b["decision"] and a["obstacles"] == b["obstacles"]
        assert a["critical"] == b["critical"]
        assert a["speed_mps"] == 5.0  # from /odom
    assert from_mcap["summary"] == from_jsonl["summary"]


def test_pointcloud2_decoding_keeps_every_point_and_the_ring(nuscenes_sweep: Path, nuscenes_mcap) -> None:
    path = nuscenes_mcap(1, ml=False)
    header = ReplayHeader(spec=get_sensor("hdl32"))
    frame = next(iter(McapLog(path, header)))
    ref = read_points(nuscenes_sweep)
    np.testing.assert_array_equal(frame.cloud.xyz, ref.xyz)
    np.testing.assert_array_equal(frame.cloud.ring, ref.ring)
    assert frame.cloud.ring_order == "bottom_up"
    assert frame.ml_footprints == () and frame.lanes is None and frame.speed_mps == 5.0


def test_organized_pointcloud2_with_row_padding() -> None:
    from types import SimpleNamespace as NS

    xyz = np.arange(2 * 3 * 3, dtype="<f4").reshape(2, 3, 3)
    xyz[1, 2] = np.nan  # no return
    rows = b"".join(xyz[r].tobytes() + b"\xff" * 4 for r in range(2))  # 4 padding bytes per row
    f = lambda n, o: NS(name=n, offset=o, datatype=7, count=1)  # noqa: E731
    msg = NS(fields=[f("x", 0), f("y", 4), f("z", 8)], is_bigendian=False, point_step=12, row_step=40, width=3,
             height=2, data=rows)
    cloud = pointcloud2_to_cloud(msg, "m", "bottom_up")
    np.testing.assert_array_equal(cloud.xyz, xyz.reshape(-1, 3))
    msg.data = rows[:-10]
    with pytest.raises(ReplayLogError, match="row_step 40 x height 2"):
        pointcloud2_to_cloud(msg, "m", "bottom_up")
    msg.data, msg.fields = rows, [f("x", 0), f("y", 4)]
    with pytest.raises(ReplayLogError, match="no field 'z'"):
        pointcloud2_to_cloud(msg, "m", "bottom_up")


def test_rosbag2_folder_and_speed_fallback(nuscenes_mcap, tmp_path: Path, capsys) -> None:
    bag = tmp_path / "bag"
    bag.mkdir()
    nuscenes_mcap(1, speed=None).rename(bag / "bag_0.mcap")
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  storage_identifier: mcap\n")
    code, _, err = _run(capsys, str(bag), *MCAP_ARGS)
    assert code == 2 and "ego.speed_mps is missing" in err and "--speed" in err
    code, doc, _ = _run(capsys, str(bag), *MCAP_ARGS, "--speed", "7")
    assert code == 0 and doc["frames"][0]["speed_mps"] == 7.0


@pytest.mark.parametrize(
    "setup, extra, fragment",
    [
        ("two", [], "several sensor_msgs/msg/PointCloud2 topics"),
        ("two", ["--points-topic", "/nope"], "points topic '/nope' is not in the log"),
        ("two", ["--points-topic", "/odom"], "carries 'nav_msgs/msg/Odometry'"),
        ("one", ["--sensor", "nosuch"], "unknown sensor 'nosuch'"),
        ("one", ["--sensor-to-ego", "0", "0", "0", "nan"], "sensor_to_ego.yaw_deg must be a finite number"),
        ("one", ["--vehicle-front", "-3"], "vehicle.front_m"),
        ("garbage", [], "not a readable MCAP file"),
    ],
)
def test_mcap_invalid_input_exits_2_naming_it(setup, extra, fragment, nuscenes_mcap, tmp_path: Path, capsys) -> None:
    if setup == "two":
        log = nuscenes_mcap(1, topics=("/lidar_top", "/lidar_front"))
    elif setup == "garbage":
        log = tmp_path / "x.mcap"
        log.write_bytes(b"\x89MCAP0\r\n" + b"\0" * 40)
    else:
        log = nuscenes_mcap(1)
    args = [*MCAP_ARGS, *extra]
    if "--sensor" in extra:
        args = args[2:]
    code, _, err = _run(capsys, str(log), *args)
    assert code == 2 and fragment in err, err


def test_mcap_needs_a_sensor(nuscenes_mcap, capsys) -> None:
    code, _, err = _run(capsys, str(nuscenes_mcap(1)))
    assert code == 2 and "--sensor is required for MCAP" in err
