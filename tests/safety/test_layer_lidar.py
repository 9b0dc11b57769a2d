"""The safety layer on simulated LiDAR sweeps (lidar.raycast + the default LidarDetector)."""

from __future__ import annotations

import pytest

from synsimplex.lidar.pipeline import LidarDetector
from synsimplex.lidar.raycast import ground_box, simulate
from synsimplex.lidar.sensors import get_sensor
from synsimplex.mission.types import EMERGENCY_BRAKE, Control
from synsimplex.safety.layer import SafetyConfig, SafetyLayer
from tests.safety.helpers import ego_state, lane_change_plan, proposal, straight_plan

SPEC = get_sensor("hdl32")


@pytest.fixture(scope="module")
def scene():
    """A parked car 14 m ahead in the ego lane and one in the left lane 12.5 m ahead (both critical at 12 m/s: d <= 14.85 m)."""
    h = SPEC.mount_height_m
    in_lane = ground_box(h, 14.0 + 2.25, 0.0, 4.5, 1.8, 1.5)
    left = ground_box(h, 12.5 + 2.25, 3.5, 4.5, 1.8, 1.5)
    return in_lane, left


def test_default_detector_is_the_noise_aware_pipeline():
    lay = SafetyLayer(SPEC, SafetyConfig(), clock=None)
    assert isinstance(lay.detector, LidarDetector) and lay.detector.config.ground_method == "noise_aware"
    # and v_max_safe is the guarantee of that ground rule (its h_req carries the noise bound)
    assert lay.v_max_safe(2.4).terms["ground_method"] == "noise_aware"


def test_ps_brakes_for_unseen_simulated_car(scene):
    in_lane, _ = scene
    lay = SafetyLayer(SPEC, SafetyConfig(speed_cap_mps=40.0, h_min_m=None), clock=None)
    out = lay.step(0.0, simulate(SPEC, [in_lane]), ego_state(12.0), proposal(plan=straight_plan(12.0)))
    assert len(out.verified_obstacles) == 1
    o = out.verified_obstacles[0]
    assert o.distance_m == pytest.approx(14.0, abs=0.15)
    assert o.height_m == pytest.approx(1.5, abs=0.3)
    assert out.control == EMERGENCY_BRAKE and out.level == "brake"


def test_ps_no_intervention_when_ml_detects_it(scene):
    in_lane, _ = scene
    # (the ML layer sees it and steers around it: sound coverage also needs the ML plan clear of it)
    # (a swerve inside D_b is trusted only with Ver blind to the fallback's straight stop, which
    # brakes for it on its own: tests/safety/test_fallback_path.py)
    ml = proposal(plan=lane_change_plan(12.0, length=10.0, start=0.0), detections=(in_lane.footprint(),))
    strict = SafetyLayer(SPEC, SafetyConfig(speed_cap_mps=40.0, h_min_m=None), clock=None)
    assert strict.step(0.0, simulate(SPEC, [in_lane]), ego_state(12.0), ml).level == "brake"
    lay = SafetyLayer(SPEC, SafetyConfig(speed_cap_mps=40.0, h_min_m=None, ver_checks_fallback_path=False), clock=None)
    out = lay.step(0.0, simulate(SPEC, [in_lane]), ego_state(12.0), ml)
    assert out.level == "none" and out.control == Control(throttle=0.4)
    assert out.verified_obstacles[0].coverage >= 0.75


@pytest.mark.parametrize("arch, level", [("ps", "brake"), ("ss-m2s", "throttle_release")])
def test_adjacent_simulated_car(scene, arch, level):
    _, left = scene
    lay = SafetyLayer(SPEC, SafetyConfig.for_architecture(arch, speed_cap_mps=40.0, h_min_m=None), clock=None)
    out = lay.step(0.0, simulate(SPEC, [left]), ego_state(12.0), proposal(plan=straight_plan(12.0)))
    assert out.level == level


def test_cap_from_default_config_limits_speed(scene):
    lay = SafetyLayer(SPEC, SafetyConfig(), clock=None)
    cap = lay.safe_speed(2.4).v_max_mps
    out = lay.step(0.0, simulate(SPEC, []), ego_state(cap + 3.0), proposal(plan=straight_plan(cap + 3.0)))
    assert out.speed_capped and out.control.throttle == 0.0 and out.control.brake > 0.0
    assert out.speed_cap_mps == pytest.approx(cap)
