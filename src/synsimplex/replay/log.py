"""Value types of a recorded drive and the checks of its fields (docs/design.md "Replay of a recorded
drive"). Readers (:mod:`.jsonl`, :mod:`.mcap_log`) build these; every bad value raises
:class:`ReplayLogError` naming the line (or message), the field and the value.

Frames: ML geometry is in the **ego frame** (x forward, y left, z up, origin where the log says:
``sensor_to_ego`` places the LiDAR in it); the cloud is in the **sensor frame** as recorded.
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Iterator, Mapping, Sequence

import numpy as np

from synsimplex import libm
from synsimplex.errors import Error
from synsimplex.planar import box_corners
from synsimplex.lidar.io import PointCloud
from synsimplex.lidar.sensors import LidarSpec
from synsimplex.validation import is_finite_real

LANE_ROLES = ("left", "ego", "right")
DEFAULT_FRONT_OVERHANG_M = 2.4
"""Sensor → front bumper when the log gives no ``vehicle.front_m`` (the EgoState default), m."""


class ReplayLogError(Error, ValueError):
    """An invalid recorded drive; the message names where (line / message), the field and the value."""


@contextmanager
def decoder_errors(source: object, what: str) -> Iterator[None]:
    """Turn whatever a third-party decoder raises on corrupt bytes (mcap, zstd/lz4, CDR, rosbags:
    ``ZstdError``, ``UnicodeDecodeError``, ``struct.error``, ``KeyError``, …) into one
    :class:`ReplayLogError` naming the file; our own errors pass unchanged (issue 21)."""
    try:
        yield
    except ReplayLogError:
        raise
    except Exception as exc:  # noqa: BLE001 - the decoders' error types are not a documented set
        from synsimplex.safe_load import one_line

        raise ReplayLogError(one_line(f"{source}: not a readable {what} ({type(exc).__name__}: {exc})")) from None


@dataclass(frozen=True)
class SensorToEgo:
    """Pose of the LiDAR in the ego frame: position (m) and yaw about z (deg, counter-clockwise).

    ``p_ego = R(yaw) · p_sensor + xyz``. nuScenes LIDAR_TOP (x right, y forward): yaw −90°.
    """

    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_deg: float = 0.0

    def rotate_xy(self, xy: np.ndarray) -> np.ndarray:
        """Sensor-frame x, y (N, 2) → ego-aligned axes about the sensor (no translation), m."""
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        return np.column_stack([c * xy[:, 0] - s * xy[:, 1], s * xy[:, 0] + c * xy[:, 1]])


#: height of the front edge a roof sensor looks over (a passenger car's bonnet), m: the default
#: self-occlusion of the sensor-health check is the ground hit of a ray grazing it
BONNET_HEIGHT_M = 1.0


@dataclass(frozen=True)
class Vehicle:
    """The ego body: width (m), ego origin → front bumper (m) and, optionally, the horizontal
    distance within which the body hides the flat ground from the LiDAR (m)."""

    width_m: float = 2.0
    front_m: float | None = None
    self_occlusion_m: float | None = None

    def self_occlusion(self, sensor: SensorToEgo, mount_height_m: float) -> float:
        """Flat-ground distance (m, from the sensor) hidden by the body ahead: the declared
        ``self_occlusion_m``, else where a ray over the front bumper's top edge
        (:data:`BONNET_HEIGHT_M`) meets the ground, o·H / (H − h_bonnet); 0 for a sensor mounted
        no higher than the bonnet (SafetyConfig.health_self_occlusion_m)."""
        if self.self_occlusion_m is not None:
            return float(self.self_occlusion_m)
        h = float(mount_height_m)
        if h <= BONNET_HEIGHT_M:
            return 0.0
        return self.front_overhang_m(sensor) * h / (h - BONNET_HEIGHT_M)

    def front_overhang_m(self, sensor: SensorToEgo) -> float:
        """Sensor → front bumper along x, m (the safety layer measures from the sensor)."""
        if self.front_m is None:
            return DEFAULT_FRONT_OVERHANG_M
        return float(self.front_m) - float(sensor.xyz[0])


@dataclass(frozen=True)
class ReplayHeader:
    """What holds for the whole drive: the sensor spec, its pose on the ego, the ego body."""

    spec: LidarSpec
    sensor_to_ego: SensorToEgo = SensorToEgo()
    vehicle: Vehicle = Vehicle()
    source: str = ""


@dataclass(frozen=True, eq=False)
class ReplayFrame:
    """One logged LiDAR frame with what the ML layer output at that instant.

    Attributes:
        t_s: time, s (strictly increasing over a log).
        cloud: the sweep in the sensor frame.
        speed_mps: ego speed, m/s (>= 0), or None when the log has none (``--speed`` needed).
        ml_footprints: ML obstacle footprints, ego frame, m (each (4, 2)); None = no ML output logged.
        lanes: lane boundaries by role (``"left"``/``"ego"``/``"right"``) → (left, right) polylines,
            ego frame, m; None = no lanes (M2S falls back to PS).
        where: ``"line 7"`` / ``"message 3 on /points"`` for messages.
    """

    t_s: float
    cloud: PointCloud
    speed_mps: float | None
    ml_footprints: tuple[np.ndarray, ...] | None
    lanes: dict[str, tuple[np.ndarray, np.ndarray]] | None
    where: str
    # the ML layer's planned path (issue 22; additive): None = not logged (a straight path assumed)
    path: "PlannedPath | None" = None


# --- header bounds (issue 21): each from the sensor the log declares, refused at the header ------------------
#: share of the in-range downward beams a body may hide from the sensor: hiding more, the sensor-health
#: check would vouch for the corridor from fewer than half of the beams that can see the road
MAX_HIDDEN_BEAM_SHARE = 0.5


def ground_hits_m(spec: LidarSpec) -> list[float]:
    """Flat-ground hit distances (m, horizontal, ascending) of the sensor's downward beams whose
    return is within its range limits (the beams the sensor-health corridor uses, lidar/health.py)."""
    h = float(spec.mount_height_m)
    out = []
    for theta in spec.beam_inclinations_rad:
        if theta < 0.0 and h > 0.0 and spec.min_range_m < h / math.sin(-theta) < spec.max_range_m:
            out.append(h / math.tan(-theta))
    return sorted(out)


def max_self_occlusion_m(spec: LidarSpec) -> float:
    """Largest flat-ground distance a vehicle body may hide (m): the ground hit of the beam that
    leaves :data:`MAX_HIDDEN_BEAM_SHARE` of the in-range downward beams visible (HDL-32E at
    1.84 m: 6.4 m; the nuScenes car hides ~4.2 m). 0 for a sensor with no such beam."""
    hits = ground_hits_m(spec)
    if not hits:
        return 0.0
    return hits[int(len(hits) * MAX_HIDDEN_BEAM_SHARE)]


def max_front_overhang_m(spec: LidarSpec) -> float:
    """Largest sensor → front-bumper distance (m): the sensor's ``max_range_m`` (a bumper beyond
    it leaves nothing ahead of the vehicle the sensor can see)."""
    return float(spec.max_range_m)


def max_box_extent_m(spec: LidarSpec) -> float:
    """Largest ML box side (m): the diameter of the sensor's view, 2 · ``max_range_m`` (a larger
    box claims an object the sensor could not hold in one sweep; a 2e9 m box covers everything)."""
    return 2.0 * float(spec.max_range_m)


def check_vehicle_bounds(vehicle: "Vehicle", sensor: "SensorToEgo", spec: LidarSpec, where: str) -> None:
    """Refuse a vehicle the sensor cannot serve (:func:`max_front_overhang_m`, width within the
    same view, :func:`max_self_occlusion_m` on a declared self-occlusion), naming the field."""
    overhang, limit = vehicle.front_overhang_m(sensor), max_front_overhang_m(spec)
    if overhang > limit:
        raise ReplayLogError(f"{where}: vehicle.front_m ({vehicle.front_m!r}) puts the front bumper {overhang:g} m "
                             f"ahead of the sensor, beyond its max_range_m {limit:g} m ({spec.name})")
    if vehicle.width_m > 2.0 * limit:
        raise ReplayLogError(f"{where}: vehicle.width_m ({vehicle.width_m!r}) exceeds the sensor's view "
                             f"(2 x max_range_m = {2.0 * limit:g} m, {spec.name})")
    # the declared value only: the one derived from front_m (a bonnet-edge shadow) is the
    # documented default and stays as it was
    occl, occl_limit = vehicle.self_occlusion_m, max_self_occlusion_m(spec)
    if occl is not None and occl > occl_limit:
        raise ReplayLogError(
            f"{where}: vehicle.self_occlusion_m ({occl!r}) would hide the flat ground beyond {occl_limit:.2f} m, where "
            f"more than {MAX_HIDDEN_BEAM_SHARE:.0%} of {spec.name}'s in-range downward beams are hidden (docs/replay.md)")


def check_frame_rings(cloud: PointCloud, spec: LidarSpec, where: str) -> None:
    """A ring index must name one of the sensor's beams (0 .. n_beams − 1)."""
    if cloud.ring is not None and len(cloud.ring):
        top = int(cloud.ring.max())
        if top >= spec.n_beams:
            i = int(cloud.ring.argmax())
            raise ReplayLogError(f"{where}: ring {top} (point {i}) names no beam of {spec.name} "
                                 f"({spec.n_beams} beams: ring 0..{spec.n_beams - 1})")


