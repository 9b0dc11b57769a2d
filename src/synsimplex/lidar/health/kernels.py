"""The frame-health kernels: one call per frame counts, per beam and corridor column, what the
conformance monitor needs and reduces it to the verdict's numbers (docs/safety.md "Sensor health";
issue 18, issue 19).

:func:`frame_pass` walks every corridor cell of a frame; :func:`delta_pass` starts from a FrameDelta
base's results and redoes only the changed columns, with the noise median found from the base's
sorted pairs when the changes leave it in place. Pure functions on arrays; the cell tables come
from :mod:`synsimplex.lidar.health.corridor`, the per-sensor tables of one call from
:mod:`synsimplex.lidar.health.monitor`.
"""

from __future__ import annotations

import math

import numpy as np

from synsimplex.jit import kernel

#: robust σ from the median absolute first difference of i.i.d. noise: σ = MAD(Δr)·1.4826/√2
MAD_TO_SIGMA = 1.4826 / math.sqrt(2.0)
#: fewer neighbour pairs than this: no noise estimate
MIN_NOISE_PAIRS = 20
#: relative slack of the wedge tests: frames hold float32 ranges and directions (≈ 6e-8 relative
#: rounding each) and the tilted-ray / tilted-plane equivalence differs by 1 − cos γ (≈ 1e-7 at
#: 0.03°); without it a return exactly at the stated noise bound reads "beyond" by a few µm
WEDGE_RELATIVE_SLACK = 1e-6
#: columns of the per-beam counts: valid returns, returns beyond the far plane, ground-labelled
#: returns above the near plane, cells a shallower beam's return supports, of those the valid ones
COUNT_VALID, COUNT_BEYOND, COUNT_GROUND_HIGH, COUNT_SUPPORTED, COUNT_SUPPORTED_VALID = 0, 1, 2, 3, 4
N_COUNTS = 5


@kernel(inline="always")
def plane_range(height_m, slope_sin, slope_cos, sin_t, cos_t):
    """Slant range (m) at which a ray of inclination θ (given by sin θ, cos θ) from height H meets
    the plane through (0, −H) with slope angle γ (sin γ, cos γ): H·cos γ / sin(γ − θ); inf where
    it never does. The kernel form of ``lidar.road_model.plane_hit_range`` (tests check they agree)."""
    s = slope_sin * cos_t - slope_cos * sin_t
    if s > 0.0:
        return height_m * slope_cos / s
    return math.inf


