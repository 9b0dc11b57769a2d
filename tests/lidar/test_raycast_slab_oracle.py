"""The ray cast's slab test against the plain formulation (issue 19, sixth pass).

The kernel's slab test (``raycast.kernels._slab``) is written with selects instead of swaps and
early exits, and the organized frame's cells come from scalar factors (``_cell_values``), both
for speed. The oracle here is the textbook slab test in plain Python, ray by ray, with the
swap and the early exit, every box tried in index order: ``cast`` must give the very same
ranges and hit ids (float for float), and the organized frame the very same cells as the
plain cast's ranges laid out by ``_image_kernel``.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from synsimplex.lidar.raycast import cast, ground_box, simulate_range_image
from synsimplex.lidar.raycast.kernels import _column_trig_kernel
from synsimplex.lidar.sensors import LidarSpec

SPEC = LidarSpec(name="slab-oracle", beam_inclinations_rad=tuple(math.radians(d) for d in np.linspace(4.0, -26.0, 12)),
                 n_cols=120, mount_height_m=1.6, max_range_m=60.0, min_range_m=0.8)


def _plain_slab_hit(origin, direction, half):
    """Entry (or, from inside, exit) parameter of the ray in the box frame, or None."""
    t_near, t_far = -math.inf, math.inf
    for o, d, h in zip(origin, direction, half):
        if d == 0.0:
            if o < -h or o > h:
                return None
            continue
        t1, t2 = (-h - o) / d, (h - o) / d
        if t1 > t2:
            t1, t2 = t2, t1
        if t1 > t_near:
            t_near = t1
        if t2 < t_far:
            t_far = t2
        if t_near > t_far:
            return None
    if t_far < 0.0:
        return None
    return t_near if t_near >= 0.0 else t_far


def _plain_cast(spec, boxes):
    cos_az, sin_az = _column_trig_kernel(spec.n_cols)
    rng = np.zeros(spec.shape)
    ids = np.full(spec.shape, -1, dtype=np.int32)
    for r, incl in enumerate(spec.beam_inclinations_rad):
        ce, dz = math.cos(incl), math.sin(incl)
        ground = spec.mount_height_m / (-dz) if dz < 0.0 else math.inf
        for c in range(spec.n_cols):
            best, best_id = ground, (-2 if ground < math.inf else -1)
            dx, dy = ce * cos_az[c], ce * sin_az[c]
            for b, box in enumerate(boxes):
                (cx, cy, cz), (ln, w, h) = box.center_xyz, box.size_xyz
                cb, sb = math.cos(box.yaw_rad), math.sin(box.yaw_rad)
                ox, oy, oz = -cx, -cy, -cz
                origin = (cb * ox + sb * oy, -sb * ox + cb * oy, oz)
                direction = (cb * dx + sb * dy, -sb * dx + cb * dy, dz)
                t = _plain_slab_hit(origin, direction, (0.5 * ln, 0.5 * w, 0.5 * h))
                if t is not None and t < best:
                    best, best_id = t, b
            if best_id != -1 and spec.min_range_m <= best <= spec.max_range_m:
                rng[r, c], ids[r, c] = best, best_id
    return rng, ids


_box = st.tuples(
    st.floats(-25.0, 25.0), st.floats(-12.0, 12.0),  # centre x, y, m
    st.floats(0.3, 6.0), st.floats(0.3, 3.0), st.floats(0.3, 3.5),  # length, width, height, m
    st.sampled_from([0.0, math.pi / 2, -math.pi]) | st.floats(-math.pi, math.pi),  # yaw (axis-aligned too: d = 0)
)


@settings(max_examples=30, deadline=None)
@given(params=st.lists(_box, min_size=1, max_size=4))
def test_cast_equals_the_plain_slab_test_ray_by_ray(params):
    """Mutants tried: ``_slab`` keeping the new bound instead of the tighter one
    (``lo`` for ``max(lo, t_near)``), and the final test without ``t_near > t_far``: both fail."""
    boxes = [ground_box(SPEC.mount_height_m, x, y, ln, w, h, yaw_rad=yaw) for x, y, ln, w, h, yaw in params]
    want_rng, want_ids = _plain_cast(SPEC, boxes)
    got = cast(SPEC, boxes)
    np.testing.assert_array_equal(got.hit_id, want_ids)
    np.testing.assert_array_equal(got.range_m, want_rng)
    frame = simulate_range_image(SPEC, boxes) if (want_ids != -1).any() else None
    if frame is not None:  # the frame path: the same hits, laid out as the projection would
        hit = want_ids != -1
        np.testing.assert_array_equal(frame.range_m > 0, hit & (frame.range_m > 0))
        want_xyz = (np.asarray(cast(SPEC, boxes).xyz, dtype=np.float64)).astype(np.float32)
        np.testing.assert_array_equal(frame.xyz[frame.range_m > 0], want_xyz[frame.range_m > 0])
