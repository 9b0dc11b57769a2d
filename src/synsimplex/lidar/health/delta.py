"""The frame-health kernel of a FrameDelta frame (issue 19, fifth to seventh pass): the numbers
of :func:`~synsimplex.lidar.health.kernels.frame_pass` from the base's results, with only the
changed columns redone (docs/safety.md "Sensor health"; docs/benchmarks.md "Frame health").

:func:`delta_pass` walks the delta's columns shallow beam to steep, judges again (:func:`_cell`)
only the cells whose return is not the base's, and finds the noise median from the base's sorted
pairs when the changes leave it in place. Pure functions on arrays; the packed tables are the
monitor's (:mod:`synsimplex.lidar.health.kernels` gives their layout).
"""

from __future__ import annotations

import math

import numpy as np

from synsimplex.jit import kernel
from synsimplex.lidar.health.kernels import (
    _IEEE, BIT_BEYOND, BIT_GROUND_HIGH, BIT_SUPPORTED, BIT_SUPPORTED_VALID, BIT_VALID, COUNT_BEYOND, COUNT_GROUND_HIGH,
    COUNT_SUPPORTED, COUNT_SUPPORTED_VALID, COUNT_VALID, F_ADDED, F_DIFFS, F_PAIRS, F_REMOVED, F_SEG_COS, I_CELL_COLS,
    I_CELL_ROWS, I_CHANGED, I_COL_CELLS, I_COL_SEGS, I_COL_START, I_COL_VALID, I_COUNTS, I_SEG_MUST, I_SEG_ROW,
    I_SEG_START, I_WALK_COLS, I_WALK_K, MIN_NOISE_PAIRS, MAD_TO_SIGMA, N_COUNTS, S_COS_G, S_HEIGHT, S_MAX_OFF_SHARE,
    S_MAX_RANGE, S_MIN_BEAM_SHARE, S_NOISE, S_SIN_G, WEDGE_RELATIVE_SLACK, _fseg, _iseg, _noise, count_beam_faults,
    dark_run, frame_pass, plane_range,
)

#: a FrameDelta whose columns hold more than this share of the corridor cells takes the full pass:
#: per changed cell the delta pass costs ~1.5× the full pass per cell, and in the in-envelope
#: campaign's frames a delta over > 80 % of the cells changed 51–96 % of them (one over 60–80 %:
#: 23–51 %; docs/benchmarks.md "Frame health, fifth pass"); since the full pass runs on vectors
#: (seventh pass) it is also the faster over 70–80 % (eighth pass: 141 vs 95 µs, the same frames
#: at load 2.7, the two in alternating order; 60–70 %: even)
DELTA_SHARE_MAX = 0.7

@kernel(inline="always")
def _cell(rng32, xyz, ground, use_ground, r, c, must, reach, height_m, sin_g, cos_g, noise_m, rho_above_c):
    """One corridor cell's bits (BIT_*) and the horizontal range of its return (inf: none), given
    its range (``rng32`` = range_m[r, c]) and the nearest return ρ of the shallower beams in its
    column (``rho_above_c``)."""
    supported = rho_above_c <= reach
    bits = BIT_SUPPORTED if supported else 0
    rng = np.float64(rng32)
    if not (rng > 0.0 and math.isfinite(rng)):
        return bits, math.inf
    bits |= BIT_VALID
    if supported:
        bits |= BIT_SUPPORTED_VALID
    x = np.float64(xyz[r, c, 0])
    y = np.float64(xyz[r, c, 1])
    rho = math.sqrt(x * x + y * y)
    if must:
        sin_t = np.float64(xyz[r, c, 2]) / rng  # the cell value is the return's 3-D range
        cos_t = rho / rng
        slack = noise_m + WEDGE_RELATIVE_SLACK * rng
        # the far plane at the perpendicular distance H (a pitched sensor's road; road_model.ground_range_interval)
        if rng > plane_range(height_m / cos_g, -sin_g, cos_g, sin_t, cos_t) + slack:
            bits |= BIT_BEYOND
        if use_ground and ground[r, c] and rng < plane_range(height_m, sin_g, cos_g, sin_t, cos_t) - slack:
            bits |= BIT_GROUND_HIGH
    return bits, rho


