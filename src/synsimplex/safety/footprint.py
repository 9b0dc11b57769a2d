"""The ego's swept footprint along a plan path and Ver's pre-filtered first-hit search (numba
kernels on arrays): poses along the path, the ego rectangles, the hulls of consecutive pairs, and
the first part within the contact tolerance of each keep-out polygon.

Paper §Method, Assumption 1 "Sound Verification"; docs/design.md "S2M"; docs/safety.md "Ver(x, plan)".
Ego frame (docs/interfaces.md): origin on the ground under the LiDAR, x forward, y left, m.
The ego body is the rectangle x ∈ [front_overhang − length, front_overhang], |y| ≤ width/2.
"""

from __future__ import annotations

import math

import numpy as np
import shapely

from synsimplex.jit import kernel
from synsimplex.safety.clearance import first_certain_hits


def ego_poses_along_path(
    path_xy: np.ndarray, horizon_m: float, step_m: float
) -> np.ndarray:
    """Poses (x, y, heading) of the reference point along a path (ego frame, m / rad) covering
    arc length [0, horizon_m], starting with the current pose (0, 0, 0).

    The path is extended straight along its last segment (along +x for a single point) when it is
    shorter than the horizon. Each segment is sampled at ≤ ``step_m`` with its own heading, so a
    vertex appears once with each adjacent heading (the hull of the two covers the turn).
    """
    pts = np.ascontiguousarray(path_xy, dtype=np.float64)
    return _poses_kernel(pts, float(horizon_m), float(step_m))


@kernel
def _poses_kernel(pts, horizon, step):
    """:func:`ego_poses_along_path` (one pass: Ver runs it every tick for every check)."""
    n = pts.shape[0]
    kept = np.empty((n + 1, 2))  # the path without zero-length segments, plus the extension
    seg = np.empty((n + 1, 2))
    seg_len = np.empty(n + 1)
    kept[0, 0] = pts[0, 0]
    kept[0, 1] = pts[0, 1]
    m = 1
    total = 0.0
    for i in range(1, n):
        dx = pts[i, 0] - pts[i - 1, 0]
        dy = pts[i, 1] - pts[i - 1, 1]
        length = math.hypot(dx, dy)
        if length > 1e-9:
            kept[m, 0] = pts[i, 0]
            kept[m, 1] = pts[i, 1]
            seg[m - 1, 0] = dx
            seg[m - 1, 1] = dy
            seg_len[m - 1] = length
            total += length
            m += 1
    if total < horizon:  # extend straight along the last segment (+x for a single point)
        if m > 1:
            ux = seg[m - 2, 0] / seg_len[m - 2]
            uy = seg[m - 2, 1] / seg_len[m - 2]
        else:
            ux, uy = 1.0, 0.0
        extra = horizon - total + step
        kept[m, 0] = kept[m - 1, 0] + ux * extra
        kept[m, 1] = kept[m - 1, 1] + uy * extra
        seg[m - 1, 0] = kept[m, 0] - kept[m - 1, 0]
        seg[m - 1, 1] = kept[m, 1] - kept[m - 1, 1]
        seg_len[m - 1] = math.hypot(seg[m - 1, 0], seg[m - 1, 1])
        m += 1
    n_seg = m - 1
    # segments that start within the horizon, each sampled at n + 1 points (both ends)
    subs = np.empty(n_seg, dtype=np.int64)
    rows = 1
    s0 = 0.0
    n_use = 0
    for j in range(n_seg):
        if not s0 < horizon + 1e-12:
            break
        length = min(seg_len[j], horizon - s0)
        subs[j] = max(1, int(math.ceil(length / step)))
        rows += subs[j] + 1
        s0 += seg_len[j]
        n_use += 1
    out = np.empty((rows, 3))
    out[0, 0] = 0.0
    out[0, 1] = 0.0
    out[0, 2] = 0.0
    row = 1
    s0 = 0.0
    for j in range(n_use):
        length = min(seg_len[j], horizon - s0)
        ux = seg[j, 0] / seg_len[j]
        uy = seg[j, 1] / seg_len[j]
        heading = math.atan2(uy, ux)
        dt = length / subs[j]
        for k in range(subs[j] + 1):
            t = k * dt
            out[row, 0] = kept[j, 0] + t * ux
            out[row, 1] = kept[j, 1] + t * uy
            out[row, 2] = heading
            row += 1
        s0 += seg_len[j]
    return out


