"""Clusters → obstacles (docs/design.md §"LiDAR safety perception"; the safety layer's verified obstacles).

Each cluster label of a range image becomes an :class:`Obstacle`: the convex hull of its returns'
(x, y) in the sensor frame (shapely polygon, m), its height range, its point count, its closest
return and the horizontal distance to it. Points are grouped by a counting sort and the hulls are
computed by Andrew's monotone chain in one numba kernel; shapely only wraps the hull vertices.

Degenerate hulls: when a cluster's (x, y) are collinear or coincide (e.g. a thin pole seen by
one column, or a wall segment seen edge-on), the hull is a line or a point. It is then buffered
by ``degenerate_buffer_m`` (default 5 cm) so that every footprint is a valid polygon with area
> 0; this only grows a footprint, which keeps it conservative for the safety layer.

The footprints are GEOS's polygons (:func:`geos_footprints`); :mod:`synsimplex.lidar.footprints`
computes their rings without GEOS wherever its answer is certain (nearly all of them), and one
``shapely.from_ragged_array`` call wraps them.
"""

from __future__ import annotations

import math

from synsimplex.errors import Error
from synsimplex.jit import kernel, wait_for_background
import numpy as np
import shapely

# the annotation matching moved to annotated_boxes.py (which takes Obstacle from
# verified_obstacle.py, not from here); its names stay importable from here
from synsimplex.lidar.annotated_boxes import (  # noqa: F401  (re-exported)
    COVER_MARGIN_M,
    COVER_MIN_POINTS,
    AnnotatedBox,
    AnnotationError,
    covering_obstacle,
    load_annotations,
)
from synsimplex.lidar.footprints import KERNEL_GEOS, QUAD_SEGS, footprint_rings
from synsimplex.lidar.range_image import RangeImage
from synsimplex.lidar.verified_obstacle import Obstacle

DEGENERATE_BUFFER_M = 0.05


@kernel
def _cross(ox, oy, ax, ay, bx, by):
    return (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)


@kernel(inline="always")
def _float32_sort_bits(v):
    """A uint64 holding the float32 value ``v``'s bits mapped so that unsigned order is numeric
    order (−0.0 is first made +0.0, which compares equal to it)."""
    b = np.uint64(np.float32(v + 0.0).view(np.uint32))
    if b & np.uint64(0x80000000):
        return ~b & np.uint64(0xFFFFFFFF)
    return b | np.uint64(0x80000000)


#: runs this short are insertion-sorted before the merges of :func:`_lexicographic_order`
_SORT_RUN = 8


@kernel
def _lexicographic_order(xs, ys):
    """The permutation sorting float32-valued points by (x, y), ties in index order: one stable
    sort on a 64-bit key (x's sort bits, then y's) — the same permutation as a stable sort by x
    of a stable sort by y (tested), in one sort instead of two.

    The stable sort is written out (insertion-sorted runs of :data:`_SORT_RUN`, then bottom-up
    merges; a stable sort's permutation is unique, so it is ``np.argsort(key, kind="stable")``):
    numba's generic mergesort behind ``np.argsort(kind="mergesort")`` took ~1.3 s of a cold
    start's compile for this one call (docs/benchmarks.md "Cold start")."""
    m = xs.shape[0]
    key = np.empty(m, dtype=np.uint64)
    order = np.empty(m, dtype=np.int64)
    spare = np.empty(m, dtype=np.int64)
    for i in range(m):
        key[i] = (_float32_sort_bits(xs[i]) << np.uint64(32)) | _float32_sort_bits(ys[i])
        order[i] = i
    for lo in range(0, m, _SORT_RUN):
        hi = lo + _SORT_RUN if lo + _SORT_RUN < m else m  # (no builtin min(): one more compile)
        for i in range(lo + 1, hi):
            p = order[i]
            j = i
            while j > lo and key[order[j - 1]] > key[p]:  # strict: equal keys keep index order
                order[j] = order[j - 1]
                j -= 1
            order[j] = p
    width = _SORT_RUN
    while width < m:
        for lo in range(0, m, 2 * width):
            mid = lo + width if lo + width < m else m
            hi = lo + 2 * width if lo + 2 * width < m else m
            i = lo
            j = mid
            for t in range(lo, hi):
                if j >= hi or (i < mid and key[order[i]] <= key[order[j]]):  # left first on ties
                    spare[t] = order[i]
                    i += 1
                else:
                    spare[t] = order[j]
                    j += 1
        order, spare = spare, order
        width *= 2
    return order


