"""What the shield's LiDAR and lane input see: the ego as the safety layer sees it, the env's
objects as boxes, one simulated sweep, the ground-truth lane boundaries (M2S input; paper
Theorem 2: independent of obstacle detection, so admissible). A mixin of the shield.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from synsimplex.integrations.gym_shield.frames import _he_points_to_ego, _is_solid_object, _lane_edge, _lane_id, he_to_world
from synsimplex.lidar.io import PointCloud
from synsimplex.lidar.raycast import Box, boxes_in_sensor_frame, simulate
from synsimplex.mission.types import EgoState, LaneEstimate, as_polyline


class SceneMixin:
    """Scene geometry of :class:`~synsimplex.integrations.gym_shield.SynergisticSimplexShield`
    (needs ``env``, ``config``, ``lidar_spec`` and ``_rng``)."""

    def _sensor_pose(self, ego: Any) -> tuple[float, float, float]:
        x, y, h = he_to_world(ego.position, ego.heading)
        lx = self.config.lidar_x_m
        return x + lx * math.cos(h), y + lx * math.sin(h), h

    def ego_state(self, ego: Any | None = None) -> EgoState:
        """The ego as the safety layer sees it (world pose of the ego-frame origin, m / rad)."""
        ego = ego if ego is not None else self.env.unwrapped.vehicle
        x, y, h = self._sensor_pose(ego)
        length = float(getattr(ego, "LENGTH", 5.0))
        width = float(getattr(ego, "WIDTH", 2.0))
        return EgoState(
            x_m=x,
            y_m=y,
            heading_rad=h,
            speed_mps=max(0.0, float(ego.speed)),
            accel_mps2=float(ego.action.get("acceleration", 0.0)) if isinstance(ego.action, dict) else 0.0,
            lane_index=_lane_id(getattr(ego, "lane_index", None)),
            length_m=length,
            width_m=width,
            front_overhang_m=max(0.0, length / 2.0 - self.config.lidar_x_m),
        )

    def scene_boxes(self, view: Any | None = None, *, exclude: Any | None = None) -> list[Box]:
        """The env's other vehicles and solid road objects as boxes in the sensor frame of ``view``
        (default: the ego); ``exclude`` (default: the ego) is left out."""
        base = self.env.unwrapped
        view = view if view is not None else base.vehicle
        exclude = exclude if exclude is not None else base.vehicle
        cfg = self.config
        boxes_world = []
        vehicles = list(base.road.vehicles)
        for obj in vehicles + list(base.road.objects):
            if obj is exclude or obj is view or not _is_solid_object(obj):
                continue
            default_h = cfg.vehicle_height_m if any(obj is v for v in vehicles) else cfg.obstacle_height_m
            h = float(getattr(obj, "height_m", default_h))
            x, y, yaw = he_to_world(obj.position, obj.heading)
            boxes_world.append(Box((x, y, 0.5 * h), (float(obj.LENGTH), float(obj.WIDTH), h), yaw))
        return boxes_in_sensor_frame(boxes_world, self._sensor_pose(view), self.lidar_spec.mount_height_m)

    def lidar_frame(self, view: Any | None = None, *, exclude: Any | None = None) -> PointCloud:
        """One simulated sweep from the LiDAR of ``view`` (default: the ego), sensor frame."""
        cfg = self.config
        noisy = cfg.noise_std_m > 0 or cfg.dropout > 0
        return simulate(
            self.lidar_spec,
            self.scene_boxes(view, exclude=exclude),
            noise_std_m=cfg.noise_std_m,
            dropout=cfg.dropout,
            rng=self._rng if noisy else None,
        )

    def _segment_lanes(self, view: Any) -> tuple[list[Any], int] | None:
        base = self.env.unwrapped
        try:
            _from, _to, ego_id = view.lane_index
            lanes = base.road.network.graph[_from][_to]
        except (TypeError, KeyError, ValueError):
            return None
        if not lanes or not 0 <= int(ego_id) < len(lanes):
            return None
        return lanes, int(ego_id)

    @staticmethod
    def _lane_of(lanes: list[Any], point_he: np.ndarray) -> int:
        """Index of the lane of the segment containing a highway-env point (nearest if none)."""
        best, best_gap = 0, math.inf
        for i, lane in enumerate(lanes):
            s, r = lane.local_coordinates(point_he)
            gap = abs(r) - 0.5 * lane.width_at(s)
            if gap <= 0:
                return i
            if gap < best_gap:
                best, best_gap = i, gap
        return best

    def lane_estimate(self, view: Any | None = None, path_he: np.ndarray | None = None) -> LaneEstimate | None:
        """Ground-truth lane boundaries of the ego's road segment in the ego frame (M2S input).

        The ego lane is the lane the ego is in *merged with every lane its plan path enters*
        (``path_he``, highway-env frame): a lane change — or any steering — commits the ego to
        those lanes, so an obstacle there is zone 1, not a zone-2/3 obstacle the ego may drive
        into (the zone policy assumes lane keeping; this keeps it sound for any policy).
        """
        view = view if view is not None else self.env.unwrapped.vehicle
        found = self._segment_lanes(view)
        if found is None:
            return None
        lanes, ego_id = found
        cfg = self.config
        lo = hi = ego_id
        if path_he is not None and len(path_he):
            ids = [self._lane_of(lanes, p) for p in np.asarray(path_he, dtype=np.float64)]
            lo, hi = min(lo, *ids), max(hi, *ids)
        s0, _ = lanes[ego_id].local_coordinates(view.position)
        s = np.arange(s0 - cfg.lane_behind_m, s0 + cfg.lane_ahead_m + 1e-9, cfg.lane_step_m)
        pose = self._sensor_pose(view)
        boundaries = []
        for i, lane in enumerate(lanes):
            if i == 0:
                boundaries.append(_he_points_to_ego(_lane_edge(lane, s, -0.5), pose))
            if lo <= i < hi:
                continue  # inside the merged ego lane: no boundary
            boundaries.append(_he_points_to_ego(_lane_edge(lane, s, 0.5), pose))
        try:
            return LaneEstimate(boundaries=tuple(as_polyline(b) for b in boundaries), ego_lane=lo)
        except ValueError:
            return None