@kernel(inline="always")
def _pair(range_m, r, c, c_prev):
    """|Δr| between the returns of row ``r`` in columns ``c`` and ``c_prev``, NaN unless both
    cells hold a return (a range > 0 and finite, as :func:`_cell`'s BIT_VALID)."""
    a = np.float64(range_m[r, c])
    b = np.float64(range_m[r, c_prev])
    if a > 0.0 and b > 0.0 and math.isfinite(a) and math.isfinite(b):
        return abs(a - b)
    return math.nan


@kernel(inline="always")
def _rank_in_changed(base_sorted, removed, n_removed, added, n_added, k):
    """The k-th smallest (0-based) of the multiset base_sorted − removed[:n_removed] + added[:n_added]
    when it is the base's own k-th smallest value (the common case: a few changed pairs among many
    equal ones), found by counting; NaN when it is not (the caller then selects over all pairs)."""
    n = base_sorted.shape[0]
    if n == 0:
        return math.nan
    v = base_sorted[min(max(k, 0), n - 1)]
    less = np.searchsorted(base_sorted, v, side="left")
    upto = np.searchsorted(base_sorted, v, side="right")
    for j in range(n_removed):
        if removed[j] < v:
            less -= 1
        if removed[j] <= v:
            upto -= 1
    for j in range(n_added):
        if added[j] < v:
            less += 1
        if added[j] <= v:
            upto += 1
    if less <= k < upto:
        return v
    return math.nan


