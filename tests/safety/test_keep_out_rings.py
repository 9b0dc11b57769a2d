"""Keep-outs handed on with their rings (issue 19, sixth pass): the rings the kernels made are the
polygons' own coordinates, so the guardrails' polylines (``polylines_of``) and Ver's arrays
(``KeepOutArrays.of_rings``) made from them equal, to the bit, those read back out of the polygons
(``polylines``, ``KeepOutArrays``), the oracle. Mutants tried: a ring that keeps its closing vertex
in the polyline, and boxes from the ring without its second vertex: both fail (without its
last vertex is no mutant: a closed ring ends where it starts)."""

from __future__ import annotations


import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import box

from synsimplex.safety.footprint import KeepOutArrays
from synsimplex.safety.keep_out import keep_out_polygons, keep_out_polygons_and_rings, polylines, polylines_of
from tests.safety.helpers import footprint_lists

footprints = footprint_lists(6)


def _same_arrays(a: KeepOutArrays, b: KeepOutArrays) -> None:
    for name in ("boxes", "coords", "starts", "simple"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape, name
        assert np.asarray(x).tobytes() == np.asarray(y).tobytes(), name
    assert a.finite == b.finite
    assert list(a.geoms) == list(b.geoms)


@settings(max_examples=150, deadline=None)
@given(fps=footprints, margin=st.sampled_from([0.0, 0.05, 0.2, 1.0]), shadow=st.sampled_from([0.0, 2.0, 5.0]))
def test_the_rings_give_what_the_polygons_give(fps, margin, shadow):
    polys, rings = keep_out_polygons_and_rings(fps, margin, shadow)
    assert [p.wkb for p in polys] == [p.wkb for p in keep_out_polygons(fps, margin, shadow)]
    assert polylines_of(polys, rings) == polylines(polys)
    made = [r for r in rings if r is not None]
    for poly, ring in zip(polys, rings):
        if ring is not None:
            assert np.asarray(poly.exterior.coords).tobytes() == ring.tobytes()
            assert not ring.flags.writeable
    if made and len(made) == len(polys):
        geoms = np.empty(len(polys), dtype=object)
        geoms[:] = polys
        _same_arrays(KeepOutArrays.of_rings(geoms, rings), KeepOutArrays(geoms))


def test_most_campaign_like_keep_outs_come_with_their_rings():
    """(Not vacuous: the kernels make the usual keep-out, a car's footprint ahead.)"""
    polys, rings = keep_out_polygons_and_rings([box(10.0, -1.0, 14.5, 0.8), box(30.0, 2.0, 34.0, 4.0)], 0.2, 5.0)
    assert all(r is not None for r in rings)


def test_a_polygon_without_its_ring_falls_back_to_the_polygons():
    polys, rings = keep_out_polygons_and_rings([box(10.0, -1.0, 14.5, 0.8), box(30.0, 2.0, 34.0, 4.0)], 0.2, 5.0)
    assert polylines_of(polys, [rings[0], None]) == polylines(polys)
