"""Tests of safety/zones.py: PS zones, lane zones (M2S) and the PS fallback on bad lanes."""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import box

from synsimplex.mission.types import LaneEstimate
from synsimplex.safety.zones import (
    LaneZones,
    PerceptionSimplexZones,
    ZONE_RESPONSE,
    lane_polygons,
    strongest,
)

W = 3.5


def lanes(n=3, ego=1, x0=-10.0, x1=120.0, offset=0.0):
    """n straight lanes of width W; the ego (y = 0) in the middle of lane ``ego``; left to right."""
    top = W / 2.0 + ego * W + offset  # y of the leftmost boundary
    return LaneEstimate(
        boundaries=tuple(((x0, top - i * W), (x1, top - i * W)) for i in range(n + 1)), ego_lane=ego
    )


def test_lane_polygons_geometry():
    lp = lane_polygons(lanes())
    assert lp.ego.bounds == pytest.approx((-10.0, -1.75, 120.0, 1.75))
    assert len(lp.adjacent) == 2
    assert lp.x_max_m == pytest.approx(120.0)


def test_ps_zones_everything_zone_1():
    z = PerceptionSimplexZones().classify([box(10, 5, 12, 7), box(10, -1, 12, 1)], lanes())
    assert z.zones == (1, 1) and not z.lanes_used


def test_lane_zones_1_2_3():
    fp = [
        box(20, -1, 24, 1),  # ego lane
        box(20, 2.0, 24, 4.0),  # left lane
        box(20, -4.0, 24, -2.0),  # right lane
        box(20, 6.0, 24, 8.0),  # beyond the left lane: zone 3
        box(20, 1.7, 24, 3.7),  # encroaching 5 cm into the ego lane: zone 1
    ]
    z = LaneZones().classify(fp, lanes())
    assert z.zones == (1, 2, 2, 3, 1) and z.lanes_used
    assert z.responses == ("brake", "throttle_release", "throttle_release", "none", "brake")


def test_lane_zones_edge_lane_has_one_neighbour():
    fp = [box(20, 2.0, 24, 4.0), box(20, -4.0, 24, -2.0)]
    z = LaneZones().classify(fp, lanes(n=2, ego=0))  # ego in the left lane, one lane to the right
    assert z.zones == (3, 2)


def test_margin_buffers_footprint():
    fp = [box(20, 1.8, 24, 3.8)]  # 5 cm outside the ego lane
    assert LaneZones().classify(fp, lanes()).zones == (2,)
    assert LaneZones(margin_m=0.1).classify(fp, lanes()).zones == (1,)


def test_beyond_lane_extent_is_zone_1():
    fp = [box(60, 2.0, 64, 4.0)]
    assert LaneZones().classify(fp, lanes(x1=50.0)).zones == (1,)
    assert LaneZones().classify(fp, lanes(x1=70.0)).zones == (2,)


@pytest.mark.parametrize(
    "bad, why",
    [
        (None, "no ML lanes"),
        (LaneEstimate(boundaries=(((0.0, 1.75), (50.0, 1.75)), ((0.0, -1.75), (50.0, float("nan")))), ego_lane=0), "non-finite"),
        (LaneEstimate(boundaries=(((0.0, -1.75), (50.0, -1.75)), ((0.0, 1.75), (50.0, 1.75))), ego_lane=0), "left"),
        (LaneEstimate(boundaries=(((0.0, 1.75), (50.0, -1.75)), ((0.0, -1.75), (50.0, 1.75))), ego_lane=0), "invalid"),
        (LaneEstimate(boundaries=(((0.0, 1.75),), ((0.0, -1.75), (50.0, -1.75))), ego_lane=0), "polyline"),
        (lanes(offset=7.0), "inconsistent"),
    ],
)
def test_invalid_lanes_fall_back_to_ps(bad, why):
    z = LaneZones().classify([box(20, 6.0, 24, 8.0), box(20, 2.0, 24, 4.0)], bad)
    assert z.zones == (1, 1) and not z.lanes_used
    assert why in z.reason


