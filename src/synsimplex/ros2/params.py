"""The node's parameters and topics, read from a ROS 2 parameter file (docs/ros2.md
"Parameters"): ``<node name>: ros__parameters: {...}`` (``/**`` for any node), nested keys joined
with dots (``topics.points``). Every parameter has a default and a help line (:data:`PARAMETERS`,
printed by ``synsimplex node --help``); an unknown key or a bad value raises
:class:`ParamsError` naming the key (the CLI exits 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from synsimplex.errors import Error

NODE_NAME = "synsimplex_node"


class ParamsError(Error, ValueError):
    """An invalid node parameter file; the message names the key and the value."""


@dataclass(frozen=True)
class Param:
    """One parameter: dotted key, default, kind (``topic``, ``s`` (> 0 seconds, or None = derived),
    ``list``, ``bool``, ``str``, ``m/s2``, ``rad``) and help."""

    key: str
    default: Any
    kind: str
    help: str


#: the node's inputs: (name, default topic, ROS 2 type, required by default)
INPUTS = (
    ("points", "/sensing/lidar/concatenated/pointcloud", "sensor_msgs/msg/PointCloud2"),
    ("odom", "/localization/kinematic_state", "nav_msgs/msg/Odometry"),
    ("objects", "/perception/object_recognition/objects", "autoware_perception_msgs/msg/PredictedObjects"),
    ("detected_objects", "/perception/object_recognition/detection/objects", "autoware_perception_msgs/msg/DetectedObjects"),
    ("control_in", "/control/trajectory_follower/control_cmd", "autoware_control_msgs/msg/Control"),
    ("trajectory", "/planning/scenario_planning/trajectory", "autoware_planning_msgs/msg/Trajectory"),
    ("ml", "/synsimplex/ml", "std_msgs/msg/String"),
)
OUTPUTS = (
    ("control_out", "/synsimplex/control_cmd", "autoware_control_msgs/msg/Control"),
    ("diagnostics", "/diagnostics", "diagnostic_msgs/msg/DiagnosticArray"),
    ("decision", "/synsimplex/decision", "std_msgs/msg/String"),
    ("markers", "/synsimplex/markers", "visualization_msgs/msg/MarkerArray"),
)
REQUIRED_DEFAULT = ["points", "odom", "control_in", "objects"]

PARAMETERS: tuple[Param, ...] = (
    *(Param(f"topics.{n}", t, "topic", f"{ty} input topic") for n, t, ty in INPUTS),
    *(Param(f"topics.{n}", t, "topic", f"{ty} output topic") for n, t, ty in OUTPUTS),
    Param("inputs.required", REQUIRED_DEFAULT, "list",
          "inputs whose silence (timeout) or backwards stamps fail safe (brake); the others only WARN"),
    Param("timeout.points_s", None, "s", "LiDAR silence before the fail-safe, s (default: the layer's frame deadline)"),
    Param("timeout.odom_s", 0.5, "s", "odometry silence before the fail-safe, s"),
    Param("timeout.objects_s", 0.5, "s", "ML objects silence before the fail-safe, s"),
    Param("timeout.detected_objects_s", 0.5, "s", "detected-objects silence (once seen), s"),
    Param("timeout.control_in_s", 0.5, "s", "ML control silence before the fail-safe, s"),
    Param("timeout.trajectory_s", 1.0, "s", "planned-path silence (once seen), s; then a straight path"),
    Param("timeout.ml_s", 1.0, "s", "ML JSON silence (once seen), s; then no lanes"),
    Param("layer.detection_deadline_s", None, "s",
          "the detector deadline the layer's latency chain tau budgets, s (default SafetyConfig's): raise it to "
          "the measured stamp-to-command p99 of the vehicle's computer (a longer braking zone, a lower speed cap)"),
    Param("max_age.points_s", None, "s",
          "a LiDAR frame older than this (now - header.stamp) when it arrives or when its command is ready "
          "fails safe, s (default: tau's frame age + detection deadline; above that: WARN, the latency chain "
          "does not hold)"),
    Param("sync.wait_s", 0.1, "s", "how long a frame waits for its side-channel messages (by stamp), s"),
    Param("qos.points_reliable", False, "bool",
          "reliable LiDAR reader (default best effort: matches Autoware's sensor-data publishers and reliable ones)"),
    Param("control_period_s", 0.05, "s", "watchdog / fail-safe command period, s (the layer's control tick)"),
    Param("frames.ego", "base_link", "str", "frame_id of ego-frame ML messages; others are moved with the odometry pose"),
    Param("vehicle.max_accel_mps2", 3.0, "m/s2", "acceleration read as full throttle (Control <-> throttle), m/s^2"),
    Param("vehicle.max_steer_rad", 0.6, "rad", "steering tire angle read as full steer, rad"),
    Param("record", "", "str", "record the node's inputs and outputs to this MCAP file (ROS 2 profile); '' = off"),
)
_BY_KEY = {p.key: p for p in PARAMETERS}


@dataclass(frozen=True)
class NodeParams:
    """The resolved parameters: ``values`` by dotted key (see :data:`PARAMETERS`)."""

    values: Mapping[str, Any] = field(default_factory=lambda: {p.key: p.default for p in PARAMETERS})

    def __getitem__(self, key: str) -> Any:
        return self.values[key]

    def topic(self, name: str) -> str:
        return self.values[f"topics.{name}"]

    def required(self, name: str) -> bool:
        return name in self.values["inputs.required"]


def _flatten(doc: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in doc.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _check(p: Param, value: Any, where: str) -> Any:
    bad = ParamsError(f"{where}: {p.key} must be {_KIND_TEXT[p.kind]}, got {value!r}")
    if p.kind == "topic":
        if not isinstance(value, str) or not value.startswith("/") or " " in value or len(value) < 2:
            raise bad
        return value
    if p.kind == "str":
        if not isinstance(value, str):
            raise bad
        return value
    if p.kind == "bool":
        if not isinstance(value, bool):
            raise bad
        return value
    if p.kind == "list":
        names = [n for n, _t, _ty in INPUTS]
        if not isinstance(value, list) or any(v not in names for v in value):
            raise ParamsError(f"{where}: {p.key} must be a list of input names from {names}, got {value!r}")
        return list(value)
    if p.kind == "s" and value is None and p.default is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise bad
    return float(value)


_KIND_TEXT = {"bool": "true or false", "topic": "an absolute topic name ('/a/b')", "str": "a string", "list": "a list",
              "s": "a time > 0 s", "m/s2": "an acceleration > 0 m/s^2", "rad": "an angle > 0 rad"}


def load_params(path: str | Path | None, overrides: Mapping[str, Any] | None = None) -> NodeParams:
    """Defaults, then the file's ``<node>: ros__parameters`` (``NODE_NAME`` or ``/**``), then
    ``overrides`` (dotted keys, from the command line)."""
    values = {p.key: p.default for p in PARAMETERS}
    if path is not None:
        values.update(_read_file(Path(path)))
    for key, value in (overrides or {}).items():
        if key not in _BY_KEY:
            raise ParamsError(f"unknown parameter {key!r}")
        values[key] = _check(_BY_KEY[key], value, "--remap")
    return NodeParams(values)


def _read_file(path: Path) -> dict[str, Any]:
    import yaml

    where = str(path)
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ParamsError(f"cannot read --params {where!r}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise ParamsError(f"{where}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(doc, Mapping) or not doc:
        raise ParamsError(f"{where}: a ROS 2 parameter file is a mapping '{NODE_NAME}: ros__parameters: ...'")
    out: dict[str, Any] = {}
    for node, body in doc.items():
        if node not in (NODE_NAME, f"/{NODE_NAME}", "/**"):
            raise ParamsError(f"{where}: node key {node!r} is not {NODE_NAME!r} (or '/**')")
        if not isinstance(body, Mapping) or set(body) != {"ros__parameters"} or not isinstance(body["ros__parameters"], Mapping):
            raise ParamsError(f"{where}: {node}: expected exactly one key 'ros__parameters' holding a mapping")
        for key, value in _flatten(body["ros__parameters"]).items():
            if key not in _BY_KEY:
                raise ParamsError(f"{where}: unknown parameter {key!r}; known: see `synsimplex node --help`")
            out[key] = _check(_BY_KEY[key], value, where)
    return out


def params_help() -> str:
    """One line per parameter: key, default, help (for ``--help``)."""
    width = max(len(p.key) for p in PARAMETERS)
    return "\n".join(f"  {p.key:<{width}}  {'derived' if p.default is None else p.default!s:<10}  {p.help}"
                     for p in PARAMETERS)


__all__ = ["INPUTS", "NODE_NAME", "NodeParams", "OUTPUTS", "PARAMETERS", "Param", "ParamsError", "load_params", "params_help"]
