"""ROS 2 message definitions the node speaks (docs/ros2.md "Messages"): the standard ones from
rosbags' ROS 2 Humble type store, Autoware's control / perception / planning messages registered
into it from their ``.msg`` text (written here from Autoware's public interface definitions).

One source: the DDS types of :mod:`.idl` and the byte-for-byte reference serialization of the
wire tests both come from :func:`typestore`.
"""

from __future__ import annotations

import functools
from typing import Any

# Autoware's public message definitions (autoware_msgs: control, perception, planning), field for
# field; comments and constants other than the ones the node uses are left out.
AUTOWARE_MSG: dict[str, str] = {
    "autoware_control_msgs/msg/Lateral": """
builtin_interfaces/Time stamp
builtin_interfaces/Time control_time
float32 steering_tire_angle
float32 steering_tire_rotation_rate
bool is_defined_steering_tire_rotation_rate
""",
    "autoware_control_msgs/msg/Longitudinal": """
builtin_interfaces/Time stamp
builtin_interfaces/Time control_time
float32 velocity
float32 acceleration
float32 jerk
bool is_defined_acceleration
bool is_defined_jerk
""",
    "autoware_control_msgs/msg/Control": """
builtin_interfaces/Time stamp
builtin_interfaces/Time control_time
autoware_control_msgs/Lateral lateral
autoware_control_msgs/Longitudinal longitudinal
""",
    "autoware_perception_msgs/msg/ObjectClassification": """
uint8 UNKNOWN=0
uint8 CAR=1
uint8 TRUCK=2
uint8 BUS=3
uint8 TRAILER=4
uint8 MOTORCYCLE=5
uint8 BICYCLE=6
uint8 PEDESTRIAN=7
uint8 label
float32 probability
""",
    "autoware_perception_msgs/msg/Shape": """
uint8 BOUNDING_BOX=0
uint8 CYLINDER=1
uint8 POLYGON=2
uint8 type
geometry_msgs/Polygon footprint
geometry_msgs/Vector3 dimensions
""",
    "autoware_perception_msgs/msg/PredictedPath": """
geometry_msgs/Pose[<=100] path
builtin_interfaces/Duration time_step
float32 confidence
""",
    "autoware_perception_msgs/msg/PredictedObjectKinematics": """
geometry_msgs/PoseWithCovariance initial_pose_with_covariance
geometry_msgs/TwistWithCovariance initial_twist_with_covariance
geometry_msgs/AccelWithCovariance initial_acceleration_with_covariance
autoware_perception_msgs/PredictedPath[<=10] predicted_paths
""",
    "autoware_perception_msgs/msg/PredictedObject": """
unique_identifier_msgs/UUID object_id
float32 existence_probability
autoware_perception_msgs/ObjectClassification[] classification
autoware_perception_msgs/PredictedObjectKinematics kinematics
autoware_perception_msgs/Shape shape
""",
    "autoware_perception_msgs/msg/PredictedObjects": """
std_msgs/Header header
autoware_perception_msgs/PredictedObject[] objects
""",
    "autoware_perception_msgs/msg/DetectedObjectKinematics": """
uint8 UNAVAILABLE=0
uint8 SIGN_UNKNOWN=1
uint8 AVAILABLE=2
geometry_msgs/PoseWithCovariance pose_with_covariance
bool has_position_covariance
uint8 orientation_availability
geometry_msgs/TwistWithCovariance twist_with_covariance
bool has_twist
bool has_twist_covariance
""",
    "autoware_perception_msgs/msg/DetectedObject": """
float32 existence_probability
autoware_perception_msgs/ObjectClassification[] classification
autoware_perception_msgs/DetectedObjectKinematics kinematics
autoware_perception_msgs/Shape shape
""",
    "autoware_perception_msgs/msg/DetectedObjects": """
std_msgs/Header header
autoware_perception_msgs/DetectedObject[] objects
""",
    "autoware_planning_msgs/msg/TrajectoryPoint": """
builtin_interfaces/Duration time_from_start
geometry_msgs/Pose pose
float32 longitudinal_velocity_mps
float32 lateral_velocity_mps
float32 acceleration_mps2
float32 heading_rate_rps
float32 front_wheel_angle_rad
float32 rear_wheel_angle_rad
""",
    "autoware_planning_msgs/msg/Trajectory": """
std_msgs/Header header
autoware_planning_msgs/TrajectoryPoint[] points
""",
}

#: every message type the node subscribes to or publishes (the wire tests cover each)
NODE_TYPES = (
    "sensor_msgs/msg/PointCloud2",
    "nav_msgs/msg/Odometry",
    "std_msgs/msg/String",
    "autoware_perception_msgs/msg/PredictedObjects",
    "autoware_perception_msgs/msg/DetectedObjects",
    "autoware_control_msgs/msg/Control",
    "autoware_planning_msgs/msg/Trajectory",
    "diagnostic_msgs/msg/DiagnosticArray",
    "visualization_msgs/msg/MarkerArray",
)


@functools.lru_cache(maxsize=1)
def typestore() -> Any:
    """rosbags' ROS 2 Humble type store with Autoware's messages registered."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    types: dict[str, Any] = {}
    for name, text in AUTOWARE_MSG.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


def msgdef(typename: str) -> str:
    """The ``ros2msg`` schema text (with dependencies) MCAP stores for ``typename``."""
    return typestore().generate_msgdef(typename, ros_version=2)[0]


__all__ = ["AUTOWARE_MSG", "NODE_TYPES", "msgdef", "typestore"]
