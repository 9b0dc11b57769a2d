"""Fault injectors: replay of the nominal record, dropped detections, lane perturbation, crashes."""

from __future__ import annotations

import numpy as np
import pytest

from synsimplex.mission.faults import CrashAfter, DropDetections, MLCrash, PerturbLanes, RecordedProposal, ReplayFault
from synsimplex.mission.stack import ReferenceStack
from synsimplex.mission.types import Guardrails
from synsimplex.sim.runner import build_mission, record_nominal, stack_config
from synsimplex.sim.scenarios import load_scenario
from synsimplex.sim.world import ObstacleSpec, World


@pytest.fixture(scope="module")
def exp1():
    return load_scenario("exp1_in_lane")


def _drive(world, mission, n):
    xs, controls = [], []
    for _ in range(n):
        obs = world.observe()
        p = mission.step(obs)
        xs.append((obs.ego.x_m, obs.ego.y_m, obs.ego.speed_mps))
        controls.append(p.control)
        world.apply(p.control)
        world.step()
    return xs, controls


def test_replay_without_the_obstacle_reproduces_the_nominal_run_exactly(exp1):
    inst = exp1.sample(4)
    record = record_nominal(inst)
    assert record[0].t_s == 0.0 and len(record) > 10.0 / exp1.sim.dt_s  # covers the nominal route
    # the nominal run itself, re-driven
    w_nom = World(inst.world_config, (), ego_lane=exp1.ego.lane, initial_speed_mps=inst.initial_speed_mps)
    xs_nom, c_nom = _drive(w_nom, ReferenceStack(stack_config(inst), seed=inst.mission_seed), len(record))
    assert c_nom == [r.proposal.control for r in record]
    # the replay in the same obstacle-free scene: identical controls and trajectory
    w_rep = World(inst.world_config, (), ego_lane=exp1.ego.lane, initial_speed_mps=inst.initial_speed_mps)
    replay = ReplayFault(record, lane_detector=ReferenceStack().lane_detector)
    xs_rep, c_rep = _drive(w_rep, replay, len(record))
    assert c_rep == c_nom and xs_rep == xs_nom


def test_lazy_recording_equals_the_whole_nominal_run(exp1):
    """build_mission records the nominal run on demand (NominalRecorder); replaying it in pieces
    must hand out the very proposals of the run recorded at once, and stop growing at its end."""
    from synsimplex.sim.runner import NominalRecorder

    whole = list(NominalRecorder(exp1, 6).until(float("inf")))
    rec = NominalRecorder(exp1, 6)
    replay = ReplayFault(rec.until(0.0), extend=rec.until)
    assert len(replay.record) < len(whole) / 5  # only about CHUNK_S recorded up front
    dt = exp1.sim.dt_s
    got = [replay._at(k * dt) for k in range(len(whole) + 40)]  # 40 ticks beyond the end: held
    assert rec.finished and len(replay.record) == len(whole)
    assert [r.t_s for r in replay.record] == [r.t_s for r in whole]
    assert [p.control for p in got[: len(whole)]] == [r.proposal.control for r in whole]
    assert [p.plan for p in got[: len(whole)]] == [r.proposal.plan for r in whole]
    assert all(p is got[len(whole) - 1] for p in got[len(whole):])
    assert [r.proposal.control for r in record_nominal(exp1.sample(6))] == [r.proposal.control for r in whole]


def test_replay_with_the_obstacle_misses_it_and_keeps_lanes_current(exp1):
    inst = exp1.sample(4)
    mission = build_mission(inst)
    assert isinstance(mission, ReplayFault)
    w = World(inst.world_config, inst.obstacles, ego_lane=exp1.ego.lane, initial_speed_mps=inst.initial_speed_mps)
    obs = w.observe()
    p = mission.step(obs)
    assert p.detections == ()  # the nominal run had no obstacle to detect
    assert p.control == mission.record[0].proposal.control
    # move the ego one lane to the left: the exposed lanes follow the current observation
    w2 = World(inst.world_config, inst.obstacles, ego_lane=0, initial_speed_mps=inst.initial_speed_mps)
    p2 = mission.step(w2.observe())
    assert p2.lanes.ego_lane == 0 and p2.lanes == w2.observe().lanes
    assert p2.lanes != p.lanes


