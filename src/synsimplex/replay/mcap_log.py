"""MCAP / rosbag2 drive logs: ``sensor_msgs/PointCloud2`` frames read with the pure-Python
``mcap`` + ``mcap-ros2-support`` readers (no ROS installation); docs/replay.md "MCAP / rosbag2".

* ``LOG`` is an ``.mcap`` file or a rosbag2 folder holding ``.mcap`` storage files (read in name
  order). rosbag2's sqlite3 storage (``.db3``) carries no message definitions: convert it first
  (``ros2 bag convert``, storage ``mcap``).
* points: the PointCloud2 topic (``points_topic``, default: the only one in the log), fields
  ``x y z`` (FLOAT32/FLOAT64), optional ``intensity`` and ``ring``; organized clouds (NaN = no
  return) and row padding are handled. ``ring_order`` says which beam ring 0 is (Velodyne
  driver: bottom, the default; Ouster driver: ``top_down``).
* speed: ``nav_msgs/Odometry`` (``odom_topic``, default: the only one), |twist.linear| of the
  message nearest in log time within :data:`MATCH_TOLERANCE_S`; else ``--speed``.
* ML outputs (optional): a topic (``ml_topic``, default :data:`ML_TOPIC`) of JSON-encoded
  messages, or of ``std_msgs/String`` holding JSON text (easy to publish from a ROS node), each the
  JSONL frame's ``ml`` object (``{"obstacles": [...], "lanes": [...]}``, ego
  frame), matched the same way. No message near a sweep = the ML layer reported nothing there
  (every verified obstacle is then unseen: the conservative reading).

Frame time ``t`` = the cloud's ``header.stamp`` minus the first cloud's, s.
"""

from __future__ import annotations

import bisect
import json
import math
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from synsimplex.lidar.io import PointCloud, PointCloudError, RingOrder
from synsimplex.replay.log import ReplayFrame, ReplayHeader, ReplayLogError, parse_ml

ML_TOPIC = "/synsimplex/ml"
MATCH_TOLERANCE_S = 0.15
POINTCLOUD2 = ("sensor_msgs/msg/PointCloud2", "sensor_msgs/PointCloud2")
ODOMETRY = ("nav_msgs/msg/Odometry", "nav_msgs/Odometry")
STRING = ("std_msgs/msg/String", "std_msgs/String")
# sensor_msgs/PointField datatypes -> numpy
_POINTFIELD_DTYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}


def mcap_files(path: Path) -> list[Path]:
    """The storage files of a log: the file itself, or a rosbag2 folder's ``*.mcap`` in name order."""
    if path.is_file():
        return [path]
    if path.is_dir():
        files = sorted(path.glob("*.mcap"))
        if files:
            return files
        if list(path.glob("*.db3")):
            raise ReplayLogError(
                f"{path}: rosbag2 with sqlite3 storage (.db3) stores no message definitions; convert it to MCAP "
                "storage first (ros2 bag convert with storage_id: mcap)"
            )
        raise ReplayLogError(f"{path}: folder holds no .mcap file (a rosbag2 folder with MCAP storage expected)")
    raise ReplayLogError(f"log not found: {str(path)!r}")


