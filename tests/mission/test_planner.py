"""Reference planner + controller in closed loop: lane keeping, following, lane changes, S2M replans."""

from __future__ import annotations

import math

import numpy as np
import pytest

from synsimplex.mission.planner import (
    LaneLines,
    Planner,
    PlannerConfig,
    first_overlap,
    idm_acceleration,
    obstacle_polygon,
)
from synsimplex.mission.stack import ReferenceStack, stack_config_for_vehicle
from synsimplex.mission.types import Guardrails, Plan
from synsimplex.safety.envelope import verify_plan
from synsimplex.sim.world import ObstacleSpec, World, WorldConfig


def closed_loop(world, stack, seconds, *, on_step=None):
    for _ in range(int(round(seconds / world.config.dt_s))):
        obs = world.observe()
        p = stack.step(obs)
        if on_step is not None:
            on_step(obs, p)
        world.apply(p.control)
        info = world.step()
        if info.collided_ids:
            break
    return world


def stack_for(world, cruise, **sections):
    cfg = {"planner": {"cruise_speed_mps": cruise}, "perception": {"position_noise_std_m": 0.0}}
    for k, v in sections.items():
        cfg.setdefault(k, {}).update(v)
    return ReferenceStack(stack_config_for_vehicle(world.config.vehicle, cfg), seed=0)


def test_keeps_its_lane_and_reaches_cruise_speed():
    w = World(WorldConfig(route_length_m=400), (), ego_lane=1, initial_speed_mps=10.0)
    ys = []
    closed_loop(w, stack_for(w, 15.0), 15.0, on_step=lambda o, p: ys.append(o.ego.y_m))
    e = w.ego_state()
    assert e.speed_mps == pytest.approx(15.0, abs=0.05)
    assert max(abs(y + 3.5) for y in ys) < 0.01
    assert abs(e.heading_rad) < 1e-3


def test_follows_a_parked_obstacle_to_a_stop_when_it_cannot_change_lane():
    car = ObstacleSpec.of_kind("car", 90.0, 0.0)
    w = World(WorldConfig(n_lanes=1), (car,), ego_lane=0, initial_speed_mps=15.0)
    st = stack_for(w, 15.0)
    closed_loop(w, st, 25.0)
    e = w.ego_state()
    assert w.n_collisions == 0
    assert e.speed_mps < 0.1
    gap = (car.x_m - car.length_m / 2) - (e.x_m + e.front_overhang_m)
    assert 0.5 < gap < 6.0  # stops behind it, about the IDM minimum gap (3 m)


def test_changes_to_a_free_lane_around_a_blocked_one():
    car = ObstacleSpec.of_kind("car", 75.0, -3.5)  # ego lane 1, within the 80 m perception range
    w = World(WorldConfig(), (car,), ego_lane=1, initial_speed_mps=15.0)
    lanes = []
    closed_loop(w, stack_for(w, 15.0), 12.0, on_step=lambda o, p: lanes.append(p.plan.target_lane))
    e = w.ego_state()
    assert w.n_collisions == 0
    assert e.x_m > car.x_m + 10 and e.lane_index in (0, 2)
    assert e.speed_mps > 13.0  # went around, did not stop
    assert lanes[0] in (0, 2)  # decided at once


def test_does_not_change_into_a_lane_with_an_object_beside_and_prefers_the_free_one():
    blocker = ObstacleSpec.of_kind("car", 80.0, -3.5, object_id=1)  # ego lane
    left = ObstacleSpec.of_kind("truck", 10.0, 0.0, object_id=2)  # beside the ego in lane 0
    w = World(WorldConfig(), (blocker, left), ego_lane=1, initial_speed_mps=15.0)
    st = stack_for(w, 15.0)
    p = st.step(w.observe())
    assert p.plan.target_lane == 2


