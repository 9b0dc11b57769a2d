"""Scenario files: loading, overrides, seeded sampling and clear errors."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from synsimplex.sim.scenarios import (
    Normal,
    ScenarioError,
    Uniform,
    draw,
    load_scenario,
    scenario_from_mapping,
    scenario_names,
    support,
)

SHIPPED = ("exp1_in_lane", "exp2_near_lane", "s2m_planner")


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenarios_load_as_the_paper_set_up(name):
    sc = load_scenario(name)
    assert sc.preset == "paper" and sc.rate_hz == 2.0 and sc.lidar.sensor == "carla-64"
    inst = sc.sample(0)
    assert inst.cruise_speed_mps > inst.v_max_safe_mps  # the paper: the ML layer drives above v_max_safe
    # τ covers at least the frame period, the control period and the brake's dead time (issue 10.1)
    assert inst.v_max_terms["tau_s"] >= 0.5 + 0.05 + 0.1 - 1e-9
    assert inst.world_config.lidar.spec.rotation_hz == 2.0
    assert set(SHIPPED) <= set(scenario_names())


def test_aliases_and_paths(tmp_path):
    assert load_scenario("exp1").name == "exp1_in_lane"
    assert load_scenario("s2m").fault.type == "drop"
    src = Path(__file__).resolve().parents[2] / "examples" / "scenarios" / "exp2_near_lane.yaml"
    p = tmp_path / "mine.yaml"
    p.write_text(src.read_text())
    assert load_scenario(p).experiment == "exp2"
    with pytest.raises(ScenarioError, match="unknown scenario 'nope'"):
        load_scenario("nope")
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario(tmp_path / "missing.yaml")


def test_sampling_is_seeded_and_within_the_stated_distributions():
    sc = load_scenario("exp2_near_lane")
    a, b, c = sc.sample(3), sc.sample(3), sc.sample(4)
    assert a.values == b.values and a.obstacles == b.obstacles and a.mission_seed == b.mission_seed
    assert a.values != c.values
    offs, dist, speed = [], [], []
    for seed in range(300):
        v = sc.sample(seed).values
        offs.append(v["obstacle0_inner_edge_offset_m"])
        dist.append(v["obstacle0_distance_m"])
        speed.append(v["cruise_speed_mps"])
    assert min(offs) >= -0.5 and max(offs) <= 1.2
    assert np.mean(offs) == pytest.approx(0.3, abs=0.06)
    assert 0.05 < np.mean(np.asarray(offs) < 0) < 0.3  # sometimes encroaches (~16 %)
    assert 70 <= min(dist) and max(dist) <= 110 and 19 <= min(speed) and max(speed) <= 23


def test_exp2_obstacle_geometry_follows_the_inner_edge_offset():
    sc = load_scenario("exp2_near_lane", {"obstacles.0.inner_edge_offset_m": "-0.2"})
    ob = sc.sample(0).obstacles[0]
    # the boundary between lanes 1 and 2 is at y = 1.75 - 2 * 3.5 = -5.25
    assert ob.y_m + ob.width_m / 2 == pytest.approx(-5.25 + 0.2)  # 0.2 m into the ego lane
    inst = load_scenario("exp1_in_lane", {"obstacles.0.distance_m": "50", "obstacles.0.lateral_offset_m": "0"}).sample(0)
    ob = inst.obstacles[0]
    assert ob.x_m - ob.length_m / 2 == pytest.approx(inst.world_config.vehicle.length_m / 2 + 50.0)
    assert ob.y_m == -3.5 and ob.height_m == 1.5


def test_overrides_dotted_yaml_typed_and_distribution_fields():
    sc = load_scenario(
        "exp1_in_lane",
        {"preset": "default", "ego.cruise_speed_mps": "12.5", "obstacles.0.kind": "truck",
         "obstacles.0.distance_m.low": "60", "fault.type": "none", "mission.planner.lane_change_time_s": "3",
         "safety.s2m_lookahead_s": "1.5", "road.n_lanes": "2"},
    )
    assert sc.ego.cruise_speed_mps == 12.5 and sc.rate_hz == 10.0
    assert sc.obstacles[0].kind == "truck" and sc.obstacles[0].distance_m.low == 60.0
    assert sc.fault.type == "none" and sc.mission == {"planner": {"lane_change_time_s": 3}}
    assert sc.safety["s2m_lookahead_s"] == 1.5 and sc.road.n_lanes == 2
    sc2 = load_scenario("exp1", {"preset": "default", "ego.cruise_speed_mps": "{dist: normal, mean: 15, std: 1}"})
    assert isinstance(sc2.ego.cruise_speed_mps, Normal) and support(sc2.ego.cruise_speed_mps) == (12.0, 18.0)
    sc3 = load_scenario("exp1", {"lidar.rate_hz": "1.5"})  # an explicit rate beats the preset's
    assert sc3.rate_hz == 1.5 and sc3.preset == "paper"


@pytest.mark.parametrize(
    "overrides, match",
    [
        ({"ego_speed_mps": "12"}, "unknown key 'ego_speed_mps'"),
        ({"ego.cruise": "12"}, "unknown key 'cruise'"),
        ({"ego.cruise_speed_mps": "-3", "preset": "default"}, "ego.cruise_speed_mps must be > 0"),
        ({"ego.initial_speed_mps": "-1"}, "ego.initial_speed_mps must be >= 0"),
        ({"obstacles.0.distance_m": "-10"}, "distance_m must be > 0"),
        ({"obstacles.0.distance_m": "{dist: uniform, low: -5, high: 20}"}, "distance_m must be > 0"),
        ({"obstacles.0.lateral_offset_m": "5.0"}, "off the road"),
        ({"obstacles.0.lane": "7"}, "obstacles.0.lane 7 is off the road"),
        ({"obstacles.0.distance_m": "500"}, "beyond the route"),
        ({"obstacles.0.kind": "spaceship"}, "unknown obstacle kind 'spaceship'"),
        ({"obstacles.0.inner_edge_offset_m": "0.2"}, "either lateral_offset_m or inner_edge_offset_m"),
        ({"obstacles.3.kind": "car"}, "index 3 out of range"),
        ({"obstacles.x.kind": "car"}, "index it with a number"),
        ({"ego.lane.x": "1"}, "has no sub-key"),
        ({"ego.cruise_speed_mps": "20", "ego.cruise_speed_mps.low": "10"}, "not a mapping"),
        ({"safety.h_min_m": "0.05"}, "no positive v_max_safe for safety.h_min_m = 0.05"),
        ({"lidar.sensor": "vlp16", "safety.h_min_m": "0.2"}, "lidar.sensor 'vlp16'.*safety.h_min_m = 0.2"),
        ({"lidar.sensor": "lidar-9000"}, "unknown sensor 'lidar-9000'"),
        ({"safety.coverage_limit": "2"}, "coverage_limit"),
        ({"safety.warp_drive": "1"}, "warp_drive"),
        ({"ego.vehicle.brake_decel_mps2": "6"}, "below the guaranteed deceleration"),
        ({"ego.cruise_speed_mps": "10"}, "preset 'paper' needs the ML cruise speed above v_max_safe"),
        ({"fault.type": "gremlins"}, "fault.type"),
        ({"ego.lane": "3"}, "ego.lane 3 is off the road"),
        ({"architectures": "[ml, xx]"}, "architectures"),
        ({"ego.cruise_speed_mps": "{dist: uniform, low: 30, high: 20}"}, "low <= high"),
        ({"obstacles.0.lateral_offset_m": "{dist: normal, mean: 0, std: -1}"}, "std"),
        ({"": "1"}, "malformed key"),
    ],
)
def test_bad_scenarios_name_the_field(overrides, match):
    with pytest.raises(ScenarioError, match=match):
        load_scenario("exp1_in_lane", overrides)


def test_exp2_only_errors():
    with pytest.raises(ScenarioError, match="off the road"):
        load_scenario("exp2_near_lane", {"obstacles.0.inner_edge_offset_m": "{dist: uniform, low: 0, high: 2.5}"})
    with pytest.raises(ScenarioError, match="needs an obstacle lane other than the ego lane"):
        load_scenario("exp2_near_lane", {"obstacles.0.lane": "1"})


def test_malformed_files(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed\n")
    with pytest.raises(ScenarioError, match="malformed YAML"):
        load_scenario(bad)
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    with pytest.raises(ScenarioError, match="empty"):
        load_scenario(empty)
    lst = tmp_path / "list.yaml"
    lst.write_text("- 1\n- 2\n")
    with pytest.raises(ScenarioError, match="mapping"):
        load_scenario(lst)
    with pytest.raises(ScenarioError, match="name"):
        scenario_from_mapping({"experiment": "x"})
    with pytest.raises(ScenarioError, match="seed"):
        load_scenario("exp1").sample(-1)


def test_in_envelope_flag():
    sc = load_scenario("exp1_in_lane")
    assert not sc.sample(0).in_envelope  # paper preset: cruise above v_max_safe
    # 13 m/s: the graded v_max_safe at 2 Hz is 13.55 m/s (issue 18, crests and sags included;
    # constant slopes only 14.65, the flat analysis > 15)
    ok = load_scenario("exp1_in_lane", {"preset": "default", "lidar.rate_hz": "2", "ego.cruise_speed_mps": "13"})
    assert ok.sample(0).in_envelope
    lanes = load_scenario("exp1_in_lane", {"preset": "default", "ego.cruise_speed_mps": "15",
                                           "mission.lanes.offset_std_m": "0.2"})
    assert not lanes.sample(0).in_envelope
    small = load_scenario("exp1_in_lane", {"preset": "default", "ego.cruise_speed_mps": "15",
                                           "obstacles.0.kind": "motorcycle"})
    assert not small.sample(0).in_envelope  # narrower than the 1.8 m the guarantee assumes


def test_in_envelope_uses_the_computed_v_max_safe_never_a_user_cap():
    base = {"preset": "default", "ego.cruise_speed_mps": "35"}
    plain = load_scenario("exp1_in_lane", base).sample(0)
    capped = load_scenario("exp1_in_lane", {**base, "safety.speed_cap_mps": "40"}).sample(0)
    assert capped.v_max_safe_mps == plain.v_max_safe_mps < 35.0  # computed, the cap left out
    assert capped.user_speed_cap_mps == 40.0 and plain.user_speed_cap_mps is None
    assert not capped.in_envelope
    # a cap below the computed v_max_safe does not widen the envelope either
    slow = load_scenario("exp1_in_lane", {"preset": "default", "ego.cruise_speed_mps": "12", "safety.speed_cap_mps": "5"})
    assert slow.sample(0).in_envelope and slow.sample(0).v_max_safe_mps > 12.0


@pytest.mark.parametrize("lidar, healthy", [({}, True), ({"lidar.dropout": "0.9"}, False), ({"lidar.dropout": "0.01"}, False),
                                           ({"lidar.noise_std_m": "5"}, False)])
def test_sensor_health_is_part_of_the_envelope(lidar, healthy):
    sc = load_scenario("exp1_in_lane", {"preset": "default", "ego.cruise_speed_mps": "15", **lidar})
    assert sc.sensor_healthy is healthy and sc.sample(0).in_envelope is healthy
    assert sc.lidar.noise_std_m <= sc.range_noise_model_m() or not healthy


@pytest.mark.parametrize("overrides, message", [
    ({"ego.cruise_speed_mps": "100"}, "ego.cruise_speed_mps can be 100.0 m/s, above ego.vehicle.max_speed_mps = 40.0"),
    ({"ego.initial_speed_mps": "41"}, "ego.initial_speed_mps can be 41.0 m/s"),
    ({"mission.nosuch": "1"}, "mission: unknown key 'nosuch'"),
    ({"mission.planner.nosuch": "1"}, "mission.planner: unknown key 'nosuch'"),
    ({"ego.vehicle.brake_ramp_s": "-1"}, "ego.vehicle.brake_ramp_s"),
])
def test_what_the_world_or_the_ml_layer_would_refuse_mid_run_is_refused_at_load(overrides, message):
    with pytest.raises(ScenarioError, match=re.escape(message)):
        load_scenario("exp1_in_lane", {"preset": "default", **overrides})


def test_scenario_files_reject_duplicate_keys_and_deep_nesting(tmp_path):
    dup = tmp_path / "dup.yaml"
    dup.write_text("name: a\nname: b\nexperiment: x\n")
    with pytest.raises(ScenarioError, match="duplicate key 'name'"):
        load_scenario(dup)
    deep = tmp_path / "deep.yaml"
    deep.write_text("name: a\nexperiment: x\nmission: " + "[" * 3000 + "]" * 3000 + "\n")
    with pytest.raises(ScenarioError, match="nested more than 32 levels deep"):
        load_scenario(deep)


@settings(max_examples=60, deadline=None)
@given(st.floats(-50, 50), st.floats(0, 10), st.integers(0, 2**31))
def test_draw_stays_within_support(low, width, seed):
    rng = np.random.default_rng(seed)
    u = Uniform(dist="uniform", low=low, high=low + width)
    n = Normal(dist="normal", mean=low + width / 2, std=width / 3 + 1e-3, low=low, high=low + width)
    for d in (u, n):
        x = draw(d, rng)
        lo, hi = support(d)
        assert lo <= x <= hi and math.isfinite(x)


def test_the_yaml_states_its_distributions():
    root = Path(__file__).resolve().parents[2] / "examples" / "scenarios"
    raw = yaml.safe_load((root / "exp2_near_lane.yaml").read_text())
    assert raw["obstacles"][0]["inner_edge_offset_m"] == {"dist": "normal", "mean": 0.3, "std": 0.3, "low": -0.5, "high": 1.2}


def test_support_validator_checks_every_value_a_distribution_gives_and_lets_none_pass():
    from pydantic import ValidationError

    from synsimplex.sim.distributions import FrozenModel, Number, support_validator

    class Section(FrozenModel):
        speed_mps: Number | None = None
        _speed = support_validator("speed_mps", "section.speed_mps", lo=0.0, lo_open=True)

    assert Section().speed_mps is None and Section(speed_mps=0.1).speed_mps == 0.1
    with pytest.raises(ValidationError, match=re.escape("section.speed_mps must be > 0.0 for every value, but it can be -1.0")):
        Section(speed_mps={"dist": "uniform", "low": -1.0, "high": 2.0})
    with pytest.raises(ValidationError, match=re.escape("section.speed_mps must be > 0.0 for every value, but it can be 0.0")):
        Section(speed_mps=0.0)  # the open bound itself


def test_scenarios_and_their_draws_pickle_for_the_campaign_workers():
    """The campaign's process pool (and Ray) ship ScenarioConfig / ScenarioInstance by pickle: the
    classes' new homes (sim/scenario_config.py) must unpickle to equal objects."""
    import pickle

    from synsimplex.sim import scenario_config, scenarios

    sc = load_scenario("exp2_near_lane", {"ego.cruise_speed_mps": "{dist: uniform, low: 21, high: 23}"})
    inst = sc.sample(5)
    assert scenarios.ScenarioConfig is scenario_config.ScenarioConfig
    assert pickle.loads(pickle.dumps(sc)) == sc and pickle.loads(pickle.dumps(inst)) == inst



