"""What the CARLA agent reads each tick: the ego's motion (speedometer, IMU), the LiDAR part and
its joining, and the inner agent's exposed outputs as a
:class:`~synsimplex.mission.types.Proposal` (M2S detections and lanes, the plan, the S2M replanning
hook). A mixin of :class:`~synsimplex.integrations.carla_shield.agent.SafetyShieldAgent`
(docs/integrations.md "CARLA agent").
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from synsimplex.integrations.carla_shield.config import CarlaAgentError
from synsimplex.integrations.carla_shield.controls import control_from_carla
from synsimplex.lidar.io import PointCloud, PointCloudError, from_carla_buffer
from synsimplex.mission.types import Control, DetectedObject, EgoState, Guardrails, LaneEstimate, Plan, Proposal, as_polyline


class InputsMixin:
    """The inputs of one tick (needs ``config``, ``inner``, ``joiner`` and the odometry state)."""

    def _ego_motion(self, input_data: Mapping[str, Any], t: float) -> tuple[float | None, tuple[float, float, float]]:
        """(speed m/s or None, (dx, dy, dyaw) since the last tick in the last tick's frame).

        Speed from the speedometer pseudo-sensor (``{'speed': m/s}``); yaw change from the IMU
        compass (CARLA: rad, clockwise from north seen from above, so our yaw = −compass); the
        IMU gyroscope z (CARLA's left-handed frame: + = turning right) when the compass is NaN.
        """
        cfg = self.config
        speed = None
        raw = input_data.get(cfg.speed_id)
        if raw is not None:
            data = raw[1] if isinstance(raw, (tuple, list)) and len(raw) == 2 else raw
            v = data.get("speed") if isinstance(data, Mapping) else data
            try:
                v = float(v)
            except (TypeError, ValueError):
                v = math.nan
            speed = v if math.isfinite(v) else None
        dt = 0.0 if self._last_t is None else max(0.0, t - self._last_t)
        dyaw = 0.0
        imu = input_data.get(cfg.imu_id)
        if imu is not None:
            arr = np.asarray(imu[1] if isinstance(imu, (tuple, list)) and len(imu) == 2 else imu, dtype=np.float64).ravel()
            compass = float(arr[6]) if arr.size >= 7 else math.nan
            if math.isfinite(compass):
                if self._last_compass is not None:
                    dyaw = -math.remainder(compass - self._last_compass, 2.0 * math.pi)
                self._last_compass = compass
            elif arr.size >= 6 and math.isfinite(float(arr[5])):
                dyaw = -float(arr[5]) * dt
        dist = (speed or 0.0) * dt
        # chord of an arc: the displacement points half-way through the turn
        return speed, (dist * math.cos(0.5 * dyaw), dist * math.sin(0.5 * dyaw), dyaw)

    def _lidar(self, input_data: Mapping[str, Any], motion: tuple[float, float, float]) -> tuple[PointCloud | None, str, float, int]:
        cfg = self.config
        raw = input_data.get(cfg.lidar_id)
        if raw is None:
            return None, "no lidar data", 0.0, -1
        if isinstance(raw, (tuple, list)) and len(raw) == 2:
            frame, data = raw
        else:
            frame, data = (self._last_frame + 1 if self._last_frame is not None else 0), raw
        try:
            frame = int(frame)
        except (TypeError, ValueError):
            return None, f"error: frame number {frame!r} is not an integer", 0.0, -1
        try:
            part = from_carla_buffer(data, source=f"carla:{cfg.lidar_id}")
        except (PointCloudError, ValueError, TypeError) as exc:
            self.joiner.reset()
            return None, f"error: {exc}", 0.0, frame
        if frame == self._last_frame:
            return None, "repeated frame", 0.0, frame  # the same partial sweep twice: nothing new
        self._last_frame = frame
        result = self.joiner.push(frame, part, motion)
        return result.cloud, result.reason, result.coverage, frame

    def _proposal(self, control: Control, ego: EgoState) -> Proposal:
        """The inner agent's action as a Proposal, with the outputs it exposes through the hooks."""
        inner = self.inner
        detections: tuple[Any, ...] = ()
        lanes = None
        plan = None
        meta: dict[str, Any] = {"source": "inner agent"}
        hook_errors = []
        if callable(getattr(inner, "safety_detections", None)):
            try:
                detections = tuple(_as_detection(d) for d in inner.safety_detections() or ())
            except Exception as exc:  # a broken hook exposes nothing: every obstacle stays unseen
                hook_errors.append(f"safety_detections: {type(exc).__name__}: {exc}")
        if callable(getattr(inner, "safety_lanes", None)):
            try:
                got = inner.safety_lanes()
                lanes = got if isinstance(got, LaneEstimate) else None
            except Exception as exc:  # no lanes: the zone policy falls back to PS (all zone 1)
                hook_errors.append(f"safety_lanes: {type(exc).__name__}: {exc}")
        if callable(getattr(inner, "safety_plan", None)):
            try:
                got = inner.safety_plan()
                plan = got if isinstance(got, Plan) else None
            except Exception as exc:
                hook_errors.append(f"safety_plan: {type(exc).__name__}: {exc}")
        if plan is None:
            plan = _straight_plan(ego.speed_mps, control)
        if hook_errors:
            meta["hook_errors"] = hook_errors
        return Proposal(control=control, plan=plan, detections=detections, lanes=lanes,
                        ego_speed_mps=ego.speed_mps, meta=meta)

    def _recompute_hook(self, ego: EgoState) -> Any:
        inner = self.inner
        fn = getattr(inner, "safety_recompute", None)
        if not callable(fn):
            return None

        def recompute(guardrails: Guardrails) -> Proposal | None:
            got = fn(guardrails)
            if got is None:
                return None
            if isinstance(got, Proposal):
                return got
            control = control_from_carla(got)
            plan = inner.safety_plan() if callable(getattr(inner, "safety_plan", None)) else None
            if not isinstance(plan, Plan):
                plan = _straight_plan(ego.speed_mps, control)
            base = self._proposal(control, ego)
            return Proposal(control=control, plan=plan, detections=base.detections, lanes=base.lanes,
                            ego_speed_mps=ego.speed_mps, meta={"source": "inner recompute", "vehicle_control": got})

        return recompute


def _as_detection(d: Any) -> Any:
    if isinstance(d, DetectedObject):
        return d
    pts = np.asarray(d, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 3 or not np.all(np.isfinite(pts)):
        raise CarlaAgentError(f"a detection must be a DetectedObject or an (N>=3, 2) finite polygon, got shape {pts.shape}")
    return DetectedObject(footprint=as_polyline(pts))


def _straight_plan(speed_mps: float, control: Control) -> Plan:
    """Default plan when the inner agent exposes none: keep the current speed (or less when it
    brakes) straight ahead along the current heading (ego frame)."""
    target = 0.0 if control.brake >= 1.0 else max(0.0, speed_mps)
    length = max(5.0, 3.0 * speed_mps)
    return Plan(target_speed_mps=target, target_lane=0, path=((0.0, 0.0), (length, 0.0)), horizon_s=3.0)
