"""The one-column model's fast forms (lidar/column_model.py, issue 19: the cold graded analysis is
mostly ``_structure``): the beam reductions and the slant-range edges give exactly what the plain
formulations give — python loops, and the division ρ / cos β the face test used to make."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from synsimplex.lidar import column_model as C
from synsimplex.lidar.pipeline import DetectorConfig
from synsimplex.lidar.sensors import LidarSpec, get_sensor, horizontal_range_limits

CFG = DetectorConfig()


@settings(max_examples=80, deadline=None)
@given(n=st.integers(1, 40), r=st.sampled_from([1, 2, 3, 32, 64, 128, 254, 255, 300]), p=st.floats(0.0, 1.0),
       seed=st.integers(0, 2**32 - 1))
def test_first_and_last_rows_are_the_loops(n, r, p, seed):
    mask = np.random.default_rng(seed).random((n, r)) < p
    mask[0] = False  # a row with no True
    first = [next((j for j in range(r) if m[j]), r) for m in mask]
    last = [max((j for j in range(r) if m[j]), default=-1) for m in mask]
    got_first, got_last = C._first_row(mask, r), C._last_row(mask)
    assert got_first.dtype == np.int64 and got_last.dtype == np.int64
    assert got_first.tolist() == first
    assert got_last.tolist() == last


inclinations = st.lists(st.floats(-0.6, 0.3, allow_nan=False), min_size=2, max_size=40, unique=True)


@settings(max_examples=80, deadline=None)
@given(incl=inclinations, lo=st.floats(0.05, 5.0), hi=st.floats(10.0, 400.0))
def test_the_slant_edges_are_exactly_where_the_division_crosses_the_range_limits(incl, lo, hi):
    spec = LidarSpec("t", tuple(sorted(incl, reverse=True)), 360, 1.7, max_range_m=hi, min_range_m=lo)
    cosb = np.cos(spec.inclinations)
    rho_lo, rho_hi = horizontal_range_limits(spec)
    assert np.all(rho_lo / cosb >= lo) and np.all(np.nextafter(rho_lo, -np.inf) / cosb < lo)
    assert np.all(rho_hi / cosb <= hi) and np.all(np.nextafter(rho_hi, np.inf) / cosb > hi)


def _edge_probes(geo) -> np.ndarray:
    """Face ranges at and one ulp either side of every slant edge and breakpoint, and between."""
    edges = np.concatenate((geo.rho_slant_lo, geo.rho_slant_hi, geo.breakpoints[np.isfinite(geo.breakpoints)]))
    edges = edges[(edges > 0) & (edges < 400)]
    probes = np.concatenate((edges, np.nextafter(edges, 0), np.nextafter(edges, np.inf), np.linspace(0.3, 130, 700)))
    return np.unique(probes)


@settings(max_examples=30, deadline=None)
@given(name=st.sampled_from(["hdl32", "carla-64", "hdl64", "vlp-32c"]), s0=st.floats(-0.06, 0.06),
       s1=st.floats(-0.06, 0.06), knot=st.floats(1.0, 60.0), plane=st.sampled_from(["", "below", "above"]))
def test_the_structure_with_slant_edges_is_the_structure_with_the_division(name, s0, s1, knot, plane):
    """The mutant-proof oracle: the same geometry without the edges takes the old path (ρ / cos β
    compared with the limits), and every probe — at the edges, one ulp either side — agrees."""
    spec = get_sensor(name)
    for geo in (C._geometry(spec, CFG.ground_angle_deg, 0.0, CFG.ground_method, s0),
                C._knot_geometry(spec, CFG.ground_angle_deg, 0.0, CFG.ground_method, s0, s1, knot)):
        old = dataclasses.replace(geo, rho_slant_lo=None, rho_slant_hi=None)
        rho = _edge_probes(geo)
        for a, b in zip(C._structure(geo, rho, plane), C._structure(old, rho, plane)):
            assert a.dtype == b.dtype and np.array_equal(a, b)


def test_an_edge_off_by_one_ulp_is_found():
    """The check above can fail: edges one ulp inside flip the face test at the edge probes."""
    spec = get_sensor("hdl32")
    geo = C._geometry(spec, CFG.ground_angle_deg, 0.0, CFG.ground_method, 0.0)
    bad = dataclasses.replace(geo, rho_slant_lo=np.nextafter(geo.rho_slant_lo, np.inf))
    rho = _edge_probes(geo)
    assert not all(np.array_equal(a, b) for a, b in zip(C._structure(bad, rho), C._structure(geo, rho)))
    assert math.isfinite(float(geo.rho_slant_hi.max()))