@pytest.mark.parametrize("override, expected", [
    ("ego.cruise_speed_mps=abc", "--set ego.cruise_speed_mps=abc: expected a number or a distribution "
     "{dist: uniform, low, high} | {dist: normal, mean, std, low, high} | {dist: choice, values, weights}, got 'abc'"),
    ("sim.end_when_passed=maybe", "--set sim.end_when_passed=maybe: expected true or false, got 'maybe'"),
    ("fault.type=xx", "--set fault.type=xx: expected one of 'replay', 'drop', 'none', 'crash', got 'xx'"),
    ("ego.cruise_speed_mps={dist: uniform, low: 1}", "(uniform.high: Field required)"),
])
def test_a_wrong_set_value_is_one_plain_line(override, expected):
    """Issue 21: `--set ego.cruise_speed_mps=abc` printed pydantic's union internals
    (`tagged-union[function-after[_order(), Uniform],…]`)."""
    key, _, value = override.partition("=")
    with pytest.raises(ScenarioError) as exc:
        load_scenario("exp1_in_lane", {key: value})
    message = str(exc.value)
    assert expected in message and "\n" not in message
    assert "tagged-union" not in message and "function-after" not in message


def test_right_set_values_still_pass():
    config = load_scenario("exp1_in_lane", {
        "preset": "default", "ego.cruise_speed_mps": "{dist: uniform, low: 10, high: 12}",
        "sim.end_when_passed": "true", "safety.coverage_depth_tolerance_m": "null", "obstacles.0.height_m": "1.2"})
    assert config.sim.end_when_passed and config.obstacles[0].height_m == 1.2


