"""The tracked footprints' distance from the sensor and largest x without GEOS (issue 19; docs/safety.md
"Frames"): what ``shapely.distance(footprint, origin)`` and ``shapely.bounds(footprint)[2]`` answer,
in one numba call for all footprints of a tick.

GEOS's distance of a point to a polygon (DistanceOp) is 0 when the point is not in the polygon's
exterior, else the smallest ``Distance::pointToSegment`` over the ring's segments, in ring order. The
kernel makes the same floating-point operations in the same order — for segment a→b and point p:
a == b → |p − a|; r = ((p − a)·(b − a)) / |b − a|² ≤ 0 → |p − a|; r ≥ 1 → |p − b|; else
|((a_y − p_y)(b_x − a_x) − (a_x − p_x)(b_y − a_y)) / |b − a|²| · sqrt(|b − a|²), with |q| =
sqrt(q_x² + q_y²) — so the same float (tests/safety/test_tracking_kernels.py holds it to GEOS on
random and degenerate polygons). Whether the sensor is inside is the exact ray-crossing parity of
:func:`~synsimplex.safety.zone_kernels.point_in_ring` (GEOS's rule: half-open crossings, exact
orientation); where that is uncertain (the sensor near the line of an edge) the kernel says so and
the caller asks GEOS. For finite coordinates the bounds' largest x is the ring's largest x."""

from __future__ import annotations

import math

import numpy as np

from synsimplex.jit import kernel
from synsimplex.safety.zone_kernels import UNCERTAIN, point_in_ring


@kernel(inline="always")
def _norm(dx, dy):
    return math.sqrt(dx * dx + dy * dy)


@kernel(error_model="numpy")
def point_segment_distance(px, py, ax, ay, bx, by):
    """GEOS's ``Distance::pointToSegment`` (module docstring), m. (IEEE division, as in C++: a
    |b − a|² that underflows to 0 gives inf or NaN, not numba's ZeroDivisionError.)"""
    if ax == bx and ay == by:
        return _norm(px - ax, py - ay)
    len2 = (bx - ax) * (bx - ax) + (by - ay) * (by - ay)
    r = ((px - ax) * (bx - ax) + (py - ay) * (by - ay)) / len2
    if r <= 0.0:
        return _norm(px - ax, py - ay)
    if r >= 1.0:
        return _norm(px - bx, py - by)
    s = ((ay - py) * (bx - ax) - (ax - px) * (by - ay)) / len2
    return abs(s) * math.sqrt(len2)


@kernel(error_model="numpy")
def ring_measures(coords, index, holes):
    """(distance, x_max, ok) of polygons k whose rings are the rows of ``coords`` (V, 2) with
    ``index`` k (``shapely.get_coordinates(..., return_index=True)``), ``holes[k]`` their interior
    rings: GEOS's distance from the origin (m) and the largest x (m) of each polygon without holes.
    ok False (the values then meaningless): some polygon has a hole, fewer than 4 rows or a
    non-finite coordinate, or the origin's side of its ring is uncertain."""
    n = holes.shape[0]
    dist = np.empty(n)
    x_max = np.empty(n)
    s = 0
    for k in range(n):
        e = s
        while e < index.shape[0] and index[e] == k:
            e += 1
        if e - s < 4 or holes[k] != 0:
            return dist, x_max, False
        ring = coords[s:e]
        s = e
        top = -np.inf
        for q in range(ring.shape[0]):
            if not (np.isfinite(ring[q, 0]) and np.isfinite(ring[q, 1])):
                return dist, x_max, False
            top = max(top, ring[q, 0])
        x_max[k] = top
        inside = point_in_ring(0.0, 0.0, ring[:-1])
        if inside == UNCERTAIN:
            return dist, x_max, False
        if inside == 1:
            dist[k] = 0.0
            continue
        best = np.inf
        for i in range(ring.shape[0] - 1):
            d = point_segment_distance(0.0, 0.0, ring[i, 0], ring[i, 1], ring[i + 1, 0], ring[i + 1, 1])
            if d < best:
                best = d
        dist[k] = best
    return dist, x_max, s == index.shape[0]


__all__ = ["point_segment_distance", "ring_measures"]
