"""The DDS side: one participant on ``ROS_DOMAIN_ID``, readers and writers on ROS 2 topic names
with ROS 2 type names (docs/ros2.md "Wire compatibility", "QoS"). Cyclone DDS' own configuration
(``CYCLONEDDS_URI``: interfaces, peers) applies as for any ROS 2 node with rmw_cyclonedds.
"""

from __future__ import annotations

import os
from typing import Any

from synsimplex.ros2.idl import dds_topic_name, idl_type
from synsimplex.ros2.params import ParamsError

ROS_DOMAIN_MAX = 232  # ROS 2's largest usable domain id (the UDP port formula)


def ros_domain_id() -> int:
    """``ROS_DOMAIN_ID`` (default 0), checked to be 0..232."""
    raw = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if not raw:
        return 0
    if not raw.isdigit() or int(raw) > ROS_DOMAIN_MAX:
        raise ParamsError(f"ROS_DOMAIN_ID must be an integer 0..{ROS_DOMAIN_MAX}, got {raw!r}")
    return int(raw)


def message_class(ros_name: str) -> type:
    """The DDS type of a message: the PointCloud2 fast path for clouds, the generated one else."""
    if ros_name == "sensor_msgs/msg/PointCloud2":
        from synsimplex.ros2.cloud import PointCloud2

        return PointCloud2
    return idl_type(ros_name)


def _qos(reliable: bool, depth: int) -> Any:
    from cyclonedds.core import Policy, Qos

    rel = Policy.Reliability.Reliable(max_blocking_time=100_000_000) if reliable else Policy.Reliability.BestEffort
    return Qos(rel, Policy.History.KeepLast(depth), Policy.Durability.Volatile)


class Bus:
    """A DDS participant with ROS 2-named endpoints; :meth:`close` leaves the bus."""

    def __init__(self, domain_id: int | None = None) -> None:
        from cyclonedds.domain import DomainParticipant

        self.domain_id = ros_domain_id() if domain_id is None else domain_id
        self.dp = DomainParticipant(self.domain_id)
        self._topics: dict[str, Any] = {}

    def _topic(self, topic: str, ros_name: str) -> Any:
        from cyclonedds.topic import Topic

        if topic not in self._topics:
            self._topics[topic] = Topic(self.dp, dds_topic_name(topic), message_class(ros_name))
        return self._topics[topic]

    def reader(self, topic: str, ros_name: str, *, reliable: bool = True, depth: int = 100) -> Any:
        from cyclonedds.sub import DataReader

        return DataReader(self.dp, self._topic(topic, ros_name), qos=_qos(reliable, depth))

    def writer(self, topic: str, ros_name: str, *, reliable: bool = True, depth: int = 10) -> Any:
        from cyclonedds.pub import DataWriter

        return DataWriter(self.dp, self._topic(topic, ros_name), qos=_qos(reliable, depth))

    def close(self) -> None:
        """Delete the participant and every endpoint (the peers see them leave)."""
        dp, self.dp = self.dp, None
        self._topics.clear()
        if dp is not None:
            dp.__del__()


__all__ = ["Bus", "message_class", "ros_domain_id"]