def checked_rings(frames: Iterator["ReplayFrame"], spec: LidarSpec) -> Iterator["ReplayFrame"]:
    """``frames`` with :func:`check_frame_rings` applied to each (the MCAP / rosbag readers)."""
    for frame in frames:
        check_frame_rings(frame.cloud, spec, frame.where)
        yield frame


def number(value: Any, field: str, where: str, *, lo: float | None = None) -> float:
    """A finite real number (bool refused), optionally >= ``lo``."""
    if not is_finite_real(value):
        raise ReplayLogError(f"{where}: {field} must be a finite number, got {value!r}")
    if lo is not None and float(value) < lo:
        raise ReplayLogError(f"{where}: {field} must be >= {lo:g}, got {value!r}")
    return float(value)


def vector(value: Any, n: int, field: str, where: str) -> tuple[float, ...]:
    """A list of ``n`` finite numbers."""
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise ReplayLogError(f"{where}: {field} must be a list of {n} numbers, got {value!r}")
    return tuple(number(v, f"{field}[{i}]", where) for i, v in enumerate(value))


def mapping(value: Any, field: str, where: str, known: Sequence[str]) -> Mapping[str, Any]:
    """A JSON object with only the ``known`` keys."""
    if not isinstance(value, Mapping):
        raise ReplayLogError(f"{where}: {field} must be an object, got {value!r}")
    unknown = sorted(set(value) - set(known))
    if unknown:
        raise ReplayLogError(f"{where}: {field} has unknown key(s) {unknown}; known: {list(known)}")
    return value


