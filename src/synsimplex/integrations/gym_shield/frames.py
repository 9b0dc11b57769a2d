"""Frames and road geometry of highway-env: highway-env (y right, heading + to the right) ↔ ours
(right-handed, y left, heading + to the left; docs/interfaces.md "Frames")."""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np


def he_to_world(xy_he: Sequence[float], heading_he: float = 0.0) -> tuple[float, float, float]:
    """highway-env position/heading → right-handed world (x, y, heading) (y and heading negated)."""
    return float(xy_he[0]), -float(xy_he[1]), -float(heading_he)


def world_to_ego(points_xy: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    """Right-handed world points (N, 2) → ego frame of ``pose`` = (x, y, heading) (m, rad)."""
    px, py, h = pose
    c, s = math.cos(h), math.sin(h)
    d = np.asarray(points_xy, dtype=np.float64) - np.array([px, py])
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])


def _he_points_to_ego(points_he: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    p = np.asarray(points_he, dtype=np.float64).reshape(-1, 2)
    return world_to_ego(np.column_stack([p[:, 0], -p[:, 1]]), pose)


def _lane_edge(lane: Any, s: np.ndarray, side: float) -> np.ndarray:
    """highway-env points (N, 2) of a lane edge at arc lengths ``s`` (side −0.5 = left, +0.5 = right)."""
    from highway_env.road.lane import StraightLane

    if type(lane) is StraightLane:  # vectorised: start + s·direction + r·lateral
        r = side * float(lane.width)
        return lane.start[None, :] + s[:, None] * lane.direction[None, :] + r * lane.direction_lateral[None, :]
    return np.array([lane.position(si, side * lane.width_at(si)) for si in s])


def _is_solid_object(obj: Any) -> bool:
    return bool(getattr(obj, "solid", True)) and bool(getattr(obj, "collidable", True))


def _lane_id(lane_index: Any) -> int:
    try:
        return int(lane_index[2])
    except (TypeError, IndexError, ValueError):
        return 0

