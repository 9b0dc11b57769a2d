"""Depth-aware coverage (issue 10): an ML detection covers a verified obstacle only if it places
something at least as close (near range <= verified near range + coverage_depth_tolerance_m).
The decoy case: the ML layer sees a truck at 40 m and misses a pedestrian at 10 m on the same
bearing -> the layer brakes; the mutant (tolerance None, bearing-only coverage) does not."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import box

from synsimplex.lidar.sensors import get_sensor
from synsimplex.mission.types import EMERGENCY_BRAKE
from synsimplex.safety.coverage import coverage
from synsimplex.safety.layer import SafetyConfig, SafetyLayer
from tests.safety.helpers import CLOUD, FakeDetector, ego_state, proposal

SPEC = get_sensor("apollo-32")
PEDESTRIAN = box(10.0, -0.3, 10.6, 0.3)  # 0.6 m wide, 10 m ahead
TRUCK = box(40.0, -1.3, 52.0, 1.3)  # same bearing, 40 m ahead: its projection covers the pedestrian's


def layer(tol):
    return SafetyLayer(SPEC, SafetyConfig(speed_cap_mps=40.0, h_min_m=None, coverage_depth_tolerance_m=tol),
                       detector=FakeDetector([PEDESTRIAN]), clock=None)


def test_decoy_truck_does_not_cover_the_missed_pedestrian():
    assert coverage(PEDESTRIAN, [TRUCK]) == 1.0  # bearing only: fully "covered"
    out = layer(1.0).step(0.0, CLOUD, ego_state(10.0), proposal(detections=(TRUCK,)))
    assert out.control == EMERGENCY_BRAKE and out.level == "brake"
    assert out.critical[0].coverage == 0.0


def test_decoy_mutant_bearing_only_coverage_does_not_brake():
    out = layer(None).step(0.0, CLOUD, ego_state(10.0), proposal(detections=(TRUCK,)))
    assert out.level == "none" and not out.critical  # the soundness hole of issue 10


def test_tolerance_edge():
    # a detection whose near edge is at 10 + tol covers; 1 cm farther does not
    d = PEDESTRIAN.distance(box(0, 0, 0, 0).centroid)
    at = box(d + 1.0, -0.5, d + 3.0, 0.5)
    beyond = box(d + 1.01, -0.5, d + 3.0, 0.5)
    assert coverage(PEDESTRIAN, [at], depth_tolerance_m=1.0) == 1.0
    assert coverage(PEDESTRIAN, [beyond], depth_tolerance_m=1.0) == 0.0


def test_nearer_ml_detection_still_covers():
    """The ML layer placing something nearer than the verified obstacle (it would brake for it)
    covers it: the gate is one-sided."""
    near = box(5.0, -1.0, 7.0, 1.0)
    assert coverage(PEDESTRIAN, [near], depth_tolerance_m=1.0) == 1.0


@settings(max_examples=100, deadline=None)
@given(x=st.floats(3.0, 60.0), y=st.floats(-5.0, 5.0), gap=st.floats(0.0, 60.0), tol=st.floats(0.0, 3.0))
def test_depth_gate_is_monotone_and_never_adds_coverage(x, y, gap, tol):
    s = box(x, y - 0.4, x + 0.8, y + 0.4)
    det = box(x + gap, y - 1.5, x + gap + 5.0, y + 1.5)
    gated = coverage(s, [det], depth_tolerance_m=tol)
    assert gated <= coverage(s, [det]) + 1e-12
    origin = box(0, 0, 0, 0).centroid
    if det.distance(origin) > s.distance(origin) + tol + 2e-9:  # placed farther than S + tol
        assert gated == 0.0
    elif det.distance(origin) <= s.distance(origin) + tol:
        assert gated == coverage(s, [det])


def test_default_tolerance_is_one_metre():
    assert SafetyConfig().coverage_depth_tolerance_m == pytest.approx(1.0)
