"""The obstacles' footprint rings without GEOS where GEOS's answer is certain (issue 19, det10;
docs/design.md §"LiDAR safety perception", docs/benchmarks.md "Issue 19").

:func:`synsimplex.lidar.obstacles.obstacles_from_groups` makes each cluster's footprint from its
hull (:func:`~synsimplex.lidar.obstacles.group_kernel`): the hull's polygon when its area is > 0,
else GEOS's ``buffer(convex_hull(points), degenerate_buffer_m, quad_segs=4)`` of the hull's points
(a point or a segment). :func:`footprint_rings` gives the same rings, coordinate for coordinate:

* a hull of 3 or more vertices: the ring as ``shapely.linearrings`` closes it, where the area's
  sign is certain — GEOS's shoelace sum (``Area::ofRingSigned``) is evaluated with its operations
  and accepted only beyond its floating-point error bound (a nonzero sum there is nonzero in
  any evaluation order), so ``area > 0`` holds for GEOS too;
* a point (one vertex, or two equal ones: GEOS's hull of them is the point): GEOS's circle
  (``OffsetSegmentGenerator::createCircle``: the point + (d, 0), then a clockwise fillet from
  angle 0 to 2π in ``(int)(2π / quantum + 0.5)`` steps);
* a segment (two vertices, GEOS's hull keeps their order): GEOS's round-capped line curve
  (``OffsetCurveBuilder::computeLineBufferCurve``: the left offset's end, the cap around the end
  point — offset ends and a clockwise fillet from heading + π/2 to heading − π/2 —, the way back,
  the cap around the start point, closed).

The curves are built with GEOS's float operations in its order (offset segments ``side · d · dx /
len``, libm atan2 / cos / sin, fillet angles ``start + (−i) · inc``, sines and cosines below 5e-16
snapped to 0 as ``Angle::sinCosSnap`` does), and GEOS's noding and polygon building return such a
simple convex curve unchanged from its start point (tests/lidar/test_footprint_rings.py checks the
rings against GEOS to the bit on campaign and random hulls). Whatever could differ is left to GEOS
(status > 0): an area within its error bound, a point GEOS's vertex snap could keep or drop (a
distance between 1e-8 and 1e-2 × the buffer distance: GEOS's snap lies inside that band), a sine
within 0.1 % of the snap bound, non-finite coordinates, a GEOS other than the 3.14 measured
against (:data:`KERNEL_GEOS`).
"""

from __future__ import annotations

import math

import numpy as np
import shapely

from synsimplex.jit import kernel

#: segments per quarter circle of the degenerate (point / segment) footprints' buffers
QUAD_SEGS = 4
#: GEOS's fillet angle quantum for :data:`QUAD_SEGS` (``MATH_PI / 2.0 / quadrantSegments``)
_QUANTUM = math.pi / 2.0 / QUAD_SEGS
#: a curve point closer than this × the buffer distance to the last one is certainly dropped by
#: GEOS's vertex snap, one farther than :data:`_SURE_KEEP` × the distance certainly kept
_SURE_DROP = 1e-8
_SURE_KEEP = 1e-2
#: GEOS's Angle::sinCosSnap bound and the relative band around it the kernel leaves to GEOS
_ZERO_SNAP = 5e-16
_BAND = 1e-3
#: a nonzero shoelace sum is certain beyond this × (vertices + 3) × the sum of its terms' magnitudes
#: (~9 float epsilons per term: over twice the rounding error bound of any evaluation order)
_AREA_BOUND = 1e-15
#: the GEOS whose buffer and area the kernel reproduces (measured against 3.14.1)
KERNEL_GEOS = shapely.geos_version[:2] == (3, 14)

#: status of a footprint: the kernel's ring; a hull left to GEOS's polygon and area test; a
#: point / segment left to GEOS's buffer; a label without a hull (no pixel)
RING, GEOS_AREA, GEOS_BUFFER, NO_HULL = 0, 1, 2, 3


@kernel(inline="always")
def _add(out, m, x, y, dist):
    """GEOS's OffsetSegmentString.addPt: append (x, y) unless within the vertex snap of the last
    point. The new count, or -1 where the distance lies in the band where GEOS's snap may lie (or
    ``out`` is full: never for the curves here, a guard against writing past it)."""
    if m > 0:
        d = math.sqrt((x - out[m - 1, 0]) ** 2 + (y - out[m - 1, 1]) ** 2)
        if d < _SURE_DROP * dist:
            return m
        if not d > _SURE_KEEP * dist:
            return -1
    if m >= out.shape[0]:
        return -1
    out[m, 0] = x
    out[m, 1] = y
    return m + 1


