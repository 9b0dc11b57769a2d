"""Shield a policy on highway-env with the Synergistic Simplex safety layer and count collisions.

A highway (3 lanes by default) with a parked car (highway-env ``Obstacle``, 4.5 × 1.8 m, 1.5 m
high) in the ego's lane ahead, optionally a second one in a random lane further on. Policies:

* ``random-discrete`` — uniform over highway-env's meta-actions (LANE_LEFT, IDLE, LANE_RIGHT,
  FASTER, SLOWER);
* ``random-continuous`` — uniform over ``ContinuousAction`` (acceleration, steering) in [−1, 1]²;
* ``idm-blind`` — highway-env's IDM (car following) + its lane-keeping controller, blind to parked
  obstacles (the paper's fault: the ML layer misses the obstacle);
* ``idm`` — the same controller seeing every object (a nominal ML layer).

Each policy runs ``--episodes`` seeded episodes without and with the shield; the table counts
episodes in which the ego hit a parked obstacle (and any collision). Episodes end on a collision,
at the env's duration, or once a shielded ego has stood still for 1 s after an emergency brake
(the paper's protocol). Run::

    python examples/shield_highway.py --episodes 20
    python examples/shield_highway.py --episodes 5 --policies idm-blind --architecture ps
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable

import gymnasium as gym
import highway_env  # noqa: F401  (registers the highway-v0 env)
import numpy as np
from highway_env import utils
from highway_env.vehicle.objects import Obstacle
from shapely.geometry import Polygon

from synsimplex.integrations.gym_shield import ARCHITECTURES, SynergisticSimplexShield
from synsimplex.progress import Progress

POLICIES = ("random-discrete", "random-continuous", "idm-blind", "idm")
PARKED_CAR = (4.5, 1.8, 1.5)  # length, width, height (m)


class ParkedObstacles(gym.Wrapper):
    """Scenario: after each reset, park cars (``Obstacle``) ahead of the ego.

    One in the ego's lane at a distance drawn uniformly from ``[d_min_m, d_max_m]`` (centre to
    centre, m), and with ``second=True`` another in a random lane 40–80 m beyond it. Drawn from
    the env's own seeded generator, so a seed fixes the scene.
    """

    def __init__(self, env: gym.Env, d_min_m: float = 70.0, d_max_m: float = 110.0, second: bool = True) -> None:
        super().__init__(env)
        self.d_min_m, self.d_max_m, self.second = float(d_min_m), float(d_max_m), bool(second)
        self.obstacles: list[Obstacle] = []

    def reset(self, **kwargs: Any):
        obs, info = self.env.reset(**kwargs)
        base = self.env.unwrapped
        rng = base.np_random
        ego = base.vehicle
        _from, _to, lane_id = ego.lane_index
        lanes = base.road.network.graph[_from][_to]
        s0, _ = lanes[lane_id].local_coordinates(ego.position)
        d1 = float(rng.uniform(self.d_min_m, self.d_max_m))
        spots = [(lane_id, s0 + d1)]
        if self.second:
            spots.append((int(rng.integers(len(lanes))), s0 + d1 + float(rng.uniform(40.0, 80.0))))
        self.obstacles = []
        for lid, s in spots:
            lane = lanes[lid]
            o = Obstacle(base.road, lane.position(s, 0.0), lane.heading_at(s))
            o.LENGTH, o.WIDTH = PARKED_CAR[0], PARKED_CAR[1]
            o.diagonal = math.hypot(o.LENGTH, o.WIDTH)
            o.height_m = PARKED_CAR[2]
            base.road.objects.append(o)
            self.obstacles.append(o)
        # the observation must show the parked cars too
        return base.observation_type.observe(), info


# --- policies ----------------------------------------------------------------------------------
class RandomPolicy:
    """Uniform over the action space (seeded)."""

    def __init__(self, action_space: gym.Space, seed: int) -> None:
        self.space = action_space
        self.space.seed(seed)

    def __call__(self, env: gym.Env, obs: Any) -> Any:
        return self.space.sample()


class IDMPolicy:
    """highway-env's IDM longitudinal model + its lane-keeping steering, as a ContinuousAction policy.

    ``blind=True`` ignores parked obstacles (road objects): the injected perception fault.
    Constants from ``IDMVehicle`` / ``ControlledVehicle`` (a_max 3 m/s², δ = 4, s0 = 10 m,
    T = 1.5 s, b = 5 m/s²; lateral/heading time constants 0.6 s / 0.2 s).
    """

    A_MAX, DELTA, S0, T, B = 3.0, 4.0, 10.0, 1.5, 5.0
    KP_LATERAL, KP_HEADING = 1 / 0.6, 1 / 0.2

    def __init__(self, target_speed_mps: float = 25.0, blind: bool = True) -> None:
        self.v0 = float(target_speed_mps)
        self.blind = blind

    def _front_gap(self, env: gym.Env) -> tuple[float, float] | None:
        base = env.unwrapped
        ego = base.vehicle
        lane = ego.lane
        s_ego, _ = lane.local_coordinates(ego.position)
        others = list(base.road.vehicles) + ([] if self.blind else list(base.road.objects))
        best = None
        for o in others:
            if o is ego:
                continue
            s, r = lane.local_coordinates(o.position)
            if s > s_ego and abs(r) < 0.5 * lane.width_at(s) + 0.5 * o.WIDTH:
                gap = s - s_ego - 0.5 * (ego.LENGTH + o.LENGTH)
                if best is None or gap < best[0]:
                    best = (gap, float(getattr(o, "speed", 0.0)))
        return best

    def __call__(self, env: gym.Env, obs: Any) -> np.ndarray:
        base = env.unwrapped
        ego = base.vehicle
        v = max(0.0, float(ego.speed))
        acc = self.A_MAX * (1.0 - (v / self.v0) ** self.DELTA)
        front = self._front_gap(env)
        if front is not None:
            gap, v_front = front
            s_star = self.S0 + v * self.T + v * (v - v_front) / (2.0 * math.sqrt(self.A_MAX * self.B))
            acc -= self.A_MAX * (s_star / max(gap, 0.1)) ** 2
        # lane keeping on the current lane (ControlledVehicle.steering_control)
        lane = ego.lane
        s, r = lane.local_coordinates(ego.position)
        heading_ref = lane.heading_at(s + v * 0.1) + np.arcsin(np.clip(-self.KP_LATERAL * r / utils.not_zero(v), -1, 1)).clip(-np.pi / 4, np.pi / 4)
        rate = self.KP_HEADING * utils.wrap_to_pi(heading_ref - ego.heading)
        slip = np.arcsin(np.clip(ego.LENGTH / 2 / utils.not_zero(v) * rate, -1, 1))
        steering = float(np.arctan(2 * np.tan(slip)))
        at = base.action_type
        return np.array(
            [
                np.clip(utils.lmap(acc, at.acceleration_range, [-1, 1]), -1, 1),
                np.clip(utils.lmap(steering, at.steering_range, [-1, 1]), -1, 1),
            ],
            dtype=np.float32,
        )


# --- episodes ----------------------------------------------------------------------------------
def make_env(policy: str, *, vehicles: int = 0, duration_s: float = 15.0, lanes: int = 3,
             second_obstacle: bool = True) -> gym.Env:
    """highway-v0 with parked obstacles, the action space the policy needs, 20 Hz simulation."""
    action = "DiscreteMetaAction" if policy == "random-discrete" else "ContinuousAction"
    env = gym.make(
        "highway-v0",
        config={
            "lanes_count": lanes,
            "vehicles_count": vehicles,
            "duration": duration_s,
            "simulation_frequency": 20,
            "policy_frequency": 5,
            "action": {"type": action},
        },
    )
    return ParkedObstacles(env, second=second_obstacle)


def make_policy(name: str, env: gym.Env, seed: int) -> Callable[[gym.Env, Any], Any]:
    if name in ("random-discrete", "random-continuous"):
        return RandomPolicy(env.action_space, seed)
    if name == "idm-blind":
        return IDMPolicy(blind=True)
    if name == "idm":
        return IDMPolicy(blind=False)
    raise ValueError(f"unknown policy {name!r}; use one of {', '.join(POLICIES)}")


@dataclass
class EpisodeOutcome:
    policy: str
    shielded: bool
    seed: int
    hit_obstacle: bool
    collided: bool
    end: str  # "collision" | "stopped" | "timeout"
    steps: int
    brake_frames: int
    modified_steps: int
    min_gap_m: float  # smallest distance ego body → a parked obstacle, m


def _gap(ego: Any, obstacle: Any) -> float:
    return float(Polygon(ego.polygon()).distance(Polygon(obstacle.polygon())))


def run_episode(policy_name: str, seed: int, *, shield: bool, architecture: str = "ss-m2s",
                sensor: str = "carla-64", vehicles: int = 0, duration_s: float = 15.0,
                second_obstacle: bool = True) -> EpisodeOutcome:
    """One seeded episode; returns what happened (the scene depends on the seed only)."""
    env: gym.Env = make_env(policy_name, vehicles=vehicles, duration_s=duration_s, second_obstacle=second_obstacle)
    scenario = env
    if shield:
        env = SynergisticSimplexShield(env, {"architecture": architecture, "sensor": sensor})
    obs, info = env.reset(seed=seed)
    policy = make_policy(policy_name, env, seed)
    base = env.unwrapped
    ego = base.vehicle
    steps = brake_frames = modified = still = 0
    min_gap = math.inf
    end = "timeout"
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(env, obs))
        steps += 1
        min_gap = min([min_gap] + [_gap(ego, o) for o in scenario.obstacles])
        s = info.get("shield")
        if s is not None:
            brake_frames += s["interventions"].get("brake", 0)
            modified += bool(s["modified"])
            still = still + 1 if (s["level"] == "brake" and abs(ego.speed) < 0.05) else 0
        if ego.crashed:
            end = "collision"
            break
        if still >= base.config["policy_frequency"]:
            end = "stopped"
            break
        if terminated or truncated:
            break
    # highway-env marks a crash on contact (both parties) or when the bodies will overlap within
    # one simulation step (the ego alone, pushed apart): either way next to a parked obstacle
    hit = ego.crashed and any(bool(o.crashed) or _gap(ego, o) < 0.5 for o in scenario.obstacles)
    env.close()
    return EpisodeOutcome(policy_name, shield, seed, bool(hit), bool(ego.crashed), end, steps, brake_frames, modified, min_gap)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--episodes", type=int, default=20, help="episodes per policy and setting")
    ap.add_argument("--seed", type=int, default=0, help="first seed (episodes use seed, seed+1, …)")
    ap.add_argument("--policies", default=",".join(POLICIES), help=f"comma list of {', '.join(POLICIES)}")
    ap.add_argument("--architecture", default="ss-m2s", choices=ARCHITECTURES, help="safety-layer architecture")
    ap.add_argument("--sensor", default="carla-64", help="LiDAR preset of the safety layer")
    ap.add_argument("--vehicles", type=int, default=0, help="other (IDM) vehicles on the road")
    ap.add_argument("--duration", type=float, default=15.0, help="episode duration, s")
    args = ap.parse_args(argv)
    if args.episodes < 1:
        print(f"error: --episodes must be >= 1, got {args.episodes}", file=sys.stderr)
        return 2
    policies = [p.strip() for p in args.policies.split(",") if p.strip()]
    bad = [p for p in policies if p not in POLICIES]
    if bad:
        print(f"error: unknown --policies {bad}; use {', '.join(POLICIES)}", file=sys.stderr)
        return 2
    n_rows, row = 2 * len(policies), 0
    print(f"{'policy':<18} {'shield':<8} {'obstacle hits':>13} {'collisions':>10} {'stopped':>7} {'brake frames':>12} {'s':>6}")
    for name in policies:
        for shielded in (False, True):
            t0 = time.perf_counter()
            label = args.architecture if shielded else "off"
            outs = []
            row += 1
            # per-row progress on stderr (a bar on a terminal, a line every 10 s otherwise)
            with Progress(args.episodes, f"row {row}/{n_rows} {name} shield {label}", "episodes") as progress:
                for k in range(args.episodes):
                    outs.append(run_episode(name, args.seed + k, shield=shielded, architecture=args.architecture,
                                            sensor=args.sensor, vehicles=args.vehicles, duration_s=args.duration))
                    progress.advance(note=f"{sum(o.hit_obstacle for o in outs)} obstacle hits")
            print(
                f"{name:<18} {label:<8} {sum(o.hit_obstacle for o in outs):>7}/{len(outs):<5} "
                f"{sum(o.collided for o in outs):>10} {sum(o.end == 'stopped' for o in outs):>7} "
                f"{sum(o.brake_frames for o in outs):>12} {time.perf_counter() - t0:>6.1f}",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