def group_kernel(labels: np.ndarray, xyz: np.ndarray) -> tuple:
    """Group the labelled returns (labels 1..K, K = the largest label) by a counting sort over the
    labelled pixels only and compute per cluster: offsets (K+1), grouped points (M, 3), z_min,
    z_max, index of the horizontally closest point (into the grouped points), its distance (m),
    and the convex hull of (x, y) (Andrew's monotone chain, counter-clockwise, hull_offsets (K+1)
    into hull_xy (H, 2)). Also returns K and the smallest label (< 0 = invalid input; then
    nothing else is computed)."""
    wait_for_background(_group_points_kernel)
    return _group_points_kernel(labels, xyz, _NO_INDICES, True)


def group_at_kernel(labels: np.ndarray, xyz: np.ndarray, where: np.ndarray) -> tuple:
    """:func:`group_kernel` given ``where``: the flat indices of every labelled pixel, ascending
    (e.g. from :func:`synsimplex.lidar.clustering.label_seeded_kernel`); no pass over the image."""
    wait_for_background(_group_points_kernel)  # a cold cache: lidar/precompile.py may be compiling it
    return _group_points_kernel(labels, xyz, where, False)


#: the ``where`` of a :func:`group_kernel` call (unused: the kernel finds the labelled pixels)
_NO_INDICES = np.zeros(0, dtype=np.int64)


