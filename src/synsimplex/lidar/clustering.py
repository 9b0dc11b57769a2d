"""Depth clustering on a range image (Bogoslavskyi & Stachniss; docs/design.md §"LiDAR safety perception").

Two 4-neighbours (up, down, left, right; the azimuth wraps around) with ranges d1 ≥ d2 (m,
3-D) and angle ψ between their beams belong to the same object when

    β = atan2(d2·sin ψ, d1 − d2·cos ψ) > θ          (default θ = 10°)

ψ is the column width 2π/n_cols for horizontal neighbours and the actual inclination difference
of the two rows (``spec.beam_inclinations_rad``) for vertical ones (real beam tables are not
uniform). The test is evaluated without trigonometry: with ψ ∈ (0, π), β > θ ⇔
``d1 − d2·cos ψ ≤ 0`` or ``d2·sin ψ > tan θ · (d1 − d2·cos ψ)``.

Only pixels in ``valid_mask`` with a range > 0 take part: empty pixels are neither points at the
origin nor bridges (no hole filling), so vertical neighbours are adjacent rows only. Labelling is
breadth-first with an explicit queue (numba). Components whose size lies outside
``[min_size, max_size]`` are dropped (label 0); the rest are numbered 1..K in scan order
(row-major from the top-left pixel), int32.
"""

from __future__ import annotations

import functools
import math

from synsimplex.errors import Error
from synsimplex.jit import kernel
import numpy as np

from synsimplex.lidar.range_image import RangeImage, pixel_of, unvisited_neighbour
from synsimplex.lidar.sensors import LidarSpec
from synsimplex.validation import is_integer, is_real


class ClusteringError(Error, ValueError):
    """Invalid clustering input; the message names the field and the value."""


@kernel
def _same(d_a, d_b, sin_psi, cos_psi, tan_thr):
    if d_a >= d_b:
        d1 = d_a
        d2 = d_b
    else:
        d1 = d_b
        d2 = d_a
    den = d1 - d2 * cos_psi
    if den <= 0.0:
        return True
    return d2 * sin_psi > tan_thr * den


def label_kernel(range_m, valid, sin_v, cos_v, sin_h, cos_h, tan_thr, min_size, max_size):
    """BFS labelling. sin_v/cos_v[r] = ψ between rows r and r+1. Returns (labels int32, n_clusters).

    :func:`label_seeded_kernel` seeded from every column (a plain function, so that a cold start
    compiles one labelling kernel, not two)."""
    labels, n_clusters, _, _ = label_seeded_kernel(range_m, valid, sin_v, cos_v, sin_h, cos_h, tan_thr, min_size,
                                                   max_size, _all_columns(int(range_m.shape[1])), True)
    return labels, n_clusters


@functools.lru_cache(maxsize=16)
def _all_columns(n_cols: int) -> np.ndarray:
    """0..n_cols−1 as int64 (cached: one per image width). Left writable — numba types a
    read-only array apart, and the frame-delta path passes writable seed columns: one
    specialisation serves both — and never written (the kernel only reads its seeds)."""
    return np.arange(n_cols, dtype=np.int64)