def test_strongest_response():
    assert strongest([]) == "none"
    assert strongest(["none", "throttle_release"]) == "throttle_release"
    assert strongest(["throttle_release", "brake", "none"]) == "brake"
    with pytest.raises(ValueError, match="stop"):
        strongest(["stop"])
    assert ZONE_RESPONSE == {1: "brake", 2: "throttle_release", 3: "none"}


def test_lane_zones_bad_config():
    with pytest.raises(ValueError, match="margin_m"):
        LaneZones(margin_m=-1.0)


def _lane_polygons_per_lane(lanes, origin_tolerance_m):
    """The formulation the batched build replaced: Polygon(ring) and its properties lane by lane."""
    from shapely.geometry import Point, Polygon

    from synsimplex.safety.zones import LaneError

    arrays = [np.asarray(b, dtype=np.float64) for b in lanes.boundaries]
    polys = []
    for i in range(len(arrays) - 1):
        poly = Polygon(np.vstack([arrays[i], arrays[i + 1][::-1]]))
        if not poly.is_valid or poly.area <= 1e-6:
            raise LaneError(f"lane {i} polygon is invalid or empty (boundaries {i} and {i + 1} cross or coincide)")
        if poly.exterior.is_ccw:
            raise LaneError(f"lane {i}: boundary {i} is not to the left of boundary {i + 1} (order must be left to right)")
        polys.append(poly)
    gap = polys[lanes.ego_lane].distance(Point(0.0, 0.0))
    if gap > origin_tolerance_m:
        raise LaneError(f"ego lane {lanes.ego_lane} is {gap:.2f} m from the ego (> {origin_tolerance_m} m): inconsistent")
    near = [polys[i] for i in (lanes.ego_lane - 1, lanes.ego_lane, lanes.ego_lane + 1) if 0 <= i < len(polys)]
    return [p.wkb for p in polys], max(p.bounds[0] for p in near), min(p.bounds[2] for p in near)


@pytest.mark.parametrize("seed", range(60))
def test_batched_lane_polygons_equal_the_per_lane_build(seed):
    """Ragged boundaries (different lengths and ends), now and then swapped, crossing or far from the
    ego: the same polygons and lane ends, or the same error, as the per-lane build."""
    rng = np.random.default_rng(seed)
    n_b = int(rng.integers(2, 6))
    ys = 1.75 * (n_b - 1) - 3.5 * np.arange(n_b) + rng.normal(0.0, 0.05, n_b)
    if seed % 7 == 3:
        ys[[0, 1]] = ys[[1, 0]]  # swapped boundaries
    if seed % 11 == 5:
        ys += 9.0  # the ego lane far from the ego
    bounds = []
    for y in ys:
        n = int(rng.integers(2, 14))
        x = np.sort(rng.uniform(-10.0, 100.0, n)) if seed % 13 != 4 else np.linspace(-10.0, 100.0, n)
        bounds.append(tuple(zip(x.tolist(), (y + 0.01 * rng.normal(size=n)).tolist())))
    if seed % 17 == 8:
        bounds[1] = tuple((x, y - 8.0) for x, y in bounds[1])  # crosses boundary 2
    lanes = LaneEstimate(tuple(bounds), int(rng.integers(0, n_b - 1)))
    assert_build_equals_per_lane(lanes)


def assert_build_equals_per_lane(lanes):
    """The layer's lane-polygon build gives the per-lane build's polygons and lane ends, or its error."""
    from synsimplex.safety.zones import LaneError, _build_lane_polygons

    try:
        want = _lane_polygons_per_lane(lanes, 1.0)
    except LaneError as exc:
        with pytest.raises(LaneError) as got:
            _build_lane_polygons(lanes, 1.0)
        assert str(got.value) == str(exc)
        return
    got = _build_lane_polygons(lanes, 1.0)
    assert ([p.wkb for p in got.lanes], got.x_min_m, got.x_max_m) == want
