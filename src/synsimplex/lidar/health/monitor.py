"""The frame-health monitor of one sensor and one set of thresholds: everything a frame's check
needs that does not depend on the frame, built once, and one kernel call per frame
(docs/safety.md "Sensor health"; issue 19: the check ≤ 10 % of the detection's time).

:class:`FrameMonitor` holds the corridor table in absolute frame columns, the must-hit beams, the
wedge geometry, the dark-run walk and the scratch arrays; per FrameDelta base it keeps the base's
per-cell results so that a derived frame redoes only its changed columns
(:func:`~synsimplex.lidar.health.delta.delta_pass`). :func:`frame_health` is the monitor looked
up by its arguments; the safety layer keeps its monitor (safety/sensing.py).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from synsimplex.lidar.ground import range_noise_bound_m
from synsimplex.lidar.health.corridor import RANGE_USE, corridor_table
from synsimplex.lidar.health.frame import (
    DEFAULT_CORRIDOR_HALF_WIDTH_M, DEFAULT_MAX_BEAM_OFF_SHARE, DEFAULT_MAX_DARK_COLUMNS, DEFAULT_MIN_BEAM_SHARE,
    DEFAULT_MIN_VALID_SHARE, MIN_SUPPORTED_CELLS, SENSOR_BOUND, BeamFault, FrameHealth, _beam_faults, _verdict,
    beam_fault_reason, monitored_road, sensor_noise_limit_m,
)
from synsimplex.lidar.health.kernels import (
    BIT_GROUND_HIGH, F_PAIRS, F_RHOS, F_SCALARS, I_CELL_ROWS, I_COL_CELLS, I_COL_VALID, I_COUNTS, I_HEADER, I_SEG_MUST,
    I_SEG_START, N_COUNTS, N_FLOAT, N_INT, frame_pass, surviving_beam_faults,
)
from synsimplex.lidar.health.delta import delta_pass
from synsimplex.lidar.range_image import RangeImage
from synsimplex.lidar.road_model import RoadModel
from synsimplex.lidar.sensors import LidarSpec


_BOOL = np.dtype(np.bool_)


def _noise_limit(spec: LidarSpec, max_range_noise_m: float | str | None) -> float | None:
    if isinstance(max_range_noise_m, str):
        if max_range_noise_m != SENSOR_BOUND:
            raise ValueError(f"max_range_noise_m must be a number, None or {SENSOR_BOUND!r}, got {max_range_noise_m!r}")
        return sensor_noise_limit_m(spec)
    return None if max_range_noise_m is None else float(max_range_noise_m)


def _walk(cols: np.ndarray, forward_col: int, n_cols: int) -> tuple[np.ndarray, np.ndarray]:
    """The corridor's columns in the dark-run walk's order (from behind the vehicle round to
    behind: the corridor ahead spans the 0 wrap) and their steps from its start."""
    start = (forward_col + n_cols // 2) % n_cols
    k = np.unique((np.unique(cols) - start) % n_cols)
    return np.ascontiguousarray((k + start) % n_cols, dtype=np.int64), k.astype(np.int64)


def _column_cells(cols: np.ndarray, seg_start: np.ndarray, n_cols: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The corridor cells of each frame column, shallow beam to steep: (n_cols + 1,) starts into
    the (n_cells,) cell indices and their beam segments (delta_pass's column walk)."""
    seg = np.repeat(np.arange(len(seg_start) - 1), np.diff(seg_start))
    cell = np.arange(len(cols))
    order = np.lexsort((cell, seg, cols))
    start = np.zeros(n_cols + 1, dtype=np.int64)
    np.cumsum(np.bincount(cols, minlength=n_cols), out=start[1:])
    return start, np.ascontiguousarray(cell[order], dtype=np.int64), np.ascontiguousarray(seg[order], dtype=np.int64)


def _no_text() -> str:
    return ""


_NO_FAULTS = ((), _no_text)  # (beam faults, their reason text) of a frame without any