@kernel
def label_seeded_kernel(range_m, valid, sin_v, cos_v, sin_h, cos_h, tan_thr, min_size, max_size, seed_columns,
                        valid_when=True):
    """:func:`label_kernel` with components started only from pixels in ``seed_columns``
    (ascending; all columns = the plain labelling). Returns (labels, n_clusters, labelled,
    complete): the flat indices of the seed columns' pixels that keep a label, ascending, and
    whether those are all the labelled pixels (no component grew outside the seed columns).

    Starting from a subset gives the plain labelling when every pixel to cluster (``valid`` with
    a range > 0) lies in those columns: seeds are then met in the same row-major order, and the
    breadth-first growth never depends on where it started. ``complete`` False proves that this
    premise failed (a component reached outside); True is necessary, not sufficient.

    A pixel takes part where ``valid`` equals ``valid_when`` (and its range is > 0): the detector
    passes its ground mask with False, instead of a negated copy of it (issue 19, det10). The
    queue and the component sizes are sized by the seed columns' pixels (every component starts
    in them) instead of two whole-image arrays per call (~27 µs of allocation for a 64 × 2048
    image): when more pixels get a label than those columns hold, some lie outside them, so the
    premise has failed and the labelling stops there — (labels so far, 0, no pixels, False). (A
    queue grown instead doubled the labelling's time: numba updates the reference count of an
    array variable reassigned in the loop at every push.)
    """
    n_rows, n_cols = range_m.shape
    raw = np.zeros((n_rows, n_cols), dtype=np.int32)
    # one queue for all components: queue[start:tail] is a finished component, so the labelled
    # pixels are queue[:tail] and the renumbering visits only them
    n_seed_cols = seed_columns.shape[0]
    n_seed_px = n_rows * n_seed_cols  # every component starts at one of these: labels ≤ n_seed_px
    queue = np.empty(n_seed_px, dtype=np.int64)
    sizes = np.empty(n_seed_px + 1, dtype=np.int64)  # sizes[lab] is set when lab is done
    n_raw = 0
    tail = 0
    for r0 in range(n_rows):
        for j0 in range(n_seed_cols):
            c0 = seed_columns[j0]
            if raw[r0, c0] != 0 or valid[r0, c0] != valid_when or range_m[r0, c0] <= 0.0:
                continue
            n_raw += 1
            lab = n_raw
            raw[r0, c0] = lab
            if tail == n_seed_px:  # (more labelled pixels than the seed columns hold: see below)
                return raw, 0, queue[:0].copy(), False
            start = tail
            head = tail
            queue[tail] = r0 * n_cols + c0
            tail += 1
            while head < tail:
                r, c = pixel_of(queue[head], n_cols)
                head += 1
                d = np.float64(range_m[r, c])
                for k in range(4):
                    rr, cc, fresh = unvisited_neighbour(r, c, k, raw, range_m)
                    if not fresh or valid[rr, cc] != valid_when:
                        continue
                    if k == 0:
                        s = sin_v[rr]
                        co = cos_v[rr]
                    elif k == 1:
                        s = sin_v[r]
                        co = cos_v[r]
                    else:
                        s = sin_h
                        co = cos_h
                    if _same(d, np.float64(range_m[rr, cc]), s, co, tan_thr):
                        if tail == n_seed_px:  # (see below)
                            return raw, 0, queue[:0].copy(), False
                        raw[rr, cc] = lab
                        queue[tail] = rr * n_cols + cc
                        tail += 1
            sizes[lab] = tail - start
    # size filter and consecutive renumbering
    # int64 scratch throughout (one array constructor for numba to compile, not one per dtype)
    new_id = np.empty(n_raw + 1, dtype=np.int64)
    new_id[0] = 0
    k = 0
    n_labelled = 0
    for lab in range(1, n_raw + 1):
        if min_size <= sizes[lab] <= max_size:
            k += 1
            new_id[lab] = k
            n_labelled += sizes[lab]
        else:
            new_id[lab] = 0
    flat = raw.ravel()
    for i in range(tail):  # renumber in place, the labelled pixels only
        p = queue[i]
        flat[p] = new_id[flat[p]]
    # the kept pixels in row-major order: a scan of the seed columns (every component pixel lies
    # in them when the result equals the plain labelling)
    n_kept = 0
    for r in range(n_rows):
        for j in range(n_seed_cols):
            p = r * n_cols + seed_columns[j]
            if flat[p] != 0:
                queue[n_kept] = p
                n_kept += 1
    kept = np.empty(n_kept, dtype=np.int64)
    for i in range(n_kept):
        kept[i] = queue[i]
    return raw, k, kept, n_kept == n_labelled