@kernel(inline="always")
def sin_cos_snapped(v):
    """GEOS's Angle::sinCosSnap of a fillet's sine or cosine: |v| < 5e-16 → 0; NaN near that bound
    (unsure). Shared with the keep-outs' buffers (safety/buffer_kernel.py)."""
    if abs(v) < (1.0 - _BAND) * _ZERO_SNAP:
        return 0.0
    if abs(v) <= (1.0 + _BAND) * _ZERO_SNAP:
        return math.nan
    return v


@kernel(inline="always")
def fillet_point(px, py, start, inc, k, dist):
    """Point ``k`` of GEOS's addDirectedFillet about (px, py) at ``dist`` (m): the angle
    ``start + (−k)·inc`` (rad), its cosine and sine snapped (:func:`sin_cos_snapped`); (NaN, NaN)
    where a snap is unsure. Shared with the keep-outs' buffers (safety/buffer_kernel.py)."""
    angle = start + float(-k) * inc
    c = sin_cos_snapped(math.cos(angle))
    s = sin_cos_snapped(math.sin(angle))
    if c != c or s != s:
        return math.nan, math.nan
    return px + dist * c, py + dist * s


@kernel(inline="always")
def _fillet(out, m, px, py, start, end, dist):
    """addDirectedFillet, clockwise, about (px, py) from angle ``start`` to ``end`` (rad), the end
    excluded. The new count, or -1 (unsure)."""
    total = abs(start - end)
    steps = total / _QUANTUM + 0.5
    n_seg = int(steps)
    if steps - n_seg < 1e-9 or n_seg + 1 - steps < 1e-9 or n_seg < 1:  # (a count on a near-tie)
        return -1
    inc = total / n_seg
    for i in range(n_seg):
        x, y = fillet_point(px, py, start, inc, i, dist)
        if x != x:
            return -1
        m = _add(out, m, x, y, dist)
        if m < 0:
            return -1
    return m


@kernel(inline="always")
def _offset_end(ax, ay, bx, by, dist, side):
    """computeOffsetSegment's p1: the end of segment a→b offset by ``dist`` to the left (side 1.0)
    or the right (−1.0)."""
    dx = bx - ax
    dy = by - ay
    length = math.sqrt(dx * dx + dy * dy)
    ux = side * dist * dx / length
    uy = side * dist * dy / length
    return bx - uy, by + ux


@kernel(inline="always")
def _cap(out, m, ax, ay, bx, by, dist):
    """addLineEndCap (round) at b of segment a→b: its left offset end, the fillet, its right one."""
    lx, ly = _offset_end(ax, ay, bx, by, dist, 1.0)
    rx, ry = _offset_end(ax, ay, bx, by, dist, -1.0)
    heading = math.atan2(by - ay, bx - ax)
    m = _add(out, m, lx, ly, dist)
    if m < 0:
        return -1
    m = _fillet(out, m, bx, by, heading + math.pi / 2.0, heading - math.pi / 2.0, dist)
    if m < 0:
        return -1
    return _add(out, m, rx, ry, dist)


@kernel(inline="always")
def _close(out, m):
    """closeRing: repeat the first point unless the last equals it (-1: ``out`` is full)."""
    if out[0, 0] != out[m - 1, 0] or out[0, 1] != out[m - 1, 1]:
        if m >= out.shape[0]:
            return -1
        out[m, 0] = out[0, 0]
        out[m, 1] = out[0, 1]
        m += 1
    return m


@kernel
def _segment_curve(ax, ay, bx, by, dist, out):
    """GEOS's buffer ring of the segment a→b (round caps); its point count or -1 (unsure)."""
    lx, ly = _offset_end(ax, ay, bx, by, dist, 1.0)  # the left side: addLastSegment
    m = _add(out, 0, lx, ly, dist)
    m = _cap(out, m, ax, ay, bx, by, dist)
    if m < 0:
        return -1
    lx, ly = _offset_end(bx, by, ax, ay, dist, 1.0)  # back along the right side
    m = _add(out, m, lx, ly, dist)
    if m < 0:
        return -1
    m = _cap(out, m, bx, by, ax, ay, dist)
    if m < 0:
        return -1
    return _close(out, m)


