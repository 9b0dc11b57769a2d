"""Point-cloud container and readers (KITTI .bin, nuScenes .pcd.bin, PCD, .npy, CARLA buffers).

All readers return a :class:`PointCloud` in the sensor frame of the file (x, y, z as stored,
metres), except CARLA buffers, whose left-handed y axis is flipped to the right-handed
convention (x forward, y left, z up).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np


class PointCloudError(ValueError):
    """Invalid point data; the message names the field and the offending value."""


@dataclass(frozen=True)
class PointCloud:
    """Points of one LiDAR sweep in the sensor frame.

    Attributes:
        xyz: (N, 3) float32 coordinates, m.
        intensity: (N,) float32 or None.
        ring: (N,) int32 laser index as stored, or None (then projection bins by inclination).
        ring_order: ``"bottom_up"`` when ring 0 is the lowest beam (nuScenes), ``"top_down"``
            when ring 0 is the highest beam (= range-image row, as the ray-caster emits).
        source: file name or generator, for messages.
    """

    xyz: np.ndarray
    intensity: np.ndarray | None = None
    ring: np.ndarray | None = None
    ring_order: Literal["bottom_up", "top_down"] = "bottom_up"
    source: str = ""

    def __len__(self) -> int:
        return int(self.xyz.shape[0])
