"""The keep-outs' convex hull and round buffer without GEOS (issue 19, fifth pass;
docs/safety.md "Keep-outs", docs/benchmarks.md "Safety-layer stages per tick").

A keep-out is ``buffer(hull, margin)`` (round joins, 16 segments a quadrant: shapely's defaults).
For a strictly convex clockwise ring (GEOS's hulls) GEOS's buffer is its raw offset curve as it
stands: every corner is an outside turn (a round fillet), the input simplifier deletes nothing (it
deletes concave vertices only), and the curve does not cross itself, so noding and polygon building
return it unchanged, from the same start point. :func:`round_buffers` builds that curve with the
offset-curve generator's float operations in its order (offset segments, atan2 fillet angles,
``(int)(angle / quantum + 0.5)`` segments, ``start + (−i)·inc`` with libm cos / sin snapped to 0
below 5e-16, a corner whose offset ends are within 1e-3 × the distance left without a fillet, a
point within 1e-4 × the distance of the last one dropped — the thresholds of the GEOS that shapely
ships, 3.14, measured against it) and answers only where nothing can differ: a ring whose
orientation is not certain under floating-point error, or with a distance or sine within 0.1 % of
one of those thresholds, fewer than 3 vertices or counter-clockwise, is flagged and left to GEOS.
``tests/safety/test_buffer_kernel.py`` checks the curves against GEOS's to the bit (on 5,800 campaign
keep-outs all but 3 were answered, every one GEOS's).

The hull itself (:func:`convex_hulls`): GEOS's ``convex_hull`` of a point set is its strict vertices
(exact predicates), clockwise from the lowest point (the leftmost of the lowest), closed; Andrew's
monotone chain with orientation tests that are certain under floating-point error gives the same
vertices, read in GEOS's order. A set with an uncertain or exactly collinear orientation test, or
fewer than 3 hull vertices (GEOS: a line or a point), is left to GEOS."""

from __future__ import annotations

import math

import numpy as np

from synsimplex.jit import kernel
from synsimplex.lidar.footprints import fillet_point  # (GEOS's fillet points: one copy, the detector's)
from synsimplex.safety.clearance import xy_order

#: segments per quarter circle of the keep-outs' round joins (shapely's ``buffer`` default)
QUAD_SEGS = 16
#: a point closer than this × the distance to the last one is dropped (measured on GEOS 3.14: its
#: offset-curve vertex snap, tests/safety/test_buffer_kernel.py)
_SNAP_FACTOR = 1e-4
#: an outside turn whose offset ends are closer than this × the distance gets no fillet
_SEPARATION_FACTOR = 1e-3
#: relative half-width of the bands around those thresholds where the kernel leaves the ring to
#: GEOS (a distance there could round either way between the kernel's and GEOS's arithmetic)
_BAND = 1e-3


@kernel(inline="always")
def _turn(ax, ay, bx, by, cx, cy):
    """The orientation of a→b→c: -1 certainly clockwise, 1 certainly counter-clockwise, 0 unsure
    (a bound 10× GEOS's orientation filter's: beyond it the sign is exact)."""
    left = (ax - cx) * (by - cy)
    right = (ay - cy) * (bx - cx)
    det = left - right
    bound = 1e-14 * (abs(left) + abs(right))
    if det > bound:
        return 1
    if -det > bound:
        return -1
    return 0


@kernel(inline="always")
def _add(out, m, x, y, snap):
    """GEOS's addPt: append (x, y) unless it is within ``snap`` of the last point. Returns the new
    count, or -1 where the distance is too close to ``snap`` to be sure of GEOS's answer."""
    if m > 0:
        d = math.sqrt((x - out[m - 1, 0]) ** 2 + (y - out[m - 1, 1]) ** 2)
        if d < (1.0 - _BAND) * snap:
            return m
        if d <= (1.0 + _BAND) * snap:
            return -1
    out[m, 0] = x
    out[m, 1] = y
    return m + 1


