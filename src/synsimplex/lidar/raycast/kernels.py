"""The ray-caster's numba kernels: ray directions, the per-box bearing table, the fused cast
(ranges and hit ids, or an organized frame's cells directly), the frame-cell writer and the
return numbering. Pure functions on arrays; :mod:`synsimplex.lidar.raycast` orchestrates them.

docs/design.md §"LiDAR safety perception" ("Simulated LiDAR"); the geometry and conventions are
those of :mod:`synsimplex.lidar.raycast`.
"""

from __future__ import annotations

import math
from functools import lru_cache

from synsimplex.jit import kernel
import numpy as np


@lru_cache(maxsize=16)
def _direction_factors(incl_rad: tuple[float, ...], n_cols: int) -> tuple[np.ndarray, ...]:
    """cos / sin of the beam inclinations and of the column-centre azimuths (read-only, cached):
    a ray's direction is (cos_incl·cos_az, cos_incl·sin_az, sin_incl)."""
    incl = np.asarray(incl_rad, dtype=np.float64)
    az = (np.arange(n_cols) + 0.5) * (2.0 * math.pi / n_cols)
    out = (np.cos(incl), np.sin(incl), np.cos(az), np.sin(az))
    for a in out:
        a.setflags(write=False)
    return out


@lru_cache(maxsize=16)
def _directions(incl_rad: tuple[float, ...], n_cols: int) -> np.ndarray:
    ce, se, ca, sa = _direction_factors(incl_rad, n_cols)
    d = np.empty((ce.shape[0], n_cols, 3))
    d[..., 0] = ce[:, None] * ca[None, :]
    d[..., 1] = ce[:, None] * sa[None, :]
    d[..., 2] = np.broadcast_to(se[:, None], (ce.shape[0], n_cols))
    d.setflags(write=False)
    return d


@kernel
def _box_table(boxes: np.ndarray) -> np.ndarray:
    """Per box: cx, cy, cz, half length, half width, half height, cos yaw, sin yaw, azimuth of the
    centre, and the azimuth interval [lo, hi] around it (rad, relative to the centre's azimuth)
    that a ray must lie in to cross the footprint: the corners' extreme bearings when the sensor
    is outside the footprint (a convex footprint then spans less than π), else everything; and
    the interval of beam inclinations [lo, hi] (rad) that can reach the box (from the nearest and
    farthest horizontal distance of its footprint and its bottom and top; everything when the
    sensor is above or below the footprint)."""
    n = boxes.shape[0]
    out = np.empty((n, 13))
    for b in range(n):
        hl, hw, hh = 0.5 * boxes[b, 3], 0.5 * boxes[b, 4], 0.5 * boxes[b, 5]
        cx, cy = boxes[b, 0], boxes[b, 1]
        cb, sb = np.cos(boxes[b, 6]), np.sin(boxes[b, 6])
        out[b, 0] = cx
        out[b, 1] = cy
        out[b, 2] = boxes[b, 2]
        out[b, 3] = hl
        out[b, 4] = hw
        out[b, 5] = hh
        out[b, 6] = cb
        out[b, 7] = sb
        az_c = np.arctan2(cy, cx)
        out[b, 8] = az_c
        out[b, 9] = -4.0  # every bearing deviates from az_c by less than π < 4
        out[b, 10] = 4.0
        out[b, 11] = -4.0  # every inclination lies in [-π/2, π/2]
        out[b, 12] = 4.0
        # the sensor (origin) in the box frame; clearly outside the footprint: the corner bearings
        ox = -(cb * cx + sb * cy)
        oy = -(-sb * cx + cb * cy)
        if abs(ox) > hl * (1.0 + 1e-9) + 1e-9 or abs(oy) > hw * (1.0 + 1e-9) + 1e-9:
            lo = np.inf
            hi = -np.inf
            rho_max = 0.0
            for i in range(4):
                u = hl if i < 2 else -hl
                v = hw if i % 2 == 0 else -hw
                px = cx + cb * u - sb * v
                py = cy + sb * u + cb * v
                dev = (np.arctan2(py, px) - az_c + np.pi) % (2.0 * np.pi) - np.pi
                lo = min(lo, dev)
                hi = max(hi, dev)
                rho_max = max(rho_max, np.hypot(px, py))
            out[b, 9] = lo - 1e-9  # rounding of atan2 and the wrap is ~1e-15 rad
            out[b, 10] = hi + 1e-9
            # nearest footprint point: the origin's distance to the rectangle (> 0 outside it)
            rho_min = np.hypot(max(abs(ox) - hl, 0.0), max(abs(oy) - hw, 0.0))
            z_lo = boxes[b, 2] - hh
            z_hi = boxes[b, 2] + hh
            if rho_min > 0.0:
                e_lo = np.arctan2(z_lo, rho_min if z_lo < 0.0 else rho_max * (1.0 + 1e-9))
                e_hi = np.arctan2(z_hi, rho_min if z_hi > 0.0 else rho_max * (1.0 + 1e-9))
                out[b, 11] = e_lo - 1e-9
                out[b, 12] = e_hi + 1e-9
    return out


