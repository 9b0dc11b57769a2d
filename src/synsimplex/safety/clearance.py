"""Ver's first-hit search without GEOS where the answer is certain (issue 19; docs/safety.md "Ver",
docs/benchmarks.md "Safety-layer stages per tick").

Ver asks, for each sweep part (the convex hull of the ego rectangles at two consecutive poses) and
each keep-out polygon, whether GEOS's ``dwithin(part, keep_out, tol)`` holds. :func:`first_certain_hits`
answers that in one numba pass with plain floating-point geometry, and answers only where the
float error cannot matter:

* the distance d of two polygons is 0 if their boundaries meet or one contains the other, else
  the smallest distance between a segment of one and a segment of the other;
* the kernel computes that distance with an absolute error far below ``eps`` (a few ulps of the
  coordinates' magnitude; ``eps`` = 1e-7 m + 1e-12 × the largest coordinate), so
  ``d ≤ tol − eps`` → within (certain), ``d > tol + eps`` → not within (certain; the containment
  tests then look at points more than ``eps`` from the other boundary, where the ray-crossing
  parity is exact), and anything in between is **ambiguous**: left to GEOS, as are parts whose
  hull is degenerate and keep-outs that are not a single polygon without holes.

So the verdicts are GEOS's own, bit for bit, for every pair (tests/safety/test_clearance.py
checks them against GEOS, near-ties included)."""

from __future__ import annotations

import math

import numpy as np

from synsimplex.jit import kernel

#: absolute part of the ambiguity band around tol, m (the rounding of the distances is ~1e-13 m
#: at road scale; a pair whose distance is this close to tol is decided by GEOS)
AMBIGUITY_M = 1e-7
#: relative part of the band (× the largest |coordinate|, m)
AMBIGUITY_REL = 1e-12


@kernel
def xy_order(pts):
    """The indices of ``pts`` (N, 2) sorted by (x, y) (an insertion sort: a few dozen points)."""
    n = pts.shape[0]
    order = np.arange(n)
    for i in range(1, n):
        j = i
        while j > 0 and (pts[order[j - 1], 0] > pts[order[j], 0]
                         or (pts[order[j - 1], 0] == pts[order[j], 0] and pts[order[j - 1], 1] > pts[order[j], 1])):
            order[j - 1], order[j] = order[j], order[j - 1]
            j -= 1
    return order


@kernel
def _hull_ccw(pts, out):
    """Andrew's monotone chain: the convex hull of ``pts`` (N, 2) counter-clockwise into ``out``
    (2N, 2) without collinear vertices; returns the vertex count (< 3: degenerate)."""
    n = pts.shape[0]
    order = xy_order(pts)
    m = 0
    for step in range(2):  # the lower chain left to right, then the upper chain back
        floor = 2 if step == 0 else m + 1
        for jj in range(n if step == 0 else n - 1):
            j = order[jj] if step == 0 else order[n - 2 - jj]
            x, y = pts[j, 0], pts[j, 1]
            while m >= floor:
                ax, ay = out[m - 2, 0], out[m - 2, 1]
                bx, by = out[m - 1, 0], out[m - 1, 1]
                if (bx - ax) * (y - ay) - (by - ay) * (x - ax) > 0.0:
                    break
                m -= 1
            out[m, 0] = x
            out[m, 1] = y
            m += 1
    return m - 1  # (the upper chain ends on the first point)


@kernel(inline="always")
def _point_segment(px, py, ax, ay, bx, by):
    """Distance (m) from (px, py) to the segment a–b."""
    ex, ey = bx - ax, by - ay
    len2 = ex * ex + ey * ey
    t = 0.0
    if len2 > 0.0:
        t = ((px - ax) * ex + (py - ay) * ey) / len2
        t = min(1.0, max(0.0, t))
    return math.hypot(px - (ax + t * ex), py - (ay + t * ey))


@kernel(inline="always")
def _segment_segment(ax, ay, bx, by, cx, cy, dx, dy):
    """Distance (m) between the segments a–b and c–d (0 where they cross)."""
    d1 = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    d2 = (bx - ax) * (dy - ay) - (by - ay) * (dx - ax)
    d3 = (dx - cx) * (ay - cy) - (dy - cy) * (ax - cx)
    d4 = (dx - cx) * (by - cy) - (dy - cy) * (bx - cx)
    if ((d1 > 0.0 and d2 < 0.0) or (d1 < 0.0 and d2 > 0.0)) and ((d3 > 0.0 and d4 < 0.0) or (d3 < 0.0 and d4 > 0.0)):
        return 0.0
    return min(min(_point_segment(ax, ay, cx, cy, dx, dy), _point_segment(bx, by, cx, cy, dx, dy)),
               min(_point_segment(cx, cy, ax, ay, bx, by), _point_segment(dx, dy, ax, ay, bx, by)))


