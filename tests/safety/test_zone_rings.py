"""The zone kernels on lane rings prepared once per lane estimate (zone_kernels.zoned_lane_rings,
polygons_intersect_boxed, ring_lane_zones; issue 19) against the kernel they replace on the
layer's path (certain_lane_zones) and the edge boxes against numpy's: the same answers, uncertain
ones included, on random scenes with touching and collinear cases. The kernels are held to GEOS
in tests/safety/test_zone_kernels.py (polygons_intersect is polygons_intersect_boxed with boxes
made on the spot), and LaneZones.classify still is here.

Mutants tried (each failed these tests or test_zone_kernels.py's): the edge-box test
``boxes[j, 1] <= fx0`` instead of ``<`` (touching boxes skipped:
test_polygons_intersect_is_geos_where_certain); the lanes' edge boxes of the wrong edge (ring row
j − 1 to j: test_zoned_lane_rings_are_lane_rings, test_ring_lane_zones_is_certain_lane_zones); the ring closure
dropped (``j1 = j + 1`` without the wrap to 0, the last edge of each ring then wrong:
test_ring_lane_zones_is_certain_lane_zones); "zone 1 only for reaching beyond" set for every obstacle
reaching beyond, in the ego lane or not (``beyond_only or beyond``: the status, hence the reason,
wrong: test_layer_cases_certain_and_geos)."""

from __future__ import annotations

import math

import numpy as np
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon, box

from synsimplex.safety import zone_kernels as zk
from synsimplex.safety.zones import LaneZones, _lane_rings
from tests.safety.test_zone_kernels import case_lanes, curved_lanes, geos_classify, lane_case, rect, ring, straight_lanes

coord = st.floats(-20.0, 20.0, allow_nan=False).map(lambda v: round(v, 1))  # a coarse grid: many ties
points = st.lists(st.tuples(coord, coord), min_size=3, max_size=9)


def edge_boxes(g: np.ndarray) -> np.ndarray:
    """x_min, x_max, y_min, y_max of each edge j → j + 1 of the closed ring g (numpy, the oracle)."""
    nxt = np.roll(g, -1, axis=0)
    return np.column_stack([np.minimum(g[:, 0], nxt[:, 0]), np.maximum(g[:, 0], nxt[:, 0]),
                            np.minimum(g[:, 1], nxt[:, 1]), np.maximum(g[:, 1], nxt[:, 1])])


@settings(max_examples=500, deadline=None)
@given(points, points)
def test_polygons_intersect_boxed_is_polygons_intersect(pa, pb):
    """Convex hulls and raw rings on a coarse grid (shared edges, touching corners, containment)."""
    a, b = shapely.convex_hull(shapely.multipoints(pa)), shapely.convex_hull(shapely.multipoints(pb))
    pairs = [(np.asarray(pa, dtype=np.float64), np.asarray(pb, dtype=np.float64))]
    if a.geom_type == "Polygon" and b.geom_type == "Polygon":
        pairs.append((ring(a), ring(b)))
    for f, g in pairs:
        got = zk.polygons_intersect_boxed(f, f[:, 0].min(), f[:, 0].max(), f[:, 1].min(), f[:, 1].max(), g,
                                          edge_boxes(g))
        assert got == zk.polygons_intersect(f, g)


def _certain_lane_zones_old(footprints, lanes):
    rings = _lane_rings(lanes)
    geoms = np.asarray(footprints, dtype=object)
    coords, index = shapely.get_coordinates(geoms, return_index=True)
    holes = shapely.get_num_interior_rings(geoms)
    old = zk.certain_lane_zones(coords, index, holes, rings.coords, rings.starts, int(lanes.ego_lane), rings.x_max_m)
    new = zk.ring_lane_zones(coords, index, holes, *rings.zoned, rings.x_max_m)
    return rings, old, new


obstacle = st.tuples(st.floats(-5.0, 110.0), st.floats(-9.0, 9.0), st.floats(0.2, 6.0), st.floats(0.2, 3.0),
                     st.floats(-math.pi, math.pi), st.integers(0, 2))


