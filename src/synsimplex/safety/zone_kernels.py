"""The M2S lane zoning without GEOS where the answer is certain (issue 19; docs/safety.md "Zones",
docs/benchmarks.md "Assessment stage").

:class:`~synsimplex.safety.zones.LaneZones` asks GEOS whether each lane polygon is valid, not
empty, clockwise and near the ego, and whether each obstacle footprint intersects the ego lane or
an adjacent one. These kernels answer the same questions with exact *sign* tests only:

* the orientation of three points, (b − a) × (c − a), is computed in floating point and trusted
  only when it exceeds a bound on its rounding error (:data:`ORIENT_ERR` × the sum of the two
  products' magnitudes, far above the ~3.3e-16 of Shewchuk's orient2d filter): then its sign is
  the sign of the exact value for these float inputs, which is what GEOS's robust predicates
  decide;
* two segments are certainly disjoint when their boxes are apart (exact float comparisons) or
  one lies strictly on one side of the other's line; certainly crossing when each separates the
  other's ends strictly; anything else (touching, collinear overlap) is **uncertain**;
* a ring is certainly simple (GEOS-valid as a polygon shell) when no edge has zero length,
  consecutive edges meet only at their shared vertex (a certain turn, or strictly monotone in x
  or y) and all other edge pairs are certainly disjoint;
* two simple polygons whose boundaries are certainly disjoint intersect iff one contains a vertex
  of the other; the ray-crossing parity (half-open rule, orientation signs) is exact for a point
  off the boundary;
* a shoelace area is trusted only when it is farther from the threshold than a bound on the
  summation error.

Where a test is uncertain the kernels say so and the caller asks GEOS (zones.py), so the zones
are GEOS's own, bit for bit (tests/safety/test_zone_kernels.py compares them on random inputs,
touching and collinear cases included)."""

from __future__ import annotations

import numpy as np

from synsimplex.jit import kernel

#: relative rounding bound of an orientation (× (|t1| + |t2|)): a large multiple of orient2d's
#: ~3.3e-16, so a sign that passes is the exact sign
ORIENT_ERR = 1e-12
#: relative rounding bound of a shoelace sum (× its count of terms × the sum of |term|)
AREA_ERR = 1e-14
#: certain answers of :func:`footprint_lane_hits`: 0 disjoint, 1 intersecting, 2 uncertain
UNCERTAIN = 2


@kernel(inline="always")
def _orient(ax, ay, bx, by, cx, cy):
    """+1 / -1: the certain sign of (b − a) × (c − a) (c left / right of a→b); 0: uncertain."""
    t1 = (bx - ax) * (cy - ay)
    t2 = (by - ay) * (cx - ax)
    det = t1 - t2
    bound = ORIENT_ERR * (abs(t1) + abs(t2))
    if det > bound:
        return 1
    if det < -bound:
        return -1
    return 0


@kernel(inline="always")
def _segments(ax, ay, bx, by, cx, cy, dx, dy):
    """0: segments a–b and c–d certainly disjoint, 1: certainly crossing, 2: uncertain."""
    if (max(ax, bx) < min(cx, dx) or max(cx, dx) < min(ax, bx)
            or max(ay, by) < min(cy, dy) or max(cy, dy) < min(ay, by)):
        return 0
    o1 = _orient(ax, ay, bx, by, cx, cy)
    o2 = _orient(ax, ay, bx, by, dx, dy)
    if o1 != 0 and o1 == o2:
        return 0
    o3 = _orient(cx, cy, dx, dy, ax, ay)
    o4 = _orient(cx, cy, dx, dy, bx, by)
    if o3 != 0 and o3 == o4:
        return 0
    if o1 * o2 == -1 and o3 * o4 == -1:
        return 1
    return 2


@kernel(inline="always")
def _monotone(a, b, c):
    return (a < b < c) or (a > b > c)


