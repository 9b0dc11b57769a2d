"""The zone kernels (safety/zone_kernels.py) against GEOS, the independent oracle: wherever a kernel
is certain its answer is GEOS's, and LaneZones.classify gives GEOS's zones and reason (issue 19)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Point, Polygon, box

from synsimplex.mission.types import LaneEstimate
from synsimplex.safety import zone_kernels as zk
from synsimplex.safety.zones import LaneError, LaneZones, ZoneAssignment, _certain_zones, lane_polygons

W = 3.5


def geos_classify(footprints, lanes) -> ZoneAssignment:
    """LaneZones.classify as it was before the kernels: every lane test by GEOS, the zone rule in
    plain Python (docs/safety.md "Zones")."""
    n = len(footprints)
    try:
        lp = lane_polygons(lanes)
    except LaneError as exc:
        return ZoneAssignment((1,) * n, False, f"invalid ML lanes ({exc}): PS fallback (zone 1 everywhere)")
    if n == 0:
        return ZoneAssignment((), True, "lanes valid")
    zones, beyond_only = [], False
    for fp in footprints:
        row = [fp.intersects(lane) for lane in (lp.ego, *lp.adjacent)]
        beyond = fp.bounds[2] > lp.x_max_m
        if row[0] or beyond:
            zones.append(1)
            beyond_only = beyond_only or not row[0]
        else:
            zones.append(2 if any(row[1:]) else 3)
    reason = "zones from ML lanes"
    if beyond_only:
        reason += f"; obstacle beyond the lane estimate (x > {lp.x_max_m:.1f} m) is zone 1"
    return ZoneAssignment(tuple(zones), True, reason)


def straight_lanes(n=3, ego=1, x0=-10.0, x1=100.0, step=10.0, dy=0.0, slope=0.0):
    xs = np.arange(x0, x1 + 1e-9, step)
    top = W / 2.0 + ego * W + dy
    return LaneEstimate(tuple(tuple(zip(xs.tolist(), (top - i * W + slope * xs).tolist())) for i in range(n + 1)), ego)


def curved_lanes(n=3, ego=1, bend=0.002, points=23):
    """Boundaries on concentric-ish curves y = top − i·W + bend·x² (a left bend)."""
    xs = np.linspace(-10.0, 100.0, points)
    top = W / 2.0 + ego * W
    return LaneEstimate(tuple(tuple(zip(xs.tolist(), (top - i * W + bend * xs * xs).tolist())) for i in range(n + 1)), ego)


def rect(cx, cy, length, width, yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    pts = [(cx + c * dx - s * dy, cy + s * dx + c * dy)
           for dx, dy in ((-length / 2, -width / 2), (length / 2, -width / 2), (length / 2, width / 2), (-length / 2, width / 2))]
    return Polygon(pts)


def ring(poly):
    return np.asarray(poly.exterior.coords, dtype=np.float64)[:-1]


# -- kernels against GEOS ----------------------------------------------------------------------

coord = st.floats(-20.0, 20.0, allow_nan=False).map(lambda v: round(v, 1))  # a coarse grid: many ties
points = st.lists(st.tuples(coord, coord), min_size=3, max_size=9)


@settings(max_examples=400, deadline=None)
@given(points, points)
def test_polygons_intersect_is_geos_where_certain(pa, pb):
    """Convex hulls on a coarse grid (shared edges, touching corners, collinear edges, containment)."""
    a, b = shapely.convex_hull(shapely.multipoints(pa)), shapely.convex_hull(shapely.multipoints(pb))
    if a.geom_type != "Polygon" or b.geom_type != "Polygon":
        return
    got = zk.polygons_intersect(ring(a), ring(b))
    assert got in (0, 1, zk.UNCERTAIN)
    if got != zk.UNCERTAIN:
        assert bool(got) == a.intersects(b)


@settings(max_examples=400, deadline=None)
@given(points, coord, coord)
def test_point_in_ring_is_geos_where_certain(pts, px, py):
    poly = Polygon(pts)
    r = ring(poly)
    if not zk.ring_simple(r):
        return
    if poly.boundary.intersects(Point(px, py)):
        return  # (the kernel's answer for a point off the boundary only: its callers ensure it)
    got = zk.point_in_ring(px, py, r)
    if got != zk.UNCERTAIN:
        assert bool(got) == poly.contains(Point(px, py))


@settings(max_examples=400, deadline=None)
@given(points)
def test_ring_simple_only_for_valid_polygons(pts):
    """Random rings (often self-intersecting, with repeated or collinear points): certainly simple
    only where GEOS calls the polygon valid; the area is GEOS's within the kernel's error bound."""
    poly = Polygon(pts)
    r = np.asarray(pts, dtype=np.float64)
    if zk.ring_simple(r):
        assert poly.is_valid
        a2, err = zk.ring_area2(r)
        assert abs(abs(a2) / 2.0 - poly.area) <= err
        assert (a2 > 0) == poly.exterior.is_ccw or abs(a2) <= err


@settings(max_examples=400, deadline=None)
@given(points)
def test_ring_convex_only_for_valid_convex_polygons(pts):
    """Random rings, convex hulls among them (in either orientation): certainly convex only where
    GEOS calls the polygon valid and it equals its hull."""
    for r in (np.asarray(pts, dtype=np.float64),
              np.asarray(shapely.convex_hull(shapely.multipoints(pts)).exterior.coords, dtype=np.float64)[:-1]
              if shapely.convex_hull(shapely.multipoints(pts)).geom_type == "Polygon" else np.zeros((0, 2))):
        if zk.ring_convex(r):
            poly = Polygon(r)
            assert poly.is_valid and poly.convex_hull.equals(poly)
            assert zk.ring_simple(r)


def test_ring_convex_cases():
    square = ring(box(0, 0, 1, 1))
    assert zk.ring_convex(square) and zk.ring_convex(square[::-1].copy())
    star = np.array([[math.cos(4 * math.pi * k / 5), math.sin(4 * math.pi * k / 5)] for k in range(5)])
    assert not Polygon(star).is_valid and not zk.ring_convex(star)  # every turn alike, but it turns twice
    assert not zk.ring_convex(np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [2.0, 1.0]]))  # collinear: not strictly
    dent = np.array([[0.0, 0.0], [2.0, 0.0], [1.0, 0.5], [2.0, 2.0], [0.0, 2.0]])
    assert not zk.ring_convex(dent) and zk.ring_simple(dent)


def test_ring_simple_cases():
    assert zk.ring_simple(ring(box(0, 0, 1, 1)))
    assert not zk.ring_simple(np.array([[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]]))  # bow tie
    assert not zk.ring_simple(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [0.0, 1.0]]))  # repeated point
    assert not zk.ring_simple(np.array([[0.0, 0.0], [2.0, 0.0], [1.0, 0.0], [1.0, 1.0]]))  # folds back on itself
    assert zk.ring_simple(np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [2.0, 1.0]]))  # collinear, continuing
    # a vertex touching another edge (GEOS: invalid self-touching ring)
    touching = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [2.0, 0.0], [0.0, 4.0]])
    assert not Polygon(touching).is_valid and not zk.ring_simple(touching)


def test_orientation_sign_is_exact_where_certain():
    """Points a few ulps off the line through (12, 12) and (24, 24) (Kettner et al.'s classic
    failure of float orientation): every certain sign is the exact rational sign."""
    from fractions import Fraction

    qx = qy = 12.0
    rx = ry = 24.0
    base = 0.5
    n_certain = 0
    for i in range(64):
        for j in range(64):
            px = base + i * math.ulp(base)
            py = base + j * math.ulp(base)
            got = zk._orient(qx, qy, rx, ry, px, py)
            exact = (Fraction(rx) - Fraction(qx)) * (Fraction(py) - Fraction(qy)) - (Fraction(ry) - Fraction(qy)) * (Fraction(px) - Fraction(qx))
            if got != 0:
                n_certain += 1
                assert got == (1 if exact > 0 else -1), (i, j)
    assert n_certain == 0  # all of them are within the rounding bound of the line: none is certain
    assert zk._orient(0.0, 0.0, 1.0, 0.0, 0.5, 1e-9) == 1 and zk._orient(0.0, 0.0, 1.0, 0.0, 0.5, -1e-9) == -1


# -- LaneZones.classify: the kernels' zones are GEOS's --------------------------------------------

def assert_same_as_geos(footprints, lanes, *, certain=None):
    want = geos_classify(footprints, lanes)
    fast = _certain_zones(footprints, lanes)
    if certain is not None:
        assert (fast is not None) == certain
    if fast is not None:
        assert fast == want
    assert LaneZones().classify(footprints, lanes) == want


def test_lane_zones_straight_curved_and_empty():
    fps = [box(20, -1, 24, 1), box(20, 2.0, 24, 4.0), box(20, -4.0, 24, -2.0), box(20, 6.0, 24, 8.0),
           box(20, 1.7, 24, 3.7), box(95, -1, 105, 1), rect(40, 3.5, 4.5, 1.9, 0.7)]
    for lanes in (straight_lanes(), straight_lanes(n=2, ego=0), curved_lanes(), straight_lanes(slope=0.01, dy=0.2)):
        assert_same_as_geos(fps, lanes, certain=True)
        assert_same_as_geos([], lanes, certain=True)
    z = LaneZones().classify(fps, straight_lanes())
    assert z.zones == (1, 2, 2, 3, 1, 1, 1)  # (the 95–105 m box reaches beyond the lanes' 100 m: zone 1)


def test_footprint_exactly_on_a_lane_boundary_is_geos():
    """A box whose edge lies on the ego lane's left boundary (y = 1.75) touches it: GEOS says it
    intersects; the kernel is not certain and leaves it to GEOS."""
    lanes = straight_lanes()
    on_line = box(20, 1.75, 24, 3.0)
    assert _certain_zones([on_line], lanes) is None
    assert LaneZones().classify([on_line], lanes).zones == (1,)
    corner = Polygon([(30, 1.75), (32, 2.5), (31, 3.0)])  # one vertex on the boundary
    assert_same_as_geos([corner, box(20, -1, 24, 1)], lanes, certain=False)


def test_footprint_straddling_two_lanes():
    lanes = straight_lanes()
    assert_same_as_geos([box(30, 1.0, 33, 2.5)], lanes, certain=True)  # ego + left lane: zone 1
    assert LaneZones().classify([box(30, 1.0, 33, 2.5)], lanes).zones == (1,)
    assert_same_as_geos([box(30, 4.0, 33, 6.0)], lanes, certain=True)  # left lane + beyond: zone 2
    assert LaneZones().classify([box(30, 4.0, 33, 6.0)], lanes).zones == (2,)


def test_not_plain_polygons_go_to_geos():
    lanes = straight_lanes()
    holed = Polygon([(20, -3), (30, -3), (30, 3), (20, 3)], [[(22, -1), (28, -1), (28, 1), (22, 1)]])
    assert _certain_zones([holed], lanes) is None
    assert_same_as_geos([holed, box(40, -1, 41, 1)], lanes)
    assert _certain_zones([Polygon()], lanes) is None
    assert _certain_zones([shapely.MultiPolygon([box(20, -1, 21, 1), box(25, 2, 26, 3)])], lanes) is None


def test_bad_lanes_go_to_geos():
    """Swapped, crossing, far or non-finite boundaries: never certain; GEOS's PS fallback."""
    good = straight_lanes()
    b = list(good.boundaries)
    swapped = LaneEstimate((b[1], b[0], *b[2:]), 0)
    crossing = LaneEstimate((b[0], tuple((x, y - 8.0) for x, y in b[1]), *b[2:]), 1)
    far = straight_lanes(dy=9.0)
    nan = LaneEstimate((tuple((x, math.nan if k == 3 else y) for k, (x, y) in enumerate(b[0])), *b[1:]), 1)
    for lanes in (swapped, crossing, far, nan):
        assert _certain_zones([box(20, -1, 24, 1)], lanes) is None
        assert_same_as_geos([box(20, -1, 24, 1)], lanes)
        assert not LaneZones().classify([box(20, -1, 24, 1)], lanes).lanes_used


