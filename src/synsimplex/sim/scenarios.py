"""Scenario files of the closed-loop evaluation (paper §Evaluation Setup: Exp 1, Exp 2, S2M study).

A scenario is a YAML file (``examples/scenarios/*.yaml``) validated into a frozen
:class:`ScenarioConfig` (pydantic, unknown keys rejected). Every randomized quantity is a
*distribution*: a plain number (constant) or one of

``{dist: uniform, low: a, high: b}`` · ``{dist: normal, mean: m, std: s, low: a, high: b}``
(truncated to [low, high] by resampling; the bounds default to mean ± 3 std) ·
``{dist: choice, values: [...], weights: [...]}``.

:meth:`ScenarioConfig.sample` draws a concrete :class:`ScenarioInstance` for a seed (the same seed
gives the same instance for every architecture, so architectures are compared on identical
scenes and identical ML faults). :func:`load_scenario` reads a file or a name and applies
``--set key=value`` overrides (dotted keys, list indices as numbers, YAML-typed values)::

    load_scenario("exp2_near_lane", {"ego.cruise_speed_mps": "15", "obstacles.0.kind": "truck",
                                     "lidar.rate_hz": "10", "preset": "default"})

Presets: ``paper`` = the paper's CARLA set-up (LiDAR frames at 2 Hz — "LiDAR measurements are
collected at 2 Hz" — and an ML cruise speed above v_max_safe, which load_scenario checks);
``default`` = LiDAR frames at 10 Hz and no speed requirement. An explicit ``lidar.rate_hz`` wins.
See docs/simulator.md for the distributions of the shipped scenarios.

This module is the public entry point; it re-exports every name it had before the split. Where
each piece lives: :mod:`~synsimplex.sim.distributions` (``Uniform``, ``Normal``, ``Choice``,
``support``, ``draw``), :mod:`~synsimplex.sim.scenario_sections` (``RoadConfig``, ``EgoConfig``,
``VehicleConfig``, ``LidarConfig``, ``ObstacleConfig``, ``FaultConfig``, ``SimConfig``),
:mod:`~synsimplex.sim.scenario_placement` (obstacles on the road),
:mod:`~synsimplex.sim.scenario_config` (``ScenarioConfig``, ``ScenarioInstance``,
``ScenarioError``), :mod:`~synsimplex.sim.scenario_overrides` (``apply_overrides``),
:mod:`~synsimplex.sim.strict_yaml` (``strict_yaml_load``) and
:mod:`~synsimplex.sim.scenario_files` (``load_scenario``, ``resolve_scenario_path``,
``scenario_from_mapping``, ``scenario_names``).
"""

from __future__ import annotations

from synsimplex.architectures import ARCHITECTURES  # defined once (re-exported here)
from synsimplex.sim.distributions import (
    Choice,
    Dist,
    FrozenModel,
    Normal,
    Number,
    Uniform,
    _check_support,
    _Model,
    check_support,
    draw,
    support,
    support_validator,
)
from synsimplex.sim.scenario_config import (
    FAULT_TYPES,
    PRESET_RATES_HZ,
    ScenarioConfig,
    ScenarioError,
    ScenarioInstance,
    _fold_timing_into_latency,
    _lidar_spec,
    _safe_speed,
    _safety_config_fields,
)
from synsimplex.sim.scenario_files import (
    ALIASES,
    SCENARIO_DIRS,
    _check_mission,
    _check_vehicle_and_mission,
    _format_validation,
    _parsed_text,
    load_scenario,
    resolve_scenario_path,
    scenario_from_mapping,
    scenario_names,
)
from synsimplex.sim.scenario_overrides import _check_key, _model_for, _parse_value, apply_overrides
from synsimplex.sim.scenario_placement import (
    _check_obstacle,
    _lateral_center_range,
    _obstacle_size,
    _place,
    _static_or_moving_away,
)
from synsimplex.sim.scenario_sections import (
    EgoConfig,
    FaultConfig,
    LidarConfig,
    ObstacleConfig,
    RoadConfig,
    SimConfig,
    VehicleConfig,
)
from synsimplex.sim.strict_yaml import (
    _SAFE_LOADER,
    MAX_YAML_DEPTH,
    _construct_unique_mapping,
    _depth,
    _UniqueKeyLoader,
    strict_yaml_load,
)
from synsimplex.sim.world_config import OBSTACLE_KINDS, LidarMountConfig, ObstacleSpec, VehicleParams, WorldConfig

__all__ = [
    "ALIASES", "ARCHITECTURES", "FAULT_TYPES", "MAX_YAML_DEPTH", "OBSTACLE_KINDS", "PRESET_RATES_HZ", "SCENARIO_DIRS",
    "Choice", "Dist", "EgoConfig", "FaultConfig", "FrozenModel", "LidarConfig", "LidarMountConfig", "Normal",
    "Number", "ObstacleConfig", "ObstacleSpec", "RoadConfig", "ScenarioConfig", "ScenarioError",
    "ScenarioInstance", "SimConfig", "Uniform", "VehicleConfig", "VehicleParams", "WorldConfig",
    "apply_overrides", "check_support", "draw", "load_scenario", "resolve_scenario_path", "scenario_from_mapping",
    "scenario_names", "strict_yaml_load", "support", "support_validator",
]
