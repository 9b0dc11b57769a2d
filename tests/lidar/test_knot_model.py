"""The one-column model past a grade change (lidar/column_model.py ``_knot_geometry``; docs/
detectability.md "Grade changes ahead"): its ground hits are those of the ray-caster on the same
two-segment road (``road._ground_slant``, itself checked against a 1 mm ray march), and with equal
slopes before and after the knot it is the constant-slope model exactly."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from synsimplex.lidar import column_model as C
from synsimplex.lidar import detectability as D
from synsimplex.lidar.detectability.curve import _face_window, _rows_at
from synsimplex.lidar.pipeline import DetectorConfig
from synsimplex.lidar.road import RoadProfile, _ground_slant
from synsimplex.lidar.sensors import get_sensor

S = math.tan(D.RoadModel().slope_bound_rad)
CFG = DetectorConfig()
slopes = st.floats(-S, S, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(name=st.sampled_from(["hdl32", "carla-64", "hdl64"]), s0=slopes, s1=slopes, knot=st.floats(1.0, 60.0))
def test_the_ground_hits_are_the_ray_casters(name, s0, s1, knot):
    spec = get_sensor(name)
    geo = C._knot_geometry(spec, CFG.ground_angle_deg, 0.0, CFG.ground_method, s0, s1, knot)
    slant = _ground_slant(spec, RoadProfile((knot,), (s0, s1)))
    rho_cast = slant * np.cos(np.asarray(spec.inclinations))
    assert np.array_equal(geo.ground_valid, np.isfinite(rho_cast))
    v = geo.ground_valid
    np.testing.assert_allclose(geo.rho_ground[v], rho_cast[v], rtol=1e-9, atol=1e-9)
    # the offset: the hit's height above the far segment's line continued back (0 past the knot)
    z_hit = geo.rho_ground[v] * np.tan(np.asarray(spec.inclinations))[v]
    line = -geo.height_m + s1 * geo.rho_ground[v]
    np.testing.assert_allclose(z_hit - line, geo.ground_offset_m[v], atol=1e-9)


@settings(max_examples=20, deadline=None)
@given(name=st.sampled_from(["hdl32", "carla-64"]), s=slopes, knot=st.floats(2.0, 30.0))
def test_equal_slopes_are_the_constant_slope_model(name, s, knot):
    spec = get_sensor(name)
    xs = np.linspace(max(knot, 5.0), 40.0, 12)
    m = _rows_at(spec, xs, 1.8, CFG.min_cluster_size)
    win = _face_window(xs, 1.8)
    conn = np.full(xs.shape, True)
    const = C._window_sup(C._geometry(spec, CFG.ground_angle_deg, 0.0, CFG.ground_method, s), xs, win, m, conn)
    knotted = C._window_sup(C._knot_geometry(spec, CFG.ground_angle_deg, 0.0, CFG.ground_method, s, s, knot),
                            xs, win, m, conn)
    np.testing.assert_allclose(knotted, const, atol=1e-9)
