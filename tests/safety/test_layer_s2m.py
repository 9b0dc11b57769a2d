"""Tests of safety/layer.py, S2M (paper Algorithm 1): the keep-outs sent to the planner, the
recomputation, its fallbacks and Ver, with synthetic inputs (tests/safety/test_layer.py has the rest)."""

from __future__ import annotations

import pytest
from shapely.geometry import Polygon, box

from synsimplex.mission.types import EMERGENCY_BRAKE, Control, Guardrails, Proposal
from synsimplex.safety.layer import SafetyConfig, SafetyConfigError, keep_out_polygon
from tests.safety.helpers import (
    CLOUD,
    FAST_CAP,
    car,
    critical_distance,
    ego_state,
    fake_layer as layer,
    lane_change_plan,
    lanes,
    proposal,
    straight_plan,
)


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
