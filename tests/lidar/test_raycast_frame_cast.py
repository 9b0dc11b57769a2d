"""The noise-free organized frame in one kernel call (issue 19, eighth pass: the loop).

``simulate_range_image`` builds a noise-free frame with ``raycast.frame_kernels._frame_cast_kernel``:
the cells an earlier frame's cast wrote put back in its reused arrays, the box columns cast, the
change of the counts, in one dispatch. The oracle is the point cloud of the same scene projected
into a frame (``project(simulate(...))``: another kernel, no frame reuse, counts from a full
pass): every frame of a sequence of scenes — each built in the arrays of one released before —
must have the projection's cells, point index and drop counts.

A second test sets the frame's range limits apart from the cast's, so that the too-close and
too-far counts change by their own amounts (with the sensor's own limits only float32 rounding
moves them), and checks the kernel's count changes against full counts (``_number_returns``) and
its cells against a whole-frame cast, frame after frame in the same arrays.

Mutants this catches (each tried by hand): the kernel not putting the earlier frame's cells back
(``_restore_columns`` left out); the too-close and too-far changes swapped; the returns' change
left out (``0`` instead of ``d_k``).
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from synsimplex.lidar.range_image import project
from synsimplex.lidar.raycast import _boxes_array, _frame_cast_constants, ground_box, simulate, simulate_range_image
from synsimplex.lidar.raycast.frame_kernels import _frame_cast_kernel
from synsimplex.lidar.raycast.kernels import _cast_rays, _number_returns
from synsimplex.lidar.sensors import get_sensor

_box = st.tuples(
    st.floats(-30.0, 30.0), st.floats(-15.0, 15.0),  # centre x, y, m
    st.floats(0.3, 6.0), st.floats(0.3, 3.0), st.floats(0.3, 3.5),  # length, width, height, m
    st.floats(-3.14, 3.14),  # yaw, rad
)


@settings(max_examples=30, deadline=None)
@given(sensor=st.sampled_from(["carla-64", "hdl64"]), min_range=st.sampled_from([None, 4.0]),
       scenes=st.lists(st.lists(_box, max_size=3), min_size=2, max_size=6))
def test_frames_cast_in_released_arrays_equal_the_projected_cloud(sensor, min_range, scenes):
    spec = get_sensor(sensor)
    if min_range is not None:  # returns too close: the too-close count changes with the boxes
        spec = spec.with_(min_range_m=min_range)
    H = spec.mount_height_m
    for params in scenes:
        boxes = [ground_box(H, x, y, ln, w, h, yaw_rad=yaw) for x, y, ln, w, h, yaw in params]
        cloud = simulate(spec, boxes)
        if len(cloud) == 0:  # (the empty sweep's error: test_frame_point_index.py)
            continue
        frame, want = simulate_range_image(spec, boxes), project(cloud, spec)
        assert frame.dropped == want.dropped
        np.testing.assert_array_equal(frame.range_m, want.range_m)
        np.testing.assert_array_equal(frame.xyz, want.xyz)
        np.testing.assert_array_equal(frame.point_index, want.point_index)
        del frame  # released: the next frame is built in its arrays


def test_a_box_free_frame_after_a_frame_with_boxes_is_the_box_free_frame():
    spec = get_sensor("hdl64")
    H = spec.mount_height_m
    near = simulate_range_image(spec, [ground_box(H, 6.0, 0.5, 4.5, 2.0, 1.6)])
    assert len(near.delta.columns) > 0
    del near
    empty = simulate_range_image(spec, [])
    want = project(simulate(spec, []), spec)
    np.testing.assert_array_equal(empty.range_m, want.range_m)
    np.testing.assert_array_equal(empty.xyz, want.xyz)
    assert empty.dropped == want.dropped and len(empty.delta.columns) == 0


def _full_cast(constants, box_arr):
    """A whole frame cast (every column, every row; ``only_box_columns`` off) and its full count."""
    incl, n_cols, mount, ground, min_r, max_r, factors, limits, trig = constants
    rng = np.zeros((len(incl), n_cols), np.float32)
    xyz = np.zeros((len(incl), n_cols, 3), np.float32)
    outcome = np.zeros((len(incl), n_cols), np.int8)
    _cast_rays(incl, n_cols, box_arr, mount, ground, min_r, max_r, np.zeros((0, 0)), np.zeros((0, 0), np.int32),
               True, factors, limits, rng, xyz, outcome, False, trig)
    counts = tuple(int(v) for v in _number_returns(outcome, np.empty(outcome.shape, np.int32)))
    return rng, xyz, outcome, counts


@settings(max_examples=25, deadline=None)
@given(scenes=st.lists(st.lists(_box, min_size=1, max_size=3), min_size=1, max_size=4),
       limits=st.tuples(st.floats(0.5, 12.0), st.floats(15.0, 60.0)))
def test_the_kernel_s_count_changes_equal_full_counts(scenes, limits):
    """The frame's range limits set apart from the cast's (so that many returns are too close or
    too far, each count changing by its own amount): in the same arrays frame after frame, the
    kernel's changes of (returns, too close, too far) are the full counts' differences and the
    cells those of a whole-frame cast."""
    spec = get_sensor("carla-64")
    constants = _frame_cast_constants(spec, True)[:7] + (limits,) + _frame_cast_constants(spec, True)[8:]
    incl, n_cols, mount, ground, min_r, max_r, factors, lims, trig = constants
    base_rng, base_xyz, base_outcome, base_counts = _full_cast(constants, np.zeros((0, 7)))
    rng, xyz, outcome = base_rng.copy(), base_xyz.copy(), base_outcome.copy()
    restore = (np.zeros(0, np.int64), np.zeros((0, 2), np.int64))
    for params in scenes:
        boxes = _boxes_array([ground_box(spec.mount_height_m, x, y, ln, w, h, yaw_rad=yaw)
                              for x, y, ln, w, h, yaw in params])
        cols, written, *changes = _frame_cast_kernel(base_rng, base_xyz, base_outcome, *restore, incl, n_cols, boxes,
                                                     mount, ground, min_r, max_r, factors, lims, rng, xyz, outcome,
                                                     trig)
        want_rng, want_xyz, want_outcome, want_counts = _full_cast(constants, boxes)
        assert tuple(int(v) for v in changes) == tuple(w - b for w, b in zip(want_counts, base_counts))
        np.testing.assert_array_equal(outcome, want_outcome)
        np.testing.assert_array_equal(rng, want_rng)
        np.testing.assert_array_equal(xyz, want_xyz)
        restore = (cols, written)