def polyline(value: Any, field: str, where: str) -> np.ndarray:
    """At least two finite [x, y] points, m."""
    if not isinstance(value, (list, tuple)) or len(value) < 2:
        raise ReplayLogError(f"{where}: {field} must be a list of at least 2 [x, y] points, got {value!r}")
    return np.array([vector(p, 2, f"{field}[{i}]", where) for i, p in enumerate(value)], dtype=np.float64)


def box_footprint(box: Any, field: str, where: str, *, max_extent_m: float | None = None) -> np.ndarray:
    """Footprint (4, 2) of ``{"center_xyz", "size_xyz", "yaw"}`` (ego frame, m, rad); each side at
    most ``max_extent_m`` (:func:`max_box_extent_m`) when given."""
    box = mapping(box, field, where, ("center_xyz", "size_xyz", "yaw", "label", "id", "score"))
    for key in ("center_xyz", "size_xyz"):
        if key not in box:
            raise ReplayLogError(f"{where}: {field} lacks {key!r}")
    cx, cy, _cz = vector(box["center_xyz"], 3, f"{field}.center_xyz", where)
    size = vector(box["size_xyz"], 3, f"{field}.size_xyz", where)
    if min(size) <= 0:
        raise ReplayLogError(f"{where}: {field}.size_xyz must be > 0 m each, got {list(size)}")
    if max_extent_m is not None and max(size) > max_extent_m:
        raise ReplayLogError(f"{where}: {field}.size_xyz {list(size)} has a side above {max_extent_m:g} m "
                             "(2 x the sensor's max_range_m): no object the sensor can see")
    yaw = number(box.get("yaw", 0.0), f"{field}.yaw", where)
    return box_corners(cx, cy, yaw, size[0], size[1])


