"""ROS message → replay frame, shared by the MCAP reader (:mod:`.mcap_log`) and the rosbag reader
(:mod:`.rosbag_log`): ``sensor_msgs/PointCloud2`` decoding, the speed from ``nav_msgs/Odometry``,
the ML outputs from JSON text, and the nearest-in-time matching of those side channels to each
sweep (docs/replay.md "MCAP / rosbag2"). Both readers hand decoded messages with the ROS field
names (``msg.fields``, ``msg.header.stamp.sec`` …), whichever library decoded them.
"""

from __future__ import annotations

import bisect
import math
from typing import Any, Iterable, Iterator

import numpy as np

from synsimplex.lidar.io import PointCloud, PointCloudError, RingOrder
from synsimplex.replay.log import ReplayFrame, ReplayLogError, parse_ml

MATCH_TOLERANCE_S = 0.15
ML_TOPIC = "/synsimplex/ml"  # default topic of the ML outputs (JSON text)
POINTCLOUD2 = ("sensor_msgs/msg/PointCloud2", "sensor_msgs/PointCloud2")
ODOMETRY = ("nav_msgs/msg/Odometry", "nav_msgs/Odometry")
STRING = ("std_msgs/msg/String", "std_msgs/String")
# sensor_msgs/PointField datatypes -> numpy
_POINTFIELD_DTYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}


def pointcloud2_to_cloud(msg: Any, where: str, ring_order: RingOrder) -> PointCloud:
    """A decoded ``sensor_msgs/PointCloud2`` → :class:`PointCloud` (sensor frame)."""
    fields = {f.name: f for f in msg.fields}
    for req in ("x", "y", "z"):
        if req not in fields:
            raise ReplayLogError(f"{where}: PointCloud2 has no field {req!r} (fields: {sorted(fields)})")
    names, formats, offsets = [], [], []
    for name in ("x", "y", "z", "intensity", "ring"):
        f = fields.get(name)
        if f is None:
            continue
        if f.datatype not in _POINTFIELD_DTYPES or int(getattr(f, "count", 1) or 1) != 1:
            raise ReplayLogError(f"{where}: PointCloud2 field {name!r} has datatype {f.datatype} / count {f.count}; "
                                 "expected a scalar of a PointField datatype 1..8")
        names.append(name)
        formats.append((">" if msg.is_bigendian else "<") + _POINTFIELD_DTYPES[f.datatype])
        offsets.append(int(f.offset))
    step, width, height, row = int(msg.point_step), int(msg.width), int(msg.height), int(msg.row_step)
    if step <= 0 or max(o + np.dtype(fm).itemsize for o, fm in zip(offsets, formats)) > step:
        raise ReplayLogError(f"{where}: PointCloud2 point_step {step} does not hold its fields")
    data = bytes(msg.data)
    if width * height == 0:
        raise ReplayLogError(f"{where}: PointCloud2 is empty (width {width} x height {height}): no points")
    if row < width * step or len(data) < row * (height - 1) + width * step:
        raise ReplayLogError(f"{where}: PointCloud2 data has {len(data)} bytes, row_step {row} x height {height} "
                             f"(point_step {step} x width {width}) expected")
    dt = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": step})
    rows = [np.frombuffer(data, dtype=dt, count=width, offset=r * row) for r in range(height)]
    table = np.concatenate(rows) if height > 1 else rows[0]
    xyz = np.column_stack([table["x"], table["y"], table["z"]]).astype(np.float32)
    try:
        return PointCloud(xyz=xyz, intensity=table["intensity"] if "intensity" in names else None,
                          ring=table["ring"] if "ring" in names else None, ring_order=ring_order, source=where)
    except PointCloudError as exc:
        raise ReplayLogError(f"{where}: {exc}") from None



def ml_of(data: bytes, where: str, *, max_extent_m: float | None = None) -> Any:
    from synsimplex.safe_load import load_json

    # the hardened reader: size, depth, duplicate keys, integers checked before the parse is used
    doc = load_json(data if isinstance(data, (str, bytes, bytearray)) else bytes(data), f"{where}: ML message",
                    error=ReplayLogError)
    return parse_ml(doc, where, max_extent_m=max_extent_m)


def speed_of(msg: Any, where: str) -> float:
    twist = msg.twist.twist.linear
    v = math.hypot(float(twist.x), float(twist.y))
    if not math.isfinite(v):
        raise ReplayLogError(f"{where}: twist.twist.linear is not finite ({twist.x!r}, {twist.y!r})")
    return v


def nearest(times: list[int], values: list[Any], t_ns: int) -> Any:
    """The value logged nearest to ``t_ns`` within :data:`MATCH_TOLERANCE_S`, else None."""
    if not times:
        return None
    i = bisect.bisect_left(times, t_ns)
    best = min((j for j in (i - 1, i) if 0 <= j < len(times)), key=lambda j: abs(times[j] - t_ns))
    return values[best] if abs(times[best] - t_ns) <= MATCH_TOLERANCE_S * 1e9 else None



def pick_topic(topics: dict[str, tuple[str, str, int]], wanted: str | None, types: tuple[str, ...], what: str,
          required: bool) -> str | None:
    """The topic to read: ``wanted`` (checked to exist and carry one of ``types``), else the only
    topic of those types; None when there is none and it is not ``required``. ``topics`` maps
    topic → (message type, encoding, message count)."""
    of_type = sorted(t for t, (name, _enc, _n) in topics.items() if name in types)
    if wanted is not None:
        if wanted not in topics:
            raise ReplayLogError(f"{what} topic {wanted!r} is not in the log; topics: {sorted(topics)}")
        if topics[wanted][0] not in types:
            raise ReplayLogError(f"{what} topic {wanted!r} carries {topics[wanted][0]!r}, not {types[0]}")
        return wanted
    if len(of_type) == 1:
        return of_type[0]
    if not of_type and not required:
        return None
    listing = of_type or sorted(topics)
    raise ReplayLogError(f"{'several' if of_type else 'no'} {types[0]} topics in the log ({listing}); choose one with --{what}-topic")


def frames_from_messages(clouds: Iterable[tuple[int, Any, str]], odom: tuple[list[int], list[float]],
                         ml: tuple[list[int], list[Any]], ring_order: RingOrder) -> Iterator[ReplayFrame]:
    """Replay frames from decoded PointCloud2 messages ``(log time ns, msg, where)`` in log order,
    with the speed and the ML outputs logged nearest to each (``(times ns, values)``, time-sorted).

    Frame time = the cloud's ``header.stamp`` minus the first cloud's (s); stamps must increase."""
    t0: int | None = None
    last: int | None = None
    for log_ns, msg, where in clouds:
        stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        t0 = stamp if t0 is None else t0
        if last is not None and stamp <= last:
            raise ReplayLogError(f"{where}: header.stamp must increase from sweep to sweep "
                                 f"({stamp} ns after {last} ns)")
        last = stamp
        cloud = pointcloud2_to_cloud(msg, where, ring_order)
        found = nearest(*ml, log_ns)
        footprints, lanes = found if found is not None else ((), None)
        yield ReplayFrame(t_s=(stamp - t0) / 1e9, cloud=cloud, speed_mps=nearest(*odom, log_ns),
                          ml_footprints=footprints, lanes=lanes, where=where)


__all__ = ["MATCH_TOLERANCE_S", "ML_TOPIC", "ODOMETRY", "POINTCLOUD2", "STRING", "frames_from_messages", "ml_of", "nearest", "pick_topic",
           "pointcloud2_to_cloud", "speed_of"]