@kernel
def _point_curve(px, py, dist, out):
    """GEOS's buffer ring of the point p (createCircle); its point count or -1 (unsure)."""
    m = _add(out, 0, px + dist, py, dist)
    m = _fillet(out, m, px, py, 0.0, 2.0 * math.pi, dist)
    if m < 0:
        return -1
    return _close(out, m)


@kernel
def _certainly_positive_area(hull):
    """GEOS's polygon area of the hull ring (n, 2), closed implicitly, is certainly > 0: its shoelace
    sum (Area::ofRingSigned's operations) is finite and beyond its error bound."""
    n = hull.shape[0]
    x0 = hull[0, 0]
    total = 0.0
    magnitude = 0.0
    for i in range(1, n):  # GEOS: vertices 1 .. n−1 of the ring closed by vertex 0
        x = hull[i, 0] - x0
        y_prev = hull[i - 1, 1]
        y_next = hull[i + 1, 1] if i + 1 < n else hull[0, 1]
        total += x * (y_prev - y_next)
        magnitude += abs(x) * (abs(y_prev) + abs(y_next))
    if not (math.isfinite(total) and math.isfinite(magnitude)):
        return False
    return abs(total) > _AREA_BOUND * (n + 3) * magnitude


@kernel
def footprint_rings(offsets, hull_xy, hull_offsets, dist):
    """Each cluster's footprint ring (see the module): (coords (P, 2), ring_offsets, geom_offsets
    (K + 1; a cluster's polygon has one ring, or none where its status is not RING), status (K,),
    the first label without a pixel or 0), from a group kernel's ``offsets`` and hulls and the
    degenerate buffer distance ``dist`` (m, > 0)."""
    n_k = hull_offsets.shape[0] - 1
    status = np.empty(n_k, dtype=np.int8)
    coords = np.empty((hull_xy.shape[0] + 20 * n_k, 2))  # a hull n + 1, a circle 17, a segment 19
    ring_offsets = np.zeros(n_k + 1, dtype=np.int64)
    geom_offsets = np.zeros(n_k + 1, dtype=np.int64)
    first_empty = 0
    row = 0
    rings = 0
    for k in range(n_k):
        h0 = hull_offsets[k]
        n = hull_offsets[k + 1] - h0
        if offsets[k + 1] == offsets[k] or n == 0:
            status[k] = NO_HULL
            if first_empty == 0:
                first_empty = k + 1
        elif n >= 3:
            hull = hull_xy[h0:h0 + n]
            same_ends = hull[0, 0] == hull[n - 1, 0] and hull[0, 1] == hull[n - 1, 1]
            if same_ends or not _certainly_positive_area(hull):
                status[k] = GEOS_AREA
            else:
                for i in range(n):
                    coords[row + i, 0] = hull[i, 0]
                    coords[row + i, 1] = hull[i, 1]
                coords[row + n, 0] = hull[0, 0]
                coords[row + n, 1] = hull[0, 1]
                row += n + 1
                status[k] = RING
        else:
            ax, ay = hull_xy[h0, 0], hull_xy[h0, 1]
            bx, by = hull_xy[h0 + n - 1, 0], hull_xy[h0 + n - 1, 1]
            m = -1
            if math.isfinite(ax) and math.isfinite(ay) and math.isfinite(bx) and math.isfinite(by) and dist > 0.0:
                if ax == bx and ay == by:  # one point, or two equal ones (GEOS's hull: the point)
                    m = _point_curve(ax, ay, dist, coords[row:row + 20])
                else:
                    m = _segment_curve(ax, ay, bx, by, dist, coords[row:row + 20])
            if m < 0:
                status[k] = GEOS_BUFFER
            else:
                row += m
                status[k] = RING
        if status[k] == RING:
            rings += 1
            ring_offsets[rings] = row
        geom_offsets[k + 1] = rings
    return coords[:row], ring_offsets[:rings + 1], geom_offsets, status, first_empty


__all__ = ["GEOS_AREA", "GEOS_BUFFER", "KERNEL_GEOS", "NO_HULL", "QUAD_SEGS", "RING", "footprint_rings"]
