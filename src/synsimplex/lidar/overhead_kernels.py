"""The per-column overhead proof (lidar/overhead.py's module docstring) for every candidate part of a
frame in one numba call (issue 19: the nuScenes sweep asks ~36 parts per frame, a few columns each,
and the per-part numpy calls cost ~2.5 ms a frame).

:func:`worst_columns` returns, per part, only *which* column decides its verdict and that column's
measured inputs (lowest return height, near / far distance, beam below and its return); the verdict
itself is then :func:`~synsimplex.lidar.overhead.overhead_clearance` of those inputs, the plain
function, so flag, bound and reason are the plain form's. The arithmetic follows
``overhead._part_overhead`` operation for operation: horizontal ranges are the caller's float32
``np.hypot`` values, the walk down a column compares them in float32 as numpy does with a Python
float beside a float32 scalar (NEP 50), ``min`` / ``max`` replace only on a strict ``<`` / ``>`` as
Python's do, and ``tan`` of each beam is the caller's ``math.tan``. Any non-finite value read marks
the part for the plain form (its exact error).
"""

from __future__ import annotations

import numpy as np

from synsimplex.jit import kernel


@kernel
def _column_minmax(rows, cols, i, end, k, c, rho, xyz):
    """(next index, r_low, near, far, z_min, finite) of the pixels i.. of column c (slot k)."""
    r_low = rows[i]
    near = rho[r_low, k]
    far = near
    z_min = xyz[r_low, c, 2]
    finite = True
    j = i
    while j < end and cols[j] == c:
        r = rows[j]
        v, z = rho[r, k], xyz[r, c, 2]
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
def worst_columns(first, last, rows, cols, slot, rho, xyz, range_m, incl, tan_incl, h, required, same_part_m):
    """Per part p (pixels ``first[p]:last[p]`` of ``rows``/``cols``, grouped by column in
    ascending order): ``plain[p]`` (a non-finite value: use the plain form), ``fl[p]`` = (z_low,
    near, far, beam-below range) in m, float64, and ``ix[p]`` = (column, beam below or −1, 1 if the
    beam below has a return else 0) of the column whose verdict is the part's: the first column
    that is not proven overhead, else the lowest bound (the first of equals). ``rho`` (R, K) float32
    horizontal ranges of the image columns ``slot`` maps to; ``xyz`` (R, C, 3) float32."""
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
            k = slot[c]
            i, r_low, near32, far32, z32, finite = _column_minmax(rows, cols, i, end, k, c, rho, xyz)
            near, far, z_low = np.float64(near32), np.float64(far32), np.float64(z32) + h
            while finite and r_low + 1 < n_beams and range_m[r_low + 1, c] > 0.0:
                v, z = rho[r_low + 1, k], xyz[r_low + 1, c, 2]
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
                below_rho, has_rho = np.float64(rho[below, k]), 1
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


__all__ = ["worst_columns"]