@kernel(inline="always")
def _offset_end(ax, ay, bx, by, dist):
    """The left offset by ``dist`` of the segment a→b: (p0x, p0y, p1x, p1y) (computeOffsetSegment)."""
    dx = bx - ax
    dy = by - ay
    length = math.sqrt(dx * dx + dy * dy)
    ux = dist * dx / length
    uy = dist * dy / length
    return ax - uy, ay + ux, bx - uy, by + ux


@kernel
def _ring_buffer(ring, dist, out):
    """The buffer curve of the closed clockwise ring ``ring`` (n+1, 2) into ``out``; its point count,
    or < 0 when GEOS's answer is not certain (see the module; the value says which check: -2 too few
    vertices or no margin, -3 orientation, -4 fillet or not, -5 fillet count, -6 sine snap, -1 point
    drop)."""
    n = ring.shape[0] - 1
    if n < 3 or not dist > 0.0:
        return -2
    for i in range(n):  # strictly convex and clockwise at every vertex, certainly
        a = ring[(i + n - 1) % n]
        c = ring[(i + 1) % n]
        if _turn(a[0], a[1], ring[i, 0], ring[i, 1], c[0], c[1]) != -1:
            return -3
        dx, dy = c[0] - ring[i, 0], c[1] - ring[i, 1]
        if not 0.0 < dx * dx + dy * dy < math.inf:  # (an edge whose length underflows: GEOS divides by 0)
            return -2
    quantum = math.pi / 2.0 / QUAD_SEGS
    snap = dist * _SNAP_FACTOR
    m = 0
    for i in range(1, n + 1):
        s0 = ring[(i + n - 2) % n]
        s1 = ring[i - 1]
        s2 = ring[i % n]
        _a, _b, e0x, e0y = _offset_end(s0[0], s0[1], s1[0], s1[1], dist)  # offset0.p1
        b0x, b0y, _c, _d = _offset_end(s1[0], s1[1], s2[0], s2[1], dist)  # offset1.p0
        sep = math.sqrt((e0x - b0x) ** 2 + (e0y - b0y) ** 2)
        if sep < (1.0 - _BAND) * _SEPARATION_FACTOR * dist:  # a nearly straight corner: its first offset end only
            m = _add(out, m, e0x, e0y, snap)
            if m < 0:
                return -1
            continue
        if sep <= (1.0 + _BAND) * _SEPARATION_FACTOR * dist:  # (unsure which)
            return -4
        # the offset end, the fillet from it, the next offset's start (GEOS adds each end twice, as
        # the turn's and as the fillet's: the second, at distance 0, is always dropped)
        m = _add(out, m, e0x, e0y, snap)
        if m < 0:
            return -1
        start = math.atan2(e0y - s1[1], e0x - s1[0])
        end = math.atan2(b0y - s1[1], b0x - s1[0])
        if start <= end:  # clockwise
            start += 2.0 * math.pi
        total = abs(start - end)
        steps = total / quantum + 0.5
        n_seg = int(steps)
        if steps - n_seg < 1e-9 or n_seg + 1 - steps < 1e-9:  # (a count on a near-tie)
            return -5
        if n_seg >= 1:
            inc = total / n_seg
            for k in range(n_seg):
                x, y = fillet_point(s1[0], s1[1], start, inc, k, dist)
                if x != x:
                    return -6
                m = _add(out, m, x, y, snap)
                if m < 0:
                    return -1
        m = _add(out, m, b0x, b0y, snap)
        if m < 0:
            return -1
    if out[0, 0] != out[m - 1, 0] or out[0, 1] != out[m - 1, 1]:
        out[m, 0] = out[0, 0]
        out[m, 1] = out[0, 1]
        m += 1
    return m


