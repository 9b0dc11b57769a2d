"""The layer's keep-outs as arrays (issue 19, seventh pass): ``keep_out_rings`` gives, per footprint,
the kernels' closed ring only where it is certainly a simple polygon, and that ring is GEOS's
keep-out (``keep_out_polygon``, the oracle) to the bit and valid by shapely's ``is_valid``; the
first-hit search's arrays and the guardrail polylines made from the rings are those of the
polygons. Mutants tried: ``certainly_simple_convex`` without the winding test (the pentagram test
and the random-ring test fail: a ring that winds twice has turns of one sign), without the
same-sign test (the random-ring test fails: a self-crossing ring whose edge directions pass
from the upper to the lower half-plane once), and ``ring_boxes`` (both ``from_rings`` and the
keep-out kernel's batch use it) with every box that of the first ring (the arrays test fails)."""

from __future__ import annotations

import math

import numpy as np
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon, box

from synsimplex.safety.buffer_kernel import certainly_simple_convex
from synsimplex.safety.footprint import KeepOutArrays
from synsimplex.safety.interface import Guardrails
from synsimplex.safety.keep_out import (
    keep_out_batch, keep_out_polygon, keep_out_polygons, keep_out_rings, polylines, ring_arrays,
)
from tests.safety.helpers import footprint_lists


def _simple(rings: list[np.ndarray]) -> list[bool]:
    starts = np.cumsum([0] + [len(r) for r in rings])
    return certainly_simple_convex(np.concatenate(rings).astype(np.float64), starts).tolist()


def _closed(pts) -> np.ndarray:
    pts = np.asarray(pts, dtype=np.float64)
    return np.vstack([pts, pts[:1]])


def _star(n: int, step: int, r: float = 3.0, x: float = 10.0, y: float = 0.0) -> np.ndarray:
    """The regular star polygon {n/step}: step 1 a convex n-gon, step 2 a pentagram for n = 5."""
    a = 2 * math.pi * step * np.arange(n) / n
    return _closed(np.c_[x + r * np.cos(a), y + r * np.sin(a)])


def test_a_ring_that_winds_twice_is_not_certain_though_all_its_turns_agree():
    pentagram = _star(5, 2)
    assert not Polygon(pentagram).is_valid
    assert _simple([pentagram, _star(5, 1), _star(5, 1)[::-1]]) == [False, True, True]


def test_a_bow_tie_a_repeated_vertex_and_a_collinear_vertex_are_not_certain():
    bow_tie = _closed([(0, 0), (2, 2), (2, 0), (0, 2)])
    repeated = _closed([(0, 0), (0, 0), (2, 0), (2, 2)])
    collinear = _closed([(0, 0), (1, 0), (2, 0), (2, 2)])
    non_finite = _closed([(0, 0), (math.inf, 0), (2, 2)])
    open_ring = np.asarray([(0, 0), (2, 0), (2, 2), (0, 2)], dtype=float)
    assert _simple([bow_tie, repeated, collinear, non_finite, open_ring, box(0, 0, 1, 1).exterior.coords]) == [
        False, False, False, False, False, True]


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(3, 12), kind=st.sampled_from(["random", "star", "hull", "buffer"]),
       scale=st.sampled_from([1e-6, 1.0, 50.0]))
def test_a_certainly_simple_ring_is_valid_by_shapely(seed, n, kind, scale):
    """The claim the layer relies on (it skips ``is_valid`` for such a ring), on random vertex
    orders (mostly self-crossing), star polygons winding 1..3 times, hulls and their buffers."""
    rng = np.random.default_rng(seed)
    pts = rng.random((n, 2)) * scale + [20.0, -5.0]
    if kind == "random":
        ring = _closed(pts)
    elif kind == "star":
        ring = _star(max(n, 5), int(rng.integers(1, 4)), r=scale, x=20.0)
    else:
        hull = shapely.convex_hull(shapely.multipoints(pts))
        if hull.geom_type != "Polygon":
            return
        ring = np.asarray((hull.buffer(0.2 * scale) if kind == "buffer" else hull).exterior.coords)
    if _simple([ring])[0]:
        assert Polygon(ring).is_valid


