"""Wire compatibility: every message type the node speaks serializes to the same CDR bytes as
rosbags' ROS 2 serialization (the reference a ROS 2 node decodes), and back; the PointCloud2 fast
path equals both the generic declaration and rosbags, and discovers the generic declaration."""

from __future__ import annotations

import numpy as np
import pytest

from synsimplex.ros2.idl import dds_topic_name, dds_type_name, from_idl, idl_type, to_idl
from synsimplex.ros2.msgdefs import NODE_TYPES, typestore

_NUM = {"float32": np.float32, "float64": np.float64, "int8": np.int8, "uint8": np.uint8, "int16": np.int16,
        "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32, "int64": np.int64, "uint64": np.uint64,
        "byte": np.uint8, "char": np.uint8, "bool": np.bool_}


def _base(name: str, k: int):
    if name == "string":
        return f"s{k}" * (k % 3)  # '', odd lengths: exercises the alignment after strings
    if name == "bool":
        return bool(k % 2)
    if name.startswith("float"):
        return float(np.array(k * 1.25 - 3.5, dtype=_NUM[name]))
    return int(k % 100 + (0 if name.startswith("u") or name in ("byte", "char") else -50))


def sample(ros_name: str, k: int = 1, depth: int = 0):
    """A rosbags message with every field set (sequences of two elements, nested down 6 levels)."""
    store = typestore()
    _c, fields = store.fielddefs[ros_name]
    kw = {}
    for i, (fname, (kind, detail)) in enumerate(fields):
        kw[fname] = _value(int(kind), detail, k + i, depth)
    return store.types[ros_name](**kw)


def _value(kind, detail, k, depth):
    if kind == 1:
        return _base(detail[0], k)
    if kind == 2:
        return sample(detail, k, depth + 1)
    (ikind, idetail), n = detail
    count = n if kind == 3 else (0 if depth > 6 else 2)
    if int(ikind) == 2:
        return [sample(idetail, k + j, depth + 1) for j in range(count)]
    name = idetail[0]
    if name == "string":
        return [_base(name, k + j) for j in range(count)]
    return np.array([_base(name, k + j) for j in range(count)], dtype=_NUM[name])


@pytest.mark.parametrize("ros_name", NODE_TYPES)
def test_cdr_bytes_equal_rosbags(ros_name):
    store = typestore()
    msg = sample(ros_name)
    ref = bytes(store.serialize_cdr(msg, ros_name))
    ours = to_idl(msg, ros_name).serialize()
    assert ours == ref
    back = from_idl(idl_type(ros_name).deserialize(ref), ros_name)
    assert bytes(store.serialize_cdr(back, ros_name)) == ref


def test_a_wrong_declaration_is_caught():
    """The oracle can fail: Longitudinal with float64 velocity (not Autoware's float32) differs."""
    from cyclonedds.idl import make_idl_struct, types

    store = typestore()
    msg = sample("autoware_control_msgs/msg/Longitudinal")
    gen = idl_type("autoware_control_msgs/msg/Longitudinal")
    ann = dict(gen.__annotations__)
    ann["velocity"] = types.float64
    wrong = make_idl_struct("Longitudinal", "x::Wrong", ann)
    obj = to_idl(msg, "autoware_control_msgs/msg/Longitudinal")
    bad = wrong(**{k: getattr(obj, k) for k in ann}).serialize()
    assert bad != bytes(store.serialize_cdr(msg, "autoware_control_msgs/msg/Longitudinal"))


def test_ros2_names():
    assert dds_type_name("sensor_msgs/msg/PointCloud2") == "sensor_msgs::msg::dds_::PointCloud2_"
    assert dds_topic_name("/sensing/lidar/concatenated/pointcloud") == "rt/sensing/lidar/concatenated/pointcloud"
    assert idl_type("autoware_control_msgs/msg/Control").__idl_typename__ == "autoware_control_msgs::msg::dds_::Control_"


def test_pointcloud2_fast_path_bytes(nuscenes_cloud_msg):
    from synsimplex.ros2.cloud import PointCloud2

    store = typestore()
    name = "sensor_msgs/msg/PointCloud2"
    fast = nuscenes_cloud_msg.serialize()
    generic = idl_type(name)(**{k: getattr(nuscenes_cloud_msg, k) for k in idl_type(name).__annotations__})
    generic.data = np.asarray(generic.data).tolist()
    ref = bytes(store.serialize_cdr(from_idl(generic, name), name))
    assert fast == ref == generic.serialize()
    back = PointCloud2.deserialize(ref)
    assert np.array_equal(back.data, nuscenes_cloud_msg.data)
    assert [f.name for f in back.fields] == [f.name for f in nuscenes_cloud_msg.fields]
    assert (back.header.stamp.sec, back.header.stamp.nanosec, back.header.frame_id) == (5, 7, "lidar")


def test_pointcloud2_fast_path_discovers_the_generic_declaration(nuscenes_cloud_msg, dds_env):
    """A writer with the fast class and a reader with the generic (binding-built) declaration on
    the same topic match and exchange the sample: the fast path is ROS 2's type on the wire."""
    import time

    from cyclonedds.core import Qos, Policy
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.pub import DataWriter
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic

    from synsimplex.ros2.cloud import PointCloud2

    qos = Qos(Policy.Reliability.Reliable(max_blocking_time=1_000_000_000), Policy.History.KeepLast(4))
    dp = DomainParticipant(dds_env)
    w = DataWriter(dp, Topic(dp, "rt/test/points", PointCloud2), qos=qos)
    dp2 = DomainParticipant(dds_env)
    r = DataReader(dp2, Topic(dp2, "rt/test/points", idl_type("sensor_msgs/msg/PointCloud2")), qos=qos)
    deadline = time.monotonic() + 20.0
    while not w.get_matched_subscriptions() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert w.get_matched_subscriptions(), "fast-path writer and generic reader did not match"
    w.write(nuscenes_cloud_msg)
    got = []
    while not got and time.monotonic() < deadline:
        got = r.take(N=1)
        time.sleep(0.02)
    assert got and bytes(got[0].data) == nuscenes_cloud_msg.data.tobytes()