def ego_rectangles(poses: np.ndarray, length_m: float, width_m: float, front_overhang_m: float) -> np.ndarray:
    """Corner coordinates (M, 4, 2) of the ego body at each pose (x, y, heading) (ego frame, m)."""
    return _rectangles_kernel(np.ascontiguousarray(poses, dtype=np.float64), float(length_m), float(width_m),
                              float(front_overhang_m))


@kernel
def _rectangles_kernel(poses, length, width, overhang):
    local = np.array([[overhang, 0.5 * width], [overhang - length, 0.5 * width],
                      [overhang - length, -0.5 * width], [overhang, -0.5 * width]])
    out = np.empty((poses.shape[0], 4, 2))
    for i in range(poses.shape[0]):
        c = math.cos(poses[i, 2])
        s = math.sin(poses[i, 2])
        for k in range(4):
            out[i, k, 0] = poses[i, 0] + (c * local[k, 0] - s * local[k, 1])
            out[i, k, 1] = poses[i, 1] + (s * local[k, 0] + c * local[k, 1])
    return out


def _swept_pairs(poses: np.ndarray, length_m: float, width_m: float, front_overhang_m: float) -> np.ndarray:
    """Corner sets (M-1, 8, 2) of the ego rectangles at each pair of consecutive poses ((1, 4, 2)
    for a single pose): the points whose hulls are :func:`swept_footprint_parts`."""
    corners = ego_rectangles(poses, length_m, width_m, front_overhang_m)
    if len(corners) == 1:
        return corners
    return np.concatenate([corners[:-1], corners[1:]], axis=1)  # (M-1, 8, 2)


def swept_footprint_parts(poses: np.ndarray, length_m: float, width_m: float, front_overhang_m: float) -> np.ndarray:
    """Swept footprint as an array of convex polygons: the hull of the ego rectangles at each
    pair of consecutive poses (exact for straight motion; the sampling step bounds the error on
    turns). Returns a numpy array of shapely Polygons (one per pair; one if a single pose)."""
    # (a linestring through the corners is only a cheap container of the points for the hull)
    return shapely.convex_hull(shapely.linestrings(_swept_pairs(poses, length_m, width_m, front_overhang_m)))


#: slack (m) of Ver's box pre-filter: a part whose box is farther than tolerance + this from a
#: keep-out's cannot be within the tolerance (the rounding of the box gaps is ~1e-13 m)
BBOX_SLACK_M = 1e-6

#: without finite coordinates, Ver asks GEOS about the candidate (part, keep-out) pairs in
#: row-major chunks of this many, then growing ×4, and stops once every keep-out has a hit
_FIRST_CHUNK = 8


class KeepOutArrays:
    """What Ver's first-hit search needs of a set of keep-out geometries, computed once for every
    sweep checked against the same set in a tick (:func:`keep_out_arrays`): the geometries (object
    array), their bounds (K, 4), their coordinates with each one's start (K + 1), whether each is a
    single polygon without holes, whether every coordinate is finite. ``len`` = K.

    :meth:`from_rings` makes them from closed rings that are certainly simple polygons (the
    layer's keep-outs, :func:`~synsimplex.safety.keep_out.keep_out_rings`) without shapely: the
    same arrays as of their polygons, whose ``geoms`` are built only if GEOS is asked about one
    (an ambiguous pair)."""

    __slots__ = ("_geoms", "_rings", "boxes", "coords", "starts", "simple", "finite")

    def __init__(self, geoms: np.ndarray) -> None:
        self._geoms = geoms
        self._rings = None
        self.boxes = shapely.bounds(geoms)
        self.coords, owner = shapely.get_coordinates(geoms, return_index=True)
        self.starts = np.searchsorted(owner, np.arange(len(geoms) + 1))
        # a single polygon without holes: its coordinates are its closed exterior ring
        self.simple = (shapely.get_type_id(geoms) == 3) & (shapely.get_num_interior_rings(geoms) == 0)
        self.finite = bool(np.isfinite(self.coords).all())

    @classmethod
    def from_rings(cls, rings: list[np.ndarray]) -> "KeepOutArrays":
        """The arrays of the polygons of these closed rings ((n + 1, 2) float arrays, each certainly
        a simple polygon: :func:`~synsimplex.safety.buffer_kernel.certainly_simple_convex`): their
        bounds are the rings' (GEOS's envelope of a polygon is its exterior's min / max), their
        coordinates the rings', each a single polygon without holes."""
        coords = rings[0] if len(rings) == 1 else np.concatenate(rings)
        starts = np.zeros(len(rings) + 1, dtype=np.int64)
        np.cumsum([len(r) for r in rings], out=starts[1:])
        return cls.from_ring_batch(coords, starts, ring_boxes(coords, starts), rings)

    @classmethod
    def from_ring_batch(cls, coords: np.ndarray, starts: np.ndarray, boxes: np.ndarray,
                        rings: list[np.ndarray], simple: np.ndarray | None = None,
                        finite: bool | None = None) -> "KeepOutArrays":
        """:meth:`from_rings` of rings[k] = coords[starts[k]:starts[k + 1]] given with their
        :func:`ring_boxes` (the keep-out kernel's arrays as they come). A caller that knows them may
        pass ``simple``, a boolean array of len(rings) all True (the array is kept), and ``finite``,
        whether every box is finite (issue 19, dec10: the keep-out kernel's)."""
        self = cls.__new__(cls)
        self._geoms = None
        self._rings = rings
        self.coords, self.starts, self.boxes = coords, starts, boxes
        # (a box is NaN or infinite where a coordinate is)
        self.finite = bool(np.isfinite(boxes).all()) if finite is None else finite
        self.simple = np.ones(len(rings), dtype=np.bool_) if simple is None else simple
        return self

    @property
    def geoms(self) -> np.ndarray:
        """The geometries (object array); of rings, their polygons (built on first use)."""
        if self._geoms is None:
            self._geoms = _ring_polygons(self._rings)
        return self._geoms

    def __len__(self) -> int:
        return len(self.starts) - 1


