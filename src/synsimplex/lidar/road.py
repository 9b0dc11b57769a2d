"""Simulated LiDAR on a road that is not flat (docs/detectability.md, "Road model"; issue 18): a
piecewise-linear profile z(ρ) through the ego's ground contact (0, −H), symmetric about the sensor
(every azimuth sees the same profile): a constant relative grade or a pitched sensor (one slope
from ρ = 0), a crest (the slope falls at a knot), a sag (it rises), or any sequence of them.
:class:`GradeChange` is the one-knot case (flat, then a slope). Boxes come from ``raycast.Box``;
they are cast by ``raycast.cast(..., ground=False)`` and the ground by the closed-form ray/profile
intersection below, the nearer return wins. (A pitched sensor is modelled by its road slope; its
obstacle faces stay vertical in the sensor frame, a ≤ 0.5° tilt the analysis neglects.)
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


    def profile(self) -> "RoadProfile":
        """The same road as a :class:`RoadProfile`."""
        return RoadProfile((self.change_at_m,), (0.0, self.slope))


@dataclass(frozen=True)
class RoadProfile:
    """Ground z(ρ) (sensor frame, m): −H at ρ = 0, slope ``slopes[0]`` (Δz/Δρ) up to ``knots_m[0]``,
    ``slopes[1]`` up to ``knots_m[1]``, …, the last slope beyond the last knot.

    Attributes:
        knots_m: increasing horizontal distances (m, > 0) where the slope changes (may be empty).
        slopes: len(knots_m) + 1 slopes, each |s| < 1.
    """

    knots_m: tuple[float, ...]
    slopes: tuple[float, ...]

    def __post_init__(self) -> None:
        k = tuple(float(v) for v in self.knots_m)
        s = tuple(float(v) for v in self.slopes)
        if any(not (math.isfinite(v) and v > 0.0) for v in k) or any(b <= a for a, b in zip(k, k[1:])):
            raise RaycastError(f"RoadProfile.knots_m must be finite, > 0 and increasing, got {self.knots_m!r}")
        if len(s) != len(k) + 1 or any(not (math.isfinite(v) and abs(v) < 1.0) for v in s):
            raise RaycastError(f"RoadProfile.slopes must be len(knots_m) + 1 values with |s| < 1, got {self.slopes!r}")
        object.__setattr__(self, "knots_m", k)
        object.__setattr__(self, "slopes", s)

    @classmethod
    def constant(cls, slope: float) -> "RoadProfile":
        """One slope from the ego on (a constant relative grade, or a pitched sensor)."""
        return cls((), (float(slope),))

    def _segments(self, mount_height_m: float) -> list[tuple[float, float, float, float]]:
        """(ρ_start, ρ_end, z_start, slope) of every piece."""
        edges = (0.0, *self.knots_m, math.inf)
        z, out = -float(mount_height_m), []
        for a, b, s in zip(edges[:-1], edges[1:], self.slopes):
            out.append((a, b, z, s))
            if math.isfinite(b):
                z += s * (b - a)
        return out

    def ground_z(self, rho_m: np.ndarray | float, mount_height_m: float) -> np.ndarray:
        """Ground height (sensor frame, m) at horizontal range ``rho_m``."""
        rho = np.asarray(rho_m, dtype=np.float64)
        out = np.zeros_like(rho)
        for a, b, z0, s in self._segments(mount_height_m):
            inside = (rho >= a) & (rho < b)
            out = np.where(inside, z0 + s * (rho - a), out)
        return out


def _ground_slant(spec: LidarSpec, road: "GradeChange | RoadProfile") -> np.ndarray:
    """(R,) slant range of every beam's ground return on the profile (inf: none within range):
    the nearest piece the ray meets inside its own ρ interval."""
    prof = road.profile() if isinstance(road, GradeChange) else road
    beta = np.asarray(spec.inclinations, dtype=np.float64)
    sin_b, cos_b = np.sin(beta), np.cos(beta)
    t = np.full(beta.shape, np.inf)
    for a, b, z0, s in prof._segments(spec.mount_height_m):
        with np.errstate(divide="ignore", invalid="ignore"):
            # t·sinβ = z0 + s·(t·cosβ − a)
            tk = (z0 - s * a) / (sin_b - s * cos_b)
            rho = tk * cos_b
            ok = (tk > 0) & (rho >= a) & (rho <= b)
        t = np.where(ok & (tk < t), tk, t)
    return np.where((t >= spec.min_range_m) & (t <= spec.max_range_m), t, np.inf)


def cast_on_road(spec: LidarSpec, boxes: Sequence[Box], road: "GradeChange | RoadProfile") -> RayCast:
    """Noise-free cast of ``boxes`` over the ``road`` profile (range-image layout, as ``cast``)."""
    if not isinstance(road, (GradeChange, RoadProfile)):
        raise RaycastError(f"cast_on_road needs a GradeChange or a RoadProfile, got {type(road).__name__}")
    rc = cast(spec, boxes, ground=False)
    t_ground = _ground_slant(spec, road)[:, None] * np.ones((1, spec.n_cols))
    box_range = np.where(rc.hit_id >= 0, rc.range_m, np.inf)
    use_ground = t_ground < box_range
    range_m = np.where(use_ground, np.where(np.isfinite(t_ground), t_ground, 0.0), rc.range_m)
    hit = np.where(use_ground, np.where(np.isfinite(t_ground), GROUND_HIT, NO_HIT), rc.hit_id).astype(np.int32)
    range_m = np.where(hit == NO_HIT, 0.0, range_m)
    return RayCast(range_m=range_m, hit_id=hit, xyz=beam_directions(spec) * range_m[..., None])


def simulate_on_road(spec: LidarSpec, boxes: Sequence[Box], road: "GradeChange | RoadProfile") -> PointCloud:
    """:func:`cast_on_road` as a point cloud (ring = row, ``top_down``)."""
    rc = cast_on_road(spec, boxes, road)
    rows, cols = np.nonzero(rc.hit_id != NO_HIT)
    return PointCloud(xyz=rc.xyz[rows, cols].astype(np.float32), ring=rows.astype(np.int32), ring_order="top_down",
                      source=f"road:{spec.name}")


def box_on_road(spec: LidarSpec, road: "GradeChange | RoadProfile", x_m: float, y_m: float, length_m: float, width_m: float,
                height_m: float) -> Box:
    """A box facing the sensor along +x with its near face at ``x_m`` (m), standing on the road:
    its bottom at the ground height under the near face, ``height_m`` above it."""
    z0 = float(road.ground_z(math.hypot(x_m, y_m), spec.mount_height_m))
    return Box((x_m + 0.5 * length_m, y_m, z0 + 0.5 * height_m), (length_m, width_m, height_m))


def on_road(box: Box, road: "GradeChange | RoadProfile", mount_height_m: float, rho_m: float) -> Box:
    """``box`` (placed on the flat plane z = −H) raised or lowered with the road: by the road's
    height above −H at horizontal range ``rho_m`` (m; its near face)."""
    dz = float(road.ground_z(rho_m, mount_height_m)) + float(mount_height_m)
    cx, cy, cz = box.center_xyz
    return Box((cx, cy, cz + dz), box.size_xyz, box.yaw_rad)


__all__ = ["GradeChange", "RoadProfile", "box_on_road", "cast_on_road", "on_road", "simulate_on_road"]