@kernel(inline="always")
def _inside_ring(px, py, ring, r0, r1):
    """Ray-crossing parity of (px, py) against the closed ring ring[r0:r1] (last = first)."""
    inside = False
    for q in range(r0, r1 - 1):
        ax, ay = ring[q, 0], ring[q, 1]
        bx, by = ring[q + 1, 0], ring[q + 1, 1]
        if (ay > py) != (by > py):
            x_cross = ax + (py - ay) * (bx - ax) / (by - ay)
            if px < x_cross:
                inside = not inside
    return inside


@kernel
def _pair_verdict(hull, m, coords, q0, q1, tol, eps):
    """1: dwithin(hull[:m], polygon coords[q0:q1]) certainly holds, -1: certainly not, 0: ambiguous
    (also a degenerate hull or ring: fewer than 3 vertices)."""
    if m < 3 or q1 - q0 < 4:
        return 0
    best = math.inf
    far = tol + eps
    hx0 = hx1 = hull[0, 0]
    hy0 = hy1 = hull[0, 1]
    for a in range(1, m):
        hx0, hx1 = min(hx0, hull[a, 0]), max(hx1, hull[a, 0])
        hy0, hy1 = min(hy0, hull[a, 1]), max(hy1, hull[a, 1])
    for q in range(q0, q1 - 1):
        # the gap of a segment's box to the hull's box is a lower bound of its distance: a segment
        # farther than the best so far, or than tol + eps (it cannot change the verdict), is skipped
        gap_x = max(min(coords[q, 0], coords[q + 1, 0]) - hx1, hx0 - max(coords[q, 0], coords[q + 1, 0]))
        gap_y = max(min(coords[q, 1], coords[q + 1, 1]) - hy1, hy0 - max(coords[q, 1], coords[q + 1, 1]))
        if max(gap_x, gap_y) > min(best, far):
            continue
        for a in range(m):
            b = a + 1 if a + 1 < m else 0
            d = _segment_segment(hull[a, 0], hull[a, 1], hull[b, 0], hull[b, 1],
                                 coords[q, 0], coords[q, 1], coords[q + 1, 0], coords[q + 1, 1])
            if d < best:
                best = d
                if best <= tol - eps:
                    return 1
    if best <= tol + eps:
        return 0
    # the boundaries are more than tol + eps apart: within only if one contains the other
    if _inside_ring(hull[0, 0], hull[0, 1], coords, q0, q1):
        return 1
    closed = np.empty((m + 1, 2))
    closed[:m] = hull[:m]
    closed[m] = hull[0]
    if _inside_ring(coords[q0, 0], coords[q0, 1], closed, 0, m + 1):
        return 1
    return -1


@kernel
def first_certain_hits(pairs, near, coords, starts, simple, tol):
    """Per keep-out k, the first part i (row-major) with a certain dwithin(hull(pairs[i]), keep-out k,
    tol) among the candidates ``near[i, k]`` (-1 if none), and the ambiguous candidates before it
    (rows, cols; row-major) that GEOS must decide. Keep-out k's vertices are
    coords[starts[k]:starts[k + 1]] (its closed exterior ring); ``simple[k]`` False (not a single
    polygon without holes) leaves all of its candidates to GEOS, as does a part with a degenerate
    hull. Finite coordinates only (the caller checks)."""
    n_p, n_k = near.shape
    scale = 0.0
    for i in range(pairs.shape[0]):
        for j in range(pairs.shape[1]):
            scale = max(scale, abs(pairs[i, j, 0]), abs(pairs[i, j, 1]))
    for q in range(coords.shape[0]):
        scale = max(scale, abs(coords[q, 0]), abs(coords[q, 1]))
    eps = AMBIGUITY_M + AMBIGUITY_REL * scale
    first = np.full(n_k, -1, dtype=np.int64)
    amb_rows = np.empty(n_p * n_k, dtype=np.int64)
    amb_cols = np.empty(n_p * n_k, dtype=np.int64)
    n_amb = 0
    hull = np.empty((2 * pairs.shape[1], 2))
    for i in range(n_p):
        m = -1  # the part's hull, built on its first candidate
        for k in range(n_k):
            if first[k] >= 0 or not near[i, k]:
                continue
            if m < 0:
                m = _hull_ccw(pairs[i], hull)
            verdict = 0
            if simple[k]:
                verdict = _pair_verdict(hull, m, coords, starts[k], starts[k + 1], tol, eps)
            if verdict > 0:
                first[k] = i
            elif verdict == 0:
                amb_rows[n_amb] = i
                amb_cols[n_amb] = k
                n_amb += 1
    return first, amb_rows[:n_amb], amb_cols[:n_amb]


__all__ = ["AMBIGUITY_M", "AMBIGUITY_REL", "first_certain_hits"]