def test_lane_change_path_is_smooth_and_ends_on_the_target_centre():
    w = World(WorldConfig(), (ObstacleSpec.of_kind("car", 70.0, -3.5),), ego_lane=1, initial_speed_mps=15.0)
    p = stack_for(w, 15.0).step(w.observe())
    path = np.asarray(p.plan.path)
    assert tuple(path[0]) == (0.0, 0.0)
    assert np.all(np.diff(path[:, 0]) > 0)
    target_y = 3.5 if p.plan.target_lane == 0 else -3.5
    assert path[-1, 1] == pytest.approx(target_y, abs=1e-6)
    assert path[:, 0].max() >= 15.0 * PlannerConfig().horizon_s - PlannerConfig().path_step_m


def test_idm():
    cfg = PlannerConfig()
    assert idm_acceleration(cfg, 15.0, 15.0, math.inf) == pytest.approx(0.0)
    assert idm_acceleration(cfg, 0.0, 15.0, math.inf) == pytest.approx(cfg.idm_max_accel_mps2)
    assert idm_acceleration(cfg, 15.0, 15.0, 20.0) < -cfg.idm_comfort_decel_mps2
    assert idm_acceleration(cfg, 15.0, 15.0, 0.0) == -cfg.max_decel_mps2
    assert idm_acceleration(cfg, 20.0, 15.0, math.inf) < 0.0  # above v0: slows down


def _ego_obs(world):
    obs = world.observe()
    return obs, obs.ego


def test_replan_under_a_keep_out_in_the_ego_lane_gives_a_verified_lane_change():
    # the ML layer does not see the car; the safety layer's keep-out polygon tells the planner
    car = ObstacleSpec.of_kind("car", 60.0, -3.5)
    w = World(WorldConfig(), (car,), ego_lane=1, initial_speed_mps=18.0)
    obs, ego = _ego_obs(w)
    keep_out = w.to_ego_frame(car.corners())
    g = Guardrails(keep_out=(tuple(map(tuple, keep_out)),), speed_cap_mps=18.3)
    planner = Planner(PlannerConfig(cruise_speed_mps=21.0))
    res = planner.replan(ego, [], obs.lanes, g)
    assert res is not None and res.plan.target_lane in (0, 2)
    assert res.plan.target_speed_mps <= 18.3
    assert planner.target_lane == res.plan.target_lane  # committed
    check = verify_plan(res.plan, ego, [keep_out], 18.3, 7.0, 0.51, lookahead_m=2.0 * 18.0)
    assert check.ok, check.reason
    # the nominal keep-lane plan fails the same check
    keep = Plan(target_speed_mps=18.0, target_lane=1, path=((0.0, 0.0), (100.0, 0.0)))
    assert not verify_plan(keep, ego, [keep_out], 18.3, 7.0, 0.51, lookahead_m=36.0).ok


def test_replan_returns_none_when_every_lane_is_blocked_too_close():
    cars = [ObstacleSpec.of_kind("truck", 22.0, -3.5 * k, object_id=k + 1) for k in range(3)]
    w = World(WorldConfig(), cars, ego_lane=1, initial_speed_mps=18.0)
    obs, ego = _ego_obs(w)
    g = Guardrails(keep_out=tuple(tuple(map(tuple, w.to_ego_frame(c.corners()))) for c in cars))
    assert Planner(PlannerConfig(cruise_speed_mps=18.0)).replan(ego, [], obs.lanes, g) is None


def test_replan_stops_short_when_every_lane_is_blocked_far_ahead():
    cars = [ObstacleSpec.of_kind("truck", 70.0, -3.5 * k, object_id=k + 1) for k in range(3)]
    w = World(WorldConfig(), cars, ego_lane=1, initial_speed_mps=10.0)
    obs, ego = _ego_obs(w)
    g = Guardrails(keep_out=tuple(tuple(map(tuple, w.to_ego_frame(c.corners()))) for c in cars))
    res = Planner(PlannerConfig(cruise_speed_mps=10.0)).replan(ego, [], obs.lanes, g)
    assert res is not None and res.accel_mps2 < 0 and res.plan.target_speed_mps < 10.0
    path = np.asarray(res.plan.path)
    assert path[:, 0].max() < 70.0 - 4.0 - 2.4  # ends before the trucks' rear faces


