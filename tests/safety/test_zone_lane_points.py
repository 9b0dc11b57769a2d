"""The zone stage on lane estimates that carry their points (LaneEstimate.of_points; issue 19):
the lane rings come from the estimate's own arrays, without converting or hashing its polylines,
and are the rings of the polylines (the converted path, which plain estimates keep, is the
oracle; LaneZones.classify is also held to GEOS's lane tests here).

Mutant tried: the points path reading the starts one boundary on (``held[1][1:]``: the rings of
other lanes) — test_points_rings_are_the_polylines_rings fails (classify does not: such rings
are not certified, and GEOS's path then decides, rightly)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from synsimplex.mission.types import LaneEstimate
from synsimplex.safety import zones
from synsimplex.safety.zones import LaneZones, _lane_rings
from tests.safety.test_zone_kernels import case_lanes, geos_classify, lane_case, obstacle, rect


def fresh() -> None:
    """Forget the last estimate's rings and the cached ones (each path computes its own)."""
    zones._LAST_RINGS[0] = None
    zones._lane_rings_cached.cache_clear()


def as_points(lanes: LaneEstimate) -> LaneEstimate:
    lengths = [len(b) for b in lanes.boundaries]
    pts = np.asarray([p for b in lanes.boundaries for p in b], dtype=np.float64)
    return LaneEstimate.of_points(pts, np.concatenate(([0], np.cumsum(lengths))).astype(np.int64), lanes.ego_lane)


def rings_equal(a, b) -> bool:
    if a is None or b is None:
        return a is b
    same = (a.coords.tobytes() == b.coords.tobytes() and a.starts.tolist() == b.starts.tolist()
            and a.certified == b.certified and np.float64(a.x_max_m).tobytes() == np.float64(b.x_max_m).tobytes())
    if a.zoned is None or b.zoned is None:
        return same and a.zoned is b.zoned
    return same and all(x.tobytes() == y.tobytes() for x, y in zip(a.zoned, b.zoned))


@settings(max_examples=200, deadline=None)
@given(lane_case)
def test_points_rings_are_the_polylines_rings(case):
    _bounds, plain = case_lanes(case)
    fresh()
    want = _lane_rings(plain)
    got = _lane_rings(as_points(plain))  # (not the last estimate: its own rings)
    assert rings_equal(got, want)


@settings(max_examples=200, deadline=None)
@given(lane_case, st.lists(obstacle, max_size=6))
def test_classify_on_points_is_classify_on_polylines(case, obstacles):
    _bounds, plain = case_lanes(case)
    fps = [rect(cx, cy, length, width, yaw) for cx, cy, length, width, yaw, _snap in obstacles]
    fresh()
    want = LaneZones().classify(fps, plain)
    got = LaneZones().classify(fps, as_points(plain))
    assert got == want == geos_classify(fps, plain)


def test_the_points_are_what_is_read_and_only_when_frozen():
    """An estimate whose arrays disagree with its polylines (made by hand: of_points cannot make
    one): read-only arrays are read — the path is the arrays' —, writeable ones are not trusted."""
    _bounds, plain = case_lanes((3, 6, 0.0, 0.0, 0.0, 1))
    other = as_points(case_lanes((3, 6, 0.002, 0.01, 1.0, 1))[1])
    forged = LaneEstimate(plain.boundaries, plain.ego_lane)
    object.__setattr__(forged, "_points", (*other.point_arrays(), forged.boundaries))
    fresh()
    assert rings_equal(_lane_rings(forged), _lane_rings(other))
    xy, starts = other.point_arrays()
    loose = LaneEstimate(plain.boundaries, plain.ego_lane)
    object.__setattr__(loose, "_points", (np.array(xy), np.array(starts), loose.boundaries))  # (writeable copies)
    fresh()
    read = _lane_rings(loose)
    fresh()
    assert loose.point_arrays() is None and rings_equal(read, _lane_rings(plain))
    assert not rings_equal(read, _lane_rings(other))