@kernel
def _group_points_kernel(labels, xyz, where, scan_image):
    """:func:`group_at_kernel`'s work; with ``scan_image`` the labelled pixels are first found by
    one pass over the image (``where`` ignored). One kernel for both entry points, so that a cold
    start compiles it once (both used to be kernels, the first calling the second)."""
    if scan_image:
        flat = labels.ravel()
        found = np.empty(flat.shape[0], dtype=np.int64)
        n_found = 0
        for i in range(flat.shape[0]):  # the one full pass over the image
            if flat[i] != 0:
                found[n_found] = i
                n_found += 1
        where = found[:n_found]
    n_rows, n_cols = labels.shape
    flat = labels.ravel()
    n_lab_px = where.shape[0]
    n_labels = 0
    smallest = 0
    for j in range(n_lab_px):
        lab = flat[where[j]]
        if lab > n_labels:
            n_labels = lab
        if lab < smallest:
            smallest = lab
    if smallest < 0:  # invalid input: the caller raises
        n_labels = 0
        n_lab_px = 0
    counts = np.zeros(n_labels + 1, dtype=np.int64)
    for j in range(n_lab_px):
        counts[flat[where[j]]] += 1
    offsets = np.zeros(n_labels + 1, dtype=np.int64)
    for k in range(1, n_labels + 1):
        offsets[k] = offsets[k - 1] + counts[k]
    total = offsets[n_labels]
    pts = np.empty((total, 3), dtype=np.float32)
    pt_col = np.empty(total, dtype=np.int64)  # each grouped point's column
    # the last point kept of each column, and the label (1-based) it belongs to (0 = none yet)
    col_stamp = np.zeros(n_cols, dtype=np.int64)
    col_last = np.zeros(n_cols, dtype=np.int64)
    fill = np.empty(n_labels, dtype=np.int64)  # loops, not slices / copies / masks: they compile slowly
    for k in range(n_labels):
        fill[k] = offsets[k]
    r = 0
    row_start = 0
    for j in range(n_lab_px):
        i = where[j]
        lab = flat[i]
        while i - row_start >= n_cols:  # (where ascends: the row only moves forward)
            r += 1
            row_start += n_cols
        c = i - row_start
        q = fill[lab - 1]
        pt_col[q] = c
        pts[q, 0] = xyz[r, c, 0]
        pts[q, 1] = xyz[r, c, 1]
        pts[q, 2] = xyz[r, c, 2]
        fill[lab - 1] = q + 1
    z_min = np.empty(n_labels, dtype=np.float64)
    z_max = np.empty(n_labels, dtype=np.float64)
    closest = np.empty(n_labels, dtype=np.int64)
    dist = np.empty(n_labels, dtype=np.float64)
    hull_xy = np.empty((total + n_labels, 2), dtype=np.float64)
    hull_offsets = np.zeros(n_labels + 1, dtype=np.int64)
    h = 0
    for k in range(n_labels):
        a = offsets[k]
        b = offsets[k + 1]
        zmn = np.inf
        zmx = -np.inf
        best = np.inf
        best_sq = np.inf  # best's square: sqrt is monotone, so a square >= it gives no closer point
        bi = a
        m_all = b - a
        xs_all = np.empty(m_all, dtype=np.float64)
        ys_all = np.empty(m_all, dtype=np.float64)
        keep = np.empty(m_all, dtype=np.bool_)
        # a copy of an earlier point of its column (a vertical face: the beams of one column
        # return the same float32 (x, y)); finite and nonzero, so equal means the same bits
        copy = np.empty(m_all, dtype=np.bool_)
        # Akl–Toussaint's 8 extreme points (min/max of x, y, x+y, x−y), found in the same pass:
        # their index and the value compared (the same sums the former separate pass formed)
        e0 = e1 = e2 = e3 = e4 = e5 = e6 = e7 = 0
        v0 = v2 = v4 = v6 = 0.0
        v1 = v3 = v5 = v7 = 0.0
        for j in range(m_all):
            z = np.float64(pts[a + j, 2])
            zmn = min(zmn, z)
            zmx = max(zmx, z)
            x = np.float64(pts[a + j, 0])
            y = np.float64(pts[a + j, 1])
            xs_all[j] = x
            ys_all[j] = y
            keep[j] = True
            c = pt_col[a + j]
            same = False
            if col_stamp[c] == k + 1:
                p = col_last[c]
                same = (pts[p, 0] == pts[a + j, 0] and pts[p, 1] == pts[a + j, 1] and x != 0.0 and y != 0.0
                        and abs(x) < np.inf and abs(y) < np.inf)
            copy[j] = same
            if not same:
                col_stamp[c] = k + 1
                col_last[c] = a + j
            s = x * x + y * y
            if s < best_sq:
                d = math.sqrt(s)
                if d < best:
                    best = d
                    best_sq = s
                    bi = a + j
            if j == 0:
                v0 = v4 = x
                v2 = v6 = y
                v1 = v5 = x + y
                v3 = x - y
                v7 = y - x
                continue
            if x < v0:
                e0, v0 = j, x
            if x + y < v1:
                e1, v1 = j, x + y
            if y < v2:
                e2, v2 = j, y
            if x - y > v3:
                e3, v3 = j, x - y
            if x > v4:
                e4, v4 = j, x
            if x + y > v5:
                e5, v5 = j, x + y
            if y > v6:
                e6, v6 = j, y
            if y - x > v7:
                e7, v7 = j, y - x
        z_min[k] = zmn
        z_max[k] = zmx
        closest[k] = bi
        dist[k] = best
        # points strictly inside the octagon of the extremes cannot be hull vertices; the
        # survivors go to the monotone chain
        if m_all > 16:
            ext = (e0, e1, e2, e3, e4, e5, e6, e7)  # counter-clockwise around the cloud
            ox = np.empty(8, dtype=np.float64)
            oy = np.empty(8, dtype=np.float64)
            ex = np.empty(8, dtype=np.float64)
            ey = np.empty(8, dtype=np.float64)
            edges = 0
            for e in range(8):
                p0 = ext[e]
                p1 = ext[(e + 1) % 8]
                if p0 == p1:
                    continue
                ox[edges] = xs_all[p0]
                oy[edges] = ys_all[p0]
                ex[edges] = xs_all[p1] - xs_all[p0]  # _cross's (ax − ox), (ay − oy)
                ey[edges] = ys_all[p1] - ys_all[p0]
                edges += 1
            if edges > 0:  # (all extremes at one index: nothing is inside)
                for j in range(m_all):
                    xj = xs_all[j]
                    yj = ys_all[j]
                    inside = True
                    for e in range(edges):
                        if ex[e] * (yj - oy[e]) - ey[e] * (xj - ox[e]) <= 0.0:
                            inside = False
                            break
                    keep[j] = not inside
        # the survivors without the copies: Andrew's chain pops a point for an equal one that
        # follows it in the sort (their turn is exactly 0) and the hull is made of coordinates,
        # so it is the same — except for a single distinct point, whose copies the chain keeps
        m = 0
        m_distinct = 0
        for j in range(m_all):
            m += keep[j]
            m_distinct += keep[j] and not copy[j]
        if m_distinct >= 2:
            for j in range(m_all):
                keep[j] = keep[j] and not copy[j]
            m = m_distinct
        xs = np.empty(m, dtype=np.float64)
        ys = np.empty(m, dtype=np.float64)
        m = 0
        for j in range(m_all):
            if keep[j]:
                xs[m] = xs_all[j]
                ys[m] = ys_all[j]
                m += 1
        # monotone chain on (x, y) in lexicographic order (ties in x are not short: a box face
        # seen head-on by a noise-free ray-caster returns hundreds of points at one x)
        order = _lexicographic_order(xs, ys)
        m = xs.shape[0]
        stack = np.empty(2 * m + 1, dtype=np.int64)
        t = 0
        for i in range(m):  # lower hull
            p = order[i]
            while t >= 2 and _cross(xs[stack[t - 2]], ys[stack[t - 2]], xs[stack[t - 1]], ys[stack[t - 1]], xs[p], ys[p]) <= 0.0:
                t -= 1
            stack[t] = p
            t += 1
        lower = t + 1
        for i in range(m - 2, -1, -1):  # upper hull
            p = order[i]
            while t >= lower and _cross(xs[stack[t - 2]], ys[stack[t - 2]], xs[stack[t - 1]], ys[stack[t - 1]], xs[p], ys[p]) <= 0.0:
                t -= 1
            stack[t] = p
            t += 1
        if m == 0:  # a missing label: no hull (the caller reports it)
            n_h = 0
        elif m == 1:
            n_h = 1
        else:
            n_h = t - 1  # the last point repeats the first
            if n_h < 1:  # all points coincide
                stack[0] = order[0]
                n_h = 1
        for i in range(n_h):
            hull_xy[h + i, 0] = xs[stack[i]]
            hull_xy[h + i, 1] = ys[stack[i]]
        h += n_h
        hull_offsets[k + 1] = h
    return n_labels, smallest, offsets, pts, z_min, z_max, closest, dist, hull_xy[:h], hull_offsets