@kernel
def ring_simple(ring):
    """Is the ring (M, 2) (implicitly closed, last vertex joined to the first) certainly simple?
    False = not simple or not certain."""
    m = ring.shape[0]
    if m < 3:
        return False
    for i in range(m):  # consecutive edges a–b, b–c: only b in common (a zero-length edge fails here)
        ax, ay = ring[i, 0], ring[i, 1]
        bx, by = ring[(i + 1) % m, 0], ring[(i + 1) % m, 1]
        cx, cy = ring[(i + 2) % m, 0], ring[(i + 2) % m, 1]
        if _orient(ax, ay, bx, by, cx, cy) == 0 and not (_monotone(ax, bx, cx) or _monotone(ay, by, cy)):
            return False
    for i in range(m):  # every other pair: disjoint
        i1 = (i + 1) % m
        for j in range(i + 2, m):
            if i == 0 and j == m - 1:
                continue  # (adjacent across the closure)
            j1 = (j + 1) % m
            if _segments(ring[i, 0], ring[i, 1], ring[i1, 0], ring[i1, 1],
                         ring[j, 0], ring[j, 1], ring[j1, 0], ring[j1, 1]) != 0:
                return False
    return True


@kernel
def ring_convex(ring):
    """Is the ring (M, 2) (implicitly closed) certainly a strictly convex simple polygon? Every
    vertex turns the same certain way and the edges' direction turns once around: the sign of
    their y-extent (exact: the sign of a float difference) changes exactly twice around the ring
    (a star polygon turning k times changes it 2k times). O(M), where :func:`ring_simple` is
    O(M²); False = not certain (ring_simple may still certify it)."""
    m = ring.shape[0]
    if m < 3:
        return False
    turn = 0
    changes = 0
    last = 0.0
    for i in range(m):
        i1, i2 = (i + 1) % m, (i + 2) % m
        o = _orient(ring[i, 0], ring[i, 1], ring[i1, 0], ring[i1, 1], ring[i2, 0], ring[i2, 1])
        if o == 0 or (turn != 0 and o != turn):
            return False
        turn = o
        dy = ring[i1, 1] - ring[i, 1]
        if dy != 0.0:
            if last != 0.0 and (dy > 0.0) != (last > 0.0):
                changes += 1
            last = dy
    for i in range(m):  # (the sign changes across the closure: from the last non-zero dy to the first)
        dy = ring[(i + 1) % m, 1] - ring[i, 1]
        if dy != 0.0:
            if (dy > 0.0) != (last > 0.0):
                changes += 1
            break
    return changes == 2


@kernel
def ring_area2(ring):
    """(twice the signed shoelace area (> 0 counter-clockwise), its rounding bound), m²."""
    m = ring.shape[0]
    total = 0.0
    mag = 0.0
    for i in range(m):
        j = (i + 1) % m
        p = ring[i, 0] * ring[j, 1]
        q = ring[j, 0] * ring[i, 1]
        total += p - q
        mag += abs(p) + abs(q)
    return total, AREA_ERR * (m + 2) * mag


@kernel
def point_in_ring(px, py, ring):
    """For a point (px, py) **off** the boundary of the simple ring (M, 2): 1 certainly inside, 0
    certainly outside, 2 uncertain (too near an edge's line where the parity depends on it). (A
    point on the boundary may get any answer: the callers ask only where boundaries are apart, or
    accept either side — the ego on its lane's edge is 0 m from the lane either way.)"""
    m = ring.shape[0]
    inside = False
    for i in range(m):
        j = (i + 1) % m
        ax, ay = ring[i, 0], ring[i, 1]
        bx, by = ring[j, 0], ring[j, 1]
        if (ay > py) != (by > py):
            o = _orient(ax, ay, bx, by, px, py)
            if o == 0:
                return UNCERTAIN
            if (o > 0) == (by > ay):  # the edge crosses the ray y = py, x > px
                inside = not inside
    return 1 if inside else 0


@kernel(inline="always")
def _edge_box(g, j):
    """(x_min, x_max, y_min, y_max) of ring g's edge from row j to the next (the last back to the first)."""
    j1 = (j + 1) % g.shape[0]
    return min(g[j, 0], g[j1, 0]), max(g[j, 0], g[j1, 0]), min(g[j, 1], g[j1, 1]), max(g[j, 1], g[j1, 1])