lane_case = st.tuples(
    st.integers(2, 5),  # boundaries
    st.integers(2, 14),  # points per boundary
    st.floats(-0.004, 0.004),  # bend
    st.floats(-0.05, 0.05),  # heading slope
    st.floats(-2.5, 2.5),  # lateral shift of the ego
    st.integers(0, 3),  # ego lane (clipped)
)
obstacle = st.tuples(st.floats(-5.0, 110.0), st.floats(-9.0, 9.0), st.floats(0.2, 6.0), st.floats(0.2, 3.0),
                     st.floats(-math.pi, math.pi), st.booleans())


def case_lanes(case):
    """(boundaries, LaneEstimate) of a :data:`lane_case` draw: straight or bent boundaries W apart."""
    n_b, n_pts, bend, slope, shift, ego = case
    ego = min(ego, n_b - 2)
    xs = np.linspace(-10.0, 100.0, n_pts)
    top = W / 2.0 + ego * W + shift
    bounds = tuple(tuple(zip(xs.tolist(), (top - i * W + slope * xs + bend * xs * xs).tolist())) for i in range(n_b))
    return bounds, LaneEstimate(bounds, ego)


@settings(max_examples=300, deadline=None)
@given(lane_case, st.lists(obstacle, max_size=8))
def test_lane_zones_random_scenes_equal_geos(case, obstacles):
    """Random straight or bent lanes (sometimes with the ego beside its lane) and rotated boxes,
    some snapped onto a boundary's sample points: the zones and reason are GEOS's."""
    bounds, lanes = case_lanes(case)
    n_b, n_pts = case[0], case[1]
    fps = []
    for cx, cy, length, width, yaw, snap in obstacles:
        if snap:  # a corner exactly on a boundary sample point
            x, y = bounds[int(abs(cy)) % n_b][int(cx) % n_pts]
            fps.append(Polygon([(x, y), (x + length, y + 0.3), (x + 0.5, y + width)]))
        else:
            fps.append(rect(cx, cy, length, width, yaw))
    assert_same_as_geos(fps, lanes)


