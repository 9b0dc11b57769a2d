"""sim/world.py, sim/scenarios.py and sim/runner.py were split by concern (issue 14); every name
they defined before the split must still import from them, as the same object as in its new home
(callers across src/, tests/, examples/ and benchmarks/ import from the old modules)."""

from __future__ import annotations

import importlib

import pytest

#: module -> {name: its new home} for the names defined in the module before the split
MOVED = {
    "world": {
        "BrakeActuator": "vehicle", "EgoVehicle": "vehicle", "clip_profile": "vehicle",
        "integrate_profile": "vehicle", "LidarMountConfig": "world_config", "OBSTACLE_KINDS": "world_config",
        "ObstacleSpec": "world_config", "VehicleParams": "world_config", "WorldConfig": "world_config",
        "WorldError": "world_config", "convex_overlap": "geometry", "point_polygon_distance": "geometry",
        "polygon_distance": "geometry", "StepInfo": "world", "World": "world",
    },
    "scenarios": {
        "Choice": "distributions", "Normal": "distributions", "Uniform": "distributions", "draw": "distributions",
        "support": "distributions", "EgoConfig": "scenario_sections", "FaultConfig": "scenario_sections",
        "LidarConfig": "scenario_sections", "ObstacleConfig": "scenario_sections", "RoadConfig": "scenario_sections",
        "SimConfig": "scenario_sections", "VehicleConfig": "scenario_sections", "FAULT_TYPES": "scenario_config",
        "PRESET_RATES_HZ": "scenario_config", "ScenarioConfig": "scenario_config", "ScenarioError": "scenario_config",
        "ScenarioInstance": "scenario_config", "_safety_config_fields": "scenario_config",
        "apply_overrides": "scenario_overrides", "MAX_YAML_DEPTH": "strict_yaml", "strict_yaml_load": "strict_yaml",
        "ALIASES": "scenario_files", "SCENARIO_DIRS": "scenario_files", "load_scenario": "scenario_files",
        "resolve_scenario_path": "scenario_files", "scenario_from_mapping": "scenario_files",
        "scenario_names": "scenario_files", "OBSTACLE_KINDS": "world_config", "LidarMountConfig": "world_config",
        "ObstacleSpec": "world_config", "VehicleParams": "world_config", "WorldConfig": "world_config",
    },
    "runner": {
        "BRANCHES": "episode_result", "END_REASONS": "episode_result", "INTERVENTION_LEVELS": "episode_result",
        "TRACE_FIELDS": "episode_result", "EpisodeResult": "episode_result", "episode_params": "episode_result",
        "NominalRecorder": "mission_setup", "RECORD_PAST_ROUTE_END_S": "mission_setup",
        "build_mission": "mission_setup", "record_nominal": "mission_setup", "stack_config": "mission_setup",
        "LEVEL_COLORS": "runner", "RunnerError": "runner", "_FrameDelivery": "runner", "_safety_layer": "runner",
        "run_episode": "runner", "World": "world", "ARCHITECTURES": "scenarios",
    },
    "metrics": {"BRANCHES": "episode_result", "INTERVENTION_LEVELS": "episode_result"},
}


@pytest.mark.parametrize("module", sorted(MOVED))
def test_every_old_name_imports_from_the_old_module_as_the_object_of_its_new_home(module):
    old = importlib.import_module(f"synsimplex.sim.{module}")
    for name, home in MOVED[module].items():
        new = importlib.import_module(f"synsimplex.sim.{home}")
        assert getattr(old, name) is getattr(new, name), f"synsimplex.sim.{module}.{name}"
