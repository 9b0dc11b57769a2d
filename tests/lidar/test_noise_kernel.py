"""lidar/noise_patterns.py: the noise kernel gives the numpy form's floats bit for bit (issue 19
third pass: a frame delta's columns; fifth pass: whole frames), on every pattern, both 64-beam
sensors, near and far boxes."""

from __future__ import annotations

import math

import numpy as np
import pytest


def _perturb_numpy(range_m, xyz, s_r, s_a, bound_m, angle_bound_rad):
    """The signed errors in numpy (noise_patterns._perturb before issue 19's fifth pass): the oracle."""
    valid = range_m > 0
    xyz = xyz.astype(np.float64)
    rho = np.hypot(xyz[..., 0], xyz[..., 1])
    incl = np.arctan2(xyz[..., 2], rho) + s_a * angle_bound_rad
    d_new = np.where(valid, np.maximum(range_m.astype(np.float64) + s_r * bound_m, 1e-3), 0.0)
    scale = np.where(rho > 0, d_new * np.cos(incl) / np.where(rho > 0, rho, 1.0), 0.0)
    out = np.stack([xyz[..., 0] * scale, xyz[..., 1] * scale, d_new * np.sin(incl)], axis=-1)
    out[~valid] = 0.0
    return d_new.astype(np.float32), out.astype(np.float32)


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
        want_r, want_xyz = _perturb_numpy(frame.range_m[:, cols], frame.xyz[:, cols], s_r[:, cols], s_a[:, cols],
                                    bound, angle)
        got_r = np.full(frame.shape, np.nan, dtype=np.float32)
        got_xyz = np.full(frame.shape + (3,), np.nan, dtype=np.float32)
        N._perturb_columns_kernel(frame.range_m, frame.xyz, s_r, s_a, cols, bound, angle, got_r, got_xyz)
        np.testing.assert_array_equal(got_r[:, cols].view(np.uint32), want_r.view(np.uint32))
        np.testing.assert_array_equal(got_xyz[:, cols].view(np.uint32), want_xyz.view(np.uint32))
        others = np.setdiff1d(np.arange(frame.shape[1]), cols)
        assert np.isnan(got_r[:, others]).all()  # nothing outside the columns written


@pytest.mark.parametrize("sensor", ["carla-64", "hdl64"])
def test_a_whole_frame_is_the_numpy_form_bit_for_bit(sensor):
    """_perturb (the kernel over every column) on whole frames with a box, empty cells, NaN and
    negative ranges: the numpy form's floats, and 0 in every cell without a return."""
    from synsimplex.lidar import noise_patterns as N
    from synsimplex.lidar.raycast import facing_box, simulate_range_image
    from synsimplex.lidar.sensors import get_sensor

    spec = get_sensor(sensor)
    frame = simulate_range_image(spec, [facing_box(spec.mount_height_m, 0.1, 9.0, 0.3, 4.5, 1.8, 1.4)])
    rng_m, xyz = frame.range_m.copy(), frame.xyz.copy()
    rng_m[3, :50], rng_m[5, 7], rng_m[6, 8] = np.nan, -1.0, 0.0
    for pattern in N.PATTERNS[::5]:
        s_r, s_a = N.pattern_signs(pattern, frame.shape)
        got = N._perturb(rng_m, xyz, s_r, s_a, 0.03, math.radians(0.05))
        want = _perturb_numpy(rng_m, xyz, s_r, s_a, 0.03, math.radians(0.05))
        for g, w in zip(got, want):
            assert g.dtype == w.dtype == np.float32
            np.testing.assert_array_equal(g.view(np.uint32), w.view(np.uint32))
        assert not got[0][~(rng_m > 0)].any() and not got[1][~(rng_m > 0)].any()
