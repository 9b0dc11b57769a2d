"""Lane estimates that carry their points as one array (LaneEstimate.of_points; issue 19): the
estimate is the plain one of the same polylines, the arrays cannot be changed under the
polylines, and the producers that make them (the world's lanes, the lane detector's noisy or
clipped copy) give bit for bit the polylines of their former tuple path, which the tests re-run
as the oracle (the world's formula as it was; the detector's tuple path, kept for plain estimates).

Mutants tried (each fails here): the detector's points path without the common offset, or
without its "fewer than 2 points left: the first two" rule (test_detector_points_path_is_the_tuple_path);
of_points leaving its arrays writeable (point_arrays then takes them for copies: every of_points test);
point_arrays without its check that the polylines are still the ones made from the arrays
(test_of_points_arrays_are_frozen);
the world's starts one short (test_world_lanes_are_the_former_polylines, at construction); the
planner's fit of the points reading each boundary's points in reverse, in the batched or in the
one-by-one branch (other sums: test_lane_fits_of_points_are_the_polylines_fits)."""

from __future__ import annotations

import copy
import math
import pickle
import struct
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from synsimplex.mission.perception import LaneDetector, LaneDetectorConfig
from synsimplex.mission.types import EgoState, LaneEstimate, Observation, held_point_arrays
from synsimplex.sim.world import World, WorldConfig


def bits(boundaries) -> list[list[bytes]]:
    """The polylines' floats as their IEEE bytes (``==`` takes -0.0 for 0.0)."""
    return [[struct.pack("<dd", *p) for p in b] for b in boundaries]


floats = st.floats(-200.0, 200.0, allow_nan=False, width=64) | st.sampled_from([0.0, -0.0, 1e-300])
lane_points = st.integers(2, 5).flatmap(
    lambda n_b: st.tuples(st.just(n_b), st.lists(st.integers(0, 7), min_size=n_b, max_size=n_b))).flatmap(
    lambda t: st.tuples(st.lists(st.tuples(floats, floats), min_size=sum(t[1]), max_size=sum(t[1])), st.just(t[1])))


@settings(max_examples=200, deadline=None)
@given(lane_points, st.integers(0, 3))
def test_of_points_is_the_plain_estimate_of_its_slices(case, ego):
    pts, lengths = case
    ego = min(ego, len(lengths) - 2)
    starts = np.concatenate(([0], np.cumsum(lengths))).astype(np.int64)
    xy = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
    est = LaneEstimate.of_points(xy, starts, ego)
    plain = LaneEstimate(tuple(tuple((float(x), float(y)) for x, y in xy[a:b]) for a, b in zip(starts[:-1], starts[1:])), ego)
    assert est == plain and hash(est) == hash(plain)
    assert bits(est.boundaries) == bits(plain.boundaries)
    got_xy, got_starts = est.point_arrays()
    assert got_xy.tobytes() == xy.tobytes() and got_starts.tolist() == starts.tolist()
    assert plain.point_arrays() is None


def test_of_points_arrays_are_frozen():
    xy = np.array([[0.0, 1.0], [5.0, 1.0], [0.0, -1.0], [5.0, -1.0]])
    est = LaneEstimate.of_points(xy, [0, 2, 4], 0)
    xy[0, 1] = 9.0  # the caller's array is copied
    got_xy, got_starts = est.point_arrays()
    assert got_xy[0, 1] == 1.0 and est.boundaries[0][0] == (0.0, 1.0)
    with pytest.raises(ValueError):
        got_xy[0, 1] = 9.0
    with pytest.raises(ValueError):
        got_starts[0] = 1
    # a copy or an unpickled estimate is the plain estimate (its arrays come back writeable: not trusted)
    for other in (pickle.loads(pickle.dumps(est)), copy.deepcopy(est), replace(est, ego_lane=0)):
        assert other == est and other.point_arrays() is None
    # nor are the arrays trusted once the polylines were swapped under them (the frozen class bypassed)
    swapped = LaneEstimate.of_points(xy, [0, 2, 4], 0)
    object.__setattr__(swapped, "boundaries", (((9.0, 9.0),), ((8.0, 8.0),)))
    assert swapped.point_arrays() is None


def test_held_point_arrays_is_the_readers_one_test():
    """What zones, the lane lines and the lane detector take as the estimate's arrays: those of a
    plain of_points estimate only; ``every_boundary`` also refuses one with an empty boundary
    (the readers then go through the polylines)."""
    xy = np.array([[0.0, 1.0], [5.0, 1.0], [0.0, -1.0], [5.0, -1.0]])
    est = LaneEstimate.of_points(xy, [0, 2, 4], 0)
    got = held_point_arrays(est, every_boundary=True)
    assert got is not None and got[0].tobytes() == xy.tobytes() and got[1].tolist() == [0, 2, 4]
    assert held_point_arrays(LaneEstimate(est.boundaries, 0)) is None  # plain: its polylines

    class Relabelled(LaneEstimate):  # a subclass may read its boundaries otherwise: not trusted
        pass

    sub = Relabelled.of_points(xy, [0, 2, 4], 0)
    assert sub.point_arrays() is not None and held_point_arrays(sub) is None
    assert held_point_arrays("lanes") is None
    gap = LaneEstimate.of_points(xy, [0, 0, 2, 4], 1)  # boundary 0 holds no point
    assert held_point_arrays(gap) is not None and held_point_arrays(gap, every_boundary=True) is None


