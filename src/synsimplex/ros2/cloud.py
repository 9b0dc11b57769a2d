"""The PointCloud2 fast path: ROS 2's ``sensor_msgs/msg/PointCloud2`` type, with its CDR bytes
written and read by numpy instead of the binding's per-element ``sequence[uint8]`` handling
(docs/ros2.md "Wire compatibility").

Cyclone DDS' Python binding round-trips a ``sequence[uint8]`` through Python lists (90–200 ms to
serialize a 2.4 MB cloud, issue 22). :data:`PointCloud2` is the same IDL declaration as
``idl_type("sensor_msgs/msg/PointCloud2")`` — same type name and members, so its type object and
discovery match a ROS 2 node's — whose ``serialize`` / ``deserialize`` pack the fixed header
with ``struct`` and hand the point bytes over as one buffer (zero-copy on read). Byte-for-byte
equal to rosbags' serialization (tests/ros2/test_wire.py).
"""

from __future__ import annotations

import struct
from typing import Any

import numpy as np

from synsimplex.lidar.io import PointCloud
from synsimplex.ros2.idl import dds_type_name, idl_type

ROS_NAME = "sensor_msgs/msg/PointCloud2"
_CDR_LE = b"\x00\x01\x00\x00"  # encapsulation: plain CDR, little endian (what ROS 2 writes)
_FLOAT32 = 7


def _make_class() -> type:
    from cyclonedds.idl import make_idl_struct

    generic = idl_type(ROS_NAME)
    return make_idl_struct("PointCloud2", dds_type_name(ROS_NAME), dict(generic.__annotations__))


class _Writer:
    """CDR body writer with alignment relative to the body start (after the 4-byte header)."""

    def __init__(self) -> None:
        self.parts: list[bytes] = []
        self.n = 0

    def align(self, k: int) -> None:
        pad = (-self.n) % k
        if pad:
            self.put(b"\x00" * pad)

    def put(self, b: bytes) -> None:
        self.parts.append(b)
        self.n += len(b)

    def u32(self, v: int) -> None:
        self.align(4)
        self.put(struct.pack("<I", v))

    def string(self, s: str) -> None:
        raw = s.encode("utf-8") + b"\x00"
        self.u32(len(raw))
        self.put(raw)


def serialize_cloud(msg: Any) -> bytes:
    """CDR bytes of a PointCloud2 whose ``data`` is bytes / a uint8 array / a list."""
    w = _Writer()
    w.put(struct.pack("<iI", int(msg.header.stamp.sec), int(msg.header.stamp.nanosec)))
    w.string(msg.header.frame_id)
    w.u32(int(msg.height))
    w.u32(int(msg.width))
    w.u32(len(msg.fields))
    for f in msg.fields:
        w.string(f.name)
        w.u32(int(f.offset))
        w.put(struct.pack("<B", int(f.datatype)))
        w.u32(int(f.count))
    w.put(struct.pack("<?", bool(msg.is_bigendian)))
    w.u32(int(msg.point_step))
    w.u32(int(msg.row_step))
    data = msg.data
    raw = data.tobytes() if isinstance(data, np.ndarray) else bytes(data)
    w.u32(len(raw))
    w.put(raw)
    w.put(struct.pack("<?", bool(msg.is_dense)))
    return _CDR_LE + b"".join(w.parts)


class _Reader:
    def __init__(self, buf: bytes) -> None:
        if len(buf) < 4 or buf[1] not in (0, 1):
            raise ValueError("not a CDR sample")
        self.buf = buf
        self.little = buf[1] == 1
        self.i = 4

    def align(self, k: int) -> None:
        self.i += (-(self.i - 4)) % k

    def unpack(self, fmt: str, k: int) -> tuple:
        self.align(k)
        out = struct.unpack_from(("<" if self.little else ">") + fmt, self.buf, self.i)
        self.i += struct.calcsize(fmt)
        return out

    def string(self) -> str:
        (n,) = self.unpack("I", 4)
        s = bytes(self.buf[self.i:self.i + n - 1]).decode("utf-8")
        self.i += n
        return s


def deserialize_cloud(cls: type, data: bytes) -> Any:
    """A PointCloud2 sample from its CDR bytes; ``data`` is a zero-copy uint8 view."""
    from synsimplex.ros2.idl import idl_type as _t

    r = _Reader(data)
    sec, nsec = r.unpack("iI", 4)
    header = _t("std_msgs/msg/Header")(stamp=_t("builtin_interfaces/msg/Time")(sec=sec, nanosec=nsec), frame_id=r.string())
    height, width, n_fields = r.unpack("III", 4)
    PointField = _t("sensor_msgs/msg/PointField")
    fields = []
    for _ in range(n_fields):
        name = r.string()
        (offset,) = r.unpack("I", 4)
        (datatype,) = r.unpack("B", 1)
        (count,) = r.unpack("I", 4)
        fields.append(PointField(name=name, offset=offset, datatype=datatype, count=count))
    (big,) = r.unpack("?", 1)
    point_step, row_step, n = r.unpack("III", 4)
    if r.i + n > len(data):
        raise ValueError(f"PointCloud2 sample truncated: {n} data bytes declared, {len(data) - r.i} present")
    points = np.frombuffer(data, dtype=np.uint8, count=n, offset=r.i)
    r.i += n
    (dense,) = r.unpack("?", 1)
    return cls(header=header, height=height, width=width, fields=fields, is_bigendian=big, point_step=point_step,
               row_step=row_step, data=points, is_dense=dense)


PointCloud2 = _make_class()
PointCloud2.serialize = lambda self, buffer=None, endianness=None, use_version_2=None: serialize_cloud(self)  # type: ignore[method-assign]
PointCloud2.deserialize = classmethod(  # type: ignore[method-assign]
    lambda cls, data, has_header=True, use_version_2=None: deserialize_cloud(cls, bytes(data) if not isinstance(data, bytes) else data))
PointCloud2.ros_name = ROS_NAME


def cloud_message(cloud: PointCloud, sec: int, nanosec: int, frame_id: str = "lidar") -> Any:
    """A :class:`PointCloud` as an unorganized PointCloud2: x y z (+ intensity) float32,
    (+ ring) uint16, little endian, one row."""
    from synsimplex.ros2.idl import idl_type as _t

    n = len(cloud)
    cols = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if cloud.intensity is not None:
        cols.append(("intensity", "<f4"))
    if cloud.ring is not None:
        cols.append(("ring", "<u2"))
    dt = np.dtype(cols)
    table = np.empty(n, dtype=dt)
    table["x"], table["y"], table["z"] = cloud.xyz[:, 0], cloud.xyz[:, 1], cloud.xyz[:, 2]
    if cloud.intensity is not None:
        table["intensity"] = cloud.intensity
    if cloud.ring is not None:
        table["ring"] = cloud.ring
    PointField = _t("sensor_msgs/msg/PointField")
    codes = {"<f4": _FLOAT32, "<u2": 4}
    fields = [PointField(name=name, offset=dt.fields[name][1], datatype=codes[code], count=1) for name, code in cols]
    header = _t("std_msgs/msg/Header")(stamp=_t("builtin_interfaces/msg/Time")(sec=sec, nanosec=nanosec), frame_id=frame_id)
    return PointCloud2(header=header, height=1, width=n, fields=fields, is_bigendian=False, point_step=dt.itemsize,
                       row_step=dt.itemsize * n, data=table.view(np.uint8), is_dense=True)


__all__ = ["PointCloud2", "cloud_message", "deserialize_cloud", "serialize_cloud"]