@settings(max_examples=150, deadline=None)
@given(fps=footprint_lists(5), margin=st.sampled_from([0.0, 0.2, 0.5]), shadow=st.sampled_from([0.0, 5.0]))
def test_rings_are_the_geos_keep_outs_bit_for_bit_and_valid(fps, margin, shadow):
    got = keep_out_rings(fps, margin, shadow)
    for item, fp in zip(got, fps):
        want = keep_out_polygon(fp, margin, shadow)
        if isinstance(item, np.ndarray):
            assert not item.flags.writeable
            assert item.tobytes() == np.asarray(want.exterior.coords).tobytes()
            assert want.is_valid and not list(want.interiors)
        else:
            assert item.wkb == want.wkb


def test_typical_keep_outs_are_rings_and_a_degenerate_hull_is_a_polygon():
    """The fast path has teeth (the campaign's rotated boxes come as rings), and a footprint at the
    sensor, whose shadowed hull has an exactly collinear turn, is left to GEOS."""
    from tests.safety.helpers import rotated_box

    fps = [rotated_box(10.0, 0.0, 1.0, 1.0, 0.0), rotated_box(10.0, 2.0, 4.0, 1.8, 0.3), rotated_box(0.0, 0.0, 1.0, 1.0, 0.0)]
    assert [type(k).__name__ for k in keep_out_rings(fps, 0.2, 5.0)] == ["ndarray", "ndarray", "Polygon"]


@settings(max_examples=150, deadline=None)
@given(fps=footprint_lists(4), margin=st.sampled_from([0.0, 0.2]), shadow=st.sampled_from([0.0, 5.0]))
def test_arrays_and_polylines_of_rings_are_those_of_the_polygons(fps, margin, shadow):
    items, batch = keep_out_batch(fps, margin, shadow)
    polys = keep_out_polygons(fps, margin, shadow)
    assert Guardrails.of_arrays(ring_arrays(items)).keep_out == polylines(polys)  # (the layer's guardrails)
    rings = [r for r in items if isinstance(r, np.ndarray)]
    assert (batch is not None) == (len(rings) == len(items))
    if not rings:
        return
    theirs = KeepOutArrays(np.asarray([shapely.polygons(r) for r in rings], dtype=object))
    for mine in [KeepOutArrays.from_rings(rings)] + ([batch] if batch is not None else []):
        assert len(mine) == len(theirs) == len(rings)
        for name in ("boxes", "coords", "starts", "simple"):
            a, b = getattr(mine, name), getattr(theirs, name)
            assert a.shape == b.shape and a.tobytes() == b.astype(a.dtype).tobytes(), name
        assert mine.finite is theirs.finite is True
        assert [g.wkb for g in mine.geoms] == [g.wkb for g in theirs.geoms]


def test_a_footprint_with_a_hole_or_of_another_type_takes_the_geos_path():
    """Only a plain Polygon without holes has its exterior as its coordinates: anything else in the
    batch sends the batch to keep_out_polygons (the same keep-outs, or the same error: a
    MultiPolygon has no exterior, and the layer's plan check calls such an obstacle not clear).
    Mutant tried: the fast path without the holes check (the holed footprint's keep-out differs)."""
    import pytest
    from shapely.geometry import MultiPolygon

    holed = box(10.0, -2.0, 14.0, 2.0).difference(box(11.0, -1.0, 12.0, 1.0))
    fps = [box(10.0, 5.0, 12.0, 6.0), holed]
    items, batch = keep_out_batch(fps, 0.2, 5.0)
    assert batch is None and isinstance(items[1], Polygon)
    assert [k.wkb for k in items] == [keep_out_polygon(fp, 0.2, 5.0).wkb for fp in fps]
    multi = [box(10.0, 5.0, 12.0, 6.0), MultiPolygon([box(20.0, 3.0, 21.0, 4.0), box(22.0, 3.0, 23.0, 4.0)])]
    with pytest.raises(AttributeError):
        keep_out_polygons(multi, 0.2, 5.0)
    with pytest.raises(AttributeError):
        keep_out_batch(multi, 0.2, 5.0)


