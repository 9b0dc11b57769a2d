"""Campaign spec validation: impossible ranges, unknown presets/architectures/executors → a clear
error naming the field, and nothing written (hypothesis property tests)."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from synsimplex.cli import main
from synsimplex.experiments.campaign import RANGE_FIELDS, CampaignError, load_campaign_spec, spec_from_dict

REPO = Path(__file__).resolve().parents[2]
GOOD = {"name": "t", "scenario": "exp2_near_lane", "episodes": 4, "seed": 3, "architectures": ["ps", "ss"],
        "ranges": {"ego_speed_mps": [6.0, 12.0], "lateral_offset_m": [-0.5, 0.5]}, "choices": {"sensor": ["hdl64", "vlp16"]}}
POSITIVE = [name for name, (_, bound, _) in RANGE_FIELDS.items() if bound is not None]
finite = st.floats(min_value=-1e4, max_value=1e4, allow_nan=False)


@st.composite
def bad_specs(draw):
    """A spec with exactly one impossible entry, and the field name the error must mention."""
    spec = yaml.safe_load(yaml.safe_dump(GOOD))
    kind = draw(st.sampled_from(["min>max", "negative", "nonfinite", "arch", "executor", "sensor", "extra",
                                 "episodes", "seed", "range_extra"]))
    if kind == "min>max":
        name = draw(st.sampled_from(sorted(RANGE_FIELDS)))
        lo = draw(st.floats(min_value=0.01, max_value=1e4))
        hi = draw(st.floats(min_value=0.0, max_value=lo, exclude_max=True))
        spec["ranges"][name] = [lo, hi]
        return spec, name
    if kind == "negative":
        name = draw(st.sampled_from(POSITIVE))
        lo = draw(st.floats(min_value=-1e4, max_value=-1e-6))
        spec["ranges"][name] = [lo, abs(lo)]
        return spec, name
    if kind == "nonfinite":
        name = draw(st.sampled_from(sorted(RANGE_FIELDS)))
        spec["ranges"][name] = [draw(st.sampled_from([math.nan, -math.inf])), draw(st.sampled_from([math.inf, 5.0]))]
        return spec, name
    if kind == "arch":
        spec["architectures"] = ["ps", draw(st.text(alphabet="abcxyz-", min_size=1, max_size=8).filter(
            lambda s: s not in ("ml", "ps", "ss", "ss-m2s", "ss-s2m")))]
        return spec, "architectures"
    if kind == "executor":
        spec["executor"] = draw(st.sampled_from(["dask", "threads", "", "Ray"]))
        return spec, "executor"
    if kind == "sensor":
        spec["choices"]["sensor"] = [draw(st.sampled_from(["hdl65", "velodyne", "lidar"]))]
        return spec, "sensor"
    if kind == "extra":
        spec[draw(st.sampled_from(["episode", "archs", "range", "foo"]))] = 1
        return spec, "unknown field"
    if kind == "range_extra":
        spec["ranges"]["obstacle_speed_mps"] = [1, 2]
        return spec, "obstacle_speed_mps"
    if kind == "episodes":
        spec["episodes"] = draw(st.integers(max_value=0))
        return spec, "episodes"
    spec["seed"] = draw(st.integers(max_value=-1))
    return spec, "seed"


@settings(max_examples=60, deadline=None)
@given(bad_specs())
def test_bad_spec_is_rejected_by_the_cli_and_nothing_is_written(case):
    spec, field = case
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "spec.yaml"
        path.write_text(yaml.safe_dump(spec))
        out = Path(tmp) / "out"
        with pytest.raises(CampaignError, match=field):
            load_campaign_spec(path)
        assert main(["campaign", str(path), "--out", str(out)]) == 2
        assert not out.exists()


@settings(max_examples=40, deadline=None)
@given(st.sampled_from(sorted(RANGE_FIELDS)), finite, finite, st.integers(0, 50))
def test_draws_stay_inside_their_ranges(name, a, b, i):
    lo, hi = sorted((a, b))
    bound = RANGE_FIELDS[name][1]
    if bound is not None:
        lo, hi = abs(lo) + 0.001, abs(hi) + 0.002
        lo, hi = min(lo, hi), max(lo, hi)
    spec = spec_from_dict({**GOOD, "ranges": {name: [lo, hi]}})
    pairs = dict(spec.draw(i))
    value = float(pairs[RANGE_FIELDS[name][0]])
    assert lo <= value <= hi
    assert spec.draw(i) == spec.draw(i)  # deterministic per draw


def test_good_spec_tasks_and_commands():
    spec = spec_from_dict(GOOD)
    tasks = spec.tasks(resolve=False)
    assert len(tasks) == 4 * 2
    assert [t.seed for t in tasks[:4]] == [3, 3, 4, 4]
    assert {t.architecture for t in tasks} == {"ps", "ss"}
    t = tasks[0]
    cmd = t.command()
    assert cmd.startswith("synsimplex run --scenario exp2_near_lane --arch ps --seed 3 --set ")
    assert "--set ego.cruise_speed_mps=" in cmd
    assert "--set lidar.sensor=" in cmd
    assert len({x.key for x in tasks}) == len(tasks)


def test_cli_overrides_are_validated(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(GOOD))
    with pytest.raises(CampaignError, match="executor"):
        load_campaign_spec(path, executor="dask")
    with pytest.raises(CampaignError, match="address"):
        load_campaign_spec(path, address="1.2.3.4:6379")
    assert load_campaign_spec(path, episodes=7, jobs=None).episodes == 7


def test_malformed_and_missing_yaml(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("name: [unclosed\n")
    with pytest.raises(CampaignError, match="not valid YAML"):
        load_campaign_spec(p)
    p.write_text("- a\n- b\n")
    with pytest.raises(CampaignError, match="must be a mapping"):
        load_campaign_spec(p)
    with pytest.raises(CampaignError, match="not found"):
        load_campaign_spec(tmp_path / "nope.yaml")


@pytest.mark.parametrize("path", sorted((REPO / "examples" / "campaigns").glob("*.yaml")))
def test_example_specs_are_valid(path):
    spec = load_campaign_spec(path)
    assert spec.episodes > 0 and spec.architectures


def test_draws_are_resolved_through_the_scenario_before_anything_runs(tmp_path):
    """Ranges valid on their own but impossible for the scenario (obstacle beyond the route end,
    both lateral placements) fail at load time naming the key; nothing is written."""
    for ranges, field in (({"obstacle_distance_m": [220.0, 300.0]}, "distance_m"),
                          ({"lateral_offset_m": [-0.2, 0.2]}, "lateral_offset_m or inner_edge_offset_m")):
        spec = {**GOOD, "scenario": "exp2_near_lane", "ranges": ranges, "set": {"preset": "default"}}
        path = tmp_path / "s.yaml"
        path.write_text(yaml.safe_dump(spec))
        with pytest.raises(CampaignError, match=field):
            load_campaign_spec(path).tasks()
        out = tmp_path / "out"
        assert main(["campaign", str(path), "--out", str(out)]) == 2
        assert not out.exists()


def test_resolved_tasks_carry_the_scenario_hash():
    spec = spec_from_dict({**GOOD, "ranges": {"inner_edge_offset_m": [0.0, 0.5], "ego_speed_mps": [8.0, 12.0]},
                           "choices": {"obstacle_kind": ["car", "van"]}, "set": {"preset": "default"}})
    tasks = spec.tasks(episodes=3)
    assert len(tasks) == 6 and len({t.key for t in tasks}) == 6
    assert tasks[0].scenario_hash and tasks[0].scenario_hash == tasks[1].scenario_hash  # same draw, two archs
    assert tasks[0].scenario_hash != tasks[2].scenario_hash
    assert tasks[0].overrides[0] == ("preset", "default")


def test_spec_scenario_file_errors_are_reported(tmp_path):
    bad = tmp_path / "broken.yaml"
    bad.write_text("name: [x\n")
    spec = spec_from_dict({**GOOD, "scenario": str(bad)})
    with pytest.raises(CampaignError, match="malformed YAML"):
        spec.tasks()
    with pytest.raises(CampaignError, match="unknown scenario 'nope'"):
        spec_from_dict({**GOOD, "scenario": "nope"}).tasks()


# ----------------------------------------------------------------------------------------------
# Boundary draws and mutants (issue 10.6)

def _boundary_spec(**kw):
    from pathlib import Path

    from synsimplex.experiments.campaign import load_campaign_spec

    return load_campaign_spec(Path(__file__).resolve().parents[2] / "examples" / "campaigns" / "boundary_ss.yaml", **kw)


def test_every_boundary_draw_is_in_its_own_envelope_and_at_its_edge():
    from synsimplex.sim.scenarios import load_scenario

    spec = _boundary_spec()
    for i in range(8):
        pairs, ctx = spec.draw_with_context(i)
        inst = load_scenario(spec.scenario, dict(pairs)).sample(spec.seed + i)
        assert inst.in_envelope, pairs
        assert inst.v_max_safe_mps == ctx.v_max_safe_mps
        assert 0.97 * ctx.v_max_safe_mps - 1e-3 <= inst.cruise_speed_mps <= ctx.v_max_safe_mps
        assert inst.initial_speed_mps == inst.cruise_speed_mps
        ob = inst.obstacles[0]
        assert ctx.h_min_m <= ob.height_m <= ctx.h_min_m + 0.02 + 1e-3 and ob.width_m == ctx.width_m == 1.8
        # the footprint overlaps the ego's lateral extent by 5-50 cm: on the path, at its border
        overlap = 0.5 * (ctx.ego_width_m + ob.width_m) - abs(ob.y_m - inst.world_config.lane_center_y(1))
        assert 0.05 - 1e-3 <= overlap <= 0.5 + 1e-3
        assert 0.0 <= inst.world_config.lidar.phase_s < 1.0 / ctx.rate_hz
        assert inst.scenario.fault.decoy_gap_m == 15.0


def test_mutants_run_the_same_draws_with_one_change():
    from synsimplex.experiments.boundary import MUTANTS

    base = _boundary_spec()
    for name in MUTANTS:
        mutant = _boundary_spec(mutation=name)
        assert mutant.digest() != base.digest()
        for i in range(3):
            b, m = dict(base.draw(i)), dict(mutant.draw(i))
            changed = {k for k in set(b) | set(m) if b.get(k) != m.get(k)}
            if name == "over-speed":
                assert changed == {"ego.cruise_speed_mps", "ego.initial_speed_mps"}
                assert abs(float(m["ego.cruise_speed_mps"]) / float(b["ego.cruise_speed_mps"]) - 1.05) < 1e-3
            elif name == "under-height":
                h_min = base.draw_with_context(i)[1].h_min_m
                assert changed == {"obstacles.0.height_m"} and float(m["obstacles.0.height_m"]) == round(h_min - 0.02, 3)
            else:
                assert changed and all(k.startswith("safety.") for k in changed), changed
    assert dict(_boundary_spec(mutation="no-depth-coverage").draw(0))["safety.coverage_depth_tolerance_m"] == "null"


def test_an_unknown_mutant_and_bad_boundary_ranges_are_refused():
    from synsimplex.experiments.campaign import CampaignError, spec_from_dict

    with pytest.raises(CampaignError, match="unknown mutant 'nosuch'"):
        _boundary_spec(mutation="nosuch")
    base = {"scenario": "exp1_in_lane", "episodes": 1, "architectures": ["ss"]}
    for bad, msg in (({"ego_speed_ratio": [1.0, 0.9]}, "min <= max"), ({"lidar_phase_ratio": [0.0, 1.0]}, "below 1"),
                     ({"lateral_overlap_m": [0.0, 0.3]}, "lateral_overlap_m must lie")):
        with pytest.raises(CampaignError, match=msg):
            spec_from_dict({**base, "boundary": bad})


@pytest.mark.slow
def test_a_boundary_draw_stops_and_its_mutants_collide_or_stop_closer():
    # draw 0: hdl64 at 10 Hz, replay fault, 0.97 v_max_safe, 1.7 cm above h_min, decoy 15 m behind
    from synsimplex.experiments.campaign import run_task

    outcomes = {}
    for mutation in (None, "no-depth-coverage", "no-latency-chain"):
        task = _boundary_spec(mutation=mutation).tasks(1)[0]
        record = run_task(task)
        assert record["param_in_envelope"], mutation
        outcomes[mutation] = (record["end_reason"], record["stop_gap_m"])
    assert outcomes[None][0] == "stopped" and 0.0 < outcomes[None][1] < 10.0
    assert outcomes["no-depth-coverage"][0] == "collision"  # the decoy covers the missed obstacle
    # the latched brake absorbs the lost latency terms, but the stop gap shows them (8.55 -> 1.82 m)
    assert outcomes["no-latency-chain"][0] == "stopped" and outcomes["no-latency-chain"][1] < outcomes[None][1] - 3.0
