"""Simulated LiDAR on a road with a grade change (docs/detectability.md, "Roads with a grade or a
crest"): the ground is flat (z = −H) out to a horizontal distance ``change_at_m`` from the sensor and
then rises (grade change up: the foot of a hill) or falls (a crest) with ``slope`` (Δz/Δρ),
symmetric about the sensor (every azimuth sees the same profile). Boxes come from
``raycast.Box``; the boxes are cast by ``raycast.cast(..., ground=False)`` and the ground by the
closed-form ray/profile intersection below, the nearer return wins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from synsimplex.lidar.io import PointCloud
from synsimplex.lidar.raycast import GROUND_HIT, NO_HIT, Box, RayCast, RaycastError, beam_directions, cast
from synsimplex.lidar.sensors import LidarSpec


@dataclass(frozen=True)
class GradeChange:
    """Ground z(ρ) = −H + slope·max(0, ρ − change_at_m) (m, sensor frame; ρ horizontal range).

    Attributes:
        change_at_m: horizontal distance of the grade change from the sensor, m (≥ 0).
        slope: grade beyond it, Δz/Δρ (> 0 rising, < 0 falling: a crest), |slope| < 1.
    """

    change_at_m: float
    slope: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.change_at_m) and self.change_at_m >= 0.0):
            raise RaycastError(f"GradeChange.change_at_m must be finite and >= 0, got {self.change_at_m!r}")
        if not (math.isfinite(self.slope) and abs(self.slope) < 1.0):
            raise RaycastError(f"GradeChange.slope must be finite with |slope| < 1, got {self.slope!r}")

    def ground_z(self, rho_m: np.ndarray | float, mount_height_m: float) -> np.ndarray:
        """Ground height (sensor frame, m) at horizontal range ``rho_m``."""
        return -mount_height_m + self.slope * np.maximum(0.0, np.asarray(rho_m, dtype=np.float64) - self.change_at_m)


def _ground_slant(spec: LidarSpec, road: GradeChange) -> np.ndarray:
    """(R,) slant range of every beam's ground return on the profile (inf: none within range)."""
    h = float(spec.mount_height_m)
    beta = np.asarray(spec.inclinations, dtype=np.float64)
    sin_b, cos_b = np.sin(beta), np.cos(beta)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_flat = np.where(sin_b < 0, h / -sin_b, np.inf)
        flat_ok = t_flat * cos_b <= road.change_at_m
        t_slope = (h + road.slope * road.change_at_m) / (road.slope * cos_b - sin_b)
        slope_ok = (t_slope > 0) & (t_slope * cos_b >= road.change_at_m)
    t = np.where(flat_ok, t_flat, np.where(slope_ok, t_slope, np.inf))
    return np.where((t >= spec.min_range_m) & (t <= spec.max_range_m), t, np.inf)


def cast_on_road(spec: LidarSpec, boxes: Sequence[Box], road: GradeChange) -> RayCast:
    """Noise-free cast of ``boxes`` over the ``road`` profile (range-image layout, as ``cast``)."""
    if not isinstance(road, GradeChange):
        raise RaycastError(f"cast_on_road needs a GradeChange, got {type(road).__name__}")
    rc = cast(spec, boxes, ground=False)
    t_ground = _ground_slant(spec, road)[:, None] * np.ones((1, spec.n_cols))
    box_range = np.where(rc.hit_id >= 0, rc.range_m, np.inf)
    use_ground = t_ground < box_range
    range_m = np.where(use_ground, np.where(np.isfinite(t_ground), t_ground, 0.0), rc.range_m)
    hit = np.where(use_ground, np.where(np.isfinite(t_ground), GROUND_HIT, NO_HIT), rc.hit_id).astype(np.int32)
    range_m = np.where(hit == NO_HIT, 0.0, range_m)
    return RayCast(range_m=range_m, hit_id=hit, xyz=beam_directions(spec) * range_m[..., None])


def simulate_on_road(spec: LidarSpec, boxes: Sequence[Box], road: GradeChange) -> PointCloud:
    """:func:`cast_on_road` as a point cloud (ring = row, ``top_down``)."""
    rc = cast_on_road(spec, boxes, road)
    rows, cols = np.nonzero(rc.hit_id != NO_HIT)
    return PointCloud(xyz=rc.xyz[rows, cols].astype(np.float32), ring=rows.astype(np.int32), ring_order="top_down",
                      source=f"road:{spec.name}")


def box_on_road(spec: LidarSpec, road: GradeChange, x_m: float, y_m: float, length_m: float, width_m: float,
                height_m: float) -> Box:
    """A box facing the sensor along +x with its near face at ``x_m`` (m), standing on the road:
    its bottom at the ground height under the near face, ``height_m`` above it."""
    z0 = float(road.ground_z(math.hypot(x_m, y_m), spec.mount_height_m))
    return Box((x_m + 0.5 * length_m, y_m, z0 + 0.5 * height_m), (length_m, width_m, height_m))


__all__ = ["GradeChange", "box_on_road", "cast_on_road", "simulate_on_road"]
