"""Annotated 3-D boxes and their match to detected obstacles: the evaluation of the detector on
real scans (nuScenes / KITTI annotations; docs/real-data.md, docs/lidar.md "Real sweeps").

A box counts as *covered* when a detected obstacle holds at least :data:`COVER_MIN_POINTS` of its
returns inside the box grown by :data:`COVER_MARGIN_M` — what "the verified layer sees it" means
for the recall figures and for ``detect``'s picture.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from shapely.geometry import Point, Polygon

from synsimplex.errors import Error
from synsimplex.planar import box_corners, rows_dot
from synsimplex.lidar.verified_obstacle import Obstacle

@dataclass(frozen=True)
class AnnotatedBox:
    """A ground-truth 3-D box in the sensor frame (nuScenes-style annotation).

    Attributes:
        label: class name.
        center_xyz: box centre (half-way up), m.
        size_xyz: extent along the box's own x, y, z axes, m.
        yaw_rad: rotation about +z from the sensor x axis, counter-clockwise, rad.
        num_lidar_pts: annotated number of LiDAR returns inside the box.
        valid: the annotation's own validity flag.
    """

    label: str
    center_xyz: tuple[float, float, float]
    size_xyz: tuple[float, float, float]
    yaw_rad: float
    num_lidar_pts: int = 0
    valid: bool = True

    def corners_xy(self) -> np.ndarray:
        """Footprint corners (4, 2), m, counter-clockwise."""
        cx, cy, _ = self.center_xyz
        return box_corners(cx, cy, self.yaw_rad, self.size_xyz[0], self.size_xyz[1])

    def footprint(self) -> Polygon:
        """Footprint polygon (sensor frame x, y), m."""
        return Polygon(self.corners_xy())

    def contains(self, points: np.ndarray, margin_m: float = 0.0) -> np.ndarray:
        """Which of the (M, 3) points lie inside the box grown by ``margin_m`` on every side."""
        p = np.asarray(points, dtype=np.float64)
        d = p - np.asarray(self.center_xyz)
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        lx = c * d[:, 0] + s * d[:, 1]
        ly = -s * d[:, 0] + c * d[:, 1]
        hx, hy, hz = (0.5 * v + margin_m for v in self.size_xyz)
        return (np.abs(lx) <= hx) & (np.abs(ly) <= hy) & (np.abs(d[:, 2]) <= hz)

    @property
    def distance_m(self) -> float:
        """Horizontal distance from the sensor to the nearest footprint point, m (0 if the sensor
        is inside the footprint)."""
        return float(self.footprint().distance(Point(0.0, 0.0)))

    def apparent_width_m(self) -> float:
        """Extent of the footprint perpendicular to the line of sight to its centre, m."""
        cx, cy, _ = self.center_xyz
        n = math.hypot(cx, cy)
        if n == 0.0:
            return float(max(self.size_xyz[:2]))
        perp = np.array([-cy / n, cx / n])
        proj = rows_dot(self.corners_xy(), perp)
        return float(proj.max() - proj.min())


class AnnotationError(Error, ValueError):
    """Malformed annotations file; the message names the field and the value."""


def load_annotations(path: str) -> tuple[list[AnnotatedBox], dict[str, Any]]:
    """Read an annotations JSON (``{"boxes": [{"label", "center_xyz", "size_xyz", "yaw",
    "num_lidar_pts", "valid"}, …], …}``, boxes in the LiDAR frame). Returns (boxes, metadata)."""
    import json
    from pathlib import Path

    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise AnnotationError(f"cannot read annotations {str(p)!r}: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise AnnotationError(f"annotations {str(p)!r} are not valid JSON: {exc}") from None
    if not isinstance(data, dict) or not isinstance(data.get("boxes"), list):
        raise AnnotationError(f"annotations {str(p)!r} must be an object with a 'boxes' list")
    boxes = []
    for i, b in enumerate(data["boxes"]):
        try:
            center = tuple(float(v) for v in b["center_xyz"])
            size = tuple(float(v) for v in b["size_xyz"])
            yaw = float(b.get("yaw", 0.0))
        except (KeyError, TypeError, ValueError) as exc:
            raise AnnotationError(f"annotations {str(p)!r}: boxes[{i}] needs center_xyz, size_xyz, yaw ({exc!r})") from None
        if len(center) != 3 or len(size) != 3 or not all(math.isfinite(v) for v in center + size + (yaw,)):
            raise AnnotationError(f"annotations {str(p)!r}: boxes[{i}] has bad center/size/yaw: {b!r}")
        if min(size) <= 0:
            raise AnnotationError(f"annotations {str(p)!r}: boxes[{i}].size_xyz must be > 0, got {size}")
        boxes.append(
            AnnotatedBox(
                label=str(b.get("label", "object")),
                center_xyz=center,  # type: ignore[arg-type]
                size_xyz=size,  # type: ignore[arg-type]
                yaw_rad=yaw,
                num_lidar_pts=int(b.get("num_lidar_pts", 0)),
                valid=bool(b.get("valid", True)),
            )
        )
    meta = {k: v for k, v in data.items() if k != "boxes"}
    return boxes, meta


#: a box counts as covered when one obstacle has at least this many returns inside it
COVER_MIN_POINTS = 3
#: ... inside the box grown by this margin on every side, m (annotation tolerance)
COVER_MARGIN_M = 0.1


def covering_obstacle(
    box: AnnotatedBox,
    obstacles: Sequence[Obstacle],
    *,
    min_points: int = COVER_MIN_POINTS,
    margin_m: float = COVER_MARGIN_M,
) -> Obstacle | None:
    """The obstacle with the most returns inside ``box`` (grown by ``margin_m``), if it has at
    least ``min_points`` of them; else None. (An obstacle's footprint merely touching the box
    does not count: a large cluster next to the box would then "cover" it.)"""
    fp = box.footprint().buffer(margin_m)
    best, best_n = None, 0
    for o in obstacles:
        if not o.footprint.intersects(fp):
            continue
        n = int(np.count_nonzero(box.contains(o.points, margin_m)))
        if n > best_n:
            best, best_n = o, n
    return best if best_n >= min_points else None


__all__ = ["COVER_MARGIN_M", "COVER_MIN_POINTS", "AnnotatedBox", "AnnotationError", "covering_obstacle",
           "load_annotations"]
