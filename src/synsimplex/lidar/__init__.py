"""Verifiable LiDAR perception (docs/design.md §"LiDAR safety perception").

Pipeline: :func:`read_points` → :func:`project` (range image) → :func:`ground_mask` →
:func:`label_clusters` → :func:`extract_obstacles`, wrapped by :class:`LidarDetector`.

Importing ``synsimplex.lidar`` is cheap: the names below are loaded on first use (numba kernels
and shapely are only imported when a pipeline module is).
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "LidarSpec": "sensors",
    "SpecError": "sensors",
    "get_sensor": "sensors",
    "preset_names": "sensors",
    "PointCloud": "io",
    "PointCloudError": "io",
    "read_points": "io",
    "from_carla_buffer": "io",
    "RangeImage": "range_image",
    "project": "range_image",
    "ground_mask": "ground",
    "label_clusters": "clustering",
    "Obstacle": "obstacles",
    "extract_obstacles": "obstacles",
    "DetectorConfig": "pipeline",
    "Detection": "pipeline",
    "LidarDetector": "pipeline",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'synsimplex.lidar' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"synsimplex.lidar.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
