"""The node's inputs and outputs recorded to MCAP, ROS 2 profile (``cdr`` messages with
``ros2msg`` schemas from :mod:`.msgdefs`): readable by ``synsimplex replay`` (PointCloud2,
Odometry, the ML String, the Trajectory), by Foxglove and by ``ros2 bag`` (docs/ros2.md
"Recording")."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from synsimplex.ros2.msgdefs import msgdef


class McapRecorder:
    """Append messages (already-built DDS samples) to an MCAP file; :meth:`close` finishes it."""

    def __init__(self, path: str | Path) -> None:
        from mcap.writer import Writer

        self.path = Path(path)
        self._fh = self.path.open("wb")
        self._writer = Writer(self._fh)
        self._writer.start(profile="ros2", library="synsimplex")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._seq = 0

    def write(self, topic: str, ros_name: str, sample: Any, log_ns: int, publish_ns: int | None = None) -> None:
        if ros_name not in self._schemas:
            self._schemas[ros_name] = self._writer.register_schema(ros_name, "ros2msg", msgdef(ros_name).encode())
        if topic not in self._channels:
            self._channels[topic] = self._writer.register_channel(topic, "cdr", self._schemas[ros_name])
        self._seq += 1
        self._writer.add_message(self._channels[topic], log_time=int(log_ns), data=sample.serialize(),
                                 publish_time=int(publish_ns if publish_ns is not None else log_ns), sequence=self._seq)

    def close(self) -> None:
        if self._fh is not None:
            self._writer.finish()
            self._fh.close()
            self._fh = None


__all__ = ["McapRecorder"]
