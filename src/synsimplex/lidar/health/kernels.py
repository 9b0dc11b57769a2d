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


@kernel
def corridor_health_kernel(range_m, xyz, ground, use_ground, cell_rows, cell_cols, seg_start, seg_must, seg_cos,
                           max_range_m, forward_col, height_m, sin_g, cos_g, noise_m, counts, diffs, used, lit,
                           rho_above):
    """One pass over the corridor cells (``cell_rows``/``cell_cols``, grouped per beam by
    ``seg_start``; columns relative to the forward column ``forward_col``).

    Fills ``counts`` (n_beams_listed, N_COUNTS) int64 (zeros on entry) per beam: valid returns; for the
    beams flagged in ``seg_must`` (must hit the modelled road) also the returns farther than the far
    plane (slope −γ) + ``noise_m`` along their own ray, and — when ``use_ground`` — the returns the
    detector labelled ground that lie nearer than the near plane (slope +γ) − ``noise_m``.
    The beams are listed shallow to steep; a cell is *supported* when a shallower listed beam
    returned in its column at a horizontal range ρ with ρ / cos θ ≤ ``max_range_m`` (θ: this beam's
    inclination, ``seg_cos`` = cos θ): on any height-field terrain — road profile, obstacles
    without overhang — the steeper ray then crosses the surface before ρ, so it must return there
    (``rho_above`` (n_cols,) float64, inf on entry, keeps the nearest such ρ per column).
    ``used``/``lit`` (n_cols,) bool (False on entry) mark the corridor's columns and those with a
    return; ``diffs`` (n_cells,) float64 receives the |Δr| of azimuth-adjacent valid pairs of a beam.

    Returns (n_pairs, range-noise σ estimate in m or −1 with too few pairs, widest run of
    adjacent dark corridor columns walked from behind the vehicle)."""
    n_cols = range_m.shape[1]
    n_pairs = 0
    for s in range(seg_start.shape[0] - 1):
        prev_ok = False
        prev_r = 0.0
        prev_c = -1
        must = seg_must[s]
        reach = max_range_m * seg_cos[s]
        for i in range(seg_start[s], seg_start[s + 1]):
            r = cell_rows[i]
            c = cell_cols[i] + forward_col  # both in [0, n_cols): no division
            if c >= n_cols:
                c -= n_cols
            used[c] = True
            supported = rho_above[c] <= reach  # (checked before this beam updates the column)
            if supported:
                counts[s, 3] += 1
            rng = np.float64(range_m[r, c])
            if not (rng > 0.0 and math.isfinite(rng)):
                prev_ok = False
                continue
            lit[c] = True
            counts[s, 0] += 1
            if supported:
                counts[s, 4] += 1
            if prev_ok and c != prev_c:
                diffs[n_pairs] = abs(rng - prev_r)
                n_pairs += 1
            prev_ok, prev_r, prev_c = True, rng, c
            x = np.float64(xyz[r, c, 0])
            y = np.float64(xyz[r, c, 1])
            rho = math.sqrt(x * x + y * y)
            if rho < rho_above[c]:  # each column once per beam: this beam now supports the steeper ones
                rho_above[c] = rho
            if not must:
                continue
            sin_t = np.float64(xyz[r, c, 2]) / rng  # the cell value is the return's 3-D range
            cos_t = rho / rng
            if rng > plane_range(height_m, -sin_g, cos_g, sin_t, cos_t) + noise_m:
                counts[s, 1] += 1
            if use_ground and ground[r, c] and rng < plane_range(height_m, sin_g, cos_g, sin_t, cos_t) - noise_m:
                counts[s, 2] += 1
    noise = -1.0
    if n_pairs >= MIN_NOISE_PAIRS:
        noise = _median(diffs[:n_pairs]) * MAD_TO_SIGMA
    best = 0
    run = 0
    start = forward_col + n_cols // 2  # from behind, round to behind (ahead spans the 0 wrap)
    start = start % n_cols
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
    return n_pairs, noise, best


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


__all__ = ["count_beam_faults", "COUNT_BEYOND", "COUNT_GROUND_HIGH", "COUNT_SUPPORTED", "COUNT_SUPPORTED_VALID", "COUNT_VALID", "N_COUNTS", "MAD_TO_SIGMA", "MIN_NOISE_PAIRS",
           "corridor_health_kernel", "plane_range"]