@kernel(inline="always")
def _changed_noise(base_pairs, base_sorted, n_changed, changed, removed, n_removed, added, n_added, pairs, diffs):
    """The noise σ (m; −1 with too few pairs) of the base's pairs with ``changed[:n_changed]`` (cell
    indices) now holding ``pairs[changed]`` — of which ``removed`` are the base values that left and
    ``added`` the new ones (NaN: none, in neither list): from the base's sorted pairs when the
    median's order statistics stay base values, else a selection over all current pairs (``diffs``
    scratch). The same median either way: an order statistic is one value, however it is found."""
    n_pairs = base_sorted.shape[0] - n_removed + n_added
    if n_pairs < MIN_NOISE_PAIRS:
        return n_pairs, -1.0
    median = _rank_in_changed(base_sorted, removed, n_removed, added, n_added, n_pairs // 2)
    if n_pairs % 2 == 0 and median == median:
        median = 0.5 * (_rank_in_changed(base_sorted, removed, n_removed, added, n_added, n_pairs // 2 - 1) + median)
    if median == median:
        return n_pairs, median * MAD_TO_SIGMA
    current = base_pairs.copy()
    for q in range(n_changed):
        current[changed[q]] = pairs[changed[q]]
    n = 0
    for i in range(current.shape[0]):
        if current[i] == current[i]:
            diffs[n] = current[i]
            n += 1
    return n_pairs, _noise(diffs, n)


@kernel(inline="always")
def _same_return(rng32, xyz, r, c, walk, q):
    """Cell (r, c), range ``rng32``, holds the base's return, which is entry ``q`` of the base's
    returns in column-walk order (``walk`` (n_cells, 4): range, x, y, z; NaN anywhere: not the
    same, judged again)."""
    return (rng32 == walk[q, 0] and xyz[r, c, 0] == walk[q, 1] and xyz[r, c, 1] == walk[q, 2]
            and xyz[r, c, 2] == walk[q, 3])


@kernel(inline="always")
def _recount(counts, col_valid, s, c, old, new):
    """Move corridor cell bits ``old`` → ``new`` (beam segment ``s``, column ``c``) in the counts."""
    k = s * N_COUNTS
    counts[k + COUNT_VALID] += (new & BIT_VALID) - (old & BIT_VALID)
    counts[k + COUNT_BEYOND] += ((new & BIT_BEYOND) - (old & BIT_BEYOND)) >> 1
    counts[k + COUNT_GROUND_HIGH] += ((new & BIT_GROUND_HIGH) - (old & BIT_GROUND_HIGH)) >> 2
    counts[k + COUNT_SUPPORTED] += ((new & BIT_SUPPORTED) - (old & BIT_SUPPORTED)) >> 3
    counts[k + COUNT_SUPPORTED_VALID] += ((new & BIT_SUPPORTED_VALID) - (old & BIT_SUPPORTED_VALID)) >> 4
    col_valid[c] += (new & BIT_VALID) - (old & BIT_VALID)


@kernel(inline="always")
def _redo_pairs(range_m, cell_rows, cell_cols, base_pairs, changed, n_changed, pairs, removed, added):
    """The pairs ``changed[:n_changed]`` (distinct cell indices, each with the cell before it on
    its beam) redone: ``pairs`` gets the new values, ``removed`` / ``added`` the base values that
    left and the new ones (NaN: none). Returns the (removed, added) counts."""
    n_removed = n_added = 0
    for q in range(n_changed):
        j = changed[q]
        d = _pair(range_m, cell_rows[j], cell_cols[j], cell_cols[j - 1])
        was = base_pairs[j]
        pairs[j] = d
        if d == was or (d != d and was != was):
            continue
        if was == was:
            removed[n_removed] = was
            n_removed += 1
        if d == d:
            added[n_added] = d
            n_added += 1
    return n_removed, n_added


@kernel(inline="always")
def _mark(marked, changed, n_changed, j):
    """Add pair ``j`` to ``changed`` once (``marked`` flags the listed ones)."""
    if marked[j]:
        return n_changed
    marked[j] = 1
    changed[n_changed] = j
    return n_changed + 1


@kernel(error_model=_IEEE)
def delta_pass(range_m, xyz, ground, use_ground, columns, tab_i, tab_f, tab_u8, base_i, base_f, base_walk):
    """:func:`frame_pass`'s numbers for a frame equal to its FrameDelta base outside the frame
    columns ``columns`` (strictly increasing), from the base's results: ``base_walk``
    (n_cells, 4) float32 per cell in column-walk order (I_COL_CELLS' order: each column's cells,
    shallow beam to steep) its return (range, x, y, z) — a compact copy, read in order (the base
    frame itself is not in the cache when the frame comes: issue 19, sixth pass) —; ``base_i``
    (int64): the base's counts (flat), valid cells per column, and per cell in column-walk order
    its bits; ``base_f`` (float64): per cell its pair, per cell in column-walk order its ρ, then
    its non-NaN pairs sorted. A cell's bits depend only on its column (its own return and the
    shallower beams' there), its pair on its own and the previous cell's range: only the cells of
    ``columns`` (I_COL_START (n_cols + 1,) into I_COL_CELLS / I_COL_SEGS: each column's cells and
    their beam segments, shallow to steep) are looked at, and of those only the ones whose return
    differs from the base's are judged again (an unchanged one keeps its bits but the shallower
    beams' support). Writes the counts and valid cells per column as :func:`frame_pass` does;
    I_CHANGED, F_PAIRS, F_REMOVED, F_ADDED, F_DIFFS scratch, the marks (``tab_u8``'s second
    n_cells) 0 on entry and left so. Returns what :func:`frame_pass` returns, the same values;
    when ``columns`` hold more than DELTA_SHARE_MAX of the corridor cells it runs
    :func:`frame_pass` itself (the faster then: one kernel call per frame either way); valid cells
    −1 (nothing done) when ``columns`` is not a strictly increasing list of the frame's columns
    (the caller then takes the full pass)."""
    col_start, col_valid = _iseg(tab_i, I_COL_START), _iseg(tab_i, I_COL_VALID)
    n_cols = col_valid.shape[0]
    n_cells = tab_i[2 + I_CELL_COLS] - tab_i[1 + I_CELL_COLS]
    n_looked = 0
    for k in range(columns.shape[0]):
        if not (0 <= columns[k] < n_cols and (k == 0 or columns[k] > columns[k - 1])):
            return -1, 0, -1.0, 0, 0  # the caller takes the full pass
        n_looked += col_start[columns[k] + 1] - col_start[columns[k]]
    if n_looked > DELTA_SHARE_MAX * n_cells:  # most cells to redo: the full pass is faster
        return frame_pass(range_m, xyz, ground, use_ground, False, tab_i, tab_f, tab_u8)
    cell_cols, seg_start, seg_row = _iseg(tab_i, I_CELL_COLS), _iseg(tab_i, I_SEG_START), _iseg(tab_i, I_SEG_ROW)
    seg_must, counts, changed = _iseg(tab_i, I_SEG_MUST), _iseg(tab_i, I_COUNTS), _iseg(tab_i, I_CHANGED)
    col_cells, col_segs = _iseg(tab_i, I_COL_CELLS), _iseg(tab_i, I_COL_SEGS)
    seg_cos = _fseg(tab_i, tab_f, F_SEG_COS)
    max_range_m, height_m, noise_m = tab_f[S_MAX_RANGE], tab_f[S_HEIGHT], tab_f[S_NOISE]
    sin_g, cos_g = tab_f[S_SIN_G], tab_f[S_COS_G]
    marked = tab_u8[n_cells:]
    n_counts = counts.shape[0]
    base_counts, base_col_valid = base_i[:n_counts], base_i[n_counts:n_counts + n_cols]
    walk_bits = base_i[n_counts + n_cols:]
    base_pairs, walk_rhos, base_sorted = base_f[:n_cells], base_f[n_cells:2 * n_cells], base_f[2 * n_cells:]
    counts[:] = base_counts
    walk_cols = _iseg(tab_i, I_WALK_COLS)
    for j in range(walk_cols.shape[0]):  # (the corridor's columns: no other is read or written)
        col_valid[walk_cols[j]] = base_col_valid[walk_cols[j]]
    n_changed = 0
    keep = BIT_VALID | BIT_BEYOND | BIT_GROUND_HIGH
    for k in range(columns.shape[0]):
        c = columns[k]
        rho_above_c = math.inf
        for q in range(col_start[c], col_start[c + 1]):
            s = col_segs[q]
            r = seg_row[s]
            reach = max_range_m * seg_cos[s]
            old = walk_bits[q]
            rng32 = range_m[r, c]
            if _same_return(rng32, xyz, r, c, base_walk, q):
                # the base's judgement of this return (no mask makes it ground-high: FrameMonitor._base)
                b = old & keep
                if rho_above_c <= reach:
                    b |= BIT_SUPPORTED | ((old & BIT_VALID) * BIT_SUPPORTED_VALID)
                rho = walk_rhos[q]
            else:
                b, rho = _cell(rng32, xyz, ground, use_ground, r, c, seg_must[s], reach, height_m, sin_g, cos_g,
                               noise_m, rho_above_c)
                if not rng32 == base_walk[q, 0]:  # a new range: its pairs with the cells beside it
                    i = col_cells[q]  # (read here only: most cells keep their range)
                    if i > seg_start[s]:
                        n_changed = _mark(marked, changed, n_changed, i)
                    if i + 1 < seg_start[s + 1]:
                        n_changed = _mark(marked, changed, n_changed, i + 1)
            if rho < rho_above_c:
                rho_above_c = rho
            if b != old:
                _recount(counts, col_valid, s, c, old, b)
    for q in range(n_changed):
        marked[changed[q]] = 0
    pairs, removed, added = _fseg(tab_i, tab_f, F_PAIRS), _fseg(tab_i, tab_f, F_REMOVED), _fseg(tab_i, tab_f, F_ADDED)
    diffs = _fseg(tab_i, tab_f, F_DIFFS)
    n_removed, n_added = _redo_pairs(range_m, _iseg(tab_i, I_CELL_ROWS), cell_cols, base_pairs, changed, n_changed,
                                     pairs, removed, added)
    n_valid = 0
    for s in range(seg_start.shape[0] - 1):
        n_valid += counts[s * N_COUNTS + COUNT_VALID]
    n_pairs, noise = _changed_noise(base_pairs, base_sorted, n_changed, changed, removed, n_removed, added, n_added,
                                    pairs, diffs)
    return (n_valid, n_pairs, noise, dark_run(col_valid, _iseg(tab_i, I_WALK_COLS), _iseg(tab_i, I_WALK_K)),
            count_beam_faults(counts, seg_start, seg_must, tab_f[S_MIN_BEAM_SHARE], tab_f[S_MAX_OFF_SHARE], tab_i[0]))


__all__ = ["DELTA_SHARE_MAX", "delta_pass"]
