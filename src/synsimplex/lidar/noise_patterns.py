"""Bounded worst-case noise with structured sign patterns, for the closed-loop boundary world
(docs/experiments.md "Boundary falsification"; the noise model of the ``noise_aware`` ground rule,
docs/detectability.md "Noise and road model": a range error |e| ≤ σ along each ray and an
inclination error |δ| ≤ σ_a per return, no azimuth error).

:func:`lidar.raycast.noise.with_bounded_range_noise` draws the signs at random; a random pattern
almost never lines up against the detector. Here every return's range error is ``s_r(row, col)·σ``
and its inclination error ``s_a(row, col)·σ_a`` for a named pattern of signs (:data:`PATTERNS`):

* range ``near`` / ``far``: every return nearer / farther (the obstacle's distance off by σ: the
  margin ``adjust`` must absorb it), ``rows`` / ``rows-inv`` alternating per beam row,
  ``cols`` alternating per azimuth column, ``checker`` both;
* inclination ``up`` / ``down`` (the face's top row seen higher / lower), ``rows`` / ``rows-inv``.

The ``rows`` range pattern with the opposite ``rows`` inclination pattern is the one that makes
the ground test call a face ground: of two vertically adjacent face returns the lower one is seen
nearer and higher, the upper one farther and lower, so their height step shrinks by 2·ρ·σ_a and
their range step grows by 2σ (``|Δz| < tanθ·|Δρ|`` + slack is the ground test); one of the two
parities lines up any given pair. Rows are indexed as the spec's beams (row 0 = the highest).
"""

from __future__ import annotations

import functools
import math
from dataclasses import replace

import numpy as np

from synsimplex.errors import Error
from synsimplex.jit import kernel
from synsimplex.lidar.range_image import RangeImage, replaced_frame
from synsimplex.lidar.raycast import pool as frame_pool


class NoisePatternError(Error, ValueError):
    """Unknown pattern or bad bounds; the message names the value."""


def _rows(shape: tuple[int, int], inverse: bool) -> np.ndarray:
    r = np.arange(shape[0])[:, None] % 2
    return np.broadcast_to(np.where((r == 1) ^ inverse, 1.0, -1.0), shape)


def _cols(shape: tuple[int, int]) -> np.ndarray:
    c = np.arange(shape[1])[None, :] % 2
    return np.broadcast_to(np.where(c == 1, 1.0, -1.0), shape)


_RANGE_SIGNS = {
    "near": lambda s: -np.ones(s), "far": lambda s: np.ones(s),
    "rows": lambda s: _rows(s, False), "rows-inv": lambda s: _rows(s, True),
    "cols": _cols, "checker": lambda s: _rows(s, False) * _cols(s),
}
_ANGLE_SIGNS = {
    "up": lambda s: np.ones(s), "down": lambda s: -np.ones(s),
    "rows": lambda s: _rows(s, False), "rows-inv": lambda s: _rows(s, True),
}

#: every pattern name ``"<range signs>/<inclination signs>"`` (24)
PATTERNS: tuple[str, ...] = tuple(f"{r}/{a}" for r in _RANGE_SIGNS for a in _ANGLE_SIGNS)