@settings(max_examples=400, deadline=None)
@given(lane_case, st.lists(obstacle, min_size=1, max_size=6))
def test_ring_lane_zones_is_certain_lane_zones(case, obstacles):
    """Random straight or bent lanes and rotated boxes, some with a corner on a boundary point,
    some bow ties (not simple): the same status and, where certain, the same zones; and
    LaneZones.classify is GEOS's."""
    bounds, lanes = case_lanes(case)
    n_b, n_pts = case[0], case[1]
    fps = []
    for cx, cy, length, width, yaw, kind in obstacles:
        if kind == 1:  # a corner exactly on a boundary sample point
            x, y = bounds[int(abs(cy)) % n_b][int(cx) % n_pts]
            fps.append(Polygon([(x, y), (x + length, y + 0.3), (x + 0.5, y + width)]))
        elif kind == 2:  # a bow tie: not a simple ring
            fps.append(Polygon([(cx, cy), (cx + length, cy + width), (cx + length, cy), (cx, cy + width)]))
        else:
            fps.append(rect(cx, cy, length, width, yaw))
    if _certified(lanes):
        _rings, (z_old, s_old), (z_new, s_new) = _certain_lane_zones_old(fps, lanes)
        assert s_new == s_old
        if s_old >= 0:
            assert z_new.tolist() == z_old.tolist()
    assert LaneZones().classify(fps, lanes) == geos_classify(fps, lanes)


def _certified(lanes) -> bool:
    rings = _lane_rings(lanes)
    return rings is not None and rings.certified


def test_zoned_lane_rings_are_lane_rings():
    for lanes in (straight_lanes(), straight_lanes(n=2, ego=0), curved_lanes(), straight_lanes(n=4, ego=3)):
        rings = _lane_rings(lanes)
        stacked, starts, boxes = rings.zoned
        lanes_of = zk.zoned_lanes(lanes.ego_lane, len(rings.starts) - 2)
        assert len(starts) == len(lanes_of) + 1 and starts[0] == 0 and starts[-1] == len(stacked)
        for c, lane in enumerate(lanes_of):
            g = zk.lane_ring(rings.coords, rings.starts, lane)
            np.testing.assert_array_equal(stacked[starts[c]:starts[c + 1]], g)
            np.testing.assert_array_equal(boxes[starts[c]:starts[c + 1]], edge_boxes(g))


def test_layer_cases_certain_and_geos():
    """Boxes in, beside, straddling and beyond the lanes: certain, the old kernel's zones, GEOS's."""
    fps = [box(20, -1, 24, 1), box(20, 2.0, 24, 4.0), box(20, -4.0, 24, -2.0), box(20, 6.0, 24, 8.0),
           box(20, 1.7, 24, 3.7), box(95, -1, 105, 1), rect(40, 3.5, 4.5, 1.9, 0.7)]
    for lanes in (straight_lanes(), straight_lanes(n=2, ego=0), curved_lanes()):
        _rings, (z_old, s_old), (z_new, s_new) = _certain_lane_zones_old(fps, lanes)
        assert s_old >= 0 and s_new == s_old and z_new.tolist() == z_old.tolist()
        assert LaneZones().classify(fps, lanes) == geos_classify(fps, lanes)
    assert LaneZones().classify(fps, straight_lanes()).zones == (1, 2, 2, 3, 1, 1, 1)


def test_equal_estimate_reuses_the_held_rings_and_an_odd_one_takes_the_cache_path():
    """_lane_rings' value shortcut (issue 19, own11): a new LaneEstimate equal to the held one gets the
    held rings (what the lru_cache answers for an equal key); one that is not equal gets its own; one
    whose points are numpy arrays (its comparison with the held tuples raises, its hash too) gets the
    cache path's answer, None (GEOS decides), not an error. Mutant tried: the shortcut without the
    equality test (identity dropped, any estimate taken as the held one): the second assertion fails."""
    from synsimplex.safety.interface import LaneEstimate
    from synsimplex.safety.zones import _same_lanes

    base = straight_lanes()
    held = _lane_rings(base)
    twin = LaneEstimate(tuple(tuple((float(x), float(y)) for x, y in b) for b in base.boundaries), base.ego_lane)
    assert twin is not base and twin == base and _same_lanes(base, twin)
    assert _lane_rings(twin) is held
    shifted = LaneEstimate(tuple(tuple((x, y + 0.5) for x, y in b) for b in base.boundaries), base.ego_lane)
    got = _lane_rings(shifted)
    assert got is not held and not np.array_equal(got.coords, held.coords)
    _lane_rings(base)
    odd = LaneEstimate(tuple(tuple(np.array(p) for p in b) for b in base.boundaries), base.ego_lane)
    assert not _same_lanes(base, odd)
    assert _lane_rings(odd) is None
