"""Latched emergency brake (issue 10; safety/latch.py): held until standstill or until the
obstacle has been outside the braking zone for brake_latch_clear_frames frames; no pulsing in
Exp 1 under PS and SS(M2S) (closed loop), next to the mutant without latch (it pulses)."""

from __future__ import annotations

import pytest

from synsimplex.lidar.sensors import get_sensor
from synsimplex.mission.types import EMERGENCY_BRAKE
from synsimplex.safety.layer import SafetyConfig, SafetyLayer
from tests.safety.helpers import CLOUD, FakeDetector, car, ego_state, lane_change_plan, proposal

SPEC = get_sensor("apollo-32")


def layer(footprints, **kw) -> SafetyLayer:
    kw.setdefault("speed_cap_mps", 40.0)  # min(40, v_max_safe): x_min_m of the analysis is known
    return SafetyLayer(SPEC, SafetyConfig(**kw), detector=FakeDetector(list(footprints)), clock=None)


def test_latch_holds_although_the_ml_layer_now_covers_the_obstacle():
    fp = car(10.0)
    lay = layer([fp])
    assert lay.step(0.0, CLOUD, ego_state(12.0), proposal()).level == "brake"
    for k in range(1, 8):  # ML covers it, frames keep seeing it in the zone
        out = lay.step(0.05 * k, CLOUD if k % 2 == 0 else None, ego_state(12.0 - k, x=0.3 * k), proposal(detections=(fp,)))
        assert out.control == EMERGENCY_BRAKE and out.level == "brake" and "latched" in out.reason


def test_latch_releases_at_standstill():
    lay = layer([car(10.0)])
    lay.step(0.0, CLOUD, ego_state(12.0), proposal())
    out = lay.step(0.05, None, ego_state(0.0), proposal(detections=(car(10.0),)))
    assert out.level == "none" and "standstill" in out.reason


def test_latch_releases_after_n_frames_once_the_obstacle_is_gone_where_it_would_be_seen():
    lay = layer([car(10.0)])
    assert lay.step(0.0, CLOUD, ego_state(12.0), proposal()).level == "brake"
    lay.detector.footprints = []  # gone (it moved away), 10 m is within the guaranteed band
    levels = [lay.step(0.1 * k, CLOUD, ego_state(12.0), proposal()).level for k in range(1, 5)]
    assert levels == ["brake", "brake", "none", "none"]  # 3 clear frames: released at the third


def test_latch_holds_when_the_obstacle_vanishes_nearer_than_the_guaranteed_band():
    lay = layer([car(3.0)])
    x_min = lay.v_max_safe(2.4).terms["x_min_m"]
    assert 3.0 < x_min  # the detector does not guarantee detection there
    assert lay.step(0.0, CLOUD, ego_state(3.0), proposal()).level == "brake"
    lay.detector.footprints = []
    assert all(lay.step(0.1 * k, CLOUD, ego_state(3.0), proposal()).level == "brake" for k in range(1, 8))


def test_one_frame_back_in_the_zone_resets_the_count():
    lay = layer([car(10.0)])
    lay.step(0.0, CLOUD, ego_state(12.0), proposal())
    lay.detector.footprints = []
    lay.step(0.1, CLOUD, ego_state(12.0), proposal())
    lay.step(0.2, CLOUD, ego_state(12.0), proposal())
    lay.detector.footprints = [car(10.0)]
    lay.step(0.3, CLOUD, ego_state(12.0), proposal(detections=(car(10.0),)))
    lay.detector.footprints = []
    assert [lay.step(0.4 + 0.1 * k, CLOUD, ego_state(12.0), proposal()).level for k in range(3)] == ["brake", "brake", "none"]


def test_no_latch_mutant_releases_at_once():
    lay = layer([car(10.0)], brake_latch_clear_frames=0)
    lay.step(0.0, CLOUD, ego_state(12.0), proposal())
    # (the ML layer now sees it and steers around it: sound coverage needs the plan clear of it)
    swerve = lane_change_plan(12.0, length=10.0, start=0.0)
    assert lay.step(0.05, None, ego_state(12.0), proposal(detections=(car(10.0),), plan=swerve)).level == "none"


def _brake_transitions(levels) -> int:
    on = [lv == "brake" for lv in levels]
    return sum(a != b for a, b in zip(on, on[1:]))


@pytest.mark.parametrize("arch", ["ps", "ss-m2s"])
def test_exp1_stops_without_pulsing(arch):
    from synsimplex.sim.runner import run_episode
    from synsimplex.sim.scenarios import load_scenario

    latched = run_episode(load_scenario("exp1_in_lane"), arch, 0)
    mutant = run_episode(load_scenario("exp1_in_lane", {"safety.brake_latch_clear_frames": 0}), arch, 0)
    levels = latched.trace["level"]
    # the obstacle brake: the first brake after a tick without one (the first ticks brake for
    # the speed cap / the first frame)
    first = next(i for i in range(1, len(levels)) if levels[i] == "brake" and levels[i - 1] != "brake")
    assert not latched.collided and set(levels[first:]) == {"brake"}  # held to standstill
    assert _brake_transitions(levels) <= 2
    assert _brake_transitions(mutant.trace["level"]) > 20  # the mutant pulses (issue 10: ~30 pulses)
    assert not mutant.collided
