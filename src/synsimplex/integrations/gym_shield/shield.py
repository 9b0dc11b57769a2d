"""A gymnasium wrapper that shields any policy on a highway-env environment with the Synergistic
Simplex safety layer (paper §Application to AVs; docs/integrations.md; docs/design.md "Integrations").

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
``branch`` (Algorithm 1's branch of the decisive frame), ``modified`` (the action changed: another
meta-action, or another acceleration / steering in some frame than the policy's command gives —
the no-reverse clamp at standstill does not count), ``action`` / ``effective_action``
(meta-action names for discrete actions), ``interventions`` (frame counts per kind),
``obstacles`` (verified obstacles of the last frame: closest point and distance in the ego frame,
zone, seen, critical, height), ``speed_cap_mps``, ``reason``, ``fault``.

A bad action (``step(2.5)``, ``step(True)``, a continuous action of the wrong shape, NaN) is
refused with a :class:`ShieldError` naming it and the expected space, before the env moves
(:mod:`.actions`).

The parts: :mod:`.config` (``ShieldConfig``), :mod:`.actions` (action validation), :mod:`.frames`
(frame conversions), :mod:`.hook` (the per-frame hook), :mod:`.scene` (LiDAR and lanes),
:mod:`.proposals` (commands as proposals), :mod:`.info` (``info["shield"]``), this module (the
wrapper and the per-frame decision).
"""

from __future__ import annotations

import math
from typing import Any, Callable, Mapping, Sequence

import gymnasium as gym
import numpy as np

from synsimplex.integrations.gym_shield.config import ShieldConfig, ShieldError
from synsimplex.integrations.gym_shield.hook import _HOOKED, _shielded_class
from synsimplex.integrations.gym_shield.info import FrameRecord, InfoMixin
from synsimplex.integrations.gym_shield.proposals import ProposalMixin
from synsimplex.integrations.gym_shield.scene import SceneMixin
from synsimplex.mission.types import Guardrails, Proposal
from synsimplex.safety.layer import SafetyConfig, SafetyConfigError, SafetyLayer, SafetyStep


