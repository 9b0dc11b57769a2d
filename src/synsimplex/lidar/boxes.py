"""Box obstacles for the simulated LiDAR (sensor frame: x forward, y left, z up, m): the oriented
:class:`Box`, constructors for boxes standing on flat ground or facing the sensor, packing test
obstacles into sweeps, and the world → sensor transform (docs/design.md §"LiDAR safety perception",
"Simulated LiDAR"). Split from ``raycast.py`` (issue 14); ``raycast`` re-exports every name.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np
from synsimplex.errors import Error
from synsimplex.planar import box_corners


class RaycastError(Error, ValueError):
    """Invalid ray-caster input; the message names the field and the value."""


def _finite_tuple(name: str, value: object, n: int) -> tuple[float, ...]:
    if type(value) is tuple and len(value) == n and all(type(v) is float and math.isfinite(v) for v in value):
        return value  # already n finite floats (the simulator's boxes, every frame): as the path below returns them
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise RaycastError(f"Box.{name} must be {n} numbers, got {value!r}") from None
    if arr.shape != (n,):
        raise RaycastError(f"Box.{name} must be {n} numbers, got {value!r}")
    if not np.all(np.isfinite(arr)):
        raise RaycastError(f"Box.{name} must be finite, got {value!r}")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class Box:
    """An oriented box obstacle in the sensor frame.

    Attributes:
        center_xyz: box centre (x, y, z), m, sensor frame (the ground is z = −mount height).
        size_xyz: (length along the box's own x axis, width, height), m, all > 0.
        yaw_rad: rotation of the box about +z, rad (0 = length along the sensor's x axis).
    """

    center_xyz: tuple[float, float, float]
    size_xyz: tuple[float, float, float]
    yaw_rad: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "center_xyz", _finite_tuple("center_xyz", self.center_xyz, 3))
        size = _finite_tuple("size_xyz", self.size_xyz, 3)
        for axis, v in zip(("length", "width", "height"), size):
            if v <= 0:
                raise RaycastError(f"Box.size_xyz {axis} must be > 0 m, got {v!r} (size_xyz={size})")
        object.__setattr__(self, "size_xyz", size)
        if isinstance(self.yaw_rad, bool) or not isinstance(self.yaw_rad, (int, float, np.floating, np.integer)):
            raise RaycastError(f"Box.yaw_rad must be a number, got {self.yaw_rad!r}")
        if not math.isfinite(float(self.yaw_rad)):
            raise RaycastError(f"Box.yaw_rad must be finite, got {self.yaw_rad!r}")
        object.__setattr__(self, "yaw_rad", float(self.yaw_rad))

    @property
    def z_min(self) -> float:
        """Bottom of the box, m (sensor frame)."""
        return self.center_xyz[2] - 0.5 * self.size_xyz[2]

    @property
    def z_max(self) -> float:
        """Top of the box, m (sensor frame)."""
        return self.center_xyz[2] + 0.5 * self.size_xyz[2]

    def corners_xy(self) -> np.ndarray:
        """The footprint's four corners (x, y), m, counter-clockwise, shape (4, 2)."""
        cx, cy, _ = self.center_xyz
        return box_corners(cx, cy, self.yaw_rad, self.size_xyz[0], self.size_xyz[1])

    def footprint(self):
        """The footprint as a shapely Polygon (sensor frame x, y)."""
        from shapely.geometry import Polygon

        return Polygon(self.corners_xy())


def ground_box(
    mount_height_m: float,
    x_m: float,
    y_m: float,
    length_m: float,
    width_m: float,
    height_m: float,
    *,
    yaw_rad: float = 0.0,
    gap_m: float = 0.0,
) -> Box:
    """A box standing on flat ground, given by its footprint centre (x, y) in the sensor frame.

    ``height_m`` is the box's own vertical extent; its bottom is ``gap_m`` above the ground and its
    top therefore ``gap_m + height_m`` above the ground (the ground is z = −mount_height_m).
    """
    for name, v in (("mount_height_m", mount_height_m), ("gap_m", gap_m)):
        if not math.isfinite(float(v)) or v < 0:
            raise RaycastError(f"ground_box {name} must be finite and >= 0, got {v!r}")
    zc = -float(mount_height_m) + float(gap_m) + 0.5 * float(height_m)
    return Box((x_m, y_m, zc), (length_m, width_m, height_m), yaw_rad)


def facing_box(
    mount_height_m: float,
    azimuth_rad: float,
    distance_m: float,
    lateral_m: float,
    length_m: float,
    width_m: float,
    height_m: float,
    *,
    gap_m: float = 0.0,
) -> Box:
    """A box on flat ground whose front face is perpendicular to the direction ``azimuth_rad``.

    In the frame rotated by ``azimuth_rad`` (x' along that direction) the front face is the
    plane x' = ``distance_m`` (m), the box is centred at y' = ``lateral_m`` (m) and extends
    ``length_m`` behind its face; bottom ``gap_m`` and top ``gap_m + height_m`` above the ground.
    With ``lateral_m = 0`` this is the detectability analysis' canonical obstacle at distance x.
    """
    c, s = math.cos(azimuth_rad), math.sin(azimuth_rad)
    cx, cy = distance_m + 0.5 * length_m, lateral_m
    return ground_box(
        mount_height_m, c * cx - s * cy, s * cx + c * cy, length_m, width_m, height_m, yaw_rad=azimuth_rad, gap_m=gap_m
    )


def pack_around(
    mount_height_m: float,
    obstacles: Sequence[Sequence[float]],
    *,
    separation_deg: float = 3.0,
) -> list[list[tuple[int, Box]]]:
    """Place many test obstacles in as few sweeps as possible, each in its own azimuth sector.

    ``obstacles`` rows are (distance_m, lateral_m, length_m, width_m, height_m, gap_m) as for
    :func:`facing_box`. Sectors are separated by ``separation_deg`` of free ground so that no two
    obstacles share a column (the detector treats columns independently except for clustering,
    which cannot bridge ground columns). Returns one list of (obstacle index, Box) per sweep.
    """
    scans: list[list[tuple[int, Box]]] = []
    current: list[tuple[int, Box]] = []
    az = 0.0
    sep = math.radians(separation_deg)
    for i, row in enumerate(obstacles):
        d, y0, length, width, height, gap = (float(v) for v in row)
        half = math.atan2(abs(y0) + 0.5 * width, d)  # bounds the half-extent seen from the sensor
        span = 2.0 * half + sep
        if span > 2.0 * math.pi:
            raise RaycastError(f"obstacle {i} (distance {d} m, width {width} m) does not fit in one sweep")
        if az + span > 2.0 * math.pi:
            scans.append(current)
            current, az = [], 0.0
        current.append((i, facing_box(mount_height_m, az + 0.5 * span, d, y0, length, width, height, gap_m=gap)))
        az += span
    if current:
        scans.append(current)
    return scans


def boxes_in_sensor_frame(
    boxes_world: Iterable[Box],
    sensor_pose: tuple[float, float, float],
    mount_height_m: float,
) -> list[Box]:
    """Transform boxes given in a world frame (ground = world z 0) into the sensor frame.

    Args:
        boxes_world: boxes with world coordinates; ``center_xyz[2]`` is the height of the box
            centre above the (flat) ground, m.
        sensor_pose: (x, y, yaw) of the point on the ground under the sensor, m, m, rad (the
            closed-loop simulator mounts the LiDAR on the ego: x forward = ego heading).
        mount_height_m: sensor height above the ground, m.

    Returns:
        The same boxes in the sensor frame (x forward, y left, z up, origin at the sensor).
    """
    try:
        px, py, pyaw = (float(v) for v in sensor_pose)
    except (TypeError, ValueError):
        raise RaycastError(f"sensor_pose must be (x, y, yaw), got {sensor_pose!r}") from None
    if not all(math.isfinite(v) for v in (px, py, pyaw)):
        raise RaycastError(f"sensor_pose must be finite, got {sensor_pose!r}")
    if not math.isfinite(float(mount_height_m)) or mount_height_m < 0:
        raise RaycastError(f"mount_height_m must be finite and >= 0, got {mount_height_m!r}")
    c, s = math.cos(pyaw), math.sin(pyaw)
    out = []
    for b in boxes_world:
        if not isinstance(b, Box):
            raise RaycastError(f"boxes_world must hold Box objects, got {type(b).__name__}")
        dx, dy = b.center_xyz[0] - px, b.center_xyz[1] - py
        # rotate the world offset by -yaw into the sensor axes
        sx, sy = c * dx + s * dy, -s * dx + c * dy
        out.append(Box((sx, sy, b.center_xyz[2] - mount_height_m), b.size_xyz, b.yaw_rad - pyaw))
    return out


__all__ = ["Box", "RaycastError", "boxes_in_sensor_frame", "facing_box", "ground_box", "pack_around"]
