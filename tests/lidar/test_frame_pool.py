"""lidar/raycast/pool.py: a derived frame's arrays are reused only once nothing refers to them,
with the columns the last frame changed put back, so every frame equals a freshly copied one
(the pitched sensor's reported frame and the patterned noise, issue 19 third pass)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from synsimplex.lidar.raycast import pool


def _base() -> tuple[np.ndarray, np.ndarray]:
    rng = np.arange(4 * 6, dtype=np.float32).reshape(4, 6)
    xyz = np.arange(4 * 6 * 3, dtype=np.float32).reshape(4, 6, 3)
    for a in (rng, xyz):
        a.setflags(write=False)
    return rng, xyz


def _derive(base, cols, value):
    rng, xyz = pool.take("test", base)
    rng[:, cols], xyz[:, cols] = value, value
    for a in (rng, xyz):
        a.setflags(write=False)
    pool.keep("test", base, (rng, xyz), np.asarray(cols))
    return rng, xyz


def _two_frames():
    """A frame changed in columns 1, 2, released, then one changed in column 4: (base, the first
    frame's range array id, the second frame)."""
    pool.clear()
    base = _base()
    first = _derive(base, [1, 2], -1.0)
    first_id = id(first[0])
    del first
    return base, first_id, _derive(base, [4], -2.0)


def test_released_arrays_are_reused_with_the_changed_columns_restored():
    base, first_id, second = _two_frames()
    if pool.CAN_REUSE:
        assert id(second[0]) == first_id  # nothing held the first frame: its arrays were reused
    want_rng = np.array(base[0])
    want_rng[:, 4] = -2.0
    np.testing.assert_array_equal(second[0], want_rng)  # columns 1, 2 restored from the base
    np.testing.assert_array_equal(second[1][:, [1, 2]], base[1][:, [1, 2]])


def test_held_arrays_or_views_are_never_overwritten():
    pool.clear()
    base = _base()
    held = _derive(base, [0], -1.0)
    view = _derive(base, [3], -3.0)[1][:, 3]  # only a view of the second frame is left
    third = _derive(base, [5], -5.0)
    assert third[0] is not held[0] and third[1] is not view.base
    assert (held[0][:, 0] == -1.0).all() and (view == -3.0).all()
    np.testing.assert_array_equal(held[0][:, 1:], base[0][:, 1:])


def test_other_base_objects_get_fresh_copies():
    pool.clear()
    base = _base()
    first = _derive(base, [1], -1.0)
    first_id = id(first[0])
    del first
    other = _base()  # equal values, other objects
    got = _derive(other, [2], -2.0)
    assert id(got[0]) != first_id
    np.testing.assert_array_equal(got[0][:, 1], other[0][:, 1])


@pytest.mark.parametrize("stage", ["noise", "pitch"])
def test_a_stream_of_derived_frames_equals_fresh_ones(stage):
    """Frames of a moving box through the noise pattern or the pitched report, each released
    before the next (the pool reuses its arrays), equal the same frames made on an empty pool."""
    from synsimplex.lidar.noise_patterns import with_stated_bounded_noise
    from synsimplex.lidar.raycast import facing_box, simulate_range_image
    from synsimplex.lidar.sensors import get_sensor
    from synsimplex.sim.lidar_pitch import as_reported, cast_spec

    spec = get_sensor("carla-64")
    pitch = math.radians(1.2)
    cast = cast_spec(spec, pitch) if stage == "pitch" else spec

    def derived(y_m: float):
        frame = simulate_range_image(cast, [facing_box(spec.mount_height_m, y_m, 18.0, 0.0, 4.5, 1.8, 1.0)])
        return as_reported(frame, spec, pitch) if stage == "pitch" else with_stated_bounded_noise(frame, "rows/rows-inv")

    got = []
    for y in (-3.0, -1.0, 0.5, 2.0, 4.0):
        out = derived(y)
        assert out.delta is not None and out.delta.holds_for(out)
        got.append((y, out.range_m.copy(), out.xyz.copy(), out.delta.columns.copy()))
        del out
    for y, rng, xyz, cols in got:
        pool.clear()
        fresh = derived(y)
        np.testing.assert_array_equal(rng, fresh.range_m)
        np.testing.assert_array_equal(xyz, fresh.xyz)
        np.testing.assert_array_equal(cols, fresh.delta.columns)


def test_without_exact_reference_counts_every_frame_is_a_fresh_copy(monkeypatch):
    """Where reference counts are not exact (not CPython, or free-threaded) nothing is reused."""
    monkeypatch.setattr(pool, "CAN_REUSE", False)
    base, first_id, second = _two_frames()
    assert id(second[0]) != first_id  # (the pool still holds the first arrays: their id is not reused)
    np.testing.assert_array_equal(second[0][:, [1, 2]], base[0][:, [1, 2]])
