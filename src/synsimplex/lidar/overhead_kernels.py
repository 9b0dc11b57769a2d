"""The per-column overhead proof (lidar/overhead.py's module docstring) for every candidate part of a
frame in two numba calls (issue 19: the nuScenes sweep asks ~36 parts per frame, a few columns each,
and the per-part numpy calls cost ~2.5 ms a frame).

:func:`part_pixels` finds every part's pixels in one pass over the labels, grouped by column.
:func:`worst_columns` returns, per part, only *which* column decides its verdict and that column's
measured inputs (lowest return height, near / far distance, beam below and its return); the verdict
itself is then :func:`~synsimplex.lidar.overhead.overhead_clearance` of those inputs, the plain
function, so flag, bound and reason are the plain form's. The arithmetic follows
``overhead._part_overhead`` operation for operation: horizontal ranges are float32 ``np.hypot``
(numba calls the C library's ``hypotf``, as numpy's float32 loop does; tested value for value), the walk down a column compares them in float32 as numpy does with a Python
float beside a float32 scalar (NEP 50), ``min`` / ``max`` replace only on a strict ``<`` / ``>`` as
Python's do, and ``tan`` of each beam is the caller's ``math.tan``. Any non-finite value read marks
the part for the plain form (its exact error).
"""

from __future__ import annotations

import numpy as np

from synsimplex.jit import kernel


@kernel
def part_pixels(labels, table, lo):
    """The pixels of each part, grouped by column (ascending), rows ascending within a column:
    part p = ``table[label − lo]`` (≥ 0; −1 or a label outside the table: no part) of a (R, C)
    integer ``labels`` image. Returns (rows, cols, first, last): part p's pixels are
    ``first[p]:last[p]``."""
    n_rows, n_cols = labels.shape
    n_parts = max(0, table.max() + 1) if table.shape[0] else 0
    count = np.zeros(n_parts, dtype=np.int64)
    for r in range(n_rows):
        for c in range(n_cols):
            k = labels[r, c] - lo
            if 0 <= k < table.shape[0] and table[k] >= 0:
                count[table[k]] += 1
    first = np.zeros(n_parts, dtype=np.int64)
    for p in range(1, n_parts):
        first[p] = first[p - 1] + count[p - 1]
    last = first.copy()
    rows = np.empty(count.sum(), dtype=np.int64)
    cols = np.empty(count.sum(), dtype=np.int64)
    for c in range(n_cols):  # column-major: each part's pixels come out grouped by column
        for r in range(n_rows):
            k = labels[r, c] - lo
            if 0 <= k < table.shape[0] and table[k] >= 0:
                p = table[k]
                rows[last[p]], cols[last[p]] = r, c
                last[p] += 1
    return rows, cols, first, last


@kernel(inline="always")
def _rho(xyz, r, c):
    """Horizontal range of cell (r, c), in the image's float type."""
    return np.hypot(xyz[r, c, 0], xyz[r, c, 1])


@kernel
def horizontal_ranges(xyz, rows, cols):
    """:func:`_rho` of cells (rows, cols) (the tests hold it to numpy's ``np.hypot``)."""
    out = np.empty(rows.shape[0], dtype=xyz.dtype)
    for i in range(rows.shape[0]):
        out[i] = _rho(xyz, rows[i], cols[i])
    return out


@kernel
def _column_minmax(rows, cols, i, end, c, xyz):
    """(next index, r_low, near, far, z_min, finite) of the pixels i.. of column c."""
    r_low = rows[i]
    near = _rho(xyz, r_low, c)
    far = near
    z_min = xyz[r_low, c, 2]
    finite = True
    j = i
    while j < end and cols[j] == c:
        r = rows[j]
        v, z = _rho(xyz, r, c), xyz[r, c, 2]
        if not (np.isfinite(v) and np.isfinite(z)):
            finite = False
        r_low = max(r_low, r)
        if v < near:
            near = v
        if v > far:
            far = v
        if z < z_min:
            z_min = z
        j += 1
    return j, r_low, near, far, z_min, finite


@kernel
def worst_columns(first, last, rows, cols, xyz, range_m, incl, tan_incl, h, required, same_part_m):
    """Per part p (pixels ``first[p]:last[p]`` of ``rows``/``cols``, grouped by column in
    ascending order): ``plain[p]`` (a non-finite value: use the plain form), ``fl[p]`` = (z_low,
    near, far, beam-below range) in m, float64, and ``ix[p]`` = (column, beam below or −1, 1 if the
    beam below has a return else 0) of the column whose verdict is the part's: the first column
    that is not proven overhead, else the lowest bound (the first of equals). ``xyz`` (R, C, 3)
    float32."""
    n_parts = first.shape[0]
    n_beams = range_m.shape[0]
    plain = np.zeros(n_parts, dtype=np.bool_)
    fl = np.zeros((n_parts, 4))
    ix = np.full((n_parts, 3), -1, dtype=np.int64)
    for p in range(n_parts):
        i, end = first[p], last[p]
        have, worst_u = False, 0.0
        while i < end:
            c = cols[i]
            i, r_low, near32, far32, z32, finite = _column_minmax(rows, cols, i, end, c, xyz)
            near, far, z_low = np.float64(near32), np.float64(far32), np.float64(z32) + h
            while finite and r_low + 1 < n_beams and range_m[r_low + 1, c] > 0.0:
                v, z = _rho(xyz, r_low + 1, c), xyz[r_low + 1, c, 2]
                if not (np.isfinite(v) and np.isfinite(z)):
                    finite = False
                    break
                if not (np.float32(near - same_part_m) <= v and v <= np.float32(far + same_part_m)):
                    break
                r_low += 1
                if np.float64(v) < near:
                    near = np.float64(v)
                if np.float64(v) > far:
                    far = np.float64(v)
                if np.float64(z) + h < z_low:
                    z_low = np.float64(z) + h
            below, below_rho, has_rho, ok, u = r_low + 1, 0.0, 0, False, -np.inf
            if below >= n_beams:
                below = -1
            elif range_m[below, c] > 0.0:
                below_rho, has_rho = np.float64(_rho(xyz, below, c)), 1
                if not np.isfinite(below_rho):
                    finite = False
                elif below_rho > far:
                    ray = h + (far if incl[below] < 0.0 else near) * tan_incl[below]
                    u = ray if ray < z_low else z_low
                    ok = u >= required
            if not finite:
                plain[p] = True
                break
            if not have or u < worst_u or not ok:
                have, worst_u = True, u
                fl[p, 0], fl[p, 1], fl[p, 2], fl[p, 3] = z_low, near, far, below_rho
                ix[p, 0], ix[p, 1], ix[p, 2] = c, below, has_rho
            if not ok:
                break
    return plain, fl, ix


__all__ = ["horizontal_ranges", "part_pixels", "worst_columns"]
