"""Value types exchanged between the ML (mission) layer, the safety layer and the simulator: the
interface of the safety layer, so they live at its level (``synsimplex.mission.types`` re-exports
them; every old import path works).

Frames and units (used everywhere in mission/, safety/, sim/):
  * **ego frame**: origin at the LiDAR's projection on the ground plane, x forward (m),
    y to the left (m), z up; the same axes as the LiDAR sensor frame of `lidar/raycast.py`.
  * speeds in m/s, accelerations in m/s², times in s, angles in rad.
  * pedal commands are normalised: throttle and brake in [0, 1], steer in [-1, 1] (+ = left).

These are plain frozen dataclasses so that a user's own ML stack can produce them without
depending on the reference stack (paper §Application to AVs, "ML Layer").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol, Sequence, runtime_checkable

import numpy as np

from synsimplex.validation import is_finite_real

Point2 = tuple[float, float]
Polyline = tuple[Point2, ...]


def _check_unit(name: str, value: float, lo: float, hi: float) -> None:
    if not is_finite_real(value) or not lo <= value <= hi:
        raise ValueError(f"{name} must be a finite number in [{lo}, {hi}], got {value!r}")


@dataclass(frozen=True)
class Control:
    """Low-level command: throttle and brake in [0, 1], steer in [-1, 1] (+ = left)."""

    throttle: float = 0.0
    brake: float = 0.0
    steer: float = 0.0

    def __post_init__(self) -> None:
        _check_unit("Control.throttle", self.throttle, 0.0, 1.0)
        _check_unit("Control.brake", self.brake, 0.0, 1.0)
        _check_unit("Control.steer", self.steer, -1.0, 1.0)


EMERGENCY_BRAKE = Control(throttle=0.0, brake=1.0, steer=0.0)


@dataclass(frozen=True)
class Plan:
    """What the planner intends over its horizon.

    Attributes:
        target_speed_mps: commanded speed, m/s (>= 0).
        target_lane: lane index the planner steers to (0 = leftmost lane of the road).
        path: the intended path of the ego's reference point in the ego frame, m,
            sampled at increasing arc length (at least the current point).
        horizon_s: time the plan covers, s.
    """

    target_speed_mps: float
    target_lane: int
    path: Polyline = ((0.0, 0.0),)
    horizon_s: float = 3.0


@dataclass(frozen=True)
class DetectedObject:
    """An obstacle as the ML layer reports it: footprint polygon in the ego frame (m)."""

    footprint: Polyline
    label: str = "vehicle"
    object_id: int = -1
    confidence: float = 1.0


@dataclass(frozen=True)
class LaneEstimate:
    """Lane boundaries in the ego frame, ordered from the leftmost (largest y) to the rightmost.

    ``boundaries[i]`` and ``boundaries[i + 1]`` enclose lane ``i``; the ego drives in lane
    ``ego_lane``. Each boundary is a polyline sampled ahead of (and slightly behind) the ego.
    """

    boundaries: tuple[Polyline, ...]
    ego_lane: int

    def __post_init__(self) -> None:
        if len(self.boundaries) < 2:
            raise ValueError(f"LaneEstimate.boundaries needs at least 2 polylines, got {len(self.boundaries)}")
        if not 0 <= self.ego_lane < len(self.boundaries) - 1:
            raise ValueError(
                f"LaneEstimate.ego_lane must be in [0, {len(self.boundaries) - 2}], got {self.ego_lane!r}"
            )

    @property
    def n_lanes(self) -> int:
        return len(self.boundaries) - 1

    # (issue 19) an estimate may carry its points as one array: the safety layer's zone kernels then
    # read them without converting (and hashing) the polylines back, once per new estimate
    @classmethod
    def of_points(cls, points: Any, starts: Any, ego_lane: int) -> "LaneEstimate":
        """The estimate whose boundary ``i`` is ``points[starts[i]:starts[i + 1]]`` (ego frame, m):
        ``points`` (P, 2) numbers, ``starts`` B + 1 integers rising from 0 to P. ``boundaries``
        are their polylines (the same floats, as ``as_polyline`` of each slice) and
        :meth:`point_arrays` gives the arrays (read-only copies). Equal to (and hashed as)
        ``LaneEstimate(boundaries=<those polylines>, ego_lane=ego_lane)``."""
        xy = np.array(points, dtype=np.float64)
        if xy.ndim != 2 or xy.shape[1] != 2:
            raise ValueError(f"LaneEstimate.of_points: points must be an (n, 2) array, got shape {xy.shape}")
        st = np.array(starts)
        if (st.ndim != 1 or st.dtype.kind not in "iu" or len(st) < 1 or st[0] != 0 or st[-1] != len(xy)
                or (np.diff(st) < 0).any()):
            raise ValueError(f"LaneEstimate.of_points: starts must be integers rising from 0 to {len(xy)}, got {starts!r}")
        st = st.astype(np.int64)
        rows, bounds = xy.tolist(), st.tolist()
        self = cls(boundaries=tuple(tuple(map(tuple, rows[a:b])) for a, b in zip(bounds[:-1], bounds[1:])),
                   ego_lane=ego_lane)
        xy.setflags(write=False)
        st.setflags(write=False)
        object.__setattr__(self, "_points", (xy, st, self.boundaries))
        return self

    def point_arrays(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(points (P, 2) float64, starts (B + 1,) int64) of an estimate made by :meth:`of_points`
        (boundary ``i`` is ``points[starts[i]:starts[i + 1]]``; read-only: the caller must not
        write to them), else None (a plain estimate's points are its polylines; so are those of
        a copy or an unpickled estimate, whose arrays come back writeable, and of one whose
        ``boundaries`` are no longer the polylines made from them)."""
        held = self.__dict__.get("_points")
        if (held is None or len(held) != 3 or held[2] is not self.boundaries or held[0].flags.writeable
                or held[1].flags.writeable):
            return None
        return held[0], held[1]


