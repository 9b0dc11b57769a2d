"""LiDAR frame health: does this frame return what the sensor geometry must return where the
braking corridor needs it? (paper Assumption "No Sensor Failure" turned into a run-time monitor of
the validity domain; docs/safety.md "Sensor health"; docs/assurance.md).

On a flat ground plane every downward beam of inclination θ < 0 hits the ground at the horizontal
distance d = h / tan(−θ) (h = mount height). If nothing nearer blocks it, it returns there; if
something does, it returns nearer. Either way a working sensor *must* return in that cell when
min_range < 3-D range and d lies within the sensor's range. The cells that matter are those of
the braking corridor ahead: on the ground ring at distance d, the azimuths |φ| ≤ atan(w / d) for
a corridor of half-width w (m). :func:`frame_health` counts, in those cells, the valid returns
against the expected ones and estimates the range noise; a frame whose share of valid returns is
below ``min_valid_share``, with a dark azimuth gap wider than ``max_dark_columns`` columns, or
whose range noise exceeds ``max_range_noise_m`` cannot support the detection guarantee there.

Pure functions on arrays (no state); the expected-cell mask is cached per (spec, corridor).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Literal

import numpy as np

from synsimplex.lidar.range_image import RangeImage
from synsimplex.lidar.sensors import LidarSpec

Verdict = Literal["ok", "blind", "dropout", "blackout", "noisy"]

#: defaults of the health test (docs/safety.md "Sensor health" gives the reasoning)
DEFAULT_CORRIDOR_HALF_WIDTH_M = 1.5  # ego half width (1.0 m) + 0.5 m: the swept corridor ahead
DEFAULT_MIN_VALID_SHARE = 0.8  # below: dropout the guarantee's min-points count does not model
DEFAULT_MAX_DARK_COLUMNS = 2  # a run of wider dark columns can hide a pedestrian-width gap
DEFAULT_MAX_RANGE_NOISE_M = 0.1  # 5x a survey LiDAR's 2 cm; the adjust() offset absorbs 0.1 m
#: only ground rings within this share of max_range are expected (slopes, range-limit rounding)
RANGE_USE = 0.9
#: robust σ from the median absolute first difference of i.i.d. noise: σ = MAD(Δr)·1.4826/√2
_MAD_TO_SIGMA = 1.4826 / math.sqrt(2.0)
_MIN_NOISE_PAIRS = 20  # fewer neighbour pairs: no noise estimate


@dataclass(frozen=True)
class FrameHealth:
    """The health of one frame in the braking corridor (docs/safety.md "Sensor health").

    Attributes:
        verdict: ``"ok"``, or why the layer cannot see there: ``"blind"`` (no valid return in the
            corridor), ``"dropout"`` (valid share below the threshold), ``"blackout"`` (a dark
            azimuth gap), ``"noisy"`` (range noise above the model).
        ok: verdict == "ok".
        reason: one line naming the measured values and the thresholds.
        expected_cells: corridor cells the geometry must return.
        valid_cells: of those, the cells holding a return.
        valid_share: valid / expected (0 when nothing is expected).
        dark_run_columns: widest run of adjacent corridor columns with no valid expected cell.
        range_noise_m: robust range-noise estimate in the corridor, m (None: too few pairs).
        dropped: drop counts per reason: the projection's (``nonfinite``, ``too_close``, ...)
            plus ``corridor_missing`` = expected − valid.
    """

    verdict: Verdict
    ok: bool
    reason: str
    expected_cells: int
    valid_cells: int
    valid_share: float
    dark_run_columns: int
    range_noise_m: float | None
    dropped: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict:
        """A JSON-ready dict (for ``synsimplex detect --json``)."""
        return {
            "verdict": self.verdict,
            "ok": self.ok,
            "reason": self.reason,
            "expected_cells": self.expected_cells,
            "valid_cells": self.valid_cells,
            "valid_share": round(self.valid_share, 6),
            "dark_run_columns": self.dark_run_columns,
            "range_noise_m": None if self.range_noise_m is None else round(self.range_noise_m, 6),
            "dropped": dict(self.dropped),
        }


@lru_cache(maxsize=32)
def corridor_cells(spec: LidarSpec, half_width_m: float, min_ground_distance_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of the corridor cells the geometry must return (read-only int arrays): for
    each downward beam whose flat-ground hit lies in (min_range, RANGE_USE·max_range) and at least
    ``min_ground_distance_m`` away horizontally (nearer hits are hidden by the ego's own body, a
    per-vehicle calibration: 0 = no self-occlusion), the columns with |azimuth| ≤
    atan(half_width / ground distance) (docs/safety.md "Sensor health")."""
    h = float(spec.mount_height_m)
    n_cols = int(spec.n_cols)
    res = 2.0 * math.pi / n_cols
    rows, cols = [], []
    for r, theta in enumerate(spec.beam_inclinations_rad):
        if not theta < 0.0 or h <= 0.0:
            continue
        d = h / math.tan(-theta)
        rng3 = h / math.sin(-theta)
        if not (spec.min_range_m < rng3 and rng3 < RANGE_USE * spec.max_range_m) or d < min_ground_distance_m:
            continue
        k = int(math.floor(math.atan2(half_width_m, d) / res))
        c = np.arange(-k - 1, k + 1) % n_cols  # column c covers azimuth [c·res, (c+1)·res)
        rows.append(np.full(len(c), r))
        cols.append(c)
    if not rows:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty
    out_r, out_c = np.concatenate(rows).astype(np.int64), np.concatenate(cols).astype(np.int64)
    out_r.setflags(write=False)
    out_c.setflags(write=False)
    return out_r, out_c