@kernel
def polygons_intersect(f, g):
    """0 / 1: the simple polygons with rings f and g (each (M, 2), implicitly closed) certainly do
    not / do intersect (boundaries or interiors); 2: uncertain. (:func:`polygons_intersect_boxed`
    with f's box and g's edge boxes: g's edges whose box is apart from f's box are apart from each
    of f's edges; the others are tested against every edge of f; where the boundaries are
    certainly disjoint, one polygon contains the other or none.)"""
    ng = g.shape[0]
    boxes = np.empty((ng, 4))
    for j in range(ng):
        boxes[j, 0], boxes[j, 1], boxes[j, 2], boxes[j, 3] = _edge_box(g, j)
    return polygons_intersect_boxed(f, f[:, 0].min(), f[:, 0].max(), f[:, 1].min(), f[:, 1].max(), g, boxes)


@kernel(inline="always")
def _edge_vs_ring(f, ax, ay, bx, by):
    """Segment a–b against the edges of ring f in order: 1 at the first certain crossing, else 2 if
    some pair is uncertain, else 0 (certainly apart from all)."""
    nf = f.shape[0]
    out = 0
    for i in range(nf):
        i1 = i + 1 if i + 1 < nf else 0
        r = _segments(f[i, 0], f[i, 1], f[i1, 0], f[i1, 1], ax, ay, bx, by)
        if r == 1:
            return 1
        if r == 2:
            out = 2
    return out


@kernel(inline="always")
def _contained(f, g):
    """For simple polygons f and g whose boundaries are certainly disjoint: they intersect iff one
    contains (any vertex of) the other (0 / 1, 2 uncertain)."""
    inside = point_in_ring(f[0, 0], f[0, 1], g)
    if inside != 0:
        return inside
    return point_in_ring(g[0, 0], g[0, 1], f)


@kernel
def lanes_certified(coords, starts, ego_lane, min_area_m2):
    """(certain, x_max): are the lane polygons of the boundaries coords[starts[b]:starts[b + 1]]
    (left to right) certainly usable as :func:`~synsimplex.safety.zones.lane_polygons` checks
    them — every coordinate finite, every boundary ≥ 2 points, every lane ring (boundary i
    forward, boundary i + 1 back) simple, its area certainly above ``min_area_m2`` and clockwise,
    and the ego (the origin) certainly inside the ego lane — and where the ego and adjacent lanes
    all are known up to (the smallest of their largest x, m: :attr:`LanePolygons.x_max_m`)?
    certain False = not usable or not certain (the caller asks GEOS)."""
    n_lanes = starts.shape[0] - 2
    for q in range(coords.shape[0]):
        if not (np.isfinite(coords[q, 0]) and np.isfinite(coords[q, 1])):
            return False, np.nan
    for b in range(n_lanes + 1):
        if starts[b + 1] - starts[b] < 2:
            return False, np.nan
    if n_lanes < 1 or not 0 <= ego_lane < n_lanes:
        return False, np.nan
    for lane in range(n_lanes):
        ring = lane_ring(coords, starts, lane)
        if not ring_simple(ring):
            return False, np.nan
        a2, err = ring_area2(ring)
        if not (a2 < -err and -a2 > 2.0 * min_area_m2 + 2.0 * err):  # clockwise, area > min certainly
            # (2 err: GEOS's own area of the ring rounds by no more than this one)
            return False, np.nan
    if point_in_ring(0.0, 0.0, lane_ring(coords, starts, ego_lane)) != 1:
        return False, np.nan
    x_max = np.inf
    for lane in range(max(ego_lane - 1, 0), min(ego_lane + 2, n_lanes)):
        # (a lane's largest x is that of its two boundaries' points: the same float as GEOS's bounds)
        x_max = min(x_max, coords[starts[lane]:starts[lane + 2], 0].max())
    return True, x_max


@kernel
def zoned_lanes(ego_lane, n_lanes):
    """The lanes a footprint is tested against: the ego lane, then its neighbours (left, right)."""
    out = [ego_lane]
    for lane in (ego_lane - 1, ego_lane + 1):
        if 0 <= lane < n_lanes:
            out.append(lane)
    return np.asarray(out, dtype=np.int64)


@kernel
def lane_ring(coords, starts, lane):
    """Lane ``lane``'s ring: boundary ``lane`` forward, then boundary ``lane + 1`` reversed."""
    l0, l1, r1 = starts[lane], starts[lane + 1], starts[lane + 2]
    n_left = l1 - l0
    ring = np.empty((r1 - l0, 2))
    ring[:n_left] = coords[l0:l1]
    for k in range(r1 - l1):
        ring[n_left + k] = coords[r1 - 1 - k]
    return ring


