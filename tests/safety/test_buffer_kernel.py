"""The keep-outs' round buffer without GEOS's noding (safety/buffer_kernel.py) against GEOS's own
``buffer`` (the independent oracle: shapely, quad_segs 16, round joins), coordinate for coordinate:
every ring the kernel answers is GEOS's to the bit, the rings it is unsure of are left to GEOS, and
``keep_out_polygons`` stays ``keep_out_polygon`` of each footprint."""

from __future__ import annotations

import math

import numpy as np
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely import affinity
from shapely.geometry import LineString, Point, Polygon, box

from synsimplex.safety.buffer_kernel import convex_hulls, round_buffers
from synsimplex.safety.keep_out import keep_out_polygon, keep_out_polygons


def _kernel_rings(hulls, margin):
    coords, idx = shapely.get_coordinates(shapely.get_exterior_ring(hulls), return_index=True)
    pts, starts, ok = round_buffers(coords, np.searchsorted(idx, np.arange(len(hulls) + 1)), float(margin))
    return [pts[starts[k]:starts[k + 1]] if ok[k] else None for k in range(len(hulls))]


def _geos_ring(hull, margin):
    return np.asarray(hull.buffer(margin, quad_segs=16).exterior.coords)


def _hull(points):
    return shapely.convex_hull(shapely.multipoints(np.asarray(points, dtype=float)))


_footprint = st.tuples(
    st.integers(0, 2**31 - 1), st.integers(3, 14), st.floats(-40.0, 90.0), st.floats(-20.0, 20.0),
    st.one_of(st.floats(0.0, 2 * math.pi), st.sampled_from([0.0, math.pi / 2, math.pi, -math.pi / 2])),
    st.one_of(st.floats(0.01, 6.0), st.sampled_from([1e-3, 1.0])), st.one_of(st.just(0.0), st.floats(0.0, 9.0)),
)


def _make(seed, n, x, y, rot, size, shadow):
    """A rotated random hull (a box at a sampled rotation: 0, 90°, 180°), with its pushed copy."""
    rng = np.random.default_rng(seed)
    pts = rng.random((n, 2)) * [size, 0.5 * size] if seed % 4 else np.array([[0, 0], [size, 0], [size, size], [0, size]])
    c, s = math.cos(rot), math.sin(rot)
    pts = pts @ np.array([[c, s], [-s, c]]) + [x, y]
    if shadow > 0:
        r = np.hypot(pts[:, 0], pts[:, 1])[:, None]
        pts = np.vstack([pts, pts + pts / np.where(r > 1e-9, r, 1.0) * shadow])
    return _hull(pts)


@settings(max_examples=400, deadline=None)
@given(fps=st.lists(_footprint, min_size=1, max_size=5), margin=st.one_of(st.sampled_from([0.1, 0.2, 0.3, 0.5, 2.0]),
                                                                          st.floats(1e-3, 5.0)))
def test_every_answered_ring_is_geos_buffer_bit_for_bit(fps, margin):
    hulls = np.asarray([_make(*f) for f in fps], dtype=object)
    polygons = hulls[shapely.get_type_id(hulls) == 3]
    for hull, ring in zip(polygons, _kernel_rings(polygons, margin)):
        if ring is not None:
            want = _geos_ring(hull, margin)
            assert ring.shape == want.shape
            assert ring.tobytes() == want.tobytes()


@settings(max_examples=200, deadline=None)
@given(fps=st.lists(_footprint, min_size=1, max_size=6), margin=st.sampled_from([0.0, 0.2, 0.5, 1.3]),
       shadow=st.sampled_from([0.0, 5.0]))
def test_keep_out_polygons_are_the_one_by_one_geos_keep_outs(fps, margin, shadow):
    """Whichever way each ring is made (kernel or GEOS), the batch is keep_out_polygon (GEOS) of each."""
    footprints = [_make(*f[:-1], 0.0) for f in fps]
    footprints = [f if isinstance(f, Polygon) else f.buffer(0.05) for f in footprints]
    got = keep_out_polygons(footprints, margin, shadow)
    assert [g.wkb for g in got] == [keep_out_polygon(f, margin, shadow).wkb for f in footprints]


