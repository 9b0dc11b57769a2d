"""Angle-based ground removal on a range image (Bogoslavskyi & Stachniss; docs/design.md §"LiDAR safety
perception", "Making the guarantee true").

For two returns of the same column, the inclination angle of the segment joining them is
``α = atan2(|Δz|, |Δρ|)`` with ``ρ = hypot(x, y)`` the horizontal range (m) and ``z`` the height,
both taken from the returns' own coordinates. A pixel's α is always measured to the **next valid
pixel below it in its column**: empty cells are skipped, never treated as points at the origin,
and never filled (unlike the C++ reference's ``RepairDepth``, which inpaints holes before the
angle image — inpainted ranges are not measurements, and a verified detector must not reason
about returns that do not exist).

Three variants:

``noise_aware`` (default; issue 12)
    The ``verified`` column scan below with its flat test made robust to the sensor's stated
    range / inclination error bounds (:data:`RANGE_NOISE_BOUND_M`, :data:`ANGLE_NOISE_BOUND_RAD`):
    a segment is flat when it could be for some errors within the bounds *and* it rises no more
    than the stated road model allows after the previous ground segment (grade change ≤
    :data:`ROAD_GRADE_CHANGE_BOUND`, roughness :data:`ROAD_ROUGHNESS_RISE_M`: it bites across long
    gaps between beams, where 10° alone would take 1.8 m over 10 m for road); and after a stop a
    return within ``lowest_tol`` of the walk's local ground reference — or of a second one that
    follows the walk only where it is flat without noise slack — restarts the walk (neither
    reference moves on a restart, so restarts cannot climb a face). The detectability analysis
    carries the noise terms; the rise bound and the second reference only call more returns
    non-ground or the road past a face ground, so it stays a valid bound (docs/detectability.md).

``verified`` (the noise-free rule the VOD detectability analysis models)
    Per column, scan upwards from the lowest valid pixel. The **lowest** valid pixel is ground when
    the segment to the next valid pixel above is flat (α < threshold) *or* it lies within
    ``lowest_tol_m`` of the flat-ground plane ``z = −spec.mount_height_m``; a column's only valid
    pixel is ground only by the height test. Every further pixel is ground while its α to the
    pixel below is < threshold and the pixel below is ground; the first non-ground pixel ends
    the scan and every pixel above it is non-ground. So an obstacle face (α ≈ 90°) is never eaten
    from above, and at most the one return that touches the ground plane is lost.

``smoothed`` (PRBonn depth_clustering)
    α image as above (the lowest pixel takes the α of the segment to the pixel above), a
    Savitzky–Golay filter of ``window`` taps (quadratic, reflect-101 borders) along each column's
    *sequence of valid pixels*, then a breadth-first search from the lowest valid pixel of every
    column whose smoothed α ≤ 30° (PRBonn's start threshold), spreading to the 4-neighbours
    (azimuth wraps) while ``|α_s(a) − α_s(b)| < threshold``. Finally the ground mask is dilated
    vertically by ``(max(window − 2, 3) − 1) / 2`` rows (PRBonn's dilation kernel), onto valid
    pixels only. The BFS links adjacent valid pixels only: letting it jump over holes was tried
    and let the search climb onto uniform-α vertical faces (a wall, then a pedestrian beside it)
    through the gaps above box tops, swallowing them whole; an isolated ground return between
    holes stays non-ground instead (a false positive, not a miss). Better on rough real ground,
    but a face row can be swallowed, so its h_req is one beam higher (docs/design.md), and a vertical
    face that the search reaches at all is lost entirely (uniform α) — hence not the default.
"""

from __future__ import annotations

import functools
from fractions import Fraction
import math
from typing import Any

from synsimplex.errors import Error
from synsimplex.jit import kernel
import numpy as np

from synsimplex.lidar.ground_methods import METHODS, GroundMethod, GroundRemover, ground_method
from synsimplex.lidar.range_image import RangeImage, pixel_of, unvisited_neighbour
from synsimplex.lidar.sensors import LidarSpec
from synsimplex.validation import is_integer, is_real

