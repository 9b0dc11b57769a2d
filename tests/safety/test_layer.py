"""Tests of safety/layer.py: every branch of the safety layer with synthetic inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon, box

from synsimplex.lidar.sensors import get_sensor
from synsimplex.mission.types import EMERGENCY_BRAKE, Control, Guardrails, Proposal
from synsimplex.safety.layer import (
    SafetyConfig,
    SafetyConfigError,
    SafetyLayer,
    keep_out_polygon,
    relative_transform,
)
from tests.safety.helpers import (
    CLOUD,
    FakeDetector,
    car,
    critical_distance,
    ego_state,
    lane_change_plan,
    lanes,
    proposal,
    straight_plan,
)

SPEC = get_sensor("apollo-32")  # 10 Hz: tau = 0.1 + 0.02 + 0.05 + 0.1 s, brake ramp 0.2 s
FAST_CAP = 40.0  # a speed cap far above the test speeds, with h_min_m=None (the cap has its own tests)


def layer(arch: str = "ps", footprints=(), **overrides) -> SafetyLayer:
    overrides.setdefault("speed_cap_mps", FAST_CAP)
    # a user cap can only lower v_max_safe: these tests use the user cap alone
    overrides.setdefault("h_min_m", None)
    return SafetyLayer(SPEC, SafetyConfig.for_architecture(arch, **overrides), detector=FakeDetector(list(footprints)), clock=None)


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


# --- S2M --------------------------------------------------------------------------------------------


def in_lane_obstacle_s2m():
    # 15 m/s, 2 s look-ahead: in band up to ~53 m; critical below ~22 m
    return car(35.0)


def test_s2m_triggers_before_critical_and_accepts_clear_plan():
    lay = layer("ss-s2m", [in_lane_obstacle_s2m()])
    calls = []
    out = lay.step(0.0, CLOUD, ego_state(15.0), proposal(plan=lane_change_plan(15.0, length=25.0)),
                   recompute=lambda g: calls.append(g))
    assert not out.critical and out.unseen[0].in_band
    assert out.branch == "accepted" and out.level == "none" and not calls
    assert isinstance(out.guardrails, Guardrails) and len(out.guardrails.keep_out) == 1


def test_s2m_recompute_changes_lane_no_brake():
    fp = car(critical_distance(12.0) - 2.0)  # critical at 12 m/s
    lay = layer("ss-s2m", [fp])
    sent = []

    def recompute(g: Guardrails):
        sent.append(g)
        return Proposal(control=Control(throttle=0.2, steer=0.1), plan=lane_change_plan(12.0), lanes=lanes())

    # critical (inside D_b): the lane change's straight emergency stop from the next tick would hit
    # the car, so Ver refuses it and the layer brakes (test_fallback_path.py) ...
    refused = layer("ss-s2m", [fp]).step(0.0, CLOUD, ego_state(12.0), proposal(plan=straight_plan(12.0)), recompute)
    assert refused.critical and refused.branch == "fallback" and refused.level == "brake"
    # ... Algorithm 1 itself, with Ver blind to the fallback's path (the mutant): recomputed, applied
    sent.clear()
    lay = layer("ss-s2m", [fp], ver_checks_fallback_path=False)
    out = lay.step(0.0, CLOUD, ego_state(12.0), proposal(plan=straight_plan(12.0)), recompute)
    assert out.critical, "the obstacle must be critical for this test"
    assert out.branch == "recomputed" and out.level == "none"
    assert out.control == Control(throttle=0.2, steer=0.1)
    assert out.proposal_used.plan.target_lane == 0
    assert sent and sent[0] is out.guardrails and sent[0].speed_cap_mps == FAST_CAP
    # the keep-out covers the footprint plus margin and the occluded shadow
    assert Polygon(sent[0].keep_out[0]).contains(fp.buffer(0.1))


@pytest.mark.parametrize("recompute", [None, lambda g: None, lambda g: 1 / 0])
def test_s2m_no_recomputation_falls_back_to_brake(recompute):
    fp = car(critical_distance(12.0) - 2.0)
    out = layer("ss-s2m", [fp]).step(0.0, CLOUD, ego_state(12.0), proposal(plan=straight_plan(12.0)), recompute)
    assert out.branch == "fallback" and out.control == EMERGENCY_BRAKE and out.level == "brake"


def test_s2m_recomputed_plan_still_colliding_falls_back():
    fp = car(critical_distance(12.0) - 2.0)
    still = lambda g: Proposal(control=Control(throttle=0.1), plan=straight_plan(8.0))  # noqa: E731
    out = layer("ss-s2m", [fp]).step(0.0, CLOUD, ego_state(12.0), proposal(plan=straight_plan(12.0)), still)
    assert out.branch == "fallback" and out.control == EMERGENCY_BRAKE
    assert out.decision.recomputed is not None
    assert not out.decision.verdicts[-1].ok


def test_s2m_recompute_into_blocked_lane_falls_back():
    fps = [car(critical_distance(12.0) - 2.0), car(12.0, y=3.5)]
    lc = lambda g: Proposal(control=Control(throttle=0.2), plan=lane_change_plan(12.0))  # noqa: E731
    out = layer("ss-s2m", fps).step(0.0, CLOUD, ego_state(12.0), proposal(plan=straight_plan(12.0)), lc)
    assert out.branch == "fallback" and out.control == EMERGENCY_BRAKE


def test_s2m_speed_cap_in_ver():
    fp = car(30.0)
    faster = lambda g: Proposal(control=Control(throttle=0.2), plan=lane_change_plan(25.0))  # noqa: E731
    out = layer("ss-s2m", [fp], speed_cap_mps=14.0).step(0.0, CLOUD, ego_state(12.0), proposal(plan=straight_plan(12.0)), faster)
    assert out.branch == "fallback"
    assert "speed cap" in out.decision.verdicts[-1].violated[0].description


def test_ss_zone_3_not_a_keep_out_and_zone_2_only_if_entered():
    far_side = car(20.0, y=8.0)  # zone 3
    left = car(20.0, y=3.5)  # zone 2, not critical at 12 m/s (critical within 18.1 m)
    lay = layer("ss", [far_side, left])
    out = lay.step(0.0, CLOUD, ego_state(12.0), proposal(plan=straight_plan(12.0)))
    assert out.branch == "accepted" and out.level == "none"  # straight plan does not enter the left lane
    assert len(out.guardrails.keep_out) == 1  # only the zone-2 obstacle
    entering = proposal(plan=lane_change_plan(12.0))
    out = lay.step(0.05, None, ego_state(12.0), entering, recompute=lambda g: None)
    # default fallback "response": the zone-2 car is not critical yet and the ML path keeps clear
    # of it over the stopping horizon: a_safe = throttle release on that path (verified)
    assert out.branch == "fallback" and out.control == Control(throttle=0.0, brake=entering.control.brake,
                                                               steer=entering.control.steer)
    strict = layer("ss", [far_side, left], s2m_fallback="brake")
    out = strict.step(0.0, CLOUD, ego_state(12.0), entering, recompute=lambda g: None)
    assert out.branch == "fallback" and out.control == EMERGENCY_BRAKE


@pytest.mark.parametrize("arch", ["ss-m2s", "ss"])
def test_m2s_zone_2_obstacle_in_the_ml_path_is_zone_1(arch):
    """M2S zones assume the ego keeps its lane: a critical adjacent-lane obstacle that the ML
    plan steers into must get the zone-1 response (brake), not a throttle release."""
    left = car(critical_distance(12.0) - 2.0, y=3.5)  # zone 2 (left lane), critical
    straight = layer(arch, [left]).step(0.0, CLOUD, ego_state(12.0), proposal(plan=straight_plan(12.0)), lambda g: None)
    # M2S alone: throttle release; with S2M too, Ver accepts a plan that keeps clear of the car
    assert straight.level == ("throttle_release" if arch == "ss-m2s" else "none") and straight.control.brake == 0.0
    entering = layer(arch, [left]).step(0.0, CLOUD, ego_state(12.0), proposal(plan=lane_change_plan(12.0)), lambda g: None)
    assert entering.level == "brake" and entering.control == EMERGENCY_BRAKE
    assert [o.zone for o in entering.critical] == [1]


def test_ss_zone_1_critical_brakes_when_recompute_fails():
    fp = car(critical_distance(12.0) - 2.0)
    out = layer("ss", [fp]).step(0.0, CLOUD, ego_state(12.0), proposal(plan=straight_plan(12.0)), lambda g: None)
    assert out.level == "brake" and out.control == EMERGENCY_BRAKE


def test_keep_out_polygon_shadow():
    fp = box(20.0, -1.0, 20.1, 1.0)  # the visible rear face only
    ko = keep_out_polygon(fp, 0.0, 5.0)
    assert ko.bounds[2] == pytest.approx(25.1, abs=0.1)
    assert ko.contains(box(20.5, -0.8, 24.5, 0.8))


# --- properties ---------------------------------------------------------------------------------------

def obstacle_boxes(x_max: float = 80.0):
    return st.builds(
        lambda x, y, length, width: box(x, y - width / 2, x + length, y + width / 2),
        st.floats(2.5, x_max), st.floats(-1.6, 1.6), st.floats(0.3, 6.0), st.floats(0.3, 2.5),
    )


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    arch=st.sampled_from(["ps", "ss-m2s"]),
    v=st.floats(0.5, 30.0),
    fp=obstacle_boxes(),
    throttle=st.floats(0.0, 1.0),
    steer=st.floats(-1.0, 1.0),
)
def test_unseen_in_lane_critical_obstacle_always_brakes(arch, v, fp, throttle, steer):
    """PS and M2S: an unseen obstacle in the ego lane within the braking zone => full brake."""
    from synsimplex.safety.envelope import is_critical

    lay = layer(arch, [fp])
    ml = proposal(control=Control(throttle=throttle, steer=steer), plan=straight_plan(v))
    out = lay.step(0.0, CLOUD, ego_state(v), ml)
    o = out.verified_obstacles[0]
    event(f"critical={o.critical}")
    if o.ahead and is_critical(o.distance_m, v, 7.0, 0.11, 2.4):
        assert o.critical and o.zone == 1  # in-lane obstacles are zone 1 under both policies
        assert out.control.brake == 1.0 and out.control.throttle == 0.0


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    arch=st.sampled_from(["ss-s2m", "ss"]),
    v=st.floats(0.5, 30.0),
    fps=st.lists(obstacle_boxes(40.0), min_size=1, max_size=2),
    ml_change=st.booleans(),
    rc=st.sampled_from(["none", "straight", "left", "right"]),
    fallback=st.sampled_from(["brake", "response"]),
)
def test_s2m_never_drives_into_a_critical_obstacle(arch, v, fps, ml_change, rc, fallback):
    """S2M (Theorem 1 instance): unless the layer brakes fully, the applied plan passes Ver and
    its swept footprint over the stopping horizon keeps the contact tolerance from every unseen
    zone-1/2 obstacle — over the horizon plus the look-ahead band with the "brake" fallback, over
    the stopping horizon itself (PS's criterion) with the "response" fallback."""
    from synsimplex.safety.envelope import ego_poses_along_path, stopping_horizon_m, swept_footprint_parts, verify_plan

    plans = {"straight": straight_plan(v), "left": lane_change_plan(v), "right": lane_change_plan(v, dy=-3.5, lane=2)}
    lay = layer(arch, fps, s2m_fallback=fallback)
    ml = proposal(plan=plans["left"] if ml_change else plans["straight"])
    recompute = (lambda g: None) if rc == "none" else (lambda g: Proposal(control=Control(throttle=0.1), plan=plans[rc]))
    out = lay.step(0.0, CLOUD, ego_state(v), ml, recompute)
    event(f"branch={out.branch} level={out.level} guardrails={out.guardrails is not None}")
    if out.control.brake == 1.0:
        return
    if out.guardrails is None:  # S2M not triggered: nothing unseen in the band
        assert not any(o.in_band and o.zone == 1 for o in out.verified_obstacles)
        return
    plan = (out.proposal_used or ml).plan  # a "response" fallback applies the ML's own plan
    ego = ego_state(v)
    keep_outs = [Polygon(k) for k in out.guardrails.keep_out]
    lookahead = 2.0 * v if fallback == "brake" or out.branch != "fallback" else 0.0
    assert verify_plan(plan, ego, keep_outs, FAST_CAP, 7.0, 0.11, lookahead_m=lookahead).ok
    horizon = stopping_horizon_m(max(v, plan.target_speed_mps), 7.0, 0.11, 2.4, lookahead)
    swept = swept_footprint_parts(ego_poses_along_path(np.asarray(plan.path), horizon, 0.5), 4.8, 2.0, 2.4)
    for o in out.verified_obstacles:
        if o.zone in (1, 2):
            assert not any(p.distance(o.footprint) <= 0.1 for p in swept)


def test_s2m_fallback_in_band_before_critical():
    fp = in_lane_obstacle_s2m()  # in the look-ahead band, not critical
    ml = proposal(control=Control(throttle=0.3), plan=straight_plan(15.0))
    brake = layer("ss-s2m", [fp], s2m_fallback="brake").step(0.0, CLOUD, ego_state(15.0), ml, lambda g: None)
    assert not brake.critical and brake.branch == "fallback" and brake.control == EMERGENCY_BRAKE
    resp = layer("ss-s2m", [fp], s2m_fallback="response").step(0.0, CLOUD, ego_state(15.0), ml, lambda g: None)
    # "response": nothing is critical yet; a_safe must itself pass Ver's criterion, so it is a
    # throttle release on the ML path (never the ML control that just failed Ver) — a real override
    assert resp.branch == "fallback" and resp.level == "throttle_release" and resp.control == Control(throttle=0.0)
    assert resp.override and resp.decision.action.plan.path == ml.plan.path
    # ... and once critical it brakes like PS
    crit = layer("ss-s2m", [car(critical_distance(15.0) - 1.0)], s2m_fallback="response")
    assert crit.step(0.0, CLOUD, ego_state(15.0), ml, lambda g: None).control == EMERGENCY_BRAKE


def test_s2m_fallback_response_under_ss_brakes_when_the_ml_plan_enters_a_critical_zone_2_car():
    left = car(12.0, y=3.5)  # zone 2, critical at 15 m/s
    entering = proposal(control=Control(throttle=0.3, steer=0.2), plan=lane_change_plan(15.0))
    out = layer("ss", [left], s2m_fallback="response").step(0.0, CLOUD, ego_state(15.0), entering, lambda g: None)
    # a throttle release would let the ego steer into the car: only the brake is in S(x)
    assert out.branch == "fallback" and out.level == "brake" and out.control == EMERGENCY_BRAKE
    keeping = proposal(control=Control(throttle=0.3, steer=0.0), plan=straight_plan(15.0))
    out = layer("ss-m2s", [left]).step(0.0, CLOUD, ego_state(15.0), keeping, lambda g: None)
    assert out.level == "throttle_release" and out.control == Control(throttle=0.0, brake=0.0, steer=0.0)
    with pytest.raises(SafetyConfigError, match="s2m_fallback"):
        SafetyConfig(s2m_fallback="coast")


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


def _step_record(out):
    """What a tick decided, as comparable values (the obstacles by their fields)."""
    d = out.decision
    verdicts = () if d is None else tuple((v.subject, v.ok, v.violated, v.error) for v in d.verdicts)
    obstacles = tuple((o.footprint.wkb, o.distance_m, o.zone, o.critical, o.in_band) for o in out.verified_obstacles)
    return (out.control, out.level, out.branch, out.reason, out.guardrails, verdicts,
            None if d is None else d.faults, obstacles, out.zones)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    arch=st.sampled_from(["ss-s2m", "ss"]),
    v=st.floats(0.5, 30.0),
    fps=st.lists(obstacle_boxes(40.0), min_size=1, max_size=3),
    side=st.lists(st.tuples(st.floats(5.0, 40.0), st.sampled_from([-3.5, 3.5])), max_size=2),
    ml=st.sampled_from(["straight", "left", "right", "far start"]),
    rc=st.sampled_from(["none", "straight", "left", "right", "fast"]),
    fallback=st.sampled_from(["brake", "response"]),
    cap=st.sampled_from([FAST_CAP, 14.0]),
)
def test_validated_ver_path_decides_as_public_verify_plan(arch, v, fps, side, ml, rc, fallback, cap):
    """The layer's Ver calls on validated numbers (the plan's sweep and each keep-out's verdict
    shared within a tick) give the same ticks as calling the public verify_plan every time."""
    from synsimplex.mission.types import Plan

    plans = {
        "straight": straight_plan(v), "left": lane_change_plan(v), "right": lane_change_plan(v, dy=-3.5, lane=2),
        "fast": straight_plan(25.0), "far start": Plan(v, 1, ((1.0, 0.0), (50.0, 0.0))),
    }
    footprints = list(fps) + [car(x, y=y) for x, y in side]
    recompute = (lambda g: None) if rc == "none" else (lambda g: Proposal(control=Control(throttle=0.1), plan=plans[rc]))
    records = []
    for fast in (True, False):
        lay = layer(arch, footprints, s2m_fallback=fallback, speed_cap_mps=cap)
        if not fast:
            lay._ver_fast = lambda *a, **k: None  # every Ver call through verify_plan
        ticks = [lay.step(0.0, CLOUD, ego_state(v), proposal(plan=plans[ml]), recompute)]
        ticks.append(lay.step(0.05, None, ego_state(v, x=v * 0.05), proposal(plan=plans[ml]), recompute))
        records.append([_step_record(t) for t in ticks])
        event(f"branch={ticks[0].branch} level={ticks[0].level}")
    assert records[0] == records[1]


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
