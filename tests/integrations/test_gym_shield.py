"""The gymnasium shield on highway-env: frames, action mapping, and closed-loop collisions.

Closed-loop seeds were measured (examples/shield_highway.py, 8 s episodes, carla-64, ss-m2s),
not tuned: unshielded, the random meta-action policy hits the parked car on seeds 1, 2 and 4
(of 0–7) and the obstacle-blind IDM on every seed; shielded, none of them does.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import gymnasium as gym
import highway_env  # noqa: F401
import numpy as np
import pytest
from highway_env.vehicle.controller import MDPVehicle
from highway_env.vehicle.objects import Obstacle
from shapely.geometry import Point, Polygon

from synsimplex.integrations.gym_shield import (
    ShieldConfig,
    ShieldError,
    SynergisticSimplexShield,
    he_to_world,
    world_to_ego,
)

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "shield_highway.py"


@pytest.fixture(scope="module")
def example():
    spec = importlib.util.spec_from_file_location("shield_highway_example", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def highway(action: str = "DiscreteMetaAction", *, lanes: int = 3, lane_id: int | None = 1, duration: float = 10.0):
    return gym.make(
        "highway-v0",
        config={
            "lanes_count": lanes,
            "vehicles_count": 0,
            "duration": duration,
            "simulation_frequency": 20,
            "policy_frequency": 5,
            "initial_lane_id": lane_id,
            "action": {"type": action},
        },
    )


def park(env: gym.Env, ahead_m: float, lane_offset: int = 0) -> Obstacle:
    """A parked car ``ahead_m`` (centre to centre) ahead of the ego, ``lane_offset`` lanes to the right."""
    base = env.unwrapped
    ego = base.vehicle
    _from, _to, lane_id = ego.lane_index
    lane = base.road.network.graph[_from][_to][lane_id + lane_offset]
    s0, _ = lane.local_coordinates(ego.position)
    o = Obstacle(base.road, lane.position(s0 + ahead_m, 0.0), lane.heading_at(s0 + ahead_m))
    o.LENGTH, o.WIDTH = 4.5, 1.8
    o.diagonal = math.hypot(4.5, 1.8)
    o.height_m = 1.5
    base.road.objects.append(o)
    return o


# --- configuration -----------------------------------------------------------------------------
def test_config_errors_name_the_field():
    with pytest.raises(ShieldError, match="architecture"):
        ShieldConfig(architecture="ml")
    with pytest.raises(ShieldError, match=r"unknown shield config field\(s\) \['brakes'\]"):
        ShieldConfig.from_mapping({"brakes": 1})
    with pytest.raises(ShieldError, match="a_brake_mps2"):
        ShieldConfig(a_brake_mps2=-1.0)
    with pytest.raises(ShieldError, match="dropout"):
        ShieldConfig(dropout=1.0)
    with pytest.raises(ShieldError, match="use_s2m"):
        ShieldConfig(safety={"use_s2m": True})
    with pytest.raises(ShieldError, match="sensor"):
        ShieldConfig(sensor="no-such-lidar").lidar_spec()
    with pytest.raises(ShieldError, match="SafetyConfig"):
        SynergisticSimplexShield(highway(), {"safety": {"no_such_field": 1}})


def test_rejects_what_it_cannot_shield():
    with pytest.raises(ShieldError, match="highway-env"):
        SynergisticSimplexShield(gym.make("CartPole-v1"))
    with pytest.raises(ShieldError, match="DiscreteAction"):
        SynergisticSimplexShield(highway("DiscreteAction"))


# --- frames ------------------------------------------------------------------------------------
def test_scene_boxes_and_lanes_in_the_ego_frame():
    env = SynergisticSimplexShield(highway(lane_id=0))  # leftmost lane
    env.reset(seed=3)
    park(env, 30.0, lane_offset=1)  # the lane to the right
    boxes = env.scene_boxes()
    assert len(boxes) == 1
    (x, y, z), size = boxes[0].center_xyz, boxes[0].size_xyz
    assert boxes[0].yaw_rad == pytest.approx(0.0)
    assert x == pytest.approx(30.0) and y == pytest.approx(-4.0)  # right of the ego = −y
    assert size == (4.5, 1.8, 1.5) and z == pytest.approx(-env.lidar_spec.mount_height_m + 0.75)
    lanes = env.lane_estimate()
    assert lanes.n_lanes == 3 and lanes.ego_lane == 0
    ys = [b[0][1] for b in lanes.boundaries]
    assert ys == pytest.approx([2.0, -2.0, -6.0, -10.0])  # left to right
    ego_lane = Polygon(list(lanes.boundaries[0]) + list(lanes.boundaries[1])[::-1])
    assert ego_lane.contains(Point(0.0, 0.0))
    # a plan path into the next lane commits the ego to both: one merged ego lane
    ego = env.unwrapped.vehicle
    path = np.array([ego.position, ego.position + [20.0, 4.0]])
    merged = env.lane_estimate(ego, path)
    assert merged.n_lanes == 2 and merged.ego_lane == 0
    assert [b[0][1] for b in merged.boundaries] == pytest.approx([2.0, -6.0, -10.0])


def test_world_frame_conversions():
    assert he_to_world((10.0, 4.0), 0.3) == (10.0, -4.0, -0.3)
    got = world_to_ego(np.array([[10.0, 1.0]]), (0.0, 1.0, math.pi / 2))
    np.testing.assert_allclose(got, [[0.0, -10.0]], atol=1e-12)


# --- action mapping ----------------------------------------------------------------------------
def test_discrete_brake_is_slower_at_exactly_a_brake():
    env = SynergisticSimplexShield(highway())
    env.reset(seed=0)
    ego = env.unwrapped.vehicle
    park(env, 60.0)
    idle = env.unwrapped.action_type.actions_indexes["IDLE"]
    for _ in range(40):
        v0 = ego.speed
        _, _, terminated, _, info = env.step(idle)
        s = info["shield"]
        # the obstacle's brake (the speed governor also brakes while highway-env's 25 m/s start is
        # above the graded cap, issue 18: those steps are not this test's)
        for_obstacle = "critical obstacle" in s.get("reason", "")
        if s["level"] == "brake" and s["interventions"]["brake"] == s["frames"] and ego.speed > 1.0 and for_obstacle:
            break
    else:
        pytest.fail("the shield never braked a whole policy step")
    assert type(ego) is MDPVehicle  # the per-frame hook is gone after the step
    assert s["effective_action"] == "SLOWER" and s["action"] == "IDLE" and s["modified"]
    assert v0 - ego.speed == pytest.approx(7.0 * s["frames"] / 20.0, abs=1e-9)  # a_brake · frames · dt
    assert ego.target_speed < 25.0
    nearest = min(s["obstacles"], key=lambda o: o["distance_m"])
    # the brake was for the parked obstacle in the ego lane (its "critical" flag is the last frame's,
    # after a whole step of braking: the slower ego's braking zone may no longer reach it)
    assert nearest["zone"] == 1 and abs(nearest["closest_xy_m"][1]) < 0.5
    assert not terminated and not ego.crashed


def test_speed_cap_cancels_faster():
    env = SynergisticSimplexShield(highway())
    _, info = env.reset(seed=0)
    ego = env.unwrapped.vehicle
    cap = env.speed_cap_mps()
    # carla-64, 1.5 m obstacles, latency chain with highway-env's ideal brake, on the graded road
    # model (issue 18: 6 % grade, 2 % relative grade, 0.5° pitch, crests / sags ahead): ≈ 21.2 m/s
    # (22.4 m/s with constant slopes only, 24.6 m/s flat)
    assert 20.5 < cap < 22.0
    faster = env.unwrapped.action_type.actions_indexes["FASTER"]
    speeds = [ego.speed]  # highway-env starts the ego at 25 m/s, above the graded cap
    for _ in range(10):
        _, _, _, _, info = env.step(faster)
        speeds.append(ego.speed)
    s = info["shield"]
    assert s["action"] == "FASTER" and s["effective_action"] == "IDLE" and s["modified"]
    assert s["interventions"]["speed_cap"] > 0
    # FASTER never raises the speed while it is above the cap, and the speed comes down to it
    assert all(v <= max(prev, cap + 0.5) + 1e-9 for prev, v in zip(speeds, speeds[1:]))
    assert speeds[-1] <= cap + 0.5
    # unshielded, FASTER goes to the 30 m/s target speed
    raw = highway()
    raw.reset(seed=0)
    for _ in range(10):
        raw.step(faster)
    assert raw.unwrapped.vehicle.speed > cap + 2.0


def test_continuous_brake_is_filtered_and_the_policy_action_restored():
    env = SynergisticSimplexShield(highway("ContinuousAction"))
    env.reset(seed=0)
    ego = env.unwrapped.vehicle
    park(env, 40.0)
    action = np.array([0.6, 0.0], dtype=np.float32)  # +3 m/s² straight on
    for _ in range(10):
        v0 = ego.speed
        _, _, _, _, info = env.step(action)
        if info["shield"]["interventions"]["brake"] == info["shield"]["frames"]:
            break
    s = info["shield"]
    assert s["level"] == "brake" and s["modified"] and s["action"] == pytest.approx([0.6, 0.0])
    assert v0 - ego.speed == pytest.approx(7.0 * 4 / 20.0, abs=1e-9)
    assert ego.action["acceleration"] == pytest.approx(3.0)  # the policy's command is back for the next frame


def test_s2m_accepts_a_lane_change_away_from_the_obstacle():
    # ss at 20 m/s: the parked car (face ≈ 47.75 m ahead, inside carla-64's ~54 m detection range
    # for 1.5 m) is beyond the braking zone (≈ 31 m) but inside the S2M band (+ 2 s · v) from the
    # first frame. IDLE straight at it fails Ver; Algorithm 1 falls back to the layer's own
    # response (SafetyConfig.s2m_fallback = "response"), itself verified: a throttle release
    # before the car is critical (never the rejected ML control), the brake once it is.
    # LANE_LEFT keeps out of its keep-out region, is accepted, and passes unbraked.
    def run(first_action: str):
        env = SynergisticSimplexShield(highway(), {"architecture": "ss"})
        env.reset(seed=0)
        ego = env.unwrapped.vehicle
        ego.speed, ego.speed_index = 20.0, 0
        ego.target_speed = float(ego.index_to_speed(0))
        park(env, 50.0)
        idx = env.unwrapped.action_type.actions_indexes
        infos = []
        for k in range(15):
            _, _, term, _, info = env.step(idx[first_action] if k == 0 else idx["IDLE"])
            infos.append(info["shield"])
            if term:
                break
        return ego, infos

    ego, infos = run("LANE_LEFT")
    assert infos[0]["branch"] == "accepted" and infos[0]["level"] == "none"
    assert infos[0]["reason"].startswith("S2M accepted") and infos[0]["obstacles"]
    assert sum(i["interventions"]["brake"] for i in infos) == 0
    assert not ego.crashed and ego.lane_index[2] == 0 and ego.position[0] > 0
    ego, infos = run("IDLE")
    assert infos[0]["branch"] == "fallback" and infos[0]["level"] == "throttle_release"
    assert not any(o["critical"] for o in infos[0]["obstacles"])
    assert any(i["level"] == "brake" for i in infos)
    assert not ego.crashed


# --- closed loop (measured seeds) ---------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1])
def test_blind_idm_collides_without_the_shield_and_stops_with_it(example, seed):
    raw = example.run_episode("idm-blind", seed, shield=False, duration_s=8.0)
    assert raw.hit_obstacle and raw.end == "collision"
    shielded = example.run_episode("idm-blind", seed, shield=True, duration_s=8.0)
    assert not shielded.collided and shielded.end == "stopped"
    # the latched brake stops once, at the margin the envelope keeps against highway-env's ideal
    # brake: adjust(d) = 0.95 d - 0.1 plus the unused part of the latency chain (measured
    # 5.7-6.6 m from ~20 m/s; it crept to 0.3-0.9 m while the brake pulsed, before the latch).
    # Since the speed cap became an invariant (issue 18.6: throttle held so one tick cannot cross
    # the cap, a brake above the threshold) the IDM is held below the cap before the obstacle is
    # seen and the stop starts slower: measured 8.26 m (seed 0) and 7.47 m (seed 1). Since the one
    # D_b of issue 18 (the default 6 % road model's downhill pull through the brake ramp, D_b at the
    # zone speed v + (a_max + g)·dt + g·t_d) the zone is larger on this flat road: 11.45 m and
    # 10.84 m. The upper bound still fails a layer that brakes for nothing (tens of metres short).
    assert 0.0 < shielded.min_gap_m < 13.0


@pytest.mark.parametrize("seed", [1, 2, 4])
def test_random_policy_hits_the_parked_car_only_without_the_shield(example, seed):
    raw = example.run_episode("random-discrete", seed, shield=False, duration_s=6.0)
    assert raw.hit_obstacle
    shielded = example.run_episode("random-discrete", seed, shield=True, duration_s=6.0)
    assert not shielded.hit_obstacle and not shielded.collided


def test_example_cli_prints_the_table(example, capsys):
    assert example.main(["--episodes", "1", "--policies", "idm-blind", "--duration", "6"]) == 0
    out = capsys.readouterr().out
    assert "idm-blind" in out and "obstacle hits" in out
    assert example.main(["--episodes", "0"]) == 2


# --- bad actions (issue 11 items 6-7) and "modified" (issue 13) ---------------------------------
@pytest.mark.parametrize(
    "action, message",
    [
        (2.5, r"action 2\.5 \(a float\) is not a meta-action: expected an integer in 0\.\.4 of the env's action space Discrete\(5\)"),
        (True, r"action True \(a bool\) is not a meta-action"),
        (np.bool_(True), r"is not a meta-action"),
        (2.0, r"action 2\.0 \(a float\) is not a meta-action"),
        (7, r"action 7 is out of range: expected an integer in 0\.\.4"),
        (-1, r"action -1 is out of range"),
        ("IDLE", r"action 'IDLE' \(a str\) is not a meta-action"),
        (np.array([1, 2]), r"shape \(2,\)\) is not a meta-action"),
        (np.array([1.0]), r"dtype float64"),
    ],
)
def test_bad_discrete_actions_are_refused_before_the_env_moves(action, message):
    env = SynergisticSimplexShield(highway())
    env.reset(seed=0)
    ego = env.unwrapped.vehicle
    x0, t0 = float(ego.position[0]), env.unwrapped.time
    with pytest.raises(ShieldError, match=message) as err:
        env.step(action)
    assert "0=LANE_LEFT, 1=IDLE, 2=LANE_RIGHT, 3=FASTER, 4=SLOWER" in str(err.value)
    assert float(ego.position[0]) == x0 and env.unwrapped.time == t0  # nothing moved
    assert type(ego) is MDPVehicle  # no hook left behind


def test_a_one_element_integer_array_is_the_meta_action_it_holds():
    # what a vectorised policy returns; unshielded highway-env raises TypeError on it
    env = SynergisticSimplexShield(highway())
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([1]))
    assert info["shield"]["action"] == "IDLE"
    raw = highway()
    raw.reset(seed=0)
    with pytest.raises(TypeError):
        raw.step(np.array([1]))


@pytest.mark.parametrize(
    "action, message",
    [
        (np.array([0.1, 0.0, 0.0]), r"has shape \(3,\): expected 2 finite number\(s\) \(acceleration, steering\)"),
        (np.array([0.1]), r"has shape \(1,\)"),
        (0.5, r"has shape \(\)"),
        (np.array([[0.1, 0.0]]), r"has shape \(1, 2\)"),
        (np.array([np.nan, 0.0]), r"non-finite entry"),
        (np.array([True, False]), r"dtype bool"),
        (["fast", "left"], r"is not an array of numbers"),
    ],
)
def test_bad_continuous_actions_are_refused(action, message):
    env = SynergisticSimplexShield(highway("ContinuousAction"))
    env.reset(seed=0)
    with pytest.raises(ShieldError, match=message):
        env.step(action)


def _hard_slower(env):
    """SLOWER at 25 m/s: highway-env's speed controller brakes at 8.3 m/s² (> a_brake = 7) with
    nothing around; the safety layer passes the command through (level none)."""
    env.reset(seed=0)
    ego = env.unwrapped.vehicle
    v0 = float(ego.speed)
    _, _, _, _, info = env.step(env.unwrapped.action_type.actions_indexes["SLOWER"])
    return info["shield"], v0 - float(ego.speed)


def test_modified_means_the_action_changed():
    env = SynergisticSimplexShield(highway())
    s, dv = _hard_slower(env)
    assert s["level"] == "none" and not any(s["interventions"].values())
    assert s["effective_action"] == s["action"] == "SLOWER" and not s["modified"]
    raw = highway()
    raw.reset(seed=0)
    v0 = float(raw.unwrapped.vehicle.speed)
    raw.step(raw.unwrapped.action_type.actions_indexes["SLOWER"])
    assert dv == pytest.approx(v0 - float(raw.unwrapped.vehicle.speed), abs=1e-9)  # the policy's own braking
    assert dv > 7.0 * 4 / 20.0  # harder than a_brake: the shield did not weaken it


def test_mutant_passed_through_brake_read_as_emergency_is_caught(monkeypatch):
    # the old rule: any full-brake control is an emergency, also the policy's own one passed through;
    # then the shield weakens the policy's braking to a_brake and reports "modified" at level none
    from synsimplex.integrations.gym_shield import shield as shield_module

    def old_rule(step, proposal):
        ctrl = step.control
        return step.level == "brake" or step.fault is not None or (ctrl.throttle == 0.0 and ctrl.brake >= 1.0)

    monkeypatch.setattr(shield_module.SynergisticSimplexShield, "_is_emergency", staticmethod(old_rule))
    s, dv = _hard_slower(SynergisticSimplexShield(highway()))
    assert s["level"] == "none" and s["modified"]
    assert dv <= 7.0 * 4 / 20.0 + 1e-9  # weakened to a_brake, which the test above rejects


# --- gymnasium's own checks -------------------------------------------------------------------


@pytest.mark.parametrize("env_id, action", [
    ("highway-v0", "DiscreteMetaAction"), ("highway-v0", "ContinuousAction"),
    ("highway-fast-v0", "DiscreteMetaAction"), ("merge-v0", "DiscreteMetaAction"), ("two-way-v0", "DiscreteMetaAction"),
])
def test_gymnasium_check_env_accepts_the_shield(env_id, action):
    """Issue 21: check_env refused the shield ('does not inherit from
    gymnasium.utils.RecordConstructorArgs, therefore, the wrapper cannot be recreated'), and so did
    gym.make_vec and anything that rebuilds an env from its spec."""
    import warnings

    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id, config={"action": {"type": action}, "duration": 3, "vehicles_count": 5})
    shield = SynergisticSimplexShield(env, {"architecture": "ss", "sensor": "hdl64"})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gymnasium's advice (unbounded Box, a wrapped env) is not a failure
        check_env(shield, skip_render_check=True)
    # the spec rebuilds the same shield, with the same configuration
    again = gym.make(shield.spec)
    assert isinstance(again, SynergisticSimplexShield) and again.config == shield.config
    assert type(again.unwrapped) is type(shield.unwrapped)
