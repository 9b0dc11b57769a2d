"""The lane-boundary fits computed for all boundaries at once (issue 19, sixth pass) against the
plain formulation, boundary by boundary (``LaneLines._fit_each``): float for float.

Mutants tried: the batched slope without the ``sxx > 1e-12`` guard's zero (``np.empty`` for
``b``), and the means divided by n - 1: both fail here."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from synsimplex.mission.lane_geometry import LaneLines
from synsimplex.mission.types import LaneEstimate

_coord = st.floats(-200.0, 200.0, allow_nan=False, allow_infinity=False)


@settings(max_examples=200, deadline=None)
@given(data=st.data(), n_boundaries=st.integers(2, 6),
       n_points=st.sampled_from([1, 2, 3, 7, 8, 9, 12, 16, 17, 41, 128, 129, 300]))
def test_batched_fit_equals_the_fit_of_each_boundary(data, n_boundaries, n_points):
    vertical = data.draw(st.booleans())  # every x equal: sxx = 0, slope 0
    boundaries = []
    for _ in range(n_boundaries):
        xs = data.draw(st.lists(_coord, min_size=n_points, max_size=n_points))
        if vertical:
            xs = [xs[0]] * n_points
        ys = data.draw(st.lists(_coord, min_size=n_points, max_size=n_points))
        boundaries.append(tuple(zip(xs, ys)))
    lanes = LaneEstimate(boundaries=tuple(boundaries), ego_lane=0)
    got, want = LaneLines._fit(lanes), LaneLines._fit_each(lanes)
    np.testing.assert_array_equal(got.a, want.a)
    np.testing.assert_array_equal(got.b, want.b)
    assert got.ego_lane == want.ego_lane and not got.a.flags.writeable and not got.b.flags.writeable


def test_boundaries_of_different_lengths_take_the_plain_path():
    lanes = LaneEstimate(boundaries=(((0.0, 1.0), (5.0, 1.5)), ((0.0, -2.0), (4.0, -2.0), (9.0, -2.1))), ego_lane=0)
    got, want = LaneLines._fit(lanes), LaneLines._fit_each(lanes)
    np.testing.assert_array_equal(got.a, want.a)
    np.testing.assert_array_equal(got.b, want.b)
