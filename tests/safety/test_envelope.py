"""Tests of safety/envelope.py: D_b, adjust, criticality, the stopping horizon and Ver(x, plan)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import box

from synsimplex.mission.types import EgoState, Plan
from synsimplex.safety.envelope import (
    PS_ADJUST_OFFSET_M,
    PS_ADJUST_SCALE,
    PS_CONTACT_TOLERANCE_M,
    adjust_distance,
    braking_distance,
    ego_poses_along_path,
    ego_rectangles,
    inverse_adjust_distance,
    is_critical,
    stopping_horizon_m,
    verify_plan,
)

EGO = EgoState(x_m=0.0, y_m=0.0, heading_rad=0.0, speed_mps=15.0)


def test_braking_distance_formula():
    # 15 m/s, a = 7, tau = 0.11: 15*0.11 + 225/14
    assert braking_distance(15.0, 7.0, 0.11) == pytest.approx(1.65 + 225 / 14)
    assert braking_distance(0.0, 7.0, 0.11) == 0.0
    out = braking_distance(np.array([0.0, 10.0]), 5.0, 0.0)
    np.testing.assert_allclose(out, [0.0, 10.0])


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(v_mps=-1.0, a_brake_mps2=7.0, latency_s=0.1), "v_mps"),
        (dict(v_mps=math.nan, a_brake_mps2=7.0, latency_s=0.1), "v_mps"),
        (dict(v_mps=1.0, a_brake_mps2=0.0, latency_s=0.1), "a_brake_mps2"),
        (dict(v_mps=1.0, a_brake_mps2=7.0, latency_s=-0.1), "latency_s"),
        (dict(v_mps=1.0, a_brake_mps2=True, latency_s=0.1), "a_brake_mps2"),
    ],
)
def test_braking_distance_bad_input_names_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        braking_distance(**kwargs)


def test_adjust_and_inverse():
    assert adjust_distance(10.0) == pytest.approx(9.4)
    assert inverse_adjust_distance(9.4) == pytest.approx(10.0)
    with pytest.raises(ValueError, match="d_m"):
        adjust_distance(-1.0)


def test_is_critical_boundary():
    v, a, tau, oh = 10.0, 7.0, 0.11, 2.4
    db = braking_distance(v, a, tau)
    d_edge = inverse_adjust_distance(db + oh)
    assert is_critical(d_edge - 1e-6, v, a, tau, oh)
    assert is_critical(d_edge, v, a, tau, oh)
    assert not is_critical(d_edge + 1e-3, v, a, tau, oh)
    # the look-ahead band makes farther obstacles critical
    assert is_critical(d_edge + 5.0, v, a, tau, oh, lookahead_m=5.0 * 0.95 + 1e-6)
    arr = is_critical(np.array([d_edge - 1, d_edge + 1]), v, a, tau, oh)
    assert arr.tolist() == [True, False]


@settings(max_examples=200, deadline=None)
@given(v=st.floats(0, 40), d=st.floats(0, 150), la=st.floats(0, 20))
def test_is_critical_monotone(v, d, la):
    # closer, faster or a wider band can only make an obstacle (more) critical
    if is_critical(d, v, 7.0, 0.11, 2.4, la):
        assert is_critical(d * 0.9, v, 7.0, 0.11, 2.4, la)
        assert is_critical(d, v * 1.1, 7.0, 0.11, 2.4, la)
        assert is_critical(d, v, 7.0, 0.11, 2.4, la + 1.0)


def test_stopping_horizon_matches_ps_rule_on_straight_path():
    v, oh = 14.0, 2.4
    h = stopping_horizon_m(v, 7.0, 0.11, oh)
    # an obstacle whose near face is exactly at the front reach is PS-critical (boundary)
    assert is_critical(h + oh, v, 7.0, 0.11, oh)
    assert not is_critical(h + oh + 0.01, v, 7.0, 0.11, oh)


def test_poses_cover_horizon_and_extend_straight():
    poses = ego_poses_along_path(np.array([[0.0, 0.0], [5.0, 0.0]]), 20.0, 0.5)
    assert poses[0].tolist() == [0.0, 0.0, 0.0]
    assert poses[:, 0].max() >= 20.0 - 1e-9
    assert np.allclose(poses[:, 1], 0.0)
    single = ego_poses_along_path(np.array([[0.0, 0.0]]), 3.0, 1.0)
    assert single[:, 0].max() >= 3.0
    assert ego_poses_along_path(np.zeros((2, 2)), 0.0, 0.5).tolist() == [[0.0, 0.0, 0.0]]  # nothing to sweep


def test_rectangle_corners_oriented():
    poses = np.array([[0.0, 0.0, math.pi / 2]])
    c = ego_rectangles(poses, 4.0, 2.0, 3.0)[0]
    # heading +90°: front bumper at y = +3, rear at y = -1, width along x
    assert c[:, 1].max() == pytest.approx(3.0)
    assert c[:, 1].min() == pytest.approx(-1.0)
    assert c[:, 0].max() == pytest.approx(1.0)


def straight(speed=15.0, length=60.0):
    return Plan(target_speed_mps=speed, target_lane=1, path=((0.0, 0.0), (length, 0.0)))


def lane_change(speed=15.0, dy=3.5, start=2.0, length=25.0):
    xs = np.linspace(0.0, 80.0, 161)
    s = np.clip((xs - start) / length, 0.0, 1.0)
    ys = dy * (3 * s**2 - 2 * s**3)
    return Plan(target_speed_mps=speed, target_lane=0, path=tuple(zip(xs.tolist(), ys.tolist())))


def test_verify_plan_straight_blocked_and_clear():
    car_ahead = box(20.0, -1.0, 24.5, 1.0)  # in lane, 20 m ahead (front reach at 15 m/s: 21.3 m)
    ok, reason = verify_plan(straight(), EGO, [car_ahead], 30.0, 7.0, 0.11)
    assert not ok and "keep-out" in reason
    far = box(80.0, -1.0, 85.0, 1.0)
    ok, _ = verify_plan(straight(), EGO, [far], 30.0, 7.0, 0.11)
    assert ok


def test_verify_plan_lane_change_avoids_obstacle():
    car_ahead = box(20.0, -1.0, 24.5, 1.0)
    # the swerve's own sweep is clear, but a_safe is the straight brake: from the next tick's pose
    # it would stop in the car (inside D_b), so the swerve is not verifiable (test_fallback_path.py)
    ok, reason = verify_plan(lane_change(), EGO, [car_ahead], 30.0, 7.0, 0.11)
    assert not ok and "straight emergency stop" in reason
    ok, reason = verify_plan(lane_change(), EGO, [car_ahead], 30.0, 7.0, 0.11, fallback_after_s=None)  # the mutant
    assert ok, reason
    # beyond the brake's own stop, in the S2M look-ahead only: the swerve is verified
    far = box(45.0, -1.0, 49.5, 1.0)
    assert not verify_plan(straight(), EGO, [far], 30.0, 7.0, 0.11, lookahead_m=30.0).ok
    ok, reason = verify_plan(lane_change(), EGO, [far], 30.0, 7.0, 0.11, lookahead_m=30.0)
    assert ok, reason
    # but not if the target lane is blocked too
    other = box(20.0, 2.5, 24.5, 4.5)
    ok, _ = verify_plan(lane_change(), EGO, [car_ahead, other], 30.0, 7.0, 0.11, fallback_after_s=None)
    assert not ok


def test_verify_plan_speed_cap_and_bad_plans():
    ok, reason = verify_plan(straight(speed=20.0), EGO, [], 15.0, 7.0, 0.11)
    assert not ok and "speed cap" in reason
    ok, reason = verify_plan(Plan(10.0, 0, ((5.0, 0.0), (20.0, 0.0))), EGO, [], 15.0)
    assert not ok and "starts" in reason
    ok, reason = verify_plan(Plan(10.0, 0, ((0.0, 0.0), (math.nan, 0.0))), EGO, [], 15.0)
    assert not ok and "non-finite" in reason
    ok, reason = verify_plan(Plan(-1.0, 0, ((0.0, 0.0),)), EGO, [], 15.0)
    assert not ok
    with pytest.raises(ValueError, match="keep_out_polygons\\[0\\]"):
        verify_plan(straight(), EGO, [((0.0, 0.0), (1.0, 0.0))], 30.0)


def test_verify_plan_contact_tolerance():
    # obstacle beside the straight path, 0.05 m from the ego's side: within the 0.1 m tolerance
    side = box(10.0, 1.05, 14.0, 3.0)
    assert not verify_plan(straight(), EGO, [side], 30.0).ok
    assert verify_plan(straight(), EGO, [side], 30.0, contact_tolerance_m=0.01).ok


@settings(max_examples=60, deadline=None)
@given(
    v=st.floats(0.0, 30.0),
    x=st.floats(3.0, 120.0),
    y=st.floats(-0.9, 0.9),
)
def test_verify_plan_at_least_as_strict_as_ps_on_straight_path(v, x, y):
    """Ver on a straight path rejects every in-path obstacle that PS would call critical."""
    ego = EgoState(0.0, 0.0, 0.0, speed_mps=v)
    obstacle = box(x, y - 0.5, x + 4.0, y + 0.5)
    d = math.hypot(x, max(0.0, abs(y) - 0.5))
    if is_critical(d, v, 7.0, 0.11, ego.front_overhang_m):
        assert not verify_plan(straight(speed=v, length=200.0), ego, [obstacle], 40.0, 7.0, 0.11).ok


def test_verify_plan_ignores_obstacle_beyond_horizon():
    # 30 m ahead at 15 m/s is beyond the front reach (21.3 m): not (yet) a constraint
    assert verify_plan(straight(), EGO, [box(30.0, -1.0, 34.5, 1.0)], 30.0, 7.0, 0.11).ok
    # ... but with a 10 m look-ahead it is
    assert not verify_plan(straight(), EGO, [box(30.0, -1.0, 34.5, 1.0)], 30.0, 7.0, 0.11, lookahead_m=10.0).ok


# The numpy formulation the numba kernels replaced, kept as the oracle they must reproduce.
def _reference_poses(
    path_xy: np.ndarray, horizon_m: float, step_m: float
) -> np.ndarray:
    pts = np.asarray(path_xy, dtype=np.float64)
    seg = np.diff(pts, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    keep = seg_len > 1e-9
    pts = np.vstack([pts[:1], pts[1:][keep]])
    seg, seg_len = seg[keep], seg_len[keep]
    total = float(seg_len.sum())
    if total < horizon_m:
        direction = seg[-1] / seg_len[-1] if len(seg) else np.array([1.0, 0.0])
        extra = horizon_m - total + step_m
        pts = np.vstack([pts, pts[-1] + direction * extra])
        seg = np.diff(pts, axis=0)
        seg_len = np.hypot(seg[:, 0], seg[:, 1])
    s0 = np.concatenate([[0.0], np.cumsum(seg_len)[:-1]])
    use = s0 < horizon_m + 1e-12
    p0, d, L, s_start = pts[:-1][use], seg[use], seg_len[use], s0[use]
    length = np.minimum(L, horizon_m - s_start)
    n = np.maximum(1, np.ceil(length / step_m).astype(np.int64))  # sub-steps per segment
    # every segment contributes n + 1 samples t = 0, length/n, ..., length (both ends)
    seg_id = np.repeat(np.arange(len(n)), n + 1)
    k = np.arange(len(seg_id)) - np.repeat(np.cumsum(n + 1) - (n + 1), n + 1)
    t = k * (length / n)[seg_id]
    u = d / L[:, None]
    xy = p0[seg_id] + t[:, None] * u[seg_id]
    heading = np.arctan2(u[:, 1], u[:, 0])[seg_id]
    return np.vstack([np.array([[0.0, 0.0, 0.0]]), np.column_stack([xy, heading])])


def _reference_rectangles(poses: np.ndarray, length_m: float, width_m: float, front_overhang_m: float) -> np.ndarray:
    local = np.array(
        [
            [front_overhang_m, width_m / 2.0],
            [front_overhang_m - length_m, width_m / 2.0],
            [front_overhang_m - length_m, -width_m / 2.0],
            [front_overhang_m, -width_m / 2.0],
        ]
    )
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    rot = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)  # (M, 2, 2)
    return poses[:, None, :2] + np.einsum("mij,kj->mki", rot, local)


_point = st.tuples(st.floats(-40.0, 80.0), st.floats(-20.0, 20.0))


@settings(max_examples=200, deadline=None)
@given(
    path=st.lists(_point, min_size=1, max_size=12).map(lambda p: [(0.0, 0.0)] + p),
    repeat=st.integers(0, 3),
    horizon=st.floats(0.01, 120.0),  # (the numpy version raised for 0 m on a one-point path)
    step=st.sampled_from([0.1, 0.5, 1.0, 3.7]),
    heading_geometry=st.tuples(st.floats(3.0, 6.0), st.floats(1.5, 2.5), st.floats(0.0, 3.0)),
)
def test_pose_and_rectangle_kernels_match_the_numpy_formulation(path, repeat, horizon, step, heading_geometry):
    pts = np.array(path, dtype=np.float64)
    if repeat and len(pts) > 1:  # zero-length segments are dropped
        pts = np.insert(pts, repeat % len(pts), pts[repeat % len(pts)], axis=0)
    got = ego_poses_along_path(pts, horizon, step)
    want = _reference_poses(pts, horizon, step)
    assert got.shape == want.shape
    np.testing.assert_allclose(got[:, :2], want[:, :2], rtol=0, atol=1e-9)
    dh = np.angle(np.exp(1j * (got[:, 2] - want[:, 2])))  # headings ±π are one direction
    np.testing.assert_allclose(dh, 0.0, rtol=0, atol=1e-9)
    length, width, overhang = heading_geometry
    np.testing.assert_allclose(ego_rectangles(got, length, width, overhang),
                               _reference_rectangles(want, length, width, overhang), rtol=0, atol=1e-9)


# --- the validated fast paths reproduce the public functions bit for bit ---------------------


@settings(max_examples=200, deadline=None)
@given(v=st.floats(0.0, 60.0), oh=st.floats(0.0, 4.0), la=st.floats(0.0, 80.0),
       tau=st.floats(0.0, 0.5), a=st.floats(0.5, 12.0))
def test_stopping_horizon_is_the_composition_of_db_and_inverse_adjust(v, oh, la, tau, a):
    # the definition: adjust⁻¹(D_b(v) + lookahead + overhang) − overhang, same floats
    composed = max(0.0, float(inverse_adjust_distance(braking_distance(v, a, tau) + la + oh)) - oh)
    assert stopping_horizon_m(v, a, tau, oh, la) == composed


def test_stopping_horizon_errors_in_check_order():
    with pytest.raises(ValueError, match="front_overhang_m"):
        stopping_horizon_m(10.0, 0.0, 0.1, -1.0)
    with pytest.raises(ValueError, match="a_brake_mps2"):
        stopping_horizon_m(10.0, 0.0, 0.1, 1.0, scale=0.0)
    with pytest.raises(ValueError, match="y_m must be finite"):
        stopping_horizon_m(1e200, 7.0, 0.1, 1.0, scale=0.0)  # D_b overflows before scale is checked
    with pytest.raises(ValueError, match="scale"):
        stopping_horizon_m(10.0, 7.0, 0.1, 1.0, scale=0.0)


def _near_boxes_numpy(pairs, boxes, limit):
    """The numpy bounding-box filter the numba kernel replaced (NaN keeps the pair)."""
    lo, hi = pairs.min(axis=1), pairs.max(axis=1)
    gap_x = np.maximum(lo[:, None, 0] - boxes[None, :, 2], boxes[None, :, 0] - hi[:, None, 0])
    gap_y = np.maximum(lo[:, None, 1] - boxes[None, :, 3], boxes[None, :, 1] - hi[:, None, 1])
    return ~(np.maximum(gap_x, gap_y) > limit)


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_pairs=st.integers(1, 6), n_boxes=st.integers(1, 4),
       nan_pair=st.booleans(), nan_box=st.booleans())
def test_near_boxes_matches_numpy_filter(seed, n_pairs, n_boxes, nan_pair, nan_box):
    from synsimplex.safety.envelope import _near_boxes

    rng = np.random.default_rng(seed)
    pairs = rng.normal(size=(n_pairs, 8, 2)) * 3.0
    corners = rng.normal(size=(n_boxes, 2, 2)) * 3.0
    boxes = np.column_stack([corners[:, :, 0].min(1), corners[:, :, 1].min(1), corners[:, :, 0].max(1), corners[:, :, 1].max(1)])
    if nan_pair:
        pairs[rng.integers(n_pairs), rng.integers(8), rng.integers(2)] = np.nan
    if nan_box:
        boxes[rng.integers(n_boxes), rng.integers(4)] = np.nan
    limit = float(rng.random())
    np.testing.assert_array_equal(_near_boxes(pairs, boxes, limit), _near_boxes_numpy(pairs, boxes, limit))


@settings(max_examples=150, deadline=None)
@given(
    v=st.floats(0.0, 30.0),
    # mostly verifiable plans (the sweep), some failing on their own (speed, path start)
    target=st.floats(0.0, 25.0),
    bad_target=st.sampled_from([None] * 8 + [-1.0, math.nan]),
    cap=st.one_of(st.just(math.inf), st.floats(25.0, 40.0), st.floats(0.0, 40.0)),
    la=st.floats(0.0, 40.0),
    turn=st.floats(-0.3, 0.3),
    start=st.floats(0.0, 0.6),
    obstacles=st.lists(st.tuples(st.floats(-5.0, 60.0), st.floats(-6.0, 6.0), st.floats(0.2, 5.0)), min_size=1, max_size=4),
    n_used=st.integers(0, 4),
)
def test_verify_plan_validated_matches_verify_plan(v, target, bad_target, cap, la, turn, start, obstacles, n_used):
    from synsimplex.safety.envelope import _as_polygon, _verify_plan_validated

    ego = EgoState(0.0, 0.0, 0.0, speed_mps=v)
    path = ((start, 0.0), (20.0, 0.0), (40.0, 20.0 * math.tan(turn)), (70.0, 50.0 * math.tan(turn)))
    plan = Plan(target if bad_target is None else bad_target, 1, path)
    polys = [box(x, y, x + size, y + size).buffer(0.2) for x, y, size in obstacles][:n_used]
    expected = verify_plan(plan, ego, polys, cap, 7.0, 0.11, lookahead_m=la)
    arr = np.asarray([_as_polygon(p, i) for i, p in enumerate(polys)], dtype=object)
    got = _verify_plan_validated(
        plan, float(v), ego.length_m, ego.width_m, float(ego.front_overhang_m), arr,
        cap, 7.0, 0.11, la, PS_CONTACT_TOLERANCE_M, 0.5, PS_ADJUST_SCALE, PS_ADJUST_OFFSET_M,
    )
    assert got == expected


@settings(max_examples=200, deadline=None)
@given(d=st.lists(st.floats(0.0, 150.0), min_size=1, max_size=6), v=st.floats(0.0, 40.0),
       oh=st.floats(0.0, 4.0), la=st.floats(0.0, 80.0), tau=st.floats(0.0, 0.5), a=st.floats(0.5, 12.0))
def test_critical_bands_match_is_critical(d, v, oh, la, tau, a):
    from synsimplex.safety.envelope import _critical_bands

    bands = is_critical(np.array(d)[None, :], v, a, tau, oh, np.array([[0.0], [la]]))
    expected = list(zip(bands[0].tolist(), bands[1].tolist()))
    assert _critical_bands(d, v, a, tau, oh, la, PS_ADJUST_SCALE, PS_ADJUST_OFFSET_M) == expected
    # at the boundary itself (gap == D_b): critical, as is_critical says
    edge = float(inverse_adjust_distance(braking_distance(v, a, tau) + oh))
    assert _critical_bands([edge], v, a, tau, oh, la, PS_ADJUST_SCALE, PS_ADJUST_OFFSET_M)[0][0] == is_critical(edge, v, a, tau, oh)


def _first_hits_brute_force(pairs, polygons, tol):
    """The definition: GEOS dwithin of every part hull with every keep-out, first hit row each."""
    import shapely

    hits = shapely.dwithin(shapely.convex_hull(shapely.linestrings(pairs))[:, None], polygons[None, :], tol)
    return np.array([int(np.flatnonzero(h)[0]) if h.any() else -1 for h in hits.T])


@settings(max_examples=200, deadline=None)
@given(
    turn=st.floats(-0.6, 0.6),
    horizon=st.floats(0.5, 60.0),
    obstacles=st.lists(st.tuples(st.floats(-5.0, 60.0), st.floats(-8.0, 8.0), st.floats(0.2, 5.0), st.floats(0.0, 1.0),
                                 st.floats(0.0, 1.5)), min_size=1, max_size=5),
    tol=st.sampled_from([0.0, 0.1, 0.5]),
)
def test_swept_first_hits_are_those_of_every_dwithin(turn, horizon, obstacles, tol):
    from shapely import affinity

    from synsimplex.safety.envelope import _swept_first_hits, _swept_pairs

    path = np.array([(0.0, 0.0), (15.0, 0.0), (35.0, 20.0 * math.tan(turn)), (60.0, 45.0 * math.tan(turn))])
    poses = ego_poses_along_path(path, horizon, 0.5)
    pairs = _swept_pairs(poses, 4.8, 2.0, 2.4)
    # buffered (rounded corners) and rotated keep-outs: boxes near a part are not always within tol
    polys = np.asarray([affinity.rotate(box(x, y, x + size, y + size), rot, use_radians=True).buffer(margin)
                        for x, y, size, rot, margin in obstacles], dtype=object)
    np.testing.assert_array_equal(_swept_first_hits(pairs, polys, tol), _first_hits_brute_force(pairs, polys, tol))


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
def test_swept_first_hits_with_a_non_finite_keep_out_vertex_left_to_geos():
    from shapely.geometry import Polygon

    from synsimplex.safety.envelope import _swept_first_hits, _swept_pairs

    pairs = _swept_pairs(ego_poses_along_path(np.array([(0.0, 0.0), (30.0, 0.0)]), 20.0, 0.5), 4.8, 2.0, 2.4)
    polys = np.asarray([box(10.0, -1.0, 12.0, 1.0), Polygon([(5.0, 3.0), (6.0, math.nan), (7.0, 4.0)]),
                        box(30.0, -1.0, 32.0, 1.0)], dtype=object)
    np.testing.assert_array_equal(_swept_first_hits(pairs, polys, 0.1), _first_hits_brute_force(pairs, polys, 0.1))
