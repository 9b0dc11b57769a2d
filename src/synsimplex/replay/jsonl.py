"""JSON Lines drive logs (docs/design.md "Replay of a recorded drive"; docs/replay.md "JSONL").

Line 1, the header::

    {"sensor": "hdl32" | "spec.json", "sensor_to_ego": {"xyz": [x, y, z], "yaw_deg": ψ},
     "vehicle": {"width_m": w, "front_m": f}}

then one line per frame::

    {"t": s, "points": "sweep.bin", "format": "kitti", "ego": {"speed_mps": v},
     "ml": {"obstacles": [{"center_xyz": [...], "size_xyz": [...], "yaw": rad}],
            "lanes": [{"role": "ego", "left": [[x, y], ...], "right": [[x, y], ...]}]}}

Paths are relative to the log. Blank lines are skipped. Frames are read lazily (one cloud in
memory at a time); :func:`count_frames` counts them for a progress bar.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterator

from synsimplex.lidar.io import FORMATS, PointCloudError, read_points
from synsimplex.lidar.sensors import LidarSpec, SpecError, get_sensor
from synsimplex.safe_load import iter_json_lines, load_json
from synsimplex.replay.log import (
    ReplayFrame,
    ReplayHeader,
    ReplayLogError,
    check_frame_rings,
    check_vehicle_bounds,
    mapping,
    max_box_extent_m,
    number,
    parse_ml,
    parse_ml_path,
    parse_sensor_to_ego,
    parse_vehicle,
)

HEADER_KEYS = ("sensor", "sensor_to_ego", "vehicle")
FRAME_KEYS = ("t", "points", "format", "ego", "ml")


def _lines(path: Path) -> Iterator[tuple[int, str]]:
    """Non-blank lines, each checked for size and UTF-8 (:func:`synsimplex.safe_load.iter_json_lines`)."""
    if path.is_dir():
        raise ReplayLogError(f"{str(path)!r} is a directory; a JSONL log is a file (an MCAP rosbag2 folder needs a .mcap inside)")
    try:
        yield from iter_json_lines(path, "log file", error=ReplayLogError)
    except ReplayLogError as exc:
        if "not UTF-8" in str(exc):
            raise ReplayLogError(f"{exc}: is it an MCAP file? (suffix .mcap)") from None
        raise


def _json(line: str, where: str) -> Any:
    """One line under :mod:`synsimplex.safe_load`'s limits (depth, duplicate keys, integers)."""
    return load_json(line, where, error=ReplayLogError)


def parse_header(doc: Any, log_dir: Path, where: str) -> ReplayHeader:
    """The header line: sensor preset or spec file (relative to the log), pose, vehicle."""
    doc = mapping(doc, "header", where, HEADER_KEYS)
    if "sensor" not in doc:
        raise ReplayLogError(f"{where}: header lacks 'sensor' (a preset name or a spec file relative to the log)")
    sensor = doc["sensor"]
    if not isinstance(sensor, str) or not sensor:
        raise ReplayLogError(f"{where}: sensor must be a preset name or a spec file, got {sensor!r}")
    candidate = log_dir / sensor
    try:
        spec = get_sensor(str(candidate) if candidate.suffix.lower() in (".json", ".yaml", ".yml") else sensor)
    except SpecError as exc:
        raise ReplayLogError(f"{where}: sensor: {exc}") from None
    pose = parse_sensor_to_ego(doc.get("sensor_to_ego"), where)
    vehicle = parse_vehicle(doc.get("vehicle"), where, pose)
    check_vehicle_bounds(vehicle, pose, spec, where)  # bounds from the sensor, refused here (issue 21)
    return ReplayHeader(spec=spec, sensor_to_ego=pose, vehicle=vehicle, source=str(log_dir))


def parse_frame(doc: Any, log_dir: Path, where: str, *, spec: LidarSpec | None = None) -> ReplayFrame:
    """A frame line: reads its point file (errors name the line and the file); with the header's
    ``spec``, ML boxes and ring indices are bounded by the sensor (:func:`max_box_extent_m`,
    :func:`check_frame_rings`)."""
    doc = mapping(doc, "frame", where, FRAME_KEYS)
    for key in ("t", "points"):
        if key not in doc:
            raise ReplayLogError(f"{where}: frame lacks {key!r}")
    t = number(doc["t"], "t", where)
    points = doc["points"]
    if not isinstance(points, str) or not points:
        raise ReplayLogError(f"{where}: points must be a point-file path relative to the log, got {points!r}")
    fmt = doc.get("format")
    if fmt is not None and fmt not in FORMATS:
        raise ReplayLogError(f"{where}: format must be one of {list(FORMATS)}, got {fmt!r}")
    speed = None
    if "ego" in doc:
        ego = mapping(doc["ego"], "ego", where, ("speed_mps",))
        if "speed_mps" in ego:
            speed = number(ego["speed_mps"], "ego.speed_mps", where, lo=0.0)
    footprints, lanes = parse_ml(doc.get("ml"), where, max_extent_m=None if spec is None else max_box_extent_m(spec))
    try:
        cloud = read_points(log_dir / points, fmt)
    except PointCloudError as exc:
        raise ReplayLogError(f"{where}: points {points!r}: {exc}") from None
    if spec is not None:
        check_frame_rings(cloud, spec, f"{where}: points {points!r}")
    return ReplayFrame(t_s=t, cloud=cloud, speed_mps=speed, ml_footprints=footprints, lanes=lanes, where=where,
                       path=parse_ml_path(doc.get("ml"), where))  # ml.path: issue 22


class JsonlLog:
    """A JSON Lines drive log; iterate for frames (lazily), :attr:`header` after construction."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        first = next(_lines(self.path), None)
        if first is None:
            raise ReplayLogError(f"{self.path}: the log is empty (line 1 must be the header)")
        no, line = first
        self.header = parse_header(_json(line, f"{self.path.name} line {no}"), self.path.parent, f"{self.path.name} line {no}")

    def count_frames(self) -> int:
        """Frame lines (non-blank lines after the header)."""
        return max(sum(1 for _ in _lines(self.path)) - 1, 0)

    def __iter__(self) -> Iterator[ReplayFrame]:
        last_t: float | None = None
        lines = _lines(self.path)
        next(lines)  # the header
        for no, line in lines:
            where = f"{self.path.name} line {no}"
            frame = parse_frame(_json(line, where), self.path.parent, where, spec=self.header.spec)
            if last_t is not None and not frame.t_s > last_t:
                raise ReplayLogError(f"{where}: t must increase from frame to frame, got {frame.t_s!r} after {last_t!r}")
            last_t = frame.t_s
            yield frame


__all__ = ["FRAME_KEYS", "HEADER_KEYS", "JsonlLog", "parse_frame", "parse_header"]
