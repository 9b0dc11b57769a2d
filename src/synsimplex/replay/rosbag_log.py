"""rosbag2 drives with sqlite3 storage (``.db3``) and ROS 1 ``.bag`` files, read with the pure-Python
``rosbags`` library (no ROS installation); docs/replay.md "MCAP / rosbag2".

The same topics and rules as the MCAP reader (:mod:`.mcap_log`): ``sensor_msgs/PointCloud2`` frames
(``points_topic``, default: the only one), the speed from ``nav_msgs/Odometry`` (``odom_topic``),
the ML outputs from a ``std_msgs/String`` topic holding the JSONL frame's ``ml`` object as JSON text
(``ml_topic``), each matched to the sweep logged nearest in time. A ``.db3`` bag does not store its
message definitions: the standard ones above are taken from ``rosbags``' ROS 2 Humble type store
(the definitions of these three messages have not changed across ROS 2 releases); a ROS 1 bag
carries its own.
"""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

from synsimplex.lidar.io import RingOrder
from synsimplex.replay.log import ReplayFrame, ReplayHeader, ReplayLogError, checked_rings, decoder_errors, max_box_extent_m
from synsimplex.replay.pointcloud2 import ML_TOPIC, ODOMETRY, POINTCLOUD2, STRING, frames_from_messages, ml_of, pick_topic, speed_of


def is_rosbag(path: Path) -> bool:
    """A ROS 1 ``.bag`` file, or a rosbag2 folder whose storage is sqlite3 (``*.db3``, no ``*.mcap``)."""
    if path.is_file():
        return path.suffix.lower() == ".bag"
    return path.is_dir() and any(path.glob("*.db3")) and not any(path.glob("*.mcap"))


class RosbagLog:
    """A ``.db3`` rosbag2 folder or a ROS 1 ``.bag``; iterate for frames (module docstring)."""

    def __init__(self, path: str | Path, header: ReplayHeader, *, points_topic: str | None = None,
                 odom_topic: str | None = None, ml_topic: str = ML_TOPIC, ring_order: RingOrder = "bottom_up") -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise ReplayLogError(f"log not found: {str(self.path)!r}")
        self.header = header
        self.ring_order = ring_order
        with self._reader() as reader:
            topics = {t: (info.msgtype or "", "cdr", int(info.msgcount)) for t, info in reader.topics.items()}
        self.points_topic = pick_topic(topics, points_topic, POINTCLOUD2, "points", required=True)
        self.odom_topic = pick_topic(topics, odom_topic, ODOMETRY, "odom", required=False)
        self.ml_topic = ml_topic if ml_topic in topics else None
        if self.ml_topic is not None and topics[self.ml_topic][0] not in STRING:
            raise ReplayLogError(f"ML topic {ml_topic!r} carries {topics[ml_topic][0]!r}; expected std_msgs/String "
                                 "holding the JSON text")
        self._n_frames = topics[self.points_topic][2]

    @contextmanager
    def _reader(self) -> Iterator[Any]:
        from rosbags.highlevel import AnyReader, AnyReaderError
        from rosbags.typesys import Stores, get_typestore

        try:
            with decoder_errors(self.path, "rosbag"), \
                    AnyReader([self.path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
                yield reader
        except (AnyReaderError, OSError) as exc:  # OSError: a rosbag2 folder without its metadata.yaml
            raise ReplayLogError(f"{self.path}: not a readable rosbag ({exc})") from None

    def count_frames(self) -> int:
        """PointCloud2 messages on the points topic (from the bag's index)."""
        return self._n_frames

    def _messages(self, topic: str) -> Iterator[tuple[int, Any, str]]:
        """(log time ns, decoded message, where) of one topic, in log order."""
        with self._reader() as reader:
            connections = [c for c in reader.connections if c.topic == topic]
            for k, (connection, log_ns, raw) in enumerate(reader.messages(connections=connections)):
                where = f"{self.path.name} message {k} on {topic}"
                try:
                    msg = reader.deserialize(raw, connection.msgtype)
                except Exception as exc:  # rosbags raises several types for a corrupt message
                    raise ReplayLogError(f"{where}: cannot decode {connection.msgtype} ({type(exc).__name__}: {exc})") from None
                yield int(log_ns), msg, where

    def _side_channel(self, topic: str | None, decode: Any) -> tuple[list[int], list[Any]]:
        if topic is None:
            return [], []
        pairs = sorted(((t, decode(msg, where)) for t, msg, where in self._messages(topic)), key=lambda p: p[0])
        return [p[0] for p in pairs], [p[1] for p in pairs]

    def __iter__(self) -> Iterator[ReplayFrame]:
        odom = self._side_channel(self.odom_topic, speed_of)
        extent = max_box_extent_m(self.header.spec)
        ml = self._side_channel(self.ml_topic, lambda msg, where: ml_of(msg.data, where, max_extent_m=extent))
        return checked_rings(frames_from_messages(self._messages(self.points_topic), odom, ml, self.ring_order),
                             self.header.spec)


__all__ = ["ML_TOPIC", "RosbagLog", "is_rosbag"]