def _pack(ints: list[np.ndarray], floats: list[np.ndarray], min_supported: int,
          scalars: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray, list[np.ndarray], list[np.ndarray]]:
    """The kernels' packed tables (the layout of ``kernels.I_HEADER``: one int64 and one float64
    array instead of 20 arguments) and views of their segments, in the order given."""
    assert len(ints) == N_INT and len(floats) == N_FLOAT and len(scalars) == F_SCALARS
    i_bounds = I_HEADER + np.concatenate([[0], np.cumsum([len(a) for a in ints])])
    f_bounds = F_SCALARS + np.concatenate([[0], np.cumsum([len(a) for a in floats])])
    tab_i = np.concatenate([np.asarray(a, dtype=np.int64) for a in ([min_supported], i_bounds, f_bounds, *ints)])
    tab_f = np.concatenate([np.asarray(a, dtype=np.float64) for a in (scalars, *floats)])
    return (tab_i, tab_f, [tab_i[a:b] for a, b in zip(i_bounds[:-1], i_bounds[1:])],
            [tab_f[a:b] for a, b in zip(f_bounds[:-1], f_bounds[1:])])


class FrameMonitor:
    """The health check of frames of ``spec`` with fixed thresholds (:func:`frame_health`'s
    arguments but the frame and the ground mask). Not thread-safe: it reuses scratch arrays."""

    def __init__(self, spec: LidarSpec, *, corridor_half_width_m: float = DEFAULT_CORRIDOR_HALF_WIDTH_M,
                 min_valid_share: float = DEFAULT_MIN_VALID_SHARE, max_dark_columns: int = DEFAULT_MAX_DARK_COLUMNS,
                 max_range_noise_m: float | str | None = SENSOR_BOUND, min_ground_distance_m: float = 0.0,
                 forward_rad: float = 0.0, road: RoadModel | None = None, beam_check: bool = True,
                 min_beam_share: float = DEFAULT_MIN_BEAM_SHARE,
                 max_beam_off_share: float = DEFAULT_MAX_BEAM_OFF_SHARE) -> None:
        self.spec = spec
        self.road = road = monitored_road(RoadModel() if road is None else road)
        self.table = t = corridor_table(spec, float(corridor_half_width_m), float(min_ground_distance_m), road)
        n_cols = int(spec.n_cols)
        self.forward_col = fwd = int(round(float(forward_rad) / (2.0 * math.pi / n_cols))) % n_cols
        self.limit = _noise_limit(spec, max_range_noise_m)
        self.min_valid_share, self.max_dark_columns = min_valid_share, max_dark_columns
        self.beam_check, self.min_beam_share, self.max_beam_off_share = beam_check, min_beam_share, max_beam_off_share
        self.band = range_noise_bound_m(spec)  # the noise bound widens the road wedge (one source)
        n_seg = len(t.seg_row)
        must = t.seg_must if beam_check else np.zeros(n_seg, dtype=bool)
        cols = np.ascontiguousarray((t.cols + fwd) % n_cols, dtype=np.int64)
        gamma = road.slope_bound_rad
        self.expected = n = t.n_cells
        self.beams_checked = n_seg if beam_check else 0
        self._cols = cols
        seg_max = int(np.diff(t.seg_start).max(initial=0))
        # the kernels' packed tables (kernels.I_* / F_* segments; scratch included), built once
        self._tab_i, self._tab_f, segs, self._f_segs = _pack(
            [cols, t.seg_start, t.seg_row, must, *_walk(cols, fwd, n_cols), t.rows, *_column_cells(cols, t.seg_start, n_cols),
             np.zeros(n_seg * N_COUNTS), np.zeros(n_cols), np.zeros(n)],
            [t.seg_cos, np.zeros(n_cols), np.zeros(max(n, 1)), np.zeros(n), np.zeros(max(n, 1)), np.zeros(max(n, 1)),
             np.zeros(n), np.zeros(seg_max), np.zeros(4 * seg_max)],
            MIN_SUPPORTED_CELLS, (float(spec.max_range_m) * RANGE_USE, float(spec.mount_height_m), math.sin(gamma),
                                  math.cos(gamma), self.band, float(min_beam_share), float(max_beam_off_share)))
        # the per-cell bits, delta_pass's marks (0 between calls), one beam's bits
        self._tab_u8 = np.zeros(2 * n + seg_max, dtype=np.uint8)
        self._counts = segs[I_COUNTS].reshape(n_seg, N_COUNTS)  # (the last frame's, as measure returns them)
        self._segs = segs
        self._no_ground = np.zeros((1, 1), dtype=np.bool_)
        self._bases: dict[int, tuple] = {}
        # (valid cells, (noise, dark run) or None after a beam fault, raw drop counts, their keys, FrameHealth)
        self._last: tuple | None = None
        self._verdicts: dict[tuple[int, int], tuple] = {}  # (valid cells, dark run) -> (verdict, reason)
        self._fault_cache: dict[bytes, tuple] = {}  # per-beam counts -> (beam faults, their reason text)

    def __call__(self, frame: RangeImage, ground: np.ndarray | None = None) -> FrameHealth:
        """The health of ``frame`` (of this monitor's sensor; ``ground``: the detector's (R, C)
        ground mask, which enables the "ground above the model" test). The common frame's path
        in one function — the argument checks, :meth:`_pass`'s delta pass from a known base, and
        :meth:`_health`'s "the last FrameHealth again" — the rest in those methods (issue 19,
        fh9: the Python around the kernel was a quarter of the stage in the campaign loop)."""
        if frame.__class__ is not RangeImage and not isinstance(frame, RangeImage):
            raise TypeError(f"frame_health needs a RangeImage, got {type(frame).__name__}")
        spec = frame.spec
        if spec is not self.spec and spec != self.spec:
            raise ValueError(f"frame of sensor {spec.name!r} checked by the monitor of {self.spec.name!r}")
        range_m = frame.range_m
        if ground is None or not self.beam_check:
            g, use_ground = self._no_ground, False
        else:
            # (np.asarray's own dtype resolution costs more than the test that it has nothing to do)
            g = ground if ground.__class__ is np.ndarray and ground.dtype is _BOOL else np.asarray(ground, dtype=np.bool_)
            if g.shape != range_m.shape:
                raise ValueError(f"ground mask shape {g.shape} is not the frame's {range_m.shape}")
            use_ground = True
        delta = frame.delta
        entry = self._bases.get(id(delta.base)) if delta is not None else None
        if entry is None or entry[0] is not delta.base or entry[1] is None or not delta.holds_for(frame):
            res = self._pass(frame, g, use_ground)  # (no delta, a new base, or one without a delta pass)
        else:
            res = delta_pass(range_m, frame.xyz, g, use_ground, delta.columns, self._tab_i, self._tab_f, self._tab_u8,
                             *entry[1])
            if res[0] < 0:
                res = frame_pass(range_m, frame.xyz, g, use_ground, 0, self._tab_i, self._tab_f, self._tab_u8)
        last = self._last
        if not res[4] and last is not None and last[0] == res[0] and last[1] == (res[2], res[3]):
            raw = frame.dropped
            if last[2] == raw and last[3] == list(raw):
                return last[4]  # (_health's first test, for a frame with no failing beam)
        return self._health(frame, res)

    def measure(self, frame: RangeImage, ground: np.ndarray, use_ground: bool) -> tuple[tuple, np.ndarray]:
        """The kernels' numbers for ``frame``: ((valid cells, neighbour pairs, noise σ m or −1,
        dark run, failing beams), per-beam counts (n_beams_listed, N_COUNTS), this monitor's
        scratch: valid until its next call); the delta pass when the frame's FrameDelta allows
        it, else the full pass (the same numbers)."""
        return self._pass(frame, ground, use_ground), self._counts

    def _pass(self, frame: RangeImage, g: np.ndarray, use_ground: bool) -> tuple:
        """One kernel call: :func:`delta_pass` for a frame carrying a FrameDelta that holds, from a
        base whose cells do not depend on the ground mask (:meth:`_base`; it runs the full pass
        itself when the delta covers most cells), else :func:`frame_pass`."""
        delta = frame.delta
        tab_i, tab_f, tab_u8 = self._tab_i, self._tab_f, self._tab_u8
        if delta is not None and delta.holds_for(frame):
            base = self._base(delta.base)
            if base is not None:
                res = delta_pass(frame.range_m, frame.xyz, g, use_ground, delta.columns, tab_i, tab_f, tab_u8, *base)
                if res[0] >= 0:
                    return res
        return frame_pass(frame.range_m, frame.xyz, g, use_ground, 0, tab_i, tab_f, tab_u8)

    def _base(self, base: RangeImage) -> tuple | None:
        """delta_pass's arguments after the tables for frames derived from ``base``: the base's
        per-cell results (counts, valid cells per column, bits; pairs, ρ, sorted pairs; its
        returns in column-walk order), computed once with the ground mask True everywhere. When no
        cell then reads "ground above the model", no mask can make one do so and the results hold
        for every frame derived from the base; else None (those frames are judged on their own
        cells)."""
        entry = self._bases.get(id(base))
        if entry is None or entry[0] is not base:
            n, segs = self.expected, self._segs
            frame_pass(base.range_m, base.xyz, np.ones(base.range_m.shape, dtype=np.bool_), True, 1, self._tab_i,
                       self._tab_f, self._tab_u8)
            bits, pairs = self._tab_u8[:n], self._f_segs[F_PAIRS]
            args = None
            if not (bits & BIT_GROUND_HIGH).any():
                walk = segs[I_COL_CELLS]  # the cells in column-walk order: the base's returns, bits and ρ so
                rows, cols = segs[I_CELL_ROWS][walk], self._cols[walk]
                base_walk = np.empty((n, 4), dtype=np.float32)
                base_walk[:, 0] = base.range_m[rows, cols]
                base_walk[:, 1:] = base.xyz[rows, cols]
                args = (np.concatenate([segs[I_COUNTS], segs[I_COL_VALID], bits[walk]]),
                        np.concatenate([pairs, self._f_segs[F_RHOS][walk], np.sort(pairs[~np.isnan(pairs)])]), base_walk)
            if len(self._bases) >= 8:  # bases are per sensor; a few at most
                self._bases.clear()
            entry = self._bases[id(base)] = (base, args)  # (holds the base: its id stays its own)
        return entry[1]

    def _faults(self, n_fail: int) -> tuple[tuple[BeamFault, ...], object]:
        """The beam faults of the last pass's counts and a function giving their reason text
        (:func:`~synsimplex.lidar.health.frame.beam_fault_reason`); both functions of the counts
        alone, so kept per counts (a braking ego's frames fail with the same counts for ticks on
        end: issue 19, seventh pass)."""
        if not (self.beam_check and n_fail):
            return (), _no_text
        segs = self._segs
        if not surviving_beam_faults(segs[I_COUNTS], segs[I_SEG_START], segs[I_SEG_MUST], self.min_beam_share,
                                     self.max_beam_off_share, MIN_SUPPORTED_CELLS):
            return (), _no_text  # (the list would be empty: only a few ground-high beams failed)
        key = self._counts.tobytes()
        hit = self._fault_cache.get(key)
        if hit is None:
            faults = tuple(_beam_faults(self.table, self._counts, self.spec.beam_inclinations_rad, self.min_beam_share,
                                        self.max_beam_off_share))
            text = beam_fault_reason(list(faults), self.min_beam_share, self.road, self.band)
            if len(self._fault_cache) >= 256:
                self._fault_cache.clear()
            hit = self._fault_cache[key] = (faults, lambda: text)
        return hit

    def _health(self, frame: RangeImage, res: tuple) -> FrameHealth:
        """The FrameHealth of the kernel's numbers; the last one again when they and the frame's
        drop counts (in their order) are the last frame's and no beam fault is listed (an immutable
        value; a frame whose failing beams are only a few ground-high ones lists none:
        :func:`~synsimplex.lidar.health.kernels.surviving_beam_faults`). Else the drop-count dict is
        the last one's when they are, and a frame with no beam fault listed and no noise above the limit (its verdict then a function of valid cells and dark run
        alone: :func:`~synsimplex.lidar.health.frame._verdict`) takes its verdict and reason from
        :attr:`_verdicts` (the frames of a braking ego: each its own noise σ, few distinct counts)."""
        n_valid, _, noise, dark, n_fail = res
        raw = frame.dropped
        last = self._last
        same_drops = last is not None and last[0] == n_valid and last[2] == raw and last[3] == list(raw)
        faults, fault_text = self._faults(n_fail) if n_fail else _NO_FAULTS
        if same_drops and not faults and last[1] == (noise, dark):  # (None after a beam fault)
            return last[4]
        expected = self.expected
        if same_drops:
            dropped = last[4].dropped
        else:
            dropped = {k: int(v) for k, v in raw.items()}
            dropped["corridor_missing"] = expected - n_valid
        share = n_valid / expected if expected else 0.0
        noise_m = None if noise < 0.0 else float(noise)
        key = (n_valid, int(dark)) if not faults and (noise_m is None or self.limit is None or noise_m <= self.limit) \
            else None
        verdict_reason = self._verdicts.get(key) if key is not None else None
        if verdict_reason is None:
            verdict_reason = _verdict(expected, n_valid, share, int(dark), noise_m, faults, self.min_valid_share,
                                      self.max_dark_columns, self.limit, fault_text)
            if key is not None:
                if len(self._verdicts) >= 1024:
                    self._verdicts.clear()
                self._verdicts[key] = verdict_reason
        verdict, reason = verdict_reason
        out = FrameHealth(verdict, verdict == "ok", reason, expected, n_valid, share, int(dark), noise_m, dropped,
                          self.beams_checked, faults, self.limit)
        self._last = (n_valid, None if faults else (noise, dark), dict(raw), list(raw), out)
        return out


