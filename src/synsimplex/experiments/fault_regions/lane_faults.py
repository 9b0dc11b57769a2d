"""Lane faults of the fault-regions study: a rigid error T of the ML lane estimate in the ego frame
(:class:`LaneFault`, drawn by :class:`LaneFaultModel`) and the ML-layer wrappers that feed it to its
consumers (:class:`FaultyLaneDetector`, :class:`LaneFaultStack`); see the package docstring of
:mod:`synsimplex.experiments.fault_regions` and docs/beyond-the-paper.md."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Any, Mapping, Sequence

import numpy as np

from synsimplex.experiments.fault_regions.stats import StudyError
from synsimplex.mission.types import Guardrails, LaneEstimate, MissionLayer, Observation, Proposal
from synsimplex.validation import is_finite_real

LANE_FAULT_KINDS: tuple[str, ...] = ("shift", "drift", "heading")
LANE_CHANNELS: tuple[str, ...] = ("m2s", "planner")


@dataclass(frozen=True)
class LaneFault:
    """A rigid error T of the ML lane estimate in the ego frame (see the package docstring of :mod:`synsimplex.experiments.fault_regions`).

    Attributes:
        kind: ``shift`` | ``drift`` | ``heading``.
        offset_lanes: ``shift``: lateral offset of every boundary, in lane widths (+ = left);
            ``drift``: the offset it drifts to (signed), lane widths.
        rate_lanes_per_s: ``drift``: how fast the offset grows, lane widths per s (> 0).
        onset_s: the fault is absent before this time, s (``drift`` starts growing here).
        heading_deg: ``heading``: rotation of the boundaries about the ego, deg (+ = counter-clockwise,
            i.e. the lanes far ahead appear to the left).
        channels: consumers of the faulty lanes, a subset of :data:`LANE_CHANNELS`.
    """

    kind: str
    offset_lanes: float = 0.0
    rate_lanes_per_s: float = 0.0
    onset_s: float = 0.0
    heading_deg: float = 0.0
    channels: tuple[str, ...] = LANE_CHANNELS

    def __post_init__(self) -> None:
        if self.kind not in LANE_FAULT_KINDS:
            raise StudyError(f"LaneFault.kind must be one of {', '.join(LANE_FAULT_KINDS)}, got {self.kind!r}")
        for name in ("offset_lanes", "rate_lanes_per_s", "onset_s", "heading_deg"):
            v = getattr(self, name)
            if not is_finite_real(v):
                raise StudyError(f"LaneFault.{name} must be a finite number, got {v!r}")
        if self.onset_s < 0:
            raise StudyError(f"LaneFault.onset_s must be >= 0, got {self.onset_s!r}")
        if self.kind == "drift" and self.rate_lanes_per_s <= 0:
            raise StudyError(f"LaneFault.rate_lanes_per_s must be > 0 for a drift, got {self.rate_lanes_per_s!r}")
        if abs(self.heading_deg) >= 45.0:
            raise StudyError(f"LaneFault.heading_deg must be within (-45, 45), got {self.heading_deg!r}")
        chans = tuple(self.channels)
        bad = [c for c in chans if c not in LANE_CHANNELS]
        if bad or not chans or len(set(chans)) != len(chans):
            raise StudyError(f"LaneFault.channels must be distinct values of {LANE_CHANNELS}, got {self.channels!r}")
        object.__setattr__(self, "channels", chans)

    # --- the transform T(t) ----------------------------------------------------------------
    def offset_m(self, t_s: float, lane_width_m: float) -> float:
        """Lateral offset of the faulty lanes at time ``t_s``, m (+ = left)."""
        if t_s < self.onset_s - 1e-12 or self.kind == "heading":
            return 0.0
        if self.kind == "shift":
            return self.offset_lanes * lane_width_m
        grown = self.rate_lanes_per_s * (t_s - self.onset_s)
        return math.copysign(min(grown, abs(self.offset_lanes)), self.offset_lanes) * lane_width_m

    def angle_rad(self, t_s: float) -> float:
        """Rotation of the faulty lanes about the ego at time ``t_s``, rad (+ = counter-clockwise)."""
        if self.kind != "heading" or t_s < self.onset_s - 1e-12:
            return 0.0
        return math.radians(self.heading_deg)

    def apply(self, points: np.ndarray, t_s: float, lane_width_m: float, *, inverse: bool = False) -> np.ndarray:
        """T (or T⁻¹) applied to (N, 2) ego-frame points, m: rotate about the ego by the angle,
        then shift laterally by the offset."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        a = self.angle_rad(t_s)
        dy = self.offset_m(t_s, lane_width_m)
        if a == 0.0 and dy == 0.0:
            return pts.copy()
        c, s = math.cos(a), math.sin(a)
        if inverse:
            q = pts - np.array([0.0, dy])
            return np.stack([c * q[:, 0] + s * q[:, 1], -s * q[:, 0] + c * q[:, 1]], axis=1)
        rot = np.stack([c * pts[:, 0] - s * pts[:, 1], s * pts[:, 0] + c * pts[:, 1]], axis=1)
        return rot + np.array([0.0, dy])

    def perturb(self, lanes: LaneEstimate, t_s: float, lane_width_m: float) -> LaneEstimate:
        """The faulty lane estimate T(lanes) at ``t_s`` (same ego-lane index)."""
        out = tuple(tuple(map(tuple, self.apply(np.asarray(b, dtype=np.float64), t_s, lane_width_m).tolist()))
                    for b in lanes.boundaries)
        return LaneEstimate(boundaries=out, ego_lane=lanes.ego_lane)

    def describe(self) -> str:
        """One line, e.g. ``shift +0.62 lane`` or ``drift -> -1.00 lane at 0.30 lane/s from 1.2 s``."""
        if self.kind == "shift":
            return f"shift {self.offset_lanes:+.2f} lane"
        if self.kind == "drift":
            return f"drift -> {self.offset_lanes:+.2f} lane at {self.rate_lanes_per_s:.2f} lane/s from {self.onset_s:.1f} s"
        return f"heading {self.heading_deg:+.1f} deg"

    def to_dict(self) -> dict:
        d = asdict(self)
        d["channels"] = list(self.channels)
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "LaneFault":
        known = {"kind", "offset_lanes", "rate_lanes_per_s", "onset_s", "heading_deg", "channels"}
        unknown = set(d) - known
        if unknown:
            raise StudyError(f"LaneFault: unknown field(s) {sorted(unknown)}")
        kw = dict(d)
        if "channels" in kw:
            kw["channels"] = tuple(kw["channels"])
        return cls(**kw)