def parse_ml(ml: Any, where: str, *, max_extent_m: float | None = None,
             ) -> tuple[tuple[np.ndarray, ...] | None, dict[str, tuple[np.ndarray, np.ndarray]] | None]:
    """The ``ml`` field: ``{"obstacles": [box, ...], "lanes": [{"role", "left", "right"}, ...]}``
    (box sides at most ``max_extent_m``, :func:`max_box_extent_m`, when given).

    Returns (footprints or None, lanes by role or None). Absent keys = the ML layer output nothing.
    """
    if ml is None:
        return None, None
    ml = mapping(ml, "ml", where, ("obstacles", "lanes", "path"))  # path: parse_ml_path
    footprints = None
    if "obstacles" in ml:
        obs = ml["obstacles"]
        if not isinstance(obs, list):
            raise ReplayLogError(f"{where}: ml.obstacles must be a list, got {obs!r}")
        footprints = tuple(box_footprint(b, f"ml.obstacles[{i}]", where, max_extent_m=max_extent_m)
                           for i, b in enumerate(obs))
    lanes = None
    if "lanes" in ml and ml["lanes"] is not None:
        raw = ml["lanes"]
        if not isinstance(raw, list):
            raise ReplayLogError(f"{where}: ml.lanes must be a list, got {raw!r}")
        lanes = {}
        for i, lane in enumerate(raw):
            lane = mapping(lane, f"ml.lanes[{i}]", where, ("role", "left", "right"))
            role = lane.get("role")
            if role not in LANE_ROLES:
                raise ReplayLogError(f"{where}: ml.lanes[{i}].role must be one of {list(LANE_ROLES)}, got {role!r}")
            if role in lanes:
                raise ReplayLogError(f"{where}: ml.lanes[{i}].role {role!r} appears twice")
            for side in ("left", "right"):
                if side not in lane:
                    raise ReplayLogError(f"{where}: ml.lanes[{i}] lacks {side!r}")
            lanes[role] = (polyline(lane["left"], f"ml.lanes[{i}].left", where),
                           polyline(lane["right"], f"ml.lanes[{i}].right", where))
        if lanes and "ego" not in lanes:
            raise ReplayLogError(f"{where}: ml.lanes has no lane with role 'ego' (roles: {sorted(lanes)})")
        lanes = lanes or None
    return footprints, lanes


def parse_sensor_to_ego(value: Any, where: str) -> SensorToEgo:
    """``{"xyz": [x, y, z], "yaw_deg": ψ}`` (both optional)."""
    if value is None:
        return SensorToEgo()
    value = mapping(value, "sensor_to_ego", where, ("xyz", "yaw_deg"))
    xyz = vector(value.get("xyz", [0.0, 0.0, 0.0]), 3, "sensor_to_ego.xyz", where)
    yaw = number(value.get("yaw_deg", 0.0), "sensor_to_ego.yaw_deg", where)
    return SensorToEgo(xyz=xyz, yaw_deg=yaw)  # type: ignore[arg-type]


def parse_vehicle(value: Any, where: str, sensor: SensorToEgo) -> Vehicle:
    """``{"width_m": w, "front_m": ego origin → front bumper, "self_occlusion_m": d}`` (all
    optional)."""
    if value is None:
        return Vehicle()
    value = mapping(value, "vehicle", where, ("width_m", "front_m", "self_occlusion_m"))
    width = number(value.get("width_m", 2.0), "vehicle.width_m", where)
    if width <= 0:
        raise ReplayLogError(f"{where}: vehicle.width_m must be > 0 m, got {width!r}")
    front = number(value["front_m"], "vehicle.front_m", where) if "front_m" in value else None
    occl = number(value["self_occlusion_m"], "vehicle.self_occlusion_m", where) if "self_occlusion_m" in value else None
    if occl is not None and occl < 0:
        raise ReplayLogError(f"{where}: vehicle.self_occlusion_m must be >= 0 m, got {occl!r}")
    vehicle = Vehicle(width_m=width, front_m=front, self_occlusion_m=occl)
    if vehicle.front_overhang_m(sensor) < 0:
        raise ReplayLogError(
            f"{where}: vehicle.front_m ({front!r}) lies behind the sensor (sensor_to_ego.xyz[0] = {sensor.xyz[0]!r}): "
            "the front bumper must be ahead of the LiDAR"
        )
    return vehicle


