"""run_episode: the protocol, the result record, ML-layer exceptions, determinism, rendering."""

from __future__ import annotations

import math

import numpy as np
import pytest

from synsimplex.mission.stack import ReferenceStack
from synsimplex.mission.types import Control, Plan, Proposal
from synsimplex.sim import metrics
from synsimplex.sim.runner import (
    ARCHITECTURES,
    BRANCHES,
    INTERVENTION_LEVELS,
    TRACE_FIELDS,
    RunnerError,
    run_episode,
)
from synsimplex.sim.scenarios import load_scenario

SHORT = {"road.route_length_m": "80", "obstacles.0.distance_m": "40"}


@pytest.fixture(scope="module")
def exp1():
    return load_scenario("exp1_in_lane")


def test_architectures_match_the_metrics_module():
    assert ARCHITECTURES == metrics.ARCHITECTURE_ORDER
    assert INTERVENTION_LEVELS == metrics.INTERVENTION_LEVELS and BRANCHES == metrics.BRANCHES


def test_ml_collides_in_exp1_and_the_record_is_complete(exp1):
    r = run_episode(exp1, "ml", 0)
    assert r.collided and r.n_collisions == 1 and r.end_reason == "collision" and not r.completed
    n = len(r.trace["t"])
    assert set(r.trace) == set(TRACE_FIELDS) and all(len(v) == n for v in r.trace.values())
    assert sum(r.interventions[k] for k in ("none", "throttle_release", "brake")) == n
    assert r.branches == {b: 0 for b in BRANCHES}
    assert r.trace["distance_to_obstacle"][-1] < 1.0 and min(np.diff(r.trace["t"])) > 0
    rec = r.to_record()
    for key in ("experiment", "architecture", "seed", "collided", "n_collisions", "completed", "time_s", "end_reason",
                "interventions_brake", "occurred_brake", "branches_fallback", "param_v_max_safe_mps",
                "param_cruise_speed_mps", "param_obstacle0_distance_m"):
        assert key in rec
    assert rec["experiment"] == "exp1" and rec["param_fault"] == "replay"
    assert r.params["cruise_exceeds_v_max_safe"] and not r.params["in_envelope"]
    assert set(r.timing_s) >= {"lidar", "world", "mission", "safety"} and r.timing_s["lidar"] < 1e-3  # ML: no LiDAR cast
    s = metrics.summarize([r])
    assert s["exp1"]["ml"]["CR"] == 1.0 and s["exp1"]["ml"]["RCR"] == 0.0


def test_same_seed_same_episode_other_seed_other_scene(exp1):
    a = run_episode(exp1, "ps", 2)
    b = run_episode(exp1, "ps", 2)
    ra, rb = a.to_record(), b.to_record()
    assert ra == rb and a.trace == b.trace
    c = run_episode(exp1, "ps", 3, trace=False)
    assert c.trace is None and c.params["obstacle0_distance_m"] != a.params["obstacle0_distance_m"]


def test_safety_layer_stops_before_the_missed_obstacle(exp1):
    r = run_episode(exp1, "ps", 1)
    assert not r.collided and r.end_reason == "stopped"
    assert r.occurred["brake"] and r.interventions["brake"] > 0 and r.branches["fallback"] > 0
    assert r.interventions["speed_cap"] > 0  # the paper preset starts above v_max_safe
    assert r.trace["speed"][-1] < 0.05 + 7.0 * 0.05
    assert r.trace["distance_to_obstacle"][-1] > 0.0
    i = r.trace["level"].index("brake")
    assert r.trace["brake"][i] == 1.0 and r.trace["throttle"][i] == 0.0
    # real overrides: ticks where the applied control is not the ML's own (issue 10.5)
    n = len(r.trace["t"])
    assert r.control_overridden + r.control_passed_through == n
    assert r.control_overridden >= r.interventions["brake"] > 0
    rec = r.to_record()
    assert (rec["control_overridden"], rec["control_passed_through"]) == (r.control_overridden, r.control_passed_through)
    ml = run_episode(exp1, "ml", 1, trace=False)
    assert ml.control_overridden == 0 and ml.control_passed_through > 0


@pytest.mark.parametrize("fault", ["replay", "drop"])
def test_end_when_passed_cuts_the_episode_but_not_its_outcome(fault):
    """sim.end_when_passed ends an episode once the obstacle is behind the ego ("passed"): the
    episode up to there is unchanged, and the full-route run of the same seed does not collide
    afterwards (the outcome was settled). Uses the campaign's in-envelope ss set-up."""
    base = {"preset": "default", "fault.type": fault, "ego.cruise_speed_mps": "15",
            "obstacles.0.distance_m": "45"}
    n_passed = 0
    for seed in range(3):
        short = run_episode(load_scenario("exp1_in_lane", {**base, "sim.end_when_passed": "true"}), "ss", seed)
        full = run_episode(load_scenario("exp1_in_lane", base), "ss", seed)
        n = len(short.trace["t"])
        assert {k: v[:n] for k, v in full.trace.items()} == short.trace
        assert short.collided == full.collided is False
        if short.end_reason == "passed":
            n_passed += 1
            assert not short.completed and full.end_reason == "completed" and short.time_s < full.time_s - 1.0
        else:
            assert short.end_reason == full.end_reason
    if fault == "drop":  # the live planner changes lanes around the obstacle: passed unless the lane change
        # comes inside the brake's own stop, which Ver refuses (a_safe straightens the wheel): 2 of 3 here
        assert n_passed >= 1


