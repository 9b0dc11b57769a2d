"""A gymnasium wrapper that shields any policy on a highway-env environment with the Synergistic
Simplex safety layer (paper §Application to AVs; DESIGN.md "Safety layer", "integrations/").

:class:`SynergisticSimplexShield` sits between a policy (the ML layer: anything that maps
observations to actions) and a highway-env environment. It does one thing: it filters the ego's
commands through :class:`~synsimplex.safety.layer.SafetyLayer` at the *simulation* rate, so the
guarantee does not depend on how seldom the policy acts.

How (per simulation frame, inside ``env.step``):

1. **LiDAR**: every LiDAR period (``lidar_hz``) the wrapper ray-casts the sensor preset from the
   ego (:func:`synsimplex.lidar.raycast.simulate`) against the env's other vehicles and solid road
   objects as boxes with heights (``vehicle_height_m``, ``obstacle_height_m``, or an object's own
   ``height_m`` attribute) and hands the cloud to the safety layer's verifiable detector.
2. **Lanes (M2S)**: the ego frame lane boundaries come from the env's own road network — ground
   truth, i.e. an admissible input independent of obstacle detection (paper Theorem 2).
3. **Proposal**: the ego's own command for the frame (acceleration, steering — for discrete
   meta-actions the output of highway-env's speed/lane controllers after the meta-action) becomes
   a :class:`~synsimplex.mission.types.Proposal` with a plan (target speed, target lane, path in the
   ego frame). An arbitrary policy exposes no detections, so every verified obstacle is *unseen*
   unless ``ml_detections`` is given.
4. **Algorithm 1** (``SafetyLayer.step``) decides: pass, throttle release, emergency brake, or
   (S2M) accept a verified plan / recompute / fall back; the speed cap v_max_safe limits the command.
5. **Actuation**: brake → acceleration −``a_brake_mps2`` (clamped at standstill, steering 0 as the
   safety layer commands: a straight-line stop, the motion the braking zone assumes); throttle
   release or speed cap → acceleration ≤ 0 (the policy's own braking kept); pass → unchanged.

Discrete meta-actions (``DiscreteMetaAction``): brake acts as SLOWER *and* overrides the
acceleration so the ego really decelerates at ``a_brake_mps2`` (highway-env's speed controller
alone, a P-controller towards the next lower target speed, gives no guaranteed rate); throttle
release or the speed cap cancel FASTER (target speed restored); with S2M a proposed lane change
whose path keeps out of the verified obstacles is accepted.

Continuous actions (``ContinuousAction``): the policy's acceleration is filtered every frame;
highway-env holds a continuous action for the whole policy period, the shield restores it after
each filtered frame so a brake does not outlive its reason.

Aligning the ego's braking with ``a_brake_mps2``: highway-env's kinematic ego has no brake limit —
the shield commands exactly −``a_brake_mps2``, whatever the action space's acceleration range.
The guarantee holds in the simulator by construction; on a real vehicle ``a_brake_mps2`` must be a
deceleration the vehicle can always achieve. highway-env integrates with explicit Euler (position
with the pre-update speed), which lengthens a stop by v·dt/2: the shield adds dt/2 to the safety
layer's control latency, and takes the LiDAR period as the longest interval between two simulated
frames (a whole number of simulation steps). The shield also keeps the ego from reversing (the
envelope covers forward driving only).

``info["shield"]`` (each ``step``): ``level`` (strongest response in the policy period),
``branch`` (Algorithm 1's branch of the decisive frame), ``modified`` (was the policy's action
changed in any frame), ``action`` / ``effective_action`` (meta-action names for discrete actions),
``interventions`` (frame counts per kind), ``obstacles`` (verified obstacles of the last frame:
closest point and distance in the ego frame, zone, seen, critical, height), ``speed_cap_mps``,
``reason``, ``fault``.
"""

from __future__ import annotations

import copy
import math
import weakref
from dataclasses import dataclass, field, fields
from typing import Any, Callable, Mapping, Sequence

import gymnasium as gym
import numpy as np
from shapely.geometry import Point

from synsimplex.lidar.io import PointCloud
from synsimplex.lidar.raycast import Box, boxes_in_sensor_frame, simulate
from synsimplex.lidar.sensors import LidarSpec, SpecError, get_sensor
from synsimplex.mission.types import (
    Control,
    EgoState,
    Guardrails,
    LaneEstimate,
    Plan,
    Proposal,
    as_polyline,
)
from synsimplex.safety.layer import SafetyConfig, SafetyConfigError, SafetyLayer, SafetyStep
from synsimplex.safety.zones import LEVEL_RANK

ARCHITECTURES = ("ps", "ss-m2s", "ss-s2m", "ss")
_BRANCH_RANK = {"accepted": 0, "recomputed": 1, "fallback": 2}


class ShieldError(ValueError):
    """Invalid shield configuration or environment; the message names the field and the value."""


