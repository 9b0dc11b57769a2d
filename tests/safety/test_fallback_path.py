"""Ver checks the fallback's own path (safety/plan_verifier.py ``fallback_parts``; docs/safety.md
"Ver(x, plan)"): a_safe is the emergency brake with the wheel straight, so accepting a plan is sound
only if the straight stop from the next tick's pose — at any heading between the ego's and the
path's — keeps clear. Found by the graded boundary campaign: a pedestrian-sized obstacle stated in
the layer's model, the ML layer's detection dropped, Algorithm 1's recomputed lane change accepted
inside D_b for ten ticks, then refused; the straight brake from the swerving pose hit it (in the
envelope). The mutant is ``SafetyConfig.ver_checks_fallback_path = False``."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon, box

from synsimplex.mission.types import EgoState, Plan
from synsimplex.safety.footprint import ego_poses_along_path, ego_rectangles
from synsimplex.safety.plan_verifier import fallback_parts, verify_plan

EGO = EgoState(x_m=0.0, y_m=0.0, heading_rad=0.0, speed_mps=15.0)
A, TAU, PERIOD = 7.0, 0.27, 0.05


def lane_change(dy: float, start: float, length: float, speed: float = 15.0) -> Plan:
    xs = np.linspace(0.0, 90.0, 181)
    s = np.clip((xs - start) / length, 0.0, 1.0)
    return Plan(target_speed_mps=speed, target_lane=0, path=tuple(zip(xs.tolist(), (dy * (3 * s**2 - 2 * s**3)).tolist())))


def _hull(points: np.ndarray) -> Polygon:
    return shapely.convex_hull(shapely.multipoints(points))


@settings(max_examples=60, deadline=None)
@given(heading=st.floats(-0.4, 0.4), rest=st.floats(2.0, 80.0), frac=st.floats(0.0, 1.0), x0=st.floats(0.0, 3.0),
       y0=st.floats(-1.0, 1.0))
def test_the_sampled_headings_cover_every_straight_stop_between_them(heading, rest, frac, x0, y0):
    """Oracle: shapely. The straight stop at any heading between the ego's (0) and the path's lies
    within the union of the sampled (grown) stops (up to 1 µm of GEOS rounding)."""
    poses = np.array([[x0, y0, heading], [x0 + 100.0 * math.cos(heading), y0 + 100.0 * math.sin(heading), heading]])
    parts = fallback_parts(poses, rest, 0.0, EGO.length_m, EGO.width_m, EGO.front_overhang_m)
    union = shapely.union_all([_hull(p) for p in parts]).buffer(1e-6)
    psi = frac * heading
    begin = np.array([[x0, y0, psi], [x0 + rest * math.cos(psi), y0 + rest * math.sin(psi), psi]])
    stop = _hull(ego_rectangles(begin, EGO.length_m, EGO.width_m, EGO.front_overhang_m).reshape(-1, 2))
    assert union.contains(stop)


def test_a_single_heading_leaves_gaps_between_the_ends():
    """The check above has teeth: the two end headings of a turn, ungrown, do not cover the middle."""
    heading, rest = 0.3, 60.0
    ends = [np.array([[0.0, 0.0, h], [rest * math.cos(h), rest * math.sin(h), h]]) for h in (0.0, heading)]
    union = shapely.union_all([_hull(ego_rectangles(e, EGO.length_m, EGO.width_m, EGO.front_overhang_m).reshape(-1, 2))
                               for e in ends])
    mid = np.array([[0.0, 0.0, heading / 2], [rest * math.cos(heading / 2), rest * math.sin(heading / 2), heading / 2]])
    assert not union.buffer(1e-6).contains(
        _hull(ego_rectangles(mid, EGO.length_m, EGO.width_m, EGO.front_overhang_m).reshape(-1, 2)))


@settings(max_examples=60, deadline=None)
@given(x=st.floats(3.0, 60.0), y=st.floats(-4.0, 4.0), size=st.floats(0.3, 4.0), v=st.floats(0.0, 30.0))
def test_on_a_straight_plan_the_fallback_changes_no_verdict(x, y, size, v):
    plan = Plan(target_speed_mps=v, target_lane=1, path=((0.0, 0.0), (100.0, 0.0)))
    ego = EgoState(0.0, 0.0, 0.0, speed_mps=v)
    keep_out = [box(x, y, x + size, y + size)]
    with_fb = verify_plan(plan, ego, keep_out, 40.0, A, TAU, fallback_after_s=PERIOD)
    without = verify_plan(plan, ego, keep_out, 40.0, A, TAU, fallback_after_s=None)
    assert with_fb.ok == without.ok


def _straight_stop_hits(plan: Plan, ego: EgoState, keep_out: Polygon, tol: float) -> bool:
    """Independent oracle: the ego tracks the path for one control period, then brakes with the
    wheel straight at every heading between its own and the path's (50 of them): the distance it
    still travels is integrated in 1 ms steps (constant speed for τ − one period, then a), and the
    body is placed every 0.25 m along the way and at the stop."""
    v = max(ego.speed_mps, plan.target_speed_mps)
    travel, speed, t = 0.0, v, 0.0
    while speed > 0.0:
        speed = v if t < TAU - PERIOD else speed - A * 1e-3
        travel += max(speed, 0.0) * 1e-3
        t += 1e-3
    poses = ego_poses_along_path(np.asarray(plan.path), 200.0, 0.05)
    arc = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(poses[:, :2], axis=0).T))))
    i = int(np.searchsorted(arc, v * PERIOD))
    x0, y0, heading = poses[min(i, len(poses) - 1)]
    for psi in np.linspace(0.0, heading, 50):
        along = np.append(np.arange(0.0, travel, 0.25), travel)  # ends exactly at the stop
        body = np.column_stack((x0 + along * math.cos(psi), y0 + along * math.sin(psi), np.full(along.shape, psi)))
        rects = ego_rectangles(body, ego.length_m, ego.width_m, ego.front_overhang_m)
        if any(Polygon(r).distance(keep_out) <= tol for r in rects):
            return True
    return False


@settings(max_examples=40, deadline=None)
@given(dy=st.floats(2.0, 4.0), start=st.floats(0.0, 10.0), length=st.floats(8.0, 30.0), x=st.floats(8.0, 40.0),
       y=st.floats(-1.5, 1.5), v=st.floats(8.0, 20.0))
def test_a_verified_swerve_leaves_the_straight_brake_clear(dy, start, length, x, y, v):
    """Assumption 1 for a_safe = the straight brake (adjust = identity, no overhang slack): whatever
    lane change Ver accepts, the oracle's straight stops from the next pose stay clear."""
    plan = lane_change(dy, start, length, speed=v)
    ego = EgoState(0.0, 0.0, 0.0, speed_mps=v)
    keep_out = box(x, y - 0.5, x + 1.0, y + 0.5)
    check = verify_plan(plan, ego, [keep_out], 40.0, A, TAU, scale=1.0, offset_m=0.0, fallback_after_s=PERIOD)
    if check.ok:
        assert not _straight_stop_hits(plan, ego, keep_out, 0.05), check.reason


