"""Tests of safety/coverage.py: central-projection coverage of verified obstacles by ML detections."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from shapely import affinity
from shapely.geometry import Point, Polygon, box

from synsimplex.safety.coverage import clip_front, coverage, is_seen, projected_interval


def test_identical_detection_full_coverage():
    s = box(10.0, -1.0, 14.0, 1.0)
    assert coverage(s, [s]) == pytest.approx(1.0)
    assert is_seen(s, [s])


def test_no_detection_zero():
    assert coverage(box(10.0, -1.0, 14.0, 1.0), []) == 0.0


def test_half_covered():
    s = box(10.0, -1.0, 14.0, 1.0)  # closest point (10, 0); projects to t in [-1, 1]
    half = box(10.0, 0.0, 14.0, 1.0)  # t in [0, 1] on the line x = 10
    assert coverage(s, [half]) == pytest.approx(0.5)
    assert not is_seen(s, [half])


def test_union_not_sum():
    s = box(10.0, -1.0, 14.0, 1.0)
    a = box(10.0, -1.0, 14.0, 0.5)
    b = box(10.0, -0.5, 14.0, 1.0)  # overlaps a: union covers everything once
    assert coverage(s, [a, b]) == pytest.approx(1.0)
    assert coverage(s, [a, a]) == pytest.approx(0.75)


def test_vertical_line_of_sight():
    # obstacle straight to the left: line of sight along +y, no slope issue
    s = box(-1.0, 10.0, 1.0, 14.0)
    assert coverage(s, [s]) == pytest.approx(1.0)
    assert coverage(s, [box(0.0, 10.0, 1.0, 14.0)]) == pytest.approx(0.5)


def test_detection_behind_sensor_and_straddling():
    s = box(10.0, -1.0, 14.0, 1.0)
    behind = box(-14.0, -1.0, -10.0, 1.0)
    assert coverage(s, [behind]) == 0.0
    # a detection from behind the sensor to the right side, straddling the perpendicular plane
    # through the sensor: its front part projects to t <= 0 only (right half of S, and beyond)
    straddle = Polygon([(-5.0, -0.2), (12.0, -0.2), (12.0, -30.0), (-5.0, -30.0)])
    # S projects to t in [-1, 1] on x = 10; the clipped detection to t <= 10*(-0.2)/12
    assert coverage(s, [straddle]) == pytest.approx((1.0 - 2.0 / 12.0) / 2.0)
    # a detection around the sensor covers everything in front
    around = box(-50.0, -50.0, 50.0, 50.0)
    assert coverage(s, [around]) == pytest.approx(1.0)


def test_clip_front():
    ring = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    out = clip_front(ring, np.array([1.0, 0.0]), 0.0)
    assert out[:, 0].min() == pytest.approx(0.0)
    assert len(out) == 4
    assert len(clip_front(ring, np.array([1.0, 0.0]), 2.0)) == 0


def test_sensor_inside_obstacle_is_unseen():
    assert coverage(box(-1.0, -1.0, 1.0, 1.0), [box(-1.0, -1.0, 1.0, 1.0)]) == 0.0


def test_depth_tolerance_option():
    s = box(10.0, -1.0, 14.0, 1.0)
    far_same_bearing = box(40.0, -4.0, 44.0, 4.0)
    assert coverage(s, [far_same_bearing]) == pytest.approx(1.0)  # PS: bearing only
    assert coverage(s, [far_same_bearing], depth_tolerance_m=2.0) == 0.0


def test_vertex_list_inputs_and_errors():
    s = [(10.0, -1.0), (14.0, -1.0), (14.0, 1.0), (10.0, 1.0)]
    assert coverage(s, [s]) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="detections\\[0\\]"):
        coverage(s, [[(1.0, math.inf), (2.0, 0.0)]])
    with pytest.raises(ValueError, match="limit"):
        is_seen(s, [s], limit=1.5)


def test_projected_interval_none_when_behind():
    assert projected_interval(box(-3, -1, -2, 1), np.array([1.0, 0.0]), 5.0) is None


# --- properties -------------------------------------------------------------------------------

coord = st.floats(-60.0, 60.0, allow_nan=False)
size = st.floats(0.3, 6.0)
angle = st.floats(0.0, 2 * math.pi)


@st.composite
def rect(draw):
    cx, cy = draw(coord), draw(coord)
    w, h = draw(size), draw(size)
    r = box(cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2)
    return affinity.rotate(r, draw(angle), origin="centroid", use_radians=True)


def valid_obstacle(p: Polygon) -> bool:
    """A verified obstacle is a cluster away from the sensor (min range 0.5 m)."""
    return p.distance(Point(0.0, 0.0)) > 0.5


@settings(max_examples=200, deadline=None)
@given(s=rect(), dets=st.lists(rect(), max_size=5))
def test_coverage_in_unit_interval(s, dets):
    assume(valid_obstacle(s))
    c = coverage(s, dets)
    assert 0.0 <= c <= 1.0


@settings(max_examples=150, deadline=None)
@given(s=rect())
def test_self_coverage_is_one(s):
    assume(valid_obstacle(s))
    assert coverage(s, [s]) == pytest.approx(1.0)


@settings(max_examples=150, deadline=None)
@given(s=rect(), dets=st.lists(rect(), max_size=4), extra=rect())
def test_monotone_in_detections(s, dets, extra):
    assume(valid_obstacle(s))
    assert coverage(s, dets + [extra]) >= coverage(s, dets) - 1e-12


@settings(max_examples=150, deadline=None)
@given(s=rect(), dets=st.lists(rect(), max_size=4), theta=angle)
def test_rotation_invariance(s, dets, theta):
    assume(valid_obstacle(s))
    rot = lambda g: affinity.rotate(g, theta, origin=(0.0, 0.0), use_radians=True)  # noqa: E731
    assert coverage(rot(s), [rot(d) for d in dets]) == pytest.approx(coverage(s, dets), abs=1e-6)


@settings(max_examples=150, deadline=None)
@given(s=rect(), theta=st.floats(math.radians(40), math.radians(320)))
def test_far_away_detection_gives_zero(s, theta):
    """A detection placed at a bearing far from S (rotated by >= 40° about the sensor, and S
    subtending less than that) does not cover S at all."""
    assume(valid_obstacle(s))
    # S's bearing half-width must be small enough for a 40° rotation to clear it
    d = s.distance(Point(0.0, 0.0))
    assume(d > 4.0 * max(s.bounds[2] - s.bounds[0], s.bounds[3] - s.bounds[1]))
    moved = affinity.rotate(s, theta, origin=(0.0, 0.0), use_radians=True)
    assert coverage(s, [moved]) == 0.0
