"""The graded boundary world (docs/experiments.md "Boundary falsification"): road grade and LiDAR
pitch as boundary ranges, drawn last and rounded towards 0, searchable, and labelled against
the layer's own road model (SafetyConfig.road_model)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from synsimplex.experiments.boundary import Boundary, road_pairs, world_pairs
from synsimplex.experiments.search.space import UnitRng
from synsimplex.lidar.road_model import RoadModel
from synsimplex.safe_load import load_file
from synsimplex.sim.scenarios import load_scenario

REPO = Path(__file__).resolve().parents[2]
GAMMA_DEG = math.degrees(RoadModel().slope_bound_rad)


def test_road_ranges_are_drawn_last_rounded_towards_zero_and_stay_in_range():
    b = Boundary(road_grade=(-0.06, 0.06), lidar_pitch_deg=(-1.6458, 1.6458))
    for seed in range(50):
        pairs = dict(road_pairs(b, np.random.default_rng(seed), 3))
        g, p = float(pairs["road.grade"]), float(pairs["lidar.pitch_deg"])
        assert abs(g) <= 0.06 and abs(p) <= 1.645 < GAMMA_DEG
    # the extreme coordinates: truncated towards 0, never rounded outwards
    assert dict(road_pairs(b, UnitRng([1.0, 0.0]), 3)) == {"road.grade": "0.06", "lidar.pitch_deg": "-1.645"}
    # a spec without them draws what it drew before (no generator call)
    rng = UnitRng()
    assert road_pairs(Boundary(), rng, 3) == [] and rng.calls == []


def test_road_ranges_come_after_the_world_draws():
    b = Boundary(decoy_gap_m=((0.0, 3.0),), road_grade=(-0.06, 0.06), lidar_pitch_deg=(-1.0, 1.0))
    rng = UnitRng()
    keys = [k for k, _ in world_pairs(b, None, rng, 3)]
    assert keys == ["fault.decoy_gap_m", "road.grade", "lidar.pitch_deg"]
    assert [(d.low, d.high) for d in rng.calls[-2:]] == [(-0.06, 0.06), (-1.0, 1.0)]


@pytest.mark.parametrize("field, value", [("road_grade", (0.1, -0.1)), ("road_grade", (-0.6, 0.0)),
                                          ("lidar_pitch_deg", (-11.0, 1.0)), ("lidar_pitch_deg", (math.nan, 1.0))])
def test_bad_road_ranges_name_the_field(field, value):
    with pytest.raises(ValidationError, match=field):
        Boundary(**{field: value})


def test_the_graded_spec_is_boundary_ss_on_the_default_road_model_with_both_ranges_at_its_bounds():
    graded = load_file(REPO / "examples/campaigns/boundary_graded_ss.yaml")
    flat = load_file(REPO / "examples/campaigns/boundary_ss.yaml")
    # the one road setting: no grade change ahead (its world drives one constant grade per draw)
    assert [k for k in graded["set"] if k.startswith("safety.road_")] == ["safety.road_grade_change_max"]
    assert graded["set"]["safety.road_grade_change_max"] == 0.0
    assert ({k: v for k, v in flat["set"].items() if not k.startswith("safety.road_")}
            == {k: v for k, v in graded["set"].items() if not k.startswith("safety.road_")})
    # the one other difference: the graded spec states its pedestrian class as the layer's model
    # (layer_model: in the envelope; tests/experiments/test_layer_model_class.py)
    stated = [{k: v for k, v in c.items() if k != "layer_model"} for c in graded["boundary"]["obstacle_classes"]]
    assert [c.get("layer_model", False) for c in graded["boundary"]["obstacle_classes"]] == [False, True]
    assert {**{k: v for k, v in graded["boundary"].items() if k not in ("road_grade", "lidar_pitch_deg")},
            "obstacle_classes": stated} == flat["boundary"]
    road = RoadModel()  # the layer's default (SafetyConfig.road_model with no road_* set)
    assert graded["boundary"]["road_grade"] == [-road.grade_max, road.grade_max]
    lo, hi = graded["boundary"]["lidar_pitch_deg"]
    assert lo == -hi and 0.0 < GAMMA_DEG - math.trunc(hi * 1000) / 1000 < 1e-3  # its bound, after rounding


@pytest.mark.parametrize("sets, reason", [
    ({"road.grade": "-0.06", "lidar.pitch_deg": str(math.trunc(GAMMA_DEG * 1e6) / 1e6)}, None),
    ({"road.grade": "0.06", "lidar.pitch_deg": "-1.6"}, None),
    ({"road.grade": "-0.0601"}, "road_grade_max"),
    ({"lidar.pitch_deg": "1.6458"}, "pitch"),
    ({"lidar.pitch_deg": "-3.0"}, "pitch"),
    # the flat road model of boundary_ss.yaml: any grade or pitch is outside it
    ({"road.grade": "0.01", "safety.road_grade_max": "0.0"}, "road_grade_max"),
    ({"lidar.pitch_deg": "0.1", "safety.road_relative_grade_max": "0.0", "safety.road_pitch_tolerance_deg": "0.0"},
     "pitch"),
])
def test_a_grade_or_pitch_beyond_the_layers_road_model_is_out_of_the_envelope_with_the_reason(sets, reason):
    sc = load_scenario("exp1_in_lane", {"lidar.sensor": "hdl32", **sets})
    got = sc.road_envelope_violation()
    if reason is None:
        assert got is None
    else:
        assert got is not None and reason in got
    inst = sc.sample(0)
    assert inst.road_violation == got
    assert inst.values["road_envelope"] == (got or "in")
    if got is not None:
        assert not inst.in_envelope and not inst.in_envelope_at(0.0)


def test_a_flat_world_records_no_road_label():
    inst = load_scenario("exp1_in_lane", {"lidar.sensor": "hdl32"}).sample(0)
    assert inst.road_violation is None and "road_envelope" not in inst.values


def test_the_search_finds_grade_and_pitch_as_its_last_dimensions_and_places_them():
    """experiments/search makes every boundary range a dimension: the graded ranges are the last
    two, and a search point moves exactly those keys (boundary_ss on its flat road model plus the
    two ranges, so the draw stays cheap; the dimension list does not depend on the road model)."""
    from synsimplex.experiments.campaign_spec import spec_from_dict
    from synsimplex.experiments.search.space import search_space

    data = load_file(REPO / "examples/campaigns/boundary_ss.yaml")
    data["boundary"].update({"road_grade": [-0.06, 0.06], "lidar_pitch_deg": [-1.0, 1.0]})
    spec = spec_from_dict(data)
    dims = search_space(spec, probe=False)
    assert [(d.low, d.high) for d in dims[-2:]] == [(-0.06, 0.06), (-1.0, 1.0)]
    point = [0.5] * len(dims)
    point[-2:] = [0.0, 1.0]
    pairs = dict(spec.draw_with_context(0, UnitRng(point))[0])
    assert (pairs["road.grade"], pairs["lidar.pitch_deg"]) == ("-0.06", "1.0")