@pytest.mark.parametrize("points, starts, field", [
    (np.zeros((4, 3)), [0, 2, 4], "points"),
    (np.zeros(8), [0, 2, 4], "points"),
    (np.zeros((4, 2)), [1, 2, 4], "starts"),
    (np.zeros((4, 2)), [0, 2, 3], "starts"),
    (np.zeros((4, 2)), [0, 3, 2, 4], "starts"),
    (np.zeros((4, 2)), [0.0, 2.0, 4.0], "starts"),
    (np.zeros((4, 2)), [[0, 2, 4]], "starts"),
    (np.zeros((4, 2)), [], "starts"),
])
def test_of_points_rejects_bad_arrays_naming_them(points, starts, field):
    with pytest.raises(ValueError, match=field):
        LaneEstimate.of_points(points, starts, 0)


def test_of_points_keeps_the_estimates_own_checks():
    with pytest.raises(ValueError, match="at least 2 polylines"):
        LaneEstimate.of_points(np.zeros((2, 2)), [0, 2], 0)
    with pytest.raises(ValueError, match="ego_lane"):
        LaneEstimate.of_points(np.zeros((4, 2)), [0, 2, 4], 1)


def former_world_lanes(world: World, ego: EgoState) -> tuple:
    """The world's lane polylines as it made them before of_points (the oracle)."""
    dx, boundary_y = world._lane_sample_dx, world._boundary_y
    dy = boundary_y - ego.y_m
    c, s = math.cos(ego.heading_rad), math.sin(ego.heading_rad)
    lx = c * dx[None, :] + s * dy[:, None]
    ly = -s * dx[None, :] + c * dy[:, None]
    return tuple(tuple(zip(bx, by)) for bx, by in zip(lx.tolist(), ly.tolist()))


@settings(max_examples=60, deadline=None)
@given(st.floats(-6.0, 6.0), st.floats(-0.3, 0.3), st.integers(2, 4))
def test_world_lanes_are_the_former_polylines(y, heading, n_lanes):
    world = World(WorldConfig(n_lanes=n_lanes), (), ego_lane=1, initial_speed_mps=10.0)
    ego = replace(world.ego_state(), y_m=y, heading_rad=heading)
    lanes = world._lanes_seen_from(ego)
    assert bits(lanes.boundaries) == bits(former_world_lanes(world, ego))
    assert lanes.point_arrays() is not None


def observation(lanes: LaneEstimate) -> Observation:
    return Observation(t_s=0.0, ego=EgoState(0.0, 0.0, 0.0, 10.0), objects=(), lanes=lanes, lane_width_m=3.5, n_lanes=3)


detector_cfg = st.tuples(st.sampled_from([0.0, 0.3]), st.sampled_from([0.0, 0.05]), st.sampled_from([200.0, 60.0, 5.0, 0.0]))


@settings(max_examples=60, deadline=None)
@given(st.floats(-3.0, 3.0), st.floats(-0.2, 0.2), detector_cfg, st.sampled_from([10.0, 0.0]), st.integers(0, 2**16))
def test_detector_points_path_is_the_tuple_path(y, heading, cfg, behind_m, seed):
    """The same detector on the world's estimate (points) and on its plain twin: the same
    polylines bit for bit, three frames in a row (so the same draws in the same order), each a
    points estimate again where it is a new one (range 0 without samples behind the ego: fewer
    than 2 points left, the first two kept)."""
    offset, jitter, range_m = cfg
    world = World(WorldConfig(n_lanes=3, lane_behind_m=behind_m), (), ego_lane=1, initial_speed_mps=10.0)
    lanes = world._lanes_seen_from(replace(world.ego_state(), y_m=y, heading_rad=heading))
    plain = LaneEstimate(lanes.boundaries, lanes.ego_lane)
    config = LaneDetectorConfig(offset_std_m=offset, point_noise_std_m=jitter, range_m=range_m)
    a, b = LaneDetector(config, seed=seed), LaneDetector(config, seed=seed)
    for _ in range(3):
        got, want = a.detect(observation(lanes)), b.detect(observation(plain))
        assert bits(got.boundaries) == bits(want.boundaries) and got.ego_lane == want.ego_lane
        assert got is lanes or got.point_arrays() is not None


@settings(max_examples=100, deadline=None)
@given(st.floats(-3.0, 3.0), st.floats(-0.2, 0.2), detector_cfg, st.integers(0, 2**16))
def test_lane_fits_of_points_are_the_polylines_fits(y, heading, cfg, seed):
    """The planner's boundary fits (LaneLines.from_estimate) of a points estimate — the world's
    (one length: the batched fit) and the detector's clipped copies (lengths differ: one by
    one) — equal the fits of its plain twin bit for bit."""
    from synsimplex.mission.lane_geometry import LaneLines

    world = World(WorldConfig(n_lanes=3), (), ego_lane=1, initial_speed_mps=10.0)
    lanes = world._lanes_seen_from(replace(world.ego_state(), y_m=y, heading_rad=heading))
    offset, jitter, range_m = cfg
    noisy = LaneDetector(LaneDetectorConfig(offset_std_m=offset, point_noise_std_m=jitter, range_m=range_m),
                         seed=seed).detect(observation(lanes))
    for est in (lanes, noisy):
        got = LaneLines.from_estimate(est)
        want = LaneLines._fit(LaneEstimate(est.boundaries, est.ego_lane))
        assert got.a.tobytes() == want.a.tobytes() and got.b.tobytes() == want.b.tobytes()
        assert got.ego_lane == want.ego_lane
