"""``synsimplex play LOG``: a recorded drive (JSONL, MCAP, rosbag2, ROS 1 bag) published on the
node's default topics at its recorded rate (docs/ros2.md "Playing a log"), so the node can run
against any drive without a ROS installation.

Per frame, in this order and all with the frame's stamp (the first frame's wall time + the
recorded offset, so the recorded spacing is kept at any ``rate``): the odometry (speed), the ML
objects as PredictedObjects (none logged = an empty list: the ML saw nothing), the ML JSON (lanes,
with its ``stamp``), the planned path as a Trajectory (when logged), the ML's command ("keeps
driving" at the logged speed, as replay assumes), then the cloud as PointCloud2 (ring 0 = the
bottom beam, the node's default ``--ring-order``).
"""

from __future__ import annotations

import json
import time
from typing import Any, Iterable

import numpy as np

from synsimplex.lidar.io import PointCloud
from synsimplex.replay.log import ReplayFrame, ReplayHeader
from synsimplex.ros2 import convert
from synsimplex.ros2.cloud import cloud_message
from synsimplex.ros2.params import INPUTS, NodeParams

CHANNELS = ("odom", "objects", "ml", "trajectory", "control_in", "points")


def bottom_up(cloud: PointCloud, n_beams: int) -> PointCloud:
    """The cloud with ring 0 = the bottom beam (a ``top_down`` ring renumbered)."""
    if cloud.ring is None or cloud.ring_order == "bottom_up":
        return cloud
    ring = (n_beams - 1 - np.asarray(cloud.ring, dtype=np.int64)).astype(np.int32)
    return PointCloud(xyz=cloud.xyz, intensity=cloud.intensity, ring=ring, ring_order="bottom_up", source=cloud.source)


def ml_text(frame: ReplayFrame, stamp_ns: int) -> str:
    """The frame's lanes as the node's ML JSON (obstacles go as PredictedObjects)."""
    doc: dict[str, Any] = {"stamp": {"sec": stamp_ns // 1_000_000_000, "nanosec": stamp_ns % 1_000_000_000}}
    if frame.lanes:
        doc["lanes"] = [{"role": r, "left": a.tolist(), "right": b.tolist()} for r, (a, b) in frame.lanes.items()]
    return json.dumps(doc)


class Player:
    """Writers for the chosen ``channels`` on the node's topics (``params``)."""

    def __init__(self, bus: Any, params: NodeParams, header: ReplayHeader, channels: Iterable[str] = CHANNELS) -> None:
        types = {n: ty for n, _t, ty in INPUTS}
        self.channels = tuple(c for c in CHANNELS if c in set(channels))
        self.bus, self.params, self.header = bus, params, header
        self.writers = {c: bus.writer(params.topic(c), types[c], depth=100) for c in self.channels}

    def wait_for_subscribers(self, timeout_s: float) -> list[str]:
        """Wait (bounded) until every writer has a subscriber; returns the topics still without."""
        end = time.monotonic() + timeout_s
        while True:
            missing = [self.params.topic(c) for c, w in self.writers.items() if not w.get_matched_subscriptions()]
            if not missing or time.monotonic() >= end:
                return missing
            time.sleep(0.05)

    def publish(self, frame: ReplayFrame, stamp_ns: int) -> None:
        w = self.writers
        v = frame.speed_mps
        if "odom" in w and v is not None:
            w["odom"].write(convert.odometry_msg(stamp_ns, v))
        if "objects" in w:
            w["objects"].write(convert.predicted_objects_msg(stamp_ns, frame.ml_footprints or ()))
        if "ml" in w:
            w["ml"].write(convert.string_msg(ml_text(frame, stamp_ns)))
        if "trajectory" in w and frame.path is not None:
            w["trajectory"].write(convert.trajectory_msg(stamp_ns, frame.path, v or 0.0))
        if "control_in" in w:
            w["control_in"].write(convert.keep_driving_msg(stamp_ns, v or 0.0))
        if "points" in w:
            cloud = bottom_up(frame.cloud, self.header.spec.n_beams)
            w["points"].write(cloud_message(cloud, stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000))

    def play(self, frames: Iterable[ReplayFrame], rate: float, stop: Any = None) -> int:
        """Publish every frame at its recorded time / ``rate``; returns the number published."""
        start, base_ns, t0, n = time.monotonic(), time.time_ns(), None, 0
        for frame in frames:
            if stop is not None and stop.is_set():
                break
            t0 = frame.t_s if t0 is None else t0
            delay = start + (frame.t_s - t0) / rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            self.publish(frame, base_ns + int(round((frame.t_s - t0) * 1e9)))
            n += 1
        return n

    def finish(self, timeout_s: float = 5.0) -> None:
        """Wait (bounded) until the subscribers have the last messages, then leave the bus."""
        for w in self.writers.values():
            try:
                w.wait_for_acks(int(timeout_s * 1e9))
            except Exception:  # no reliable reader to wait for
                pass
        self.bus.close()


__all__ = ["CHANNELS", "Player", "bottom_up", "ml_text"]
