"""Closed loop with an injected LiDAR sensor fault (``lidar.fault``, sim/lidar_faults.py; issue 18):
each fault puts the frames out of the domain, so the safety layer (PS) brakes at once and stops far
short of the 1.0 m high box; with the per-beam check off (the mutant) the faults that hide the box
collide. The scenario: exp1_in_lane (ML replays obstacle-free actions), the box 60 m ahead."""

from __future__ import annotations

import json

import pytest

from synsimplex.cli import main

BASE = ["--scenario", "exp1_in_lane", "--arch", "ps", "--seed", "0", "--set", "preset=default", "--set",
        "obstacles.0.height_m=1.0", "--set", "obstacles.0.lateral_offset_m=0", "--set", "obstacles.0.distance_m=60",
        "--json"]
#: the simulated road is flat: the layer states the flat road model (as the boundary specs do), so
#: the ego drives at the edge of the flat analysis' v_max_safe, where a hidden box is hit
FLAT = ["safety.road_grade_max=0", "safety.road_relative_grade_max=0", "safety.road_pitch_tolerance_deg=0"]
HDL32 = ["lidar.sensor=hdl32", "ego.cruise_speed_mps=16.2", *FLAT]  # v_max_safe 16.25 m/s (flat)
CARLA = ["lidar.sensor=carla-64", "ego.cruise_speed_mps=19.0", *FLAT]  # v_max_safe 19.08 m/s (flat)


def _run(capsys, sets: list[str]) -> dict:
    args = list(BASE)
    for s in sets:
        args += ["--set", s]
    assert main(["run", *args]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("sets", [
    [*HDL32, "lidar.fault.dead_rows=[10]"],
    [*CARLA, "lidar.fault.dead_rows=[21]"],
    [*HDL32, "lidar.fault.max_range_sector_deg=20"],
    [*HDL32, "lidar.fault.range_bias_m=3"],
    [*HDL32, "lidar.fault.range_scale=1.3"],
    [*HDL32, "lidar.fault.range_scale=0.7"],
    [*HDL32, "lidar.noise_std_m=0.05"],
])
def test_a_faulty_sensor_brakes_at_once(capsys, sets):
    out = _run(capsys, sets)
    assert not out["collided"] and out["stop_gap_m"] > 30.0 and out["interventions_brake"] > 0
    assert out["param_sensor_healthy"] is False and out["param_in_envelope"] is False


@pytest.mark.parametrize("sets", [
    [*HDL32, "lidar.fault.dead_rows=[10]"],
    [*CARLA, "lidar.fault.dead_rows=[21]"],
    [*HDL32, "lidar.fault.max_range_sector_deg=20"],
    [*HDL32, "lidar.fault.range_scale=1.3"],
])
def test_without_the_per_beam_check_the_box_is_hit(capsys, sets):
    """The mutant: the issue-11 corridor tests alone pass these frames and the box is missed."""
    assert _run(capsys, [*sets, "safety.health_beam_check=false"])["collided"]


@pytest.mark.parametrize("sets", [HDL32, CARLA])
def test_the_intact_sensor_stops_short_of_the_box(capsys, sets):
    out = _run(capsys, sets)
    assert not out["collided"] and 0.0 < out["stop_gap_m"] < 10.0 and out["param_sensor_healthy"]
