"""The one downhill D_b in closed loop (issue 18; docs/safety.md "Latency chain and brake profile"):
a boundary draw of examples/campaigns/boundary_graded_ss.yaml (draw 94: hdl64 at 20 Hz, the ML's
actions replayed, a 0.781 m car face revealed at d_det, 4.5 % downhill, sensor pitch −0.125°, the
ego at 24.805 m/s ≤ v_max_safe = 24.83 m/s). With gravity in the vehicle's dynamics the layer stops
short; the flat-zone-braking mutant (the layer before the one D_b: the braking decisions with the
nominal a_brake at the current speed, the cap still graded) hits the car — what the first graded
campaign found in 8 of 103 in-envelope draws."""

from __future__ import annotations

import pytest

from synsimplex.sim.runner import run_episode
from synsimplex.sim.scenarios import load_scenario

DRAW_94 = {
    "preset": "default", "sim.end_when_passed": "true", "sim.frame_delivery_delay_s": "0.05",
    "safety.adjust_scale": "1.0", "safety.adjust_offset_m": "0.041", "safety.h_min_m": "0.779",
    "obstacles.0.distance_m": "95.327", "obstacles.0.width_m": "1.8", "obstacles.0.height_m": "0.781",
    "obstacles.0.lateral_offset_m": "1.666", "obstacles.0.reveal_distance_m": "58.665",
    "lidar.sensor": "hdl64", "lidar.rate_hz": "20.0", "lidar.phase_s": "0.0", "lidar.noise_pattern": "rows/up",
    "fault.type": "replay", "fault.decoy_gap_m": "15.0",
    "ego.cruise_speed_mps": "24.805", "ego.initial_speed_mps": "24.805",
    "road.grade": "-0.045", "lidar.pitch_deg": "-0.125",
    # the campaign's world has one constant grade: its layer states no grade change ahead
    "safety.road_grade_change_max": "0.0",
}


def _run(**extra: str):
    return run_episode(load_scenario("exp1_in_lane", {**DRAW_94, **extra}), "ss", 94, trace=False)


def test_a_downhill_boundary_draw_stops_short_with_the_one_d_b():
    result = _run()
    assert result.params["in_envelope"] and not result.collided and result.end_reason == "stopped"
    assert 0.0 < result.stop_gap_m < 4.0  # 3.17 m measured (the downhill is 4.5 %, the bound 6 %)


def test_mutant_flat_zone_braking_hits_the_car_on_the_same_draw():
    result = _run(**{"safety.decisions_use_graded_braking": "false"})
    assert result.params["in_envelope"] and result.collided


@pytest.mark.parametrize("grade", ["0.0", "0.045"])
def test_without_the_downhill_the_mutant_stops_too(grade):
    """The mutant's gap is the downhill alone: flat and uphill it stops like the layer."""
    result = _run(**{"safety.decisions_use_graded_braking": "false", "road.grade": grade})
    assert not result.collided and result.end_reason == "stopped"
