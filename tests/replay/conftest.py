"""Drive logs written from the shared sweeps (nuScenes HDL-32E, KITTI HDL-64E; CC BY-NC-SA,
non-commercial): JSONL logs and an MCAP file with sensor_msgs/PointCloud2 (mcap-ros2-support's
writer), the annotations as a perfect ML layer (ego frame)."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from synsimplex.lidar.io import read_points

NUSCENES_POSE = {"xyz": [0.9437, 0.0, 1.8402], "yaw_deg": -90.0}  # LIDAR_TOP in the nuScenes ego frame
NUSCENES_VEHICLE = {"width_m": 1.73, "front_m": 3.4}
EGO_LANES = [
    {"role": "ego", "left": [[-5.0, 1.8], [80.0, 1.8]], "right": [[-5.0, -1.8], [80.0, -1.8]]},
    {"role": "left", "left": [[-5.0, 5.4], [80.0, 5.4]], "right": [[-5.0, 1.8], [80.0, 1.8]]},
    {"role": "right", "left": [[-5.0, -1.8], [80.0, -1.8]], "right": [[-5.0, -5.4], [80.0, -5.4]]},
]

def _msgdef(typename: str) -> str:
    """The ROS 2 message definition text (with its dependencies) MCAP stores for ``typename``,
    from rosbags' Humble type store (a dependency of synsimplex)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE).generate_msgdef(typename, ros_version=2)[0]


POINTCLOUD2_MSGDEF = _msgdef("sensor_msgs/msg/PointCloud2")
ODOMETRY_MSGDEF = _msgdef("nav_msgs/msg/Odometry")
STRING_MSGDEF = _msgdef("std_msgs/msg/String")


def lidar_box_to_ego(box: dict, pose: dict) -> dict:
    """An annotation box (LiDAR frame) in the ego frame of ``pose`` (xyz, yaw_deg)."""
    c, s = math.cos(math.radians(pose["yaw_deg"])), math.sin(math.radians(pose["yaw_deg"]))
    x, y, z = box["center_xyz"]
    t = pose["xyz"]
    return {"center_xyz": [c * x - s * y + t[0], s * x + c * y + t[1], z + t[2]], "size_xyz": box["size_xyz"],
            "yaw": box["yaw"] + math.radians(pose["yaw_deg"])}


def write_jsonl(path: Path, header: dict, frames: list[dict]) -> Path:
    path.write_text("\n".join(json.dumps(d) for d in [header, *frames]) + "\n", encoding="utf-8")
    return path


@pytest.fixture(scope="session")
def nuscenes_boxes_ego(shared_data: Path) -> list[dict]:
    ann = json.loads((shared_data / "nuscenes-demo" / "annotations.json").read_text())
    return [lidar_box_to_ego(b, NUSCENES_POSE) for b in ann["boxes"]]


@pytest.fixture(scope="session")
def kitti_boxes(shared_data: Path) -> list[list[dict]]:
    out = []
    for i in range(3):
        ann = json.loads((shared_data / "kitti-sample" / f"00000{i}.json").read_text())
        out.append([{k: b[k] for k in ("center_xyz", "size_xyz", "yaw")} for b in ann["boxes"]])
    return out


@pytest.fixture()
def nuscenes_log(tmp_path: Path, nuscenes_sweep: Path, nuscenes_boxes_ego: list[dict]):
    """A factory: a JSONL log of the nuScenes sweep repeated ``n`` times (20 Hz)."""
    shutil.copy(nuscenes_sweep, tmp_path / "LIDAR_TOP.pcd.bin")

    def make(n: int = 2, *, speed: float = 5.0, ml: bool = True, lanes: bool = True, boxes: bool = True,
             name: str = "nus.jsonl") -> Path:
        header = {"sensor": "hdl32", "sensor_to_ego": NUSCENES_POSE, "vehicle": NUSCENES_VEHICLE}
        frame_ml = {**({"obstacles": nuscenes_boxes_ego} if boxes else {}), **({"lanes": EGO_LANES} if lanes else {})}
        frames = [{"t": 0.05 * i, "points": "LIDAR_TOP.pcd.bin", "format": "nuscenes", "ego": {"speed_mps": speed},
                   **({"ml": frame_ml} if ml else {})} for i in range(n)]
        return write_jsonl(tmp_path / name, header, frames)

    return make


