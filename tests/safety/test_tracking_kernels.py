"""The tracked footprints' distance and largest x without GEOS (safety/tracking_kernels.py, issue 19)
against GEOS, the independent oracle: wherever ring_measures is certain its floats are exactly
``shapely.distance(polygon, origin)`` and ``shapely.bounds(polygon)[2]``; and the zones from the
coordinates tracking hands over are the zones LaneZones.classify reads itself.

Mutants tried (each failed here): the closing segment of the ring left out (``range(ring.shape[0] -
2)``: test_ring_measures_is_geos); the perpendicular distance written |cross| / |b − a| (the same
number in exact arithmetic, another float: test_ring_measures_is_geos); the sensor inside a
footprint not given distance 0 (left unset: test_cases_certain)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon, box

from synsimplex.safety.tracking import _measures
from synsimplex.safety.tracking_kernels import ring_measures
from synsimplex.safety.zones import LaneZones, _certain_zones
from tests.safety.test_zone_kernels import rect, straight_lanes

ORIGIN = shapely.points(0.0, 0.0)


def measured(polys):
    geoms = np.asarray(polys, dtype=object)
    coords, index = shapely.get_coordinates(geoms, return_index=True)
    return ring_measures(coords, index, shapely.get_num_interior_rings(geoms))


def assert_geos(polys):
    dist, x_max, ok = measured(polys)
    if ok:
        geoms = np.asarray(polys, dtype=object)
        assert dist.tolist() == shapely.distance(geoms, ORIGIN).tolist()
        assert x_max.tolist() == shapely.bounds(geoms)[:, 2].tolist()
    return ok


coord = st.floats(-30.0, 30.0, allow_nan=False)
grid = st.floats(-6.0, 6.0, allow_nan=False).map(lambda v: round(v, 0))  # the sensor on edges and corners


@pytest.mark.filterwarnings("ignore:divide by zero encountered", "ignore:invalid value encountered")
@settings(max_examples=500, deadline=None)
@given(st.lists(st.tuples(coord, coord), min_size=3, max_size=14), st.floats(0.01, 1e3), st.floats(-200.0, 200.0),
       st.floats(-200.0, 200.0), st.booleans())
def test_ring_measures_is_geos(pts, scale, dx, dy, hull):
    """Random rings (raw: often self-intersecting; or their hulls), scaled and moved: GEOS's floats
    (tiny rings whose |b − a|² underflows to 0 too: GEOS divides by zero there as the kernel does)."""
    arr = np.asarray(pts) * (scale / 30.0) + (dx, dy)
    poly = shapely.convex_hull(shapely.multipoints(arr)) if hull else Polygon(arr)
    if poly.geom_type != "Polygon" or poly.is_empty:
        return
    assert_geos([poly])


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(grid, grid), min_size=3, max_size=8))
def test_sensor_inside_or_on_the_boundary(pts):
    """Rings on a unit grid around the sensor (inside, on an edge, on a corner): 0 where GEOS says 0,
    certain or left to GEOS."""
    poly = shapely.convex_hull(shapely.multipoints(pts))
    if poly.geom_type != "Polygon":
        return
    assert_geos([poly])


@pytest.mark.filterwarnings("ignore:invalid value encountered")
def test_cases_certain():
    polys = [box(10, -1, 14, 1), box(-3, -1, 3, 1), rect(20, 5, 4.5, 1.8, 0.3), box(-8, 2, -4, 3),
             Polygon([(5, -5), (7, 0.5), (5, 5)])]
    assert assert_geos(polys)
    assert measured([box(-3, -1, 3, 1)])[0][0] == 0.0  # the sensor inside: distance 0
    assert not measured([box(0, 0, 2, 2)])[2]  # the sensor on a corner: GEOS decides
    holed = Polygon([(5, -5), (15, -5), (15, 5), (5, 5)], [[(7, -1), (9, -1), (9, 1), (7, 1)]])
    assert not measured([holed, box(10, -1, 14, 1)])[2]  # a hole: GEOS decides
    geoms = np.asarray([holed, box(10, -1, 14, 1)], dtype=object)
    assert _measures(list(geoms), geoms) == (shapely.distance(geoms, ORIGIN).tolist(),
                                             shapely.bounds(geoms)[:, 2].tolist())
    nan = Polygon([(5, -1), (7, math.nan), (7, 1)])
    assert not measured([nan])[2]


obstacle = st.tuples(st.floats(-5.0, 110.0), st.floats(-9.0, 9.0), st.floats(0.2, 6.0), st.floats(0.2, 3.0),
                     st.floats(-math.pi, math.pi))


@settings(max_examples=200, deadline=None)
@given(st.lists(obstacle, min_size=1, max_size=5), st.integers(0, 2))
def test_zones_from_tracking_coordinates_are_the_zones(obstacles, ego):
    """The (coords, index) tracking hands over give LaneZones.classify the zones it reads itself."""
    fps = [rect(*o) for o in obstacles]
    lanes = straight_lanes(ego=ego)
    geoms = np.asarray(fps, dtype=object)
    out: list = []
    _measures(fps, geoms, out)
    if out:
        assert _certain_zones(fps, lanes, out[0]) == _certain_zones(fps, lanes)
        assert LaneZones().classify(fps, lanes, out[0]) == LaneZones().classify(fps, lanes)
