"""Bounded worst-case noise by sign pattern (lidar/noise_patterns.py): every return moved by
exactly ±σ along its ray and ±σ_a in inclination, the pattern's signs, and the frame delta kept."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest


def _frame(name="carla-64"):
    from synsimplex.lidar.raycast import facing_box, simulate_range_image
    from synsimplex.lidar.sensors import get_sensor

    spec = get_sensor(name)
    return simulate_range_image(spec, [facing_box(spec.mount_height_m, 0.0, 20.0, 0.0, 4.5, 1.8, 1.0)])


def test_every_return_moves_by_the_bounds_with_the_pattern_signs():
    from synsimplex.lidar.noise_patterns import PATTERNS, pattern_signs, with_patterned_noise

    frame = _frame()
    valid = frame.range_m > 0
    incl0 = np.arctan2(frame.xyz[..., 2], np.hypot(frame.xyz[..., 0], frame.xyz[..., 1]))
    az0 = np.arctan2(frame.xyz[..., 1], frame.xyz[..., 0])
    assert len(PATTERNS) == 24
    for pattern in ("near/down", "far/up", "rows/rows-inv", "checker/rows"):
        noisy = with_patterned_noise(frame, pattern, 0.02, math.radians(0.02))
        s_r, s_a = pattern_signs(pattern, frame.shape)
        dr = noisy.range_m.astype(np.float64) - frame.range_m
        assert np.allclose(dr[valid], 0.02 * s_r[valid], atol=2e-5)  # float32 ranges
        incl = np.arctan2(noisy.xyz[..., 2], np.hypot(noisy.xyz[..., 0], noisy.xyz[..., 1]))
        assert np.allclose((incl - incl0)[valid], math.radians(0.02) * s_a[valid], atol=2e-6)
        az = np.arctan2(noisy.xyz[..., 1], noisy.xyz[..., 0])
        assert np.allclose(az[valid], az0[valid], atol=1e-6)  # no azimuth error
        assert not noisy.range_m[~valid].any()  # empty cells stay empty
    # the signs: rows alternate per beam row, cols per column, checker both
    r, a = pattern_signs("rows/rows-inv", (4, 3))
    assert r[:, 0].tolist() == [-1, 1, -1, 1] and a[:, 0].tolist() == [1, -1, 1, -1] and (r == -a).all()
    r, _ = pattern_signs("checker/up", (2, 2))
    assert r.tolist() == [[1, -1], [-1, 1]]


def test_the_frame_delta_is_kept_against_the_noisy_base_cell_for_cell():
    from synsimplex.lidar.noise_patterns import with_stated_bounded_noise

    frame = _frame("hdl64")
    assert frame.delta is not None and frame.delta.holds_for(frame)
    for pattern in ("rows/rows-inv", "near/down"):
        fast, full = with_stated_bounded_noise(frame, pattern), with_stated_bounded_noise(replace(frame, delta=None), pattern)
        assert np.array_equal(fast.range_m, full.range_m) and np.array_equal(fast.xyz, full.xyz)
        assert fast.delta is not None and fast.delta.holds_for(fast) and full.delta is None


def test_every_pattern_leaves_the_empty_road_ground_and_healthy():
    # the noisy road must not read as an obstacle or a sick sensor (else the boundary world brakes for nothing)
    from synsimplex.lidar.ground import ground_mask
    from synsimplex.lidar.health import frame_health
    from synsimplex.lidar.noise_patterns import PATTERNS, with_stated_bounded_noise
    from synsimplex.lidar.raycast import simulate_range_image
    from synsimplex.lidar.sensors import get_sensor

    road = simulate_range_image(get_sensor("carla-64"), [])
    for pattern in PATTERNS:
        noisy = with_stated_bounded_noise(road, pattern)
        assert not (noisy.valid & ~ground_mask(noisy)).any(), pattern
        assert frame_health(noisy).ok, pattern


def test_bad_patterns_and_bounds_are_refused():
    from synsimplex.lidar.noise_patterns import NoisePatternError, with_patterned_noise, with_stated_bounded_noise
    from synsimplex.lidar.raycast import simulate

    frame = _frame()
    with pytest.raises(NoisePatternError, match="unknown noise pattern 'sideways/up'"):
        with_patterned_noise(frame, "sideways/up", 0.02, 0.0)
    with pytest.raises(NoisePatternError, match="bound_m must be finite and >= 0"):
        with_patterned_noise(frame, "near/up", -0.01, 0.0)
    with pytest.raises(NoisePatternError, match="needs an organized frame"):
        with_stated_bounded_noise(simulate(frame.spec, []), "near/up")
