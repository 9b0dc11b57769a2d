"""Lane polygons built in one shapely call (issue 19's fourth pass: zones._lane_geoms_of) equal the
per-lane build, errors included, for estimates whose boundaries all have one length (the simulated
world's) and for ragged ones (the lane detector's, clipped at its range on a turned ego: also
tests/safety/test_zones.py's ragged cases); a non-finite point or a short boundary takes the
checked path and its error."""

from __future__ import annotations

import numpy as np
import pytest

from synsimplex.safety.interface import LaneEstimate
from synsimplex.safety.zones import LaneError, _build_lane_polygons, _usable_boundaries
from tests.safety.test_zones import assert_build_equals_per_lane


def _estimate(seed: int, ragged: bool = False) -> LaneEstimate:
    rng = np.random.default_rng(1000 + seed)
    n_b, n = int(rng.integers(2, 6)), int(rng.integers(2, 14))
    ys = 1.75 * (n_b - 1) - 3.5 * np.arange(n_b) + rng.normal(0.0, 0.05, n_b)
    if seed % 7 == 3:
        ys[[0, 1]] = ys[[1, 0]]  # swapped boundaries
    if seed % 11 == 5:
        ys += 9.0  # the ego lane far from the ego
    x = np.sort(rng.uniform(-10.0, 100.0, n))
    heading = rng.normal(0.0, 0.02)  # a slightly turned ego: every boundary rotated
    bounds = []
    for y in ys:
        yy = y + 0.01 * rng.normal(size=n)
        xr, yr = x * np.cos(heading) - yy * np.sin(heading), x * np.sin(heading) + yy * np.cos(heading)
        keep = len(xr) - int(rng.integers(0, len(xr) - 1)) if ragged else len(xr)  # clipped far ends
        bounds.append(tuple(zip(xr[:keep].tolist(), yr[:keep].tolist())))
    if seed % 17 == 8:
        bounds[1] = tuple((px, py - 8.0) for px, py in bounds[1])  # crosses boundary 2
    return LaneEstimate(tuple(bounds), int(rng.integers(0, n_b - 1)))


@pytest.mark.parametrize("ragged", [False, True])
@pytest.mark.parametrize("seed", range(60))
def test_one_call_build_equals_the_per_lane_build(seed, ragged):
    lanes = _estimate(seed, ragged)
    assert _usable_boundaries(lanes) is not None  # the one-call path is the one tested
    assert_build_equals_per_lane(lanes)


@pytest.mark.parametrize("bad, match", [
    (lambda b: (b[0], tuple((x, float("nan")) for x, _ in b[1])) + b[2:], "boundary 1 has non-finite points"),
    (lambda b: (b[0][:1],) + b[1:], "boundary 0 must be an"),
])
def test_bad_equal_length_input_keeps_the_checked_error(bad, match):
    lanes = _estimate(0)
    lanes = LaneEstimate(bad(lanes.boundaries), lanes.ego_lane)
    with pytest.raises(LaneError, match=match):
        _build_lane_polygons(lanes, 1.0)
