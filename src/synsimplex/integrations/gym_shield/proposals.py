"""The policy's command as a :class:`~synsimplex.mission.types.Proposal` (control, plan, path,
lanes), the one-step look-ahead state, and the S2M replanner's proposals. A mixin of the shield.
"""

from __future__ import annotations

import copy
import math
from typing import Any, Mapping

import numpy as np

from synsimplex import libm
from synsimplex.integrations.gym_shield.actions import continuous_action, discrete_action
from synsimplex.integrations.gym_shield.frames import _he_points_to_ego, _lane_id
from synsimplex.integrations.gym_shield.hook import unshielded_class
from synsimplex.mission.types import Control, Guardrails, Plan, Proposal, as_polyline


class ProposalMixin:
    """Proposals of :class:`~synsimplex.integrations.gym_shield.SynergisticSimplexShield`
    (needs ``env``, ``config``, ``safety``, ``dt_s``, ``_kind``, ``_ml_detections``, ``_recompute``)."""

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
        r = np.sign(r0) * np.maximum(abs(r0) * libm.exp(-ds / (v * tau)), abs(r0) - ds)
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
        view.__class__ = unshielded_class(type(view))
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
            checked = self._checked_action(action, where="recompute() action")
            action_dict = dict(base.action_type.get_action(checked))
            return self._proposal(self._predict(ego, action_dict, self.dt_s), action_dict, "recomputed", action=action)
        name = self._meta_name(action, where="recompute() action")
        # act() only re-binds attributes (targets, action dict): a shallow copy predicts it
        trial = self._view(ego, ego.position, ego.heading, ego.speed)
        trial.act(name)
        view = self._predict(trial, trial.action, self.dt_s)
        return self._proposal(view, trial.action, "recomputed", action=action, meta_action=name)

    # -- the policy's actions ------------------------------------------------------------------
    def _checked_action(self, action: Any, *, where: str = "action") -> Any:
        """The action validated against the env's space (docs/integrations.md "Bad actions"):
        a Python int for discrete meta-actions, a float64 array for continuous ones."""
        at = self.env.unwrapped.action_type
        if self._kind == "discrete":
            return discrete_action(action, at.actions, where=where)
        names = tuple(n for n, on in (("acceleration", at.longitudinal), ("steering", at.lateral)) if on)
        return continuous_action(action, tuple(at.space().shape), names, where=where)

    def _meta_name(self, action: Any, *, where: str = "action") -> str:
        """The meta-action name of a discrete action (validated)."""
        actions = self.env.unwrapped.action_type.actions
        return str(actions[discrete_action(action, actions, where=where)])
