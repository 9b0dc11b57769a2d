"""Tests of safety/layer.py: every branch of the safety layer with synthetic inputs (S2M in
test_layer_s2m.py, the hypothesis properties in test_layer_properties.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import box

from synsimplex.mission.types import EMERGENCY_BRAKE, Control, Proposal
from synsimplex.safety.layer import SafetyConfig, SafetyConfigError, SafetyLayer, relative_transform
from tests.safety.helpers import (
    CLOUD,
    FAST_CAP,
    FakeDetector,
    SPEC,
    car,
    critical_distance,
    ego_state,
    fake_layer as layer,
    lane_change_plan,
    lanes,
    proposal,
    straight_plan,
)


# --- config -------------------------------------------------------------------------------------


def test_config_defaults_are_perception_simplex():
    c = SafetyConfig()
    assert (c.a_brake_mps2, c.coverage_limit) == (7.0, 0.75)
    assert (c.adjust_scale, c.adjust_offset_m, c.contact_tolerance_m) == (0.95, 0.1, 0.1)
    # the latency chain (issue 10): frame age + detection deadline + control period + dead time
    assert c.latency_terms(SPEC) == pytest.approx({"frame_age_s": 0.1, "detection_deadline_s": 0.02,
                                                    "control_period_s": 0.05, "actuator_dead_time_s": 0.1,
                                                    "extra_latency_s": 0.0})
    assert c.latency_s(SPEC) == pytest.approx(0.27) and c.brake_ramp_s == 0.2
    assert SafetyConfig(latency_includes_frame_age=False).latency_s(SPEC) == pytest.approx(0.17)
    assert c.deadline_s(SPEC) == pytest.approx(0.25)
    assert c.architecture == "ps"


@pytest.mark.parametrize("arch, lanes_, s2m", [("ps", False, False), ("ss-m2s", True, False), ("ss-s2m", False, True), ("ss", True, True)])
def test_for_architecture_flags(arch, lanes_, s2m):
    c = SafetyConfig.for_architecture(arch)
    assert (c.use_lanes, c.use_s2m) == (lanes_, s2m)
    assert c.architecture == arch


def test_for_architecture_unknown_names_it():
    with pytest.raises(SafetyConfigError, match="'ml'"):
        SafetyConfig.for_architecture("ml")
    with pytest.raises(SafetyConfigError, match="bogus"):
        SafetyConfig.for_architecture("ps", bogus=1)


@pytest.mark.parametrize(
    "field, value",
    [("a_brake_mps2", 0.0), ("coverage_limit", 1.5), ("control_latency_s", -0.1), ("frame_deadline_s", math.nan),
     ("use_lanes", 1), ("s2m_lookahead_s", -1.0), ("h_min_m", 0.0), ("adjust_scale", 1.2)],
)
def test_config_validation_names_field(field, value):
    with pytest.raises(SafetyConfigError, match=field):
        SafetyConfig(**{field: value})


def test_speed_cap_from_detectability():
    lay = SafetyLayer(SPEC, SafetyConfig(), detector=FakeDetector(), clock=None)
    s = lay.safe_speed(2.4)
    assert 5.0 < s.v_max_mps < 40.0
    assert s.terms["tau_s"] == pytest.approx(0.27)
    assert s.terms["h_min_m"] == 1.0 and s.terms["brake_ramp_s"] == 0.2
    assert sum(s.terms["latency_terms"].values()) == pytest.approx(s.terms["tau_s"])
    # the cap satisfies its own equation: D_b(v_max) = adjust(d_det) - overhang
    from synsimplex.safety.envelope import braking_distance

    # with the graded road's downhill pull through the brake profile (issue 18)
    g = SafetyConfig().road_model.downhill_decel_loss_mps2()
    assert braking_distance(s.v_max_mps, 7.0, 0.27, 0.2, downhill_mps2=g) == pytest.approx(s.terms["available_m"], rel=1e-9)
    assert s.terms["braking_distance_m"] == pytest.approx(s.terms["available_m"], rel=1e-9)


# --- PS / M2S obstacle responses -------------------------------------------------------------------


def test_unseen_in_lane_obstacle_in_braking_zone_brakes():
    d = critical_distance(15.0) - 1.0
    lay = layer("ps", [car(d)])
    out = lay.step(0.0, CLOUD, ego_state(15.0), proposal())
    assert out.control == EMERGENCY_BRAKE
    assert out.level == "brake" and out.branch == "fallback" and out.interventions == ("brake",)
    assert len(out.critical) == 1 and out.critical[0].zone == 1
    assert out.decision is not None and out.decision.branch == "fallback"
    assert out.proposal_used is None


def test_unseen_obstacle_beyond_braking_zone_passes():
    d = critical_distance(15.0) + 1.0
    out = layer("ps", [car(d)]).step(0.0, CLOUD, ego_state(15.0), proposal())
    assert out.level == "none" and out.branch == "accepted" and out.control == Control(throttle=0.4)
    assert len(out.unseen) == 1 and not out.critical


def test_covered_obstacle_no_intervention():
    """A covered critical obstacle the ML plan steers around: trusted to the ML layer."""
    fp = car(critical_distance(15.0) - 3.0)
    swerve = lane_change_plan(15.0, length=10.0, start=0.0)
    # inside D_b the straight emergency stop from the next tick would hit it: not verifiable, brake
    # (test_fallback_path.py); with Ver blind to the fallback's path (the mutant) it is trusted
    assert layer("ps", [fp]).step(0.0, CLOUD, ego_state(15.0), proposal(detections=(fp,), plan=swerve)).level == "brake"
    out = layer("ps", [fp], ver_checks_fallback_path=False).step(0.0, CLOUD, ego_state(15.0),
                                                                  proposal(detections=(fp,), plan=swerve))
    assert out.level == "none" and out.branch == "accepted"
    assert out.verified_obstacles[0].seen and out.verified_obstacles[0].coverage == pytest.approx(1.0)
    assert not out.unseen and not out.critical


def test_covered_obstacle_in_the_ml_path_is_braked_for_unless_the_ml_brakes():
    """Sound coverage (issue 18.7): covered, but the ML plan runs into it within the stopping horizon
    -> unseen -> brake; an ML layer already braking fully is accepted as is. The rule before issue 18
    (a fixed 1 m tolerance, ``coverage_depth_tolerance_m=1.0``) trusted the ML layer."""
    fp = car(critical_distance(15.0) - 3.0)
    out = layer("ps", [fp]).step(0.0, CLOUD, ego_state(15.0), proposal(detections=(fp,)))
    assert out.level == "brake" and out.critical and out.critical[0].coverage == pytest.approx(1.0)
    ml_brakes = proposal(control=Control(brake=1.0), detections=(fp,))
    out = layer("ps", [fp]).step(0.0, CLOUD, ego_state(15.0), ml_brakes)
    assert out.branch == "accepted" and out.control == ml_brakes.control
    out = layer("ps", [fp], coverage_depth_tolerance_m=1.0).step(0.0, CLOUD, ego_state(15.0), proposal(detections=(fp,)))
    assert out.level == "none" and not out.critical


def test_partially_covered_obstacle_is_unseen():
    fp = car(10.0)
    half = box(10.0, 0.0, 14.5, 0.9)  # covers half of the bearing range
    out = layer("ps", [fp]).step(0.0, CLOUD, ego_state(15.0), proposal(detections=(half,)))
    assert out.level == "brake"
    assert out.verified_obstacles[0].coverage == pytest.approx(0.5, abs=0.02)


def test_ml_already_braking_is_accepted():
    out = layer("ps", [car(10.0)]).step(0.0, CLOUD, ego_state(15.0), proposal(control=EMERGENCY_BRAKE))
    assert out.branch == "accepted" and out.level == "none" and out.control == EMERGENCY_BRAKE


@pytest.mark.parametrize("arch, level", [("ps", "brake"), ("ss-m2s", "throttle_release")])
def test_adjacent_lane_obstacle(arch, level):
    fp = car(12.0, y=3.5)  # parked in the left lane, 12 m ahead
    ml = Control(throttle=0.4, brake=0.0, steer=0.05)
    out = layer(arch, [fp]).step(0.0, CLOUD, ego_state(15.0), proposal(control=ml))
    assert out.level == level and out.branch == "fallback"
    if level == "throttle_release":
        assert out.control == Control(throttle=0.0, brake=0.0, steer=0.05)
        assert out.critical[0].zone == 2
    else:
        assert out.control == EMERGENCY_BRAKE


def test_zone_3_obstacle_ignored_under_m2s_but_not_ps():
    fp = car(8.0, y=8.0)  # beyond the adjacent lane
    assert layer("ss-m2s", [fp]).step(0.0, CLOUD, ego_state(15.0), proposal()).level == "none"
    assert layer("ps", [fp]).step(0.0, CLOUD, ego_state(15.0), proposal()).level == "brake"


def test_m2s_invalid_lanes_fall_back_to_ps():
    fp = car(12.0, y=3.5)
    out = layer("ss-m2s", [fp]).step(0.0, CLOUD, ego_state(15.0), proposal(lane_estimate=lanes(shift=7.0)))
    assert out.level == "brake"
    assert "PS fallback" in out.zones.reason


def test_strongest_response_wins():
    fps = [car(12.0, y=3.5), car(critical_distance(15.0) - 2.0)]
    out = layer("ss-m2s", fps).step(0.0, CLOUD, ego_state(15.0), proposal())
    assert out.level == "brake"
    assert sorted(o.zone for o in out.critical) == [1, 2]


def test_obstacle_behind_front_bumper_is_not_critical():
    fp = box(-4.0, 2.5, 2.0, 4.5)  # beside the ego, ending before the front bumper (2.4 m)
    out = layer("ps", [fp]).step(0.0, CLOUD, ego_state(15.0), proposal())
    assert out.level == "none" and not out.verified_obstacles[0].ahead


def test_without_latch_decision_recomputed_every_tick():
    fp = car(10.0)
    # (the latch is the subject: without the fallback-path check the swerve counts as clear)
    lay = layer("ps", [fp], brake_latch_clear_frames=0, ver_checks_fallback_path=False)
    assert lay.step(0.0, CLOUD, ego_state(15.0), proposal()).level == "brake"
    # the ML layer now sees the obstacle and steers around it: the brake is released at once
    swerve = lane_change_plan(15.0, length=10.0, start=0.0)
    assert lay.step(0.05, None, ego_state(15.0), proposal(detections=(fp,), plan=swerve)).level == "none"
    # with the latch (default): held although the ML layer now covers it (tests/safety/test_latch.py)
    latched = layer("ps", [fp], ver_checks_fallback_path=False)
    assert latched.step(0.0, CLOUD, ego_state(15.0), proposal()).level == "brake"
    assert latched.step(0.05, None, ego_state(15.0), proposal(detections=(fp,), plan=swerve)).level == "brake"


def test_broken_zone_policy_falls_back_to_ps():
    class Broken:
        name = "broken"

        def classify(self, footprints, lanes):
            raise RuntimeError("boom")

    class Short:
        name = "short"

        def classify(self, footprints, lanes):
            from synsimplex.safety.zones import ZoneAssignment

            return ZoneAssignment((), True, "forgot")

    for policy in (Broken(), Short()):
        lay = SafetyLayer(SPEC, SafetyConfig.for_architecture("ss-m2s", speed_cap_mps=FAST_CAP, h_min_m=None),
                          detector=FakeDetector([car(12.0, y=3.5)]), zone_policy=policy, clock=None)
        out = lay.step(0.0, CLOUD, ego_state(15.0), proposal())
        assert out.level == "brake" and "PS fallback" in out.zones.reason


# --- fail-safes -------------------------------------------------------------------------------


def test_proposal_none_brakes():
    out = layer("ps", []).step(0.0, CLOUD, ego_state(15.0), None)
    assert out.control == EMERGENCY_BRAKE and out.fault == "no proposal" and out.branch == "fallback"
    assert out.decision is not None and "no proposal" in out.decision.faults[0]


def test_bad_proposal_type_brakes():
    out = layer("ps", []).step(0.0, CLOUD, ego_state(15.0), "go")
    assert out.control == EMERGENCY_BRAKE and out.fault == "bad proposal"


def test_lidar_deadline_brakes():
    lay = layer("ps", [])
    assert lay.step(0.0, CLOUD, ego_state(15.0), proposal()).level == "none"
    assert lay.step(0.2, None, ego_state(15.0, x=3.0), proposal()).level == "none"  # within 0.25 s
    out = lay.step(0.3, None, ego_state(15.0, x=4.5), proposal())
    assert out.control == EMERGENCY_BRAKE and out.fault == "lidar deadline" and "lidar deadline" in out.reason
    # a new frame restores normal operation
    assert lay.step(0.35, CLOUD, ego_state(15.0, x=5.0), proposal()).level == "none"


def test_no_frame_yet_brakes():
    out = layer("ps", []).step(0.0, None, ego_state(15.0), proposal())
    assert out.control == EMERGENCY_BRAKE and out.fault == "lidar deadline"


def test_detector_error_brakes():
    class Broken:
        def detect(self, cloud):
            raise ValueError("cloud has NaN points")

    lay = SafetyLayer(SPEC, SafetyConfig(speed_cap_mps=FAST_CAP, h_min_m=None), detector=Broken(), clock=None)
    out = lay.step(0.0, CLOUD, ego_state(15.0), proposal())
    assert out.control == EMERGENCY_BRAKE and out.fault == "lidar error" and "NaN" in out.reason


def test_bad_time_and_ego_fail_safe_with_the_reason():
    lay = layer("ps", [])
    assert lay.step(1.0, CLOUD, ego_state(), proposal()).level == "none"
    out = lay.step(0.5, CLOUD, ego_state(), proposal())
    assert out.control == EMERGENCY_BRAKE and out.fault == "bad time" and "must not decrease" in out.reason
    out = lay.step(math.nan, None, ego_state(), proposal())
    assert out.control == EMERGENCY_BRAKE and out.fault == "bad time" and "t_s" in out.reason
    # the bad ticks did not advance the clock: 1.05 is still accepted
    assert lay.step(1.05, None, ego_state(), proposal()).level == "none"
    for bad in (ego_state(speed=math.nan), ego_state(speed=-1.0), ego_state(x=math.inf)):
        out = layer("ps").step(0.0, CLOUD, bad, proposal())
        assert out.control == EMERGENCY_BRAKE and out.fault == "bad ego state" and "EgoState." in out.reason


def test_malformed_detection_is_ignored_not_trusted():
    from synsimplex.mission.types import DetectedObject

    bad = Proposal(control=Control(throttle=0.4), plan=straight_plan(),
                   detections=(DetectedObject(footprint=((math.nan, 0.0), (1.0, 1.0), (2.0, 0.0))),), lanes=lanes())
    out = layer("ps", [car(10.0)]).step(0.0, CLOUD, ego_state(15.0), bad)
    assert out.level == "brake" and "malformed" in out.reason


# --- tracking between frames ---------------------------------------------------------------------


def test_static_obstacle_moved_by_ego_displacement():
    lay = layer("ps", [car(40.0)])
    lay.step(0.0, CLOUD, ego_state(15.0, x=100.0), proposal())
    out = lay.step(0.1, None, ego_state(15.0, x=101.5), proposal())
    assert out.verified_obstacles[0].distance_m == pytest.approx(38.5)
    assert lay.detector.calls == 1


def test_relative_transform_rotation():
    fp = [box(10.0, -1.0, 12.0, 1.0)]
    # the ego turns 90° left in place: the obstacle that was ahead is now to the right
    out = relative_transform(fp, (0.0, 0.0, 0.0), (0.0, 0.0, math.pi / 2))[0]
    minx, miny, maxx, maxy = out.bounds
    assert (minx, maxx) == pytest.approx((-1.0, 1.0))
    assert (miny, maxy) == pytest.approx((-12.0, -10.0))
    # and translation with rotation: ego moved to (10, 10) heading +90°: obstacle at world (11, 0)
    out = relative_transform(fp, (0.0, 0.0, 0.0), (10.0, 10.0, math.pi / 2))[0]
    assert out.centroid.coords[0] == pytest.approx((-10.0, -1.0))


def test_obstacle_becomes_critical_between_frames():
    d = critical_distance(15.0)
    lay = layer("ps", [car(d + 1.0)])
    assert lay.step(0.0, CLOUD, ego_state(15.0, x=0.0), proposal()).level == "none"
    assert lay.step(0.1, None, ego_state(15.0, x=1.5), proposal()).level == "brake"


# --- speed cap ------------------------------------------------------------------------------------


def _threshold(cap: float, dt: float = 0.05, dead: float = 0.1, ramp: float = 0.2, a: float = 7.0) -> float:
    """The governor's threshold recomputed here: cap − g_down·dt − (g_down·dead + g_down²·ramp/(2a)),
    g_down = gravity on the default 6 % downhill."""
    g = 9.80665 * math.sin(math.atan(0.06))
    return cap - g * dt - (g * dead + g * g * ramp / (2.0 * a))


def test_speed_above_cap_is_limited():
    lay = layer("ps", [], speed_cap_mps=10.0)
    out = lay.step(0.0, CLOUD, ego_state(12.0), proposal(control=Control(throttle=0.6), plan=straight_plan(12.0)))
    assert out.speed_capped and "speed_cap" in out.interventions and out.level == "none"
    assert out.control.throttle == 0.0
    hold = 9.80665 * math.sin(math.atan(0.06)) / 7.0  # holds the speed on the steepest downhill
    assert out.control.brake == pytest.approx(hold + 0.25 * (12.0 - _threshold(10.0)))
    assert "speed_cap" in out.reason
    # just above the cap: a brake too (issue 18: not only above cap + 0.5 m/s)
    out = lay.step(0.05, None, ego_state(10.01), proposal(control=Control(throttle=0.6), plan=straight_plan(10.0)))
    assert out.control.throttle == 0.0 and out.control.brake > hold and out.speed_capped
    # below the cap with a plan within it and room for a full tick of this throttle: untouched
    out = lay.step(0.1, None, ego_state(8.0), proposal(control=Control(throttle=0.6), plan=straight_plan(10.0)))
    assert not out.speed_capped and out.control.throttle == 0.6 and not out.interventions


def test_throttle_is_limited_so_that_one_tick_cannot_cross_the_cap():
    """Issue 18.6: the former limiter passed throttle 1.0 at v = cap − 0.01. Now the throttle is at
    most (threshold − v)/(a_max·dt), a_max = 3 m/s² (SafetyConfig.max_accel_mps2), dt = 0.05 s."""
    lay = layer("ps", [], speed_cap_mps=19.083)
    out = lay.step(0.0, CLOUD, ego_state(19.073), proposal(control=Control(throttle=1.0), plan=straight_plan(25.0)))
    assert out.speed_capped and out.control.throttle == 0.0 and out.control.brake > 0.0  # above the threshold
    v = _threshold(19.083) - 0.06
    out = lay.step(0.05, None, ego_state(v), proposal(control=Control(throttle=1.0), plan=straight_plan(25.0)))
    assert out.speed_capped and out.control.brake == 0.0
    assert out.control.throttle == pytest.approx(0.06 / (3.0 * 0.05))
    assert "plan target" in out.reason
    # a vehicle declaring twice the acceleration gets half the throttle
    lay = layer("ps", [], speed_cap_mps=19.083, max_accel_mps2=6.0)
    out = lay.step(0.0, CLOUD, ego_state(v), proposal(control=Control(throttle=1.0), plan=straight_plan(25.0)))
    assert out.control.throttle == pytest.approx(0.06 / (6.0 * 0.05))


def test_on_a_flat_road_model_the_threshold_is_the_cap():
    lay = layer("ps", [], speed_cap_mps=10.0, road_grade_max=0.0)
    out = lay.step(0.0, CLOUD, ego_state(9.97), proposal(control=Control(throttle=1.0), plan=straight_plan(14.0)))
    assert out.control.throttle == pytest.approx(0.03 / 0.15) and out.control.brake == 0.0
    out = lay.step(0.05, None, ego_state(10.0 + 1e-6), proposal(control=Control(throttle=1.0), plan=straight_plan(14.0)))
    assert out.control.throttle == 0.0 and 0.0 < out.control.brake < 1e-3


def test_plan_over_cap_is_reported_accelerating_allowed_when_there_is_room():
    lay = layer("ps", [], speed_cap_mps=10.0)
    out = lay.step(0.0, CLOUD, ego_state(5.0), proposal(control=Control(throttle=0.6), plan=straight_plan(14.0)))
    assert not out.speed_capped and out.control.throttle == 0.6 and "plan target" in out.reason


def test_negative_front_overhang_fails_safe():
    from synsimplex.mission.types import EgoState

    ego = EgoState(x_m=0.0, y_m=0.0, heading_rad=0.0, speed_mps=10.0, front_overhang_m=-0.5, lane_index=1)
    out = layer("ss", [car(15.0)]).step(0.0, CLOUD, ego, proposal(plan=straight_plan(10.0)), lambda g: None)
    assert out.control == EMERGENCY_BRAKE and out.fault == "bad ego state"
    assert "front_overhang_m must be >= 0" in out.reason


def test_polylines_are_the_exterior_rings_without_the_closing_vertex():
    from shapely.geometry import LineString

    from synsimplex.mission.types import as_polyline
    from synsimplex.safety.layer import _polylines, keep_out_polygons

    polys = keep_out_polygons([car(10.0), car(20.0, y=3.5), box(30.0, -0.5, 31.0, 0.5)], 0.2, 5.0)
    assert _polylines(polys) == tuple(as_polyline(np.asarray(p.exterior.coords)[:-1]) for p in polys)
    assert _polylines([]) == ()
    # a degenerate hull (no exterior ring) gives no polyline
    assert _polylines([polys[0], LineString([(0.0, 0.0), (1.0, 0.0)]), polys[1]]) == _polylines([polys[0], polys[1]])
