"""The reference ML (mission) layer: perception → planner → controller (docs/design.md "Mission layer").

:class:`ReferenceStack` implements the :class:`~synsimplex.mission.types.MissionLayer` protocol.
It is configured like a highway-env environment: a nested ``dict`` merged over
:meth:`ReferenceStack.default_config` (unknown keys are an error naming the key)::

    ReferenceStack({"planner": {"cruise_speed_mps": 18.0}, "perception": {"miss_probability": 0.1}}, seed=3)

Sections: ``perception`` (:class:`ObstacleDetectorConfig`), ``lanes`` (:class:`LaneDetectorConfig`),
``planner`` (:class:`PlannerConfig`), ``control`` (:class:`ControllerConfig`).

``step`` exposes its detections, lane estimate and plan in the :class:`Proposal` (the M2S outputs);
``recompute`` replans under S2M guardrails with the detections and lanes of the same tick (no
second perception draw, so the noise sequence does not depend on the architecture).
"""

from __future__ import annotations

import copy
import functools
from dataclasses import fields
from typing import Any, Mapping

import numpy as np

from synsimplex.mission.control import ControllerConfig, PathSpeedController
from synsimplex.mission.perception import LaneDetector, LaneDetectorConfig, ObstacleDetector, ObstacleDetectorConfig
from synsimplex.mission.planner import Planner, PlannerConfig, PlanResult
from synsimplex.mission.types import DetectedObject, Guardrails, LaneEstimate, Observation, Proposal

_SECTIONS: dict[str, type] = {
    "perception": ObstacleDetectorConfig,
    "lanes": LaneDetectorConfig,
    "planner": PlannerConfig,
    "control": ControllerConfig,
}


def _section_defaults(cls: type) -> dict[str, Any]:
    inst = cls()
    return {f.name: _copy_config(getattr(inst, f.name)) for f in fields(cls)}


#: the leaf types ``copy.deepcopy`` hands back as they are (immutable atoms)
_ATOMS = frozenset({int, float, bool, str, type(None)})


def _copy_config(value: Any) -> Any:
    """``copy.deepcopy`` of a config tree, without its per-node memo and dispatch (issue 19: the
    stack's set-up merged its configs through ~600 deep copies per episode): plain dicts rebuilt
    level by level, atoms and tuples of atoms shared (as deepcopy shares them), anything else
    deep-copied. Equal to deepcopy, no mutable part shared with ``value`` (tested)."""
    kind = type(value)
    if kind is dict:
        return {k: _copy_config(v) for k, v in value.items()}
    if kind in _ATOMS or (kind is tuple and all(type(v) in _ATOMS for v in value)):
        return value
    return copy.deepcopy(value)


@functools.lru_cache(maxsize=1)
def _default_config_template() -> dict[str, dict[str, Any]]:
    """:meth:`ReferenceStack.default_config` built once (never handed out: it is copied)."""
    return {name: _section_defaults(cls) for name, cls in _SECTIONS.items()}


def merge_config(base: Mapping[str, Any], update: Mapping[str, Any] | None, *, where: str = "mission") -> dict:
    """Deep-merge ``update`` into a copy of ``base``; keys absent from ``base`` raise ValueError."""
    out = {k: _copy_config(v) for k, v in base.items()}
    for key, value in (update or {}).items():
        if key not in out:
            raise ValueError(f"{where}: unknown key {key!r}; known: {sorted(out)}")
        if isinstance(out[key], dict):
            if not isinstance(value, Mapping):
                raise ValueError(f"{where}.{key} must be a mapping, got {value!r}")
            out[key] = merge_config(out[key], value, where=f"{where}.{key}")
        else:
            out[key] = value
    return out


class ReferenceStack:
    """Obstacle detector + lane detector + IDM/MOBIL planner + pure-pursuit controller.

    Args:
        config: nested overrides of :meth:`default_config`.
        seed: seeds the perception noise (obstacle and lane detectors get independent streams).
    """

    def __init__(self, config: Mapping[str, Any] | None = None, *, seed: int | None = 0) -> None:
        self.config = merge_config(self.default_config(), config)
        try:
            self.perception_config = ObstacleDetectorConfig(**self.config["perception"])
            self.lanes_config = LaneDetectorConfig(**self.config["lanes"])
            self.planner_config = PlannerConfig(**self.config["planner"])
            self.control_config = ControllerConfig(**self.config["control"])
        except TypeError as exc:  # a wrong type for a field
            raise ValueError(f"mission config: {exc}") from None
        self.obstacle_detector = ObstacleDetector(self.perception_config)
        self.lane_detector = LaneDetector(self.lanes_config)
        self.planner = Planner(self.planner_config)
        self.controller = PathSpeedController(self.control_config)
        self._cache: tuple[float, tuple[DetectedObject, ...], LaneEstimate] | None = None
        self.reset(seed)

    @staticmethod
    def default_config() -> dict[str, dict[str, Any]]:
        """All parameters with their defaults, by section (a fresh dict)."""
        return _copy_config(_default_config_template())

    def reset(self, seed: int | None = None) -> None:
        ss = np.random.SeedSequence(seed)
        s_obj, s_lane = ss.spawn(2)
        self.obstacle_detector.reset(s_obj)
        self.lane_detector.reset(s_lane)
        self.planner.reset()
        self._cache = None

    # --- MissionLayer -------------------------------------------------------------------
    def perceive(self, observation: Observation) -> tuple[tuple[DetectedObject, ...], LaneEstimate]:
        """Detections and lane estimate for this tick (computed once per time stamp)."""
        if self._cache is not None and self._cache[0] == observation.t_s:
            return self._cache[1], self._cache[2]
        detections = self.obstacle_detector.detect(observation)
        lanes = self.lane_detector.detect(observation)
        self._cache = (observation.t_s, detections, lanes)
        return detections, lanes

    def step(self, observation: Observation) -> Proposal:
        detections, lanes = self.perceive(observation)
        result = self.planner.plan(observation.ego, [np.asarray(d.footprint) for d in detections], lanes)
        return self._proposal(observation, result, detections, lanes)

    def recompute(self, observation: Observation, guardrails: Guardrails) -> Proposal | None:
        detections, lanes = self.perceive(observation)
        result = self.planner.replan(observation.ego, [np.asarray(d.footprint) for d in detections], lanes, guardrails)
        if result is None:
            return None
        return self._proposal(observation, result, detections, lanes)

    def _proposal(self, observation: Observation, result: PlanResult, detections, lanes) -> Proposal:
        control = self.controller.control(observation.ego, result.plan)
        return Proposal(control=control, plan=result.plan, detections=detections, lanes=lanes,
                        ego_speed_mps=float(observation.ego.speed_mps),
                        meta={"reason": result.reason, "accel_mps2": result.accel_mps2})


def stack_config_for_vehicle(vehicle, config: Mapping[str, Any] | None = None) -> dict:
    """``config`` with the controller's actuator model and wheelbase copied from a ``VehicleParams``."""
    base = {"control": {"max_accel_mps2": vehicle.max_accel_mps2, "brake_decel_mps2": vehicle.brake_decel_mps2,
                        "coast_decel_mps2": vehicle.coast_decel_mps2, "max_steer_rad": vehicle.max_steer_rad,
                        "wheelbase_m": vehicle.length_m}}
    merged = merge_config(ReferenceStack.default_config(), base)
    return merge_config(merged, config)


__all__ = ["ReferenceStack", "merge_config", "stack_config_for_vehicle"]