@dataclass(frozen=True)
class LaneFaultModel:
    """How the study draws a lane fault of each kind for a seed (ranges fixed before any run).

    Attributes:
        shift_lanes: |offset| of a shift ~ U[low, high] lane widths; sign ± with probability 1/2.
        drift_rate_lanes_per_s: drift rate ~ U[low, high] lane widths per s.
        drift_max_lanes: |offset| a drift ends at, lane widths; sign ± with probability 1/2.
        drift_onset_s: drift onset ~ U[low, high] s.
        heading_deg: |rotation| ~ U[low, high] deg; sign ± with probability 1/2.
        channels: consumers of the faulty lanes (:data:`LANE_CHANNELS`).
    """

    shift_lanes: tuple[float, float] = (0.3, 0.9)
    drift_rate_lanes_per_s: tuple[float, float] = (0.1, 0.5)
    drift_max_lanes: float = 1.0
    drift_onset_s: tuple[float, float] = (0.0, 3.0)
    heading_deg: tuple[float, float] = (2.0, 8.0)
    channels: tuple[str, ...] = LANE_CHANNELS

    def __post_init__(self) -> None:
        for name in ("shift_lanes", "drift_rate_lanes_per_s", "drift_onset_s", "heading_deg"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi or lo < 0:
                raise StudyError(f"LaneFaultModel.{name} must be 0 <= low <= high (finite), got {(lo, hi)!r}")
        if self.drift_rate_lanes_per_s[0] <= 0:
            raise StudyError(f"LaneFaultModel.drift_rate_lanes_per_s must be > 0, got {self.drift_rate_lanes_per_s!r}")
        if self.heading_deg[1] >= 45:
            raise StudyError(f"LaneFaultModel.heading_deg must stay below 45 deg, got {self.heading_deg!r}")
        if not (math.isfinite(self.drift_max_lanes) and self.drift_max_lanes > 0):
            raise StudyError(f"LaneFaultModel.drift_max_lanes must be > 0, got {self.drift_max_lanes!r}")
        LaneFault("shift", channels=self.channels)  # validates the channels

    def sample(self, kind: str, seed: int) -> LaneFault:
        """The lane fault of ``kind`` for episode ``seed`` (its own generator: the scene's draws
        do not change)."""
        if kind not in LANE_FAULT_KINDS:
            raise StudyError(f"lane fault kind must be one of {', '.join(LANE_FAULT_KINDS)}, got {kind!r}")
        rng = np.random.default_rng([int(seed), 0x1A7E, LANE_FAULT_KINDS.index(kind)])
        sign = 1.0 if rng.random() < 0.5 else -1.0
        if kind == "shift":
            return LaneFault("shift", offset_lanes=round(sign * rng.uniform(*self.shift_lanes), 4), channels=self.channels)
        if kind == "drift":
            rate = round(float(rng.uniform(*self.drift_rate_lanes_per_s)), 4)
            onset = round(float(rng.uniform(*self.drift_onset_s)), 3)
            return LaneFault("drift", offset_lanes=sign * self.drift_max_lanes, rate_lanes_per_s=rate, onset_s=onset,
                             channels=self.channels)
        return LaneFault("heading", heading_deg=round(sign * rng.uniform(*self.heading_deg), 3), channels=self.channels)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["channels"] = list(self.channels)
        return d


# ----------------------------------------------------------------------------------------------
# ML-layer wrappers
# ----------------------------------------------------------------------------------------------
def _map_polyline(fault: LaneFault, poly: Sequence, t_s: float, w: float, *, inverse: bool) -> tuple:
    pts = np.asarray(poly, dtype=np.float64).reshape(-1, 2)
    return tuple(map(tuple, fault.apply(pts, t_s, w, inverse=inverse).tolist()))


class FaultyLaneDetector:
    """A lane detector whose estimate is T(t) of the wrapped detector's (``detect(obs)``)."""

    def __init__(self, detector: Any, fault: LaneFault) -> None:
        self.detector = detector
        self.fault = fault

    def detect(self, observation: Observation) -> LaneEstimate:
        lanes = self.detector.detect(observation) if self.detector is not None else observation.lanes
        return self.fault.perturb(lanes, observation.t_s, observation.lane_width_m)


class LaneFaultStack:
    """An ML layer with a lane-detection fault (see the module docstring for the two channels).

    Args:
        stack: the wrapped ML layer (e.g. ``ReferenceStack``).
        fault: the lane fault.
    """

    def __init__(self, stack: MissionLayer, fault: LaneFault) -> None:
        self.stack = stack
        self.fault = fault

    def reset(self, seed: int | None = None) -> None:
        self.stack.reset(seed)

    def _believed(self, observation: Observation) -> Observation:
        """What the planner's faulty lane semantics amount to: the objects mapped by T⁻¹."""
        if "planner" not in self.fault.channels:
            return observation
        t, w = observation.t_s, observation.lane_width_m
        objects = tuple(replace(o, footprint=_map_polyline(self.fault, o.footprint, t, w, inverse=True))
                        for o in observation.objects)
        return replace(observation, objects=objects)

    def _expose(self, observation: Observation, proposal: Proposal) -> Proposal:
        t, w = observation.t_s, observation.lane_width_m
        detections = proposal.detections
        if "planner" in self.fault.channels:  # map back: the obstacle detector itself is correct
            detections = tuple(replace(d, footprint=_map_polyline(self.fault, d.footprint, t, w, inverse=False))
                               for d in detections)
        lanes = proposal.lanes
        if "m2s" in self.fault.channels and lanes is not None:
            lanes = self.fault.perturb(lanes, t, w)
        meta = {**proposal.meta, "lane_offset_m": self.fault.offset_m(t, w), "lane_angle_rad": self.fault.angle_rad(t)}
        return replace(proposal, detections=detections, lanes=lanes, meta=meta)

    def step(self, observation: Observation) -> Proposal:
        return self._expose(observation, self.stack.step(self._believed(observation)))

    def recompute(self, observation: Observation, guardrails: Guardrails) -> Proposal | None:
        believed = self._believed(observation)
        if "planner" in self.fault.channels and guardrails.keep_out:
            t, w = observation.t_s, observation.lane_width_m
            guardrails = replace(guardrails, keep_out=tuple(
                _map_polyline(self.fault, p, t, w, inverse=True) for p in guardrails.keep_out))
        p = self.stack.recompute(believed, guardrails)
        return None if p is None else self._expose(observation, p)
