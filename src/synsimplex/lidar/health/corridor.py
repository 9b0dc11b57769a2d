"""Which cells of the range image must return, and which beams must hit the modelled road, in the
braking corridor ahead (docs/safety.md "Sensor health"; issue 18).

On a flat ground plane every downward beam of inclination θ < 0 hits the ground at the horizontal
distance d = H / tan(−θ) (H = mount height). The corridor's cells on that ring are the azimuths
|φ| ≤ atan(w / d) for a corridor of half-width w (m), one column of margin each side; only rings
whose flat-ground hit lies in (min_range, RANGE_USE·max_range) and at least the vehicle's
self-occlusion distance away are expected (nearer hits are hidden by the ego's own body).

A beam **must hit the modelled road** when, on every road of the road model (grade bound, pitch
tolerance: :func:`synsimplex.lidar.road_model.ground_range_interval`), its ground return lies
within the sensor's range: the far end of its interval — taken at the beam's inclination raised by
half the spacing to the beam above, the widest a return can sit in its row when rows are found by
inclination — is finite and below RANGE_USE·max_range. Only those beams are held to the
per-beam tests (a beam that may pass over a falling road may legitimately return nothing).

Tables are cached per (spec, corridor, self-occlusion, road model).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from synsimplex.lidar.road_model import RoadModel, ground_range_interval
from synsimplex.lidar.sensors import LidarSpec

#: only ground rings within this share of max_range are expected (slopes, range-limit rounding)
RANGE_USE = 0.9


@dataclass(frozen=True, eq=False)
class CorridorTable:
    """The expected corridor cells of one sensor geometry, grouped per beam (read-only arrays).

    Attributes:
        rows, cols: (N,) int64 expected cells, beam by beam, columns in azimuth order relative to
            the forward column (column c covers azimuth [c·res, (c+1)·res)).
        seg_start: (B + 1,) int64 start of each beam's cells in ``rows``/``cols``.
        seg_row: (B,) int64 the beam (row) of each group.
        seg_must: (B,) bool the beam must hit the modelled road (module docstring).
        seg_far_m: (B,) float64 the far end of the beam's ground interval at its table inclination, m.
        seg_cos: (B,) float64 cos of each beam's table inclination.
        cell_of: (B, n_cols) int32 the cell of each beam and relative column (−1: none).
    """

    rows: np.ndarray
    cols: np.ndarray
    seg_start: np.ndarray
    seg_row: np.ndarray
    seg_must: np.ndarray
    seg_far_m: np.ndarray
    seg_cos: np.ndarray
    cell_of: np.ndarray

    @property
    def n_cells(self) -> int:
        return int(len(self.rows))


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def _half_spacing_up(incl: np.ndarray) -> np.ndarray:
    """Half the inclination gap (rad) from each beam to the beam above (the top beam: its gap below)."""
    up = np.empty_like(incl)
    if len(incl) == 1:
        up[:] = 0.0
        return up
    up[1:] = 0.5 * (incl[:-1] - incl[1:])
    up[0] = up[1]
    return up


@lru_cache(maxsize=64)
def corridor_table(spec: LidarSpec, half_width_m: float, min_ground_distance_m: float = 0.0,
                   road: RoadModel | None = None) -> CorridorTable:
    """The corridor cells and beams of ``spec`` (module docstring); ``road`` None = the flat plane."""
    road = RoadModel.flat() if road is None else road
    h, n_cols = float(spec.mount_height_m), int(spec.n_cols)
    res = 2.0 * math.pi / n_cols
    incl = np.asarray(spec.beam_inclinations_rad, dtype=np.float64)
    _, far = ground_range_interval(incl + _half_spacing_up(incl), h, road)
    _, far_table = ground_range_interval(incl, h, road)
    rows, cols, start, seg_row, must, seg_far = [], [], [0], [], [], []
    for r, theta in enumerate(incl):
        if not theta < 0.0 or h <= 0.0:
            continue
        d = h / math.tan(-theta)
        rng3 = h / math.sin(-theta)
        if not (spec.min_range_m < rng3 < RANGE_USE * spec.max_range_m) or d < min_ground_distance_m:
            continue
        k = int(math.floor(math.atan2(half_width_m, d) / res))
        c = np.arange(-k - 1, k + 1) % n_cols
        rows.append(np.full(len(c), r))
        cols.append(c)
        start.append(start[-1] + len(c))
        seg_row.append(r)
        must.append(bool(math.isfinite(far[r]) and far[r] < RANGE_USE * spec.max_range_m))
        seg_far.append(float(far_table[r]))
    cat = (lambda xs: np.concatenate(xs).astype(np.int64)) if rows else (lambda xs: np.zeros(0, dtype=np.int64))
    return CorridorTable(
        rows=_frozen(cat(rows)), cols=_frozen(cat(cols)), seg_start=_frozen(np.asarray(start, dtype=np.int64)),
        seg_row=_frozen(np.asarray(seg_row, dtype=np.int64)), seg_must=_frozen(np.asarray(must, dtype=bool)),
        seg_far_m=_frozen(np.asarray(seg_far, dtype=np.float64)),
        seg_cos=_frozen(np.cos(incl[np.asarray(seg_row, dtype=np.int64)]) if seg_row else np.zeros(0)),
        cell_of=_frozen(_cell_map(cols, start, n_cols)),
    )


def _cell_map(cols: list[np.ndarray], start: list[int], n_cols: int) -> np.ndarray:
    """(B, n_cols) int32: the cell index of each beam and relative column, −1 where none."""
    out = np.full((len(cols), n_cols), -1, dtype=np.int32)
    for s, c in enumerate(cols):
        out[s, c] = np.arange(start[s], start[s] + len(c), dtype=np.int32)
    return out


def corridor_cells(spec: LidarSpec, half_width_m: float, min_ground_distance_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of the corridor cells the geometry must return (read-only int arrays; columns
    relative to the frame's +x): :func:`corridor_table`'s cells."""
    t = corridor_table(spec, float(half_width_m), float(min_ground_distance_m))
    return t.rows, t.cols


__all__ = ["RANGE_USE", "CorridorTable", "corridor_cells", "corridor_table"]
