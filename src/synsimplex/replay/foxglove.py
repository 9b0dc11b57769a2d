"""Foxglove MCAP output of a replay: open it in Foxglove (3D panel, frame ``ego``) to see where
and why the safety layer would have braked (docs/replay.md "Foxglove").

JSON-encoded messages with the Foxglove schemas (schema encoding ``jsonschema``):

=====================  ======================  ===================================================
topic                  schema                  content
=====================  ======================  ===================================================
``/lidar/points``      foxglove.PointCloud     the returns in the range image, ego frame; field
                                               ``class``: 0 other, 1 ground, 2 obstacle,
                                               3 obstacle in the braking zone
``/safety/scene``      foxglove.SceneUpdate    verified obstacles as prisms coloured by zone and
                                               coverage (green covered; red zone 1, orange
                                               zone 2, yellow zone 3; bold = in the braking
                                               zone), their labels, the braking-zone ring, the
                                               ML boxes (blue), the lanes (white), the ego
                                               coloured by the decision with the reason
``/safety/decision``   synsimplex.ReplayFrame  the per-frame JSON record of ``replay --json``
                                               plus ``level`` (0 none, 1 throttle release,
                                               2 brake) for a Plot panel
=====================  ======================  ===================================================
"""

from __future__ import annotations

import base64
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from synsimplex.replay.log import ReplayHeader
from synsimplex.replay.runner import FrameResult, ReplayRunner
from synsimplex.safety import braking_distance

FRAME_ID = "ego"
TOPICS = {"/lidar/points": "foxglove.PointCloud", "/safety/scene": "foxglove.SceneUpdate",
          "/safety/decision": "synsimplex.ReplayFrame"}
LEVEL = {"none": 0, "throttle_release": 1, "brake": 2}
_ZONE_RGB = {1: (0.9, 0.1, 0.1), 2: (1.0, 0.55, 0.0), 3: (0.95, 0.85, 0.1)}
_COVERED_RGB = (0.15, 0.75, 0.25)
_DECISION_RGB = {"none": (0.15, 0.75, 0.25), "throttle_release": (1.0, 0.55, 0.0), "brake": (0.9, 0.1, 0.1)}


# --- JSON schemas (the Foxglove message schemas, the fields written here) ---------------------
def _obj(props: dict[str, Any]) -> dict[str, Any]:
    return {"type": "object", "properties": props}


_NUM = {"type": "number"}
_TIME = _obj({"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}})
_VEC3 = _obj({"x": _NUM, "y": _NUM, "z": _NUM})
_QUAT = _obj({"x": _NUM, "y": _NUM, "z": _NUM, "w": _NUM})
_POSE = _obj({"position": _VEC3, "orientation": _QUAT})
_COLOR = _obj({"r": _NUM, "g": _NUM, "b": _NUM, "a": _NUM})
_LINE = _obj({"type": {"type": "integer", "description": "0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST"}, "pose": _POSE,
              "thickness": _NUM, "scale_invariant": {"type": "boolean"}, "points": {"type": "array", "items": _VEC3},
              "color": _COLOR, "colors": {"type": "array", "items": _COLOR},
              "indices": {"type": "array", "items": {"type": "integer"}}})
_TEXT = _obj({"pose": _POSE, "billboard": {"type": "boolean"}, "font_size": _NUM, "scale_invariant": {"type": "boolean"},
              "color": _COLOR, "text": {"type": "string"}})
_CUBE = _obj({"pose": _POSE, "size": _VEC3, "color": _COLOR})
_ARR = {"type": "array"}
SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.PointCloud": {
        "title": "foxglove.PointCloud", **_obj({
            "timestamp": _TIME, "frame_id": {"type": "string"}, "pose": _POSE, "point_stride": {"type": "integer"},
            "fields": {"type": "array", "items": _obj({"name": {"type": "string"}, "offset": {"type": "integer"},
                                                       "type": {"type": "integer"}})},
            "data": {"type": "string", "contentEncoding": "base64"},
        }),
    },
    "foxglove.SceneUpdate": {
        "title": "foxglove.SceneUpdate", **_obj({
            "deletions": {"type": "array", "items": _obj({"timestamp": _TIME, "type": {"type": "integer"},
                                                          "id": {"type": "string"}})},
            "entities": {"type": "array", "items": _obj({
                "timestamp": _TIME, "frame_id": {"type": "string"}, "id": {"type": "string"}, "lifetime": _TIME,
                "frame_locked": {"type": "boolean"},
                "metadata": {"type": "array", "items": _obj({"key": {"type": "string"}, "value": {"type": "string"}})},
                "arrows": _ARR, "cubes": {"type": "array", "items": _CUBE}, "spheres": _ARR, "cylinders": _ARR,
                "lines": {"type": "array", "items": _LINE}, "triangles": _ARR,
                "texts": {"type": "array", "items": _TEXT}, "models": _ARR,
            })},
        }),
    },
    "synsimplex.ReplayFrame": {
        "title": "synsimplex.ReplayFrame", **_obj({
            "t": _NUM, "decision": {"type": "string", "enum": list(LEVEL)}, "level": {"type": "integer"},
            "obstacles": {"type": "integer"}, "critical": _ARR, "speed_mps": _NUM, "reason": {"type": "string"},
        }),
    },
}


