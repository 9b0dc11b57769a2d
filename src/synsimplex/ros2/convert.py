"""ROS 2 messages ↔ the safety layer's inputs and outputs (docs/ros2.md "Command mapping",
"Inputs"). Pure functions on message objects (the :mod:`.idl` types or rosbags', same fields).

Command mapping (Autoware Control ↔ the layer's throttle / brake / steer):

* in: longitudinal.acceleration a ≥ 0 → throttle = min(a / max_accel, 1); a < 0 → brake =
  min(−a / a_brake, 1); lateral.steering_tire_angle δ → steer = clip(δ / max_steer, −1, 1).
* out: acceleration = throttle·max_accel − brake·a_brake, so the emergency brake (brake 1) is
  −a_brake, the deceleration the braking zone is computed with (SafetyConfig.a_brake_mps2);
  velocity = 0 on a full brake, min(ML velocity, ego speed) without throttle, else the ML's;
  steering_tire_angle = steer·max_steer. An unchanged command is forwarded as the ML sent it.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from synsimplex.mission.types import Control
from synsimplex.replay.log import PlannedPath, ReplayLogError, box_footprint, parse_ml, parse_ml_path
from synsimplex.replay.pointcloud2 import frame_path, trajectory_of, yaw_of
from synsimplex.ros2.idl import idl_type

Pose2 = tuple[float, float, float]  # x m, y m, yaw rad


def stamp_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def time_msg(ns: int) -> Any:
    return idl_type("builtin_interfaces/msg/Time")(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def header(ns: int, frame_id: str) -> Any:
    return idl_type("std_msgs/msg/Header")(stamp=time_msg(ns), frame_id=frame_id)


def quaternion(yaw: float) -> Any:
    return idl_type("geometry_msgs/msg/Quaternion")(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def pose_msg(x: float, y: float, z: float, yaw: float) -> Any:
    return idl_type("geometry_msgs/msg/Pose")(position=idl_type("geometry_msgs/msg/Point")(x=x, y=y, z=z),
                                              orientation=quaternion(yaw))


def odom_state(msg: Any) -> tuple[float, Pose2]:
    """(speed m/s = |twist.linear| in the plane, pose of the ego in the odometry's frame)."""
    lin = msg.twist.twist.linear
    v = math.hypot(float(lin.x), float(lin.y))
    if not math.isfinite(v):
        raise ReplayLogError(f"Odometry twist.twist.linear is not finite ({lin.x!r}, {lin.y!r})")
    p = msg.pose.pose
    return v, (float(p.position.x), float(p.position.y), yaw_of(p.orientation))


def to_ego(ego_pose: Pose2) -> Any:
    """The map → ego transform of an ego at ``ego_pose`` (in the map frame): xy (N, 2) → ego frame."""
    x0, y0, h = ego_pose
    c, s = math.cos(h), math.sin(h)

    def apply(xy: np.ndarray) -> np.ndarray:
        d = np.asarray(xy, dtype=np.float64) - (x0, y0)
        return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])

    return apply


def identity(xy: np.ndarray) -> np.ndarray:
    """The transform of ego-frame messages."""
    return np.asarray(xy, dtype=np.float64)


def object_footprint(pose: Any, shape: Any, transform: Any, where: str) -> np.ndarray:
    """An object's footprint (4+, 2) in the ego frame: BOUNDING_BOX / CYLINDER from the pose and
    ``dimensions``, POLYGON from ``footprint`` (relative to the pose)."""
    cx, cy, yaw = float(pose.position.x), float(pose.position.y), yaw_of(pose.orientation)
    if int(shape.type) == 2:  # POLYGON
        pts = np.array([[p.x, p.y] for p in shape.footprint.points], dtype=np.float64)
        if len(pts) < 3:
            raise ReplayLogError(f"{where}: POLYGON shape with {len(pts)} footprint points (>= 3 needed)")
        c, s = math.cos(yaw), math.sin(yaw)
        local = np.column_stack([cx + c * pts[:, 0] - s * pts[:, 1], cy + s * pts[:, 0] + c * pts[:, 1]])
    else:
        d = shape.dimensions
        width = float(d.x) if int(shape.type) == 1 else float(d.y)  # a cylinder's dimensions.x is its diameter
        local = box_footprint({"center_xyz": [cx, cy, 0.0], "size_xyz": [float(d.x), width, max(float(d.z), 1e-3)],
                               "yaw": yaw}, "object", where)
    out = transform(local)
    if not np.all(np.isfinite(out)):
        raise ReplayLogError(f"{where}: object footprint is not finite")
    return out