@kernel
def _select(a, k):
    """The k-th smallest value of ``a`` (reordered in place; Hoare's quickselect, O(n))."""
    lo = 0
    hi = a.shape[0] - 1
    while lo < hi:
        pivot = a[(lo + hi) // 2]
        i = lo
        j = hi
        while i <= j:
            while a[i] < pivot:
                i += 1
            while a[j] > pivot:
                j -= 1
            if i <= j:
                a[i], a[j] = a[j], a[i]
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            return a[k]
    return a[k]


@kernel
def _median(a):
    """The median of ``a`` as np.median gives it (mean of the two middle values for an even
    count), in O(n); ``a`` is reordered."""
    n = a.shape[0]
    upper = _select(a, n // 2)
    if n % 2 == 1:
        return upper
    lower = a[0]
    for i in range(n // 2):  # after the select, a[:n//2] holds the n//2 smallest: its max
        if a[i] > lower:
            lower = a[i]
    return 0.5 * (lower + upper)


#: a FrameDelta whose columns hold more than this share of the corridor cells takes the full pass:
#: per changed cell the delta pass costs ~1.5× the full pass per cell, and in the in-envelope
#: campaign's frames a delta over > 80 % of the cells changed 51–96 % of them (one over 60–80 %:
#: 23–51 %; docs/benchmarks.md "Frame health, fifth pass")
DELTA_SHARE_MAX = 0.8
#: per-cell result bits of :func:`frame_pass` / :func:`delta_pass`
BIT_VALID, BIT_BEYOND, BIT_GROUND_HIGH, BIT_SUPPORTED, BIT_SUPPORTED_VALID = 1, 2, 4, 8, 16

# The packed tables of one monitor (issue 19, seventh pass: numba's dispatch costs ~0.4 µs per array
# argument, and the kernels took 35 arrays). ``tab_i`` (int64) starts with a header: min_supported,
# then the N_INT + 1 bounds of its segments (absolute indices into ``tab_i``), then the N_FLOAT + 1
# bounds of ``tab_f``'s segments (absolute indices into ``tab_f``); ``tab_f`` (float64) starts with
# the F_SCALARS scalars. ``tab_u8`` holds the per-cell bits, the marks (n_cells each), then one
# beam's return bits (the longest beam's cells; F_BEAM_RHO their ρ, F_BEAM_RETURNS their range, x, y, z).
#: int64 segments of ``tab_i``: the corridor table, the column walk, then scratch (counts flat,
#: (n_beams_listed · N_COUNTS,); valid cells per column; changed pairs)
(I_CELL_COLS, I_SEG_START, I_SEG_ROW, I_SEG_MUST, I_WALK_COLS, I_WALK_K, I_CELL_ROWS, I_COL_START, I_COL_CELLS,
 I_COL_SEGS, I_COUNTS, I_COL_VALID, I_CHANGED) = range(13)
N_INT = 13
#: float64 segments of ``tab_f``: cos θ per beam, then scratch
F_SEG_COS, F_RHO_ABOVE, F_DIFFS, F_PAIRS, F_REMOVED, F_ADDED, F_RHOS, F_BEAM_RHO, F_BEAM_RETURNS = range(9)
N_FLOAT = 9
#: the scalars at the start of ``tab_f``
S_MAX_RANGE, S_HEIGHT, S_SIN_G, S_COS_G, S_NOISE, S_MIN_BEAM_SHARE, S_MAX_OFF_SHARE = range(7)
F_SCALARS = 7
#: header slots of ``tab_i`` before the segments
I_HEADER = 1 + (N_INT + 1) + (N_FLOAT + 1)


@kernel(inline="always")
def _iseg(tab_i, j):
    """Segment ``j`` (I_*) of the packed int64 table (a view)."""
    return tab_i[tab_i[1 + j]:tab_i[2 + j]]


@kernel(inline="always")
def _fseg(tab_i, tab_f, j):
    """Segment ``j`` (F_*) of the packed float64 table (a view)."""
    return tab_f[tab_i[N_INT + 2 + j]:tab_i[N_INT + 3 + j]]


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


@kernel
def count_beam_faults(counts, seg_start, seg_must, min_beam_share, max_off_share, min_supported):
    """How many beams fail a per-beam test (the rules of ``health.frame._beam_faults``, which
    lists them; ``counts`` flat, (n_beams_listed · N_COUNTS,)): the caller builds the list only
    when this is not 0 (the common, healthy frame)."""
    n_fail = 0
    for s in range(seg_start.shape[0] - 1):
        cells = seg_start[s + 1] - seg_start[s]
        k = s * N_COUNTS
        if counts[k + 3] >= min_supported and counts[k + 4] < min_beam_share * counts[k + 3]:
            n_fail += 1
        elif seg_must[s] and cells > 0 and (counts[k] < min_beam_share * cells or counts[k + 1] > max_off_share * cells
                                           or counts[k + 2] > max_off_share * cells):
            n_fail += 1
    return n_fail


@kernel
def dark_run(col_valid, walk_cols, walk_k):
    """The widest run of adjacent corridor columns without a valid cell (``col_valid`` (n_cols,)
    the valid cells per column), walked from behind the vehicle round to behind: ``walk_cols`` are
    the corridor's columns in that order, ``walk_k`` their steps from the start (a gap = a column
    outside the corridor, which ends a run)."""
    best = 0
    run = 0
    prev = -2
    for j in range(walk_cols.shape[0]):
        k = walk_k[j]
        if k != prev + 1:
            run = 0
        prev = k
        if col_valid[walk_cols[j]] == 0:
            run += 1
            if run > best:
                best = run
        else:
            run = 0
    return best


@kernel(inline="always")
def _noise(diffs, n_pairs):
    """The robust σ (m) of the ``n_pairs`` neighbour |Δr| in ``diffs`` (reordered); −1 with too few."""
    if n_pairs < MIN_NOISE_PAIRS:
        return -1.0
    return _median(diffs[:n_pairs]) * MAD_TO_SIGMA


@kernel(inline="always")
def _verdict_numbers(tab_i, tab_f, n_valid, n_pairs, diffs):
    """(valid cells, pairs, noise σ m or −1, widest dark run, failing beams) from the counts and
    valid cells per column in ``tab_i`` and the ``n_pairs`` pairs in ``diffs``."""
    return (n_valid, n_pairs, _noise(diffs, n_pairs),
            dark_run(_iseg(tab_i, I_COL_VALID), _iseg(tab_i, I_WALK_COLS), _iseg(tab_i, I_WALK_K)),
            count_beam_faults(_iseg(tab_i, I_COUNTS), _iseg(tab_i, I_SEG_START), _iseg(tab_i, I_SEG_MUST),
                              tab_f[S_MIN_BEAM_SHARE], tab_f[S_MAX_OFF_SHARE], tab_i[0]))


@kernel(inline="always", error_model="numpy")
def _beam_returns(range_m, xyz, ground, use_ground, r, cell_cols, i0, i1, must, num_far, num_near, sin_g, cos_g,
                  noise_m, flags, rho_out, buf):
    """:func:`_cell`'s BIT_VALID, BIT_BEYOND, BIT_GROUND_HIGH and ρ (inf: no return) of the cells
    ``i0:i1`` of beam row ``r`` into ``flags[:i1 - i0]`` / ``rho_out``: the same arithmetic in
    the same order, on the returns first copied to ``buf`` (4 × the longest beam: range, x, y, z;
    float32 → float64 is exact) and without a branch per cell (selects, IEEE division), so that
    the loop runs on vectors (issue 19, seventh pass: the frame's interleaved xyz kept it scalar).
    ``num_far`` / ``num_near`` are :func:`plane_range`'s numerators (H / cos γ)·cos γ and
    H·cos γ, computed as it does; ``flags`` holds the ground mask of the cells in between."""
    n = i1 - i0
    m = rho_out.shape[0]
    for q in range(n):
        c = cell_cols[i0 + q]
        buf[q] = range_m[r, c]
        buf[m + q] = xyz[r, c, 0]
        buf[2 * m + q] = xyz[r, c, 1]
        buf[3 * m + q] = xyz[r, c, 2]
        flags[q] = ground[r, c] if (use_ground and must) else False
    for q in range(n):
        rng = buf[q]
        x = buf[m + q]
        y = buf[2 * m + q]
        valid = (rng > 0.0) & (rng < math.inf)  # (> 0 and finite: NaN fails both)
        rho = math.sqrt(x * x + y * y)
        sin_t = buf[3 * m + q] / rng  # the cell value is the return's 3-D range
        cos_t = rho / rng
        slack = noise_m + WEDGE_RELATIVE_SLACK * rng
        s_far = -sin_g * cos_t - cos_g * sin_t
        s_near = sin_g * cos_t - cos_g * sin_t
        far = num_far / s_far if s_far > 0.0 else math.inf
        near = num_near / s_near if s_near > 0.0 else math.inf
        beyond = valid & must & (rng > far + slack)
        high = valid & (flags[q] != 0) & (rng < near - slack)
        flags[q] = np.uint8(valid) | (np.uint8(beyond) << 1) | (np.uint8(high) << 2)
        rho_out[q] = rho if valid else math.inf


#: IEEE division (x / 0 = ±inf or NaN, no ZeroDivisionError check): _beam_returns divides before it
#: selects, an empty cell's quotient is then not used; every other division is guarded as before
_IEEE = "numpy"


@kernel(error_model=_IEEE)
def frame_pass(range_m, xyz, ground, use_ground, keep_cells, tab_i, tab_f, tab_u8):
    """One pass over a frame's corridor cells (the segment I_CELL_COLS of the packed table
    ``tab_i``: absolute frame columns, grouped per beam by I_SEG_START, beams I_SEG_ROW listed
    shallow to steep; ``tab_f``, ``tab_u8``: the monitor's float64 table and uint8 scratch).

    Finds each cell's bits (uint8, BIT_*, as :func:`_cell`: a return; for the beams flagged in
    I_SEG_MUST (must hit the modelled road) a return farther than the far plane (slope −γ) + the
    noise bound along its own ray, and — with ``use_ground`` — a return the detector labelled
    ground nearer than the near plane (+γ) − the noise bound; *supported*: a shallower listed beam
    returned in the column at a horizontal range ρ with ρ / cos θ ≤ the range used (F_SEG_COS =
    cos θ) — on any height-field terrain (road profile, obstacles without overhang) the steeper
    ray crosses the surface before ρ, so it must return there; and whether that supported cell
    returned), beam by beam: first the returns' own bits (:func:`_beam_returns`), then the
    support. With ``keep_cells`` (a FrameDelta base's results; a frame judged on its own needs
    only the counts, and writing 17 bytes per cell to arrays that are not in the cache cost a
    third of the pass: docs/benchmarks.md, sixth pass) the bits go to the first n_cells of
    ``tab_u8``, |Δr| to the previous cell of the beam (NaN unless both returned) to F_PAIRS, ρ
    (inf: none) to F_RHOS. Writes I_COUNTS the per-beam counts of the bits, I_COL_VALID the valid
    cells per column; F_RHO_ABOVE, F_DIFFS, F_BEAM_RHO and the beam bits of ``tab_u8`` are scratch.

    Returns (valid cells, pairs, noise σ in m or −1 with too few pairs, widest dark run:
    :func:`dark_run`, beams failing a per-beam test: :func:`count_beam_faults`)."""
    cell_cols, seg_start, seg_row = _iseg(tab_i, I_CELL_COLS), _iseg(tab_i, I_SEG_START), _iseg(tab_i, I_SEG_ROW)
    seg_must, counts, col_valid = _iseg(tab_i, I_SEG_MUST), _iseg(tab_i, I_COUNTS), _iseg(tab_i, I_COL_VALID)
    seg_cos, rho_above, diffs = _fseg(tab_i, tab_f, F_SEG_COS), _fseg(tab_i, tab_f, F_RHO_ABOVE), _fseg(tab_i, tab_f, F_DIFFS)
    pairs, rhos, beam_rho = _fseg(tab_i, tab_f, F_PAIRS), _fseg(tab_i, tab_f, F_RHOS), _fseg(tab_i, tab_f, F_BEAM_RHO)
    beam_buf = _fseg(tab_i, tab_f, F_BEAM_RETURNS)
    n_cells = cell_cols.shape[0]
    beam_bits = tab_u8[2 * n_cells:]
    max_range_m, height_m, noise_m = tab_f[S_MAX_RANGE], tab_f[S_HEIGHT], tab_f[S_NOISE]
    sin_g, cos_g = tab_f[S_SIN_G], tab_f[S_COS_G]
    num_far, num_near = (height_m / cos_g) * cos_g, height_m * cos_g  # (plane_range's, as _cell calls it)
    walk_cols = _iseg(tab_i, I_WALK_COLS)
    for j in range(walk_cols.shape[0]):  # (the corridor's columns: no other is read or written)
        rho_above[walk_cols[j]] = math.inf
        col_valid[walk_cols[j]] = 0
    n_valid = 0
    n_pairs = 0
    for s in range(seg_start.shape[0] - 1):
        r = seg_row[s]
        i0, i1 = seg_start[s], seg_start[s + 1]
        _beam_returns(range_m, xyz, ground, use_ground, r, cell_cols, i0, i1, seg_must[s], num_far, num_near, sin_g,
                      cos_g, noise_m, beam_bits, beam_rho, beam_buf)
        reach = max_range_m * seg_cos[s]
        n_ok = n_far = n_high = n_sup = n_sup_ok = 0
        prev = math.nan  # the range of the beam's previous cell, when it returned (its pair: _pair)
        for i in range(i0, i1):
            c = cell_cols[i]
            b = np.int64(beam_bits[i - i0])
            rho = beam_rho[i - i0]
            if rho_above[c] <= reach:  # supported
                b |= BIT_SUPPORTED | ((b & BIT_VALID) * BIT_SUPPORTED_VALID)
            if rho < rho_above[c]:  # each column once per beam: checked above, then this beam supports
                rho_above[c] = rho
            if keep_cells:
                tab_u8[i] = b
                rhos[i] = rho
            n_ok += b & BIT_VALID
            n_far += (b & BIT_BEYOND) >> 1
            n_high += (b & BIT_GROUND_HIGH) >> 2
            n_sup += (b & BIT_SUPPORTED) >> 3
            n_sup_ok += (b & BIT_SUPPORTED_VALID) >> 4
            col_valid[c] += b & BIT_VALID
            d = math.nan
            if b & BIT_VALID:
                rng = np.float64(range_m[r, c])
                if prev == prev:  # (both returned: _pair's value)
                    d = abs(rng - prev)
                    diffs[n_pairs] = d
                    n_pairs += 1
                prev = rng
            else:
                prev = math.nan
            if keep_cells:
                pairs[i] = d
        k = s * N_COUNTS
        counts[k + COUNT_VALID] = n_ok
        counts[k + COUNT_BEYOND] = n_far
        counts[k + COUNT_GROUND_HIGH] = n_high
        counts[k + COUNT_SUPPORTED] = n_sup
        counts[k + COUNT_SUPPORTED_VALID] = n_sup_ok
        n_valid += n_ok
    return _verdict_numbers(tab_i, tab_f, n_valid, n_pairs, diffs)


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
            i = col_cells[q]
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


__all__ = ["BIT_BEYOND", "F_SCALARS", "I_HEADER", "N_FLOAT", "N_INT", "BIT_GROUND_HIGH", "BIT_SUPPORTED", "BIT_SUPPORTED_VALID", "BIT_VALID", "COUNT_BEYOND",
           "COUNT_GROUND_HIGH", "COUNT_SUPPORTED", "COUNT_SUPPORTED_VALID", "COUNT_VALID", "MAD_TO_SIGMA", "MIN_NOISE_PAIRS",
           "N_COUNTS", "count_beam_faults", "dark_run", "delta_pass", "frame_pass", "plane_range"]
