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
from synsimplex.replay.log import PlannedPath, ReplayFrame, ReplayLogError, parse_ml, path_from_xy

MATCH_TOLERANCE_S = 0.15
ML_TOPIC = "/synsimplex/ml"  # default topic of the ML outputs (JSON text)
POINTCLOUD2 = ("sensor_msgs/msg/PointCloud2", "sensor_msgs/PointCloud2")
ODOMETRY = ("nav_msgs/msg/Odometry", "nav_msgs/Odometry")
STRING = ("std_msgs/msg/String", "std_msgs/String")
TRAJECTORY = ("autoware_planning_msgs/msg/Trajectory",)
TRAJECTORY_TOPIC = "/planning/scenario_planning/trajectory"  # Autoware's planned path (issue 22)
EGO_FRAMES = ("base_link", "")  # frame_ids read as the ego frame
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
    data = msg.data if isinstance(msg.data, (bytes, np.ndarray)) else bytes(msg.data)  # the node's fast path: an array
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


def yaw_of(q: Any) -> float:
    """Heading (rad) of a ``geometry_msgs/Quaternion`` (rotation about z)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def pose_of(msg: Any, where: str) -> tuple[str, tuple[float, float, float]]:
    """(frame_id, (x m, y m, heading rad)) of an Odometry's pose."""
    p = msg.pose.pose
    pose = (float(p.position.x), float(p.position.y), yaw_of(p.orientation))
    if not all(math.isfinite(v) for v in pose):
        raise ReplayLogError(f"{where}: pose.pose is not finite {pose!r}")
    return str(msg.header.frame_id), pose


def trajectory_of(msg: Any, where: str) -> tuple[str, PlannedPath | None]:
    """(frame_id, the poses of an ``autoware_planning_msgs/Trajectory`` with their
    ``time_from_start`` from the first point) in the message's frame; None for < 2 points."""
    pts = list(msg.points)
    if len(pts) < 2:
        return str(msg.header.frame_id), None
    xy = np.array([[p.pose.position.x, p.pose.position.y] for p in pts], dtype=np.float64)
    yaw = np.array([yaw_of(p.pose.orientation) for p in pts])
    t = np.array([p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in pts])
    if not (np.all(np.isfinite(xy)) and np.all(np.isfinite(yaw)) and np.all(np.diff(t) >= 0)):
        raise ReplayLogError(f"{where}: Trajectory has non-finite poses or a decreasing time_from_start")
    return str(msg.header.frame_id), path_from_xy(t - t[0], xy, yaw)


def path_in_ego(path: PlannedPath, ego_pose: tuple[float, float, float]) -> PlannedPath:
    """A path given in the odometry's frame moved into the ego frame of an ego at ``ego_pose``."""
    x0, y0, h = ego_pose
    c, s = math.cos(h), math.sin(h)
    d = path.poses[:, :2] - (x0, y0)
    xy = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])
    return PlannedPath(times_s=path.times_s, poses=np.column_stack([xy, path.poses[:, 2] - h]))


def frame_path(found: Any, pose: Any, where: str) -> PlannedPath | None:
    """The matched trajectory (frame_id, path) in the ego frame: as is in ``base_link``, moved
    with the matched odometry pose (frame_id, pose) when in the odometry's frame."""
    if found is None or found[1] is None:
        return None
    fid, path = found
    if fid in EGO_FRAMES:
        return path
    if pose is None or pose[0] != fid:
        raise ReplayLogError(f"{where}: the Trajectory is in frame {fid!r}, neither base_link nor the odometry's "
                             f"({None if pose is None else pose[0]!r}): cannot place it")
    return path_in_ego(path, pose[1])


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
                         ml: tuple[list[int], list[Any]], ring_order: RingOrder,
                         paths: tuple[list[int], list[Any]] = ([], []),
                         poses: tuple[list[int], list[Any]] = ([], [])) -> Iterator[ReplayFrame]:
    """Replay frames from decoded PointCloud2 messages ``(log time ns, msg, where)`` in log order,
    with the speed and the ML outputs logged nearest to each (``(times ns, values)``, time-sorted),
    and the planned path (:func:`trajectory_of` values; ``poses``: :func:`pose_of` values) when logged.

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
                          ml_footprints=footprints, lanes=lanes, where=where,
                          path=frame_path(nearest(*paths, log_ns), nearest(*poses, log_ns), where))


__all__ = ["MATCH_TOLERANCE_S", "ML_TOPIC", "ODOMETRY", "POINTCLOUD2", "STRING", "TRAJECTORY", "TRAJECTORY_TOPIC",
           "frame_path", "frames_from_messages", "ml_of", "nearest", "path_in_ego", "pick_topic", "pointcloud2_to_cloud", "pose_of",
           "speed_of", "trajectory_of", "yaw_of"]