def held_point_arrays(lanes: Any, *, every_boundary: bool = False) -> tuple[np.ndarray, np.ndarray] | None:
    """The read-only (points, starts) of a plain :class:`LaneEstimate` made by
    :meth:`LaneEstimate.of_points`, else None: a subclass or any other object is read through its
    ``boundaries``, as are estimates :meth:`LaneEstimate.point_arrays` refuses. ``every_boundary``:
    also None unless every boundary holds at least one point (``starts`` strictly rising). The one
    test the lane readers (zones, lane lines, the lane detector) make before taking the arrays."""
    if type(lanes) is not LaneEstimate:
        return None
    held = lanes.point_arrays()
    if held is None or (every_boundary and not boundaries_hold_points(held[1])):
        return None
    return held


def boundaries_hold_points(starts: np.ndarray) -> bool:
    """Does every boundary of ``starts`` (a :meth:`LaneEstimate.point_arrays` index) hold a point?"""
    return bool((np.diff(starts) > 0).all())


@dataclass(frozen=True)
class EgoState:
    """Ego kinematics in the world (road) frame: x along the road, y lateral (+ = left)."""

    x_m: float
    y_m: float
    heading_rad: float
    speed_mps: float
    accel_mps2: float = 0.0
    lane_index: int = 0
    length_m: float = 4.8
    width_m: float = 2.0
    front_overhang_m: float = 2.4
    """Distance from the LiDAR (ego-frame origin) forward to the front bumper, m."""


@dataclass(frozen=True)
class Observation:
    """What the world hands the ML layer each control tick (ground truth, ego frame).

    The reference perception turns ``objects`` and ``lanes`` into noisy detections; a user's
    stack may ignore them and use the raw ``cloud`` (a :class:`synsimplex.lidar.io.PointCloud`, or a
    :class:`synsimplex.lidar.range_image.RangeImage` from the simulator's organized LiDAR).
    """

    t_s: float
    ego: EgoState
    objects: tuple[DetectedObject, ...]
    lanes: LaneEstimate
    lane_width_m: float
    n_lanes: int
    cloud: object | None = None


