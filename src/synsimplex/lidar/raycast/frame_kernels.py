"""The ray-caster's frame kernels: a noise-free organized frame in one call on reused arrays
(:func:`_frame_cast_kernel`) and the put-back of an earlier frame's cells (:func:`_restore_columns`).
Pure functions on arrays over the cast of :mod:`synsimplex.lidar.raycast.kernels`;
:mod:`synsimplex.lidar.raycast` hands them the frame pool's arrays (docs/design.md "Simulated LiDAR").
"""

from __future__ import annotations

from synsimplex.jit import kernel
import numpy as np

from synsimplex.lidar.raycast.kernels import _cast_rays, _changed_counts


@kernel
def _restore_columns(base_range, base_xyz, base_outcome, rng_img, xyz, outcome, columns, written):
    """Copy the box-free frame's cells back into the cells a frame's cast wrote: in ``columns[j]``
    the rows ``written[j, 0]`` to ``written[j, 1]`` (:func:`_cast_rays`)."""
    first = rng_img.shape[0]
    last = -1
    for j in range(columns.shape[0]):
        first = min(first, written[j, 0])
        last = max(last, written[j, 1])
    for r in range(first, last + 1):
        for j in range(columns.shape[0]):
            if r < written[j, 0] or r > written[j, 1]:
                continue
            c = columns[j]
            rng_img[r, c] = base_range[r, c]
            xyz[r, c, 0] = base_xyz[r, c, 0]
            xyz[r, c, 1] = base_xyz[r, c, 1]
            xyz[r, c, 2] = base_xyz[r, c, 2]
            outcome[r, c] = base_outcome[r, c]


@kernel
def _frame_cast_kernel(base_range, base_xyz, base_outcome, restore_columns, restore_written, incl, n_cols, boxes,
                       mount_height, use_ground, min_range, max_range, factors, image_limits, img_range, img_xyz,
                       img_outcome, column_trig):
    """A noise-free organized frame of ``boxes`` in one call, on arrays that hold the box-free
    frame (``base_*``) except in the cells ``restore_columns`` / ``restore_written`` (those an
    earlier frame's cast wrote; none for a fresh copy): :func:`_restore_columns` puts those back,
    :func:`_cast_rays` casts only the columns a box may cross (``only_box_columns``) and
    :func:`_changed_counts` gives the change of (returns, too close, too far) from the box-free
    frame's counts. Returns (cast columns, rows written, the three changes): the very calls
    ``simulate_range_image`` made one by one, without a dispatch and a Python round trip each."""
    _restore_columns(base_range, base_xyz, base_outcome, img_range, img_xyz, img_outcome, restore_columns,
                     restore_written)
    has_boxes = boxes.shape[0] > 0
    if not has_boxes:  # the box-free frame itself: nothing cast, no change
        return np.zeros(0, dtype=np.int64), np.zeros((0, 2), dtype=np.int64), 0, 0, 0
    # image and only_box_columns as a computed True, not the literal: a literal types another
    # specialisation of _cast_rays than the one the plain cast uses (one .nbc: tests/test_jit.py)
    columns, written = _cast_rays(incl, n_cols, boxes, mount_height, use_ground, min_range, max_range,
                                  np.zeros((0, 0)), np.zeros((0, 0), dtype=np.int32), has_boxes, factors,
                                  image_limits, img_range, img_xyz, img_outcome, has_boxes, column_trig)
    d_k, d_close, d_far = _changed_counts(base_outcome, img_outcome, columns, written)
    return columns, written, d_k, d_close, d_far