def pattern_signs(pattern: str, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """The (range, inclination) sign arrays, (R, C) of ±1, of ``pattern`` (:data:`PATTERNS`)."""
    r, _, a = str(pattern).partition("/")
    if r not in _RANGE_SIGNS or a not in _ANGLE_SIGNS:
        raise NoisePatternError(f"unknown noise pattern {pattern!r}; use one of {', '.join(PATTERNS)}")
    return np.asarray(_RANGE_SIGNS[r](shape), dtype=np.float64), np.asarray(_ANGLE_SIGNS[a](shape), dtype=np.float64)


@functools.lru_cache(maxsize=16)
def _frame_signs(pattern: str, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """:func:`pattern_signs`, read-only, made once per pattern and frame shape (issue 19: two
    full-frame arrays per frame cost more than the noise of a frame delta's columns)."""
    s_r, s_a = (np.array(a) for a in pattern_signs(pattern, shape))
    for a in (s_r, s_a):
        a.setflags(write=False)
    return s_r, s_a


def _perturb(range_m: np.ndarray, xyz: np.ndarray, s_r: np.ndarray, s_a: np.ndarray,
             bound_m: float, angle_bound_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """Range and xyz arrays (float32) with the signed errors applied to every valid cell: the
    columns kernel over every column (1.7x faster than the numpy form it replaced, the same floats:
    tests/lidar/test_noise_kernel.py keeps that form as the oracle)."""
    out_range = np.empty(range_m.shape, dtype=np.float32)
    out_xyz = np.empty(range_m.shape + (3,), dtype=np.float32)
    columns = np.arange(range_m.shape[1], dtype=np.int64)
    _perturb_columns_kernel(range_m, xyz, s_r, s_a, columns, float(bound_m), float(angle_bound_rad), out_range, out_xyz)
    return out_range, out_xyz


@kernel
def _perturb_columns_kernel(range_m, xyz, s_r, s_a, columns, bound_m, angle_bound_rad, out_range, out_xyz):
    """The signed errors of the (R, C) frame's ``columns``, written into those columns of
    ``out_range`` / ``out_xyz``: per valid cell (range > 0) the range moved by s_r·bound along the
    ray (at least 1 mm) and the inclination by s_a·angle_bound, azimuth kept; empty cells stay 0.
    (The operations of the numpy form it was written from, in order, with libm's hypot, atan2,
    cos and sin as numpy's: the same floats, tested bit for bit on every pattern.)"""
    for r in range(range_m.shape[0]):
        for j in range(columns.shape[0]):
            c = columns[j]
            d0 = np.float64(range_m[r, c])
            if not d0 > 0.0:  # an empty cell stays empty
                out_range[r, c] = 0.0
                for k in range(3):
                    out_xyz[r, c, k] = 0.0
                continue
            x, y, z = np.float64(xyz[r, c, 0]), np.float64(xyz[r, c, 1]), np.float64(xyz[r, c, 2])
            rho = math.hypot(x, y)
            incl = math.atan2(z, rho) + s_a[r, c] * angle_bound_rad
            d_new = max(d0 + s_r[r, c] * bound_m, 1e-3)
            scale = d_new * math.cos(incl) / rho if rho > 0.0 else 0.0
            out_range[r, c] = np.float32(d_new)
            out_xyz[r, c, 0] = np.float32(x * scale)
            out_xyz[r, c, 1] = np.float32(y * scale)
            out_xyz[r, c, 2] = np.float32(d_new * math.sin(incl))


#: the noisy empty-road frame per (base frame, pattern, bounds): (base, noisy base)
_NOISY_BASES: dict[tuple, tuple[RangeImage, RangeImage]] = {}


def with_patterned_noise(image: RangeImage, pattern: str, bound_m: float, angle_bound_rad: float) -> RangeImage:
    """The organized frame with every return's range moved by ``s_r·bound_m`` (m) along its ray
    and its inclination by ``s_a·angle_bound_rad`` (rad), azimuth kept, each return in its own
    cell (an organized driver's ring and azimuth index; module docstring).

    The signs are a fixed function of the cell, so a frame that claims to equal its empty-road
    base outside a few columns (:class:`~synsimplex.lidar.range_image.FrameDelta`) keeps that
    claim against the noisy base: only those columns are recomputed and the detector may still
    redo only them (same arrays as the full computation, cell for cell)."""
    from synsimplex.lidar.range_image import FrameDelta

    for name, v in (("bound_m", bound_m), ("angle_bound_rad", angle_bound_rad)):
        if not (math.isfinite(float(v)) and v >= 0.0):
            raise NoisePatternError(f"with_patterned_noise {name} must be finite and >= 0, got {v!r}")
    s_r, s_a = _frame_signs(str(pattern), image.shape)
    bound, angle = float(bound_m), float(angle_bound_rad)
    delta = image.delta
    if delta is None or not delta.holds_for(image):
        range_m, xyz = _perturb(image.range_m, image.xyz, s_r, s_a, bound, angle)
        return replaced_frame(image, range_m=range_m, xyz=xyz, delta=None)
    key = (id(delta.base), pattern, bound, angle)
    cached = _NOISY_BASES.get(key)
    if cached is None or cached[0] is not delta.base:
        if len(_NOISY_BASES) > 32:
            _NOISY_BASES.clear()
        base_r, base_xyz = _perturb(delta.base.range_m, delta.base.xyz, s_r, s_a, bound, angle)
        for a in (base_r, base_xyz):
            a.setflags(write=False)
        cached = _NOISY_BASES[key] = (delta.base, replace(delta.base, range_m=base_r, xyz=base_xyz, delta=None))
    noisy_base = cached[1]
    cols = delta.columns
    base_arrays = (noisy_base.range_m, noisy_base.xyz)
    range_m, xyz = frame_pool.take("noise_patterns", base_arrays)  # = copies of the noisy base
    if len(cols):  # (the frame's own columns, in place: _perturb of those columns)
        _perturb_columns_kernel(image.range_m, image.xyz, s_r, s_a, np.asarray(cols, dtype=np.int64), bound, angle,
                                range_m, xyz)
    for a in (range_m, xyz):
        a.setflags(write=False)
    frame_pool.keep("noise_patterns", base_arrays, (range_m, xyz), cols)
    return replaced_frame(image, range_m=range_m, xyz=xyz, delta=FrameDelta(noisy_base, cols, range_m, xyz))


def with_stated_bounded_noise(image: RangeImage, pattern: str) -> RangeImage:
    """:func:`with_patterned_noise` at the sensor's stated bounds, the ones the ``noise_aware``
    rule and its analysis use (lidar/ground.py ``range_noise_bound_m``, ``ANGLE_NOISE_BOUND_RAD``:
    one source). Organized frames only (NoisePatternError otherwise)."""
    from synsimplex.lidar.ground import ANGLE_NOISE_BOUND_RAD, range_noise_bound_m

    if not isinstance(image, RangeImage):
        raise NoisePatternError(f"noise pattern {pattern!r} needs an organized frame (RangeImage), "
                                f"got {type(image).__name__}")
    return with_patterned_noise(image, pattern, range_noise_bound_m(image.spec), ANGLE_NOISE_BOUND_RAD)


def noise_distance_offset_m(bound_m: float, angle_bound_rad: float, range_m: float) -> float:
    """The largest horizontal distance error (m) of a return within ``range_m`` (m) under these
    bounds: |Δρ| ≤ |e| + d·|δ| (the range error along the ray, and the arc of the inclination
    error); what ``adjust`` must take off the measured distance (adjust(d) = d − this)."""
    return float(bound_m) + float(range_m) * float(angle_bound_rad)


__all__ = ["NoisePatternError", "PATTERNS", "noise_distance_offset_m", "pattern_signs", "with_patterned_noise",
           "with_stated_bounded_noise"]
