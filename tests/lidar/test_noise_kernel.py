"""lidar/noise_patterns.py: the frame-delta columns' noise kernel gives _perturb's floats bit for
bit (issue 19 third pass), on every pattern, both 64-beam sensors, near and far boxes."""

from __future__ import annotations

import math

import numpy as np
import pytest


@pytest.mark.parametrize("sensor", ["carla-64", "hdl64"])
def test_the_columns_kernel_is_perturb_bit_for_bit(sensor):
    from synsimplex.lidar import noise_patterns as N
    from synsimplex.lidar.raycast import facing_box, simulate_range_image
    from synsimplex.lidar.sensors import get_sensor

    spec = get_sensor(sensor)
    bound, angle = 0.02, math.radians(0.02)
    for k, pattern in enumerate(N.PATTERNS):
        frame = simulate_range_image(spec, [facing_box(spec.mount_height_m, 0.3 * (k % 5), 6.0 + 7.0 * (k % 6), 0.2,
                                                       4.5, 1.8, 1.0)])
        s_r, s_a = N.pattern_signs(pattern, frame.shape)
        cols = np.unique(np.concatenate([frame.delta.columns, np.arange(0, frame.shape[1], 97)])).astype(np.int64)
        want_r, want_xyz = N._perturb(frame.range_m[:, cols], frame.xyz[:, cols], s_r[:, cols], s_a[:, cols],
                                      bound, angle)
        got_r = np.full(frame.shape, np.nan, dtype=np.float32)
        got_xyz = np.full(frame.shape + (3,), np.nan, dtype=np.float32)
        N._perturb_columns_kernel(frame.range_m, frame.xyz, s_r, s_a, cols, bound, angle, got_r, got_xyz)
        np.testing.assert_array_equal(got_r[:, cols].view(np.uint32), want_r.view(np.uint32))
        np.testing.assert_array_equal(got_xyz[:, cols].view(np.uint32), want_xyz.view(np.uint32))
        others = np.setdiff1d(np.arange(frame.shape[1]), cols)
        assert np.isnan(got_r[:, others]).all()  # nothing outside the columns written