#: stated bound on the range error |e| of one return (m) per sensor preset, used by the
#: ``noise_aware`` rule and its detectability analysis (datasheet accuracies: HDL-64E < 2 cm,
#: HDL-32E / VLP-16 ±2 cm / ±3 cm); any other sensor: :data:`DEFAULT_RANGE_NOISE_BOUND_M`
RANGE_NOISE_BOUND_M = {"hdl64": 0.02, "hdl32": 0.02, "vlp16": 0.03, "waymo-top": 0.02, "carla-64": 0.02,
                       "apollo-32": 0.02}
DEFAULT_RANGE_NOISE_BOUND_M = 0.03
#: stated bound on the inclination error of one return (rad), every sensor: 0.02° (a spinning
#: LiDAR's laser elevation is fixed; this covers calibration residue, not a mis-set beam table)
ANGLE_NOISE_BOUND_RAD = math.radians(0.02)
#: ``noise_aware`` road model (docs/detectability.md "Noise and road model"): between two
#: consecutive ground returns of a column the road's grade (Δz/Δρ, sensor frame) changes by at
#: most this (the stated ±5 % grade change) ...
ROAD_GRADE_CHANGE_BOUND = 0.05
#: ... and the surface stays within ±0.1 m of that piecewise grade line (bumps, camber, ruts), so
#: a ground return rises at most (s_prev + ROAD_GRADE_CHANGE_BOUND)·Δρ + this (m) above the
#: previous one, s_prev the previous ground segment's grade, beyond their noise slack
ROAD_ROUGHNESS_RISE_M = 0.2
SMOOTHED_START_DEG = 30.0  # PRBonn's start threshold for the BFS seeds


class GroundError(Error, ValueError):
    """Invalid ground-removal parameter; the message names the field and the value."""


@kernel
def _flat(z0, rho0, z1, rho1, tan_thr):
    """α = atan2(|Δz|, |Δρ|) < threshold, without trigonometry."""
    return abs(z1 - z0) < tan_thr * abs(rho1 - rho0)


@kernel
def _noise_slack(z, rho, sigma, sigma_angle):
    """Worst-case error of one return's (height, horizontal range) for a range error |e| ≤ sigma
    (m) along its ray and an inclination error |δ| ≤ sigma_angle (rad): the range error moves it
    by e·(ρ/d, z/d), the angle error by d·δ across the ray, i.e. by δ·(|z|, ρ) in (ρ, z) — so
    ±(sigma·|z|/d + sigma_angle·ρ) in height and ±(sigma·ρ/d + sigma_angle·|z|) horizontally
    (noise-aware rule, docs/lidar.md)."""
    d = math.sqrt(z * z + rho * rho)
    if d <= 0.0:
        return 0.0, 0.0
    return sigma * abs(z) / d + sigma_angle * rho, sigma * rho / d + sigma_angle * abs(z)


@kernel
def _flat_within_noise(z0, rho0, z1, rho1, tan_thr, sigma, sigma_angle, grade_prev=math.inf):
    """Could the segment from the lower-row return (z0, ρ0) to the upper-row one (z1, ρ1) be road
    for some errors within the bounds on both returns? Returns (flat, steepest grade it could have).

    Flat: |Δz| − ε_z < tan(thr)·(|Δρ| + ε_ρ), ε the two returns' worst-case slacks; and it rises no
    more than the road model allows after a ground segment of grade ``grade_prev`` (inf: none known
    — the angle test alone): (z1 − z0) − ε_z ≤ (grade_prev + ROAD_GRADE_CHANGE_BOUND)·(|Δρ| + ε_ρ) +
    ROAD_ROUGHNESS_RISE_M. The second test only bites across long gaps between beams, where the
    angle test alone takes a rise of tan(thr)·Δρ — 1.8 m over 10 m — for road (docs/detectability.md).
    The grade, (z1 − z0 + ε_z) / (|Δρ| − ε_ρ) (inf when that run could be 0), is the next segment's
    ``grade_prev`` when this one is accepted."""
    ez0, er0 = _noise_slack(z0, rho0, sigma, sigma_angle)
    ez1, er1 = _noise_slack(z1, rho1, sigma, sigma_angle)
    drho = abs(rho1 - rho0)
    run = drho + er0 + er1
    dz = z1 - z0
    slack_z = ez0 + ez1
    flat = abs(dz) - slack_z < tan_thr * run and (
        grade_prev == math.inf or dz - slack_z <= (grade_prev + ROAD_GRADE_CHANGE_BOUND) * run + ROAD_ROUGHNESS_RISE_M)
    short = drho - (er0 + er1)
    return flat, (dz + slack_z) / short if short > 1e-6 else math.inf