def objects_footprints(msg: Any, transform: Any, where: str) -> tuple[np.ndarray, ...]:
    """Footprints of PredictedObjects (``kinematics.initial_pose_with_covariance``) or
    DetectedObjects (``kinematics.pose_with_covariance``), ego frame."""
    out = []
    for i, obj in enumerate(msg.objects):
        kin = obj.kinematics
        pwc = getattr(kin, "initial_pose_with_covariance", None) or kin.pose_with_covariance
        out.append(object_footprint(pwc.pose, obj.shape, transform, f"{where} object {i}"))
    return tuple(out)


def trajectory_path(msg: Any, odom_pose: tuple[str, Pose2] | None, where: str) -> PlannedPath | None:
    """A Trajectory in the ego frame (replay's rule, :func:`~synsimplex.replay.pointcloud2.frame_path`):
    as is in ``base_link``, moved with the odometry pose ``(frame_id, pose)`` when in its frame."""
    return frame_path(trajectory_of(msg, where), odom_pose, where)


def ml_json(text: str, where: str) -> tuple[Any, Any, PlannedPath | None, int | None]:
    """The ``/synsimplex/ml`` JSON (the replay ``ml`` object, + optional ``stamp`` {sec, nanosec}):
    (footprints, lanes, path, stamp ns or None)."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ReplayLogError(f"{where}: ML message is not valid JSON ({exc})") from None
    stamp = None
    if isinstance(doc, dict) and "stamp" in doc:
        st = doc.pop("stamp")
        try:
            stamp = int(st["sec"]) * 1_000_000_000 + int(st["nanosec"])
        except (TypeError, KeyError, ValueError):
            raise ReplayLogError(f"{where}: ML message stamp must be {{'sec': int, 'nanosec': int}}, got {st!r}") from None
    footprints, lanes = parse_ml(doc, where)
    return footprints, lanes, parse_ml_path(doc, where), stamp


def control_to_layer(msg: Any, max_accel: float, a_brake: float, max_steer: float) -> Control:
    """Autoware Control → the layer's Control (module docstring)."""
    a = float(msg.longitudinal.acceleration)
    d = float(msg.lateral.steering_tire_angle)
    if not (math.isfinite(a) and math.isfinite(d)):
        raise ReplayLogError(f"Control acceleration / steering_tire_angle not finite ({a!r}, {d!r})")
    throttle = min(a / max_accel, 1.0) if a > 0 else 0.0
    brake = min(-a / a_brake, 1.0) if a < 0 else 0.0
    return Control(throttle=throttle, brake=brake, steer=max(-1.0, min(1.0, d / max_steer)))


def layer_to_control(control: Control, v_ml: float, v_now: float, ns: int, max_accel: float, a_brake: float,
                     max_steer: float) -> Any:
    """The layer's Control → Autoware Control stamped ``ns``; ``v_ml`` = the ML command's velocity
    (m/s; 0 without one), ``v_now`` the ego speed (module docstring)."""
    if control.brake >= 1.0:
        v = 0.0
    elif control.throttle <= 0.0:
        v = min(v_ml, v_now)
    else:
        v = v_ml
    t = time_msg(ns)
    lon = idl_type("autoware_control_msgs/msg/Longitudinal")(
        stamp=t, control_time=t, velocity=float(v), acceleration=float(control.throttle * max_accel - control.brake * a_brake),
        jerk=0.0, is_defined_acceleration=True, is_defined_jerk=False)
    lat = idl_type("autoware_control_msgs/msg/Lateral")(
        stamp=t, control_time=t, steering_tire_angle=float(control.steer * max_steer), steering_tire_rotation_rate=0.0,
        is_defined_steering_tire_rotation_rate=False)
    return idl_type("autoware_control_msgs/msg/Control")(stamp=t, control_time=t, lateral=lat, longitudinal=lon)


# -- what `synsimplex play` publishes (the inverse of the above) ------------------------------


def odometry_msg(ns: int, speed: float, frame_id: str = "map") -> Any:
    T = idl_type
    cov = [0.0] * 36
    twist = T("geometry_msgs/msg/Twist")(linear=T("geometry_msgs/msg/Vector3")(x=float(speed), y=0.0, z=0.0),
                                         angular=T("geometry_msgs/msg/Vector3")(x=0.0, y=0.0, z=0.0))
    return T("nav_msgs/msg/Odometry")(
        header=header(ns, frame_id), child_frame_id="base_link",
        pose=T("geometry_msgs/msg/PoseWithCovariance")(pose=pose_msg(0.0, 0.0, 0.0, 0.0), covariance=cov),
        twist=T("geometry_msgs/msg/TwistWithCovariance")(twist=twist, covariance=cov))


