"""Boundary falsification (issue 10.6; experiments/boundary.py): every draw in its own envelope
and at its edge — worst-case first detection at the guarantee's d_det and the worst frame phase —
and mutants that run the same draws with one safeguard removed or one bound exceeded."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

SPEC = Path(__file__).resolve().parents[2] / "examples" / "campaigns" / "boundary_ss.yaml"


def _spec(**kw):
    return _spec_at(SPEC, **kw)


def _spec_at(path, **kw):
    from synsimplex.experiments.campaign import load_campaign_spec

    return load_campaign_spec(path, **kw)


def _oracle_d_det(spec, h_m, terms) -> float:
    """d_det from the detectability analysis directly (the oracle of the reveal distance), on the
    flat road the boundary specs state (their simulated world is flat: no grade slack at the edge)."""
    from synsimplex.lidar.detectability import detection_range
    from synsimplex.lidar.pipeline import DetectorConfig
    from synsimplex.lidar.road_model import RoadModel

    assert terms["road"]["grade_max"] == terms["road"]["relative_grade_max"] == terms["road"]["pitch_tolerance_deg"] == 0.0

    # the detector the terms state (min_points 0, VOD's any cluster, is a 1-pixel cluster)
    detector = DetectorConfig(ground_angle_deg=terms["ground_angle_deg"], ground_method=terms["ground_method"],
                              beta_deg=terms["beta_deg"], min_cluster_size=max(1, terms["min_points"]))
    return detection_range(spec, h_m, config=detector, gap_m=terms["gap_m"], width_m=terms["width_m"],
                           road=RoadModel.flat())[1]


@pytest.mark.slow
def test_every_boundary_draw_is_in_its_own_envelope_at_its_edge_and_revealed_at_d_det():
    from synsimplex.experiments.boundary import frame_times_s
    from synsimplex.sim.scenarios import load_scenario

    spec = _spec()
    for i in range(4):
        pairs, ctx = spec.draw_with_context(i)
        sc = load_scenario(spec.scenario, dict(pairs))
        inst = sc.sample(spec.seed + i)
        terms = inst.v_max_terms
        ob = inst.obstacles[0]
        if ob.width_m < terms["width_m"]:  # the pedestrian class, outside a car-sized guarantee
            assert not inst.in_envelope and (ob.width_m, ob.height_m) == (0.5, 1.5)
            continue
        assert inst.in_envelope, pairs
        # h_min lowered to its cell edge: the same d_det (so the same v_max_safe), 1 mm less is not
        h_min = terms["h_min_m"]
        assert inst.v_max_safe_mps == pytest.approx(ctx.v_max_safe_mps, rel=1e-12)
        assert _oracle_d_det(sc.lidar_spec(), h_min, terms) == terms["d_det_m"] == ctx.d_det_m
        assert _oracle_d_det(sc.lidar_spec(), h_min - 1e-3, terms) < terms["d_det_m"]
        assert 0.97 * ctx.v_max_safe_mps - 1e-3 <= inst.cruise_speed_mps <= ctx.v_max_safe_mps
        assert h_min <= ob.height_m <= h_min + 0.02 + 1e-3 and ob.width_m == 1.8
        # revealed at the guarantee's d_det of its own height (rounded up by < 1 mm: never later)
        d_det = _oracle_d_det(sc.lidar_spec(), ob.height_m, terms)
        assert d_det <= ob.reveal_distance_m < d_det + 1e-3
        # worst frame phase: at constant speed the sensor crosses the reveal distance just after
        # a frame, the next frame comes lag x the frame interval later
        overhang = sc.front_overhang_m()
        gap_y = abs(ob.y_m - inst.world_config.lane_center_y(1)) - 0.5 * ob.width_m
        along = math.sqrt(ob.reveal_distance_m ** 2 - gap_y ** 2)
        t_cross = (ob.x_m - 0.5 * ob.length_m - along) / inst.initial_speed_mps
        frames = frame_times_s(sc.rate_hz, sc.sim.dt_s, t_cross + 1.0)
        before = max(t for t in frames if t <= t_cross)
        after = min(t for t in frames if t > t_cross)
        assert 0.0 < after - t_cross < after - before and inst.world_config.lidar.phase_s == 0.0
        assert ob.x_m - 0.5 * ob.length_m - overhang > 75.0  # far beyond the braking distance at t = 0


def test_mutants_run_the_same_draws_with_one_change():
    from synsimplex.experiments.boundary import MUTANTS, OVER_SPEED_CAP_RATIO, detection_distance_of, v_max_for_distance

    base = _spec()
    for name in MUTANTS:
        mutant = _spec(mutation=name)
        assert mutant.digest() != base.digest()
        for i in range(3):
            (b, ctx), m = base.draw_with_context(i), dict(mutant.draw(i))
            b = dict(b)
            changed = {k for k in set(b) | set(m) if b.get(k) != m.get(k)}
            placement = {"obstacles.0.distance_m"}  # the start distance that places the reveal after a frame
            if name.startswith("over-speed"):
                assert changed - placement == {"ego.cruise_speed_mps", "ego.initial_speed_mps", "safety.h_min_m"}
                ratio = MUTANTS[name].speed_ratio_scale
                assert abs(float(m["ego.cruise_speed_mps"]) / float(b["ego.cruise_speed_mps"]) - ratio) < 1e-3
                # the raised cap is above the over-speed ego (else the cap would slow it down)
                h = float(m["safety.h_min_m"])
                cap = v_max_for_distance(ctx, detection_distance_of(ctx, h))
                assert cap >= OVER_SPEED_CAP_RATIO * ctx.v_max_safe_mps > float(m["ego.cruise_speed_mps"])
            elif name in ("min-points-above-guarantee", "loose-ground-tolerance"):
                # the running detector degraded; the claim (d_det, reveal, speed) untouched
                assert len(changed) == 1 and next(iter(changed)).startswith("mutation.detector_"), changed
            elif MUTANTS[name].speed_from_layer:
                # a safeguard removed; the speed ratio applies to the mutated layer's own v_max_safe
                safety = {k for k in changed if k.startswith("safety.")}
                assert safety and changed - safety - placement <= {"ego.cruise_speed_mps", "ego.initial_speed_mps"}
                assert float(m["ego.cruise_speed_mps"]) >= float(b["ego.cruise_speed_mps"])
            else:
                assert changed and all(k.startswith("safety.") for k in changed), changed
    assert dict(_spec(mutation="no-depth-coverage").draw(0))["safety.coverage_depth_tolerance_m"] == "null"
    assert dict(_spec(mutation="coverage-tolerance-1m").draw(0))["safety.coverage_depth_tolerance_m"] == "1.0"
    # min-points: one more than columns x rows the analysis guarantees at d_det (carla-64: 7 x 2, hdl64: 9 x 2)
    from synsimplex.lidar.detectability_curve import column_count, rows_needed

    for i in range(3):
        pairs, ctx = _spec(mutation="min-points-above-guarantee").draw_with_context(i)
        n = int(column_count(ctx.spec, ctx.d_det_m, 1.8))
        assert dict(pairs)["mutation.detector_min_cluster_size"] == str(n * int(rows_needed(n, 10)) + 1)
    assert dict(_spec(mutation="loose-ground-tolerance").draw(0))["mutation.detector_lowest_ground_tol_m"] == "0.4"


def test_an_unknown_mutant_and_bad_boundary_sections_are_refused():
    from synsimplex.experiments.campaign import CampaignError, spec_from_dict

    with pytest.raises(CampaignError, match="unknown mutant 'nosuch'"):
        _spec(mutation="nosuch")
    base = {"scenario": "exp1_in_lane", "episodes": 1, "architectures": ["ss"]}
    for bad, msg in (({"ego_speed_ratio": [1.0, 0.9]}, "min <= max"), ({"lidar_phase_ratio": [0.0, 1.0]}, "below 1"),
                     ({"lateral_overlap_m": [0.0, 0.3]}, "lateral_overlap_m must lie"),
                     ({"reveal_frame_lag_ratio": [0.0, 0.5]}, "needs boundary.reveal_at_detection_distance"),
                     ({"reveal_at_detection_distance": True, "ego_speed_ratio": [0.97, 1.0],
                       "reveal_frame_lag_ratio": [0.0, 1.0]}, "below 1"),
                     ({"reveal_at_detection_distance": True, "ego_speed_ratio": [0.97, 1.0], "lidar_phase_ratio": [0, 0.5],
                       "reveal_frame_lag_ratio": [0.0, 0.5]}, "not both"),
                     ({"noise_patterns": ["near/sideways"]}, "unknown pattern"), ({"noise_patterns": []}, "unknown pattern"),
                     ({"decoy_gap_m": [[3.0, 1.0]]}, "0 <= min <= max"), ({"decoy_gap_m": []}, "at least one interval"),
                     ({"obstacle_classes": [{"name": "ped", "width_m": -1}]}, "width_m"),
                     ({"obstacle_classes": []}, "at least one class")):
        with pytest.raises(CampaignError, match=msg):
            spec_from_dict({**base, "boundary": bad})
    # the reveal placement needs a fixed start distance (exp1_in_lane draws its own from a distribution)
    edge = {"ego_speed_ratio": [0.97, 1.0], "reveal_at_detection_distance": True, "reveal_frame_lag_ratio": [0.0, 0.5]}
    with pytest.raises(CampaignError, match="needs a fixed obstacles.0.distance_m"):
        spec_from_dict({**base, "set": {"preset": "default"}, "boundary": edge}).tasks(1)


def _run(draw: int, mutation: str | None = None, spec_path: Path = SPEC) -> dict:
    from synsimplex.experiments.campaign import load_campaign_spec, run_task

    return run_task(load_campaign_spec(spec_path, mutation=mutation).tasks(draw + 1, resolve=False)[draw])


def test_a_boundary_draw_stops_short_and_the_same_draw_collides_under_the_speed_and_coverage_mutants():
    # draw 4: carla-64 at 20 Hz, replay fault, the car class, decoy 15 m, revealed at d_det = 37.432 m (flat road)
    base = _run(4)
    assert base["param_in_envelope"] and base["param_sensor"] == "carla-64" and base["param_fault"] == "replay"
    assert base["overrides"]["fault.decoy_gap_m"] == "15.0" and base["overrides"]["obstacles.0.width_m"] == "1.8"
    assert base["end_reason"] == "stopped" and not base["collided"]
    assert 0.0 < base["stop_gap_m"] < 3.0  # at the edge: stops within 3 m (2.06 m measured)
    assert base["param_obstacle0_first_frame_distance_m"] <= base["param_obstacle0_reveal_distance_m"]
    for mutation in ("over-speed", "no-depth-coverage"):
        record = _run(4, mutation)
        assert record["end_reason"] == "collision" and record["collided"], (mutation, record["end_reason"])


def test_every_noise_pattern_keeps_the_guarantee_at_d_det_and_the_detector_mutants_miss():
    # the sign-pattern search (experiments/boundary_noise.py) on carla-64: the guarantee's car face
    # (cell-edge h_min, 1.8 m) at exactly d_det gives the guaranteed 7 columns x 2 rows under every
    # pattern, in every column alignment; the two detector mutants then miss it under every pattern
    import numpy as np

    from synsimplex.experiments.boundary import MUTANTS, cell_edge_height, draw_context
    from synsimplex.experiments.boundary_noise import pattern_pixel_counts
    from synsimplex.lidar.noise_patterns import PATTERNS
    from synsimplex.lidar.pipeline import DetectorConfig

    # the flat road model of the flat simulated world (as the boundary specs state it): the edge
    # carries no grade slack, so the guaranteed count is exactly what every pattern gives
    ctx = draw_context("exp1_in_lane", [("preset", "default"), ("lidar.sensor", "carla-64"), ("obstacles.0.distance_m", "100"),
                                        ("safety.adjust_scale", "1.0"), ("safety.adjust_offset_m", "0.0"),
                                        ("safety.road_grade_max", "0.0"), ("safety.road_relative_grade_max", "0.0"),
                                        ("safety.road_pitch_tolerance_deg", "0.0")])
    assert ctx.road is not None and ctx.road.slope_bound_rad == 0.0
    h, d = cell_edge_height(ctx), ctx.d_det_m
    azimuths = np.arange(3) / 3 * ctx.spec.azimuth_resolution_rad
    counts = pattern_pixel_counts(ctx.spec, d, h, 1.8, azimuth_rad=azimuths)
    # the analysis' worst case, n columns x m rows (7 x 2 = 14 on carla-64 at d_det 37.43 m)
    from synsimplex.lidar.detectability_curve import column_count, rows_needed

    n = int(column_count(ctx.spec, d, 1.8))
    guaranteed = n * int(rows_needed(n, 10))
    assert set(counts) == set(PATTERNS) and set(counts.values()) == {guaranteed}
    for name in ("min-points-above-guarantee", "loose-ground-tolerance"):
        changes = {k.removeprefix("mutation.detector_"): v for k, v in MUTANTS[name].safety(ctx, frozenset()).items()}
        config = DetectorConfig(**{k: (int(v) if k == "min_cluster_size" else float(v)) for k, v in changes.items()})
        missed = pattern_pixel_counts(ctx.spec, d, h, 1.8, azimuth_rad=azimuths, config=config)  # some alignment missed
        assert set(missed.values()) == {0}, (name, missed)


def test_the_detector_mutants_collide_where_the_boundary_draw_stops():
    # draw 24: hdl64 at 20 Hz, replay, the car class, noise pattern far/up, decoy 2.502 m (covers nothing);
    # the intact layer stops 3.03 m short (measured; 1.84 m before the zone speed of issue 18).
    # Draw 13 (hdl64 20 Hz, cols/down), the draw this
    # test used before the issue-18 merges, no longer separates them: there both mutant detectors
    # still detect the face in the first frame after the reveal: they stop exactly as the intact
    # layer does (2.293 m, the same gap), so nothing was missed that a safeguard could absorb (draws
    # 0-29: draw 24 is the first where both collide; loose-ground alone collides on draws 4, 11, 20, 23)
    base = _run(24)
    assert base["param_in_envelope"] and base["overrides"]["lidar.noise_pattern"] == "far/up"
    assert base["overrides"]["obstacles.0.width_m"] == "1.8" and base["param_fault"] == "replay"
    # (3.03 m since the braking zone evaluates D_b at the zone speed: the draw runs below its cap)
    assert base["end_reason"] == "stopped" and 0.0 < base["stop_gap_m"] < 4.0
    for mutation in ("min-points-above-guarantee", "loose-ground-tolerance"):
        record = _run(24, mutation)
        # the claim is untouched: same reveal, same speed, only the running detector degraded
        assert record["param_obstacle0_reveal_distance_m"] == base["param_obstacle0_reveal_distance_m"]
        assert record["param_v_max_safe_mps"] == base["param_v_max_safe_mps"]  # the layer's claim too
        assert record["end_reason"] == "collision", (mutation, record["end_reason"])


def test_coverage_with_the_old_1m_tolerance_collides_behind_a_near_decoy():
    # draw 11: carla-64 at 10 Hz, replay, the car class, a decoy 1.055 m behind the missed obstacle
    from synsimplex.experiments.boundary import OLD_COVERAGE_DEPTH_TOLERANCE_M
    from synsimplex.safety.config import SafetyConfig

    mutant = _run(11, "coverage-tolerance-1m")
    assert mutant["param_in_envelope"] and mutant["overrides"]["fault.decoy_gap_m"] == "1.055"
    assert mutant["end_reason"] == "collision"
    base = _run(11)
    # the layer's own coverage rule (issue 18 item 7): the sound "budget" tolerance is the default
    # since the merge, so the intact layer stops on the same draw (3.28 m short, measured); were the
    # default the old tolerance, the base would collide too (asserted both ways)
    old_rule = SafetyConfig().coverage_depth_tolerance_m == OLD_COVERAGE_DEPTH_TOLERANCE_M
    assert not old_rule and SafetyConfig().coverage_depth_tolerance_m == "budget"
    assert (base["end_reason"] == "collision") == old_rule, base["end_reason"]
    # (3.28 m since the braking zone evaluates D_b at the zone speed: the draw runs below its cap)
    assert base["end_reason"] == "stopped" and 0.0 < base["stop_gap_m"] < 4.0


EXACT = SPEC.parent / "boundary_exact_budget.yaml"


def test_a_noisy_draw_is_in_the_envelope_only_when_adjust_absorbs_the_noise():
    from synsimplex.sim.scenarios import ScenarioError, load_scenario

    pairs = dict(_spec().draw(0))
    assert pairs["lidar.noise_pattern"] == "rows-inv/rows" and pairs["lidar.sensor"] == "hdl64"
    # sigma 0.02 m + d_det x 0.02 deg (60.67 m on hdl64: 0.0412 m), rounded up to the mm
    d_det = load_scenario("exp1_in_lane", pairs).safe_speed().terms["d_det_m"]
    assert float(pairs["safety.adjust_offset_m"]) == math.ceil((0.02 + d_det * math.radians(0.02)) * 1000) / 1000
    assert load_scenario("exp1_in_lane", pairs).sample(0).in_envelope
    short = {**pairs, "safety.adjust_offset_m": "0.04"}
    assert not load_scenario("exp1_in_lane", short).sample(0).in_envelope
    assert load_scenario("exp1_in_lane", {**short, "lidar.noise_pattern": None}).sample(0).in_envelope
    with pytest.raises(ScenarioError, match="unknown lidar.noise_pattern 'sideways'"):
        load_scenario("exp1_in_lane", {**pairs, "lidar.noise_pattern": "sideways"})
    with pytest.raises(ScenarioError, match="needs lidar.organized: true"):
        load_scenario("exp1_in_lane", {**pairs, "lidar.organized": "false"})
    with pytest.raises(ScenarioError, match="detector_min_cluster_size"):
        load_scenario("exp1_in_lane", {**pairs, "mutation.detector_min_cluster_size": "0"})


def test_exact_budget_run_stops_above_the_floor_and_over_speed_by_half_a_percent_collides():
    # issue 18's exact-budget configuration: dt 0.01 s, delivery = deadline + control period, no
    # coast, speed ratio 1.0, replay; draws 2 and 7 are carla-64 (10 / 20 Hz), draw 1 hdl64 20 Hz
    from synsimplex.experiments.boundary import tightness

    spec = _spec_at(EXACT)
    pairs = dict(spec.draw(2))
    assert pairs["sim.dt_s"] == "0.01" and pairs["sim.frame_delivery_delay_s"] == "0.03"
    assert pairs["ego.vehicle.coast_decel_mps2"] == "0.0"
    records = [_run(i, None, EXACT) for i in (2, 7)]
    for r in records:
        assert r["param_in_envelope"] and r["end_reason"] == "stopped" and 0.0 < r["stop_gap_m"] < 2.0
        assert r["param_cruise_speed_mps"] / r["param_v_max_safe_envelope_mps"] > 0.9999
    report = tightness(records)["ss"]
    assert report["collisions"] == 0 and [g["draw"] for g in report["stop_gaps_m"]] == sorted(
        (2, 7), key=lambda i: records[(2, 7).index(i)]["stop_gap_m"])
    assert all(g["above_floor_m"] > 0.0 for g in report["stop_gaps_m"])
    over = _run(1, "over-speed-1.005", EXACT)
    assert over["end_reason"] == "collision" and not over["param_in_envelope"]


def test_the_latency_mutants_collide_in_the_exact_budget_run():
    # exact budget, draw 2 (carla-64 10 Hz; the base stops 1.75 m short): each latency mutant at its own cap
    for mutation in ("no-frame-latency", "no-actuator-delay", "no-latency-chain"):
        record = _run(2, mutation, EXACT)
        assert record["end_reason"] == "collision", (mutation, record["end_reason"])


@pytest.mark.slow
def test_frame_age_dropped_at_the_true_cap_is_given_back_by_tracking():
    # exact budget, draw 2 (carla-64 10 Hz): at its own v_max_safe the mutant collides (above); at the
    # true v_max_safe it stops, closer than the intact layer: a measured limit of the closed loop, not a
    # registered mutant (docs/experiments.md "Mutants")
    from synsimplex.experiments.boundary import MUTANTS, Mutant

    true_cap = Mutant("t", "t", MUTANTS["no-frame-latency"].safety)
    MUTANTS["no-frame-latency-true-cap"] = true_cap
    try:
        record = _run(2, "no-frame-latency-true-cap", EXACT)
    finally:
        del MUTANTS["no-frame-latency-true-cap"]
    assert record["end_reason"] == "stopped" and 0.0 < record["stop_gap_m"] < _run(2, None, EXACT)["stop_gap_m"]


def test_tightness_reads_the_envelope_not_the_mutated_layer():
    from synsimplex.experiments.boundary import tightness

    rec = {"architecture": "ss", "collided": True, "end_reason": "collision", "param_cruise_speed_mps": 21.0,
           "param_v_max_safe_envelope_mps": 20.0, "param_v_max_safe_mps": 22.0, "param_obstacle0_height_m": 0.95,
           "param_v_max_h_min_m": 1.14, "param_h_min_envelope_m": 0.971}
    stopped = {"architecture": "ss", "collided": False, "end_reason": "stopped", "stop_gap_m": 1.5,
               "param_cruise_speed_mps": 19.8, "param_v_max_safe_envelope_mps": 20.0}
    t = tightness([rec, stopped])["ss"]
    assert t["collisions"] == 1 and t["min_speed_ratio_collided"] == pytest.approx(1.05)
    assert t["max_height_deficit_collided_m"] == pytest.approx(0.021)  # against 0.971, not the layer's 1.14
    assert t["stop_gap_m"]["n"] == 1 and t["stop_gap_m"]["min"] == 1.5
    assert t["speed_ratio_range"] == [0.99, 1.05]