def verified_ground_kernel(range_m, xyz, tan_thr, ground_z, lowest_tol, sigma=0.0, restart=False, sigma_angle=0.0):
    """Column scan of the ``verified`` rule. Returns an (R, C) bool ground mask.

    Per column, bottom up: the lowest valid pixel is ground when within ``lowest_tol`` of
    ``ground_z`` or flat (α < threshold) to the next valid pixel above; from there the scan
    marks ground while consecutive valid pixels stay flat and stops at the first that is not.

    :func:`verified_ground_columns` over every column (a plain function, so that a cold start
    compiles one column-scan kernel, not two).
    """
    ground = np.empty(range_m.shape, dtype=np.bool_)  # every cell is cleared by the column scan
    verified_ground_columns(range_m, xyz, float(tan_thr), float(ground_z), float(lowest_tol),
                            np.arange(range_m.shape[1], dtype=np.int64), ground, float(sigma), bool(restart),
                            float(sigma_angle))
    return ground


@kernel
def verified_ground_columns(
    range_m, xyz, tan_thr, ground_z, lowest_tol, columns, ground, sigma=0.0, restart=False, sigma_angle=0.0
):
    """:func:`verified_ground_kernel` for the given columns only: overwrites ``ground[:, c]`` for
    every ``c`` in ``columns`` (each column's scan reads only that column). The columns are
    walked together row by row (per-column state), for memory locality."""
    n_rows = range_m.shape[0]
    n_sel = columns.shape[0]
    for r in range(n_rows):
        for j in range(n_sel):
            ground[r, columns[j]] = False
    # state: 0 = no valid pixel yet, 1 = lowest pixel seen, its ground test waits for the next
    # one, 2 = walking up the ground, 3 = done, 4 = stopped but may restart (noise_aware)
    # (int64 / float64 with the dtype spelled out: numba compiles one array constructor per
    # distinct call signature, and these are the ones the other stage kernels use)
    state = np.zeros(n_sel, dtype=np.int64)
    low_row = np.zeros(n_sel, dtype=np.int64)
    z_prev = np.zeros(n_sel, dtype=np.float64)
    rho_prev = np.zeros(n_sel, dtype=np.float64)
    # noise_aware: the local ground height a restart is measured against — the plane until a
    # ground pixel anchored by a height test (the plane test or a restart), then the last pixel
    # the flat test accepted on the walk from it (follows grades and a pitched mount)
    z_ref = np.full(n_sel, ground_z)
    anchored = np.zeros(n_sel, dtype=np.bool_)
    # noise_aware: a second restart reference (z_low at rho_low) that follows the same pixels only
    # where they are flat to it without noise slack — it stays at the road where the noisy test let
    # the walk climb a low face (dense beams: face pairs closer than the slack), so the road past
    # that face restarts instead of turning into phantom obstacles
    z_low = np.full(n_sel, ground_z)
    rho_low = np.zeros(n_sel)
    # noise_aware: the steepest grade the last flat-accepted ground segment could have (inf after
    # a height test: no segment yet) — bounds the next segment's rise (_flat_within_noise)
    grade_prev = np.full(n_sel, math.inf)
    for r in range(n_rows - 1, -1, -1):
        for j in range(n_sel):
            c = columns[j]
            st = state[j]
            if st == 3 or range_m[r, c] <= 0.0:
                continue
            x = np.float64(xyz[r, c, 0])
            y = np.float64(xyz[r, c, 1])
            z = np.float64(xyz[r, c, 2])
            rho = math.sqrt(x * x + y * y)
            if st == 0:  # the lowest valid pixel
                if abs(z - ground_z) <= lowest_tol:
                    ground[r, c] = True
                    state[j] = 2
                    anchored[j] = True
                    z_ref[j] = z
                    z_low[j] = z
                    rho_low[j] = rho
                else:
                    low_row[j] = r
                    state[j] = 1
            else:
                flat = False
                grade = math.inf
                if st != 4:  # st 1 or 2: the segment from the pixel below
                    if restart:
                        flat, grade = _flat_within_noise(
                            z_prev[j], rho_prev[j], z, rho, tan_thr, sigma, sigma_angle, grade_prev[j])
                    else:
                        flat = _flat(z_prev[j], rho_prev[j], z, rho, tan_thr)
                if flat:
                    if st == 1:  # the lowest pixel is ground after all (flat to this one)
                        ground[low_row[j], c] = True
                        state[j] = 2
                    ground[r, c] = True
                    if anchored[j]:
                        z_ref[j] = z
                        if restart and _flat(z_low[j], rho_low[j], z, rho, tan_thr):
                            z_low[j] = z
                            rho_low[j] = rho
                    grade_prev[j] = grade
                elif restart and (abs(z - z_ref[j]) <= lowest_tol or abs(z - z_low[j]) <= lowest_tol):
                    # noise_aware: a return at the local ground height restarts the walk above a
                    # stop (a self-return or a noisy pair below it). The reference stays where it
                    # was: chained restarts must not climb a face in steps of lowest_tol
                    ground[r, c] = True
                    state[j] = 2
                    anchored[j] = True
                    grade_prev[j] = math.inf
                else:
                    state[j] = 4 if restart else 3
                    continue
            z_prev[j] = z
            rho_prev[j] = rho