def _ring_polygons(rings: list[np.ndarray]) -> np.ndarray:
    """Polygons (object array) whose exteriors are these closed rings (their coordinates as given)."""
    out = np.empty(len(rings), dtype=object)
    out[:] = [shapely.polygons(r) for r in rings]
    return out


@kernel(inline="always")
def _xy_box(xy):
    """(xmin, ymin, xmax, ymax) of the points xy (N ≥ 1, 2). NaN sticks (as in numpy's min / max):
    a NaN is never replaced, and always taken."""
    lo_x = hi_x = xy[0, 0]
    lo_y = hi_y = xy[0, 1]
    for j in range(1, xy.shape[0]):
        x = xy[j, 0]
        y = xy[j, 1]
        if x < lo_x or x != x:
            lo_x = x
        if x > hi_x or x != x:
            hi_x = x
        if y < lo_y or y != y:
            lo_y = y
        if y > hi_y or y != y:
            hi_y = y
    return lo_x, lo_y, hi_x, hi_y


@kernel
def ring_boxes(coords, starts):
    """Boxes (K, 4): xmin, ymin, xmax, ymax of each ring coords[starts[k]:starts[k + 1]], NaN for a
    ring without points (a box is NaN or infinite where a coordinate is: :meth:`KeepOutArrays.from_ring_batch`)."""
    n_k = starts.shape[0] - 1
    boxes = np.full((n_k, 4), np.nan)
    for k in range(n_k):
        if starts[k + 1] > starts[k]:
            lo_x, lo_y, hi_x, hi_y = _xy_box(coords[starts[k]:starts[k + 1]])
            boxes[k, 0], boxes[k, 1], boxes[k, 2], boxes[k, 3] = lo_x, lo_y, hi_x, hi_y
    return boxes


def keep_out_arrays(polygons: np.ndarray | KeepOutArrays) -> KeepOutArrays:
    """:class:`KeepOutArrays` of an object array of keep-out geometries (itself if it is one)."""
    return polygons if isinstance(polygons, KeepOutArrays) else KeepOutArrays(np.asarray(polygons, dtype=object))


def swept_first_hits(pairs: np.ndarray, polygons: np.ndarray | KeepOutArrays, tol: float) -> np.ndarray:
    """first[k] = the smallest i with dwithin(hull(pairs[i]), polygons[k], tol), or -1 if none.

    Only candidate pairs are judged: those whose bounding boxes come within tol + slack (a box
    gap is a lower bound of the distance, so every other pair is farther than tol apart). With
    finite coordinates one numba pass (:func:`~synsimplex.safety.clearance.first_certain_hits`)
    decides every candidate whose verdict is certain under floating-point error and leaves the
    rest (near-ties, degenerate parts, keep-outs with holes or several parts) to GEOS, in
    row-major order; otherwise every candidate goes to GEOS (:func:`_geos_first_hits`). Either
    way the first hits are those of GEOS on the full matrix. ``polygons`` may be given as their
    :class:`KeepOutArrays` (the same answer, without recomputing them)."""
    keep = keep_out_arrays(polygons)
    pairs = np.ascontiguousarray(pairs, dtype=np.float64)
    status, first, near, amb_rows, amb_cols = _first_hits_kernel(
        pairs, keep.boxes, keep.coords, keep.starts, keep.simple, keep.finite, float(tol), tol + BBOX_SLACK_M)
    if status == _NOT_FINITE:
        return _geos_first_hits(pairs, keep.geoms, near, tol)
    for r, c in zip(amb_rows.tolist(), amb_cols.tolist()):  # row-major: the first GEOS hit wins
        if 0 <= first[c] < r:
            continue
        part = shapely.convex_hull(shapely.linestrings(pairs[r]))
        if shapely.dwithin(part, keep.geoms[c], tol):
            first[c] = r
    return first