@kernel(inline="always")
def _footprint_ring(fp_coords, fp_index, holes, s, k):
    """Footprint k's ring (its rows from ``s`` with fp_index k, less the closing one), the next
    footprint's first row, and whether it is certainly a simple polygon: no hole, ≥ 4 finite
    coordinates, a convex or simple ring."""
    e = s
    while e < fp_index.shape[0] and fp_index[e] == k:
        e += 1
    f = fp_coords[s:e - 1]
    if holes[k] != 0 or e - s < 4:
        return f, e, False
    for q in range(f.shape[0]):
        if not (np.isfinite(f[q, 0]) and np.isfinite(f[q, 1])):
            return f, e, False
    return f, e, ring_convex(f) or ring_simple(f)


@kernel
def footprint_lane_hits(fp_coords, fp_index, holes, coords, starts, ego_lane):
    """Per footprint k (its closed ring: the rows of fp_coords with fp_index k, in order, last =
    first) and lane c of :func:`zoned_lanes`: 0 / 1 certainly disjoint / intersecting, 2 uncertain
    — also every lane of a footprint that is not certainly a simple polygon (``holes[k]`` 0, ≥ 4
    finite coordinates, a simple ring); and each footprint's largest x, m (NaN where uncertain)."""
    n_fp = holes.shape[0]
    lanes = zoned_lanes(ego_lane, starts.shape[0] - 2)
    hits = np.full((n_fp, lanes.shape[0]), UNCERTAIN, dtype=np.int8)
    x_max = np.full(n_fp, np.nan)
    rings = [lane_ring(coords, starts, lanes[c]) for c in range(lanes.shape[0])]
    s = 0
    for k in range(n_fp):
        f, s, simple = _footprint_ring(fp_coords, fp_index, holes, s, k)
        if not simple:
            continue
        x_max[k] = f[:, 0].max()
        for c in range(lanes.shape[0]):
            hits[k, c] = polygons_intersect(f, rings[c])
    return hits, x_max


@kernel
def lane_zones(hits, x_max, lanes_end_m):
    """Zone of each footprint from its lane hits (row k, nonzero = intersects: the ego lane, then
    the adjacent lanes) and its far end x (m): 1 = in the ego lane or beyond where the lanes are
    known (x > ``lanes_end_m``), 2 = in an adjacent lane, 3 = elsewhere; and whether some footprint
    is zone 1 only for reaching beyond (docs/safety.md "Zones").

    Only the far end matters: the ego lane starts within origin_tolerance_m of the ego, so a
    footprint part behind the lanes' start is behind the front bumper (unreachable ahead)."""
    zones = np.empty(hits.shape[0], dtype=np.int64)
    beyond_only = False
    for k in range(hits.shape[0]):
        beyond = x_max[k] > lanes_end_m
        if hits[k, 0] or beyond:
            zones[k] = 1
            beyond_only = beyond_only or not hits[k, 0]
        else:
            zones[k] = 3
            for c in range(1, hits.shape[1]):
                if hits[k, c]:
                    zones[k] = 2
    return zones, beyond_only


@kernel
def certain_lane_zones(fp_coords, fp_index, holes, coords, starts, ego_lane, lanes_end_m):
    """(zones, status) of :func:`lane_zones` over :func:`footprint_lane_hits`: status 1 / 0 = some
    footprint is / none is zone 1 only for reaching beyond ``lanes_end_m``; status -1 = some lane
    test is uncertain (zones then meaningless: the caller asks GEOS)."""
    hits, x_max = footprint_lane_hits(fp_coords, fp_index, holes, coords, starts, ego_lane)
    for k in range(hits.shape[0]):
        for c in range(hits.shape[1]):
            if hits[k, c] == UNCERTAIN:
                return np.zeros(0, dtype=np.int64), -1
    zones, beyond_only = lane_zones(hits, x_max, lanes_end_m)
    return zones, 1 if beyond_only else 0


# -- the same answers with the lanes' rings prepared once per lane estimate (issue 19) ----------