@kernel
def angle_image_kernel(range_m, xyz):
    """α (rad) of every valid pixel to the next valid pixel below; the lowest valid pixel of a
    column takes the α of the segment to the pixel above (0 if alone). Empty pixels: 0.
    Walks the image row by row (bottom up) with per-column state, for memory locality."""
    n_rows, n_cols = range_m.shape
    alpha = np.zeros((n_rows, n_cols), dtype=np.float32)
    below = np.full(n_cols, -1, dtype=np.int64)  # row of the last valid pixel seen in the column
    lowest = np.full(n_cols, -1, dtype=np.int64)
    rho_b = np.zeros(n_cols, dtype=np.float64)
    z_b = np.zeros(n_cols, dtype=np.float64)
    for r in range(n_rows - 1, -1, -1):
        for c in range(n_cols):
            if range_m[r, c] <= 0.0:
                continue
            x = np.float64(xyz[r, c, 0])
            y = np.float64(xyz[r, c, 1])
            z = np.float64(xyz[r, c, 2])
            rho = math.sqrt(x * x + y * y)
            if below[c] >= 0:
                a = math.atan2(abs(z - z_b[c]), abs(rho - rho_b[c]))
                alpha[r, c] = a
                if below[c] == lowest[c]:
                    alpha[lowest[c], c] = a
            else:
                lowest[c] = r
            below[c] = r
            rho_b[c] = rho
            z_b[c] = z
    return alpha


@kernel
def _reflect101(i, n):
    if n == 1:
        return 0
    period = 2 * (n - 1)
    i = abs(i) % period
    if i >= n:
        i = period - i
    return i


@kernel
def savgol_columns_kernel(range_m, alpha, coeffs):
    """Savitzky–Golay filter along each column's sequence of valid pixels (reflect-101 borders)."""
    n_rows, n_cols = range_m.shape
    half = coeffs.shape[0] // 2
    out = np.zeros_like(alpha)
    rows = np.empty(n_rows, dtype=np.int64)
    for c in range(n_cols):
        n = 0
        for r in range(n_rows):
            if range_m[r, c] > 0.0:
                rows[n] = r
                n += 1
        for k in range(n):
            s = 0.0
            if half <= k < n - half:  # interior: no border reflection
                for j in range(-half, half + 1):
                    s += coeffs[j + half] * alpha[rows[k + j], c]
            else:
                for j in range(-half, half + 1):
                    s += coeffs[j + half] * alpha[rows[_reflect101(k + j, n)], c]
            out[rows[k], c] = s
    return out