# --------------------------------------------------------------------------------------------
# configuration
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ShieldConfig:
    """Configuration of :class:`SynergisticSimplexShield` (frozen; ``from_mapping`` for dicts).

    Attributes:
        architecture: ``ps`` | ``ss-m2s`` | ``ss-s2m`` | ``ss`` (DESIGN.md "Safety layer").
        sensor: LiDAR preset name or spec file (default ``carla-64``, the paper's CARLA LiDAR).
        mount_height_m: LiDAR height above the road, m (None = the preset's).
        lidar_x_m: LiDAR position ahead of the ego's centre, m (front overhang = length/2 − this).
        lidar_hz: LiDAR rate, Hz (None = the preset's rotation rate).
        a_brake_mps2: guaranteed braking deceleration, m/s² (the ego is braked at exactly this).
        control_latency_s: processing + actuation latency, s (the shield adds dt/2, see module doc).
        vehicle_height_m, obstacle_height_m: heights given to the env's vehicles and road objects
            that have no ``height_m`` attribute, m.
        h_min_m: smallest obstacle height of interest for v_max_safe, m (None = the smaller of the
            two heights above).
        noise_std_m, dropout: simulated LiDAR range noise (m) and return dropout probability.
        lane_ahead_m, lane_behind_m, lane_step_m: extent and sampling of the lane boundaries
            handed to the safety layer (ego frame), m.
        plan_horizon_s: time covered by the plans built from the actions, s.
        prevent_reverse: keep the ego's speed ≥ 0 (the guarantee covers forward driving).
        safety: further :class:`~synsimplex.safety.layer.SafetyConfig` fields (overrides).
        seed: seed of the LiDAR noise generator (None = from the env's reset seed).
    """

    architecture: str = "ss-m2s"
    sensor: str = "carla-64"
    mount_height_m: float | None = None
    lidar_x_m: float = 0.0
    lidar_hz: float | None = None
    a_brake_mps2: float = 7.0
    control_latency_s: float = 0.01
    vehicle_height_m: float = 1.5
    obstacle_height_m: float = 1.5
    h_min_m: float | None = None
    noise_std_m: float = 0.0
    dropout: float = 0.0
    lane_ahead_m: float = 120.0
    lane_behind_m: float = 10.0
    lane_step_m: float = 5.0
    plan_horizon_s: float = 3.0
    prevent_reverse: bool = True
    safety: Mapping[str, Any] = field(default_factory=dict)
    seed: int | None = None

    def __post_init__(self) -> None:
        if self.architecture not in ARCHITECTURES:
            raise ShieldError(f"ShieldConfig.architecture must be one of {', '.join(ARCHITECTURES)}, got {self.architecture!r}")
        if not isinstance(self.sensor, str) or not self.sensor:
            raise ShieldError(f"ShieldConfig.sensor must be a preset name or spec path, got {self.sensor!r}")
        positive = ("a_brake_mps2", "vehicle_height_m", "obstacle_height_m", "lane_ahead_m", "lane_step_m", "plan_horizon_s")
        non_negative = ("control_latency_s", "noise_std_m", "dropout", "lane_behind_m")
        optional_positive = ("mount_height_m", "lidar_hz", "h_min_m")
        for name in positive + non_negative + optional_positive + ("lidar_x_m",):
            v = getattr(self, name)
            if v is None and name in optional_positive:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(float(v)):
                raise ShieldError(f"ShieldConfig.{name} must be a finite number, got {v!r}")
            if name in positive and v <= 0:
                raise ShieldError(f"ShieldConfig.{name} must be > 0, got {v!r}")
            if name in non_negative and v < 0:
                raise ShieldError(f"ShieldConfig.{name} must be >= 0, got {v!r}")
            if name in optional_positive and v <= 0 and name != "mount_height_m":
                raise ShieldError(f"ShieldConfig.{name} must be > 0, got {v!r}")
            if name == "mount_height_m" and v < 0:
                raise ShieldError(f"ShieldConfig.mount_height_m must be >= 0, got {v!r}")
        if self.dropout >= 1.0:
            raise ShieldError(f"ShieldConfig.dropout must be in [0, 1), got {self.dropout!r}")
        if not isinstance(self.prevent_reverse, bool):
            raise ShieldError(f"ShieldConfig.prevent_reverse must be a bool, got {self.prevent_reverse!r}")
        if not isinstance(self.safety, Mapping):
            raise ShieldError(f"ShieldConfig.safety must be a mapping of SafetyConfig fields, got {self.safety!r}")
        reserved = {"a_brake_mps2", "use_lanes", "use_s2m"} & set(self.safety)
        if reserved:
            raise ShieldError(
                f"ShieldConfig.safety must not set {sorted(reserved)}: use ShieldConfig.a_brake_mps2 / architecture"
            )
        if self.seed is not None and (isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer))):
            raise ShieldError(f"ShieldConfig.seed must be an integer or None, got {self.seed!r}")
        object.__setattr__(self, "safety", dict(self.safety))

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any] | None) -> "ShieldConfig":
        """Build from a dict; unknown keys are an error naming them."""
        data = {} if data is None else data
        if not isinstance(data, Mapping):
            raise ShieldError(f"shield config must be a mapping or a ShieldConfig, got {type(data).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ShieldError(f"unknown shield config field(s) {unknown}; known: {sorted(known)}")
        return cls(**dict(data))

    def lidar_spec(self) -> LidarSpec:
        """The sensor spec with the configured mount height and rate."""
        try:
            spec = get_sensor(self.sensor, mount_height_m=self.mount_height_m)
        except SpecError as exc:
            raise ShieldError(f"ShieldConfig.sensor: {exc}") from None
        if self.lidar_hz is not None:
            spec = spec.with_(rotation_hz=float(self.lidar_hz))
        return spec


# --------------------------------------------------------------------------------------------
# frames: highway-env (y right, heading + to the right) <-> ours (y left, heading + to the left)
# --------------------------------------------------------------------------------------------
def he_to_world(xy_he: Sequence[float], heading_he: float = 0.0) -> tuple[float, float, float]:
    """highway-env position/heading → right-handed world (x, y, heading) (y and heading negated)."""
    return float(xy_he[0]), -float(xy_he[1]), -float(heading_he)


def world_to_ego(points_xy: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    """Right-handed world points (N, 2) → ego frame of ``pose`` = (x, y, heading) (m, rad)."""
    px, py, h = pose
    c, s = math.cos(h), math.sin(h)
    d = np.asarray(points_xy, dtype=np.float64) - np.array([px, py])
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])


