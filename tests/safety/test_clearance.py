"""Ver's numba first-hit search (safety/clearance.py) against GEOS, the formulation it replaces:
every certain verdict is GEOS's, near-ties are left to GEOS, and swept_first_hits returns the
first hits of GEOS's dwithin on the full matrix; and the batched keep-outs Ver checks against
keep_out_polygon one by one."""

from __future__ import annotations

import math

import numpy as np
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely import affinity
from shapely.geometry import MultiPolygon, Polygon, box

from synsimplex.safety.clearance import _hull_ccw, _pair_verdict, first_certain_hits
from synsimplex.safety.footprint import KeepOutArrays, _swept_pairs, ego_poses_along_path, swept_first_hits


def _geos_first_hits(pairs, polygons, tol):
    """The definition: GEOS dwithin of every part hull with every keep-out, first hit row each."""
    hits = shapely.dwithin(shapely.convex_hull(shapely.linestrings(pairs))[:, None], polygons[None, :], tol)
    return np.array([int(np.flatnonzero(h)[0]) if h.any() else -1 for h in hits.T])


def _sweep(turn, horizon):
    path = np.array([(0.0, 0.0), (15.0, 0.0), (35.0, 20.0 * math.tan(turn)), (60.0, 45.0 * math.tan(turn))])
    return _swept_pairs(ego_poses_along_path(path, horizon, 0.5), 4.8, 2.0, 2.4)


def _keep_out(kind, x, y, size, rot, margin):
    """Convex (buffered, rotated box), concave (an L), holed and two-part keep-outs."""
    if kind == "box":
        geom = box(x, y, x + size, y + size)
    elif kind == "L":
        geom = Polygon([(x, y), (x + 2 * size, y), (x + 2 * size, y + 0.5 * size), (x + 0.5 * size, y + 0.5 * size),
                        (x + 0.5 * size, y + 2 * size), (x, y + 2 * size)])
    elif kind == "hole":
        geom = box(x, y, x + 3 * size, y + 3 * size).difference(box(x + size, y + size, x + 2 * size, y + 2 * size))
    else:
        geom = MultiPolygon([box(x, y, x + size, y + size), box(x + 2 * size, y, x + 3 * size, y + size)])
    geom = affinity.rotate(geom, rot, use_radians=True)
    return geom.buffer(margin) if margin > 0 else geom


@settings(max_examples=300, deadline=None)
@given(
    turn=st.floats(-0.6, 0.6),
    horizon=st.floats(0.5, 60.0),
    obstacles=st.lists(st.tuples(st.sampled_from(["box", "box", "L", "hole", "multi"]), st.floats(-5.0, 60.0),
                                 st.floats(-8.0, 8.0), st.floats(0.2, 5.0), st.floats(0.0, 1.0), st.floats(0.0, 1.5)),
                       min_size=1, max_size=5),
    tol=st.sampled_from([0.0, 0.1, 0.5]),
)
def test_swept_first_hits_equal_geos_on_the_full_matrix(turn, horizon, obstacles, tol):
    pairs = _sweep(turn, horizon)
    polys = np.asarray([_keep_out(*o) for o in obstacles], dtype=object)
    np.testing.assert_array_equal(swept_first_hits(pairs, polys, tol), _geos_first_hits(pairs, polys, tol))
    # the keep-outs' arrays computed once (as the layer shares them within a tick): the same hits,
    # for this sweep and for a second one checked against the same arrays
    arrays = KeepOutArrays(polys)
    np.testing.assert_array_equal(swept_first_hits(pairs, arrays, tol), _geos_first_hits(pairs, polys, tol))
    other = _sweep(-turn, horizon)
    np.testing.assert_array_equal(swept_first_hits(other, arrays, tol), _geos_first_hits(other, polys, tol))
    for geom in polys:
        if geom.geom_type == "Polygon" and not geom.interiors:
            _check_certain_verdicts(pairs, geom, tol)


def _check_certain_verdicts(pairs, geom, tol):
    """Every (part, keep-out) verdict the kernel calls certain is GEOS's dwithin."""
    parts = shapely.convex_hull(shapely.linestrings(pairs))
    coords = shapely.get_coordinates(geom)
    hull = np.empty((2 * pairs.shape[1], 2))
    for i in range(len(pairs)):
        m = _hull_ccw(pairs[i], hull)
        verdict = _pair_verdict(hull, m, coords, 0, len(coords), float(tol), 1e-7)
        if verdict != 0:
            assert (verdict > 0) == bool(shapely.dwithin(parts[i], geom, tol)), (i, verdict)