def test_a_non_finite_or_degenerate_footprint_is_left_to_geos_as_before():
    """A sliver (collinear) and a zero-size footprint: no ring, each keep-out keep_out_polygons' own
    (the batch mate keeps its ring); a NaN vertex: GEOS's error, as from keep_out_polygons (the
    layer's plan check calls such an obstacle not clear)."""
    import pytest
    from shapely.errors import GEOSException

    sliver = Polygon([(10.0, 0.0), (11.0, 0.0), (12.0, 0.0)])
    point = Polygon([(10.0, 0.0), (10.0, 0.0), (10.0, 0.0)])
    good = box(10.0, 5.0, 12.0, 6.0)
    for odd in (sliver, point):
        fps = [good, odd]
        items, batch = keep_out_batch(fps, 0.2, 5.0)
        want = keep_out_polygons(fps, 0.2, 5.0)
        assert batch is None and isinstance(items[0], np.ndarray) and not isinstance(items[1], np.ndarray)
        assert items[0].tobytes() == np.asarray(want[0].exterior.coords).tobytes()
        assert items[1].wkb == want[1].wkb
    with np.errstate(invalid="ignore"):
        nan_fp = Polygon([(10.0, 0.0), (11.0, math.nan), (11.0, 1.0)])
        for fn in (keep_out_polygons, keep_out_batch):
            with pytest.raises(GEOSException):
                fn([good, nan_fp], 0.2, 5.0)


def test_the_kernel_sees_a_possible_hole_and_a_ring_through_its_own_start_keeps_its_ring():
    """Issue 19, dec10: the keep-out kernel flags a footprint whose first coordinate comes back before
    its last (a closed exterior ring followed by a hole's), and only then is shapely asked about holes.
    A ring that passes through its own start again has no hole: its keep-out is still the kernel's ring,
    GEOS's to the bit. Mutants tried: the flag never raised (the holed footprint's keep-out differs:
    test_a_footprint_with_a_hole_or_of_another_type_takes_the_geos_path fails), a flagged batch sent to
    GEOS without asking shapely (the through-start ring comes as a Polygon: this test fails), the flag
    raised on every footprint (the plain batch's state: this test fails)."""
    from synsimplex.safety.keep_out import _ALL_RINGS, _MAYBE_HOLES, _keep_out_kernel
    from tests.safety.helpers import rotated_box

    def state(fps):
        geoms = np.empty(len(fps), dtype=object)
        geoms[:] = fps
        pts, idx = shapely.get_coordinates(geoms, return_index=True)
        return _keep_out_kernel(pts, idx, len(fps), 5.0, 0.2)[4]

    plain = [box(10.0, 5.0, 12.0, 6.0), rotated_box(10.0, 2.0, 4.0, 1.8, 0.3)]
    holed = box(10.0, -2.0, 14.0, 2.0).difference(box(11.0, -1.0, 12.0, 1.0))
    through_start = Polygon([(10.0, 0.0), (14.0, -1.0), (12.5, 2.0), (10.0, 0.0), (8.0, 2.5), (6.5, -1.5)])
    assert state(plain) == _ALL_RINGS
    assert state([plain[0], holed]) == _MAYBE_HOLES
    assert state([plain[0], through_start]) == _MAYBE_HOLES
    items, batch = keep_out_batch([plain[0], through_start], 0.2, 5.0)
    assert batch is not None and all(isinstance(k, np.ndarray) for k in items)
    for item, fp in zip(items, [plain[0], through_start]):
        assert item.tobytes() == np.asarray(keep_out_polygon(fp, 0.2, 5.0).exterior.coords).tobytes()