@pytest.fixture()
def kitti_log(tmp_path: Path, shared_data: Path, kitti_boxes: list[list[dict]]):
    """A factory: a JSONL log of the three KITTI sweeps (10 Hz), the annotations as the ML obstacles."""
    for i in range(3):
        shutil.copy(shared_data / "kitti-sample" / f"00000{i}.bin", tmp_path / f"00000{i}.bin")

    def make(*, speed: float = 8.0, ml: bool = True) -> Path:
        frames = [{"t": 0.1 * i, "points": f"00000{i}.bin", "ego": {"speed_mps": speed},
                   **({"ml": {"obstacles": kitti_boxes[i]}} if ml else {})} for i in range(3)]
        return write_jsonl(tmp_path / "kitti.jsonl", {"sensor": "hdl64"}, frames)

    return make


def pointcloud2(cloud, stamp_ns: int, frame_id: str = "lidar") -> dict:
    """A sensor_msgs/PointCloud2 dict: x y z intensity (FLOAT32) + ring (UINT16), 18-byte stride
    padded to 20 (the padding is part of the test)."""
    n = len(cloud)
    table = np.zeros(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4"), ("ring", "<u2"), ("pad", "u1", 2)])
    table["x"], table["y"], table["z"] = cloud.xyz[:, 0], cloud.xyz[:, 1], cloud.xyz[:, 2]
    table["intensity"] = cloud.intensity if cloud.intensity is not None else 0
    table["ring"] = cloud.ring if cloud.ring is not None else 0
    fields = [{"name": nm, "offset": off, "datatype": dt, "count": 1}
              for nm, off, dt in (("x", 0, 7), ("y", 4, 7), ("z", 8, 7), ("intensity", 12, 7), ("ring", 16, 4))]
    return {"header": {"stamp": {"sec": stamp_ns // 10**9, "nanosec": stamp_ns % 10**9}, "frame_id": frame_id},
            "height": 1, "width": n, "fields": fields, "is_bigendian": False, "point_step": 20, "row_step": 20 * n,
            "data": table.tobytes(), "is_dense": True}


def odometry(stamp_ns: int, speed: float) -> dict:
    zero3 = {"x": 0.0, "y": 0.0, "z": 0.0}
    return {"header": {"stamp": {"sec": stamp_ns // 10**9, "nanosec": stamp_ns % 10**9}, "frame_id": "odom"},
            "child_frame_id": "base_link",
            "pose": {"pose": {"position": zero3, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}, "covariance": [0.0] * 36},
            "twist": {"twist": {"linear": {"x": speed, "y": 0.0, "z": 0.0}, "angular": zero3}, "covariance": [0.0] * 36}}


@pytest.fixture()
def nuscenes_mcap(tmp_path: Path, nuscenes_sweep: Path, nuscenes_boxes_ego: list[dict]):
    """A factory: an MCAP file with the nuScenes sweep as PointCloud2 on /lidar_top (``n`` sweeps,
    20 Hz), optional Odometry on /odom and the annotations as JSON text (std_msgs/String) on /synsimplex/ml."""
    from mcap_ros2.writer import Writer

    cloud = read_points(nuscenes_sweep)

    def make(n: int = 2, *, speed: float | None = 5.0, ml: bool = True, name: str = "drive.mcap",
             topics: tuple[str, ...] = ("/lidar_top",)) -> Path:
        path = tmp_path / name
        t0 = 1_533_151_603_547_590_000  # the sweep's nuScenes timestamp, ns
        with path.open("wb") as fh:
            w = Writer(fh)
            pc_schema = w.register_msgdef("sensor_msgs/msg/PointCloud2", POINTCLOUD2_MSGDEF)
            odom_schema = w.register_msgdef("nav_msgs/msg/Odometry", ODOMETRY_MSGDEF)
            str_schema = w.register_msgdef("std_msgs/msg/String", STRING_MSGDEF)
            for i in range(n):
                t = t0 + i * 50_000_000
                for topic in topics:
                    w.write_message(topic, pc_schema, pointcloud2(cloud, t), log_time=t)
                if speed is not None:
                    w.write_message("/odom", odom_schema, odometry(t - 5_000_000, speed), log_time=t - 5_000_000)
                if ml:
                    doc = {"obstacles": nuscenes_boxes_ego, "lanes": EGO_LANES}
                    w.write_message("/synsimplex/ml", str_schema, {"data": json.dumps(doc)}, log_time=t + 30_000_000)
            w.finish()
        return path

    return make
