"""The fault-regions study (experiments/fault_regions.py; docs/beyond-the-paper.md): statistics,
lane-fault transforms and channels, tasks, summary, CLI, and the region-1 guarantee in closed loop."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import box

from synsimplex.cli import main
from synsimplex.experiments.fault_regions import (
    LANE_FAULT_KINDS,
    LaneFault,
    LaneFaultModel,
    LaneFaultStack,
    RegionsStudy,
    StudyError,
    ZONES_ONLY,
    build_region_mission,
    cell_name,
    ordering_check,
    parse_cell,
    rate_cell,
    regions_table_md,
    run_region_episode,
    summarize_regions,
    wilson_interval,
)
from synsimplex.mission.planner import LaneLines, lateral_offsets
from synsimplex.mission.stack import ReferenceStack
from synsimplex.mission.types import DetectedObject, EgoState, Guardrails, LaneEstimate, Observation
from synsimplex.safety.zones import LaneZones

W = 3.5


# ------------------------------------------------------------------------------------------
# statistics
# ------------------------------------------------------------------------------------------
def test_wilson_interval_matches_reference_values():
    # reference: Wilson (1927) score interval, z = 1.96 (e.g. statsmodels proportion_confint method="wilson")
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.27753), abs=1e-4)
    assert wilson_interval(5, 10) == pytest.approx((0.23659, 0.76341), abs=1e-4)
    assert wilson_interval(10, 10) == pytest.approx((0.72247, 1.0), abs=1e-4)
    assert wilson_interval(3, 30) == pytest.approx((0.03459, 0.25621), abs=1e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)


@pytest.mark.parametrize("k, n", [(-1, 3), (4, 3), (1.5, 3), (True, 3)])
def test_wilson_interval_rejects_bad_counts(k, n):
    with pytest.raises(StudyError, match="k="):
        wilson_interval(k, n)


@given(st.integers(1, 500).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))))
@settings(max_examples=200, deadline=None)
def test_wilson_interval_contains_the_estimate(kn):
    k, n = kn
    lo, hi = wilson_interval(k, n)
    assert 0.0 <= lo <= k / n <= hi <= 1.0
    assert hi - lo > 0


def test_ordering_check_reports_each_inequality():
    assert ordering_check({"ml": 30, "ps": 0, "ss": 3})["holds"] is True
    bad = ordering_check({"ml": 2, "ps": 0, "ss-m2s": 5}, "ss-m2s")
    assert bad["holds"] is False and bad["ps_le_ss"] is True and bad["ss_le_ml"] is False and bad["chain"] == "0 ≤ 5 ≤ 2"
    assert ordering_check({"ml": 1, "ps": 2, "ss": 2})["ps_le_ss"] is True
    assert ordering_check({"ml": 1, "ps": 3, "ss": 2})["ps_le_ss"] is False
    assert ordering_check({"ml": 1, "ps": 0})["holds"] is None


# ------------------------------------------------------------------------------------------
# lane faults
# ------------------------------------------------------------------------------------------
def lanes(n=3, ego=1, xs=(-10.0, 0.0, 50.0, 100.0)):
    ys = [0.5 * W + ego * W - j * W for j in range(n + 1)]  # ego lane centred on y = 0
    return LaneEstimate(boundaries=tuple(tuple((x, y) for x in xs) for y in ys), ego_lane=ego)


def test_shift_drift_heading_offsets_over_time():
    s = LaneFault("shift", offset_lanes=-0.5)
    assert s.offset_m(0.0, W) == pytest.approx(-1.75) and s.angle_rad(3.0) == 0.0
    d = LaneFault("drift", offset_lanes=1.0, rate_lanes_per_s=0.25, onset_s=2.0)
    assert d.offset_m(1.9, W) == 0.0
    assert d.offset_m(4.0, W) == pytest.approx(0.5 * W)
    assert d.offset_m(20.0, W) == pytest.approx(W)  # clamped at the maximum
    assert LaneFault("drift", offset_lanes=-1.0, rate_lanes_per_s=0.5).offset_m(1.0, W) == pytest.approx(-0.5 * W)
    h = LaneFault("heading", heading_deg=5.0, onset_s=1.0)
    assert h.angle_rad(0.5) == 0.0 and h.angle_rad(1.0) == pytest.approx(math.radians(5.0)) and h.offset_m(9.0, W) == 0.0
    p = h.apply(np.array([[40.0, 0.0]]), 2.0, W)[0]
    assert p == pytest.approx([40.0 * math.cos(math.radians(5)), 40.0 * math.sin(math.radians(5))])


@given(kind=st.sampled_from(LANE_FAULT_KINDS), mag=st.floats(-1.0, 1.0), ang=st.floats(-20.0, 20.0),
       t=st.floats(0.0, 20.0), pts=st.lists(st.tuples(st.floats(-100, 100), st.floats(-20, 20)), min_size=1, max_size=8))
@settings(max_examples=150, deadline=None)
def test_fault_is_rigid_and_inverse_undoes_it(kind, mag, ang, t, pts):
    f = LaneFault(kind, offset_lanes=mag, rate_lanes_per_s=0.3, heading_deg=ang)
    p = np.asarray(pts, dtype=float)
    q = f.apply(p, t, W)
    assert f.apply(q, t, W, inverse=True) == pytest.approx(p, abs=1e-9)
    if len(p) >= 2:  # distances preserved: a rigid error of the lane geometry
        assert np.linalg.norm(q[0] - q[-1]) == pytest.approx(np.linalg.norm(p[0] - p[-1]), abs=1e-9)


@pytest.mark.parametrize("kw, field", [
    ({"kind": "tilt"}, "kind"), ({"kind": "shift", "offset_lanes": math.nan}, "offset_lanes"),
    ({"kind": "drift", "rate_lanes_per_s": 0.0}, "rate_lanes_per_s"), ({"kind": "shift", "onset_s": -1.0}, "onset_s"),
    ({"kind": "heading", "heading_deg": 50.0}, "heading_deg"), ({"kind": "shift", "channels": ("zones",)}, "channels"),
    ({"kind": "shift", "channels": ()}, "channels"),
])
def test_lane_fault_rejects_bad_fields_by_name(kw, field):
    with pytest.raises(StudyError, match=field):
        LaneFault(**kw)


def test_lane_fault_round_trips_through_a_dict():
    f = LaneFault("drift", offset_lanes=-1.0, rate_lanes_per_s=0.2, onset_s=1.5, channels=("m2s",))
    assert LaneFault.from_dict(json.loads(json.dumps(f.to_dict()))) == f
    with pytest.raises(StudyError, match="unknown field"):
        LaneFault.from_dict({"kind": "shift", "bogus": 1})


def test_model_sampling_is_deterministic_within_ranges_and_uses_both_signs():
    m = LaneFaultModel()
    assert m.sample("shift", 7) == m.sample("shift", 7)
    shifts = [m.sample("shift", s).offset_lanes for s in range(60)]
    assert all(0.3 <= abs(x) <= 0.9 for x in shifts) and min(shifts) < 0 < max(shifts)
    drifts = [m.sample("drift", s) for s in range(30)]
    assert all(abs(d.offset_lanes) == 1.0 and 0.1 <= d.rate_lanes_per_s <= 0.5 and 0.0 <= d.onset_s <= 3.0 for d in drifts)
    heads = [m.sample("heading", s).heading_deg for s in range(60)]
    assert all(2.0 <= abs(h) <= 8.0 for h in heads) and min(heads) < 0 < max(heads)
    with pytest.raises(StudyError, match="kind"):
        m.sample("tilt", 0)
    with pytest.raises(StudyError, match="shift_lanes"):
        LaneFaultModel(shift_lanes=(0.9, 0.3))


def test_a_shifted_lane_estimate_reaches_the_m2s_zones():
    """The mechanism the study measures: a shift turns an in-lane obstacle into zone 2 for the SS
    zone policy, and a shift beyond the ego-lane plausibility check (1 m) makes it fall back to PS."""
    obstacle = box(30.0, -0.9, 34.5, 0.9)  # centred in the ego lane, 30 m ahead
    zones = LaneZones()
    assert zones.classify([obstacle], lanes()).zones == (1,)
    shifted = LaneFault("shift", offset_lanes=-0.77).perturb(lanes(), 0.0, W)  # 2.70 m to the right
    z = zones.classify([obstacle], shifted)
    assert z.lanes_used and z.zones == (2,)
    gross = LaneFault("shift", offset_lanes=-0.85).perturb(lanes(), 0.0, W)  # 2.98 m: ego 1.2 m outside its lane
    z = zones.classify([obstacle], gross)
    assert not z.lanes_used and z.zones == (1,)


def _observation(objects, t=0.0):
    ego = EgoState(x_m=0.0, y_m=-3.5, heading_rad=0.0, speed_mps=15.0, lane_index=1)
    return Observation(t_s=t, ego=ego, objects=objects, lanes=lanes(), lane_width_m=W, n_lanes=3)


def test_planner_channel_is_the_faulty_lane_geometry_and_exposed_outputs_follow_the_channels():
    obj = DetectedObject(footprint=((30.0, -0.9), (34.5, -0.9), (34.5, 0.9), (30.0, 0.9)), object_id=1)
    obs = _observation((obj,), t=1.0)
    fault = LaneFault("heading", heading_deg=4.0)
    stack = LaneFaultStack(ReferenceStack({"perception": {"position_noise_std_m": 0.0}}), fault)
    believed = stack._believed(obs).objects[0]
    # offsets of T^-1(object) from the true lanes = offsets of the object from the faulty lanes T(L)
    true_lines, faulty_lines = LaneLines.from_estimate(obs.lanes), LaneLines.from_estimate(fault.perturb(obs.lanes, 1.0, W))
    for j in range(len(true_lines.a)):
        a = lateral_offsets(np.asarray(believed.footprint), true_lines.a[j], true_lines.b[j])
        b = lateral_offsets(np.asarray(obj.footprint), faulty_lines.a[j], faulty_lines.b[j])
        assert a == pytest.approx(b, abs=1e-9)
    p = stack.step(obs)
    assert np.asarray(p.detections[0].footprint) == pytest.approx(np.asarray(obj.footprint), abs=1e-9)  # detected right
    assert p.lanes.boundaries != obs.lanes.boundaries  # m2s channel: the exposed lanes are faulty
    assert p.meta["lane_angle_rad"] == pytest.approx(math.radians(4.0))
    only_planner = LaneFaultStack(ReferenceStack(), LaneFault("shift", offset_lanes=0.5, channels=("planner",)))
    assert only_planner.step(obs).lanes.boundaries == obs.lanes.boundaries
    only_m2s = LaneFaultStack(ReferenceStack(), LaneFault("shift", offset_lanes=0.5, channels=("m2s",)))
    assert only_m2s._believed(obs).objects == obs.objects
    # keep-outs are placed with the same faulty geometry when the stack replans
    g = Guardrails(keep_out=(((30.0, -1.0), (35.0, -1.0), (35.0, 1.0), (30.0, 1.0)),), speed_cap_mps=20.0)
    assert stack.recompute(obs, g) is None or stack.recompute(obs, g).lanes is not None


# ------------------------------------------------------------------------------------------
# tasks, missions, summary
# ------------------------------------------------------------------------------------------
def test_cells_and_tasks():
    study = RegionsStudy(runs=2, kinds=("shift", "heading"))
    cells = study.cells()
    assert cells[:3] == [("exp1", "r1", None), ("exp1", "r2", "shift"), ("exp1", "r2", "heading")]
    assert len(cells) == 2 * (1 + 2 + 2)
    tasks = study.tasks()
    n_r2 = sum(1 for c in cells if c[1] == "r2")
    assert len(tasks) == len(cells) * 2 * 4 + n_r2 * 2  # + the zones-only ablation in region 2
    assert len({t.key for t in tasks}) == len(tasks)
    by = {}
    for t in tasks:
        by.setdefault((t.experiment, t.seed), set()).add(dict(t.params)["lane_fault"])
    assert all(len(v) == 1 for v in by.values())  # same fault for every architecture of a seed
    assert all(dict(t.params)["lane_fault"] == "" for t in tasks if t.experiment.endswith("-r1"))
    other = RegionsStudy(runs=2, kinds=("shift", "heading"), model=LaneFaultModel(shift_lanes=(0.4, 0.9))).tasks()
    assert {t.key for t in other if "shift" in t.experiment}.isdisjoint({t.key for t in tasks if "shift" in t.experiment})
    assert parse_cell(cell_name("exp2", "r2", "drift")) == ("exp2", "r2", "drift")
    with pytest.raises(StudyError, match="cell name"):
        parse_cell("exp1-r4")


@pytest.mark.parametrize("kw, field", [
    ({"runs": 0}, "runs"), ({"seed": -1}, "seed"), ({"regions": ("r4",)}, "regions"),
    ({"kinds": ("tilt",)}, "kinds"), ({"architectures": ("ml", "ml")}, "architectures"),
    ({"experiments": ("exp3",)}, "experiments"), ({"kinds": ()}, "kinds"),
])
def test_study_rejects_bad_input_by_name(kw, field):
    with pytest.raises(StudyError, match=field):
        RegionsStudy(**kw)


def test_region_missions():
    from synsimplex.mission.faults import ReplayFault
    from synsimplex.sim.scenarios import load_scenario

    inst = load_scenario("region_exp1", {"sim.timeout_s": "3"}).sample(0)
    fault = LaneFault("shift", offset_lanes=0.5)
    assert build_region_mission(inst, "r1", None) is None
    r3 = build_region_mission(inst, "r3", fault)
    assert isinstance(r3, LaneFaultStack) and isinstance(r3.stack, ReferenceStack)
    r2 = build_region_mission(inst, "r2", fault)
    assert isinstance(r2, ReplayFault) and r2.lane_detector.fault == fault
    with pytest.raises(StudyError, match="r1 has no lane fault"):
        build_region_mission(inst, "r1", fault)
    with pytest.raises(StudyError, match="needs a lane fault"):
        build_region_mission(inst, "r2", None)


def _rec(cell, arch, seed, collided, completed=False):
    return {"experiment": cell, "architecture": arch, "seed": seed, "collided": collided, "n_collisions": int(collided),
            "completed": completed, "time_s": 10.0, "end_reason": "collision" if collided else "stopped",
            "first_critical_level": "brake"}


def test_summary_and_table_from_records():
    recs = [_rec("exp1-r1", "ml", s, True) for s in range(4)] + [_rec("exp1-r1", "ps", s, False) for s in range(4)]
    recs += [_rec("exp1-r1", "ss", s, False) for s in range(4)]
    recs += [_rec("exp1-r2-shift", "ml", s, True) for s in range(4)] + [_rec("exp1-r2-shift", "ps", s, False) for s in range(4)]
    recs += [_rec("exp1-r2-shift", "ss", s, s == 0) for s in range(4)]
    recs += [_rec("exp1-r2-heading", "ml", s, False) for s in range(4)] + [_rec("exp1-r2-heading", "ps", s, False) for s in range(4)]
    recs += [_rec("exp1-r2-heading", "ss", s, s < 2) for s in range(4)]
    summary = summarize_regions(recs, {"runs": 4})
    c = summary["cells"]["exp1-r2-shift"]
    assert c["by_architecture"]["ss"]["collisions"] == rate_cell(1, 4)
    assert c["ordering"]["ss"]["holds"] is True
    assert summary["cells"]["exp1-r2-heading"]["ordering"]["ss"]["holds"] is False  # 0 ≤ 2 ≤ 0 fails
    pooled = summary["regions"]["exp1"]["r2"]
    assert pooled["by_architecture"]["ss"]["k"] == 3 and pooled["by_architecture"]["ss"]["n"] == 8
    text = regions_table_md(summary)
    assert "| exp1 | r2 | heading |" in text and "FAILS (0 ≤ 2 ≤ 0)" in text and "1/4 [0.05, 0.70]" in text
    json.dumps(summary, allow_nan=False)


# ------------------------------------------------------------------------------------------
# closed loop: region 1 lies inside the guarantee
# ------------------------------------------------------------------------------------------
def _episode(exp, arch, seed, region="r1", kind=None):
    study = RegionsStudy(runs=1, seed=seed, experiments=(exp,), regions=(region,), kinds=(kind,) if kind else (),
                         architectures=(arch,))
    (task,) = study.tasks()
    record, _ = run_region_episode(task, trace=False)
    return record


@pytest.mark.parametrize("exp, seeds", [("exp1", (0, 1, 2)), ("exp2", (0, 1))])
def test_region1_no_collision_under_ps_and_ss(exp, seeds):
    """Theorem 2/4 + Perception Simplex: with only the obstacle-detection fault (lanes correct) and the
    scene inside the envelope, PS and SS never collide."""
    for seed in seeds:
        for arch in ("ps", "ss"):
            r = _episode(exp, arch, seed)
            assert r["param_in_envelope"] is True and r["region"] == "r1"
            assert not r["collided"], f"{exp} region 1 {arch} seed {seed} collided: {r['command'] if 'command' in r else r}"


def test_region1_fault_is_real_the_ml_layer_hits_the_in_lane_obstacle():
    assert _episode("exp1", "ml", 0)["collided"]


@pytest.mark.slow
@pytest.mark.parametrize("exp", ["exp1", "exp2"])
def test_region1_no_collision_larger_seeded_set(exp):
    for seed in range(3, 13):
        for arch in ("ps", "ss-m2s", "ss"):
            r = _episode(exp, arch, seed)
            assert r["param_in_envelope"] and not r["collided"], (exp, arch, seed)


def test_region2_and_3_are_outside_the_envelope_and_record_the_fault():
    r = _episode("exp1", "ml", 0, "r3", "shift")
    assert r["param_in_envelope"] is False and r["param_scene_in_envelope"] is True
    assert r["lane_fault"].startswith("shift") and r["lane_fault_channels"] == "m2s,planner" and r["param_fault"] == "none"


# ------------------------------------------------------------------------------------------
# CLI
# ------------------------------------------------------------------------------------------
def test_cli_runs_a_small_study_and_resumes(tmp_path, capsys):
    out = tmp_path / "reg"
    argv = ["study", "regions", "--runs", "1", "--out", str(out), "--jobs", "1", "--experiments", "exp1",
            "--regions", "r1,r3", "--kinds", "shift", "--architectures", "ml"]
    assert main(argv) == 0
    for name in ("records.jsonl", "summary.json", "table.md", "runs.csv"):
        assert (out / name).exists()
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["cells"]) == {"exp1-r1", "exp1-r3-shift"}
    assert summary["meta"]["lane_fault_model"]["channels"] == ["m2s", "planner"]
    lines = (out / "records.jsonl").read_text().splitlines()
    assert main(argv) == 0  # resumed: nothing re-run
    assert (out / "records.jsonl").read_text().splitlines() == lines
    rec = json.loads(lines[0])
    assert rec["command"].startswith("synsimplex study regions --reproduce exp1-r")


@pytest.mark.parametrize("argv, message", [
    (["--regions", "r9"], "regions"),
    (["--kinds", "tilt"], "kinds"),
    (["--channels", "zones"], "channels"),
    (["--runs", "0"], "--runs"),
    (["--reproduce", "exp1-r1/ps"], "CELL/ARCH/SEED"),
    (["--reproduce", "exp1-r7/ps/1"], "cell name"),
])
def test_cli_rejects_bad_input(tmp_path, capsys, argv, message):
    assert main(["study", "regions", "--out", str(tmp_path / "x"), *argv]) == 2
    assert message in capsys.readouterr().err


def test_cli_reproduce_prints_the_record(capsys):
    assert main(["study", "regions", "--reproduce", "exp1-r1/ml/0"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["experiment"] == "exp1-r1" and rec["architecture"] == "ml" and rec["collided"] is True


# ------------------------------------------------------------------------------------------
# the zones-only ablation (SS(M2S) without the plan-path promotion)
# ------------------------------------------------------------------------------------------
def test_ablation_tasks_run_in_region2_only_under_their_own_label():
    tasks = RegionsStudy(runs=2, kinds=("shift",)).tasks()
    abl = [t for t in tasks if dict(t.params).get("variant") == ZONES_ONLY]
    assert abl and all(t.architecture == "ss-m2s" and "-r2-" in t.experiment for t in abl)
    assert len({t.key for t in tasks}) == len(tasks)
    assert RegionsStudy(runs=2, kinds=("shift",), ablation_regions=()).tasks() == [t for t in tasks if t not in abl]
    with pytest.raises(StudyError, match="ablation_regions"):
        RegionsStudy(ablation_regions=("r5",))


def test_ablation_switches_off_exactly_the_plan_path_promotion():
    """Same seed, same shifted lanes: the project's SS(M2S) promotes the in-path obstacle to zone 1
    (brake); the zones-only ablation keeps the lane zoning's answer (zone 2: throttle release)."""
    study = RegionsStudy(runs=1, seed=0, experiments=("exp1",), regions=("r2",), kinds=("shift",), architectures=("ss-m2s",))
    normal, ablation = study.tasks()
    assert dict(ablation.params)["variant"] == ZONES_ONLY
    fault = LaneFault.from_dict(json.loads(dict(normal.params)["lane_fault"]))
    r_normal, _ = run_region_episode(normal, trace=False)
    r_abl, _ = run_region_episode(ablation, trace=False)
    assert r_abl["architecture"] == ZONES_ONLY and r_normal["architecture"] == "ss-m2s"
    assert r_normal["first_critical_level"] == "brake"
    assert fault.kind == "shift" and abs(fault.offset_lanes) > 0.63  # enough to move the car out of the ego lane
    assert r_abl["first_critical_level"] == "throttle_release"
    assert r_abl["first_critical_t_s"] == r_normal["first_critical_t_s"]


def test_cli_reproduces_an_ablation_episode(capsys):
    assert main(["study", "regions", "--reproduce", f"exp1-r2-shift/{ZONES_ONLY}/0"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["architecture"] == ZONES_ONLY and rec["experiment"] == "exp1-r2-shift" and rec["first_critical_level"] == "throttle_release"
    assert main(["study", "regions", "--reproduce", "exp1-r2-shift/xx/0"]) == 2
    assert "architectures" in capsys.readouterr().err