@kernel
def _column_trig_kernel(n_cols: int) -> tuple:
    """cos and sin of the column-centre azimuths (c + ½)·2π/n_cols, as the cast kernel computes
    them (numba's libm, which may differ from numpy's in the last bit: the cast keeps its own)."""
    dphi = 2.0 * np.pi / n_cols
    cos_az = np.empty(n_cols)
    sin_az = np.empty(n_cols)
    for c in range(n_cols):
        az = (c + 0.5) * dphi
        cos_az[c] = np.cos(az)
        sin_az[c] = np.sin(az)
    return cos_az, sin_az


@lru_cache(maxsize=16)
def _column_trig(n_cols: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_column_trig_kernel`, cached per column count (read-only)."""
    out = _column_trig_kernel(n_cols)
    for a in out:
        a.setflags(write=False)
    return out


_NO_RANGE = np.zeros((0, 0))  # placeholders for the fused kernel's unused range / id outputs
_NO_ID = np.zeros((0, 0), dtype=np.int32)


def _read_only(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


# placeholders for the frame-only arguments of a plain cast, typed exactly as the frame path passes
# them (read-only float64 factors, writable float32 / int8 frame arrays): both paths then share one
# compiled specialisation of the kernel
_NO_FACTORS = tuple(_read_only(np.zeros(0)) for _ in range(4))
_NO_COLUMN_TRIG = (_read_only(np.zeros(0)), _read_only(np.zeros(0)))
_NO_IMG_RANGE = np.zeros((0, 0), dtype=np.float32)
_NO_IMG_XYZ = np.zeros((0, 0, 3), dtype=np.float32)
_NO_IMG_OUTCOME = np.zeros((0, 0), dtype=np.int8)


#: the frame-only arguments of :func:`_cast_rays` for a plain cast (ranges and hit ids)
_PLAIN_CAST = (False, _NO_FACTORS, (0.0, 0.0), _NO_IMG_RANGE, _NO_IMG_XYZ, _NO_IMG_OUTCOME, False, _NO_COLUMN_TRIG)


def _cast_kernel(incl, n_cols, boxes, mount_height, use_ground, min_range, max_range, out_range, out_id,
                 *frame_args) -> np.ndarray:
    """:func:`_cast_rays` with every argument passed: the nine of a plain cast, then either
    nothing (the frame-only ones are filled with :data:`_PLAIN_CAST`) or all eight of a frame
    cast. Why not default arguments on the kernel itself: numba types an omitted array default
    by the ``id()`` of the array, which differs in every process, so the on-disk cache never
    matched and each run compiled the kernel again (issue 21; tests/test_jit.py checks that a
    second process loads it)."""
    if frame_args and len(frame_args) != len(_PLAIN_CAST):
        raise TypeError(f"_cast_kernel takes 9 or 17 arguments, got {9 + len(frame_args)}")
    return _cast_rays(incl, n_cols, boxes, mount_height, use_ground, min_range, max_range, out_range, out_id,
                      *(frame_args or _PLAIN_CAST))


#: a ray whose cell the cast leaves as it is (in :func:`_cast_rays`' per-row hit ids)
_SKIP = -3


@kernel(error_model="numpy")  # (every division's divisor is checked non-zero first: no ZeroDivisionError test)
def _cast_rays(
    incl: np.ndarray,
    n_cols: int,
    boxes: np.ndarray,
    mount_height: float,
    use_ground: bool,
    min_range: float,
    max_range: float,
    out_range: np.ndarray,
    out_id: np.ndarray,
    image: bool,
    factors: tuple,
    image_limits: tuple,
    img_range: np.ndarray,
    img_xyz: np.ndarray,
    img_outcome: np.ndarray,
    only_box_columns: bool,
    column_trig: tuple,
) -> np.ndarray:
    """Nearest hit per ray. boxes: (B, 7) rows cx, cy, cz, length, width, height, yaw.

    Writes out_range (R, C) (0 = no return) and out_id (R, C) (box index, -2 ground, -1 none).
    Per column only the boxes whose footprint's bearings cover the column's azimuth are tested.

    With ``image`` (a noise-free sweep) it writes the organized frame instead: each cell through
    :func:`_image_cell` exactly as :func:`_image_kernel` would from out_range, and its outcome
    code (numbered afterwards by :func:`_number_returns`); out_range / out_id are not written.
    ``only_box_columns``: only the columns some box may cross are cast; the others must already
    hold the frame of the scene without boxes (every column of that frame is the same cast).
    ``column_trig``: cos / sin of the column-centre azimuths from :func:`_column_trig_kernel`
    (computed once per column count; empty = computed here, the same way).
    Returns the cast columns (ascending) and, per cast column, the first and last row written
    (first > last: none). With ``image`` and ``only_box_columns`` only the cells of rays that
    meet a box are written: every other ray of the cast gives the box-free frame's cell, which
    the cell already holds.
    """
    n_rows = incl.shape[0]
    n_boxes = boxes.shape[0]
    table = _box_table(boxes)
    dphi = 2.0 * np.pi / n_cols
    if column_trig[0].shape[0] != n_cols:
        column_trig = _column_trig_kernel(n_cols)
    # per-beam cos/sin once (the same values the row loop would recompute for every column)
    cos_incl = np.empty(n_rows)
    sin_incl = np.empty(n_rows)
    for r in range(n_rows):
        cos_incl[r] = np.cos(incl[r])
        sin_incl[r] = np.sin(incl[r])
    # per column, the boxes whose footprint's bearings cover its azimuth (most columns have none);
    # per box only the columns around its bearing interval are tested (one spare column each
    # side against rounding of the index; the test itself is exact), boxes in index order
    cand = np.empty((n_cols, max(n_boxes, 1)), dtype=np.int64)
    n_cand = np.zeros(n_cols, dtype=np.int64)
    # the inclination interval of a column's candidate boxes (only_box_columns: rows outside it
    # cannot hit a box and keep the box-free frame's cell)
    col_incl_lo = np.full(n_cols, np.inf)
    col_incl_hi = np.full(n_cols, -np.inf)
    cos_az, sin_az = column_trig
    # the frame's own direction factors (numpy's trig, not the cast's) and range limits, bound once
    # here: unpacked per ray inside _image_cell they cost reference-count updates on every cell
    f_cos_incl, f_sin_incl, f_cos_az, f_sin_az = factors
    lim_lo, lim_hi = image_limits
    for b in range(n_boxes):
        first = int(np.floor((table[b, 8] + table[b, 9]) / dphi - 0.5)) - 1
        span = int(np.ceil((table[b, 10] - table[b, 9]) / dphi)) + 3
        for i in range(min(span, n_cols)):
            c = (first + i) % n_cols
            az = (c + 0.5) * dphi
            dev = (az - table[b, 8] + np.pi) % (2.0 * np.pi) - np.pi
            if table[b, 9] <= dev <= table[b, 10]:
                cand[c, n_cand[c]] = b
                n_cand[c] += 1
                col_incl_lo[c] = min(col_incl_lo[c], table[b, 11])
                col_incl_hi[c] = max(col_incl_hi[c], table[b, 12])
    # serial on purpose: one core already casts ~70 M rays/s, and a threaded kernel oversubscribes
    # the cores when tests or campaigns run in parallel processes. Row-major order: the writes
    # run along the output rows, and a row's ground range is one number.
    # the columns to cast: all, or (only_box_columns) those with a candidate box
    cast_cols = np.empty(n_cols, dtype=np.int64)
    n_cast = 0
    for c in range(n_cols):
        if not only_box_columns or n_cand[c] > 0:
            cast_cols[n_cast] = c
            n_cast += 1
    # per box, the sensor (every ray's origin) in the box frame, and (set per row below) the row's
    # z slab: the same numbers for every ray of the box / of the row, so computed once, not per ray
    n_b = max(n_boxes, 1)
    box_origin = np.empty((n_b, 3))
    for b in range(n_boxes):
        ox = -table[b, 0]
        oy = -table[b, 1]
        box_origin[b, 0] = table[b, 6] * ox + table[b, 7] * oy
        box_origin[b, 1] = -table[b, 7] * ox + table[b, 6] * oy
        box_origin[b, 2] = -table[b, 2]
    z_near = np.empty(n_b)
    z_far = np.empty(n_b)
    z_inside = np.empty(n_b, dtype=np.bool_)
    written = np.empty((n_cast, 2), dtype=np.int64)
    written[:, 0] = n_rows
    written[:, 1] = -1
    # per row, the nearest hit of every cast column's ray first (row_best, row_id; _SKIP: the cell
    # stands), then the cells written: two short loops, so that the long dependency chains of the
    # slab test (divisions) and of the cell (two square roots) of neighbouring rays overlap
    row_best = np.empty(max(n_cast, 1))
    row_id = np.empty(max(n_cast, 1), dtype=np.int64)
    for r in range(n_rows):
        ce = cos_incl[r]
        dz = sin_incl[r]
        ground = np.inf
        if use_ground and dz < 0.0:
            ground = mount_height / (-dz)
        for b in range(n_boxes):  # the z slab from an unbounded interval: its own [lo, hi] (_slab)
            z_near[b], z_far[b], z_inside[b] = _slab(box_origin[b, 2], dz, table[b, 5], -np.inf, np.inf)
        for j in range(n_cast):
            c = cast_cols[j]
            if only_box_columns and not (col_incl_lo[c] <= incl[r] <= col_incl_hi[c]):
                row_id[j] = _SKIP  # this beam passes every box of the column: the box-free cell stands
                continue
            best = ground
            best_id = -2 if ground < np.inf else -1
            dx = ce * cos_az[c]  # the ray direction (x, y); z is dz
            dy = ce * sin_az[c]
            for k in range(n_cand[c]):
                b = cand[c, k]
                cb = table[b, 6]
                sb = table[b, 7]
                # ray origin (per box) and direction in the box frame (origin at the box centre)
                lo_x = box_origin[b, 0]
                lo_y = box_origin[b, 1]
                ld_x = cb * dx + sb * dy
                ld_y = -sb * dx + cb * dy
                # the slab of each axis in turn (_slab); the parameter interval stays empty once empty
                t_near, t_far, inside_x = _slab(lo_x, ld_x, table[b, 3], -np.inf, np.inf)
                t_near, t_far, inside_y = _slab(lo_y, ld_y, table[b, 4], t_near, t_far)
                if not z_inside[b]:
                    continue
                # the row's z slab narrows the interval as _slab would (its lo / hi against t_near / t_far)
                t_near = z_near[b] if z_near[b] > t_near else t_near
                t_far = z_far[b] if z_far[b] < t_far else t_far
                if not (inside_x and inside_y) or t_near > t_far or t_far < 0.0:
                    continue
                # from inside a box the ray leaves it at t_far; a sensor inside a box sees its wall
                t_hit = t_near if t_near >= 0.0 else t_far
                if t_hit < best:
                    best = t_hit
                    best_id = b
            row_best[j] = best
            # only_box_columns: a ray that meets no box gives the box-free frame's cell (this very cast)
            row_id[j] = _SKIP if only_box_columns and best_id < 0 else best_id
        fc_incl = f_cos_incl[r] if image else 0.0
        fs_incl = f_sin_incl[r] if image else 0.0
        for j in range(n_cast):
            best_id = row_id[j]
            if best_id == _SKIP:
                continue
            c = cast_cols[j]
            best = row_best[j]
            hit = best_id != -1 and min_range <= best <= max_range
            if image:
                written[j, 0] = min(written[j, 0], r)
                written[j, 1] = r
                img_outcome[r, c] = _image_cell(r, c, best if hit else 0.0, hit, fc_incl, fs_incl,
                                                f_cos_az[c], f_sin_az[c], lim_lo, lim_hi, img_range, img_xyz)
            elif hit:
                out_range[r, c] = best
                out_id[r, c] = best_id
            else:
                out_range[r, c] = 0.0
                out_id[r, c] = -1
    return cast_cols[:n_cast], written


@kernel(inline="always")
def _slab(o, d, h, t_near, t_far):
    """One axis of the slab test: the ray o + t·d (box frame, along this axis) against
    [-h, h] narrows the parameter interval [t_near, t_far]; a ray parallel to the slab (d = 0)
    leaves it as it is and is ``inside`` only when o lies in the slab. Written as selects rather
    than swaps and early exits (the same values: no NaN arises for d ≠ 0), which spares the cast
    a mispredicted branch or two per ray; an interval once empty (t_near > t_far) stays empty."""
    if d == 0.0:
        return t_near, t_far, not (o < -h or o > h)
    t1 = (-h - o) / d
    t2 = (h - o) / d
    lo = t2 if t1 > t2 else t1
    hi = t1 if t1 > t2 else t2
    return (lo if lo > t_near else t_near), (hi if hi < t_far else t_far), True


#: outcome codes of an organized-frame cell (:func:`_image_cell`)
CELL_EMPTY, CELL_RETURN, CELL_TOO_CLOSE, CELL_TOO_FAR = 0, 1, 2, 3


@kernel(inline="always")
def _image_cell(r, c, rr, hit, cos_incl, sin_incl, cos_az, sin_az, lim_lo, lim_hi, img_range, img_xyz):
    """Write cell (r, c) of an organized frame from a hit at range ``rr`` (m) along the ray of
    direction factors cos / sin of its inclination and azimuth (:func:`_direction_factors`):
    the values of :func:`_cell_values`. Returns the cell's outcome code (CELL_*)."""
    outcome, rng, px, py, pz = _cell_values(rr, hit, cos_incl, sin_incl, cos_az, sin_az, lim_lo, lim_hi)
    img_range[r, c] = rng
    img_xyz[r, c, 0] = px
    img_xyz[r, c, 1] = py
    img_xyz[r, c, 2] = pz
    return outcome


@kernel(inline="always")
def _cell_values(rr, hit, cos_incl, sin_incl, cos_az, sin_az, lim_lo, lim_hi):
    """An organized frame's cell from a hit at range ``rr`` (m) along the ray of these direction
    factors: (outcome code CELL_*, float32 range, float32 x, y, z). The point is the float32 point
    along the ray, its 3-D range computed from that point exactly as the projection kernel does
    (float64 sums, float32 result), the range limits [lim_lo, lim_hi] (m) applied to that value;
    no return, or one the limits drop, is all zeros. Scalars in and out: no array is bound per
    cell (numba updates the reference count of every array bound to a new name)."""
    zero = np.float32(0.0)
    if not hit:
        return 0, zero, zero, zero, zero
    px = np.float32((cos_incl * cos_az) * rr)
    py = np.float32((cos_incl * sin_az) * rr)
    pz = np.float32(sin_incl * rr)
    x = np.float64(px)
    y = np.float64(py)
    z = np.float64(pz)
    rho = math.sqrt(x * x + y * y)
    r3 = math.sqrt(rho * rho + z * z)
    if r3 < lim_lo:
        return 2, zero, zero, zero, zero
    if r3 > lim_hi:
        return 3, zero, zero, zero, zero
    return 1, np.float32(r3), px, py, pz


@kernel
def _number_returns(outcome, index):
    """point_index of every written cell in :func:`simulate` order (row by row, column by column,
    counting every return, also those the range limits then drop); −1 elsewhere. Returns
    (returns, too close, too far)."""
    n_rows, n_cols = outcome.shape
    k = 0
    too_close = 0
    too_far = 0
    for r in range(n_rows):
        for c in range(n_cols):
            o = outcome[r, c]
            index[r, c] = k if o == 1 else -1
            if o != 0:
                k += 1
                if o == 2:
                    too_close += 1
                elif o == 3:
                    too_far += 1
    return k, too_close, too_far


@kernel(inline="always")
def _outcome_counts(o):
    """What one cell of outcome code ``o`` adds to (returns, too close, too far): 0 or 1 each
    (every written cell is a return, also those the range limits then drop: :func:`_number_returns`)."""
    return (1 if o != 0 else 0), (1 if o == 2 else 0), (1 if o == 3 else 0)


@kernel
def _changed_counts(base_outcome, outcome, columns, written):
    """How the counts :func:`_number_returns` makes over a whole frame (returns, too close, too
    far) change from ``base_outcome`` to ``outcome`` when they differ only in the cells a cast
    wrote: rows ``written[j, 0]`` to ``written[j, 1]`` of column ``columns[j]``
    (:func:`_cast_rays`). Returns the three differences (new − base)."""
    d_k = 0
    d_close = 0
    d_far = 0
    for j in range(columns.shape[0]):
        c = columns[j]
        for r in range(written[j, 0], written[j, 1] + 1):
            old_k, old_close, old_far = _outcome_counts(base_outcome[r, c])
            new_k, new_close, new_far = _outcome_counts(outcome[r, c])
            d_k += new_k - old_k
            d_close += new_close - old_close
            d_far += new_far - old_far
    return d_k, d_close, d_far


@kernel
def _gather_kernel(range_m: np.ndarray, hit_id: np.ndarray, dirs: np.ndarray, no_hit: int):
    """The returns of a cast, row by row then column by column (``np.nonzero`` order): float32
    points ``float32(direction · range)`` (the same products as ``RayCast.xyz``) and int32 rows."""
    n_rows, n_cols = hit_id.shape
    n = 0
    for r in range(n_rows):
        for c in range(n_cols):
            if hit_id[r, c] != no_hit:
                n += 1
    xyz = np.empty((n, 3), dtype=np.float32)
    rows = np.empty(n, dtype=np.int32)
    k = 0
    for r in range(n_rows):
        for c in range(n_cols):
            if hit_id[r, c] != no_hit:
                rr = range_m[r, c]
                xyz[k, 0] = np.float32(dirs[r, c, 0] * rr)
                xyz[k, 1] = np.float32(dirs[r, c, 1] * rr)
                xyz[k, 2] = np.float32(dirs[r, c, 2] * rr)
                rows[k] = r
                k += 1
    return xyz, rows


@kernel
def _image_kernel(range_m, hit_id, cos_incl, sin_incl, cos_az, sin_az, no_hit, min_range, max_range):
    """Range image of a cast (:func:`_image_cell` per cell, :func:`_number_returns`); also the
    number of returns and the too-close / too-far counts. The ray direction is rebuilt from its
    row and column factors with the very products :func:`beam_directions` holds (a fraction of
    the memory traffic of the (R, C, 3) table)."""
    n_rows, n_cols = hit_id.shape
    # every cell is written by _image_cell (empty ones with 0): no separate zero fill
    rng = np.empty((n_rows, n_cols), dtype=np.float32)
    img = np.empty((n_rows, n_cols, 3), dtype=np.float32)
    idx = np.empty((n_rows, n_cols), dtype=np.int32)
    outcome = np.empty((n_rows, n_cols), dtype=np.int8)
    for r in range(n_rows):
        for c in range(n_cols):
            outcome[r, c] = _image_cell(r, c, range_m[r, c], hit_id[r, c] != no_hit, cos_incl[r], sin_incl[r],
                                        cos_az[c], sin_az[c], min_range, max_range, rng, img)
    k, too_close, too_far = _number_returns(outcome, idx)
    return rng, img, idx, k, too_close, too_far