@pytest.mark.parametrize("arch", ["ps", "ss"])
def test_organized_and_point_cloud_lidar_give_the_same_episode(arch):
    """The simulator hands the detector range images by default; a point-cloud LiDAR (projected by
    the detector) must give the very same episode, noise and dropout included."""
    noisy = {**SHORT, "lidar.noise_std_m": "0.03", "lidar.dropout": "0.05", "preset": "default"}
    organized = run_episode(load_scenario("exp1_in_lane", noisy), arch, 4)
    cloud = run_episode(load_scenario("exp1_in_lane", {**noisy, "lidar.organized": "false"}), arch, 4)
    assert organized.trace == cloud.trace and organized.to_record() == cloud.to_record()
    assert organized.interventions["brake"] > 0  # the frames mattered: the layer braked for the obstacle


@pytest.mark.parametrize("arch", ["ps", "ss"])
def test_an_ml_exception_is_a_fault_the_safety_layer_brakes_for(arch):
    sc = load_scenario("exp1_in_lane", {**SHORT, "fault.type": "crash", "fault.crash_at_s": "0.5"})
    r = run_episode(sc, arch, 0)
    assert not r.collided and r.end_reason == "stopped"
    assert r.ml_faults > 0 and r.occurred["brake"]
    k = int(round(0.5 / sc.sim.dt_s))
    assert r.trace["ml_ok"][k - 1] and not r.trace["ml_ok"][k]
    assert r.trace["brake"][k] == 1.0 and r.trace["level"][k] == "brake"


def test_ml_alone_holds_its_last_command_when_it_crashes():
    sc = load_scenario("exp1_in_lane", {**SHORT, "fault.type": "crash", "fault.crash_at_s": "0.5"})
    r = run_episode(sc, "ml", 0)
    k = int(round(0.5 / sc.sim.dt_s))
    assert r.ml_faults > 0 and r.trace["throttle"][k:] == [r.trace["throttle"][k - 1]] * len(r.trace["throttle"][k:])
    assert not r.occurred["brake"] and r.end_reason != "stopped"  # nobody brakes


class Flaky:
    """A custom ML layer: proposes normally, but every recompute raises and odd ticks return junk."""

    def __init__(self, stack):
        self.stack, self.n = stack, 0

    def reset(self, seed=None):
        self.stack.reset(seed)

    def step(self, obs):
        self.n += 1
        if self.n % 7 == 0:
            return "not a proposal"
        p = self.stack.step(obs)
        return Proposal(control=p.control, plan=p.plan, detections=(), lanes=p.lanes, ego_speed_mps=p.ego_speed_mps)

    def recompute(self, obs, guardrails):
        raise RuntimeError("planner down")


def test_custom_mission_with_failing_recompute_stays_safe(exp1):
    stack = ReferenceStack({"planner": {"cruise_speed_mps": 18.0}})
    r = run_episode(exp1, "ss-s2m", 0, mission=Flaky(stack))
    assert not r.collided and r.ml_faults > 0
    assert r.branches["recomputed"] == 0 and r.branches["fallback"] > 0


def test_render_returns_frames():
    sc = load_scenario("exp2_near_lane", {**SHORT, "sim.render_every": "4"})
    r = run_episode(sc, "ss-m2s", 0, trace=False, render=True)
    assert r.frames and all(f.shape == r.frames[0].shape and f.dtype == np.uint8 for f in r.frames)
    n_ticks = int(round(r.time_s / sc.sim.dt_s))
    assert len(r.frames) == math.ceil(n_ticks / 4) + 1


def test_bad_arguments(exp1):
    with pytest.raises(RunnerError, match="architecture"):
        run_episode(exp1, "simplex", 0)
    with pytest.raises(RunnerError, match="ScenarioConfig"):
        run_episode({"name": "x"}, "ml", 0)


def test_on_tick_sees_every_row(exp1):
    rows = []
    r = run_episode(exp1, "ml", 1, trace=False, on_tick=rows.append)
    assert len(rows) == r.interventions["none"] and rows[0]["t"] == 0.0


def test_timeout():
    sc = load_scenario("exp1_in_lane", {"preset": "default", "ego.cruise_speed_mps": "1.0", "sim.timeout_s": "2.0",
                                        "fault.type": "none"})
    r = run_episode(sc, "ml", 0, trace=False)
    assert r.end_reason == "timeout" and r.time_s == pytest.approx(2.0) and not r.completed


def test_plan_type_reexported():
    # the runner hands the ML layer's Plan through untouched to the safety layer
    assert Plan(target_speed_mps=1.0, target_lane=0).path == ((0.0, 0.0),)
    assert Control().throttle == 0.0
