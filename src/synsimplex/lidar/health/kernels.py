"""The frame-health kernels: one call per frame counts, per beam and corridor column, what the
conformance monitor needs and reduces it to the verdict's numbers (docs/safety.md "Sensor health";
issue 18, issue 19).

:func:`frame_pass` walks every corridor cell of a frame; the FrameDelta frame's kernel, which starts
from its base's results, is :func:`synsimplex.lidar.health.delta.delta_pass`. Pure functions on
arrays; the cell tables come from :mod:`synsimplex.lidar.health.corridor`, packed per sensor
(the layout below) by :mod:`synsimplex.lidar.health.monitor`.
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


#: per-cell result bits of :func:`frame_pass` / ``delta.delta_pass``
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
def surviving_beam_faults(counts, seg_start, seg_must, min_beam_share, max_off_share, min_supported):
    """0 exactly when ``health.frame._beam_faults`` lists no fault for these counts (its rules,
    with its "ground above the model only when widespread" filter), else a positive count: a
    frame whose failing beams are only a few ground-high ones (an obstacle's foot the detector
    labels ground) is judged without building the list (issue 19, eighth pass: 6 % of the
    in-envelope frames, each ~50 µs in numpy)."""
    n_other = 0  # beams with a dead / beyond fault
    n_high = 0  # ground-high faults
    n_must = 0  # must-hit beams with corridor cells
    for s in range(seg_start.shape[0] - 1):
        cells = seg_start[s + 1] - seg_start[s]
        k = s * N_COUNTS
        if seg_must[s] and cells > 0:
            n_must += 1
        if counts[k + 3] >= min_supported and counts[k + 4] < min_beam_share * counts[k + 3]:
            n_other += 1  # dead by support: listed whatever the beam's other counts
        elif seg_must[s]:
            if counts[k] < min_beam_share * cells or counts[k + 1] > max_off_share * cells:
                n_other += 1
            if counts[k + 2] > max_off_share * cells:
                n_high += 1
    if 2 * n_high >= max(n_must, 2):
        return n_other + n_high
    return n_other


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


#: IEEE division (x / 0 = ±inf or NaN, no ZeroDivisionError check): _beam_returns divides before it
#: selects, an empty cell's quotient is then not used; every other division is guarded as before
_IEEE = "numpy"


@kernel(inline="always", error_model=_IEEE)
def _beam_returns(range_m, xyz, ground, use_ground, r, cell_cols, i0, i1, must, num_far, num_near, sin_g, cos_g,
                  noise_m, flags, rho_out, buf):
    """``delta._cell``'s BIT_VALID, BIT_BEYOND, BIT_GROUND_HIGH and ρ (inf: no return) of the cells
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


@kernel(error_model=_IEEE)
def frame_pass(range_m, xyz, ground, use_ground, keep_cells, tab_i, tab_f, tab_u8):
    """One pass over a frame's corridor cells (the segment I_CELL_COLS of the packed table
    ``tab_i``: absolute frame columns, grouped per beam by I_SEG_START, beams I_SEG_ROW listed
    shallow to steep; ``tab_f``, ``tab_u8``: the monitor's float64 table and uint8 scratch).

    Finds each cell's bits (uint8, BIT_*, as ``delta._cell``: a return; for the beams flagged in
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
        prev = math.nan  # the range of the beam's previous cell, when it returned (its pair: delta._pair)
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


__all__ = ["BIT_BEYOND", "F_SCALARS", "I_HEADER", "N_FLOAT", "N_INT", "BIT_GROUND_HIGH", "BIT_SUPPORTED", "BIT_SUPPORTED_VALID", "BIT_VALID", "COUNT_BEYOND",
           "COUNT_GROUND_HIGH", "COUNT_SUPPORTED", "COUNT_SUPPORTED_VALID", "COUNT_VALID", "MAD_TO_SIGMA", "MIN_NOISE_PAIRS",
           "N_COUNTS", "count_beam_faults", "dark_run", "frame_pass", "plane_range", "surviving_beam_faults"]