@kernel
def zoned_lane_rings(coords, starts, ego_lane):
    """The rings of :func:`zoned_lanes` (ego lane, then its neighbours) stacked, (R, 2); each ring's
    first row (L + 1, the last = R); and each ring edge's box (R, 4: x_min, x_max, y_min, y_max of
    the edge from row j to the next, the ring's last back to its first) — what
    :func:`polygons_intersect` recomputes per footprint, built once per lane estimate."""
    lanes = zoned_lanes(ego_lane, starts.shape[0] - 2)
    total = 0
    for c in range(lanes.shape[0]):
        total += starts[lanes[c] + 2] - starts[lanes[c]]
    rings = np.empty((total, 2))
    ring_starts = np.empty(lanes.shape[0] + 1, dtype=np.int64)
    boxes = np.empty((total, 4))
    r = 0
    for c in range(lanes.shape[0]):
        g = lane_ring(coords, starts, lanes[c])
        ng = g.shape[0]
        ring_starts[c] = r
        for j in range(ng):
            rings[r + j, 0], rings[r + j, 1] = g[j, 0], g[j, 1]
            boxes[r + j, 0], boxes[r + j, 1], boxes[r + j, 2], boxes[r + j, 3] = _edge_box(g, j)
        r += ng
    ring_starts[lanes.shape[0]] = r
    return rings, ring_starts, boxes


@kernel
def polygons_intersect_boxed(f, fx0, fx1, fy0, fy1, g, boxes):
    """:func:`polygons_intersect` (f, g) with f's box (fx0, fx1, fy0, fy1) and g's edge boxes given
    (``boxes`` (M, 4): x_min, x_max, y_min, y_max of edge j → j + 1; :func:`zoned_lane_rings` makes
    the lanes' once per estimate)."""
    uncertain = False
    ng = g.shape[0]
    for j in range(ng):
        if boxes[j, 1] < fx0 or fx1 < boxes[j, 0] or boxes[j, 3] < fy0 or fy1 < boxes[j, 2]:
            continue
        j1 = j + 1 if j + 1 < ng else 0
        r = _edge_vs_ring(f, g[j, 0], g[j, 1], g[j1, 0], g[j1, 1])
        if r == 1:
            return 1
        if r == 2:
            uncertain = True
    if uncertain:
        return UNCERTAIN
    return _contained(f, g)


@kernel
def ring_lane_zones(fp_coords, fp_index, holes, rings, ring_starts, boxes, lanes_end_m):
    """:func:`certain_lane_zones` on the lanes prepared by :func:`zoned_lane_rings`: the same (zones,
    status) — status −1 as soon as one lane test of one footprint is uncertain (the old kernel's
    answer once every test is made), zones then empty (tests/safety/test_zone_rings.py)."""
    n_fp = holes.shape[0]
    n_lanes = ring_starts.shape[0] - 1
    hits = np.empty((n_fp, n_lanes), dtype=np.int8)
    x_max = np.empty(n_fp)
    s = 0
    for k in range(n_fp):
        f, s, simple = _footprint_ring(fp_coords, fp_index, holes, s, k)
        if not simple:
            return np.zeros(0, dtype=np.int64), -1
        fx0, fx1 = f[:, 0].min(), f[:, 0].max()
        fy0, fy1 = f[:, 1].min(), f[:, 1].max()
        x_max[k] = fx1
        for c in range(n_lanes):
            a, b = ring_starts[c], ring_starts[c + 1]
            hit = polygons_intersect_boxed(f, fx0, fx1, fy0, fy1, rings[a:b], boxes[a:b])
            if hit == UNCERTAIN:
                return np.zeros(0, dtype=np.int64), -1
            hits[k, c] = hit
    zones, beyond_only = lane_zones(hits, x_max, lanes_end_m)
    return zones, 1 if beyond_only else 0


__all__ = ["AREA_ERR", "ORIENT_ERR", "UNCERTAIN", "certain_lane_zones", "footprint_lane_hits", "lane_ring", "lane_zones",
           "lanes_certified", "point_in_ring", "polygons_intersect", "polygons_intersect_boxed", "ring_area2", "ring_convex",
           "ring_lane_zones", "ring_simple", "zoned_lane_rings", "zoned_lanes"]