def test_speed_cap_bounds_the_plan():
    w = World(WorldConfig(), (), ego_lane=1, initial_speed_mps=20.0)
    obs, ego = _ego_obs(w)
    res = Planner(PlannerConfig(cruise_speed_mps=25.0)).replan(ego, [], obs.lanes, Guardrails(speed_cap_mps=12.0))
    assert res.plan.target_speed_mps <= 12.0


def test_lane_lines_fit_the_boundaries():
    w = World(WorldConfig(lane_width_m=3.2), (), ego_lane=2, initial_speed_mps=0.0)
    lines = LaneLines.from_estimate(w.observe().lanes)
    assert lines.n_lanes == 3 and lines.ego_lane == 2
    assert lines.center(2) == pytest.approx((0.0, 0.0), abs=1e-9)
    assert lines.center(0)[0] == pytest.approx(6.4) and lines.width(1) == pytest.approx(3.2)


def test_first_overlap_and_enclosing_polygon():
    path = np.stack([np.arange(0, 40.0, 2.0), np.zeros(20)], axis=1)
    heads = np.zeros(20)
    box = np.array([[20.0, -1.0], [24.0, -1.0], [24.0, 1.0], [20.0, 1.0]])
    k = first_overlap(path, heads, box, front_m=2.4, rear_m=2.4, half_width_m=1.0)
    assert path[k, 0] + 2.4 >= 20.0 and path[k - 1, 0] + 2.4 < 20.0
    side = box + np.array([0.0, 2.5])  # 0.5 m lateral gap
    assert first_overlap(path, heads, side, front_m=2.4, rear_m=2.4, half_width_m=1.0) == -1
    assert first_overlap(path, heads, side, front_m=2.4, rear_m=2.4, half_width_m=1.6) >= 0
    circle = np.stack([10 + 3 * np.cos(np.linspace(0, 6.2, 60)), 3 * np.sin(np.linspace(0, 6.2, 60))], 1)
    poly = obstacle_polygon(circle)
    assert len(poly) <= 8
    from shapely.geometry import Polygon

    assert Polygon(poly).buffer(1e-9).contains(Polygon(circle))


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.tuples(st.floats(-15, 15), st.floats(-15, 15)), min_size=1, max_size=8),
    st.floats(-math.pi, math.pi),
    st.floats(-10, 10),
    st.floats(-10, 10),
    st.floats(0.5, 3.0),
)
def test_first_overlap_agrees_with_shapely(points, heading, px, py, hw):
    from shapely.geometry import MultiPoint, Polygon

    hull = MultiPoint(points).convex_hull
    poly = np.asarray(hull.exterior.coords)[:-1] if hull.geom_type == "Polygon" else np.asarray(hull.coords)
    path = np.array([[px, py], [px + 3 * math.cos(heading), py + 3 * math.sin(heading)]])
    heads = np.array([heading, heading])
    k = first_overlap(path, heads, poly, front_m=2.4, rear_m=2.4, half_width_m=hw)
    c, s = math.cos(heading), math.sin(heading)
    corners = ((2.4, hw), (-2.4, hw), (-2.4, -hw), (2.4, -hw))
    rects = [Polygon([(x + c * a - s * b, y + s * a + c * b) for a, b in corners]) for x, y in path]
    deep = [r.buffer(-1e-6).intersects(hull) for r in rects]  # a genuine overlap, not a touch
    if k == -1:
        assert not any(deep)
    else:
        assert rects[k].distance(hull) < 1e-6 and not any(deep[:k])