def _time(t_s: float) -> dict[str, int]:
    ns = max(int(round(t_s * 1e9)), 0)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _pose(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> dict[str, Any]:
    return {"position": {"x": x, "y": y, "z": z}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}


def _color(rgb: tuple[float, float, float], a: float = 1.0) -> dict[str, float]:
    return {"r": rgb[0], "g": rgb[1], "b": rgb[2], "a": a}


def _line(kind: int, pts: list[tuple[float, float, float]], rgb: tuple[float, float, float], a: float,
          thickness: float) -> dict[str, Any]:
    return {"type": kind, "pose": _pose(), "thickness": thickness, "scale_invariant": False,
            "points": [{"x": float(x), "y": float(y), "z": float(z)} for x, y, z in pts],
            "color": _color(rgb, a), "colors": [], "indices": []}


def _text(x: float, y: float, z: float, text: str, rgb: tuple[float, float, float], size: float = 0.5) -> dict[str, Any]:
    return {"pose": _pose(x, y, z), "billboard": True, "font_size": size, "scale_invariant": False,
            "color": _color(rgb), "text": text}


def _entity(t_s: float, eid: str, *, lines=(), texts=(), cubes=(), metadata=()) -> dict[str, Any]:
    return {"timestamp": _time(t_s), "frame_id": FRAME_ID, "id": eid, "lifetime": {"sec": 0, "nsec": 0},
            "frame_locked": False, "metadata": [{"key": k, "value": str(v)} for k, v in metadata],
            "arrows": [], "cubes": list(cubes), "spheres": [], "cylinders": [], "lines": list(lines),
            "triangles": [], "texts": list(texts), "models": []}


def _prism(fp: np.ndarray, z0: float, z1: float) -> list[tuple[float, float, float]]:
    """LINE_LIST segments of a footprint extruded from z0 to z1."""
    seg = []
    n = len(fp)
    for i in range(n):
        (x0, y0), (x1, y1) = fp[i], fp[(i + 1) % n]
        seg += [(x0, y0, z0), (x1, y1, z0), (x0, y0, z1), (x1, y1, z1), (x0, y0, z0), (x0, y0, z1)]
    return seg


class FoxgloveWriter:
    """Writes one MCAP file; :meth:`add` per frame result, :meth:`close` at the end (atomic rename)."""

    def __init__(self, path: str | os.PathLike[str], header: ReplayHeader, runner: ReplayRunner) -> None:
        from mcap.writer import Writer

        self.path = Path(path)
        self.tmp = self.path.with_name(self.path.name + ".tmp")
        self.header = header
        self.runner = runner
        self.offset = np.array(header.sensor_to_ego.xyz, dtype=np.float64)  # sensor origin -> ego origin
        self.ground_z = -float(header.spec.mount_height_m) + float(self.offset[2])
        self._fh = self.tmp.open("wb")
        self._w = Writer(self._fh)
        self._w.start(profile="", library="synsimplex replay")
        self._channels = {}
        for topic, name in TOPICS.items():
            sid = self._w.register_schema(name=name, encoding="jsonschema", data=json.dumps(SCHEMAS[name]).encode())
            self._channels[topic] = self._w.register_channel(topic=topic, message_encoding="json", schema_id=sid)

    def _put(self, topic: str, t_s: float, doc: dict[str, Any]) -> None:
        ns = max(int(round(t_s * 1e9)), 0)
        self._w.add_message(self._channels[topic], log_time=ns, publish_time=ns, data=json.dumps(doc).encode())

    def add(self, r: FrameResult) -> None:
        """Write one frame's point cloud, scene and decision."""
        pts = r.points_xyz.astype(np.float32) + self.offset.astype(np.float32)
        packed = np.zeros(len(pts), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("class", "<f4")])
        packed["x"], packed["y"], packed["z"], packed["class"] = pts[:, 0], pts[:, 1], pts[:, 2], r.point_class
        self._put("/lidar/points", r.t_s, {
            "timestamp": _time(r.t_s), "frame_id": FRAME_ID, "pose": _pose(), "point_stride": 16,
            "fields": [{"name": n, "offset": 4 * i, "type": 7} for i, n in enumerate(("x", "y", "z", "class"))],
            "data": base64.b64encode(packed.tobytes()).decode("ascii"),
        })
        self._put("/safety/scene", r.t_s, {"deletions": [{"timestamp": _time(r.t_s), "type": 1, "id": ""}],
                                           "entities": self._entities(r)})
        self._put("/safety/decision", r.t_s, {**r.to_dict(), "level": LEVEL[r.decision]})

    def _entities(self, r: FrameResult) -> list[dict[str, Any]]:
        ox, oy, oz = (float(v) for v in self.offset)
        ents = []
        for o in r.obstacles:
            fp = o.footprint_xy + (ox, oy)
            rgb = _COVERED_RGB if o.covered else _ZONE_RGB.get(o.zone or 1, _ZONE_RGB[1])
            a, thick = (1.0, 0.08) if o.in_braking_zone else (0.45, 0.03)
            label = f"#{o.obstacle_id} {o.distance_m:.1f} m " + ("covered" if o.covered else f"zone {o.zone}") + \
                (" CRITICAL" if o.in_braking_zone else "")
            c = fp.mean(axis=0)
            ents.append(_entity(r.t_s, f"obstacle/{o.obstacle_id}",
                                lines=[_line(2, _prism(fp, o.z_min_m + oz, o.z_max_m + oz), rgb, a, thick)],
                                texts=[_text(c[0], c[1], o.z_max_m + oz + 0.4, label, rgb, 0.4)],
                                metadata=[("distance_m", round(o.distance_m, 3)), ("coverage", round(o.coverage, 3)),
                                          ("zone", o.zone), ("in_braking_zone", o.in_braking_zone)]))
        for i, fp in enumerate(r.ml_footprints):
            loop = [(x + ox, y + oy, self.ground_z + 0.05) for x, y in fp]
            ents.append(_entity(r.t_s, f"ml/{i}", lines=[_line(1, loop, (0.2, 0.45, 1.0), 1.0, 0.05)]))
        for role, pair in (r.lanes or {}).items():
            lines = [_line(0, [(x + ox, y + oy, self.ground_z + 0.02) for x, y in b], (0.9, 0.9, 0.9), 0.8, 0.05) for b in pair]
            ents.append(_entity(r.t_s, f"lane/{role}", lines=lines))
        ents.append(self._braking_ring(r))
        ents.append(self._ego(r))
        return ents

    def _braking_ring(self, r: FrameResult) -> dict[str, Any]:
        """The distance (from the sensor) below which an unseen obstacle is critical at this speed."""
        cfg = self.runner.layer.config
        d_b = float(braking_distance(r.speed_mps, cfg.a_brake_mps2, self.runner.layer.latency_s))
        radius = (d_b + self.runner.overhang_m + cfg.adjust_offset_m) / cfg.adjust_scale
        ox, oy, _ = (float(v) for v in self.offset)
        ring = [(ox + radius * math.cos(a), oy + radius * math.sin(a), self.ground_z + 0.03)
                for a in np.linspace(0.0, 2.0 * math.pi, 90, endpoint=False)]
        return _entity(r.t_s, "braking_zone", lines=[_line(1, ring, (0.9, 0.1, 0.1), 0.6, 0.04)],
                       texts=[_text(ox + radius, oy, self.ground_z + 0.5, f"braking zone {radius:.1f} m at {r.speed_mps:.1f} m/s",
                                    (0.9, 0.1, 0.1), 0.5)])

    def _ego(self, r: FrameResult) -> dict[str, Any]:
        front = float(self.offset[0]) + self.runner.overhang_m
        width = self.header.vehicle.width_m
        length = 4.8
        cube = {"pose": _pose(front - length / 2, 0.0, self.ground_z + 0.75), "size": {"x": length, "y": width, "z": 1.5},
                "color": _color(_DECISION_RGB[r.decision], 0.5)}
        text = f"{r.decision.upper()}: {r.reason}" if r.decision != "none" else "none"
        return _entity(r.t_s, "ego", cubes=[cube], texts=[_text(front - length / 2, 0.0, self.ground_z + 2.5, text[:160],
                                                                _DECISION_RGB[r.decision], 0.45)],
                       metadata=[("decision", r.decision), ("reason", r.reason)])

    def close(self) -> None:
        """Finish the MCAP file and move it into place."""
        self._w.finish()
        self._fh.close()
        self.tmp.replace(self.path)

    def abort(self) -> None:
        """Drop the partial file (an error mid-replay)."""
        try:
            self._fh.close()
        finally:
            self.tmp.unlink(missing_ok=True)


__all__ = ["FRAME_ID", "FoxgloveWriter", "SCHEMAS", "TOPICS"]