@kernel
def round_buffers(coords, starts, dist):
    """The buffer curves of the closed rings coords[starts[k]:starts[k + 1]] (m) by ``dist`` (m):
    (points, their ring starts (K + 1), ok (K,)); a ring with ok False has no points (GEOS's)."""
    n_k = starts.shape[0] - 1
    ok = np.zeros(n_k, dtype=np.bool_)
    # each vertex: its offset ends and at most one fillet point per quantum of its turn (≤ 2π)
    cap = 0
    for k in range(n_k):
        cap += (starts[k + 1] - starts[k]) * (4 * QUAD_SEGS + 4) + 1
    pts = np.empty((cap, 2))
    out_starts = np.zeros(n_k + 1, dtype=np.int64)
    row = 0
    for k in range(n_k):
        size = (starts[k + 1] - starts[k]) * (4 * QUAD_SEGS + 4) + 1
        m = _ring_buffer(coords[starts[k]:starts[k + 1]], dist, pts[row:row + size])
        if m > 0:
            ok[k] = True
            row += m
        out_starts[k + 1] = row
    return pts[:row].copy(), out_starts, ok


__all__ = ["QUAD_SEGS", "certainly_simple_convex", "convex_hulls", "round_buffers"]


@kernel(inline="always")
def _after(pts, a, b):
    """Point a comes after point b in (x, y) order (xy_order's swap test)."""
    return pts[a, 0] > pts[b, 0] or (pts[a, 0] == pts[b, 0] and pts[a, 1] > pts[b, 1])


#: run length of :func:`_sorted_by_xy`'s insertion-sorted runs
_RUN = 8


@kernel
def _sorted_by_xy(pts):
    """The indices of ``pts`` (N, 2) sorted by (x, y), points that compare equal in their input
    order: :func:`~synsimplex.safety.clearance.xy_order`'s order (a stable insertion sort: N²/4
    swaps for the keep-outs' ~100 points), by a stable bottom-up merge sort of insertion-sorted
    runs with the same comparison (a stable sort's order is unique; a NaN point, which makes the
    comparison no order, is left to GEOS by :func:`_hull_cw` whatever the order)."""
    n = pts.shape[0]
    if n <= 2 * _RUN:
        return xy_order(pts)
    src = np.arange(n)
    for lo in range(0, n, _RUN):
        for i in range(lo + 1, min(lo + _RUN, n)):
            j = i
            while j > lo and _after(pts, src[j - 1], src[j]):
                src[j - 1], src[j] = src[j], src[j - 1]
                j -= 1
    dst = np.empty(n, dtype=src.dtype)
    width = _RUN
    while width < n:
        for lo in range(0, n, 2 * width):
            mid, hi = min(lo + width, n), min(lo + 2 * width, n)
            i, j = lo, mid
            for k in range(lo, hi):  # the left one unless the right one comes strictly before it
                if i < mid and (j >= hi or not _after(pts, src[i], src[j])):
                    dst[k] = src[i]
                    i += 1
                else:
                    dst[k] = src[j]
                    j += 1
        src, dst = dst, src
        width *= 2
    return src


@kernel
def _hull_cw(pts, out):
    """The convex hull of ``pts`` (N, 2) as GEOS's ``convex_hull`` gives it: its strict vertices
    (collinear and repeated points dropped), clockwise, from the lowest point (the leftmost of the
    lowest), closed, into ``out`` (N + 1, 2); the vertex count + 1, or -1 where an orientation test
    is not certain (or exactly collinear) or fewer than 3 vertices remain (GEOS decides)."""
    n = pts.shape[0]
    order = _sorted_by_xy(pts)
    chain = np.empty(2 * n + 1, dtype=np.int64)
    m = 0
    for step in range(2):  # Andrew's monotone chain: the lower hull left to right, the upper back
        floor = 2 if step == 0 else m + 1
        for jj in range(n if step == 0 else n - 1):
            j = order[jj] if step == 0 else order[n - 2 - jj]
            if m > 0 and pts[chain[m - 1], 0] == pts[j, 0] and pts[chain[m - 1], 1] == pts[j, 1]:
                continue  # a repeated point
            while m >= floor:
                a, b = chain[m - 2], chain[m - 1]
                turn = _turn(pts[a, 0], pts[a, 1], pts[b, 0], pts[b, 1], pts[j, 0], pts[j, 1])
                if turn == 1:
                    break
                if turn == 0:
                    return -1
                m -= 1
            chain[m] = j
            m += 1
    m -= 1  # (the upper chain ends on the first point)
    if m < 3:
        return -1
    low = 0  # GEOS's start: the lowest point, the leftmost of those
    for k in range(1, m):
        p, q = chain[k], chain[low]
        if pts[p, 1] < pts[q, 1] or (pts[p, 1] == pts[q, 1] and pts[p, 0] < pts[q, 0]):
            low = k
    for k in range(m + 1):  # counter-clockwise chain read backwards from the lowest point
        idx = chain[(low - k) % m]
        out[k, 0] = pts[idx, 0]
        out[k, 1] = pts[idx, 1]
    return m + 1