def test_ragged_and_unhashable_boundaries():
    """Boundaries of different lengths and ends (a lane detector clipping at its range): certain and
    GEOS's zones; boundaries as lists (unhashable: not cached) go to GEOS."""
    b = straight_lanes().boundaries
    ragged = LaneEstimate((b[0][:9], b[1], b[2][1:7] + ((80.0, b[2][0][1]),), b[3][:5]), 1)
    fps = [box(20, -1, 24, 1), box(30, 2.0, 34, 4.0), box(60, -4.0, 64, -2.0), box(70, -1, 74, 1)]
    assert_same_as_geos(fps, ragged, certain=True)
    as_lists = LaneEstimate(tuple([list(p) for p in bound] for bound in b), 1)
    assert _certain_zones(fps, as_lists) is None
    assert LaneZones().classify(fps, as_lists) == geos_classify(fps, straight_lanes())


def test_lanes_certified_x_max_is_geos():
    for lanes in (straight_lanes(), curved_lanes(), straight_lanes(n=4, ego=3, slope=0.02)):
        arr = np.asarray(lanes.boundaries, dtype=np.float64)
        starts = np.arange(0, arr.shape[0] * arr.shape[1] + 1, arr.shape[1])
        ok, x_max = zk.lanes_certified(arr.reshape(-1, 2), starts, lanes.ego_lane, 1e-6)
        assert ok and x_max == lane_polygons(lanes).x_max_m


@pytest.mark.parametrize("ego", [0, 1, 2])
def test_zoned_lanes_order_is_ego_then_left_then_right(ego):
    lp = lane_polygons(straight_lanes(ego=ego))
    want = [lp.lanes.index(p) for p in lp.ego_and_adjacent]
    assert zk.zoned_lanes(ego, 3).tolist() == want