_KEYS = ["ego.cruise_speed_mps", "sim.end_when_passed", "fault.type", "obstacles.0.height_m", "safety.h_min_m",
         "sim.nosuchkey", "nosuch", "obstacles.x.height_m"]
_VALUES = ["12.5", "1", "1.0", "true", "false", "null", "abc", "replay", "drop", "{dist: uniform, low: 1}", "[1, 2]", "3"]


@settings(max_examples=60, deadline=None)
@given(pairs=st.lists(st.tuples(st.sampled_from(_KEYS), st.sampled_from(_VALUES)), min_size=1, max_size=8))
def test_the_remembered_key_and_value_checks_refuse_what_a_fresh_check_refuses(pairs):
    """apply_overrides remembers valid keys and scalar values that passed their type check (issue 19:
    a campaign checks the same ones on every draw). Whatever was checked before, a value is refused
    exactly when a fresh check (memos cleared) refuses it, with the same message."""
    from synsimplex.sim import scenario_overrides as so

    def outcome(key: str, value: str) -> str:
        try:
            so.apply_overrides({}, {key: value})
            return "ok"
        except ScenarioError as exc:
            return str(exc)

    remembered = [outcome(k, v) for k, v in pairs]
    fresh = []
    for k, v in pairs:
        so._KEY_ANNOTATIONS.clear()
        so._VALID_SCALARS.clear()
        fresh.append(outcome(k, v))
    assert remembered == fresh