# -- the planned path (issue 22; additive) ---------------------------------------------------


@dataclass(frozen=True, eq=False)
class PlannedPath:
    """The ML layer's planned path: poses of the ego origin in the ego frame at the frame's time
    (docs/replay.md "The planned path").

    Attributes:
        times_s: time of each pose after the frame, s (non-decreasing, from 0).
        poses: (N, 3) x, y (m) and heading (rad, counter-clockwise from x) of the ego origin.
    """

    times_s: np.ndarray
    poses: np.ndarray


def path_from_xy(times_s: np.ndarray, xy: np.ndarray, yaw: np.ndarray | None) -> PlannedPath:
    """A :class:`PlannedPath`; a missing heading is the path's tangent (the last segment's at the end)."""
    xy = np.asarray(xy, dtype=np.float64)
    if yaw is None:
        d = np.diff(xy, axis=0)
        seg = libm.atan2(d[:, 1], d[:, 0]) if len(d) else np.zeros(0)
        yaw = np.concatenate([seg, seg[-1:]]) if len(seg) else np.zeros(len(xy))
    return PlannedPath(times_s=np.asarray(times_s, dtype=np.float64), poses=np.column_stack([xy, yaw]))


def parse_ml_path(ml: Any, where: str) -> PlannedPath | None:
    """``ml.path``: ``[{"t": s, "xy": [x, y], "yaw": rad (optional)}, ...]`` (≥ 2 poses, ego
    frame, t non-decreasing from ≥ 0); None when absent."""
    if not isinstance(ml, Mapping) or ml.get("path") is None:
        return None
    raw = ml["path"]
    if not isinstance(raw, list) or len(raw) < 2:
        raise ReplayLogError(f"{where}: ml.path must be a list of at least 2 poses, got {raw!r}")
    times, xy, yaws = [], [], []
    for i, pose in enumerate(raw):
        pose = mapping(pose, f"ml.path[{i}]", where, ("t", "xy", "yaw"))
        for key in ("t", "xy"):
            if key not in pose:
                raise ReplayLogError(f"{where}: ml.path[{i}] lacks {key!r}")
        t = number(pose["t"], f"ml.path[{i}].t", where, lo=0.0)
        if times and t < times[-1]:
            raise ReplayLogError(f"{where}: ml.path[{i}].t must not decrease, got {t!r} after {times[-1]!r}")
        times.append(t)
        xy.append(vector(pose["xy"], 2, f"ml.path[{i}].xy", where))
        yaws.append(number(pose["yaw"], f"ml.path[{i}].yaw", where) if "yaw" in pose else None)
    if any(y is None for y in yaws) and not all(y is None for y in yaws):
        raise ReplayLogError(f"{where}: ml.path: give yaw for every pose or for none")
    yaw = None if yaws[0] is None else np.array(yaws, dtype=np.float64)
    return path_from_xy(np.array(times), np.array(xy), yaw)


__all__ = [
    "DEFAULT_FRONT_OVERHANG_M",
    "PlannedPath",
    "parse_ml_path",
    "path_from_xy",
    "LANE_ROLES",
    "ReplayFrame",
    "ReplayHeader",
    "ReplayLogError",
    "SensorToEgo",
    "Vehicle",
    "box_footprint",
    "check_frame_rings",
    "checked_rings",
    "check_vehicle_bounds",
    "decoder_errors",
    "ground_hits_m",
    "max_box_extent_m",
    "max_front_overhang_m",
    "max_self_occlusion_m",
    "mapping",
    "number",
    "parse_ml",
    "parse_sensor_to_ego",
    "parse_vehicle",
    "polyline",
    "vector",
]