@kernel
def convex_hulls(pts, starts):
    """:func:`_hull_cw` of each point group pts[starts[k]:starts[k + 1]]: (the hull rings' points, their
    starts (K + 1), ok (K,)); a group with ok False has no points (GEOS's)."""
    n_k = starts.shape[0] - 1
    ok = np.zeros(n_k, dtype=np.bool_)
    out = np.empty((pts.shape[0] + n_k, 2))
    out_starts = np.zeros(n_k + 1, dtype=np.int64)
    row = 0
    for k in range(n_k):
        size = starts[k + 1] - starts[k] + 1
        m = _hull_cw(pts[starts[k]:starts[k + 1]], out[row:row + size])
        if m > 0:
            ok[k] = True
            row += m
        out_starts[k + 1] = row
    return out[:row].copy(), out_starts, ok


@kernel(inline="always")
def _upper(dx, dy):
    """The direction (dx, dy) lies in the half-open upper half-plane of angles [0, π)."""
    return dy > 0.0 or (dy == 0.0 and dx > 0.0)


@kernel
def certainly_simple_convex(coords, starts):
    """ok[k]: the closed ring coords[starts[k]:starts[k + 1]] is certainly a simple convex polygon, so
    GEOS's ``is_valid`` holds for the polygon of it: finite, closed, at least 3 vertices, every vertex a
    turn of the same certain sign (:func:`_turn`: exact beyond its bound, so no repeated or collinear
    vertex), and the edge directions wind once: a polygon whose turns all have one sign is convex
    and simple exactly when its total turning is one revolution (a pentagram's is two).

    The winding is counted exactly: each turn rotates the edge direction by less than π (its
    sign is certain), always the same way, so the directions go round k times and pass from the
    upper half-plane of angles [0, π) to the lower one exactly k times; the half-plane of a
    direction is the signs of its coordinate differences, which floating-point subtraction gets
    right. False says only "not certain" (for shapely's ``is_valid`` to decide). Lets the layer skip
    ``is_valid`` on the kernels' keep-outs (docs/safety.md "Keep-outs")."""
    n_k = starts.shape[0] - 1
    ok = np.zeros(n_k, dtype=np.bool_)
    for k in range(n_k):
        r0 = starts[k]
        n = starts[k + 1] - r0 - 1
        if n < 3 or coords[r0, 0] != coords[r0 + n, 0] or coords[r0, 1] != coords[r0 + n, 1]:
            continue
        sign = 0
        passes = 0
        good = True
        for i in range(n):
            ax, ay = coords[r0 + (i + n - 1) % n, 0], coords[r0 + (i + n - 1) % n, 1]
            bx, by = coords[r0 + i, 0], coords[r0 + i, 1]
            cx, cy = coords[r0 + (i + 1) % n, 0], coords[r0 + (i + 1) % n, 1]
            if not (math.isfinite(bx) and math.isfinite(by)):
                good = False
                break
            turn = _turn(ax, ay, bx, by, cx, cy)
            if turn == 0 or (sign != 0 and turn != sign):
                good = False
                break
            sign = turn
            if _upper(bx - ax, by - ay) and not _upper(cx - bx, cy - by):
                passes += 1
        ok[k] = good and passes == 1
    return ok
