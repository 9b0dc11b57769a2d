"""`synsimplex replay` on rosbag2 sqlite3 (.db3) bags and ROS 1 .bag files written with `rosbags`
from the shared nuScenes sweep (CC BY-NC-SA, non-commercial): the same frames and decisions as the
MCAP and JSONL readers, and bad bags exit 2 naming the input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from synsimplex.cli import main
from synsimplex.lidar.io import read_points
from synsimplex.lidar.sensors import get_sensor
from synsimplex.replay.log import ReplayHeader
from synsimplex.replay.rosbag_log import RosbagLog, is_rosbag

from tests.replay.conftest import EGO_LANES, pointcloud2
from tests.replay.test_replay_mcap import MCAP_ARGS, _run

T0_NS = 1_533_151_603_547_590_000  # the sweep's nuScenes timestamp


def _messages(ts, cloud, t_ns: int, speed: float, ml_doc: dict | None, ros1: bool):
    """(topic, msgtype, message) of one sweep, its odometry and the ML text, as rosbags objects."""
    types = ts.types
    Time, PointField = types["builtin_interfaces/msg/Time"], types["sensor_msgs/msg/PointField"]
    Vector3 = types["geometry_msgs/msg/Vector3"]

    def header(t: int, frame_id: str):
        extra = {"seq": 0} if ros1 else {}
        return types["std_msgs/msg/Header"](**extra, stamp=Time(sec=t // 10**9, nanosec=t % 10**9), frame_id=frame_id)

    d = pointcloud2(cloud, t_ns)  # the same byte layout as the MCAP tests (padded 20-byte stride)
    pc = types["sensor_msgs/msg/PointCloud2"](
        header=header(t_ns, "lidar"), height=1, width=d["width"],
        fields=[PointField(name=f["name"], offset=f["offset"], datatype=f["datatype"], count=1) for f in d["fields"]],
        is_bigendian=False, point_step=d["point_step"], row_step=d["row_step"],
        data=np.frombuffer(d["data"], dtype=np.uint8), is_dense=True)
    zero = Vector3(x=0.0, y=0.0, z=0.0)
    pose = types["geometry_msgs/msg/PoseWithCovariance"](
        pose=types["geometry_msgs/msg/Pose"](position=types["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                                             orientation=types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)),
        covariance=np.zeros(36))
    twist = types["geometry_msgs/msg/TwistWithCovariance"](
        twist=types["geometry_msgs/msg/Twist"](linear=Vector3(x=speed, y=0.0, z=0.0), angular=zero),
        covariance=np.zeros(36))
    odom = types["nav_msgs/msg/Odometry"](header=header(t_ns - 5_000_000, "odom"), child_frame_id="base_link",
                                          pose=pose, twist=twist)
    out = [(t_ns, "/lidar_top", "sensor_msgs/msg/PointCloud2", pc),
           (t_ns - 5_000_000, "/odom", "nav_msgs/msg/Odometry", odom)]
    if ml_doc is not None:
        out.append((t_ns + 30_000_000, "/synsimplex/ml", "std_msgs/msg/String",
                    types["std_msgs/msg/String"](data=json.dumps(ml_doc))))
    return out


@pytest.fixture()
def nuscenes_bag(tmp_path: Path, nuscenes_sweep: Path, nuscenes_boxes_ego: list[dict]):
    """A factory: the nuScenes sweep ``n`` times (20 Hz) as a rosbag2 .db3 folder or a ROS 1 .bag."""
    from rosbags.typesys import Stores, get_typestore

    cloud = read_points(nuscenes_sweep)

    def make(n: int = 2, *, kind: str = "db3", ml: bool = True) -> Path:
        ros1 = kind == "bag"
        ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
        doc = {"obstacles": nuscenes_boxes_ego, "lanes": EGO_LANES} if ml else None
        msgs = sorted((m for i in range(n) for m in _messages(ts, cloud, T0_NS + i * 50_000_000, 5.0, doc, ros1)),
                      key=lambda m: m[0])
        if ros1:
            from rosbags.rosbag1 import Writer

            path = tmp_path / "drive.bag"
            serialize = ts.serialize_ros1
            writer = Writer(path)
        else:
            from rosbags.rosbag2 import Writer

            path = tmp_path / "drive_db3"
            serialize = ts.serialize_cdr
            writer = Writer(path, version=8)
        with writer:
            conns = {}
            for t, topic, msgtype, msg in msgs:
                if topic not in conns:
                    conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
                writer.write(conns[topic], t, serialize(msg, msgtype))
        return path

    return make


@pytest.mark.parametrize("kind", ["db3", "bag"])
def test_rosbag_gives_the_mcap_answers(kind, nuscenes_bag, nuscenes_mcap, capsys) -> None:
    bag = nuscenes_bag(2, kind=kind)
    assert is_rosbag(bag)
    code, from_bag, err = _run(capsys, str(bag), *MCAP_ARGS)
    assert code == 0, err
    code, from_mcap, _ = _run(capsys, str(nuscenes_mcap(2)), *MCAP_ARGS)
    assert code == 0
    assert [f["t"] for f in from_bag["frames"]] == pytest.approx([0.0, 0.05])
    assert from_bag["frames"] == from_mcap["frames"]
    assert from_bag["summary"] == from_mcap["summary"]
    assert from_bag["frames"][0]["speed_mps"] == 5.0  # from /odom


def test_db3_frame_keeps_every_point_and_the_ring(nuscenes_bag, nuscenes_sweep: Path) -> None:
    log = RosbagLog(nuscenes_bag(1, ml=False), ReplayHeader(spec=get_sensor("hdl32")))
    assert log.count_frames() == 1 and log.ml_topic is None and log.odom_topic == "/odom"
    frame = next(iter(log))
    ref = read_points(nuscenes_sweep)
    np.testing.assert_array_equal(frame.cloud.xyz, ref.xyz)
    np.testing.assert_array_equal(frame.cloud.ring, ref.ring)
    assert frame.ml_footprints == () and frame.lanes is None


def test_db3_storage_file_path_reads_its_folder(nuscenes_bag, capsys) -> None:
    bag = nuscenes_bag(1)
    db3 = next(bag.glob("*.db3"))
    code, doc, err = _run(capsys, str(db3), *MCAP_ARGS)
    assert code == 0, err and len(doc["frames"]) == 1


@pytest.mark.parametrize(
    "setup,fragment",
    [("garbage_db3", "not a readable rosbag"), ("garbage_bag", "not a readable rosbag"),
     ("ml_not_string", "expected std_msgs/String")],
)
def test_bad_rosbag_exits_2_naming_it(setup, fragment, tmp_path: Path, nuscenes_bag, capsys) -> None:
    if setup == "garbage_db3":
        log = tmp_path / "sqlite_bag"
        log.mkdir()
        (log / "sqlite_bag_0.db3").write_bytes(b"SQLite format 3\0")
    elif setup == "garbage_bag":
        log = tmp_path / "x.bag"
        log.write_bytes(b"#ROSBAG V2.0\n" + b"\0" * 40)
    else:
        log = nuscenes_bag(1, ml=False)
        extra = ["--ml-topic", "/odom"]
        code, _, err = _run(capsys, str(log), *MCAP_ARGS, *extra)
        assert code == 2 and fragment in err, err
        return
    code, _, err = _run(capsys, str(log), *MCAP_ARGS)
    assert code == 2 and fragment in err and str(log.name) in err, err
