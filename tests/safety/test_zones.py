"""Tests of safety/zones.py: PS zones, lane zones (M2S) and the PS fallback on bad lanes."""

from __future__ import annotations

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