@dataclass(frozen=True)
class Guardrails:
    """S2M guardrails f_S2M(C_S) (paper §Method, Algorithm 1): verified constraints for the planner.

    Attributes:
        keep_out: polygons (ego frame, m) the ego's swept footprint must not overlap within
            the stopping horizon — the verified obstacles not covered by ML detections.
        speed_cap_mps: the planner must not command more than this, m/s.
        reason: human-readable cause, for logs.
    """

    keep_out: tuple[Polyline, ...] = field(default_factory=tuple)  # (a factory: no class attribute, see __getattr__)
    speed_cap_mps: float = math.inf
    reason: str = ""

    # (issue 19, dec8) the safety layer's keep-outs come as arrays: their polylines are made only when
    # ``keep_out`` is read, and a planner can read the arrays themselves (``keep_out_arrays``)
    @classmethod
    def of_arrays(cls, keep_out_xy: Sequence[np.ndarray], speed_cap_mps: float = math.inf,
                  reason: str = "") -> "Guardrails":
        """Guardrails whose keep-outs are given as (n, 2) float arrays (ego frame, m; no closing
        vertex): ``keep_out`` is their polylines (the same floats: ``as_polyline`` of each), made on
        its first read; :attr:`keep_out_arrays` is the arrays (read-only: an array that is not is
        copied first). Equal to ``Guardrails(keep_out=<those polylines>, ...)``."""
        arrays = tuple(_read_only_xy(a, k) for k, a in enumerate(keep_out_xy))
        self = cls.__new__(cls)
        object.__setattr__(self, "speed_cap_mps", speed_cap_mps)
        object.__setattr__(self, "reason", reason)
        object.__setattr__(self, "_keep_out_xy", arrays)
        return self

    def __getattr__(self, name: str) -> Any:
        # reached only for an attribute the instance does not hold: ``keep_out`` of :meth:`of_arrays`
        if name == "keep_out":
            xy = self.__dict__.get("_keep_out_xy")
            if xy is not None:
                value = tuple(tuple(zip(a[:, 0].tolist(), a[:, 1].tolist())) for a in xy)
                object.__setattr__(self, "keep_out", value)
                return value
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    @property
    def keep_out_arrays(self) -> tuple[np.ndarray, ...]:
        """The keep-outs as float arrays (``np.asarray(p, dtype=float64)`` of each polyline of
        ``keep_out``; those :meth:`of_arrays` was given, without building the polylines). The
        caller must not write to them."""
        xy = self.__dict__.get("_keep_out_xy")
        if xy is not None:
            return xy
        return tuple(np.asarray(p, dtype=np.float64) for p in self.keep_out)


def _read_only_xy(xy: Any, index: int) -> np.ndarray:
    """``xy`` as a read-only (n, 2) float64 array (itself where it is one)."""
    if not (isinstance(xy, np.ndarray) and xy.dtype == np.float64 and not xy.flags.writeable):
        xy = np.array(xy, dtype=np.float64)
        xy.setflags(write=False)
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise ValueError(f"Guardrails.of_arrays: keep_out_xy[{index}] must be an (n, 2) array, got shape {xy.shape}")
    return xy


@dataclass(frozen=True)
class Proposal:
    """One ML-layer output: the action plus the outputs it exposes to the safety layer (M2S)."""

    control: Control
    plan: Plan
    detections: tuple[DetectedObject, ...] = ()
    lanes: LaneEstimate | None = None
    ego_speed_mps: float = 0.0
    meta: dict = field(default_factory=dict, compare=False)


@runtime_checkable
class MissionLayer(Protocol):
    """Any ML layer: proposes an action each tick and may replan under S2M guardrails."""

    def reset(self, seed: int | None = None) -> None: ...

    def step(self, observation: Observation) -> Proposal: ...

    def recompute(self, observation: Observation, guardrails: Guardrails) -> Proposal | None: ...


def as_polyline(points: Sequence[Sequence[float]]) -> Polyline:
    """Convert any (N, 2) sequence to a tuple-of-tuples polyline (hashable, frozen)."""
    return tuple((float(p[0]), float(p[1])) for p in points)

__all__ = ["Control", "DetectedObject", "EMERGENCY_BRAKE", "EgoState", "Guardrails", "LaneEstimate", "MissionLayer",
           "Observation", "Plan", "Point2", "Polyline", "Proposal", "as_polyline",
           "boundaries_hold_points", "held_point_arrays"]
