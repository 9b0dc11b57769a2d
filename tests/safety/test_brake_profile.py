"""Issue 10: the latency chain and the brake profile (dead time + jerk-limited ramp + full
deceleration) in D_b, Ver's stopping horizon and v_max_safe; stale frames (detection deadline)."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from synsimplex.lidar.sensors import get_sensor
from synsimplex.mission.types import EMERGENCY_BRAKE, Control
from synsimplex.safety.envelope import (
    braking_distance,
    braking_terms,
    critical_bands,
    is_critical,
    max_speed_within,
    stopping_horizon_m,
)
from synsimplex.safety.layer import SafetyConfig, SafetyLayer
from tests.safety.helpers import CLOUD, FakeDetector, car, critical_distance, ego_state, proposal

SPEC = get_sensor("apollo-32")


def simulated_stop(v0: float, a: float, tau: float, ramp: float, dt: float = 2e-5, g: float = 0.0) -> float:
    """Oracle: distance to standstill by time-stepping the deceleration profile (constant speed
    for tau, then decel a·t/ramp up to a, less the downhill pull g), exact per step for
    piecewise-linear deceleration (midpoint acceleration), independent of the closed form."""
    x = v0 * tau
    v, t = v0, 0.0
    while v > 0.0 or t == 0.0:  # (from standstill a downhill pull above the brake still moves the car)
        a_mid = (a if ramp == 0.0 else min(a, a * (t + dt / 2) / ramp)) - g
        if a_mid > 0.0 and v - a_mid * dt <= 0.0:  # last partial step
            x += v * v / (2.0 * a_mid)
            break
        x += v * dt - 0.5 * a_mid * dt * dt
        v -= a_mid * dt
        t += dt
    return x


@settings(max_examples=60, deadline=None)
@given(v=st.floats(0.05, 40.0), a=st.floats(2.0, 10.0), tau=st.floats(0.0, 0.5), ramp=st.floats(0.0, 0.6))
def test_braking_distance_matches_numeric_integration(v, a, tau, ramp):
    expected = simulated_stop(v, a, tau, ramp)
    got = braking_distance(v, a, tau, ramp)
    assert got == pytest.approx(expected, rel=1e-4, abs=2e-4)
    parts = braking_terms(v, a, tau, ramp)
    assert parts["braking_distance_m"] == pytest.approx(got, rel=1e-12, abs=1e-12)
    assert parts["stops_during_ramp"] == (ramp > 0 and v < a * ramp / 2)


@settings(max_examples=60, deadline=None)
@given(v=st.floats(0.0, 40.0), a=st.floats(2.0, 10.0), tau=st.floats(0.0, 0.5), ramp=st.floats(0.0, 0.6),
       grade=st.floats(0.001, 0.15))
def test_downhill_braking_distance_matches_numeric_integration(v, a, tau, ramp, grade):
    """Issue 18: on a downhill gravity pulls through the whole profile (net a·t/T − g on the ramp,
    a − g after it); the closed form and its inverse against the time-stepped oracle."""
    g = 9.80665 * math.sin(math.atan(grade))
    expected = simulated_stop(v, a, tau, ramp, g=g)
    got = braking_distance(v, a, tau, ramp, downhill_mps2=g)
    assert got == pytest.approx(expected, rel=1e-4, abs=2e-4)
    assert braking_terms(v, a, tau, ramp, downhill_mps2=g)["braking_distance_m"] == pytest.approx(got, rel=1e-9, abs=1e-9)
    if got > 0.01:
        v_inv = max_speed_within(got, a, tau, ramp, downhill_mps2=g)
        assert v_inv == pytest.approx(v, rel=1e-6, abs=1e-6)


def test_downhill_gap_of_the_full_deceleration_only_rule_is_closed():
    """Mutant (the rule before): a − g on the full deceleration only, a flat ramp to a − g. At the
    hdl64 cap on the steepest 6 % downhill it is short of the oracle by ≈ 0.2 m; the one D_b is not."""
    g = 9.80665 * math.sin(math.atan(0.06))
    v, tau, ramp = 23.87, 0.27, 0.2
    oracle = simulated_stop(v, 7.0, tau, ramp, g=g)
    old_rule = braking_distance(v, 7.0 - g, tau, ramp)
    assert oracle - old_rule > 0.15
    assert braking_distance(v, 7.0, tau, ramp, downhill_mps2=g) == pytest.approx(oracle, rel=1e-5)


@pytest.mark.parametrize("g", [7.0, 8.0, -0.1, math.nan])
def test_a_downhill_pull_the_brake_cannot_beat_is_refused(g):
    with pytest.raises(ValueError, match="downhill_mps2"):
        braking_distance(10.0, 7.0, 0.27, 0.2, downhill_mps2=g)


@settings(max_examples=30, deadline=None)
@given(v=st.floats(0.01, 0.69), tau=st.floats(0.0, 0.3))
def test_stop_during_the_ramp_matches_the_oracle(v, tau):
    # a = 7, ramp = 0.2: the ramp ends at 0.7 m/s of speed lost; slower cars stop within it
    assert braking_distance(v, 7.0, tau, 0.2) == pytest.approx(simulated_stop(v, 7.0, tau, 0.2), rel=1e-4, abs=1e-5)


def test_braking_distance_is_continuous_at_the_branch_point():
    v = 7.0 * 0.2 / 2.0
    lo, hi = braking_distance(v - 1e-9, 7.0, 0.1, 0.2), braking_distance(v + 1e-9, 7.0, 0.1, 0.2)
    assert hi - lo == pytest.approx(0.0, abs=1e-7)


@settings(max_examples=60, deadline=None)
@given(d=st.floats(0.001, 150.0), a=st.floats(2.0, 10.0), tau=st.floats(0.0, 0.5), ramp=st.floats(0.0, 0.6))
def test_max_speed_within_inverts_braking_distance(d, a, tau, ramp):
    v = max_speed_within(d, a, tau, ramp)
    assert braking_distance(v, a, tau, ramp) <= d * (1 + 1e-9) + 1e-12
    assert braking_distance(v * 1.001 + 1e-9, a, tau, ramp) > d


def test_ramp_enters_criticality_horizon_and_cap():
    v, a, tau = 15.0, 7.0, 0.27
    d_edge = float((braking_distance(v, a, tau, 0.2) + 2.4 + 0.1) / 0.95)
    # the edge of the braking zone with the ramp: critical just inside, not just outside; the
    # old ramp-free D_b misses it (mutant: no-actuator-ramp)
    assert is_critical(d_edge - 1e-6, v, a, tau, 2.4, ramp_s=0.2)
    assert not is_critical(d_edge + 1e-6, v, a, tau, 2.4, ramp_s=0.2)
    assert not is_critical(d_edge - 1e-6, v, a, tau, 2.4)
    assert critical_bands([d_edge - 1e-6, d_edge + 1e-6], v, a, tau, 2.4, 0.0, 0.95, 0.1, 0.2) == [(True, True), (False, False)]
    assert stopping_horizon_m(v, a, tau, 2.4, ramp_s=0.2) > stopping_horizon_m(v, a, tau, 2.4)
    assert stopping_horizon_m(v, a, tau, 2.4, ramp_s=0.2) + 2.4 == pytest.approx(d_edge)


def test_layer_braking_zone_edge_uses_the_full_chain():
    d = critical_distance(15.0)  # the helper's independent closed form of the chain
    inside = SafetyLayer(SPEC, SafetyConfig(speed_cap_mps=40.0, h_min_m=None), detector=FakeDetector([car(d - 0.02)]), clock=None)
    outside = SafetyLayer(SPEC, SafetyConfig(speed_cap_mps=40.0, h_min_m=None), detector=FakeDetector([car(d + 0.02)]), clock=None)
    assert inside.step(0.0, CLOUD, ego_state(15.0), proposal()).level == "brake"
    assert outside.step(0.0, CLOUD, ego_state(15.0), proposal()).level == "none"
    # mutant no-frame-latency: without the LiDAR-period term the same obstacle is not braked for
    mutant = SafetyLayer(SPEC, SafetyConfig(speed_cap_mps=40.0, h_min_m=None, latency_includes_frame_age=False),
                         detector=FakeDetector([car(d - 0.02)]), clock=None)
    assert mutant.step(0.0, CLOUD, ego_state(15.0), proposal()).level == "none"


def test_v_max_safe_terms_name_every_latency_term_and_the_profile():
    s = SafetyLayer(SPEC, SafetyConfig(), detector=FakeDetector(), clock=None).safe_speed(2.4)
    t = s.terms
    assert set(t["latency_terms"]) == {"frame_age_s", "detection_deadline_s", "control_period_s", "actuator_dead_time_s",
                                       "extra_latency_s"}
    assert t["tau_s"] == pytest.approx(0.27) and t["lidar_period_s"] == pytest.approx(0.1)
    assert t["latency_distance_m"] + t["ramp_distance_m"] + t["full_decel_distance_m"] == pytest.approx(t["available_m"])
    # the exact profile lowers v_max_safe against the ideal brake at the same tau
    ideal = SafetyLayer(SPEC, SafetyConfig(brake_ramp_s=0.0), detector=FakeDetector(), clock=None).safe_speed(2.4)
    assert ideal.v_max_mps > s.v_max_mps
    # the cap brakes on the graded road's steepest downhill (issue 18): full deceleration 7.0 − 0.587
    # m/s², and the pull acts through the dead time's ramp as well (the time-stepped oracle)
    g = SafetyConfig().road_model.downhill_decel_loss_mps2()
    assert t["a_brake_mps2"] == pytest.approx(7.0 - g)
    assert simulated_stop(s.v_max_mps, 7.0, 0.27, 0.2, g=g) == pytest.approx(t["available_m"], rel=1e-4)


# --- stale frames ---------------------------------------------------------------------------------


def fake_clock(*durations):
    """A clock whose successive detect() calls take the given durations (s)."""
    ticks = itertools.accumulate(itertools.chain.from_iterable((0.0, d) for d in durations))
    return lambda: next(ticks)


def test_frame_over_the_detection_deadline_is_stale_and_brakes():
    clock = fake_clock(0.005, 0.0205, 0.003)
    lay = SafetyLayer(SPEC, SafetyConfig(speed_cap_mps=40.0, h_min_m=None), detector=FakeDetector(), clock=clock)
    assert lay.step(0.0, CLOUD, ego_state(10.0), proposal()).level == "none"
    out = lay.step(0.1, CLOUD, ego_state(10.0, x=1.0), proposal())
    assert out.control == EMERGENCY_BRAKE and out.fault == "stale frame" and "20.5 ms" in out.reason
    # between frames: still braking (the stale frame did not refresh anything)
    assert lay.step(0.15, None, ego_state(10.0, x=1.5), proposal()).fault == "stale frame"
    assert lay.step(0.2, CLOUD, ego_state(10.0, x=2.0), proposal()).control == Control(throttle=0.4)


def test_frame_at_the_deadline_is_not_stale():
    lay = SafetyLayer(SPEC, SafetyConfig(speed_cap_mps=40.0, h_min_m=None), detector=FakeDetector(),
                      clock=fake_clock(0.02))
    assert lay.step(0.0, CLOUD, ego_state(10.0), proposal()).fault is None


def test_no_clock_means_processing_not_measured():
    lay = SafetyLayer(SPEC, SafetyConfig(speed_cap_mps=40.0, h_min_m=None), detector=FakeDetector(), clock=None)
    assert lay.step(0.0, CLOUD, ego_state(10.0), proposal()).fault is None
    with pytest.raises(TypeError, match="clock"):
        SafetyLayer(SPEC, SafetyConfig(), detector=FakeDetector(), clock=1.0)


def test_broken_clock_is_stale():
    lay = SafetyLayer(SPEC, SafetyConfig(speed_cap_mps=40.0, h_min_m=None), detector=FakeDetector(),
                      clock=lambda: math.nan)
    assert lay.step(0.0, CLOUD, ego_state(10.0), proposal()).fault == "stale frame"


@pytest.mark.parametrize("field", ["control_period_s", "detection_deadline_s", "actuator_dead_time_s", "brake_ramp_s"])
def test_chain_fields_validated(field):
    from synsimplex.safety.config import SafetyConfigError

    with pytest.raises(SafetyConfigError, match=field):
        SafetyConfig(**{field: -0.01})
    with pytest.raises(SafetyConfigError, match="latency_includes_frame_age"):
        SafetyConfig(latency_includes_frame_age=1)



@pytest.mark.parametrize("value", [1, 0, "false", None])
def test_the_graded_braking_switch_must_be_a_bool(value):
    from synsimplex.safety.config import SafetyConfigError

    with pytest.raises(SafetyConfigError, match="decisions_use_graded_braking"):
        SafetyConfig(decisions_use_graded_braking=value)


def test_a_scenario_override_of_the_switch_is_parsed_and_a_bad_one_exits_with_the_field(tmp_path):
    from synsimplex.sim.scenarios import ScenarioError, load_scenario

    cfg = load_scenario("exp1_in_lane", {"safety.decisions_use_graded_braking": "false"})
    assert SafetyConfig.for_architecture("ss", **cfg.safety_overrides()).decisions_use_graded_braking is False
    with pytest.raises(ScenarioError, match="decisions_use_graded_braking"):
        load_scenario("exp1_in_lane", {"safety.decisions_use_graded_braking": "maybe"})