def extract_obstacles(
    range_image: RangeImage,
    labels: np.ndarray,
    *,
    degenerate_buffer_m: float = DEGENERATE_BUFFER_M,
) -> list[Obstacle]:
    """Build one :class:`Obstacle` per label 1..K (labels must be numbered consecutively, as
    :func:`synsimplex.lidar.clustering.label_clusters` returns them), ordered by label.

    Args:
        range_image: the projected sweep (its ``xyz`` gives the returns).
        labels: (R, C) int labels, 0 = none, 1..K = clusters.
        degenerate_buffer_m: buffer radius for collinear / single-point hulls, m (> 0).
    """
    labels = np.asarray(labels)
    if labels.shape != range_image.range_m.shape or labels.dtype.kind not in "iu":
        raise ValueError(
            f"obstacle labels must be an integer array of shape {range_image.range_m.shape}, "
            f"got {labels.dtype} {labels.shape}"
        )
    if not (np.isfinite(degenerate_buffer_m) and degenerate_buffer_m > 0):
        raise ValueError(f"degenerate_buffer_m must be > 0, got {degenerate_buffer_m!r}")
    if labels.dtype not in (np.int32, np.int64):  # the kernel's two compiled label types
        labels = labels.astype(np.int64)
    return obstacles_from_groups(group_kernel(np.ascontiguousarray(labels), range_image.xyz), degenerate_buffer_m)