def _reference_hermite_path(length, step, c, m, l_lc):
    """The path law as first written (u powers recomputed per term): the cache must match it bit for
    bit. The cube and the arctan are libm's (``math``), element by element: numpy's own loops for
    them differ in the last bits on an AVX-512 CPU (docs/simulator.md "Determinism across CPUs")."""
    x = np.arange(0.0, length + 1e-9, step)
    u = np.clip(x / l_lc, 0.0, 1.0)
    u3 = np.array([math.pow(v, 3.0) for v in u.tolist()], dtype=np.float64)
    h00 = 2 * u3 - 3 * u**2 + 1
    h10 = u3 - 2 * u**2 + u
    e = h00 * (-c) + h10 * l_lc * (-m)
    de = ((6 * u**2 - 6 * u) * (-c) / l_lc + (3 * u**2 - 4 * u + 1) * (-m)) * (x < l_lc)
    return (np.stack([x, c + m * x + e], axis=1),
            np.array([math.atan(v) for v in (m + de).tolist()], dtype=np.float64))


@pytest.mark.parametrize("length, c, m, l_lc", [
    (40.0, 0.0, 0.0, 12.0), (40.0, -0.0, -0.0, 12.0), (57.944, 3.5, 0.0, 57.944), (61.2, -3.37, 0.013, 23.1),
    (40.0, 0.12, -0.002, 12.0), (81.0, 1.7, 0.04, 80.9),
])
def test_cached_path_is_the_path_law_bit_for_bit_and_read_only(length, c, m, l_lc):
    from synsimplex.mission.planner import _hermite_path

    ref_xy, ref_heads = _reference_hermite_path(length, 2.0, c, m, l_lc)
    for _ in range(2):  # a miss, then a hit
        got = _hermite_path(length, 2.0, c, m, l_lc, math.copysign(1.0, c), math.copysign(1.0, m))
        assert got.xy.tobytes() == ref_xy.tobytes() and got.headings.tobytes() == ref_heads.tobytes()
        assert got.polyline == tuple((float(px), float(py)) for px, py in ref_xy)
        assert got.length_m == float(np.hypot(*(ref_xy[-1] - ref_xy[0])))
        assert not got.xy.flags.writeable and not got.headings.flags.writeable


def test_plan_on_a_clear_road_reused_only_for_the_same_inputs():
    world = World(WorldConfig(n_lanes=3, route_length_m=400.0), (), ego_lane=1, initial_speed_mps=12.0)
    stack = stack_for(world, 15.0)
    planner = stack.planner
    hits = 0
    for k in range(120):
        obs = world.observe()
        cap = 13.0 if 40 <= k < 60 else math.inf
        if k == 80:
            planner.target_lane = 0  # a committed lane change: the key must see the target lane
        before = planner.target_lane
        fresh = Planner(planner.config)
        fresh.target_lane = before
        want = fresh.plan(obs.ego, [], obs.lanes, cap)
        hits += planner._last_free_plan is not None and planner._last_free_plan[2][0] == before
        got = planner.plan(obs.ego, [], obs.lanes, cap)
        assert (got.plan, got.accel_mps2, got.reason, planner.target_lane) == (want.plan, want.accel_mps2, want.reason,
                                                                                fresh.target_lane)
        world.apply(stack.controller.control(obs.ego, got.plan))
        world.step()
    assert planner.target_lane == 0 and hits > 20, hits


def test_lane_fit_is_the_mean_and_sum_formula_bit_for_bit():
    from synsimplex.mission.types import LaneEstimate

    rng = np.random.default_rng(7)
    for _ in range(300):
        n, nb, scale = int(rng.integers(2, 40)), int(rng.integers(2, 6)), 10.0 ** rng.uniform(-2, 3)
        bounds = tuple(tuple(map(tuple, (rng.normal(size=(n, 2)) * scale + rng.normal(size=2) * 100).tolist()))
                       for _ in range(nb))
        got = LaneLines._fit(LaneEstimate(boundaries=bounds, ego_lane=0))
        for j, poly in enumerate(bounds):
            p = np.asarray(poly)
            x, y = p[:, 0], p[:, 1]
            xm, ym = x.mean(), y.mean()
            sxx = float(((x - xm) ** 2).sum())
            b = float(((x - xm) * (y - ym)).sum()) / sxx if sxx > 1e-12 else 0.0
            assert got.b[j].tobytes() == np.float64(b).tobytes() and got.a[j].tobytes() == (ym - np.float64(b) * xm).tobytes()
