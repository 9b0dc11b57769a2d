"""The envelope label of a run is judged by the speed actually driven (issue 18.6): a cruise-speed
parameter above v_max_safe that the safety layer's speed cap holds down is inside the envelope
(and the run records the largest speed driven); the same scene without a safety layer is not."""

from __future__ import annotations

from synsimplex.sim.runner import run_episode
from synsimplex.sim.scenarios import load_scenario

# no coasting deceleration: the cap must hold without the simulator's help
OVER = {"preset": "default", "ego.cruise_speed_mps": "30", "ego.initial_speed_mps": "15",
        "ego.vehicle.coast_decel_mps2": "0", "sim.end_when_passed": "true"}


def test_in_envelope_is_labelled_from_the_maximum_speed_driven():
    sc = load_scenario("exp1_in_lane", OVER)
    capped = run_episode(sc, "ps", 0, trace=True)
    v_max = capped.params["v_max_safe_mps"]
    assert not capped.params["in_envelope_by_parameters"]  # cruise 30 m/s > v_max_safe
    assert max(capped.trace["speed"]) <= capped.max_speed_mps <= v_max + 1e-9
    assert capped.max_speed_mps > v_max - 0.5  # it did drive up to the cap
    assert capped.params["in_envelope"] and capped.to_record()["param_in_envelope"]
    assert capped.to_record()["max_speed_mps"] == round(capped.max_speed_mps, 6)
    assert not capped.collided
    uncapped = run_episode(sc, "ml", 0, trace=False)
    assert uncapped.max_speed_mps > v_max and not uncapped.params["in_envelope"]


def test_an_initial_speed_above_v_max_safe_is_out_of_the_envelope():
    sc = load_scenario("exp1_in_lane", {**OVER, "ego.initial_speed_mps": "21", "ego.cruise_speed_mps": "15"})
    r = run_episode(sc, "ps", 0, trace=False)
    assert r.max_speed_mps >= 21.0 > r.params["v_max_safe_mps"] and not r.params["in_envelope"]


def test_an_obstacle_revealed_nearer_than_d_det_is_outside_the_envelope():
    """The guarantee detects an obstacle of height ≥ h_min within d_det; one hidden until it is
    nearer (``obstacles.0.reveal_distance_m`` < d_det) is not a counterexample (found after the
    issue-18 merges: boundary draws revealed at the graded 32.10 m while the layer's flat d_det was
    37.43 m were labelled in envelope). Revealed at d_det it is inside."""
    from synsimplex.sim.scenarios import load_scenario

    base = {"preset": "default", "lidar.sensor": "carla-64", "ego.cruise_speed_mps": "10.0",
            "ego.initial_speed_mps": "10.0", "obstacles.0.height_m": "1.5", "obstacles.0.lateral_offset_m": "0"}
    sc = load_scenario("exp1_in_lane", base)
    d_det = sc.sample(0).v_max_terms["d_det_m"]
    at = load_scenario("exp1_in_lane", {**base, "obstacles.0.reveal_distance_m": str(d_det + 1e-3)}).sample(0)
    late = load_scenario("exp1_in_lane", {**base, "obstacles.0.reveal_distance_m": str(d_det - 0.5)}).sample(0)
    assert at.in_envelope and not late.in_envelope