def obstacles_from_groups(grouped: tuple, degenerate_buffer_m: float = DEGENERATE_BUFFER_M) -> list[Obstacle]:
    """The :class:`Obstacle` list of a :func:`group_kernel` / :func:`group_at_kernel` result
    (what :func:`extract_obstacles` returns; raises ``ValueError`` on negative or non-consecutive
    labels). ``degenerate_buffer_m`` as there, not checked here.

    The footprints are :func:`geos_footprints`' polygons: the rings come from
    :func:`synsimplex.lidar.footprints.footprint_rings` (GEOS's coordinates, computed without it
    where certain) in one ``shapely.from_ragged_array`` call, and GEOS makes the rest."""
    n_labels, smallest, offsets, pts, z_min, z_max, closest, dist, hull_xy, hull_off = grouped
    if smallest < 0:
        raise ValueError(f"obstacle labels must be >= 0, got {int(smallest)}")
    if n_labels == 0:
        return []
    n_labels = int(n_labels)
    if KERNEL_GEOS:
        coords, ring_off, geom_off, status, first_empty = footprint_rings(
            offsets, hull_xy, hull_off, float(degenerate_buffer_m))
        if first_empty:
            raise ValueError(f"obstacle labels must be consecutive 1..{n_labels}; label {first_empty} has no pixel")
        polys = shapely.from_ragged_array(shapely.GeometryType.POLYGON, coords, (ring_off, geom_off))
        unsure = np.flatnonzero(status)  # (rare: an area or a buffer point GEOS decides)
        if unsure.size:
            polys[unsure] = geos_footprints(hull_xy, hull_off, unsure, degenerate_buffer_m)
    else:  # another GEOS: its own answers throughout
        if (np.diff(offsets) == 0).any():
            k = int(np.flatnonzero(np.diff(offsets) == 0)[0])
            raise ValueError(f"obstacle labels must be consecutive 1..{n_labels}; label {k + 1} has no pixel")
        polys = geos_footprints(hull_xy, hull_off, np.arange(n_labels), degenerate_buffer_m)
    # Python numbers once per array (tolist: the same values as float() / int() of each element)
    offs, zmin, zmax, dists = offsets.tolist(), z_min.tolist(), z_max.tolist(), dist.tolist()
    nearest = pts[closest].tolist()
    out: list[Obstacle] = []
    for k in range(n_labels):
        a, b = offs[k], offs[k + 1]
        out.append(
            Obstacle(
                footprint=polys[k],
                z_min_m=zmin[k],
                z_max_m=zmax[k],
                n_points=b - a,
                closest_point=tuple(nearest[k]),
                distance_m=dists[k],
                points=pts[a:b],
                label=k + 1,
            )
        )
    return out


def geos_footprints(hull_xy: np.ndarray, hull_offsets: np.ndarray, which: np.ndarray,
                    degenerate_buffer_m: float = DEGENERATE_BUFFER_M) -> np.ndarray:
    """The footprints of the clusters ``which`` (ascending indices) by GEOS alone: the polygon of
    each hull with 3 or more vertices whose area is > 0, else ``buffer(convex_hull(points),
    degenerate_buffer_m, quad_segs=4)`` of its hull's points (a point or a segment). What
    :func:`~synsimplex.lidar.footprints.footprint_rings` reproduces (its tests' oracle)."""
    n_hull = np.diff(hull_offsets)[which]
    rows = np.repeat(hull_offsets[which] - np.cumsum(n_hull) + n_hull, n_hull) + np.arange(int(n_hull.sum()))
    xy = hull_xy[rows]
    polys = np.empty(which.size, dtype=object)
    full = n_hull >= 3
    if full.any():
        ring_idx = np.repeat(np.arange(int(full.sum())), n_hull[full])
        polys[full] = shapely.polygons(shapely.linearrings(xy[np.repeat(full, n_hull)], indices=ring_idx))
    thin = ~full | ~(shapely.area(np.where(full, polys, None)) > 0.0)
    if thin.any():  # all at once: hull (a point or a segment) of each, buffered
        points = shapely.multipoints(xy[np.repeat(thin, n_hull)], indices=np.repeat(np.arange(int(thin.sum())), n_hull[thin]))
        polys[thin] = shapely.buffer(shapely.convex_hull(points), degenerate_buffer_m, quad_segs=QUAD_SEGS)
    return polys


__all__ = [
    "DEGENERATE_BUFFER_M",
    "Obstacle",
    "extract_obstacles",
    "geos_footprints",
    "group_at_kernel",
    "group_kernel",
    "obstacles_from_groups",
]
