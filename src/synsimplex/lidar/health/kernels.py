"""The frame-health kernel: one pass over the braking corridor's expected cells that counts, per
beam, what the conformance monitor needs (docs/safety.md "Sensor health"; issue 18, issue 19).

Pure function on arrays; the cell tables come from :mod:`synsimplex.lidar.health.corridor`.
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


#: per-cell result bits of :func:`cells_kernel`
BIT_VALID, BIT_BEYOND, BIT_GROUND_HIGH, BIT_SUPPORTED, BIT_SUPPORTED_VALID = 1, 2, 4, 8, 16


@kernel(inline="always")
def _abs_col(rel, forward_col, n_cols):
    c = rel + forward_col  # both in [0, n_cols): no division
    if c >= n_cols:
        c -= n_cols
    return c


@kernel(inline="always")
def _cell(range_m, xyz, ground, use_ground, r, c, must, reach, height_m, sin_g, cos_g, noise_m, rho_above_c):
    """One corridor cell's bits (BIT_*) and the horizontal range of its return (inf: none), given
    the nearest return ρ of the shallower beams in its column (``rho_above_c``)."""
    supported = rho_above_c <= reach
    bits = BIT_SUPPORTED if supported else 0
    rng = np.float64(range_m[r, c])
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
def _pair(range_m, cell_rows, cell_cols, forward_col, i):
    """|Δr| between corridor cell i and the one before it on its beam (the caller checks they are
    on the same beam), NaN unless both hold a return."""
    n_cols = range_m.shape[1]
    a = np.float64(range_m[cell_rows[i], _abs_col(cell_cols[i], forward_col, n_cols)])
    b = np.float64(range_m[cell_rows[i - 1], _abs_col(cell_cols[i - 1], forward_col, n_cols)])
    if a > 0.0 and b > 0.0 and math.isfinite(a) and math.isfinite(b):
        return abs(a - b)
    return math.nan


@kernel
def cells_kernel(range_m, xyz, ground, use_ground, cell_rows, cell_cols, seg_start, seg_must, seg_cos, max_range_m,
                 forward_col, height_m, sin_g, cos_g, noise_m, bits, pairs, rho_above):
    """One pass over the corridor cells (``cell_rows``/``cell_cols``, grouped per beam by
    ``seg_start``, beams listed shallow to steep; columns relative to the forward column).

    Writes each cell's ``bits`` (uint8, BIT_*): a return; for the beams flagged in ``seg_must``
    (must hit the modelled road) a return farther than the far plane (slope −γ) + ``noise_m`` along
    its own ray, and — with ``use_ground`` — a return the detector labelled ground nearer than the
    near plane (+γ) − ``noise_m``; *supported*: a shallower listed beam returned in the column at a
    horizontal range ρ with ρ / cos θ ≤ ``max_range_m`` (``seg_cos`` = cos θ) — on any height-field
    terrain (road profile, obstacles without overhang) the steeper ray crosses the surface before ρ,
    so it must return there (``rho_above`` (n_cols,), inf on entry, keeps the nearest ρ per column);
    and whether that supported cell returned. ``pairs`` gets |Δr| to the previous cell of the beam
    (NaN unless both returned)."""
    n_cols = range_m.shape[1]
    for s in range(seg_start.shape[0] - 1):
        reach = max_range_m * seg_cos[s]
        for i in range(seg_start[s], seg_start[s + 1]):
            r = cell_rows[i]
            c = _abs_col(cell_cols[i], forward_col, n_cols)
            b, rho = _cell(range_m, xyz, ground, use_ground, r, c, seg_must[s], reach, height_m, sin_g, cos_g,
                           noise_m, rho_above[c])
            if rho < rho_above[c]:  # each column once per beam: checked above, then this beam supports
                rho_above[c] = rho
            bits[i] = b
            pairs[i] = _pair(range_m, cell_rows, cell_cols, forward_col, i) if i > seg_start[s] else math.nan


@kernel
def delta_cells_kernel(range_m, xyz, ground, use_ground, cell_rows, cell_cols, seg_start, seg_must, seg_cos,
                       max_range_m, forward_col, height_m, sin_g, cos_g, noise_m, columns, cell_of, bits, pairs):
    """:func:`cells_kernel` redone only in the frame columns ``columns`` (absolute), on ``bits`` /
    ``pairs`` holding the results of a frame equal to this one outside them (a FrameDelta base):
    a cell's bits depend only on its column (its own return and the shallower beams' there), its
    pair on its column and the one before. ``cell_of`` (n_beams_listed, n_cols) maps a beam and a
    relative column to its cell (−1: not a corridor cell)."""
    n_cols = range_m.shape[1]
    n_seg = seg_start.shape[0] - 1
    for k in range(columns.shape[0]):
        c = columns[k]
        rel = c - forward_col
        if rel < 0:
            rel += n_cols
        rho_above_c = math.inf
        for s in range(n_seg):
            i = cell_of[s, rel]
            if i < 0:
                continue
            b, rho = _cell(range_m, xyz, ground, use_ground, cell_rows[i], c, seg_must[s], max_range_m * seg_cos[s],
                           height_m, sin_g, cos_g, noise_m, rho_above_c)
            rho_above_c = min(rho_above_c, rho)
            bits[i] = b
            for j in range(i, i + 2):  # the pairs this cell is part of (with the cell before, after)
                if seg_start[s] < j < seg_start[s + 1]:
                    pairs[j] = _pair(range_m, cell_rows, cell_cols, forward_col, j)


@kernel
def corridor_unchanged(range_m, xyz, base_range, base_xyz, columns, cell_of, cell_rows, forward_col):
    """True when every corridor cell in the frame columns ``columns`` (absolute) holds the same
    return (range and position) as in the base frame: the frame's corridor is then the base's."""
    n_cols = range_m.shape[1]
    for k in range(columns.shape[0]):
        rel = columns[k] - forward_col
        if rel < 0:
            rel += n_cols
        c = columns[k]
        for s in range(cell_of.shape[0]):
            i = cell_of[s, rel]
            if i < 0:
                continue
            r = cell_rows[i]
            if not (range_m[r, c] == base_range[r, c] and xyz[r, c, 0] == base_xyz[r, c, 0]
                    and xyz[r, c, 1] == base_xyz[r, c, 1] and xyz[r, c, 2] == base_xyz[r, c, 2]):
                return False
    return True


@kernel
def count_beam_faults(counts, seg_start, seg_must, min_beam_share, max_off_share, min_supported):
    """How many beams fail a per-beam test (the rules of ``health.frame._beam_faults``, which
    lists them): the caller builds the list only when this is not 0 (the common, healthy frame)."""
    n_fail = 0
    for s in range(counts.shape[0]):
        cells = seg_start[s + 1] - seg_start[s]
        if counts[s, 3] >= min_supported and counts[s, 4] < min_beam_share * counts[s, 3]:
            n_fail += 1
        elif seg_must[s] and cells > 0 and (counts[s, 0] < min_beam_share * cells or counts[s, 1] > max_off_share * cells
                                           or counts[s, 2] > max_off_share * cells):
            n_fail += 1
    return n_fail


@kernel
def aggregate_kernel(bits, pairs, cell_cols, seg_start, forward_col, counts, diffs, used, lit, seg_must,
                     min_beam_share, max_off_share, min_supported):
    """Per-beam counts (n_beams_listed, N_COUNTS) from the cell bits (zeros on entry), the noise σ
    estimate over the pairs, and the widest run of adjacent dark corridor columns walked from behind
    the vehicle (``used``/``lit`` (n_cols,) bool, False on entry; ``diffs`` scratch, n_cells).
    Returns (n_pairs, σ in m or −1 with too few pairs, dark run, beams failing a per-beam test:
    :func:`count_beam_faults`)."""
    n_cols = used.shape[0]
    n_pairs = 0
    for s in range(seg_start.shape[0] - 1):
        for i in range(seg_start[s], seg_start[s + 1]):
            b = bits[i]
            c = _abs_col(cell_cols[i], forward_col, n_cols)
            used[c] = True
            if b & BIT_VALID:
                lit[c] = True
                counts[s, COUNT_VALID] += 1
            if b & BIT_BEYOND:
                counts[s, COUNT_BEYOND] += 1
            if b & BIT_GROUND_HIGH:
                counts[s, COUNT_GROUND_HIGH] += 1
            if b & BIT_SUPPORTED:
                counts[s, COUNT_SUPPORTED] += 1
            if b & BIT_SUPPORTED_VALID:
                counts[s, COUNT_SUPPORTED_VALID] += 1
            if pairs[i] == pairs[i]:  # not NaN
                diffs[n_pairs] = pairs[i]
                n_pairs += 1
    noise = -1.0
    if n_pairs >= MIN_NOISE_PAIRS:
        noise = _median(diffs[:n_pairs]) * MAD_TO_SIGMA
    best = 0
    run = 0
    start = (forward_col + n_cols // 2) % n_cols  # from behind, round to behind (ahead spans the 0 wrap)
    for k in range(n_cols):
        c = start + k
        if c >= n_cols:
            c -= n_cols
        if used[c] and not lit[c]:
            run += 1
            if run > best:
                best = run
        else:
            run = 0
    return n_pairs, noise, best, count_beam_faults(counts, seg_start, seg_must, min_beam_share, max_off_share,
                                                   min_supported)


__all__ = ["BIT_BEYOND", "BIT_GROUND_HIGH", "BIT_SUPPORTED", "BIT_SUPPORTED_VALID", "BIT_VALID", "COUNT_BEYOND",
           "COUNT_GROUND_HIGH", "COUNT_SUPPORTED", "COUNT_SUPPORTED_VALID", "COUNT_VALID", "MAD_TO_SIGMA", "MIN_NOISE_PAIRS",
           "N_COUNTS", "aggregate_kernel", "cells_kernel", "corridor_unchanged", "count_beam_faults", "delta_cells_kernel", "plane_range"]