def _widest_dark_run(cols: np.ndarray, valid: np.ndarray, n_cols: int, forward_col: int = 0) -> int:
    """Widest run of adjacent columns (azimuth order, wrapping at 0) in which no expected cell
    is valid, over the corridor's columns (centred on column ``forward_col``)."""
    used = np.zeros(n_cols, dtype=bool)
    lit = np.zeros(n_cols, dtype=bool)
    used[cols] = True
    lit[cols[valid]] = True
    # walk from the first column behind the corridor (ahead spans the 0 wrap)
    dark = used & ~lit
    if not dark.any():
        return 0
    order = (np.arange(n_cols) + forward_col + n_cols // 2) % n_cols  # from behind, round to behind
    seq = dark[order]
    best = run = 0
    for x in seq.tolist():
        run = run + 1 if x else 0
        best = max(best, run)
    return best


def _range_noise(rows: np.ndarray, cols: np.ndarray, range_m: np.ndarray, valid: np.ndarray) -> float | None:
    """Robust σ of the range noise (m) from first differences between azimuth neighbours on the
    same ring (flat ground and smooth faces change little from column to column; edges are few
    and the median ignores them); None with fewer than _MIN_NOISE_PAIRS pairs."""
    r = range_m[rows, cols].astype(np.float64)
    same = (rows[1:] == rows[:-1]) & valid[1:] & valid[:-1] & (cols[1:] != cols[:-1])
    if int(same.sum()) < _MIN_NOISE_PAIRS:
        return None
    diffs = np.abs(r[1:] - r[:-1])[same]
    return float(np.median(diffs) * _MAD_TO_SIGMA)


def frame_health(
    frame: RangeImage,
    *,
    corridor_half_width_m: float = DEFAULT_CORRIDOR_HALF_WIDTH_M,
    min_valid_share: float = DEFAULT_MIN_VALID_SHARE,
    max_dark_columns: int = DEFAULT_MAX_DARK_COLUMNS,
    max_range_noise_m: float | None = DEFAULT_MAX_RANGE_NOISE_M,
    min_ground_distance_m: float = 0.0,
    forward_rad: float = 0.0,
) -> FrameHealth:
    """Health of one organized frame in the braking corridor ahead (module docstring).

    Args:
        frame: the frame (a point cloud is first projected: ``lidar.range_image.project``; the
            detector's ``Detection.range_image`` is that projection).
        corridor_half_width_m: half-width w of the corridor ahead, m.
        min_valid_share: smallest acceptable valid / expected share, in (0, 1].
        max_dark_columns: widest acceptable run of dark corridor columns.
        max_range_noise_m: largest acceptable range-noise σ, m (None: not checked).
        min_ground_distance_m: flat-ground hits nearer than this (m, horizontal) are hidden by
            the ego's own body and not expected (:func:`corridor_cells`).
        forward_rad: azimuth of the vehicle's forward direction in the frame, rad (0: the
            frame's +x, as the safety layer's ego-aligned frames; nuScenes LIDAR_TOP: +π/2).
    """
    if not isinstance(frame, RangeImage):
        raise TypeError(f"frame_health needs a RangeImage, got {type(frame).__name__}")
    rows, cols = corridor_cells(frame.spec, float(corridor_half_width_m), float(min_ground_distance_m))
    n_cols = int(frame.spec.n_cols)
    forward_col = int(round(float(forward_rad) / (2.0 * math.pi / n_cols))) % n_cols
    if forward_col:
        cols = (cols + forward_col) % n_cols
    rng = np.asarray(frame.range_m)
    valid = np.isfinite(rng[rows, cols]) & (rng[rows, cols] > 0)
    expected, n_valid = int(len(rows)), int(valid.sum())
    share = n_valid / expected if expected else 0.0
    dark = _widest_dark_run(cols, valid, n_cols, forward_col) if expected else 0
    noise = _range_noise(rows, cols, rng, valid) if n_valid else None
    dropped = {k: int(v) for k, v in frame.dropped.items()}
    dropped["corridor_missing"] = expected - n_valid
    what = f"{n_valid}/{expected} corridor cells valid ({share:.0%}, need {min_valid_share:.0%})"
    if not expected:
        verdict, reason = "blind", "no corridor cell is expected from this geometry (no downward beam in range)"
    elif n_valid == 0:
        verdict, reason = "blind", f"blind frame: {what}"
    elif share < min_valid_share:
        verdict, reason = "dropout", f"dropout: {what}"
    elif dark > max_dark_columns:
        verdict, reason = "blackout", f"sector blackout: {dark} adjacent dark columns ahead (> {max_dark_columns}); {what}"
    elif max_range_noise_m is not None and noise is not None and noise > max_range_noise_m:
        verdict, reason = "noisy", f"range noise {noise:.3f} m > {max_range_noise_m:g} m (the noise model); {what}"
    else:
        verdict, reason = "ok", what
    return FrameHealth(verdict, verdict == "ok", reason, expected, n_valid, share, dark, noise, dropped)


__all__ = ["FrameHealth", "Verdict", "corridor_cells", "frame_health"]