def box_of_footprint(fp: np.ndarray) -> tuple[float, float, float, float, float]:
    """(cx, cy, length, width, yaw) of a rectangle's 4 corners (box_footprint's order)."""
    c = fp.mean(axis=0)
    e1, e2 = fp[0] - fp[1], fp[1] - fp[2]
    return float(c[0]), float(c[1]), float(np.hypot(*e1)), float(np.hypot(*e2)), float(math.atan2(e1[1], e1[0]))


def predicted_objects_msg(ns: int, footprints: Any, frame_id: str = "base_link") -> Any:
    T = idl_type
    objs = []
    for k, fp in enumerate(footprints or ()):
        cx, cy, length, width, yaw = box_of_footprint(np.asarray(fp, dtype=np.float64))
        cov36 = [0.0] * 36
        zero3 = T("geometry_msgs/msg/Vector3")(x=0.0, y=0.0, z=0.0)
        kin = T("autoware_perception_msgs/msg/PredictedObjectKinematics")(
            initial_pose_with_covariance=T("geometry_msgs/msg/PoseWithCovariance")(pose=pose_msg(cx, cy, 0.0, yaw), covariance=cov36),
            initial_twist_with_covariance=T("geometry_msgs/msg/TwistWithCovariance")(
                twist=T("geometry_msgs/msg/Twist")(linear=zero3, angular=zero3), covariance=cov36),
            initial_acceleration_with_covariance=T("geometry_msgs/msg/AccelWithCovariance")(
                accel=T("geometry_msgs/msg/Accel")(linear=zero3, angular=zero3), covariance=cov36),
            predicted_paths=[])
        shape = T("autoware_perception_msgs/msg/Shape")(
            type=0, footprint=T("geometry_msgs/msg/Polygon")(points=[]),
            dimensions=T("geometry_msgs/msg/Vector3")(x=length, y=width, z=1.5))
        objs.append(T("autoware_perception_msgs/msg/PredictedObject")(
            object_id=T("unique_identifier_msgs/msg/UUID")(uuid=list(k.to_bytes(16, "little"))), existence_probability=1.0,
            classification=[T("autoware_perception_msgs/msg/ObjectClassification")(label=0, probability=1.0)],
            kinematics=kin, shape=shape))
    return T("autoware_perception_msgs/msg/PredictedObjects")(header=header(ns, frame_id), objects=objs)


def trajectory_msg(ns: int, path: PlannedPath, speed: float, frame_id: str = "base_link") -> Any:
    T = idl_type
    pts = []
    for t, (x, y, yaw) in zip(path.times_s, path.poses):
        d = T("builtin_interfaces/msg/Duration")(sec=int(t // 1), nanosec=int(round((t % 1) * 1e9)) % 1_000_000_000)
        pts.append(T("autoware_planning_msgs/msg/TrajectoryPoint")(
            time_from_start=d, pose=pose_msg(float(x), float(y), 0.0, float(yaw)), longitudinal_velocity_mps=float(speed),
            lateral_velocity_mps=0.0, acceleration_mps2=0.0, heading_rate_rps=0.0, front_wheel_angle_rad=0.0,
            rear_wheel_angle_rad=0.0))
    return T("autoware_planning_msgs/msg/Trajectory")(header=header(ns, frame_id), points=pts)


def keep_driving_msg(ns: int, speed: float, accel_mps2: float = 1.0) -> Any:
    """The ML's command of replay's "keeps driving": the logged speed, a positive acceleration."""
    return layer_to_control(Control(throttle=1.0, brake=0.0, steer=0.0), speed, speed, ns, accel_mps2, 1.0, 1.0)


def string_msg(text: str) -> Any:
    return idl_type("std_msgs/msg/String")(data=text)


__all__ = [
    "control_to_layer", "header", "keep_driving_msg", "layer_to_control", "ml_json", "object_footprint", "objects_footprints",
    "odom_state", "odometry_msg", "predicted_objects_msg", "stamp_ns", "string_msg", "time_msg", "to_ego", "trajectory_msg",
    "trajectory_path",
]
