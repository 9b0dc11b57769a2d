"""Boundary falsification (issue 10.6; experiments/boundary.py): every draw in its own envelope
and at its edge — worst-case first detection at the guarantee's d_det and the worst frame phase —
and mutants that run the same draws with one safeguard removed or one bound exceeded."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

SPEC = Path(__file__).resolve().parents[2] / "examples" / "campaigns" / "boundary_ss.yaml"


def _spec(**kw):
    from synsimplex.experiments.campaign import load_campaign_spec

    return load_campaign_spec(SPEC, **kw)


def _oracle_d_det(spec, h_m, terms) -> float:
    """d_det from the detectability analysis directly (the oracle of the reveal distance)."""
    from synsimplex.lidar.detectability import detection_range
    from synsimplex.lidar.pipeline import DetectorConfig

    # the detector the terms state (min_points 0, VOD's any cluster, is a 1-pixel cluster)
    detector = DetectorConfig(ground_angle_deg=terms["ground_angle_deg"], ground_method=terms["ground_method"],
                              beta_deg=terms["beta_deg"], min_cluster_size=max(1, terms["min_points"]))
    return detection_range(spec, h_m, config=detector, gap_m=terms["gap_m"], width_m=terms["width_m"])[1]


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
    for i in range(3):
        pairs = dict(_spec(mutation="min-points-above-guarantee").draw(i))
        expected = {"carla-64": "15", "hdl64": "19"}[pairs["lidar.sensor"]]
        assert pairs["mutation.detector_min_cluster_size"] == expected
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
                       "reveal_frame_lag_ratio": [0.0, 0.5]}, "not both")):
        with pytest.raises(CampaignError, match=msg):
            spec_from_dict({**base, "boundary": bad})
    # the reveal placement needs a fixed start distance (exp1_in_lane draws its own from a distribution)
    edge = {"ego_speed_ratio": [0.97, 1.0], "reveal_at_detection_distance": True, "reveal_frame_lag_ratio": [0.0, 0.5]}
    with pytest.raises(CampaignError, match="needs a fixed obstacles.0.distance_m"):
        spec_from_dict({**base, "set": {"preset": "default"}, "boundary": edge}).tasks(1)


@pytest.mark.slow
def test_a_boundary_draw_stops_short_and_the_same_draw_collides_under_three_mutants():
    # draw 4: carla-64 at 20 Hz, replay fault, 0.983 v_max_safe, revealed at d_det = 37.73 m
    from synsimplex.experiments.campaign import run_task

    def run(mutation):
        task = _spec(mutation=mutation).tasks(5)[4]
        return run_task(task)

    base = run(None)
    assert base["param_in_envelope"] and base["param_sensor"] == "carla-64" and base["param_fault"] == "replay"
    assert base["end_reason"] == "stopped" and not base["collided"]
    assert 0.0 < base["stop_gap_m"] < 3.0  # at the edge: stops within 3 m (1.45 m measured)
    assert base["param_obstacle0_first_frame_distance_m"] <= base["param_obstacle0_reveal_distance_m"]
    for mutation in ("under-height", "over-speed", "no-actuator-delay"):
        record = run(mutation)
        assert record["end_reason"] == "collision" and record["collided"], (mutation, record["end_reason"])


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