@settings(max_examples=300, deadline=None)
@given(
    x=st.floats(3.0, 40.0),
    size=st.floats(0.2, 3.0),
    side=st.sampled_from([-1.0, 1.0]),
    tol=st.sampled_from([0.0, 0.1, 0.5]),
    shift=st.sampled_from([-1e-6, -1e-9, -1e-12, 0.0, 1e-12, 1e-9, 1e-6]),
)
def test_near_ties_are_left_to_geos_and_certain_verdicts_are_geos(x, size, side, tol, shift):
    """A box beside a straight sweep, tol (+ shift) from it: every pair the kernel calls certain
    agrees with GEOS, and the first hits still equal GEOS's."""
    pairs = _sweep(0.0, 40.0)
    edge = pairs[:, :, 1].max() if side > 0 else pairs[:, :, 1].min()
    near = edge + side * (tol + shift)
    geom = box(x, min(near, near + side * size), x + size, max(near, near + side * size))
    polys = np.asarray([geom], dtype=object)
    np.testing.assert_array_equal(swept_first_hits(pairs, polys, tol), _geos_first_hits(pairs, polys, tol))
    _check_certain_verdicts(pairs, geom, tol)


def test_ambiguous_pairs_are_reported_and_decided_by_geos():
    """A part exactly tol from a keep-out (a tie): the kernel does not decide it; GEOS does."""
    pairs = _sweep(0.0, 10.0)
    tol = 0.1
    y_left = pairs[:, :, 1].max()
    geom = box(5.0, y_left + tol, 6.0, y_left + tol + 1.0)
    polys = np.asarray([geom], dtype=object)
    near = np.ones((len(pairs), 1), dtype=bool)
    coords = shapely.get_coordinates(polys)
    first, amb_rows, amb_cols = first_certain_hits(pairs, near, coords, np.array([0, len(coords)]),
                                                   np.array([True]), tol)
    assert len(amb_rows) > 0 and (first[0] == -1 or first[0] > amb_rows.min())
    assert swept_first_hits(pairs, polys, tol).tolist() == _geos_first_hits(pairs, polys, tol).tolist()


@settings(max_examples=300, deadline=None)
@given(pts=st.lists(st.tuples(st.floats(-50.0, 50.0), st.floats(-50.0, 50.0)), min_size=3, max_size=10))
def test_hull_kernel_is_the_convex_hull(pts):
    arr = np.array(pts, dtype=np.float64)
    out = np.empty((2 * len(arr), 2))
    m = _hull_ccw(arr, out)
    geos = shapely.convex_hull(shapely.multipoints(arr))
    if m < 3:  # degenerate: GEOS's hull has no area either (collinear points, up to rounding)
        assert geos.area <= 1e-9 * max(1.0, geos.length ** 2)
        return
    mine = Polygon(out[:m])
    assert mine.is_valid and mine.exterior.is_ccw
    assert math.isclose(mine.area, geos.area, rel_tol=1e-9, abs_tol=1e-9)
    assert mine.symmetric_difference(geos).area <= 1e-9 * max(1.0, geos.area)


def test_containment_either_way_is_a_hit():
    """No boundary within tol, yet distance 0: a part inside a large keep-out, and a small
    keep-out inside a part (the ego rectangle at the start is x ∈ [-2.4, 2.4], y ∈ [-1, 1])."""
    pairs = _sweep(0.0, 10.0)
    tol = 0.1
    for geom in (box(-60.0, -40.0, 100.0, 40.0), box(-0.3, -0.3, 0.3, 0.3)):
        polys = np.asarray([geom], dtype=object)
        near = np.ones((len(pairs), 1), dtype=bool)
        coords = shapely.get_coordinates(polys)
        first, amb_rows, _ = first_certain_hits(pairs, near, coords, np.array([0, len(coords)]), np.array([True]), tol)
        assert first[0] == 0 and len(amb_rows) == 0  # decided by the kernel itself
        assert swept_first_hits(pairs, polys, tol).tolist() == [0] == _geos_first_hits(pairs, polys, tol).tolist()


@settings(max_examples=200, deadline=None)
@given(
    hulls=st.lists(st.tuples(st.integers(0, 10_000), st.integers(3, 12), st.floats(-5.0, 60.0), st.floats(-8.0, 8.0)),
                   min_size=1, max_size=4),
    margin=st.sampled_from([0.0, 0.2, 0.5]),
    shadow=st.sampled_from([0.0, 5.0]),
    same_size=st.booleans(),
)
def test_keep_out_polygons_equal_one_by_one(hulls, margin, shadow, same_size):
    """The batched keep-outs (both the (k, n, 2) form of equal-size footprints and the indexed
    form) are exactly keep_out_polygon of each footprint (the same coordinates)."""
    from synsimplex.safety.keep_out import keep_out_polygon, keep_out_polygons

    fps = []
    for seed, n, x, y in hulls:
        pts = np.random.default_rng(seed).random((12 if same_size else n, 2)) * [4.0, 2.0] + [x, y]
        fps.append(shapely.convex_hull(shapely.multipoints(pts)))
    if same_size:  # hulls of one vertex count: the (k, n, 2) path
        fps = [f for f in fps if len(f.exterior.coords) == len(fps[0].exterior.coords)]
    got = keep_out_polygons(fps, margin, shadow)
    want = [keep_out_polygon(f, margin, shadow) for f in fps]
    assert [g.wkb for g in got] == [w.wkb for w in want]
