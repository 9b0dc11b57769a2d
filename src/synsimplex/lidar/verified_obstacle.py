"""The verified obstacle, one value type (docs/design.md §"LiDAR safety perception"): what the
detector (:mod:`synsimplex.lidar.obstacles`) makes of a cluster and what the annotation matching
(:mod:`synsimplex.lidar.annotated_boxes`), the safety layer and the ``detect`` contract read.

On its own so that both of those modules import it from below: ``obstacles.py`` re-exports the
annotation names, and ``annotated_boxes.py`` needs only this type, not the detector.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient


@dataclass(frozen=True, eq=False)
class Obstacle:
    """One verified obstacle in the sensor frame.

    Attributes:
        footprint: convex hull of the returns' (x, y), m (valid, area > 0).
        z_min_m, z_max_m: lowest / highest return height, m (sensor frame).
        n_points: number of returns (range-image pixels).
        closest_point: (x, y, z) of the return nearest to the sensor horizontally, m.
        distance_m: horizontal distance sensor → closest return, m.
        points: (M, 3) float32 returns, m.
        label: the cluster label in the range image.
    """

    footprint: Polygon
    z_min_m: float
    z_max_m: float
    n_points: int
    closest_point: tuple[float, float, float]
    distance_m: float
    points: np.ndarray
    label: int

    def to_dict(self) -> dict[str, Any]:
        """The ``synsimplex detect --json`` obstacle record (docs/design.md "Contracts"): footprint
        vertices counter-clockwise, not repeating the first one."""
        ring = orient(self.footprint, 1.0).exterior.coords[:-1]
        return {
            "footprint": [[round(float(x), 4), round(float(y), 4)] for x, y in ring],
            "z_min": round(self.z_min_m, 4),
            "z_max": round(self.z_max_m, 4),
            "points": self.n_points,
            "distance": round(self.distance_m, 4),
        }


__all__ = ["Obstacle"]