@lru_cache(maxsize=32)
def _monitor_of(spec: LidarSpec, road: RoadModel | None, params: tuple) -> FrameMonitor:
    return FrameMonitor(spec, road=road, **dict(params))


#: monitors by the identity of their spec and road model (hashing a 64-beam spec per frame costs
#: more than the check): key → (spec, road, monitor)
_MONITORS: dict[tuple, tuple] = {}


def health_monitor(spec: LidarSpec, *, road: RoadModel | None = None, **params) -> FrameMonitor:
    """The :class:`FrameMonitor` of ``spec`` with :func:`frame_health`'s keyword arguments (one
    per distinct spec, road model and thresholds: its FrameDelta bases are shared)."""
    items = tuple(sorted(params.items()))
    key = (id(spec), id(road), items)
    hit = _MONITORS.get(key)
    if hit is None or hit[0] is not spec or hit[1] is not road:
        if len(_MONITORS) >= 32:
            _MONITORS.clear()
        hit = _MONITORS[key] = (spec, road, _monitor_of(spec, road, items))
    return hit[2]


def frame_health(
    frame: RangeImage,
    *,
    corridor_half_width_m: float = DEFAULT_CORRIDOR_HALF_WIDTH_M,
    min_valid_share: float = DEFAULT_MIN_VALID_SHARE,
    max_dark_columns: int = DEFAULT_MAX_DARK_COLUMNS,
    max_range_noise_m: float | str | None = SENSOR_BOUND,
    min_ground_distance_m: float = 0.0,
    forward_rad: float = 0.0,
    road: RoadModel | None = None,
    beam_check: bool = True,
    min_beam_share: float = DEFAULT_MIN_BEAM_SHARE,
    max_beam_off_share: float = DEFAULT_MAX_BEAM_OFF_SHARE,
    ground: np.ndarray | None = None,
) -> FrameHealth:
    """Health of one organized frame in the braking corridor ahead (lidar/health/frame.py's
    module docstring; docs/safety.md "Sensor health").

    Args:
        frame: the frame (a point cloud is first projected: ``lidar.range_image.project``; the
            detector's ``Detection.range_image`` is that projection).
        corridor_half_width_m: half-width w of the corridor ahead, m.
        min_valid_share: smallest acceptable valid / expected share, in (0, 1].
        max_dark_columns: widest acceptable run of dark corridor columns.
        max_range_noise_m: largest acceptable range-noise σ, m; ``"sensor"`` (default) = the
            sensor's stated bound (``lidar.ground.range_noise_bound_m``); None = not checked.
        min_ground_distance_m: flat-ground hits nearer than this (m, horizontal) are hidden by
            the ego's own body and not expected (:func:`corridor_cells`).
        forward_rad: azimuth of the vehicle's forward direction in the frame, rad (0: the
            frame's +x, as the safety layer's ego-aligned frames; nuScenes LIDAR_TOP: +π/2).
        road: the road model of the per-beam tests (default ``RoadModel()``, the SafetyConfig default).
        beam_check: run the per-beam conformance tests (False: the issue-11 corridor tests only).
        min_beam_share: a must-hit beam returning in fewer than this share of its cells is dead.
        max_beam_off_share: largest share of a must-hit beam's cells off the road model.
        ground: the detector's (R, C) ground mask (enables the "ground above the model" test).
    """
    if not isinstance(frame, RangeImage):
        raise TypeError(f"frame_health needs a RangeImage, got {type(frame).__name__}")
    monitor = health_monitor(
        frame.spec, corridor_half_width_m=float(corridor_half_width_m), min_valid_share=min_valid_share,
        max_dark_columns=max_dark_columns, max_range_noise_m=max_range_noise_m,
        min_ground_distance_m=float(min_ground_distance_m), forward_rad=float(forward_rad), road=road,
        beam_check=beam_check, min_beam_share=min_beam_share, max_beam_off_share=max_beam_off_share)
    return monitor(frame, ground)


__all__ = ["FrameMonitor", "frame_health", "health_monitor"]