@kernel
def smoothed_ground_kernel(range_m, alpha_s, thr, start_thr, dilate_rows):
    """PRBonn's BFS on the smoothed angle image plus vertical dilation (valid pixels only)."""
    n_rows, n_cols = range_m.shape
    ground = np.zeros((n_rows, n_cols), dtype=np.bool_)
    queue = np.empty(n_rows * n_cols, dtype=np.int64)
    for c0 in range(n_cols):
        r0 = n_rows - 1
        while r0 >= 0 and range_m[r0, c0] <= 0.0:
            r0 -= 1
        if r0 < 0 or ground[r0, c0] or alpha_s[r0, c0] > start_thr:
            continue
        head = 0
        tail = 0
        ground[r0, c0] = True
        queue[tail] = r0 * n_cols + c0
        tail += 1
        while head < tail:
            r, c = pixel_of(queue[head], n_cols)
            head += 1
            a = alpha_s[r, c]
            for k in range(4):
                rr, cc, fresh = unvisited_neighbour(r, c, k, ground, range_m)
                if fresh and abs(alpha_s[rr, cc] - a) < thr:
                    ground[rr, cc] = True
                    queue[tail] = rr * n_cols + cc
                    tail += 1
    if dilate_rows <= 0:
        return ground
    out = ground.copy()
    for r in range(n_rows):
        for c in range(n_cols):
            if ground[r, c]:
                for d in range(1, dilate_rows + 1):
                    if r - d >= 0 and range_m[r - d, c] > 0.0:
                        out[r - d, c] = True
                    if r + d < n_rows and range_m[r + d, c] > 0.0:
                        out[r + d, c] = True
    return out


@functools.lru_cache(maxsize=16)
def _savgol_cached(window: int) -> np.ndarray:
    # the closed form of the quadratic fit's centre value, in exact fractions, each rounded once:
    # scipy's savgol_coeffs solves a least-squares system through LAPACK, whose last bits follow the
    # CPU's BLAS kernel (window 5 differs between OpenBLAS's SkylakeX and Zen kernels; docs/simulator.md
    # "Determinism across CPUs")
    m = (window - 1) // 2
    den = (2 * m - 1) * (2 * m + 1) * (2 * m + 3)
    taps = np.array([float(Fraction(3 * (3 * m * m + 3 * m - 1 - 5 * i * i), den)) for i in range(-m, m + 1)])
    taps.setflags(write=False)
    return taps


def savgol_coefficients(window: int) -> np.ndarray:
    """Quadratic Savitzky–Golay smoothing taps of an odd ``window`` ≥ 3 (PRBonn: window 5 →
    [−3, 12, 17, 12, −3]/35): c_i = 3(3m² + 3m − 1 − 5i²) / ((2m − 1)(2m + 1)(2m + 3)) for
    i = −m … m, m = (window − 1)/2 (Savitzky & Golay 1964), each the double nearest the fraction."""
    _check_window(window)
    return _savgol_cached(int(window))


def _check_window(window: Any) -> None:
    """GroundError unless ``window`` is an odd integer ≥ 3 (an even one would give window − 1 taps)."""
    if not is_integer(window) or window < 3 or window % 2 == 0:
        raise GroundError(f"ground window must be an odd integer >= 3, got {window!r}")


def _check_params(threshold_deg: float, method: str, window: int, lowest_tol_m: float) -> None:
    if not is_real(threshold_deg):
        raise GroundError(f"ground threshold_deg must be a number, got {threshold_deg!r}")
    if not (0.0 < float(threshold_deg) < 90.0):
        raise GroundError(f"ground threshold_deg must be in (0, 90) degrees, got {threshold_deg!r}")
    if method not in METHODS:
        raise GroundError(f"ground method must be one of {METHODS}, got {method!r}")
    _check_window(window)
    if not (math.isfinite(float(lowest_tol_m)) and lowest_tol_m >= 0.0):
        raise GroundError(f"ground lowest_tol_m must be finite and >= 0, got {lowest_tol_m!r}")


def range_noise_bound_m(spec: LidarSpec) -> float:
    """The stated range-error bound of ``spec``'s sensor (m), :data:`RANGE_NOISE_BOUND_M`."""
    return float(RANGE_NOISE_BOUND_M.get(spec.name, DEFAULT_RANGE_NOISE_BOUND_M))


