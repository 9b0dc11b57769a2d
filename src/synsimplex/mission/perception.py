"""Reference ML-layer perception: an obstacle detector and a lane detector (docs/design.md "Mission layer").

Both turn the world's ground truth (:class:`~synsimplex.mission.types.Observation`, ego frame)
into what an ML perception stack would report: obstacles within a sensing range with Gaussian
position noise and a per-frame miss probability, lane boundaries with a per-frame lateral offset
error and per-point jitter. All randomness comes from a seeded ``numpy.random.Generator`` so an
episode is reproducible. The two detectors are independent functions of the scene (lane detection
does not use obstacle detection), which is what makes lanes an admissible M2S input (paper
§ML Layer to Safety Layer Communication, Theorem 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from synsimplex.mission.types import (DetectedObject, LaneEstimate, Observation, boundaries_hold_points,
                                      held_point_arrays)
from synsimplex.validation import is_finite_real


def _check(name: str, value: float, lo: float, hi: float = math.inf, *, hi_open: bool = False) -> None:
    ok = is_finite_real(value) and lo <= value and (value < hi if hi_open else value <= hi)
    if not ok:
        raise ValueError(f"{name} must be a finite number in [{lo}, {hi}{')' if hi_open else ']'}, got {value!r}")


@dataclass(frozen=True)
class ObstacleDetectorConfig:
    """Attributes:
    range_m: objects whose nearest footprint vertex is farther than this are not reported, m.
    position_noise_std_m: std of the Gaussian offset added to a detected footprint (x and y), m.
    miss_probability: per-frame probability that an in-range object is not reported.
    """

    range_m: float = 80.0
    position_noise_std_m: float = 0.1
    miss_probability: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):  # sizes and a probability: all >= 0, miss_probability <= 1
            _check(f"perception.{f.name}", getattr(self, f.name), 0.0, 1.0 if f.name == "miss_probability" else math.inf)


class ObstacleDetector:
    """Noisy, missing-prone obstacle detector over the ground-truth objects (ego frame)."""

    def __init__(self, config: ObstacleDetectorConfig = ObstacleDetectorConfig(), seed: int | None = 0) -> None:
        self.config = config
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(seed)

    def detect(self, observation: Observation) -> tuple[DetectedObject, ...]:
        """Objects of ``observation`` in range, each translated by the position noise, misses dropped."""
        cfg = self.config
        out = []
        for obj in observation.objects:
            pts = np.asarray(obj.footprint, dtype=np.float64)
            if pts.size == 0 or float(np.min(np.hypot(pts[:, 0], pts[:, 1]))) > cfg.range_m:
                continue
            if cfg.miss_probability > 0.0 and self._rng.random() < cfg.miss_probability:
                continue
            if cfg.position_noise_std_m > 0.0:
                pts = pts + self._rng.normal(0.0, cfg.position_noise_std_m, size=2)
            out.append(DetectedObject(footprint=tuple(map(tuple, pts.tolist())), label=obj.label,
                                      object_id=obj.object_id, confidence=obj.confidence))
        return tuple(out)


@dataclass(frozen=True)
class LaneDetectorConfig:
    """Attributes:
    offset_std_m: std of a per-frame lateral offset common to all boundaries, m.
    point_noise_std_m: std of an independent lateral jitter per boundary point, m.
    range_m: boundary points farther ahead than this are not reported, m.
    """

    offset_std_m: float = 0.0
    point_noise_std_m: float = 0.0
    range_m: float = 100.0

    def __post_init__(self) -> None:
        for f in fields(self):  # every field a size >= 0 (m)
            _check(f"lanes.{f.name}", getattr(self, f.name), 0.0)


class LaneDetector:
    """Lane boundary polylines in the ego frame with a per-frame offset error and per-point jitter.

    The defaults are noise-free: the paper's Assumption 3 (lane detection correct, B = 0) keeps the
    experiments inside the guarantee envelope. Lane faults are injected with
    :class:`synsimplex.mission.faults.PerturbLanes` or by raising the noise.
    """

    def __init__(self, config: LaneDetectorConfig = LaneDetectorConfig(), seed: int | None = 0) -> None:
        self.config = config
        # (config, lanes, any point beyond range) of the last estimate: the world hands over the
        # same estimate object while the ego's lateral pose is unchanged
        self._last_range_check: tuple | None = None
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(seed)

    def _beyond_range(self, lanes: LaneEstimate, held: tuple[np.ndarray, np.ndarray] | None) -> bool:
        """Does any boundary point of ``lanes`` lie farther ahead than ``range_m``? Remembered for
        the last hashable (immutable) estimate object (``held``: its point arrays, or None)."""
        cfg = self.config
        last = self._last_range_check
        if last is not None and last[1] is lanes and last[0] is cfg:
            return last[2]
        if held is not None:  # (immutable: LaneEstimate.of_points; the same comparison on the array)
            clipped = bool((held[0][:, 0] > cfg.range_m).any())
            self._last_range_check = (cfg, lanes, clipped)
            return clipped
        clipped = any(p[0] > cfg.range_m for b in lanes.boundaries for p in b)
        try:
            hash(lanes)
        except TypeError:  # boundaries as lists or arrays: may change in place
            self._last_range_check = None
        else:
            self._last_range_check = (cfg, lanes, clipped)
        return clipped

    def detect(self, observation: Observation) -> LaneEstimate:
        cfg = self.config
        lanes = observation.lanes
        noisy = cfg.offset_std_m > 0.0 or cfg.point_noise_std_m > 0.0
        held = held_point_arrays(lanes)
        clipped = self._beyond_range(lanes, held)
        if not noisy and not clipped:
            return lanes
        offset = self._rng.normal(0.0, cfg.offset_std_m) if cfg.offset_std_m > 0.0 else 0.0
        if held is not None and boundaries_hold_points(held[1]):
            return self._detect_points(lanes, held, clipped, offset)
        out = []
        for b in lanes.boundaries:
            pts = np.asarray(b, dtype=np.float64)
            pts = pts[pts[:, 0] <= cfg.range_m] if clipped else pts.copy()
            if pts.shape[0] < 2:
                pts = np.asarray(b, dtype=np.float64)[:2].copy()
            pts[:, 1] += offset
            if cfg.point_noise_std_m > 0.0:
                pts[:, 1] += self._rng.normal(0.0, cfg.point_noise_std_m, size=pts.shape[0])
            out.append(tuple(map(tuple, pts.tolist())))
        return LaneEstimate(boundaries=tuple(out), ego_lane=lanes.ego_lane)

    def _detect_points(self, lanes: LaneEstimate, held: tuple[np.ndarray, np.ndarray], clipped: bool,
                       offset: float) -> LaneEstimate:
        """:meth:`detect`'s estimate of lanes given as points (LaneEstimate.of_points; no empty
        boundary): the same steps on slices of the array (the polylines' floats), the same draws in
        the same order, and the result as points too (tests/mission/test_lane_points.py)."""
        cfg = self.config
        xy, starts = held
        out = []
        ends = [0]
        bounds = starts.tolist()
        for a, b in zip(bounds[:-1], bounds[1:]):
            src = xy[a:b]
            pts = src[src[:, 0] <= cfg.range_m] if clipped else src.copy()
            if pts.shape[0] < 2:
                pts = src[:2].copy()
            pts[:, 1] += offset
            if cfg.point_noise_std_m > 0.0:
                pts[:, 1] += self._rng.normal(0.0, cfg.point_noise_std_m, size=pts.shape[0])
            out.append(pts)
            ends.append(ends[-1] + pts.shape[0])
        return LaneEstimate.of_points(np.concatenate(out), ends, lanes.ego_lane)
