"""The graded analysis (issue 18; docs/detectability.md "Road model"): worst case over the road
model's constant relative slopes, braking on the steepest downhill, one v_max_safe printed, the
flat numbers kept under RoadModel.flat(), and h_min's sensitivity. The ray-cast evidence is in
test_road.py."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from synsimplex.lidar import detectability as D
from synsimplex.lidar.road_model import GRAVITY_MPS2, RoadModel
from synsimplex.lidar.sensors import get_sensor
from synsimplex.safety.config import SafetyConfig
from synsimplex.safety.layer import SafetyLayer

FLAT = RoadModel.flat()
#: measured: the largest h_req a 65-slope grid finds above the 17-slope curve (carla-64 0.115 m,
#: hdl32 0.048 m, hdl64 0.069 m), rounded up
SAMPLING_GAP_M = 0.15


@pytest.mark.parametrize("name", ["hdl64", "hdl32", "carla-64"])
def test_graded_curve_is_the_worst_of_its_slopes_and_above_the_flat_one(name, monkeypatch):
    spec = get_sensor(name)
    xs = np.linspace(6.0, 30.0, 25)
    graded, flat = D.required_height(spec, xs), D.required_height(spec, xs, road=FLAT)
    assert np.all(graded >= flat) and np.any(graded > flat + 0.05)
    assert D.coverage_start(spec) >= D.coverage_start(spec, road=FLAT)
    assert D.detection_distance(spec, 1.0) <= D.detection_distance(spec, 1.0, road=FLAT)
    # the worst case is taken over the sampled slopes: each one alone is below it
    import synsimplex.lidar.detectability.curve as curve

    slopes = D.road_slopes(RoadModel())
    assert len(slopes) == curve.ROAD_SLOPE_SAMPLES and 0.0 in slopes
    assert max(slopes) == pytest.approx(math.tan(RoadModel().slope_bound_rad))
    worst = np.zeros_like(xs)
    for s in slopes:
        monkeypatch.setattr(curve, "road_slopes", lambda road, s=s: (s,))
        one = D.required_height(spec, xs)
        assert np.all(one <= graded + 1e-12)
        worst = np.maximum(worst, one)
    assert np.array_equal(worst, graded)


@pytest.mark.parametrize("name", ["hdl32", "carla-64"])
def test_the_slope_sampling_gap_is_what_the_docs_state(name, monkeypatch):
    """The sup over slopes is sampled (ROAD_SLOPE_SAMPLES): a 4x denser grid finds h_req up to
    SAMPLING_GAP_M higher between the samples (docs/detectability.md "Road model" states it;
    the ray-cast sweeps try off-grid slopes). This pins the stated number."""
    import synsimplex.lidar.detectability.curve as curve

    spec = get_sensor(name)
    x0, x1 = D.line_range(spec)
    xs = np.linspace(x0 + 0.01, x1, 200)
    coarse = D.required_height(spec, xs)
    monkeypatch.setattr(curve, "ROAD_SLOPE_SAMPLES", 4 * (curve.ROAD_SLOPE_SAMPLES - 1) + 1)
    dense = D.required_height(spec, xs)
    assert np.all(dense >= coarse - 1e-12)
    assert float(np.max(dense - coarse)) <= SAMPLING_GAP_M


#: measured: the largest h_req a denser grade-change family (9 slopes, knots every 1 m) finds above
#: the default one (5 slopes, 2 m) on the line range (carla-64 0.025 m, hdl32 0.057 m, hdl64
#: 0.069 m), rounded up
CHANGE_SAMPLING_GAP_M = 0.1


@pytest.mark.slow
@pytest.mark.parametrize("name", ["hdl32", "carla-64", "hdl64"])
def test_the_grade_change_sampling_gap_is_what_the_docs_state(name, monkeypatch):
    """The sup over grade changes ahead is sampled too (ROAD_CHANGE_SLOPE_SAMPLES, ROAD_KNOT_STEP_M;
    docs/detectability.md "Grade changes ahead"): the denser family contains the default one, so it
    is never lower, and it is at most CHANGE_SAMPLING_GAP_M higher. Pins the stated number."""
    import synsimplex.lidar.detectability.curve as curve

    spec = get_sensor(name)
    x0, x1 = D.line_range(spec)
    xs = np.linspace(x0 + 0.01, x1, 120)
    coarse = D.required_height(spec, xs)
    monkeypatch.setattr(curve, "ROAD_CHANGE_SLOPE_SAMPLES", 2 * (curve.ROAD_CHANGE_SLOPE_SAMPLES - 1) + 1)
    monkeypatch.setattr(curve, "ROAD_KNOT_STEP_M", curve.ROAD_KNOT_STEP_M / 2)
    dense = D.required_height(spec, xs)
    ok = np.isfinite(coarse)
    assert np.all(dense[ok] >= coarse[ok] - 1e-12)
    assert float(np.max(dense[ok] - coarse[ok])) <= CHANGE_SAMPLING_GAP_M


def test_grade_changes_raise_the_curve_and_constant_slopes_only_is_the_old_analysis():
    """The grade-change family only adds to the constant-slope worst case (noise_aware), and
    ``grade_change_max=0`` is the constant-slope analysis exactly; verified states constant slopes."""
    spec = get_sensor("carla-64")
    xs = np.linspace(6.0, 30.0, 25)
    full = D.required_height(spec, xs)
    constant = D.required_height(spec, xs, road=RoadModel(grade_change_max=0.0))
    assert np.all(full >= constant) and np.any(full > constant + 0.05)
    assert D.road_changes(RoadModel(grade_change_max=0.0)) == () and D.road_changes(FLAT) == ()
    from synsimplex.lidar.pipeline import DetectorConfig

    verified = DetectorConfig(ground_method="verified")
    np.testing.assert_array_equal(D.required_height(spec, xs, config=verified),
                                  D.required_height(spec, xs, config=verified, road=RoadModel(grade_change_max=0.0)))
    with pytest.raises(Exception, match="grade_change_max"):
        RoadModel(grade_change_max=0.07)


def test_flat_model_is_a_zero_slope_and_a_zero_loss():
    assert D.road_slopes(FLAT) == (0.0,) and FLAT.downhill_decel_loss_mps2() == 0.0
    cfg = SafetyConfig(road_grade_max=0.0, road_relative_grade_max=0.0, road_pitch_tolerance_deg=0.0)
    assert cfg.road_model == FLAT
    with pytest.raises(D.DetectabilityError, match="road"):
        D.required_height(get_sensor("hdl32"), 10.0, road="flat")


def test_v_max_safe_brakes_with_the_downhill_loss():
    spec = get_sensor("carla-64")
    road = RoadModel()
    g = D.v_max_safe(spec, 1.0, 7.0, 0.01, road=road)
    loss = GRAVITY_MPS2 * math.sin(math.atan(0.06))
    assert g.terms["a_brake_mps2"] == pytest.approx(7.0 - loss) and g.terms["a_brake_nominal_mps2"] == 7.0
    a, tau, room = g.terms["a_brake_mps2"], g.terms["tau_s"], g.terms["available_m"]
    assert g.v_max_mps * tau + g.v_max_mps ** 2 / (2 * a) == pytest.approx(room)
    # mutant: the flat braking term on the graded d_det is faster than the stated cap
    only_grade = D.v_max_safe(spec, 1.0, 7.0, 0.01, road=RoadModel(grade_max=0.0))
    assert only_grade.terms["d_det_m"] == g.terms["d_det_m"] and only_grade.v_max_mps > g.v_max_mps
    with pytest.raises(D.DetectabilityError, match="downhill"):
        D.v_max_safe(spec, 1.0, 0.5, 0.01, road=RoadModel(grade_max=0.06))


def test_the_layer_uses_its_configs_road():
    spec = get_sensor("carla-64")
    graded = SafetyLayer(spec, SafetyConfig()).v_max_safe(2.4)
    flat = SafetyLayer(spec, SafetyConfig(road_grade_max=0.0, road_relative_grade_max=0.0,
                                          road_pitch_tolerance_deg=0.0)).v_max_safe(2.4)
    assert graded.v_max_mps < flat.v_max_mps
    assert graded.terms["d_det_m"] == D.detection_distance(spec, 1.0)
    assert flat.terms["d_det_m"] == D.detection_distance(spec, 1.0, road=FLAT)
    # the flat layer cap of issue 18's report (terms.safety_layer 19.08 m/s on carla-64)
    assert flat.v_max_mps == pytest.approx(19.083, abs=1e-3)


def test_cli_prints_one_v_max_safe_and_the_flat_and_graded_terms(capsys):
    from synsimplex.cli import main

    assert main(["detectability", "--sensor", "carla-64", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    t = doc["terms"]
    r = t["road_model"]
    assert r["model"] == RoadModel().to_dict()
    assert r["graded"]["d_det_m"] < r["flat"]["d_det_m"] and r["graded"]["v_max_safe_mps"] < r["flat"]["v_max_safe_mps"]
    assert r["graded"]["a_brake_mps2"] < r["flat"]["a_brake_mps2"] == 7.0
    # one v_max_safe: the top-level one is the layer's, on the graded road
    layer = SafetyLayer(get_sensor("carla-64"), SafetyConfig()).v_max_safe(2.4)
    assert doc["v_max_safe"] == pytest.approx(layer.v_max_mps) == r["graded"]["v_max_safe_mps"]
    assert t["safety_layer"]["v_max_safe_mps"] == doc["v_max_safe"]
    assert "v_max_safe" not in t["perception_simplex_latency_model"] and "not the cap" in \
        t["perception_simplex_latency_model"]["note"]
    assert "road within" in doc["model"]
    assert main(["detectability", "--sensor", "carla-64", "--grade-max", "-1"]) == 2
    assert "grade_max" in capsys.readouterr().err


def test_h_min_sensitivity_finds_the_cell_edge():
    """carla-64's boundary h_min 0.983 m sits on a flat-analysis cell edge: 1 cm lower or 1 %
    steeper costs metres of d_det; the constant-slope analysis at that h_min is robust to both."""
    spec = get_sensor("carla-64")
    flat = D.h_min_sensitivity(spec, 0.983, road=FLAT)
    assert flat["loss_lower_m"] > 3.0 and flat["loss_steeper_m"] > 3.0
    constant = RoadModel(grade_change_max=0.0)
    graded = D.h_min_sensitivity(spec, 0.983, road=constant)
    assert graded["loss_lower_m"] < 1.0 and graded["loss_steeper_m"] < 1.0
    pick = D.robust_h_min(spec, 0.983, tol_m=1.0, h_max_m=1.1, road=constant)
    assert pick["loss_lower_m"] <= 1.0 and pick["loss_steeper_m"] <= 1.0 and pick["h_min_m"] >= 0.983
    # with crests and sags in the worst case (the default), 1 % more relative grade costs carla-64
    # metres at every h up to 1.1 m (docs/detectability.md "Choosing h_min")
    changes = D.h_min_sensitivity(spec, 0.983)
    assert changes["loss_lower_m"] < 1.0 and changes["loss_steeper_m"] > 3.0
    with pytest.raises(D.DetectabilityError, match="no h in"):
        D.robust_h_min(spec, 0.983, tol_m=1.0, h_max_m=1.1)
    with pytest.raises(D.DetectabilityError, match="dh_m"):
        D.h_min_sensitivity(spec, 0.5, dh_m=0.6)


def test_old_module_paths_are_the_moved_modules():
    """The detectability family moved into lidar/detectability/ (issue 18); every old path is the
    same module object, so imports and attribute patches keep working."""
    import importlib

    for name in ("args", "curve", "line", "speed", "sweep"):
        old = importlib.import_module(f"synsimplex.lidar.detectability_{name}")
        assert old is importlib.import_module(f"synsimplex.lidar.detectability.{name}")
    from synsimplex.lidar.detectability_line import detection_range

    assert detection_range is D.detection_range


def test_d_det_is_one_memo_entry_for_every_spin_rate_and_the_same_as_computed_for_each():
    """detection_range memoises on the sensor's geometry only (line._geometry_only): a campaign that
    draws the frame rate asks once per sensor. Oracle: the cell bounds of each rate's own spec,
    computed afresh (``_cell_bounds``, no memo), give the same d_det — the analysis reads no spin
    rate, description or table source."""
    from synsimplex.lidar.detectability import line
    from synsimplex.lidar.pipeline import DetectorConfig

    base, cfg = get_sensor("hdl32"), DetectorConfig()
    specs = [base.with_(rotation_hz=hz, description=f"at {hz} Hz", beam_table_source=src)
             for hz, src in ((10.0, "datasheet"), (20.0, "spec file"), (5.0, "unit calibration: x.xml"))]
    line._detection_range_cached.cache_clear()
    got = [D.detection_range(s, 1.0, config=cfg) for s in specs]
    assert line._detection_range_cached.cache_info().misses == 1
    assert len(set(got)) == 1
    x0 = D.coverage_start(specs[1], config=cfg)
    nodes = line._grid(x0, float(base.max_range_m), D.GRID_STEP_M)
    bounds = line._cell_bounds(specs[1], nodes, cfg, 0.0, 1.8, RoadModel())
    bad = np.flatnonzero(~(bounds <= 1.0))
    assert got[1][1] == (float(nodes[bad[0]]) if bad.size else float(nodes[-1]))
    other = base.with_(mount_height_m=base.mount_height_m + 0.1)  # geometry does make its own entry
    D.detection_range(other, 1.0, config=cfg)
    assert line._detection_range_cached.cache_info().misses == 2


def test_d_det_shares_its_height_independent_scan_blocks_and_agrees_with_the_curve():
    """d_det(h) of many heights reuses one set of memoised cell bounds (line.py ``_scan_block``);
    each value must still be the first grid node whose cell bound exceeds h. Oracle: the bounds
    computed afresh over the whole grid by ``_cell_bounds`` (no memo), for heights asked in
    shuffled order so that a block memoised for one height and wrong for another is caught."""
    from synsimplex.lidar.detectability import line
    from synsimplex.lidar.pipeline import DetectorConfig

    spec, cfg = get_sensor("carla-64"), DetectorConfig()
    line._detection_range_cached.cache_clear()
    line._scan_block.cache_clear()
    heights = [0.9, 0.31, 1.7, 0.55, 1.2, 0.999, 2.5]
    got = {h: D.detection_range(spec, h, config=cfg)[1] for h in heights}
    assert line._scan_block.cache_info().hits > 0  # shared, not recomputed per height
    x0 = D.coverage_start(spec, config=cfg)
    nodes = line._grid(x0, float(spec.max_range_m), D.GRID_STEP_M)
    bounds = line._cell_bounds(spec, nodes, cfg, 0.0, 1.8, RoadModel())
    for h in heights:
        bad = np.flatnonzero(~(bounds <= h))
        want = float(nodes[bad[0]]) if bad.size else float(nodes[-1])
        assert got[h] == want, h


def test_cli_grade_change_bound_is_stated_and_checked(capsys):
    """``--grade-change-max 0`` states constant slopes only (the larger d_det of that analysis, the
    bound in the printed model); a bound above the walk's 5 % is refused, exit 2, naming the field."""
    from synsimplex.cli import main

    assert main(["detectability", "--sensor", "hdl32", "--grade-change-max", "0", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["terms"]["road_model"]["model"]["grade_change_max"] == 0.0
    constant = D.detection_range(get_sensor("hdl32"), 1.0, road=RoadModel(grade_change_max=0.0))[1]
    assert doc["terms"]["d_det_m"] == pytest.approx(constant)
    assert constant > D.detection_range(get_sensor("hdl32"), 1.0)[1]
    assert main(["detectability", "--sensor", "hdl32", "--grade-change-max", "0.07", "--json"]) == 2
    assert "grade_change_max" in capsys.readouterr().err


def test_a_road_model_reads_back_from_its_printed_terms():
    """``RoadModel.from_dict`` is the inverse of ``to_dict`` (the campaign rebuilds the layer's model
    from its v_max_safe terms: a field it dropped would state another envelope)."""
    for road in (RoadModel(), FLAT, RoadModel(grade_change_max=0.0), RoadModel(0.04, 0.03, math.radians(0.2), 0.01)):
        back = RoadModel.from_dict(road.to_dict())
        assert back.to_dict() == pytest.approx(road.to_dict()) and back.grade_change_max == road.grade_change_max
