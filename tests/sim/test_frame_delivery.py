"""``sim.frame_delivery_delay_s``: a LiDAR frame reaches the safety layer after its capture, as
the detector's compute time and the wait for the control tick make it in a real stack (τ budgets
both as detection deadline + control period)."""

from __future__ import annotations

import pytest

from synsimplex.sim.runner import _FrameDelivery, run_episode
from synsimplex.sim.scenarios import load_scenario


def test_each_frame_is_handed_on_at_the_first_tick_after_capture_plus_delay():
    d = _FrameDelivery(0.05)
    out = [d.pass_on(round(0.05 * k, 6), f"frame{k}" if k % 2 == 0 else None) for k in range(7)]
    assert out == ["frame0", None, None, "frame2", None, "frame4", None]  # the t = 0 frame at once (the start)
    assert [_FrameDelivery(0.0).pass_on(0.0, c) for c in ("a", None)] == ["a", None]  # no delay: as captured


def test_a_delay_beyond_the_latency_budget_is_outside_the_envelope():
    over = {"ego.cruise_speed_mps": "15", "preset": "default"}
    assert load_scenario("exp1_in_lane", {**over, "sim.frame_delivery_delay_s": "0.05"}).sample(0).in_envelope
    # deadline 0.02 s + control period 0.05 s = 0.07 s budgeted from capture to the decision
    assert not load_scenario("exp1_in_lane", {**over, "sim.frame_delivery_delay_s": "0.1"}).sample(0).in_envelope


def test_the_layer_brakes_one_tick_later_with_a_one_tick_delivery_delay():
    over = {"preset": "default", "ego.cruise_speed_mps": "15", "obstacles.0.distance_m": "60",
            "lidar.rate_hz": "20", "sim.end_when_passed": "true"}
    first_brake = {}
    for delay in ("0.0", "0.05"):
        r = run_episode(load_scenario("exp1_in_lane", {**over, "sim.frame_delivery_delay_s": delay}), "ps", 0)
        first_brake[delay] = next(t for t, lvl in zip(r.trace["t"], r.trace["level"]) if lvl == "brake")
        assert not r.collided
    assert first_brake["0.05"] == pytest.approx(first_brake["0.0"] + 0.05)