class SynergisticSimplexShield(SceneMixin, ProposalMixin, InfoMixin, gym.Wrapper, gym.utils.RecordConstructorArgs):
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
        # recorded so that gymnasium can rebuild the wrapper from env.spec (check_env, make_vec, …)
        gym.utils.RecordConstructorArgs.__init__(self, config=config, ml_detections=ml_detections,
                                                 recompute=recompute)
        gym.Wrapper.__init__(self, env)
        self.config = config if isinstance(config, ShieldConfig) else ShieldConfig.from_mapping(config)
        base = env.unwrapped
        self._kind = self._action_kind(base)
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
        self.safety_config = self._safety_config()
        # clock=None: highway-env time is virtual, so the detector's wall time is not a frame age
        # (the latency chain budgets the declared detection deadline instead; docs/safety.md)
        self.safety = SafetyLayer(self.lidar_spec, self.safety_config, clock=None)
        self.last_step: SafetyStep | None = None
        self._rng = np.random.default_rng(self.config.seed)
        self._reset_state()

    @staticmethod
    def _action_kind(base: Any) -> str:
        """The action type ("continuous" or "discrete") of a one-vehicle highway-env environment
        (docs/integrations.md); ShieldError naming the config field otherwise."""
        if not all(hasattr(base, a) for a in ("road", "action_type", "config", "controlled_vehicles")):
            raise ShieldError(
                f"env must be a highway-env environment (road, action_type, config), got {type(base).__name__}"
            )
        from highway_env.envs.common.action import ContinuousAction, DiscreteMetaAction

        if isinstance(base.action_type, ContinuousAction) and type(base.action_type).__name__ == "ContinuousAction":
            kind = "continuous"
        elif isinstance(base.action_type, DiscreteMetaAction):
            kind = "discrete"
        else:
            raise ShieldError(
                "env action type must be ContinuousAction or DiscreteMetaAction, got "
                f"{type(base.action_type).__name__} (config['action']['type'])"
            )
        if len(base.controlled_vehicles) > 1:
            raise ShieldError(f"env must control one vehicle, got {len(base.controlled_vehicles)} (config['controlled_vehicles'])")
        return kind

    def _safety_config(self) -> SafetyConfig:
        """The safety layer's configuration for this environment: the architecture's, with the
        latency chain of the simulation step and ``ShieldConfig.safety`` on top (docs/safety.md)."""
        cfg = self.config
        h_min = cfg.h_min_m if cfg.h_min_m is not None else min(cfg.vehicle_height_m, cfg.obstacle_height_m)
        overrides = {"h_min_m": h_min, **cfg.safety}
        overrides.setdefault("lidar_period_s", self.frame_interval_s)
        overrides.setdefault("control_latency_s", cfg.control_latency_s + 0.5 * self.dt_s)
        overrides.setdefault("control_period_s", self.dt_s)  # the layer decides once per simulation step
        # highway-env applies the commanded acceleration in the same simulation step: no brake dead
        # time or pressure ramp to budget (a plant with one sets these through ShieldConfig.safety)
        overrides.setdefault("actuator_dead_time_s", 0.0)
        overrides.setdefault("brake_ramp_s", 0.0)
        try:
            return SafetyConfig.for_architecture(cfg.architecture, a_brake_mps2=cfg.a_brake_mps2, **overrides)
        except SafetyConfigError as exc:
            raise ShieldError(f"ShieldConfig.safety: {exc}") from None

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
        action = self._checked_action(action)  # ShieldError before anything moves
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
        self._frames: list[FrameRecord] = []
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

    def _decide(self, ego: Any, proposed: dict, dt: float) -> tuple[dict, FrameRecord]:
        """One safety decision for one simulation step.

        The safety layer judges the state the proposed command leads to at the end of this step
        (one-step look-ahead): highway-env holds a command for a whole step and its controllers
        can command large accelerations (the speed P-controller gives ~30 m/s² from standstill),
        so a state judged safe at the start of the step could be past the braking point at its
        end. Judging the successor state keeps the invariant "not critical, or braking" from one
        step to the next; braking only ever widens the margin (docs/design.md "Braking zone").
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
        if self._is_emergency(step, proposal):
            acc = -self.config.a_brake_mps2
            steering = -ctrl.steer * steer_max
            self._as_slower(ego)
        elif ctrl.throttle == 0.0 and (acc > 0.0 or ctrl.brake > 0.0):
            # throttle release / speed cap: no positive acceleration, the policy's braking kept,
            # plus the governor's brake above cap + margin
            acc = min(acc, 0.0, -ctrl.brake * self.config.a_brake_mps2)
            self._cancel_faster(ego)
        v = float(ego.speed)
        acc = self._no_reverse(acc, v, dt)
        filtered = dict(proposed, acceleration=acc, steering=steering)
        # the policy's own command after the same clamp: a clamp alone is no modification
        policy_acc = self._no_reverse(float(proposed.get("acceleration", 0.0)), v, dt)
        modified = not (math.isclose(acc, policy_acc, abs_tol=1e-12)
                        and math.isclose(steering, float(proposed.get("steering", 0.0)), abs_tol=1e-12))
        return filtered, FrameRecord(step.level, step.branch, modified, tuple(step.interventions), step.reason, step.fault)

    @staticmethod
    def _is_emergency(step: SafetyStep, proposal: Proposal) -> bool:
        """The safety layer brakes: its brake response, a fault, or a full brake it chose itself
        (Algorithm 1's a_safe). The policy's own full brake passed through unchanged is not an
        emergency: the policy keeps its (possibly harder) deceleration and the action is unmodified."""
        ctrl = step.control
        full_brake = ctrl.throttle == 0.0 and ctrl.brake >= 1.0
        return step.level == "brake" or step.fault is not None or (full_brake and ctrl != proposal.control)

    def _no_reverse(self, acc: float, speed_mps: float, dt: float) -> float:
        """With ``prevent_reverse``: stop exactly at standstill, never roll backwards (m/s²)."""
        if self.config.prevent_reverse and acc < 0.0:
            return max(acc, -max(speed_mps, 0.0) / dt)
        return acc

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