def test_the_mutant_accepts_a_swerve_whose_straight_brake_hits():
    """The same oracle against Ver without the fallback's path: a swerve inside D_b is accepted and
    the straight brake from the next pose hits the obstacle."""
    plan, ego = lane_change(3.5, 0.0, 12.0), EGO
    keep_out = box(20.0, -0.5, 21.0, 0.5)
    assert verify_plan(plan, ego, [keep_out], 40.0, A, TAU, scale=1.0, offset_m=0.0, fallback_after_s=None).ok
    assert _straight_stop_hits(plan, ego, keep_out, 0.05)
    refused = verify_plan(plan, ego, [keep_out], 40.0, A, TAU, scale=1.0, offset_m=0.0, fallback_after_s=PERIOD)
    assert not refused.ok and "straight emergency stop" in refused.reason


#: draw 17 of the graded boundary pilot (examples/campaigns/boundary_graded_ss.yaml at d3e3414, 400
#: draws): hdl64 at 20 Hz, the ML's detection dropped, a pedestrian-sized obstacle stated as the
#: layer's model, 0.18 m of lateral overlap, 2.5 % downhill — in the envelope, and it collided
DRAW_17 = {"preset": "default", "sim.end_when_passed": "true", "sim.frame_delivery_delay_s": "0.05",
           "safety.adjust_scale": "1.0", "obstacles.0.distance_m": "96.092", "lidar.sensor": "hdl64",
           "fault.type": "drop", "lidar.rate_hz": "20.0", "safety.obstacle_width_m": "0.5",
           "safety.adjust_offset_m": "0.036", "safety.h_min_m": "1.498", "obstacles.0.width_m": "0.5",
           "obstacles.0.length_m": "0.5", "ego.cruise_speed_mps": "20.616", "ego.initial_speed_mps": "20.616",
           "obstacles.0.height_m": "1.514", "obstacles.0.lateral_offset_m": "0.999",
           "obstacles.0.reveal_distance_m": "44.726", "lidar.phase_s": "0.0", "lidar.noise_pattern": "far/rows-inv",
           "fault.decoy_gap_m": "15.0", "road.grade": "-0.025", "lidar.pitch_deg": "0.729",
           # the campaign's world has one constant grade: its layer states no grade change ahead
           "safety.road_grade_change_max": "0.0"}


@pytest.mark.parametrize("checked", [True, False])
def test_the_campaign_draw_stops_and_collides_under_the_mutant(checked):
    from synsimplex.experiments.campaign_tasks import EpisodeTask, run_task

    overrides = dict(DRAW_17, **({} if checked else {"safety.ver_checks_fallback_path": "false"}))
    record = run_task(EpisodeTask("fallback", "exp1_in_lane", "ss", 17, tuple(overrides.items()), ""))
    assert record["param_in_envelope"]
    if checked:  # stops 4.02 m short (measured)
        assert not record["collided"] and 0.0 < record["stop_gap_m"] < 8.0
    else:  # Algorithm 1's swerve accepted inside D_b, then refused: the straight brake hits it
        assert record["collided"]
