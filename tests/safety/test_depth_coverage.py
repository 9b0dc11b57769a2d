"""Depth-aware coverage (issue 10) and sound coverage (issue 18.7): an ML detection covers a verified
obstacle only if it places something at least as close (near range <= verified near range + the
tolerance: a fixed number, or by default the distance error the braking decision absorbs), and a
covered obstacle is still checked against the ML plan.
The decoy case: the ML layer sees a truck at 40 m and misses a pedestrian at 10 m on the same
bearing -> the layer brakes; the mutant (tolerance None, bearing-only coverage) does not."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import box

from synsimplex.lidar.sensors import get_sensor
from synsimplex.mission.types import EMERGENCY_BRAKE
from shapely.affinity import translate

from synsimplex.safety.config import SafetyConfigError
from synsimplex.safety.coverage import COVERAGE_BUDGET, budget_depth_tolerance_m, coverage
from synsimplex.safety.envelope import braking_distance, is_critical
from synsimplex.safety.layer import SafetyConfig, SafetyLayer
from tests.safety.helpers import (
    CLOUD,
    FakeDetector,
    car,
    ego_state,
    lane_change_plan,
    proposal,
    straight_plan,
)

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


def test_default_tolerance_is_the_braking_budget_and_bad_values_are_refused():
    assert SafetyConfig().coverage_depth_tolerance_m == COVERAGE_BUDGET == "budget"
    for bad in ("1m", "", -0.5):
        with pytest.raises(SafetyConfigError, match="coverage_depth_tolerance_m"):
            SafetyConfig(coverage_depth_tolerance_m=bad)


# --- sound coverage (issue 18.7) --------------------------------------------------------------------

TAU, A, RAMP, OH = 0.27, 7.0, 0.2, 2.4  # the layer's defaults at 10 Hz, the helpers' ego


@settings(max_examples=100, deadline=None)
@given(v=st.floats(0.0, 30.0), scale=st.floats(0.8, 1.0), offset=st.floats(0.0, 0.5))
def test_budget_tolerance_is_the_distance_error_the_braking_decision_absorbs(v, scale, offset):
    """The claim behind the budget: an obstacle whose true near face is at the last distance a
    brake still stops for (D_b(v) + overhang) is braked for even when the decision is made on a
    distance ``tol`` farther — and not when it is 1 cm more than that (unless the margin is 0)."""
    tol = budget_depth_tolerance_m(v, A, TAU, OH, scale, offset, RAMP)
    d_true = braking_distance(v, A, TAU, RAMP) + OH
    assert tol >= 0.0
    assert is_critical(d_true + tol - 1e-9, v, A, TAU, OH, scale=scale, offset_m=offset, ramp_s=RAMP)
    assert not is_critical(d_true + tol + 0.01, v, A, TAU, OH, scale=scale, offset_m=offset, ramp_s=RAMP)


def test_budget_tolerance_is_zero_without_an_adjust_margin():
    assert budget_depth_tolerance_m(25.0, A, TAU, OH, 1.0, 0.0, RAMP) == 0.0
    # PS's adjust at 15 m/s: (D_b + oh)(1/0.95 − 1) + 0.1/0.95 ≈ 1.2 m; at standstill ≈ 0.23 m
    need = braking_distance(15.0, A, TAU, RAMP) + OH
    assert budget_depth_tolerance_m(15.0, A, TAU, OH, 0.95, 0.1, RAMP) == pytest.approx(need / 0.95 - need + 0.1 / 0.95)
    assert budget_depth_tolerance_m(0.0, A, TAU, OH, 0.95, 0.1, RAMP) == pytest.approx(OH / 0.95 - OH + 0.1 / 0.95)


def exact_layer(tol, obstacle, **kw):
    cfg = SafetyConfig(speed_cap_mps=40.0, h_min_m=None, coverage_depth_tolerance_m=tol, adjust_scale=1.0,
                       adjust_offset_m=0.0, **kw)
    return SafetyLayer(SPEC, cfg, detector=FakeDetector([obstacle]), clock=None)


def test_a_decoy_just_behind_a_missed_obstacle_no_longer_covers_it():
    """Issue 18.7 at the layer: a car in lane inside the braking zone at 15 m/s, the ML's only
    detection the same footprint pushed 0.5 m back. The old 1 m tolerance lets it cover (no brake);
    the budget (0 m with adjust = identity) does not."""
    target = car(braking_distance(15.0, A, TAU, RAMP) + OH - 1.0)
    decoy = translate(target, xoff=0.5)
    old = exact_layer(1.0, target).step(0.0, CLOUD, ego_state(15.0), proposal(detections=(decoy,)))
    assert old.level == "none" and not old.critical
    new = exact_layer(COVERAGE_BUDGET, target).step(0.0, CLOUD, ego_state(15.0), proposal(detections=(decoy,)))
    assert new.level == "brake" and new.critical and new.critical[0].coverage == 0.0


def test_a_covered_obstacle_is_still_checked_against_the_ml_plan():
    """Gap 0: the ML detection is the obstacle itself (coverage 1 under any tolerance), but the ML
    plan drives straight into it within the stopping horizon: still braked for (sound rule); the
    old rule trusts the ML. Swerving around it, the ML plan is verified clear: no intervention."""
    target = car(braking_distance(15.0, A, TAU, RAMP) + OH - 1.0)
    ml_straight = proposal(detections=(target,), plan=straight_plan(15.0))
    new = exact_layer(COVERAGE_BUDGET, target).step(0.0, CLOUD, ego_state(15.0), ml_straight)
    assert new.level == "brake" and new.critical[0].coverage == 1.0 and not new.critical[0].seen
    assert "treated as unseen" in new.reason
    old = exact_layer(1.0, target).step(0.0, CLOUD, ego_state(15.0), ml_straight)
    assert old.level == "none"
    ml_swerve = proposal(detections=(target,), plan=lane_change_plan(15.0, length=10.0, start=0.0))
    # swerving around it inside D_b: the straight emergency stop from the next tick would hit it,
    # so the swerve is not verifiable and the layer brakes (test_fallback_path.py) ...
    out = exact_layer(COVERAGE_BUDGET, target).step(0.0, CLOUD, ego_state(15.0), ml_swerve)
    assert out.level == "brake" and out.critical
    # ... and with Ver blind to the fallback's path (the mutant), the swerve is trusted
    out = exact_layer(COVERAGE_BUDGET, target, ver_checks_fallback_path=False).step(0.0, CLOUD, ego_state(15.0), ml_swerve)
    assert out.level == "none" and out.verified_obstacles[0].seen and not out.critical


def test_a_covered_obstacle_out_of_the_braking_zone_needs_no_intervention():
    far = car(braking_distance(15.0, A, TAU, RAMP) + OH + 10.0)
    out = exact_layer(COVERAGE_BUDGET, far).step(0.0, CLOUD, ego_state(15.0),
                                                 proposal(detections=(far,), plan=straight_plan(15.0)))
    assert out.level == "none" and out.verified_obstacles[0].seen


# --- issue 18.7's reproduction in closed loop ---------------------------------------------------------

#: `synsimplex run --scenario exp1_in_lane --arch ss --seed 0 ... --set fault.decoy_gap_m=G` of issue 18.7:
#: an exact-budget boundary draw (adjust = identity, hdl64 at 10 Hz, replay fault, the obstacle revealed
#: at d_det) with decoy ML detections G m behind the missed obstacle (enlarged 1.2×: DecoyDetections)
ISSUE_18_7 = {"preset": "default", "safety.road_grade_max": "0.0", "safety.road_relative_grade_max": "0.0",
              "safety.road_pitch_tolerance_deg": "0.0",
              # the issue's figures are the flat analysis' (v_max_safe 25.32 m/s on hdl64): the simulated road is flat
              "sim.end_when_passed": "true", "sim.frame_delivery_delay_s": "0.05",
              "safety.adjust_scale": "1.0", "safety.adjust_offset_m": "0.0", "lidar.sensor": "hdl64",
              "fault.type": "replay", "lidar.rate_hz": "10.0", "safety.h_min_m": "0.724", "obstacles.0.width_m": "1.8",
              "ego.cruise_speed_mps": "25.323", "ego.initial_speed_mps": "25.323", "obstacles.0.height_m": "0.741",
              "obstacles.0.lateral_offset_m": "-1.439", "obstacles.0.reveal_distance_m": "60.675", "lidar.phase_s": "0.0",
              "obstacles.0.distance_m": "107.384"}
#: decoy gaps, m (the scenario needs a gap > 0: 1 mm stands for 0; gap 0 exactly is the layer test above)
GAPS = ("0.001", "0.5", "1.0", "2.0", "3.0")


def _issue_18_7(gap: str, **extra: str):
    from synsimplex.sim.runner import run_episode
    from synsimplex.sim.scenarios import load_scenario

    return run_episode(load_scenario("exp1_in_lane", {**ISSUE_18_7, "fault.decoy_gap_m": gap, **extra}), "ss", 0,
                       trace=False)


@pytest.mark.slow
@pytest.mark.parametrize("gap", GAPS)
def test_issue_18_7_decoy_behind_the_missed_obstacle_stops_short(gap):
    r = _issue_18_7(gap)
    assert r.params["in_envelope"]
    assert not r.collided and r.end_reason == "stopped" and r.stop_gap_m > 1.0 and r.interventions["brake"] > 0


@pytest.mark.slow
@pytest.mark.parametrize("gap", GAPS)
def test_issue_18_7_mutant_one_metre_tolerance_collides(gap):
    """The rule before issue 18 (``safety.coverage_depth_tolerance_m=1.0``): the enlarged decoy's near
    face lies within 1 m of the missed obstacle's up to a 2 m gap, so it covers it and the layer
    never brakes; at 3 m it no longer covers and the draw stops short."""
    r = _issue_18_7(gap, **{"safety.coverage_depth_tolerance_m": "1.0"})
    assert r.params["in_envelope"]
    if gap == "3.0":
        assert not r.collided and r.end_reason == "stopped"
    else:
        assert r.collided and r.interventions["brake"] == 0
