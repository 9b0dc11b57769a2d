"""MCAP / rosbag2 drive logs: ``sensor_msgs/PointCloud2`` frames read with the pure-Python
``mcap`` + ``mcap-ros2-support`` readers (no ROS installation); docs/replay.md "MCAP / rosbag2".

* ``LOG`` is an ``.mcap`` file or a rosbag2 folder holding ``.mcap`` storage files (read in name
  order). rosbag2's sqlite3 storage (``.db3``) and ROS 1 ``.bag`` files: :mod:`.rosbag_log`.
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

from pathlib import Path
from typing import Any, Iterator

from synsimplex.lidar.io import RingOrder
from synsimplex.replay.log import ReplayFrame, ReplayHeader, ReplayLogError, checked_rings, decoder_errors, max_box_extent_m
from synsimplex.replay.pointcloud2 import (  # noqa: F401  (MATCH_TOLERANCE_S, pointcloud2_to_cloud: re-exported)
    MATCH_TOLERANCE_S, ML_TOPIC, ODOMETRY, POINTCLOUD2, STRING, frames_from_messages, ml_of, pick_topic, pointcloud2_to_cloud, speed_of,
)
from synsimplex.replay.pointcloud2 import TRAJECTORY, TRAJECTORY_TOPIC, pose_of, trajectory_of  # issue 22: the planned path


def mcap_files(path: Path) -> list[Path]:
    """The storage files of a log: the file itself, or a rosbag2 folder's ``*.mcap`` in name order."""
    if path.is_file():
        return [path]
    if path.is_dir():
        files = sorted(path.glob("*.mcap"))
        if files:
            return files
        raise ReplayLogError(f"{path}: folder holds no .mcap file (a rosbag2 folder with MCAP storage expected)")
    raise ReplayLogError(f"log not found: {str(path)!r}")


def _topics(files: list[Path]) -> dict[str, tuple[str, str, int]]:
    """topic -> (schema name, message encoding, message count) over all files."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    out: dict[str, tuple[str, str, int]] = {}
    for f in files:
        try:
            with f.open("rb") as fh, decoder_errors(f, "MCAP file"):
                summary = make_reader(fh).get_summary()
        except (McapError, OSError) as exc:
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


class McapLog:
    """An MCAP / rosbag2 drive; iterate for frames. See the module docstring for topics."""

    def __init__(self, path: str | Path, header: ReplayHeader, *, points_topic: str | None = None,
                 odom_topic: str | None = None, ml_topic: str = ML_TOPIC, ring_order: RingOrder = "bottom_up") -> None:
        self.path = Path(path)
        self.header = header
        self.files = mcap_files(self.path)
        topics = _topics(self.files)
        self.points_topic = pick_topic(topics, points_topic, POINTCLOUD2, "points", required=True)
        self.odom_topic = pick_topic(topics, odom_topic, ODOMETRY, "odom", required=False)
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
        # the planned path (issue 22; additive): Autoware's Trajectory topic, when logged
        self.path_topic = TRAJECTORY_TOPIC if topics.get(TRAJECTORY_TOPIC, ("",))[0] in TRAJECTORY else None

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
        extent = max_box_extent_m(self.header.spec)
        for f in self.files:
            with f.open("rb") as fh, decoder_errors(f, "MCAP file"):
                reader = make_reader(fh, decoder_factories=[DecoderFactory()])
                if kind == "json":
                    for k, (_s, _c, message) in enumerate(reader.iter_messages(topics=[topic])):
                        out.append((message.log_time, ml_of(message.data, f"{f.name} message {k} on {topic}", max_extent_m=extent)))
                elif kind == "string":
                    for k, (_s, _c, message, msg) in enumerate(reader.iter_decoded_messages(topics=[topic])):
                        out.append((message.log_time, ml_of(msg.data, f"{f.name} message {k} on {topic}", max_extent_m=extent)))
                else:
                    for k, (_s, _c, message, msg) in enumerate(reader.iter_decoded_messages(topics=[topic])):
                        out.append((message.log_time, speed_of(msg, f"{f.name} message {k} on {topic}")))
        out.sort(key=lambda p: p[0])
        return [p[0] for p in out], [p[1] for p in out]

    def _clouds(self) -> Iterator[tuple[int, Any, str]]:
        """(log time ns, decoded PointCloud2, where) of the points topic, file by file."""
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory

        k = 0
        for f in self.files:
            with f.open("rb") as fh, decoder_errors(f, "MCAP file"):
                reader = make_reader(fh, decoder_factories=[DecoderFactory()])
                for _schema, _channel, message, msg in reader.iter_decoded_messages(topics=[self.points_topic]):
                    yield message.log_time, msg, f"{f.name} message {k} on {self.points_topic}"
                    k += 1

    def __iter__(self) -> Iterator[ReplayFrame]:
        frames = frames_from_messages(self._clouds(), self._side_channel(self.odom_topic, "odom"),
                                      self._side_channel(self.ml_topic, self.ml_kind), self.ring_order,
                                      *self._path_channels())
        return checked_rings(frames, self.header.spec)

    def _path_channels(self) -> tuple[tuple[list[int], list[Any]], tuple[list[int], list[Any]]]:
        """(trajectories, odometry poses) as (log times ns, values), time-sorted; both empty when
        no Trajectory is logged (issue 22: the planned path)."""
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory

        out: dict[str, list[tuple[int, Any]]] = {"trajectory": [], "pose": []}
        if self.path_topic is None:
            return ([], []), ([], [])
        decode = {"trajectory": (self.path_topic, trajectory_of), "pose": (self.odom_topic, pose_of)}
        for f in self.files:
            for kind, (topic, fn) in decode.items():
                if topic is None:
                    continue
                with f.open("rb") as fh, decoder_errors(f, "MCAP file"):
                    reader = make_reader(fh, decoder_factories=[DecoderFactory()])
                    for k, (_s, _c, message, msg) in enumerate(reader.iter_decoded_messages(topics=[topic])):
                        out[kind].append((message.log_time, fn(msg, f"{f.name} message {k} on {topic}")))
        pairs = [sorted(out[k], key=lambda p: p[0]) for k in ("trajectory", "pose")]
        return tuple(([p[0] for p in v], [p[1] for p in v]) for v in pairs)  # type: ignore[return-value]


__all__ = ["MATCH_TOLERANCE_S", "ML_TOPIC", "McapLog", "mcap_files", "pointcloud2_to_cloud"]
