"""``visualization_msgs/MarkerArray`` of the verified obstacles (docs/ros2.md "Outputs"): each
footprint as a closed LINE_STRIP at the ground in the ego frame, coloured as the Foxglove scene
of replay: green = covered by the ML layer, red / orange / yellow = unseen in zone 1 / 2 / 3;
opaque when in the braking zone, faint otherwise. A DELETEALL first clears the last frame's.
Every obstacle in the braking zone is drawn, then the nearest others up to :data:`MAX_MARKERS`
(building a marker's points costs ~0.1 ms: a frame's hundred road-side clusters would cost more
than the layer itself)."""

from __future__ import annotations

from typing import Any

import numpy as np

from synsimplex.ros2.convert import header, pose_msg
from synsimplex.ros2.idl import idl_type

ZONE_RGB = {None: (0.1, 0.8, 0.2), 1: (0.9, 0.1, 0.1), 2: (1.0, 0.55, 0.0), 3: (0.95, 0.85, 0.1)}
NAMESPACE = "synsimplex/obstacles"
MAX_MARKERS = 32


def _marker(ns: int, frame_id: str, mid: int, action: int, **kw: Any) -> Any:
    T = idl_type
    zero = T("builtin_interfaces/msg/Duration")(sec=0, nanosec=0)
    fields = dict(
        header=header(ns, frame_id), ns=NAMESPACE, id=mid, type=4, action=action, pose=pose_msg(0.0, 0.0, 0.0, 0.0),
        scale=T("geometry_msgs/msg/Vector3")(x=0.1, y=0.0, z=0.0), color=T("std_msgs/msg/ColorRGBA")(r=0.0, g=0.0, b=0.0, a=0.0),
        lifetime=zero, frame_locked=False, points=[], colors=[], texture_resource="",
        texture=T("sensor_msgs/msg/CompressedImage")(header=header(0, ""), format="", data=[]), uv_coordinates=[], text="",
        mesh_resource="", mesh_file=T("visualization_msgs/msg/MeshFile")(filename="", data=[]), mesh_use_embedded_materials=False)
    fields.update(kw)
    return T("visualization_msgs/msg/Marker")(**fields)


def obstacle_markers(ns: int, result: Any, sensor_xy: np.ndarray, frame_id: str = "base_link") -> Any:
    """MarkerArray of a replay :class:`~synsimplex.replay.runner.FrameResult`'s obstacles."""
    T = idl_type
    markers = [_marker(ns, frame_id, 0, 3)]  # DELETEALL
    hot = [o for o in result.obstacles if o.in_braking_zone]
    rest = sorted((o for o in result.obstacles if not o.in_braking_zone), key=lambda o: o.distance_m)
    for o in hot + rest[:max(MAX_MARKERS - len(hot), 0)]:
        r, g, b = ZONE_RGB[None if o.covered else o.zone]
        ring = np.vstack([o.footprint_xy, o.footprint_xy[:1]]) + sensor_xy
        pts = [T("geometry_msgs/msg/Point")(x=float(x), y=float(y), z=0.0) for x, y in ring]
        markers.append(_marker(ns, frame_id, int(o.obstacle_id) + 1, 0, points=pts,
                               color=T("std_msgs/msg/ColorRGBA")(r=r, g=g, b=b, a=1.0 if o.in_braking_zone else 0.35)))
    return T("visualization_msgs/msg/MarkerArray")(markers=markers)


__all__ = ["obstacle_markers"]