def test_typical_keep_outs_are_answered_and_edge_cases_left_to_geos():
    """The kernel has teeth (it answers the common rotated, shadowed and axis-aligned hulls, whose
    fillet sines and cosines at π/2 GEOS snaps to 0), and hands over what it must: a
    counter-clockwise ring, nearly collinear vertices (orientation unsure), a zero margin,
    degenerate footprints."""
    rotated = affinity.rotate(box(10.0, -1.0, 14.5, 1.0), 17.0, origin=(0, 0))
    hull = _hull(np.asarray(rotated.exterior.coords))
    shadowed = keep_out_polygon(Polygon([(20.3, 2.1), (24.9, 2.7), (24.6, 4.4), (20.0, 3.9)]), 0.0, 5.0)
    square = _hull(np.asarray(box(10.0, -1.0, 12.0, 1.0).exterior.coords))  # fillet angles at exactly π/2
    for margin in (0.2, 0.3, 1.0):
        answered = _kernel_rings(np.asarray([hull, shadowed, square], dtype=object), margin)
        for h, r in zip((hull, shadowed, square), answered):
            assert r is not None and r.tobytes() == _geos_ring(h, margin).tobytes()
    ccw = Polygon(np.asarray(hull.exterior.coords)[::-1])
    collinear = Polygon([(0, 0), (10, 3), (20, 0), (10, 0)])  # clockwise, a vertex on its neighbours' line
    assert _kernel_rings(np.asarray([ccw, collinear], dtype=object), 0.3) == [None, None]
    # a vertex 1e-13 m off its neighbours' line: certainly clockwise, a corner without a fillet
    sliver = _hull([(0, 0), (10, -1e-13), (20, 0), (10, 3)])
    assert len(sliver.exterior.coords) == 5
    ring = _kernel_rings(np.asarray([sliver], dtype=object), 0.3)[0]
    assert ring is not None and ring.tobytes() == _geos_ring(sliver, 0.3).tobytes()
    assert _kernel_rings(np.asarray([hull], dtype=object), 0.0) == [None]
    # degenerate footprints (a point, a segment: their hulls are no polygons) go to GEOS
    for fp in (Point(5.0, 1.0).buffer(1e-9, quad_segs=1), Polygon([(5, 1), (6, 1), (7, 1)])):
        got = keep_out_polygons([fp, rotated], 0.4, 3.0)
        assert [g.wkb for g in got] == [keep_out_polygon(f, 0.4, 3.0).wkb for f in (fp, rotated)]
    assert keep_out_polygons([LineString([(0, 0), (1, 1)]).buffer(0.1)], 0.2, 0.0)[0].is_valid
    # edges whose squared length underflows to 0 (GEOS divides by it): left to GEOS, no error
    tiny = Polygon([(0.0, 0.0), (1e-170, 0.0), (1e-170, 1e-170)])
    assert _kernel_rings(np.asarray([tiny], dtype=object), 0.3) == [None]
    assert keep_out_polygons([tiny], 0.3, 0.0)[0].wkb == keep_out_polygon(tiny, 0.3, 0.0).wkb


#: a campaign keep-out (a tracked footprint with rounded corners, turning in steps of π/8): one of its
#: margin-0.2 fillet points falls at an angle of exactly π, where GEOS snaps the sine to 0
_ROUNDED = [(0.25801983624524616, -8.963291304277796), (0.21489924589555354, -8.960118161998835),
            (0.17849232667761716, -8.949722881152057), (0.15429790399704107, -8.933750232652688),
            (0.14605541381019332, -8.91469071571932), (0.06414802074432373, -3.9153616428375244),
            (0.06795404411875938, -3.89622747121927), (0.07879268168499634, -3.880006303778197),
            (0.09501384912606921, -3.8691676662119603), (0.11414802074432373, -3.8653616428375246),
            (0.13328219236257824, -3.8691676662119603), (0.1495033598036511, -3.880006303778197),
            (0.16034199736988805, -3.89622747121927), (0.16414802074432372, -3.9153616428375244),
            (0.3735845553718534, -8.910973350923253), (0.36393735346594563, -8.930348987936373),
            (0.3385784431081892, -8.947140764250925), (0.3014065824567091, -8.958728239000607),
            (0.25801983624524616, -8.963291304277796)]


def test_fillet_sines_at_zero_are_snapped_as_geos_does():
    ring = _kernel_rings(np.asarray([Polygon(_ROUNDED)], dtype=object), 0.2)[0]
    assert ring is not None and ring.tobytes() == _geos_ring(Polygon(_ROUNDED), 0.2).tobytes()
    # the fillet of the vertex (0.1141…, -3.8654) passes through angle π/2: GEOS's point there is the
    # vertex + (0, 0.2) with x exactly the vertex's (cos snapped to 0; unsnapped, 0.2·6e-17 would move it)
    vx, vy = _ROUNDED[9]
    assert ((ring[:, 0] == vx) & (ring[:, 1] == vy + 0.2)).sum() == 1
    assert vx + 0.2 * np.cos(np.pi / 2) != vx


