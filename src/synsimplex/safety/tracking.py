"""Verified obstacles between LiDAR frames: the stored frame, its transform into the current ego
frame (paper Assumption "Static Obstacles") and the per-tick :class:`TrackedObstacle`
(docs/safety.md "Frames")."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple, Sequence

import numpy as np
import shapely
from shapely.geometry import Polygon

from synsimplex.planar import rows_times
from synsimplex.safety.interface import EgoState
from synsimplex.safety.coverage import coverages
from synsimplex.safety.tracking_kernels import ring_measures

_ORIGIN = shapely.points(0.0, 0.0)  # the sensor, ego frame (geometries are immutable)


@dataclass(frozen=True, eq=False)
class TrackedObstacle:
    """A verified obstacle at the current tick, in the current ego frame.

    Attributes:
        footprint: polygon, m (ego frame now).
        distance_m: horizontal distance sensor → footprint, m.
        coverage: by the ML detections, [0, 1].
        seen: coverage ≥ coverage_limit (with the sound "budget" coverage rule also: the ML plan keeps
            clear of it; safety/assessment.py).
        ahead: part of the footprint lies ahead of the front bumper (braking can matter).
        zone: 1, 2 or 3 for unseen obstacles (0 = seen, not classified).
        critical: unseen, ahead and within the braking zone.
        in_band: unseen, ahead and within the braking zone + S2M look-ahead.
        height_m: top of the returns above the ground, m.
        n_points: LiDAR returns in the cluster.
        label: cluster label in its frame.
    """

    footprint: Polygon
    distance_m: float
    coverage: float
    seen: bool
    ahead: bool
    zone: int
    critical: bool
    in_band: bool
    height_m: float
    n_points: int
    label: int


class ObstacleFields(NamedTuple):
    """A stored obstacle in the current ego frame before zoning (the TrackedObstacle fields that
    do not depend on zones or criticality)."""

    footprint: Polygon
    distance_m: float
    coverage: float
    seen: bool
    ahead: bool
    height_m: float
    n_points: int
    label: int

    def tracked(self, zone: int = 0, critical: bool = False, in_band: bool = False) -> TrackedObstacle:
        """The :class:`TrackedObstacle` with this zone and criticality: the instance the dataclass's
        ``__init__`` makes (its fields in its ``__dict__``; TrackedObstacle has no ``__post_init__``),
        filled in directly — the frozen ``__init__`` costs ~3 times as much, and the assess stage
        builds one per obstacle per tick (issue 19; tests/safety/test_assess_stage_fast.py)."""
        out = _new(TrackedObstacle)
        d = out.__dict__
        (d["footprint"], d["distance_m"], d["coverage"], d["seen"], d["ahead"], d["zone"], d["critical"], d["in_band"],
         d["height_m"], d["n_points"], d["label"]) = (self[0], self[1], self[2], self[3], self[4], zone, critical, in_band,
                                                      self[5], self[6], self[7])
        return out


_new = object.__new__


@dataclass(frozen=True, eq=False)
class Frame:
    """The verified obstacles of one LiDAR frame, in the ego frame at that frame's time.

    Attributes:
        footprints, heights_m, n_points, labels: per obstacle (m, m above ground, count, label).
        pose: world (x m, y m, heading rad) of the ego-frame origin at the frame.
        t_s: the frame's time, s.
    """

    footprints: tuple[Polygon, ...]
    heights_m: tuple[float, ...]
    n_points: tuple[int, ...]
    labels: tuple[int, ...]
    pose: tuple[float, float, float]
    t_s: float


def relative_transform(
    footprints: tuple[Polygon, ...], pose_then: tuple[float, float, float], pose_now: tuple[float, float, float]
) -> list[Polygon]:
    """Move ego-frame polygons from the frame at ``pose_then`` to the frame at ``pose_now`` (poses
    = world x, y (m), heading (rad) of the ego-frame origin): p_now = R(−h1)(R(h0)·p + t0 − t1)."""
    x0, y0, h0 = pose_then
    x1, y1, h1 = pose_now
    if (x0, y0, h0) == (x1, y1, h1) or not footprints:
        return list(footprints)
    dh = h0 - h1
    c, s = math.cos(dh), math.sin(dh)
    c1, s1 = math.cos(h1), math.sin(h1)
    dx, dy = x0 - x1, y0 - y1
    tx, ty = c1 * dx + s1 * dy, -s1 * dx + c1 * dy
    # (R(dh)ᵀ on the right of the rows: p·R(dh)ᵀ + t; planar.rows_times: the same floats on every CPU)
    rot_t = np.array([[c, s], [-s, c]])
    shift = np.array([tx, ty])
    return list(shapely.transform(np.asarray(footprints, dtype=object), lambda xy: rows_times(xy, rot_t, shift)))


def track_fields(
    frame: Frame | None,
    ego: EgoState,
    detections: Sequence[Any],
    coverage_limit: float,
    depth_tolerance_m: float | None,
    coords_out: list | None = None,
) -> list[ObstacleFields]:
    """The stored frame's obstacles in the current ego frame, with their coverage by the ML
    ``detections`` (coverage.py) and whether they reach ahead of the front bumper (``coords_out``:
    :func:`_measures`)."""
    if frame is None or not frame.footprints:
        return []
    fps = relative_transform(frame.footprints, frame.pose, (ego.x_m, ego.y_m, ego.heading_rad))
    geoms = np.asarray(fps, dtype=object)
    dist, x_max = _measures(fps, geoms, coords_out)
    oh = ego.front_overhang_m
    covs = coverages(fps, detections, depth_tolerance_m=depth_tolerance_m) if detections else [0.0] * len(fps)
    return [ObstacleFields(fp, dist[k], covs[k], bool(covs[k] >= coverage_limit), bool(x_max[k] > oh),
                           frame.heights_m[k], frame.n_points[k], frame.labels[k]) for k, fp in enumerate(fps)]


def _measures(fps: list[Any], geoms: np.ndarray,
              coords_out: list | None = None) -> tuple[list[float], list[float]]:
    """``shapely.distance(geoms, origin)`` and ``shapely.bounds(geoms)[:, 2]`` as lists (m): for
    polygons without holes by tracking_kernels.ring_measures (the same floats, one numba call), where
    it is certain; else by GEOS. With ``coords_out`` (a list) the footprints' coordinates and index
    (``shapely.get_coordinates(geoms, return_index=True)``, polygons without holes) are appended to
    it where the kernel measured them (the zones reuse them: zones.LaneZones.classify)."""
    if all(type(f) is Polygon for f in fps):
        coords, index = shapely.get_coordinates(geoms, return_index=True)
        dist, x_max, ok = ring_measures(coords, index, shapely.get_num_interior_rings(geoms))
        if ok:
            if coords_out is not None:
                coords_out.append((coords, index))
            return dist.tolist(), x_max.tolist()
    return shapely.distance(geoms, _ORIGIN).tolist(), shapely.bounds(geoms)[:, 2].tolist()


__all__ = ["Frame", "ObstacleFields", "TrackedObstacle", "relative_transform", "track_fields"]