#: :func:`_first_hits_kernel`'s status: no candidate pair, a non-finite coordinate (GEOS decides), the kernel's hits
_NO_CANDIDATE, _NOT_FINITE, _SEARCHED = 0, 1, 2


@kernel
def _first_hits_kernel(pairs, boxes, coords, starts, simple, coords_finite, tol, limit):
    """:func:`swept_first_hits`' numba part in one call: the box pre-filter (:func:`near_boxes` with
    ``limit``), then, with every coordinate finite, :func:`~synsimplex.safety.clearance.first_certain_hits`.
    Returns (status, first, near, ambiguous rows, ambiguous cols); status :data:`_NO_CANDIDATE`
    (first all -1), :data:`_NOT_FINITE` (first all -1: GEOS is to decide every candidate) or
    :data:`_SEARCHED`."""
    near = near_boxes(pairs, boxes, limit)
    none = np.full(near.shape[1], -1, dtype=np.int64)
    empty = np.empty(0, dtype=np.int64)
    if not near.any():
        return _NO_CANDIDATE, none, near, empty, empty
    finite = coords_finite
    for i in range(pairs.shape[0]):
        for j in range(pairs.shape[1]):
            if not (math.isfinite(pairs[i, j, 0]) and math.isfinite(pairs[i, j, 1])):
                finite = False
    if not finite:
        return _NOT_FINITE, none, near, empty, empty
    first, amb_rows, amb_cols = first_certain_hits(pairs, near, coords, starts, simple, tol)
    return _SEARCHED, first, near, amb_rows, amb_cols


def _geos_first_hits(pairs: np.ndarray, polygons: np.ndarray, near: np.ndarray, tol: float) -> np.ndarray:
    """:func:`swept_first_hits` by GEOS alone (non-finite coordinates): the candidates ``near`` go
    to GEOS in row-major order, in chunks, and stop once each keep-out has its first hit."""
    first = np.full(near.shape[1], -1, dtype=np.int64)
    rows, cols = np.nonzero(near)  # row-major
    start, size, n = 0, _FIRST_CHUNK, len(rows)
    while start < n:
        r, c = rows[start:start + size], cols[start:start + size]
        start, size = start + size, 4 * size
        keep = first[c] < 0  # keep-outs without a hit so far
        r, c = r[keep], c[keep]
        if not r.size:
            continue
        new_part = np.empty(len(r), dtype=bool)
        new_part[0] = True
        np.not_equal(r[1:], r[:-1], out=new_part[1:])
        parts = shapely.convex_hull(shapely.linestrings(pairs[r[new_part]]))
        hit = shapely.dwithin(parts[np.cumsum(new_part) - 1], polygons[c], tol)
        for j in np.flatnonzero(hit).tolist():
            if first[c[j]] < 0:
                first[c[j]] = r[j]
        if (first >= 0).all():
            break
    return first


@kernel
def near_boxes(pairs, boxes, limit):
    """near[i, k]: the box of the points pairs[i] (P, N, 2) and boxes[k] (xmin, ymin, xmax, ymax)
    are not farther apart than ``limit`` along x or y (the gap of two boxes is a lower bound of the
    distance of anything inside them). NaN anywhere keeps the pair (left to GEOS)."""
    n_p, n_k = pairs.shape[0], boxes.shape[0]
    near = np.empty((n_p, n_k), dtype=np.bool_)
    for i in range(n_p):
        lo_x, lo_y, hi_x, hi_y = _xy_box(pairs[i])
        for k in range(n_k):
            gaps = (lo_x - boxes[k, 2], boxes[k, 0] - hi_x, lo_y - boxes[k, 3], boxes[k, 1] - hi_y)
            far = False
            nan = False
            for g in gaps:
                if g != g:
                    nan = True
                elif g > limit:
                    far = True
            near[i, k] = nan or not far
    return near