def verified_kernel_args(
    spec: LidarSpec, threshold_deg: float, lowest_tol_m: float, method: str = "verified"
) -> tuple[float, float, float, float, bool, float]:
    """The column-scan kernels' rule arguments: tan of the threshold, the ground plane's z in the
    sensor frame (m), the lowest-pixel tolerance (m), the range-noise bound σ (m), whether the walk
    restarts at the local ground height, and the angle-noise bound (rad) — the last three only for
    ``noise_aware`` (else 0, False, 0)."""
    noisy = ground_method(method).noise_bounds
    return (math.tan(math.radians(float(threshold_deg))), -float(spec.mount_height_m), float(lowest_tol_m),
            range_noise_bound_m(spec) if noisy else 0.0, noisy, ANGLE_NOISE_BOUND_RAD if noisy else 0.0)


def ground_mask(
    range_image: RangeImage,
    threshold_deg: float = 10.0,
    method: GroundMethod = "noise_aware",
    window: int = 5,
    *,
    lowest_tol_m: float = 0.2,
) -> np.ndarray:
    """Ground pixels of a range image, (R, C) bool (True = ground; empty pixels are False).

    Args:
        range_image: from :func:`synsimplex.lidar.range_image.project`.
        threshold_deg: ground angle threshold, degrees in (0, 90) (Perception Simplex: 10°).
        method: ``"noise_aware"`` (default), ``"verified"`` or ``"smoothed"`` (module docstring).
        window: Savitzky–Golay window of the ``smoothed`` method (odd ≥ 3; ignored by ``verified``).
        lowest_tol_m: ``verified`` only: the lowest valid pixel of a column counts as ground when
            within this height of the plane ``z = −mount_height_m`` (m).
    """
    _check_params(threshold_deg, method, window, lowest_tol_m)
    if not isinstance(range_image, RangeImage):
        raise GroundError(f"ground_mask needs a RangeImage, got {type(range_image).__name__}")
    shape = range_image.spec.shape
    if range_image.range_m.shape != shape or range_image.xyz.shape != shape + (3,):
        raise GroundError(
            f"range image arrays must have the spec's shape {shape} (+3 for xyz), got "
            f"{range_image.range_m.shape} and {range_image.xyz.shape}"
        )
    thr = math.radians(float(threshold_deg))
    rng, xyz = range_image.range_m, range_image.xyz
    if ground_method(method).column_scan:
        return verified_ground_kernel(
            rng, xyz, *verified_kernel_args(range_image.spec, threshold_deg, lowest_tol_m, method)
        )
    alpha = angle_image_kernel(rng, xyz)
    alpha_s = savgol_columns_kernel(rng, alpha, savgol_coefficients(int(window)))
    dilate_rows = (max(int(window) - 2, 3) - 1) // 2
    return smoothed_ground_kernel(rng, alpha_s, thr, math.radians(SMOOTHED_START_DEG), dilate_rows)


def remover_mask(remover: GroundRemover, range_image: RangeImage, config: Any) -> np.ndarray:
    """Ground pixels, (R, C) bool, that ``remover`` (a ``ground_methods.GROUND_METHODS`` entry) gives
    ``range_image`` under ``config`` (a ``DetectorConfig``: its threshold, window and lowest-pixel
    tolerance). Here and not a method of the registry's entries, so the registry stays free of the
    kernels (docs/lidar.md "Ground removal")."""
    return ground_mask(range_image, config.ground_angle_deg, remover.name, config.smooth_window,
                       lowest_tol_m=config.lowest_ground_tol_m)


__all__ = [
    "GroundError",
    "ANGLE_NOISE_BOUND_RAD",
    "DEFAULT_RANGE_NOISE_BOUND_M",
    "METHODS",
    "RANGE_NOISE_BOUND_M",
    "ROAD_GRADE_CHANGE_BOUND",
    "ROAD_ROUGHNESS_RISE_M",
    "angle_image_kernel",
    "ground_mask",
    "range_noise_bound_m",
    "remover_mask",
    "savgol_coefficients",
    "savgol_columns_kernel",
    "smoothed_ground_kernel",
    "verified_ground_columns",
    "verified_ground_kernel",
    "verified_kernel_args",
]
