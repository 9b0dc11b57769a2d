"""Lane and obstacle geometry of the reference planner (ego frame, m): straight-line fits of the
lane boundaries, lateral and along-lane coordinates, obstacle polygons, and the first pose of a
path whose ego rectangle overlaps a polygon (a numba kernel).

docs/design.md "Mission layer"; the planner itself is :mod:`synsimplex.mission.planner`.
Everything is in the **ego frame** (x forward, y left, origin on the ground under the LiDAR, m).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

from synsimplex.jit import kernel
import numpy as np
import shapely

from synsimplex.mission.types import LaneEstimate, held_point_arrays


@dataclass(frozen=True)
class LaneLines:
    """Straight-line fits of the lane boundaries, ego frame: boundary j is ``y = a[j] + b[j] x``."""

    a: np.ndarray
    b: np.ndarray
    ego_lane: int

    @classmethod
    def from_estimate(cls, lanes: LaneEstimate) -> "LaneLines":
        """Least-squares line of every boundary (cached on the estimate's value, read-only
        arrays: a lane-keeping ego sees the same boundaries tick after tick)."""
        global _last_lane_lines
        last = _last_lane_lines
        if last is not None and last[1] is lanes and last[0] is cls:
            return last[2]  # the same (hashable, so immutable) estimate object as last time: no re-hash
        held = held_point_arrays(lanes, every_boundary=True)
        if held is not None:  # (issue 19) its own arrays: nothing hashed
            lines = cls._fit_points(lanes.ego_lane, *held)
            _last_lane_lines = (cls, lanes, lines)
            return lines
        try:
            lines = _lane_lines_cached(cls, lanes)
        except TypeError:  # unhashable boundaries (lists, arrays)
            return cls._fit(lanes)
        _last_lane_lines = (cls, lanes, lines)
        return lines

    @classmethod
    def _fit(cls, lanes: LaneEstimate) -> "LaneLines":
        """The least-squares fits; boundaries of one length (the world's) all at once, each
        row reduced as :meth:`_fit_each` reduces it alone (the same sums: tested)."""
        lengths = {len(poly) for poly in lanes.boundaries}
        if len(lengths) != 1 or min(lengths) < 1:
            return cls._fit_each(lanes)
        p = np.array(lanes.boundaries, dtype=np.float64)
        if p.ndim != 3 or p.shape[2] != 2:
            return cls._fit_each(lanes)
        return cls._fit_rows(p, lanes.ego_lane)

    @classmethod
    def _fit_points(cls, ego_lane: int, xy: np.ndarray, starts: np.ndarray) -> "LaneLines":
        """:meth:`_fit` of boundaries given as ``xy[starts[j]:starts[j + 1]]`` (LaneEstimate.of_points;
        none empty): the same arrays as the polylines' conversion, so the same sums
        (tests/mission/test_lane_points.py)."""
        lengths = np.diff(starts)
        if (lengths == lengths[0]).all():
            return cls._fit_rows(xy.reshape(len(lengths), int(lengths[0]), 2), ego_lane)
        bounds = starts.tolist()
        return cls._fit_arrays([xy[a:b] for a, b in zip(bounds[:-1], bounds[1:])], ego_lane)

    @classmethod
    def _fit_rows(cls, p: np.ndarray, ego_lane: int) -> "LaneLines":
        """The fits of the boundaries ``p[j]`` ((B, n, 2) float64), all at once."""
        add = np.add.reduce
        x, y = np.ascontiguousarray(p[:, :, 0]), np.ascontiguousarray(p[:, :, 1])
        n = x.shape[1]
        xm, ym = add(x, axis=1) / n, add(y, axis=1) / n
        dx = x - xm[:, None]
        sxx = add(dx ** 2, axis=1)
        b = np.zeros(len(sxx))
        np.divide(add(dx * (y - ym[:, None]), axis=1), sxx, out=b, where=sxx > 1e-12)
        a = ym - b * xm
        a.setflags(write=False)
        b.setflags(write=False)
        return cls(a=a, b=b, ego_lane=ego_lane)

    @classmethod
    def _fit_each(cls, lanes: LaneEstimate) -> "LaneLines":
        """:meth:`_fit` boundary by boundary (any lengths; the plain formulation)."""
        return cls._fit_arrays([np.asarray(poly, dtype=np.float64) for poly in lanes.boundaries], lanes.ego_lane)

    @classmethod
    def _fit_arrays(cls, polys: list[np.ndarray], ego_lane: int) -> "LaneLines":
        """The fit of each (n, 2) float64 array of ``polys``, one by one."""
        a = np.empty(len(polys))
        b = np.empty(len(polys))
        add = np.add.reduce  # what mean() and sum() reduce with, without their Python wrappers
        for j, p in enumerate(polys):
            x, y = p[:, 0], p[:, 1]
            n = len(x)
            xm, ym = add(x) / n, add(y) / n
            dx = x - xm
            sxx = float(add(dx ** 2))
            b[j] = float(add(dx * (y - ym))) / sxx if sxx > 1e-12 else 0.0
            a[j] = ym - b[j] * xm
        a.setflags(write=False)
        b.setflags(write=False)
        return cls(a=a, b=b, ego_lane=ego_lane)

    @property
    def n_lanes(self) -> int:
        return len(self.a) - 1

    def center(self, lane: int) -> tuple[float, float]:
        """Centre line of ``lane`` as (intercept, slope)."""
        return 0.5 * (self.a[lane] + self.a[lane + 1]), 0.5 * (self.b[lane] + self.b[lane + 1])

    def width(self, lane: int) -> float:
        slope = 0.5 * (self.b[lane] + self.b[lane + 1])
        return float(self.a[lane] - self.a[lane + 1]) / math.sqrt(1.0 + slope * slope)


#: (class, estimate, fit) of the last cached fit
_last_lane_lines: tuple | None = None


@functools.lru_cache(maxsize=64)
def _lane_lines_cached(cls: type, lanes: LaneEstimate) -> LaneLines:
    return cls._fit(lanes)


def lateral_offsets(points: np.ndarray, intercept: float, slope: float) -> np.ndarray:
    """Signed distance (m, + = left) of ego-frame points from the line ``y = intercept + slope x``."""
    return (points[:, 1] - intercept - slope * points[:, 0]) / math.sqrt(1.0 + slope * slope)


def along(points: np.ndarray, slope: float) -> np.ndarray:
    """Coordinate of ego-frame points along a line of slope ``slope`` (m, + = ahead)."""
    return (points[:, 0] + slope * points[:, 1]) / math.sqrt(1.0 + slope * slope)


def obstacle_polygon(points: np.ndarray, max_vertices: int = 8) -> np.ndarray:
    """A convex polygon containing the (N, 2) points: their hull, or the hull's minimum-area
    enclosing rectangle when the hull has more than ``max_vertices`` vertices (e.g. buffered S2M
    keep-outs). Enclosing, so the planner's clearance checks stay conservative."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(pts) > max_vertices:
        hull = shapely.convex_hull(shapely.multipoints(pts))
        if hull.geom_type == "Polygon":
            ring = np.asarray(hull.exterior.coords)[:-1]
            if len(ring) > max_vertices:
                ring = np.asarray(shapely.oriented_envelope(hull).exterior.coords)[:-1]
            return ring
        pts = np.asarray(hull.coords) if hull.geom_type == "LineString" else pts
    return convex_hull(pts)


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull of (N, 2) points (Andrew's monotone chain); <= 2 points as given."""
    pts = np.unique(np.asarray(points, dtype=np.float64).reshape(-1, 2), axis=0)
    if len(pts) <= 2:
        return pts

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list = []
    for p in pts[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def first_overlap(path_xy: np.ndarray, headings: np.ndarray, polygon: np.ndarray, *, front_m: float,
                  rear_m: float, half_width_m: float) -> int:
    """Index of the first pose whose ego rectangle overlaps the convex ``polygon``; -1 if none.

    The ego rectangle at pose k spans ``front_m`` ahead of and ``rear_m`` behind the reference
    point along ``headings[k]``, ``half_width_m`` to each side (separating-axis test; touching
    counts as overlap).
    """
    path = np.ascontiguousarray(path_xy, dtype=np.float64).reshape(-1, 2)
    poly = np.ascontiguousarray(polygon, dtype=np.float64).reshape(-1, 2)
    heads = np.ascontiguousarray(headings, dtype=np.float64).reshape(-1)
    if len(path) == 0 or len(poly) == 0:
        return -1
    return int(_first_overlap_kernel(path, heads, poly, float(front_m), float(rear_m), float(half_width_m)))


@kernel
def _first_overlap_kernel(path: np.ndarray, heads: np.ndarray, poly: np.ndarray, front: float, rear: float,
                          hw: float) -> int:
    m = poly.shape[0]
    hl = 0.5 * (front + rear)
    off = 0.5 * (front - rear)
    xmin, xmax, ymin, ymax = poly[0, 0], poly[0, 0], poly[0, 1], poly[0, 1]
    for j in range(1, m):
        xmin = min(xmin, poly[j, 0])
        xmax = max(xmax, poly[j, 0])
        ymin = min(ymin, poly[j, 1])
        ymax = max(ymax, poly[j, 1])
    pcx, pcy = 0.5 * (xmin + xmax), 0.5 * (ymin + ymax)
    reach = math.hypot(xmax - pcx, ymax - pcy) + math.hypot(hl, hw)
    # polygon edge normals and the polygon's extent along each
    n_edges = m if m >= 2 else 0
    nrm = np.zeros((max(n_edges, 1), 2))
    lo = np.zeros(max(n_edges, 1))
    hi = np.zeros(max(n_edges, 1))
    for e in range(n_edges):
        ex = poly[(e + 1) % m, 0] - poly[e, 0]
        ey = poly[(e + 1) % m, 1] - poly[e, 1]
        ln = math.hypot(ex, ey)
        if ln < 1e-12:
            continue
        nx, ny = -ey / ln, ex / ln
        nrm[e, 0], nrm[e, 1] = nx, ny
        a, b = np.inf, -np.inf
        for j in range(m):
            d = poly[j, 0] * nx + poly[j, 1] * ny
            a = min(a, d)
            b = max(b, d)
        lo[e], hi[e] = a, b
    for k in range(path.shape[0]):
        ux, uy = math.cos(heads[k]), math.sin(heads[k])
        wx, wy = -uy, ux
        cx, cy = path[k, 0] + off * ux, path[k, 1] + off * uy
        if math.hypot(cx - pcx, cy - pcy) > reach:
            continue
        separated = False
        for axis in range(2):
            ax, ay, half = (ux, uy, hl) if axis == 0 else (wx, wy, hw)
            cp = cx * ax + cy * ay
            a, b = np.inf, -np.inf
            for j in range(m):
                d = poly[j, 0] * ax + poly[j, 1] * ay
                a = min(a, d)
                b = max(b, d)
            if b < cp - half or a > cp + half:
                separated = True
                break
        if separated:
            continue
        for e in range(n_edges):
            nx, ny = nrm[e, 0], nrm[e, 1]
            if nx == 0.0 and ny == 0.0:
                continue
            cp = cx * nx + cy * ny
            r = hl * abs(ux * nx + uy * ny) + hw * abs(wx * nx + wy * ny)
            if cp + r < lo[e] or cp - r > hi[e]:
                separated = True
                break
        if not separated:
            return k
    return -1