def _topics(files: list[Path]) -> dict[str, tuple[str, str, int]]:
    """topic -> (schema name, message encoding, message count) over all files."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    out: dict[str, tuple[str, str, int]] = {}
    for f in files:
        try:
            with f.open("rb") as fh:
                summary = make_reader(fh).get_summary()
        except (McapError, OSError, ValueError, EOFError) as exc:
            raise ReplayLogError(f"{f}: not a readable MCAP file ({type(exc).__name__}: {exc})") from None
        if summary is None:
            raise ReplayLogError(f"{f}: MCAP file has no summary section (unfinished recording?); re-index it with `mcap recover`")
        counts = summary.statistics.channel_message_counts if summary.statistics else {}
        for cid, ch in summary.channels.items():
            schema = summary.schemas.get(ch.schema_id)
            name = schema.name if schema is not None else ""
            prev = out.get(ch.topic, (name, ch.message_encoding, 0))
            out[ch.topic] = (name, ch.message_encoding, prev[2] + int(counts.get(cid, 0)))
    return out


def _pick(topics: dict[str, tuple[str, str, int]], wanted: str | None, types: tuple[str, ...], what: str,
          required: bool) -> str | None:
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


class McapLog:
    """An MCAP / rosbag2 drive; iterate for frames. See the module docstring for topics."""

    def __init__(self, path: str | Path, header: ReplayHeader, *, points_topic: str | None = None,
                 odom_topic: str | None = None, ml_topic: str = ML_TOPIC, ring_order: RingOrder = "bottom_up") -> None:
        self.path = Path(path)
        self.header = header
        self.files = mcap_files(self.path)
        topics = _topics(self.files)
        self.points_topic = _pick(topics, points_topic, POINTCLOUD2, "points", required=True)
        self.odom_topic = _pick(topics, odom_topic, ODOMETRY, "odom", required=False)
        self.ml_topic = ml_topic if ml_topic in topics else None
        self.ml_kind = "json"
        if self.ml_topic is not None:
            name, encoding, _n = topics[self.ml_topic]
            if name in STRING:
                self.ml_kind = "string"
            elif encoding != "json":
                raise ReplayLogError(f"ML topic {ml_topic!r} carries {name!r} ({encoding}); expected JSON messages "
                                     "(message encoding json, or std_msgs/String holding the JSON text)")
        self._n_frames = topics[self.points_topic][2]
        self.ring_order = ring_order

    def count_frames(self) -> int:
        """PointCloud2 messages on the points topic (from the MCAP summary)."""
        return self._n_frames

    def _side_channel(self, topic: str | None, kind: str) -> tuple[list[int], list[Any]]:
        """(log times ns, values) of a small topic (``kind`` ``"odom"`` or ``"json"``), time-sorted."""
        if topic is None:
            return [], []
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory

        out = []
        for f in self.files:
            with f.open("rb") as fh:
                reader = make_reader(fh, decoder_factories=[DecoderFactory()])
                if kind == "json":
                    for k, (_s, _c, message) in enumerate(reader.iter_messages(topics=[topic])):
                        out.append((message.log_time, _ml_of(message.data, f"{f.name} message {k} on {topic}")))
                elif kind == "string":
                    for k, (_s, _c, message, msg) in enumerate(reader.iter_decoded_messages(topics=[topic])):
                        out.append((message.log_time, _ml_of(msg.data, f"{f.name} message {k} on {topic}")))
                else:
                    for k, (_s, _c, message, msg) in enumerate(reader.iter_decoded_messages(topics=[topic])):
                        out.append((message.log_time, _speed_of(msg, f"{f.name} message {k} on {topic}")))
        out.sort(key=lambda p: p[0])
        return [p[0] for p in out], [p[1] for p in out]

    def __iter__(self) -> Iterator[ReplayFrame]:
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory

        odom_t, odom_v = self._side_channel(self.odom_topic, "odom")
        ml_t, ml_v = self._side_channel(self.ml_topic, self.ml_kind)
        t0: int | None = None
        last: int | None = None
        k = 0
        for f in self.files:
            with f.open("rb") as fh:
                reader = make_reader(fh, decoder_factories=[DecoderFactory()])
                for _schema, _channel, message, msg in reader.iter_decoded_messages(topics=[self.points_topic]):
                    where = f"{f.name} message {k} on {self.points_topic}"
                    k += 1
                    stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
                    t0 = stamp if t0 is None else t0
                    if last is not None and stamp <= last:
                        raise ReplayLogError(f"{where}: header.stamp must increase from sweep to sweep "
                                             f"({stamp} ns after {last} ns)")
                    last = stamp
                    cloud = pointcloud2_to_cloud(msg, where, self.ring_order)
                    speed = _nearest(odom_t, odom_v, message.log_time)
                    ml = _nearest(ml_t, ml_v, message.log_time)
                    footprints, lanes = ml if ml is not None else ((), None)
                    yield ReplayFrame(t_s=(stamp - t0) / 1e9, cloud=cloud, speed_mps=speed,
                                      ml_footprints=footprints, lanes=lanes, where=where)


def _ml_of(data: bytes, where: str) -> Any:
    try:
        doc = json.loads(data)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ReplayLogError(f"{where}: ML message is not valid JSON ({exc})") from None
    return parse_ml(doc, where)


def _speed_of(msg: Any, where: str) -> float:
    twist = msg.twist.twist.linear
    v = math.hypot(float(twist.x), float(twist.y))
    if not math.isfinite(v):
        raise ReplayLogError(f"{where}: twist.twist.linear is not finite ({twist.x!r}, {twist.y!r})")
    return v


def _nearest(times: list[int], values: list[Any], t_ns: int) -> Any:
    """The value logged nearest to ``t_ns`` within :data:`MATCH_TOLERANCE_S`, else None."""
    if not times:
        return None
    i = bisect.bisect_left(times, t_ns)
    best = min((j for j in (i - 1, i) if 0 <= j < len(times)), key=lambda j: abs(times[j] - t_ns))
    return values[best] if abs(times[best] - t_ns) <= MATCH_TOLERANCE_S * 1e9 else None


__all__ = ["MATCH_TOLERANCE_S", "ML_TOPIC", "McapLog", "mcap_files", "pointcloud2_to_cloud"]
