"""Replay of a recorded drive: the safety layer open-loop over logged LiDAR frames
(docs/design.md "Contracts" — "Replay of a recorded drive"; docs/replay.md).

* :mod:`.log` — the frame / header value types and the checks of the ML fields (shared by readers).
* :mod:`.jsonl` — the JSON Lines log reader (the contract's format).
* :mod:`.mcap_log` — MCAP / rosbag2 (MCAP storage) reader: ``sensor_msgs/PointCloud2``, optional
  ``nav_msgs/Odometry`` speed and a JSON ML topic.
* :mod:`.rosbag_log` — the same for rosbag2 sqlite3 (``.db3``) bags and ROS 1 ``.bag`` files (``rosbags``).
* :mod:`.pointcloud2` — what both share: PointCloud2 decoding, topic choice, side-channel matching.
* :mod:`.runner` — :class:`ReplayRunner`: one :class:`~synsimplex.safety.SafetyLayer` step per frame.
* :mod:`.foxglove` — the Foxglove MCAP writer (point cloud, obstacles by zone/coverage, decisions).
"""

from synsimplex.replay.log import ReplayFrame, ReplayHeader, ReplayLogError, SensorToEgo, Vehicle
from synsimplex.replay.runner import FrameResult, ReplayConfig, ReplayRunner

__all__ = [
    "FrameResult",
    "ReplayConfig",
    "ReplayFrame",
    "ReplayHeader",
    "ReplayLogError",
    "ReplayRunner",
    "SensorToEgo",
    "Vehicle",
]
