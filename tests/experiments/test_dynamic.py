"""Beyond static obstacles (experiments/dynamic.py, the moving-obstacle support of sim/world.py and
sim/scenarios.py; docs/beyond-the-paper.md). Only what the theory guarantees is asserted: an
in-envelope obstacle moving away never makes PS or SS collide. Crossing runs are recorded, not
asserted safe."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from synsimplex.cli import main
from synsimplex.experiments.dynamic import (
    DynamicStudy,
    crossing_class,
    crossing_kinematics,
    dynamic_table_md,
    run_dynamic_task,
    static_premises,
    summarize_dynamic,
)
from synsimplex.experiments.fault_regions import StudyError
from synsimplex.lidar.sensors import get_sensor
from synsimplex.mission.types import Control
from synsimplex.sim.scenarios import ScenarioError, load_scenario
from synsimplex.sim.world import LidarMountConfig, ObstacleSpec, World, WorldConfig, WorldError


# ------------------------------------------------------------------------------------------
# the world: obstacles with a constant velocity
# ------------------------------------------------------------------------------------------
def test_moving_obstacle_advances_every_tick_and_parked_ones_stay():
    parked = ObstacleSpec.of_kind("car", 60.0, -3.5, object_id=1)
    away = ObstacleSpec(80.0, -3.5, 4.5, 1.8, 1.5, object_id=2, speed_mps=5.0)  # heading None = its yaw (0)
    cross = ObstacleSpec(40.0, -7.0, 1.8, 4.5, 1.5, object_id=3, speed_mps=2.0, heading_rad=math.pi / 2)
    w = World(WorldConfig(lidar=LidarMountConfig(get_sensor("carla-64"))), [parked, away, cross], ego_lane=1,
              initial_speed_mps=0.0)
    for _ in range(20):  # 1 s
        w.apply(Control(brake=1.0))
        w.step()
    c = w.obstacle_centers()
    assert c[0] == pytest.approx([60.0, -3.5])
    assert c[1] == pytest.approx([85.0, -3.5])
    assert c[2] == pytest.approx([40.0, -5.0])
    # the ML observation and the LiDAR boxes see the obstacles where they are now
    fp = np.asarray(w.observe().objects[2].footprint)
    assert fp.mean(axis=0) == pytest.approx([40.0, -5.0 + 3.5])  # ego frame: ego at (0, -3.5)
    boxes = w.lidar_boxes()  # sensor frame, the ego at (0, -3.5)
    assert boxes[1].center_xyz[:2] == pytest.approx((85.0, 0.0)) and boxes[2].center_xyz[:2] == pytest.approx((40.0, -1.5))
    assert w.obstacles[2].velocity_xy() == pytest.approx((0.0, 2.0), abs=1e-12)


def test_a_crossing_box_that_drives_into_a_standing_ego_is_a_collision():
    cross = ObstacleSpec(1.0, -8.0, 1.8, 4.5, 1.5, speed_mps=3.0, heading_rad=math.pi / 2)  # beside the ego
    w = World(WorldConfig(), [cross], ego_lane=1, initial_speed_mps=0.0)
    hit = []
    for _ in range(60):
        w.apply(Control(brake=1.0))
        hit += w.step().collided_ids
    assert hit == [1] and w.n_collisions == 1


@pytest.mark.parametrize("kw, field", [({"speed_mps": -1.0}, "speed_mps"), ({"speed_mps": math.inf}, "speed_mps"),
                                       ({"speed_mps": 1.0, "heading_rad": math.nan}, "heading_rad")])
def test_obstacle_velocity_is_validated(kw, field):
    with pytest.raises(WorldError, match=field):
        ObstacleSpec(10.0, 0.0, 4.5, 1.8, 1.5, **kw)


# ------------------------------------------------------------------------------------------
# scenarios and the envelope
# ------------------------------------------------------------------------------------------
def test_scenarios_sample_motion_and_the_envelope_excludes_crossing():
    ma = load_scenario("moving_away").sample(0)
    ob = ma.obstacles[0]
    assert 2.0 <= ob.speed_mps <= 9.0 and ob.velocity_xy()[1] == 0.0
    assert ma.in_envelope and static_premises(ma)
    cr = load_scenario("crossing").sample(0)
    assert cr.obstacles[0].velocity_xy()[0] == pytest.approx(0.0, abs=1e-12) and cr.obstacles[0].velocity_xy()[1] > 0
    assert not cr.in_envelope and static_premises(cr)  # everything but the motion holds
    towards = load_scenario("moving_away", {"obstacles.0.heading_rad": str(math.pi)}).sample(0)
    assert not towards.in_envelope  # driving towards the ego is not "moving away"


def test_parked_scenarios_sample_exactly_as_before():
    inst = load_scenario("exp1_in_lane").sample(3)
    assert all(o.speed_mps == 0.0 for o in inst.obstacles)
    assert not any("speed" in k or "heading" in k for k in inst.values if k.startswith("obstacle"))


def test_scenario_rejects_a_negative_speed_by_name():
    with pytest.raises(ScenarioError, match="speed_mps"):
        load_scenario("moving_away", {"obstacles.0.speed_mps": "-2"})


# ------------------------------------------------------------------------------------------
# kinematic diagnostics
# ------------------------------------------------------------------------------------------
def _instance(name, **obstacle):
    inst = load_scenario(name).sample(0)
    ob = replace(inst.obstacles[0], **obstacle)
    return replace(inst, obstacles=(ob,), cruise_speed_mps=15.0, initial_speed_mps=15.0)


def test_kinematics_of_a_parked_in_lane_obstacle():
    inst = _instance("region_exp1", x_m=2.4 + 50.0 + 2.25, y_m=-3.5, speed_mps=0.0)
    k = crossing_kinematics(inst, a_brake_mps2=7.0, latency_s=0.11)
    assert k["conflict_at_cruise"] and k["lane_entry_t_s"] == 0.0
    assert k["lane_entry_margin_m"] == pytest.approx(50.0 - (15.0 * 0.11 + 15.0 ** 2 / 14.0), abs=1e-3)


def test_kinematics_of_a_faster_leader_and_of_a_crossing_box():
    faster = _instance("moving_away", x_m=60.0, y_m=-3.5, speed_mps=20.0, heading_rad=0.0)
    assert not crossing_kinematics(faster, a_brake_mps2=7.0, latency_s=0.11)["conflict_at_cruise"]
    # a box 2 m right of the ego lane, 40 m ahead, crossing at 2 m/s: it enters the lane at t = 1 s,
    # when the ego (15 m/s) has 40 - 15 = 25 m left; D_b(15) = 17.72 m -> margin 7.28 m
    box_y = -3.5 - 1.75 - 2.0 - 2.25  # left edge 2 m right of the ego lane's right boundary
    cross = _instance("crossing", x_m=2.4 + 40.0 + 0.9, y_m=box_y, speed_mps=2.0, heading_rad=math.pi / 2)
    k = crossing_kinematics(cross, a_brake_mps2=7.0, latency_s=0.11)
    assert k["lane_entry_t_s"] == pytest.approx(1.0)
    assert k["lane_entry_margin_m"] == pytest.approx(25.0 - (15.0 * 0.11 + 15.0 ** 2 / 14.0), abs=1e-3)
    # it covers the ego's path (body) from t = 1.375 s to 4.625 s; the ego reaches it at 2.67-3.11 s: a conflict
    assert k["conflict_at_cruise"]
    assert crossing_class({"conflict_at_cruise": True, "lane_entry_margin_m": k["lane_entry_margin_m"]}) == "stoppable"
    assert crossing_class({"conflict_at_cruise": True, "lane_entry_margin_m": -3.0}) == "late-entry"
    assert crossing_class({"conflict_at_cruise": False}) == "no-conflict"


# ------------------------------------------------------------------------------------------
# closed loop
# ------------------------------------------------------------------------------------------
def _task(scenario, arch, seed, timeout_s=None):
    study = DynamicStudy(runs=1, seed=seed, scenarios={scenario: scenario}, architectures=(arch,))
    (task,) = study.tasks()
    if timeout_s is not None:  # a shorter episode: the first approach and brake, still in the envelope
        task = replace(task, overrides=(("sim.timeout_s", str(timeout_s)),), scenario_hash="")
    return task


def test_moving_away_in_envelope_never_collides_under_ps_and_ss():
    """Paper §Application ("Static Obstacles"): the guarantee holds for obstacles moving away."""
    ml_hits = 0
    for seed in (0, 1, 2):
        for arch in ("ps", "ss"):
            r = run_dynamic_task(_task("moving_away", arch, seed, timeout_s=9))
            assert r["param_in_envelope"] is True
            assert not r["collided"], f"moving_away {arch} seed {seed} collided: {r['command']}"
        ml_hits += bool(run_dynamic_task(_task("moving_away", "ml", seed, timeout_s=9))["collided"])
    assert ml_hits >= 1  # the seeded set is not vacuous: without a safety layer the ego hits the obstacle


@pytest.mark.slow
def test_moving_away_in_envelope_never_collides_full_episodes():
    for seed in range(3, 9):
        for arch in ("ps", "ss-m2s", "ss"):
            r = run_dynamic_task(_task("moving_away", arch, seed))
            assert r["param_in_envelope"] and not r["collided"], (arch, seed, r["command"])


@pytest.mark.slow
def test_crossing_runs_are_recorded_without_a_safety_claim():
    r = run_dynamic_task(_task("crossing", "ss-m2s", 1, timeout_s=8))
    assert r["param_in_envelope"] is False and r["static_premises"] is True
    assert r["crossing_class"] in ("no-conflict", "stoppable", "late-entry")
    assert isinstance(r["collided"], bool)  # whatever happened is recorded, not asserted


def test_study_rejects_bad_input():
    with pytest.raises(StudyError, match="runs"):
        DynamicStudy(runs=0)
    with pytest.raises(StudyError, match="architectures"):
        DynamicStudy(architectures=("ml", "xx"))
    with pytest.raises(StudyError, match="no_such_scenario"):
        DynamicStudy(scenarios={"x": "no_such_scenario"}).tasks()


def _rec(study, arch, seed, collided, in_env, cls):
    return {"experiment": study, "architecture": arch, "seed": seed, "collided": collided, "completed": not collided,
            "end_reason": "collision" if collided else "completed", "param_in_envelope": in_env,
            "static_premises": True, "crossing_class": cls}


def test_summary_and_table():
    recs = [_rec("moving_away", "ps", s, False, True, "stoppable") for s in range(3)]
    recs += [_rec("crossing", "ps", s, s == 0, False, "late-entry" if s == 0 else "no-conflict") for s in range(3)]
    summary = summarize_dynamic(recs, {"runs": 3})
    assert summary["in_envelope_collisions"] == {"moving_away": {"ps": 0}, "crossing": {"ps": 0}}
    cr = summary["studies"]["crossing"]
    assert cr["by_architecture"]["ps"]["out_of_envelope"]["collisions"]["k"] == 1
    assert cr["classes"]["ps"]["late-entry"]["k"] == 1 and cr["classes"]["ps"]["no-conflict"]["n"] == 2
    text = dynamic_table_md(summary)
    assert "| crossing | late-entry | 1/1" in text and "| moving_away | in envelope | 0/3" in text
    json.dumps(summary, allow_nan=False)


def test_cli_dynamic_small_run(tmp_path):
    out = tmp_path / "dyn"
    assert main(["study", "dynamic", "--runs", "1", "--out", str(out), "--jobs", "1", "--architectures", "ml"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["studies"]) == {"moving_away", "crossing"}
    rec = json.loads((out / "records.jsonl").read_text().splitlines()[0])
    assert rec["command"].startswith("synsimplex run --scenario") and "crossing_class" in rec


def test_cli_study_without_out_writes_to_the_default_folder(tmp_path, monkeypatch, capsys):
    """The tour runs `synsimplex study dynamic` as written: no --out (issue 13)."""
    monkeypatch.chdir(tmp_path)
    assert main(["study", "dynamic", "--runs", "1", "--jobs", "1", "--architectures", "ml"]) == 0
    out = tmp_path / "runs" / "study-dynamic"
    summary = json.loads((out / "summary.json").read_text())
    assert "--out runs/study-dynamic " in summary["meta"]["command"]
    captured = capsys.readouterr()
    assert "-> runs/study-dynamic/" in captured.out
    assert "study dynamic: started" in captured.err  # progress, not on a terminal: plain lines


def test_cli_study_blank_out_is_an_error(tmp_path, capsys):
    assert main(["study", "dynamic", "--out", " "]) == 2
    assert "--out must name a folder, got ' '" in capsys.readouterr().err