def test_a_wrong_kernel_fails_the_oracle():
    """A curve one quadrant-segment count off (15 instead of 16) is not GEOS's: the comparison above
    would find it."""
    rotated = _hull(np.asarray(affinity.rotate(box(10.0, -1.0, 14.5, 1.0), 17.0, origin=(0, 0)).exterior.coords))
    ring = _kernel_rings(np.asarray([rotated], dtype=object), 0.3)[0]
    assert ring.tobytes() == _geos_ring(rotated, 0.3).tobytes()
    off = np.asarray(rotated.buffer(0.3, quad_segs=15).exterior.coords)
    assert off.shape != ring.shape or off.tobytes() != ring.tobytes()


def _kernel_hull(points):
    pts = np.ascontiguousarray(points, dtype=float)
    out, starts, ok = convex_hulls(pts, np.array([0, len(pts)]))
    return out[starts[0]:starts[1]] if ok[0] else None


@settings(max_examples=400, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 60), scale=st.floats(1e-3, 20.0),
       decimals=st.sampled_from([None, None, 0, 1]), repeat=st.booleans(), shadow=st.sampled_from([0.0, 5.0]))
def test_every_answered_hull_is_geos_convex_hull_bit_for_bit(seed, n, scale, decimals, repeat, shadow):
    """Random point sets, rounded (repeated and collinear points), with repeats, with shadow copies:
    every hull the kernel answers is GEOS's (its vertices, clockwise, from the lowest point)."""
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(n, 2)) * scale + rng.uniform(-60.0, 60.0, 2)
    if decimals is not None:
        pts = np.round(pts, decimals)
    if repeat:
        pts = np.vstack([pts, pts[: n // 2]])
    if shadow:
        r = np.hypot(pts[:, 0], pts[:, 1])[:, None]
        pts = np.vstack([pts, pts + pts / np.where(r > 1e-9, r, 1.0) * shadow])
    want = shapely.convex_hull(shapely.linestrings(pts))
    got = _kernel_hull(pts)
    if got is not None:
        assert shapely.get_type_id(want) == 3
        assert got.tobytes() == shapely.get_coordinates(want).tobytes()


def test_typical_hulls_are_answered_and_degenerate_ones_left_to_geos():
    """Teeth: a footprint with its shadow copies is answered (GEOS's ring); collinear or repeated-only
    points (GEOS: a line or a point) and exactly collinear hull points are not."""
    fp = np.array([(20.3, 2.1), (24.9, 2.7), (24.6, 4.4), (20.0, 3.9), (20.3, 2.1)])
    pts = np.vstack([fp, fp + fp / np.hypot(fp[:, 0], fp[:, 1])[:, None] * 5.0])
    got = _kernel_hull(pts)
    assert got is not None and got.tobytes() == shapely.get_coordinates(shapely.convex_hull(shapely.linestrings(pts))).tobytes()
    assert got[0, 1] == pts[:, 1].min()  # from the lowest point, clockwise (negative signed area)
    assert np.sum(got[:-1, 0] * got[1:, 1] - got[1:, 0] * got[:-1, 1]) < 0
    assert _kernel_hull([(0, 0), (1, 1), (2, 2), (3, 3)]) is None
    assert _kernel_hull([(1, 1), (1, 1), (1, 1)]) is None
    assert _kernel_hull([(0, 0), (1, 0), (2, 0), (1, 2)]) is None  # (1, 0) on the hull's edge


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 200), decimals=st.integers(0, 2), signed_zeros=st.booleans())
def test_the_hull_s_merge_sort_is_the_insertion_sort_s_order(seed, n, decimals, signed_zeros):
    """_hull_cw's point order (two stable merge sorts) is xy_order's (a stable insertion sort) on
    points with many ties, ±0.0 (equal, different bits) and infinities: so the hull reads the same
    points in the same order. Mutants tried: two ``np.argsort(kind="quicksort")`` passes (not stable),
    the merge taking the right one on a tie (not stable): both fail on the ties."""
    from synsimplex.safety.buffer_kernel import _sorted_by_xy
    from synsimplex.safety.clearance import xy_order

    rng = np.random.default_rng(seed)
    pts = np.round(rng.normal(size=(n, 2)) * 2.0, decimals)
    if signed_zeros:
        zero = pts == 0.0
        pts[zero] = np.where(rng.random(int(zero.sum())) < 0.5, -0.0, 0.0)
    if seed % 5 == 0:
        pts[rng.integers(0, n)] = [math.inf, -math.inf]
    assert _sorted_by_xy(pts).tolist() == xy_order(pts).tolist()