def test_replay_cannot_take_constraints_by_default(exp1):
    inst = exp1.sample(4)
    mission = build_mission(inst)
    w = World(inst.world_config, inst.obstacles, ego_lane=exp1.ego.lane, initial_speed_mps=inst.initial_speed_mps)
    keep_out = tuple(map(tuple, w.to_ego_frame(inst.obstacles[0].corners())))
    assert mission.recompute(w.observe(), Guardrails(keep_out=(keep_out,))) is None  # the paper's end-to-end case


def test_replay_with_live_recompute_replans_blind_and_takes_over():
    sc = load_scenario("exp1_in_lane", {"fault.replay_recompute": "live"})
    inst = sc.sample(4)
    mission = build_mission(inst)
    w = World(inst.world_config, inst.obstacles, ego_lane=sc.ego.lane, initial_speed_mps=inst.initial_speed_mps)
    obs = w.observe()
    assert mission.step(obs).meta.get("replayed_tick") == 0
    car = inst.obstacles[0]
    keep_out = tuple(map(tuple, w.to_ego_frame(car.corners())))
    r = mission.recompute(obs, Guardrails(keep_out=(keep_out,), speed_cap_mps=inst.v_max_safe_mps))
    assert r is not None and r.plan.target_lane != sc.ego.lane
    assert all(d.object_id != car.object_id for d in r.detections)  # still blind to the car
    assert r.plan.target_speed_mps <= inst.v_max_safe_mps
    assert mission.taken_over_at_s == 0.0
    p = mission.step(obs)  # now the live planner drives, on the committed lane change
    assert "replayed_tick" not in p.meta and p.plan.target_lane == r.plan.target_lane


def test_replay_holds_the_last_proposal_past_the_record_and_rejects_bad_records():
    st = ReferenceStack()
    w = World(load_scenario("exp1_in_lane").sample(0).world_config, (), ego_lane=1, initial_speed_mps=10.0)
    p = st.step(w.observe())
    rep = ReplayFault([RecordedProposal(0.0, p)])
    for _ in range(5):
        w.step()
    assert rep.step(w.observe()).control == p.control
    assert rep.recompute(w.observe(), Guardrails()) is None  # no live planner: cannot replan
    with pytest.raises(ValueError, match="non-empty"):
        ReplayFault([])
    with pytest.raises(ValueError, match="time order"):
        ReplayFault([RecordedProposal(1.0, p), RecordedProposal(0.5, p)])


def test_drop_detections_hides_the_object_but_the_planner_stays_live():
    car = ObstacleSpec.of_kind("car", 60.0, -3.5, object_id=7)
    other = ObstacleSpec.of_kind("car", 40.0, -7.0, object_id=8)
    w = World(load_scenario("exp1_in_lane").sample(0).world_config, (car, other), ego_lane=1, initial_speed_mps=15.0)
    stack = DropDetections(ReferenceStack({"planner": {"cruise_speed_mps": 15.0}}), [7])
    obs = w.observe()
    p = stack.step(obs)
    assert [d.object_id for d in p.detections] == [8]
    assert p.plan.target_lane == 1  # blind to the car ahead: keeps its lane
    keep_out = tuple(map(tuple, w.to_ego_frame(car.corners())))
    r = stack.recompute(obs, Guardrails(keep_out=(keep_out,)))
    assert r is not None and r.plan.target_lane == 0  # lane 2 has the other car
    assert DropDetections(ReferenceStack(), None).step(obs).detections == ()