def _first_bad_range(range_m: np.ndarray) -> int:
    """Flat index of the first pixel that is not finite or is negative, −1 if none. Two numpy
    reductions in the common case (a NaN makes ``min`` NaN, so ``>= 0`` fails), the index only
    when needed; numpy, so that no kernel is compiled for it."""
    if range_m.size == 0 or (range_m.min() >= 0.0 and range_m.max() < np.inf):
        return -1
    return int(np.flatnonzero(~((range_m >= 0.0) & (range_m < np.inf)))[0])


def _check_int(name: str, value: object) -> int:
    if not is_integer(value) or value < 1:
        raise ClusteringError(f"clustering {name} must be a positive integer, got {value!r}")
    return int(value)


def label_clusters(
    range_m: np.ndarray | RangeImage,
    valid_mask: np.ndarray,
    beta_deg: float = 10.0,
    min_size: int = 10,
    max_size: int = 20000,
    *,
    spec: LidarSpec | None = None,
) -> np.ndarray:
    """Depth-cluster labels, (R, C) int32, 0 = no cluster (ground, empty, or size-filtered).

    Args:
        range_m: (R, C) ranges in m (0 = empty), or a :class:`RangeImage` (then its spec is used).
        valid_mask: (R, C) bool, the pixels to cluster (typically ``valid & ~ground``).
        beta_deg: θ in degrees, in (0, 90).
        min_size, max_size: kept component sizes in pixels (inclusive), positive, min ≤ max.
        spec: the sensor geometry for ψ; required when ``range_m`` is a plain array.
    """
    if isinstance(range_m, RangeImage):
        spec = range_m.spec if spec is None else spec
        rng = range_m.range_m
    else:
        rng = np.asarray(range_m)
    if spec is None:
        raise ClusteringError("label_clusters needs spec= (the beam table) when range_m is a plain array")
    if rng.ndim != 2 or rng.shape != spec.shape:
        raise ClusteringError(f"clustering range_m must have the spec's shape {spec.shape}, got {rng.shape}")
    if rng.dtype.kind != "f":
        raise ClusteringError(f"clustering range_m must be a float array, got dtype {rng.dtype}")
    mask = np.asarray(valid_mask)
    if mask.shape != rng.shape or mask.dtype != np.bool_:
        raise ClusteringError(
            f"clustering valid_mask must be a bool array of shape {rng.shape}, got {mask.dtype} {mask.shape}"
        )
    if not is_real(beta_deg) or not (
        0.0 < float(beta_deg) < 90.0
    ):
        raise ClusteringError(f"clustering beta_deg must be in (0, 90) degrees, got {beta_deg!r}")
    lo, hi = _check_int("min_size", min_size), _check_int("max_size", max_size)
    if lo > hi:
        raise ClusteringError(f"clustering min_size ({lo}) must be <= max_size ({hi})")
    bad = _first_bad_range(rng)  # one pass (a per-frame cost) instead of three numpy ones
    if bad >= 0:
        r, c = divmod(int(bad), rng.shape[1])
        raise ClusteringError(f"clustering range_m must be finite and >= 0; pixel ({r}, {c}) is {rng[r, c].item()!r}")
    labels, _ = label_kernel(
        np.ascontiguousarray(rng, dtype=np.float32), np.ascontiguousarray(mask), *label_kernel_args(spec, beta_deg, lo, hi)
    )
    return labels


def label_kernel_args(spec: LidarSpec, beta_deg: float, min_size: int, max_size: int) -> tuple:
    """The arguments of :func:`label_kernel` / :func:`label_seeded_kernel` after the two images:
    sin / cos of ψ between rows and between columns, tan θ, the size bounds (values already
    validated by the caller)."""
    psi_v = -np.diff(spec.inclinations)  # > 0: rows are sorted top-down
    psi_h = spec.azimuth_resolution_rad
    return (np.sin(psi_v), np.cos(psi_v), math.sin(psi_h), math.cos(psi_h), math.tan(math.radians(float(beta_deg))),
            int(min_size), int(max_size))


__all__ = ["ClusteringError", "label_clusters", "label_kernel", "label_kernel_args", "label_seeded_kernel"]
