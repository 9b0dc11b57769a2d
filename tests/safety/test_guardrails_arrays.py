"""Guardrails whose keep-outs come as arrays (issue 19, dec8): ``Guardrails.of_arrays`` is the same
value as ``Guardrails(keep_out=<the polylines>)`` — ``keep_out`` made on its first read, equal,
hashing and printing alike, pickled and ``replace``-d as one — and the layer's ``ring_arrays`` of
its keep-outs (kernel rings, GEOS polygons, a degenerate one) are the floats of GEOS's exterior rings
of their polygons, to the bit (tests/mission/test_planner_guardrail_arrays.py: the planner replans the
same under either). Oracle: the tuples built by ``as_polyline`` / ``polylines`` of the keep-outs' GEOS
polygons (the form the guardrails had). Mutants tried: ``ring_arrays`` with each ring's
closing vertex kept (the ring test fails), ``of_arrays``' polylines with x and y swapped (the
value test fails)."""

from __future__ import annotations

import copy
import math
import pickle
from dataclasses import replace

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from shapely.geometry import Polygon

from synsimplex.core.actions import to_jsonable
from synsimplex.mission.types import Guardrails, as_polyline
from synsimplex.safety.keep_out import keep_out_batch, polylines, ring_arrays
from tests.safety.helpers import footprint_lists

_xy = arrays(np.float64, st.tuples(st.integers(0, 6), st.just(2)),
             elements=st.floats(allow_nan=False, allow_infinity=False, width=64))


@settings(max_examples=200, deadline=None)
@given(xy=st.lists(_xy, max_size=4), cap=st.floats(0.0, 40.0), writeable=st.booleans())
def test_of_arrays_is_the_value_of_its_polylines(xy, cap, writeable):
    given_xy = [a if writeable else _frozen(a) for a in xy]
    lazy = Guardrails.of_arrays(given_xy, cap, "why")
    eager = Guardrails(keep_out=tuple(as_polyline(a) for a in xy), speed_cap_mps=cap, reason="why")
    got = lazy.keep_out_arrays
    assert len(got) == len(xy)
    for a, b in zip(got, xy):
        np.testing.assert_array_equal(a, b, strict=True)
        assert not a.flags.writeable
    assert pickle.loads(pickle.dumps(Guardrails.of_arrays(xy, cap, "why"))) == eager
    assert copy.deepcopy(Guardrails.of_arrays(xy, cap, "why")) == eager
    assert to_jsonable(Guardrails.of_arrays(xy, cap, "why")) == to_jsonable(eager)  # (a Decision's record)
    assert replace(Guardrails.of_arrays(xy, cap, "why"), reason="other") == replace(eager, reason="other")
    for a in given_xy:  # a writeable array is copied: writing to it later changes nothing
        if a.flags.writeable and a.size:
            a[0, 0] = math.pi if a[0, 0] != math.pi else 0.0
    assert lazy == eager and hash(lazy) == hash(eager) and repr(lazy) == repr(eager)
    assert lazy.keep_out == eager.keep_out and all(type(p) is tuple for p in lazy.keep_out)
    for a, p in zip(eager.keep_out_arrays, eager.keep_out):
        np.testing.assert_array_equal(a, np.asarray(p, dtype=np.float64), strict=True)


def _frozen(a: np.ndarray) -> np.ndarray:
    a = a.copy()
    a.setflags(write=False)
    return a


def test_of_arrays_refuses_what_is_not_an_n_by_2_array_and_the_default_is_empty():
    with pytest.raises(ValueError, match=r"keep_out_xy\[1\]"):
        Guardrails.of_arrays([np.zeros((3, 2)), np.zeros((3, 3))])
    assert Guardrails().keep_out == () and Guardrails().keep_out_arrays == ()
    assert Guardrails.of_arrays([]) == Guardrails()
    with pytest.raises(AttributeError):
        Guardrails().no_such_field  # noqa: B018


@settings(max_examples=120, deadline=None)
@given(fps=footprint_lists(4), margin=st.sampled_from([0.0, 0.2]), shadow=st.sampled_from([0.0, 5.0]))
def test_ring_arrays_are_the_floats_of_the_keep_outs_polylines(fps, margin, shadow):
    items, _batch = keep_out_batch(fps, margin, shadow)
    _same(ring_arrays(items), _geos_polylines(items))


def test_ring_arrays_of_geos_polygons_and_a_degenerate_one():
    square = Polygon([(10.0, -1.0), (12.0, -1.0), (12.0, 1.0), (10.0, 1.0)])
    items = [np.asarray(square.exterior.coords), square, Polygon(), square.buffer(0.5)]
    got = ring_arrays(items)
    assert len(got) == 3  # (an empty polygon has no polyline)
    _same(got, _geos_polylines(items))


def _geos_polylines(items: list) -> tuple:
    """The oracle: :func:`polylines` (GEOS's exterior rings) of each keep-out's polygon, a ring's
    being the polygon it is the exterior of."""
    return polylines([shapely.polygons(k) if isinstance(k, np.ndarray) else k for k in items])


def _same(got: list[np.ndarray], want: tuple) -> None:
    assert len(got) == len(want)
    for a, line in zip(got, want):
        np.testing.assert_array_equal(a, np.asarray(line, dtype=np.float64), strict=True)
        assert as_polyline(a) == line