def test_perturb_lanes_shifts_what_the_stack_sees_and_exposes():
    w = World(load_scenario("exp1_in_lane").sample(0).world_config, (), ego_lane=1, initial_speed_mps=15.0)
    obs = w.observe()
    p = PerturbLanes(ReferenceStack(), offset_m=0.8).step(obs)
    for b_true, b_seen in zip(obs.lanes.boundaries, p.lanes.boundaries):
        assert np.allclose(np.asarray(b_seen)[:, 1] - np.asarray(b_true)[:, 1], 0.8)
    jitter = PerturbLanes(ReferenceStack(), noise_std_m=0.1, seed=2).step(obs)
    d = np.asarray(jitter.lanes.boundaries[0])[:, 1] - np.asarray(obs.lanes.boundaries[0])[:, 1]
    assert d.std() > 0.01
    with pytest.raises(ValueError, match="noise_std_m"):
        PerturbLanes(ReferenceStack(), noise_std_m=-1.0)


def test_crash_after():
    w = World(load_scenario("exp1_in_lane").sample(0).world_config, (), ego_lane=1, initial_speed_mps=15.0)
    crash = CrashAfter(ReferenceStack(), 0.1)
    crash.step(w.observe())
    w.step()
    w.step()
    with pytest.raises(MLCrash):
        crash.step(w.observe())
    with pytest.raises(MLCrash):
        crash.recompute(w.observe(), Guardrails())


def test_decoys_sit_behind_the_hidden_obstacle_on_its_bearing_and_span_its_angle():
    import math

    from synsimplex.mission.faults import DECOY_ID_OFFSET, DecoyDetections
    from synsimplex.sim.world import WorldConfig

    world = World(WorldConfig(), (ObstacleSpec(22.0, -3.0, 1.0, 0.8, 1.7, kind="barrier", object_id=3),), ego_lane=1,
                  initial_speed_mps=10.0)
    obs = world.observe()
    near = obs.objects[0]
    ml = DecoyDetections(DropDetections(ReferenceStack(), [3]), [3], gap_m=20.0)
    proposal = ml.step(obs)
    assert [d.object_id for d in proposal.detections] == [DECOY_ID_OFFSET + 3]  # the real one is dropped
    decoy = proposal.detections[0]
    assert decoy.label == "truck"

    def bearings(fp):
        return [math.atan2(y, x) for x, y in fp]

    def nearest(fp):
        return min(math.hypot(x, y) for x, y in fp)

    assert nearest(decoy.footprint) > nearest(near.footprint) + 15.0  # behind it
    assert min(bearings(decoy.footprint)) <= min(bearings(near.footprint))  # spans its whole angle
    assert max(bearings(decoy.footprint)) >= max(bearings(near.footprint))
    assert proposal.control == DropDetections(ReferenceStack(), [3]).step(obs).control  # the ML's control is its own
    with pytest.raises(ValueError, match="gap_m"):
        DecoyDetections(ReferenceStack(), gap_m=0.0)


def test_blinded_observation_is_replace_field_for_field():
    """The blinded stacks' observation (faults._with_objects, issue 19 loop10: the constructor
    instead of dataclasses.replace) equals ``replace(observation, objects=...)`` in every field
    of Observation, whatever fields it has. Mutant caught (tried): a field left at its default
    (``cloud`` not passed on)."""
    from dataclasses import fields, replace

    from synsimplex.mission.faults import _with_objects
    from synsimplex.mission.types import Observation

    world = World(load_scenario("exp1_in_lane").sample(0).world_config,
                  (ObstacleSpec.of_kind("car", 30.0, 0.0, object_id=7),), ego_lane=0, initial_speed_mps=10.0)
    obs = replace(world.observe(), cloud=object())
    for objects in ((), obs.objects):
        got, want = _with_objects(obs, objects), replace(obs, objects=objects)
        assert type(got) is Observation
        for f in fields(Observation):
            assert getattr(got, f.name) is getattr(want, f.name), f.name
    blind = DropDetections(ReferenceStack(), [7])._filter(obs)
    assert blind.objects == () and blind.cloud is obs.cloud and blind.ego is obs.ego