def _he_points_to_ego(points_he: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    p = np.asarray(points_he, dtype=np.float64).reshape(-1, 2)
    return world_to_ego(np.column_stack([p[:, 0], -p[:, 1]]), pose)


def _lane_edge(lane: Any, s: np.ndarray, side: float) -> np.ndarray:
    """highway-env points (N, 2) of a lane edge at arc lengths ``s`` (side −0.5 = left, +0.5 = right)."""
    from highway_env.road.lane import StraightLane

    if type(lane) is StraightLane:  # vectorised: start + s·direction + r·lateral
        r = side * float(lane.width)
        return lane.start[None, :] + s[:, None] * lane.direction[None, :] + r * lane.direction_lateral[None, :]
    return np.array([lane.position(si, side * lane.width_at(si)) for si in s])


def _is_solid_object(obj: Any) -> bool:
    return bool(getattr(obj, "solid", True)) and bool(getattr(obj, "collidable", True))


def _lane_id(lane_index: Any) -> int:
    try:
        return int(lane_index[2])
    except (TypeError, IndexError, ValueError):
        return 0


_META_NAMES = ("LANE_LEFT", "IDLE", "LANE_RIGHT", "FASTER", "SLOWER")


# --------------------------------------------------------------------------------------------
# per-frame hook: the ego's class is swapped during env.step for a subclass whose step() asks the
# shield first. A registry (weak) maps vehicles to shields, so copies of the ego (highway-env's
# planners deep-copy vehicles) drive unshielded instead of dragging the wrapper along.
# --------------------------------------------------------------------------------------------
_HOOKED: "weakref.WeakKeyDictionary[Any, SynergisticSimplexShield]" = weakref.WeakKeyDictionary()
_SHIELDED_CLASSES: dict[type, type] = {}


def _shielded_step(self: Any, dt: float) -> None:
    base = type(self).__mro__[1]
    shield = _HOOKED.get(self)
    if shield is None:
        return base.step(self, dt)
    return shield._filtered_step(self, base, float(dt))


def _shielded_class(base: type) -> type:
    if base not in _SHIELDED_CLASSES:
        _SHIELDED_CLASSES[base] = type(
            f"Shielded{base.__name__}", (base,), {"step": _shielded_step, "__module__": __name__, "_synsimplex_base": base}
        )
    return _SHIELDED_CLASSES[base]


@dataclass
class _FrameRecord:
    level: str
    branch: str
    modified: bool
    interventions: tuple[str, ...]
    reason: str
    fault: str | None


# --------------------------------------------------------------------------------------------
# the wrapper
# --------------------------------------------------------------------------------------------
class SynergisticSimplexShield(gym.Wrapper):
    """Shield any policy on a highway-env environment with the Synergistic Simplex safety layer.

    Args:
        env: a highway-env environment (``ContinuousAction`` or ``DiscreteMetaAction``, one
            controlled vehicle), possibly wrapped.
        config: :class:`ShieldConfig` or a dict of its fields.
        ml_detections: optional ``f(env) -> Sequence[DetectedObject | (N, 2) polygon]``: the
            policy's own obstacle detections in the ego frame (M2S coverage test). Without it an
            arbitrary policy sees nothing, and every verified obstacle is unseen.
        recompute: optional S2M replanner ``f(env, guardrails) -> action | None`` (an action of
            the env's action space); without it a rejected plan falls back to the brake.
    """

    def __init__(
        self,
        env: gym.Env,
        config: ShieldConfig | Mapping[str, Any] | None = None,
        *,
        ml_detections: Callable[[Any], Sequence[Any]] | None = None,
        recompute: Callable[[Any, Guardrails], Any] | None = None,
    ) -> None:
        super().__init__(env)
        self.config = config if isinstance(config, ShieldConfig) else ShieldConfig.from_mapping(config)
        base = env.unwrapped
        if not all(hasattr(base, a) for a in ("road", "action_type", "config", "controlled_vehicles")):
            raise ShieldError(
                f"env must be a highway-env environment (road, action_type, config), got {type(base).__name__}"
            )
        from highway_env.envs.common.action import ContinuousAction, DiscreteMetaAction

        if isinstance(base.action_type, ContinuousAction) and type(base.action_type).__name__ == "ContinuousAction":
            self._kind = "continuous"
        elif isinstance(base.action_type, DiscreteMetaAction):
            self._kind = "discrete"
        else:
            raise ShieldError(
                "env action type must be ContinuousAction or DiscreteMetaAction, got "
                f"{type(base.action_type).__name__} (config['action']['type'])"
            )
        if len(base.controlled_vehicles) > 1:
            raise ShieldError(f"env must control one vehicle, got {len(base.controlled_vehicles)} (config['controlled_vehicles'])")
        if ml_detections is not None and not callable(ml_detections):
            raise ShieldError(f"ml_detections must be callable, got {ml_detections!r}")
        if recompute is not None and not callable(recompute):
            raise ShieldError(f"recompute must be callable, got {recompute!r}")
        self._ml_detections = ml_detections
        self._recompute = recompute
        self.lidar_spec = self.config.lidar_spec()
        sim_hz = float(base.config["simulation_frequency"])
        if not (math.isfinite(sim_hz) and sim_hz > 0):
            raise ShieldError(f"env config simulation_frequency must be > 0, got {sim_hz!r}")
        self.dt_s = 1.0 / sim_hz
        period = self.lidar_spec.period_s
        # simulated frames land on simulation steps: the longest gap is a whole number of steps
        self.frame_interval_s = math.ceil(period / self.dt_s - 1e-9) * self.dt_s
        cfg = self.config
        h_min = cfg.h_min_m if cfg.h_min_m is not None else min(cfg.vehicle_height_m, cfg.obstacle_height_m)
        overrides = {"h_min_m": h_min, **cfg.safety}
        overrides.setdefault("lidar_period_s", self.frame_interval_s)
        overrides.setdefault("control_latency_s", cfg.control_latency_s + 0.5 * self.dt_s)
        try:
            self.safety_config = SafetyConfig.for_architecture(cfg.architecture, a_brake_mps2=cfg.a_brake_mps2, **overrides)
        except SafetyConfigError as exc:
            raise ShieldError(f"ShieldConfig.safety: {exc}") from None
        self.safety = SafetyLayer(self.lidar_spec, self.safety_config)
        self.last_step: SafetyStep | None = None
        self._rng = np.random.default_rng(cfg.seed)
        self._reset_state()

    # -- gym API -------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.safety.reset()
        if self.config.seed is None and seed is not None:
            self._rng = np.random.default_rng(seed)
        self._reset_state()
        info = dict(info)
        info["shield"] = self._empty_info()
        return obs, info

    def step(self, action: Any):
        base = self.env.unwrapped
        ego = base.vehicle
        self._begin_policy_step(ego, action)
        cls = type(ego)
        shielded = _shielded_class(cls)
        ego.__class__ = shielded
        _HOOKED[ego] = self
        try:
            obs, reward, terminated, truncated, info = self.env.step(action)
        finally:
            _HOOKED.pop(ego, None)
            if type(ego) is shielded:
                ego.__class__ = cls
        info = dict(info)
        info["shield"] = self._policy_step_info(action)
        return obs, reward, terminated, truncated, info

    # -- state ---------------------------------------------------------------------------------
    def _reset_state(self) -> None:
        self._t_s = 0.0
        self._next_frame_t = 0.0
        self._frames: list[_FrameRecord] = []
        self._snapshot: dict[str, Any] = {}
        self._meta_override: str | None = None
        self._recomputed_dict: dict | None = None
        self._recomputed_meta: str | None = None
        self.last_step = None

    def _begin_policy_step(self, ego: Any, action: Any) -> None:
        self._frames = []
        self._meta_override = None
        self._recomputed_dict = None
        self._recomputed_meta = None
        self._snapshot = {
            "target_speed": getattr(ego, "target_speed", None),
            "speed_index": getattr(ego, "speed_index", None),
            "target_lane_index": getattr(ego, "target_lane_index", None),
        }
        self._action_name = self._meta_name(action) if self._kind == "discrete" else None

    def _meta_name(self, action: Any) -> str:
        actions = self.env.unwrapped.action_type.actions
        try:
            return str(actions[int(np.asarray(action).item())])
        except (KeyError, TypeError, ValueError):
            raise ShieldError(f"discrete action must be one of {dict(actions)}, got {action!r}") from None

    # -- geometry of the scene -----------------------------------------------------------------
    def _sensor_pose(self, ego: Any) -> tuple[float, float, float]:
        x, y, h = he_to_world(ego.position, ego.heading)
        lx = self.config.lidar_x_m
        return x + lx * math.cos(h), y + lx * math.sin(h), h

    def ego_state(self, ego: Any | None = None) -> EgoState:
        """The ego as the safety layer sees it (world pose of the ego-frame origin, m / rad)."""
        ego = ego if ego is not None else self.env.unwrapped.vehicle
        x, y, h = self._sensor_pose(ego)
        length = float(getattr(ego, "LENGTH", 5.0))
        width = float(getattr(ego, "WIDTH", 2.0))
        return EgoState(
            x_m=x,
            y_m=y,
            heading_rad=h,
            speed_mps=max(0.0, float(ego.speed)),
            accel_mps2=float(ego.action.get("acceleration", 0.0)) if isinstance(ego.action, dict) else 0.0,
            lane_index=_lane_id(getattr(ego, "lane_index", None)),
            length_m=length,
            width_m=width,
            front_overhang_m=max(0.0, length / 2.0 - self.config.lidar_x_m),
        )

    def scene_boxes(self, view: Any | None = None, *, exclude: Any | None = None) -> list[Box]:
        """The env's other vehicles and solid road objects as boxes in the sensor frame of ``view``
        (default: the ego); ``exclude`` (default: the ego) is left out."""
        base = self.env.unwrapped
        view = view if view is not None else base.vehicle
        exclude = exclude if exclude is not None else base.vehicle
        cfg = self.config
        boxes_world = []
        vehicles = list(base.road.vehicles)
        for obj in vehicles + list(base.road.objects):
            if obj is exclude or obj is view or not _is_solid_object(obj):
                continue
            default_h = cfg.vehicle_height_m if any(obj is v for v in vehicles) else cfg.obstacle_height_m
            h = float(getattr(obj, "height_m", default_h))
            x, y, yaw = he_to_world(obj.position, obj.heading)
            boxes_world.append(Box((x, y, 0.5 * h), (float(obj.LENGTH), float(obj.WIDTH), h), yaw))
        return boxes_in_sensor_frame(boxes_world, self._sensor_pose(view), self.lidar_spec.mount_height_m)

    def lidar_frame(self, view: Any | None = None, *, exclude: Any | None = None) -> PointCloud:
        """One simulated sweep from the LiDAR of ``view`` (default: the ego), sensor frame."""
        cfg = self.config
        noisy = cfg.noise_std_m > 0 or cfg.dropout > 0
        return simulate(
            self.lidar_spec,
            self.scene_boxes(view, exclude=exclude),
            noise_std_m=cfg.noise_std_m,
            dropout=cfg.dropout,
            rng=self._rng if noisy else None,
        )

    def _segment_lanes(self, view: Any) -> tuple[list[Any], int] | None:
        base = self.env.unwrapped
        try:
            _from, _to, ego_id = view.lane_index
            lanes = base.road.network.graph[_from][_to]
        except (TypeError, KeyError, ValueError):
            return None
        if not lanes or not 0 <= int(ego_id) < len(lanes):
            return None
        return lanes, int(ego_id)

    @staticmethod
    def _lane_of(lanes: list[Any], point_he: np.ndarray) -> int:
        """Index of the lane of the segment containing a highway-env point (nearest if none)."""
        best, best_gap = 0, math.inf
        for i, lane in enumerate(lanes):
            s, r = lane.local_coordinates(point_he)
            gap = abs(r) - 0.5 * lane.width_at(s)
            if gap <= 0:
                return i
            if gap < best_gap:
                best, best_gap = i, gap
        return best

    def lane_estimate(self, view: Any | None = None, path_he: np.ndarray | None = None) -> LaneEstimate | None:
        """Ground-truth lane boundaries of the ego's road segment in the ego frame (M2S input).

        The ego lane is the lane the ego is in *merged with every lane its plan path enters*
        (``path_he``, highway-env frame): a lane change — or any steering — commits the ego to
        those lanes, so an obstacle there is zone 1, not a zone-2/3 obstacle the ego may drive
        into (the zone policy assumes lane keeping; this keeps it sound for any policy).
        """
        view = view if view is not None else self.env.unwrapped.vehicle
        found = self._segment_lanes(view)
        if found is None:
            return None
        lanes, ego_id = found
        cfg = self.config
        lo = hi = ego_id
        if path_he is not None and len(path_he):
            ids = [self._lane_of(lanes, p) for p in np.asarray(path_he, dtype=np.float64)]
            lo, hi = min(lo, *ids), max(hi, *ids)
        s0, _ = lanes[ego_id].local_coordinates(view.position)
        s = np.arange(s0 - cfg.lane_behind_m, s0 + cfg.lane_ahead_m + 1e-9, cfg.lane_step_m)
        pose = self._sensor_pose(view)
        boundaries = []
        for i, lane in enumerate(lanes):
            if i == 0:
                boundaries.append(_he_points_to_ego(_lane_edge(lane, s, -0.5), pose))
            if lo <= i < hi:
                continue  # inside the merged ego lane: no boundary
            boundaries.append(_he_points_to_ego(_lane_edge(lane, s, 0.5), pose))
        try:
            return LaneEstimate(boundaries=tuple(as_polyline(b) for b in boundaries), ego_lane=lo)
        except ValueError:
            return None

    # -- proposals -----------------------------------------------------------------------------
    def _norms(self) -> tuple[float, float]:
        """(max acceleration, max steering angle) used to normalise commands to Control units."""
        at = self.env.unwrapped.action_type
        if self._kind == "continuous":
            return float(max(abs(v) for v in at.acceleration_range)), float(max(abs(v) for v in at.steering_range))
        from highway_env.vehicle.controller import ControlledVehicle

        return 5.0, float(ControlledVehicle.MAX_STEERING_ANGLE)

    def _control_of(self, action_dict: Mapping[str, float]) -> Control:
        acc_max, steer_max = self._norms()
        acc = float(action_dict.get("acceleration", 0.0))
        steer = float(action_dict.get("steering", 0.0))
        return Control(
            throttle=float(np.clip(acc / acc_max, 0.0, 1.0)) if acc > 0 else 0.0,
            brake=float(np.clip(-acc / self.config.a_brake_mps2, 0.0, 1.0)) if acc < 0 else 0.0,
            steer=float(np.clip(-steer / steer_max, -1.0, 1.0)),  # highway-env steering + = right
        )

    def _continuous_path_he(self, view: Any, action_dict: Mapping[str, float]) -> np.ndarray:
        """Constant (acceleration, steering) over the plan horizon, highway-env's bicycle model
        (highway-env frame; stops at standstill)."""
        cfg = self.config
        acc = float(action_dict.get("acceleration", 0.0))
        delta = float(action_dict.get("steering", 0.0))
        v = max(0.0, float(view.speed))
        x, y = float(view.position[0]), float(view.position[1])
        h = float(view.heading)
        beta = math.atan(0.5 * math.tan(delta))
        half_length = 0.5 * float(getattr(view, "LENGTH", 5.0))
        pts = [(x, y)]
        n = max(1, int(math.ceil(cfg.plan_horizon_s / 0.1)))
        dt = cfg.plan_horizon_s / n
        for _ in range(n):
            x += v * math.cos(h + beta) * dt
            y += v * math.sin(h + beta) * dt
            h += v * math.sin(beta) / half_length * dt
            v = max(0.0, v + acc * dt)
            pts.append((x, y))
        return np.asarray(pts)

    def _lane_path_he(self, view: Any, target_lane_index: Any) -> np.ndarray:
        """Path of highway-env's lane controller towards the target lane's centre line (highway-env
        frame). The lateral offset r decays as the P-controller makes it (time constant
        TAU_LATERAL: r(s) = r0·exp(−Δs / (v·τ))), never faster than its 45° heading limit allows
        (|Δr| ≤ Δs)."""
        cfg = self.config
        base = self.env.unwrapped
        try:
            lane = base.road.network.get_lane(target_lane_index)
        except (KeyError, IndexError, TypeError, ValueError):
            lane = view.lane
        s0, r0 = lane.local_coordinates(view.position)
        v = max(1.0, float(view.speed))
        tau = float(getattr(view, "TAU_LATERAL", 0.6))
        length = max(v * cfg.plan_horizon_s, 10.0)
        ds = np.linspace(0.0, length, 41)
        r = np.sign(r0) * np.maximum(abs(r0) * np.exp(-ds / (v * tau)), abs(r0) - ds)
        pts = np.array([lane.position(s0 + d, ri) for d, ri in zip(ds, r)])
        pts[0] = np.asarray(view.position, dtype=np.float64)
        return pts

    def _plan_and_path(self, view: Any, action_dict: Mapping[str, float], cap: float) -> tuple[Plan, np.ndarray]:
        """The plan of a command (ego frame of ``view``) and its path in the highway-env frame.

        The plan's target speed is min(target, cap): the shield's own speed governor holds the
        executed command at the cap, so the ego cannot follow a faster target.
        """
        if self._kind == "continuous":
            path_he = self._continuous_path_he(view, action_dict)
            period = 1.0 / float(self.env.unwrapped.config["policy_frequency"])
            target = float(view.speed) + float(action_dict.get("acceleration", 0.0)) * period
            lane_id = _lane_id(getattr(view, "lane_index", None))
        else:
            target_index = getattr(view, "target_lane_index", None) or view.lane_index
            path_he = self._lane_path_he(view, target_index)
            target = float(getattr(view, "target_speed", view.speed))
            lane_id = _lane_id(target_index)
        path = _he_points_to_ego(path_he, self._sensor_pose(view))
        path[0] = (0.0, 0.0)
        plan = Plan(
            target_speed_mps=min(max(0.0, target), cap),
            target_lane=lane_id,
            path=as_polyline(path),
            horizon_s=self.config.plan_horizon_s,
        )
        return plan, path_he

    def speed_cap_mps(self, ego: Any | None = None) -> float:
        """v_max_safe for this ego (m/s; inf when the safety config sets no cap)."""
        ego = ego if ego is not None else self.env.unwrapped.vehicle
        s = self.safety.safe_speed(self.ego_state(ego).front_overhang_m)
        return float(s) if isinstance(s, (int, float)) else float(s.v_max_mps)

    def _proposal(self, view: Any, action_dict: Mapping[str, float], source: str, **meta: Any) -> Proposal:
        plan, path_he = self._plan_and_path(view, action_dict, self.speed_cap_mps(view))
        detections: tuple[Any, ...] = ()
        if self._ml_detections is not None:
            detections = tuple(self._ml_detections(self.env))
        return Proposal(
            control=self._control_of(action_dict),
            plan=plan,
            detections=detections,
            lanes=self.lane_estimate(view, path_he),
            ego_speed_mps=max(0.0, float(view.speed)),
            meta={"source": source, "action_dict": dict(action_dict), **meta},
        )

    def _view(self, ego: Any, position: np.ndarray, heading: float, speed: float) -> Any:
        """A shallow copy of the ego at another state (never shielded, never stepped)."""
        view = copy.copy(ego)
        if type(view) in _SHIELDED_CLASSES.values():
            view.__class__ = type(view)._synsimplex_base
        view.position = np.asarray(position, dtype=np.float64)
        view.heading = float(heading)
        view.speed = float(speed)
        road = self.env.unwrapped.road
        view.lane_index = road.network.get_closest_lane_index(view.position, view.heading)
        view.lane = road.network.get_lane(view.lane_index)
        return view

    def _predict(self, ego: Any, action_dict: Mapping[str, float], dt: float) -> Any:
        """The ego after one simulation step with this command (highway-env's Euler step)."""
        acc = float(action_dict.get("acceleration", 0.0))
        delta = float(action_dict.get("steering", 0.0))
        v = float(ego.speed)
        beta = math.atan(0.5 * math.tan(delta))
        h = float(ego.heading)
        pos = np.asarray(ego.position, dtype=np.float64) + v * np.array([math.cos(h + beta), math.sin(h + beta)]) * dt
        h_new = h + v * math.sin(beta) / (0.5 * float(getattr(ego, "LENGTH", 5.0))) * dt
        v_new = v + acc * dt
        if self.config.prevent_reverse:
            v_new = max(0.0, v_new)
        return self._view(ego, pos, h_new, v_new)

    def _recompute_proposal(self, ego: Any, view: Any, guardrails: Guardrails) -> Proposal | None:
        """S2M: ask the user's replanner for an action and turn it into a proposal (evaluated,
        like every proposal, at the state one simulation step ahead: ``view``)."""
        if self._recompute is None:
            return None
        action = self._recompute(self.env, guardrails)
        if action is None:
            return None
        base = self.env.unwrapped
        if self._kind == "continuous":
            action_dict = dict(base.action_type.get_action(np.asarray(action, dtype=np.float64)))
            return self._proposal(self._predict(ego, action_dict, self.dt_s), action_dict, "recomputed", action=action)
        name = self._meta_name(action)
        # act() only re-binds attributes (targets, action dict): a shallow copy predicts it
        trial = self._view(ego, ego.position, ego.heading, ego.speed)
        trial.act(name)
        view = self._predict(trial, trial.action, self.dt_s)
        return self._proposal(view, trial.action, "recomputed", action=action, meta_action=name)

    # -- the per-frame filter ------------------------------------------------------------------
    def _filtered_step(self, ego: Any, base_cls: type, dt: float) -> None:
        """Run the safety layer on the ego's command for this frame, apply the filtered command."""
        proposed = dict(ego.action)
        if self._recomputed_dict is not None and self._kind == "continuous":
            proposed = dict(self._recomputed_dict)  # an accepted S2M replan holds for the policy period
        filtered, record = self._decide(ego, proposed, dt)
        self._frames.append(record)
        ego.action = filtered
        try:
            base_cls.step(ego, dt)
        finally:
            # highway-env re-uses a continuous action every frame: restore the policy's
            ego.action = proposed
            self._t_s += dt

    def _decide(self, ego: Any, proposed: dict, dt: float) -> tuple[dict, _FrameRecord]:
        """One safety decision for one simulation step.

        The safety layer judges the state the proposed command leads to at the end of this step
        (one-step look-ahead): highway-env holds a command for a whole step and its controllers
        can command large accelerations (the speed P-controller gives ~30 m/s² from standstill),
        so a state judged safe at the start of the step could be past the braking point at its
        end. Judging the successor state keeps the invariant "not critical, or braking" from one
        step to the next; braking only ever widens the margin (DESIGN.md "Braking zone").
        """
        view = self._predict(ego, proposed, dt)
        cloud = None
        if self._t_s >= self._next_frame_t - 1e-9:
            cloud = self.lidar_frame(view, exclude=ego)  # static world: cast from where the ego will be
            while self._next_frame_t <= self._t_s + 1e-9:
                self._next_frame_t += self.frame_interval_s
        proposal = self._proposal(view, proposed, "policy")
        step = self.safety.step(
            self._t_s,
            cloud,
            self.ego_state(view),
            proposal,
            (lambda g: self._recompute_proposal(ego, view, g)) if self.safety_config.use_s2m else None,
        )
        self.last_step = step
        acc = float(proposed.get("acceleration", 0.0))
        steering = float(proposed.get("steering", 0.0))
        _, steer_max = self._norms()
        used = step.proposal_used
        if used is not None and used is not proposal:  # S2M: a recomputed plan was accepted
            acc, steering = self._apply_recomputed(ego, used)
        ctrl = step.control
        emergency = step.level == "brake" or step.fault is not None or (ctrl.throttle == 0.0 and ctrl.brake >= 1.0)
        if emergency:
            acc = -self.config.a_brake_mps2
            steering = -ctrl.steer * steer_max
            self._as_slower(ego)
        elif ctrl.throttle == 0.0 and (acc > 0.0 or ctrl.brake > 0.0):
            # throttle release / speed cap: no positive acceleration, the policy's braking kept,
            # plus the governor's brake above cap + margin
            acc = min(acc, 0.0, -ctrl.brake * self.config.a_brake_mps2)
            self._cancel_faster(ego)
        v = float(ego.speed)
        if self.config.prevent_reverse and acc < 0.0:
            acc = max(acc, -max(v, 0.0) / dt)  # stop exactly at standstill, never roll backwards
        filtered = dict(proposed, acceleration=acc, steering=steering)
        modified = not (math.isclose(acc, proposed.get("acceleration", 0.0), abs_tol=1e-12)
                        and math.isclose(steering, proposed.get("steering", 0.0), abs_tol=1e-12))
        return filtered, _FrameRecord(step.level, step.branch, modified, tuple(step.interventions), step.reason, step.fault)

    def _apply_recomputed(self, ego: Any, used: Proposal) -> tuple[float, float]:
        action_dict = dict(used.meta.get("action_dict", {}))
        if self._kind == "discrete":
            name = used.meta.get("meta_action")
            if name and self._recomputed_meta is None:
                ego.act(name)  # adopt the replanned meta-action for real (targets change)
                self._recomputed_meta = name
                action_dict = dict(ego.action)
        else:
            self._recomputed_dict = action_dict
        return float(action_dict.get("acceleration", 0.0)), float(action_dict.get("steering", 0.0))

    def _as_slower(self, ego: Any) -> None:
        """Discrete: the emergency brake acts as SLOWER (lowest target speed below the current)."""
        if self._kind != "discrete":
            return
        if hasattr(ego, "speed_to_index") and hasattr(ego, "target_speeds"):
            idx = int(np.clip(int(ego.speed_to_index(ego.speed)) - 1, 0, ego.target_speeds.size - 1))
            ego.speed_index = idx
            ego.target_speed = float(ego.index_to_speed(idx))
        elif hasattr(ego, "target_speed"):
            ego.target_speed = max(0.0, float(ego.target_speed) - float(getattr(ego, "DELTA_SPEED", 5.0)))
        if self._recomputed_meta is None and self._snapshot.get("target_lane_index") is not None:
            ego.target_lane_index = self._snapshot["target_lane_index"]  # SLOWER changes no lane
        self._meta_override = "SLOWER"

    def _cancel_faster(self, ego: Any) -> None:
        """Discrete: throttle release / speed cap cancels FASTER (the target speed is restored)."""
        if self._kind != "discrete" or self._action_name != "FASTER" or self._meta_override == "SLOWER":
            return
        snap = self._snapshot
        if snap.get("target_speed") is not None:
            ego.target_speed = snap["target_speed"]
        if snap.get("speed_index") is not None:
            ego.speed_index = snap["speed_index"]
        self._meta_override = "IDLE"

    # -- info ----------------------------------------------------------------------------------
    def _empty_info(self) -> dict[str, Any]:
        return {
            "level": "none",
            "branch": "accepted",
            "modified": False,
            "action": None,
            "effective_action": None,
            "interventions": {"throttle_release": 0, "brake": 0, "speed_cap": 0},
            "frames": 0,
            "obstacles": [],
            "speed_cap_mps": float(self.safety.speed_cap_mps),
            "reason": "",
            "fault": None,
        }

    def _policy_step_info(self, action: Any) -> dict[str, Any]:
        out = self._empty_info()
        frames = self._frames
        if frames:
            worst = max(frames, key=lambda r: (LEVEL_RANK[r.level], _BRANCH_RANK[r.branch]))
            out["level"] = worst.level
            out["branch"] = max((r.branch for r in frames), key=_BRANCH_RANK.__getitem__)
            out["modified"] = any(r.modified for r in frames) or self._meta_override is not None
            out["reason"] = worst.reason
            out["fault"] = next((r.fault for r in frames if r.fault), None)
            for r in frames:
                for kind in r.interventions:
                    out["interventions"][kind] = out["interventions"].get(kind, 0) + 1
        out["frames"] = len(frames)
        if self._kind == "discrete":
            out["action"] = self._action_name
            out["effective_action"] = self._recomputed_meta or self._meta_override or self._action_name
        else:
            out["action"] = [float(a) for a in np.asarray(action, dtype=np.float64).ravel()]
        if self.last_step is not None:
            out["obstacles"] = [_obstacle_info(o) for o in self.last_step.verified_obstacles]
            out["speed_cap_mps"] = float(self.last_step.speed_cap_mps)
        return out


def _obstacle_info(o: Any) -> dict[str, Any]:
    """JSON-ready view of a verified obstacle (ego frame)."""
    from shapely.ops import nearest_points

    p = nearest_points(o.footprint, Point(0.0, 0.0))[0]
    c = o.footprint.centroid
    return {
        "closest_xy_m": [float(p.x), float(p.y)],
        "centroid_xy_m": [float(c.x), float(c.y)],
        "distance_m": float(o.distance_m),
        "height_m": float(o.height_m),
        "n_points": int(o.n_points),
        "seen": bool(o.seen),
        "zone": int(o.zone),
        "critical": bool(o.critical),
    }


__all__ = [
    "ARCHITECTURES",
    "ShieldConfig",
    "ShieldError",
    "SynergisticSimplexShield",
    "he_to_world",
    "world_to_ego",
]
