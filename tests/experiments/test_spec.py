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
    with pytest.raises(CampaignError, match="malformed YAML"):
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

# Boundary draws and mutants (issue 10.6): tests/experiments/test_boundary.py
