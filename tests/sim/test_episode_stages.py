"""The episode's named stages (sim/runner.py ``Episode``), each run alone; run by hand in order they
reproduce ``run_episode`` exactly."""

from __future__ import annotations

import pytest

from synsimplex.mission.types import Control
from synsimplex.sim.runner import TRACE_FIELDS, Episode, TickDecision, run_episode
from synsimplex.sim.scenarios import load_scenario

SHORT = {"road.route_length_m": "80", "obstacles.0.distance_m": "40"}


class RaisingMission:
    """An ML layer that fails on every call (the runner must count it and carry on)."""

    def step(self, obs):
        raise RuntimeError("perception crashed")

    def recompute(self, obs, constraints):
        raise RuntimeError("planner crashed")


@pytest.fixture(scope="module")
def exp1_short():
    return load_scenario("exp1_in_lane", SHORT)


@pytest.mark.parametrize("arch", ["ml", "ss"])
def test_the_stages_run_by_hand_reproduce_run_episode(exp1_short, arch):
    want = run_episode(exp1_short, arch, 0)
    ep = Episode(exp1_short, arch, 0)
    reason = None
    for _ in range(ep.n_ticks_max):
        t = ep.world.t_s
        cloud, obs = ep.sense(t)
        proposal = ep.propose(obs)
        decision = ep.decide(t, cloud, obs, proposal)
        ep.record(t, obs, proposal, decision)
        reason = ep.advance(decision.control)
        if reason is not None:
            break
    got = ep.finish(reason or "timeout")
    assert got.to_record() == want.to_record() and got.trace == want.trace
    assert want.end_reason != "timeout"  # the episode ended by itself: every end check ran


def test_propose_counts_a_raising_ml_layer_and_decide_fails_safe(exp1_short):
    ep = Episode(exp1_short, "ps", 0, mission=RaisingMission())
    cloud, obs = ep.sense(0.0)
    assert cloud is not None  # the frame at t = 0 is handed on at once
    proposal = ep.propose(obs)
    assert proposal is None and ep.ml_faults == 1
    decision = ep.decide(0.0, cloud, obs, proposal)
    assert decision.level == "brake" and decision.control.brake > 0.0 and decision.control.throttle == 0.0
    assert ep.braked and ep.overridden == 1 and ep.passed_through == 0 and ep.interventions["brake"] == 1


def test_decide_under_ml_holds_the_last_command_after_a_fault(exp1_short):
    ep = Episode(exp1_short, "ml", 0, mission=RaisingMission())
    ep.last_control = Control(throttle=0.4)
    cloud, obs = ep.sense(0.0)
    assert cloud is None  # no safety layer: no LiDAR frame is cast
    decision = ep.decide(0.0, cloud, obs, ep.propose(obs))
    assert decision == TickDecision(control=Control(throttle=0.4))
    assert ep.overridden == 0 and ep.passed_through == 0 and ep.interventions["none"] == 1


def test_trace_row_has_exactly_the_trace_fields(exp1_short):
    ep = Episode(exp1_short, "ml", 0)
    _, obs = ep.sense(0.0)
    row = ep.trace_row(0.0, obs, None, TickDecision(control=Control()))
    assert tuple(row) == TRACE_FIELDS and row["ml_ok"] is False and row["x"] == obs.ego.x_m


def test_advance_says_stopped_only_after_a_brake_intervention():
    sc = load_scenario("exp1_in_lane", {**SHORT, "ego.initial_speed_mps": "0"})
    ep = Episode(sc, "ml", 0)
    assert ep.advance(Control(brake=1.0)) is None  # standing, but nobody braked: the episode goes on
    ep.braked = True
    assert ep.advance(Control(brake=1.0)) == "stopped"


def test_advance_reports_the_contact_as_a_collision():
    sc = load_scenario("exp1_in_lane", {**SHORT, "obstacles.0.distance_m": "0.5"})
    ep = Episode(sc, "ml", 0)
    assert ep.world.n_collisions == 0
    assert ep.advance(Control(throttle=1.0)) == "collision" and ep.world.n_collisions == 1
