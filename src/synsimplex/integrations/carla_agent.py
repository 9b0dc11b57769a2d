"""A CARLA leaderboard-style agent that puts the Synergistic Simplex safety layer around any agent.

Paper §Application to Autonomous Vehicles (the CARLA instantiation: an end-to-end ML agent such as
TransFuser++ as the ML layer, the verifiable LiDAR safety layer of Perception Simplex beside it,
lane estimates through the M2S link); DESIGN.md "Safety layer" and "integrations/".

:class:`SafetyShieldAgent` follows the leaderboard's ``AutonomousAgent`` protocol (``setup``,
``sensors``, ``run_step``, ``set_global_plan``, ``destroy``, ``__call__``) and wraps an *inner*
agent of the same protocol. Each ``run_step``:

1. runs the inner agent → its ``VehicleControl`` is the ML action a_M (an exception or ``None``
   counts as an ML fault: the safety layer brakes);
2. converts the leaderboard LiDAR array (CARLA's left-handed sensor frame, y to the right) to the
   right-handed sensor frame with :func:`synsimplex.lidar.io.from_carla_buffer`;
3. joins partial sweeps (at 20 FPS a 10 Hz LiDAR delivers half a turn per tick) with
   :class:`SweepJoiner`, which moves the older halves by the ego's own motion (speedometer +
   IMU yaw rate) and refuses to emit a frame whose azimuth coverage has gaps (fail-safe: the
   safety layer brakes once its frame deadline passes without a frame);
4. feeds the frame, the dead-reckoned ego state and the inner agent's optional exposed outputs
   (M2S: detections, lanes, plan; S2M: a replanning hook) to :class:`~synsimplex.safety.layer.SafetyLayer`;
5. maps the safety response to a ``VehicleControl``: emergency brake → ``brake=1, throttle=0``;
   throttle release → ``throttle=0`` (the inner agent's brake and steer kept); none → a_M unchanged.

Frames. CARLA's vehicle and sensor frames are left-handed (x forward, y right, z up) and CARLA's
``steer`` is positive to the right. The safety layer works in the right-handed ego frame of
``docs/interfaces.md`` (x forward, y left, origin on the ground under the LiDAR) with ``steer``
positive to the left; this module converts both ways (:func:`carla_vehicle_to_ego_xy`).

Optional hooks an inner agent may define (duck-typed; each may be absent):

* ``safety_detections() -> Sequence[DetectedObject | (N, 2) polygon]`` — ML obstacle detections in
  the ego frame (used for the coverage test; without them every verified obstacle counts as unseen);
* ``safety_lanes() -> LaneEstimate | None`` — ML lane boundaries in the ego frame (M2S zones);
* ``safety_plan() -> Plan | None`` — the ML plan (target speed, path) for the S2M verifier;
* ``safety_recompute(guardrails: Guardrails) -> VehicleControl | Proposal | None`` — replan under
  the S2M guardrails (Algorithm 1's ``recompute``); absent → the fallback is the emergency brake.

The ``carla`` Python package is optional (extra ``carla``): with it, :func:`make_vehicle_control`
returns ``carla.VehicleControl``; without it, the look-alike :class:`VehicleControl` (same fields)
so the agent can be driven and tested without a CARLA installation.
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import math
import sys
from collections import deque
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from synsimplex.lidar.io import PointCloud, PointCloudError, from_carla_buffer
from synsimplex.lidar.sensors import LidarSpec, SpecError, get_sensor
from synsimplex.mission.types import (
    Control,
    DetectedObject,
    EgoState,
    Guardrails,
    LaneEstimate,
    Plan,
    Proposal,
    as_polyline,
)

try:  # the CARLA client library is an optional extra
    import carla as _carla  # type: ignore[import-not-found]
except ImportError:  # pragma: no cover - exercised when the extra is absent
    _carla = None

try:  # the leaderboard is optional too: when present, the agent is a real AutonomousAgent
    from leaderboard.autoagents.autonomous_agent import AutonomousAgent as _LeaderboardAgent  # type: ignore
except ImportError:  # pragma: no cover - the leaderboard is not a pip package
    _LeaderboardAgent = None

HAVE_CARLA = _carla is not None
"""Whether the ``carla`` client package is importable (extra ``carla``)."""

ARCHITECTURES = ("ps", "ss-m2s", "ss-s2m", "ss")


class CarlaAgentError(ValueError):
    """Invalid agent configuration or input; the message names the field and the value."""


def get_entry_point() -> str:
    """Leaderboard hook: the name of the agent class in this module."""
    return "SafetyShieldAgent"


# --- VehicleControl -------------------------------------------------------------------------------
@dataclass
class VehicleControl:
    """Stand-in for ``carla.VehicleControl`` when the ``carla`` package is absent (same fields).

    ``throttle`` and ``brake`` in [0, 1], ``steer`` in [-1, 1] with CARLA's sign (+ = right).
    Mutable like CARLA's (the leaderboard sets ``manual_gear_shift`` after ``run_step``).
    """

    throttle: float = 0.0
    steer: float = 0.0
    brake: float = 0.0
    hand_brake: bool = False
    reverse: bool = False
    manual_gear_shift: bool = False
    gear: int = 0


def make_vehicle_control(throttle: float = 0.0, steer: float = 0.0, brake: float = 0.0) -> Any:
    """A ``carla.VehicleControl`` (or the stand-in without ``carla``); CARLA's steer sign (+ = right)."""
    if _carla is not None:
        return _carla.VehicleControl(throttle=float(throttle), steer=float(steer), brake=float(brake))
    return VehicleControl(throttle=float(throttle), steer=float(steer), brake=float(brake))


def _clip(x: float, lo: float, hi: float) -> float:
    return float(min(max(x, lo), hi))


def control_from_carla(vc: Any) -> Control:
    """``VehicleControl`` (CARLA's steer sign) → :class:`Control` (steer + = left), clipped to range.

    Raises :class:`CarlaAgentError` when a field is missing or not a finite number.
    """
    vals = {}
    for name in ("throttle", "steer", "brake"):
        v = getattr(vc, name, None)
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(float(v)):
            raise CarlaAgentError(f"VehicleControl.{name} must be a finite number, got {v!r}")
        vals[name] = float(v)
    return Control(
        throttle=_clip(vals["throttle"], 0.0, 1.0),
        brake=_clip(vals["brake"], 0.0, 1.0),
        steer=_clip(-vals["steer"], -1.0, 1.0),
    )


def control_to_carla(control: Control, template: Any | None = None) -> Any:
    """:class:`Control` → ``VehicleControl`` (steer sign flipped to CARLA's + = right).

    ``template`` (the inner agent's control) lends its ``hand_brake``/``reverse``/gear fields.
    """
    vc = make_vehicle_control(control.throttle, -control.steer, control.brake)
    if template is not None:
        for name in ("hand_brake", "reverse", "manual_gear_shift", "gear"):
            if hasattr(template, name):
                setattr(vc, name, getattr(template, name))
    if control.brake >= 1.0:  # an emergency stop never rolls backwards
        vc.reverse = False
    return vc


def carla_vehicle_to_ego_xy(xy: np.ndarray, lidar_x_m: float = 0.0, lidar_y_m: float = 0.0) -> np.ndarray:
    """CARLA vehicle-frame points (left-handed, origin at the vehicle centre) → ego frame (m).

    The ego frame has its origin on the ground under the LiDAR, x forward, y left: x_e = x − lidar_x,
    y_e = −(y − lidar_y). Helps an inner agent expose its detections/lanes through the hooks.
    """
    a = np.asarray(xy, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 2:
        raise CarlaAgentError(f"points must have shape (N, 2), got {a.shape}")
    out = np.empty_like(a)
    out[:, 0] = a[:, 0] - lidar_x_m
    out[:, 1] = -(a[:, 1] - lidar_y_m)
    return out


def points_from_carla(locations: Sequence[Any]) -> np.ndarray:
    """``carla.Location`` / ``carla.Vector3D`` objects (or (x, y[, z]) sequences) → (N, 2) x, y array
    in CARLA's own (left-handed) frame; feed it to :func:`carla_vehicle_to_ego_xy`."""
    out = []
    for i, p in enumerate(locations):
        if hasattr(p, "x") and hasattr(p, "y"):
            out.append((float(p.x), float(p.y)))
        else:
            try:
                out.append((float(p[0]), float(p[1])))
            except (TypeError, ValueError, IndexError):
                raise CarlaAgentError(f"locations[{i}] must be a carla.Location or an (x, y) pair, got {p!r}") from None
    return np.asarray(out, dtype=np.float64).reshape(-1, 2)


# --- configuration --------------------------------------------------------------------------------
@dataclass(frozen=True)
class CarlaShieldConfig:
    """Configuration of :class:`SafetyShieldAgent` (YAML/JSON file given to ``setup``).

    Attributes:
        inner_agent: the wrapped agent: a Python file or module path, optionally ``:ClassName``
            (default class: the module's ``get_entry_point()``). Empty = none (pass one with
            :meth:`SafetyShieldAgent.around` instead).
        inner_config: ``path_to_conf_file`` handed to the inner agent's ``setup``.
        architecture: ``ps`` | ``ss-m2s`` | ``ss-s2m`` | ``ss`` (DESIGN.md "Safety layer").
        sensor: LiDAR preset or spec file for the detector and the detectability envelope.
        lidar_id: sensor id of the LiDAR in ``input_data``; reused if the inner agent declares it.
        lidar_x_m, lidar_y_m, lidar_z_m: mounting in CARLA's vehicle frame (m; leaderboard pose x,
            z = 2.5 as TransFuser++); z is the height above the ground (CARLA vehicle origins sit
            on the ground), used as the spec's mount height.
        channels, upper_fov_deg, lower_fov_deg, range_m, rotation_frequency_hz, points_per_second:
            the leaderboard LiDAR attributes (64, 10, −30, 85, 10 Hz, 600 000).
        carla_fps: simulator ticks per second (the leaderboard runs at 20).
        speed_id, imu_id: speedometer and IMU sensor ids (reused if the inner agent has them).
        vehicle_length_m, vehicle_width_m: the hero's footprint (Lincoln MKZ 2020 ≈ 4.9 × 2.1 m).
        a_brake_mps2: guaranteed braking deceleration of the hero, m/s² (safety layer's a).
        sector_deg: azimuth sector width for the sweep-completeness check, deg.
        safety: extra :class:`~synsimplex.safety.layer.SafetyConfig` fields (overrides).
    """

    inner_agent: str = ""
    inner_config: str = ""
    architecture: str = "ss-m2s"
    sensor: str = "carla-64"
    lidar_id: str = "synsimplex_lidar"
    lidar_x_m: float = 0.0
    lidar_y_m: float = 0.0
    lidar_z_m: float = 2.5
    channels: int = 64
    upper_fov_deg: float = 10.0
    lower_fov_deg: float = -30.0
    range_m: float = 85.0
    rotation_frequency_hz: float = 10.0
    points_per_second: int = 600000
    carla_fps: float = 20.0
    speed_id: str = "synsimplex_speed"
    imu_id: str = "synsimplex_imu"
    vehicle_length_m: float = 4.9
    vehicle_width_m: float = 2.1
    a_brake_mps2: float = 7.0
    sector_deg: float = 10.0
    safety: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.architecture not in ARCHITECTURES:
            raise CarlaAgentError(f"architecture must be one of {', '.join(ARCHITECTURES)}, got {self.architecture!r}")
        for name in ("lidar_id", "speed_id", "imu_id", "sensor"):
            v = getattr(self, name)
            if not isinstance(v, str) or not v:
                raise CarlaAgentError(f"{name} must be a non-empty string, got {v!r}")
        positive = ("range_m", "rotation_frequency_hz", "carla_fps", "vehicle_length_m", "vehicle_width_m",
                    "a_brake_mps2", "sector_deg", "lidar_z_m")
        for name in positive + ("lidar_x_m", "lidar_y_m", "upper_fov_deg", "lower_fov_deg"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
                raise CarlaAgentError(f"{name} must be a finite number, got {v!r}")
            if name in positive and v <= 0:
                raise CarlaAgentError(f"{name} must be > 0, got {v!r}")
        for name in ("channels", "points_per_second"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 2:
                raise CarlaAgentError(f"{name} must be an integer >= 2, got {v!r}")
        if self.lower_fov_deg >= self.upper_fov_deg:
            raise CarlaAgentError(
                f"lower_fov_deg ({self.lower_fov_deg!r}) must be below upper_fov_deg ({self.upper_fov_deg!r})"
            )
        if not 0 < self.sector_deg <= 90:
            raise CarlaAgentError(f"sector_deg must be in (0, 90], got {self.sector_deg!r}")
        ratio = self.carla_fps / self.rotation_frequency_hz
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise CarlaAgentError(
                f"carla_fps ({self.carla_fps!r}) must be a whole multiple of rotation_frequency_hz "
                f"({self.rotation_frequency_hz!r}) so that consecutive partial sweeps tile one turn"
            )
        if not isinstance(self.safety, Mapping):
            raise CarlaAgentError(f"safety must be a mapping of SafetyConfig fields, got {self.safety!r}")
        object.__setattr__(self, "safety", dict(self.safety))

    @property
    def parts_per_sweep(self) -> int:
        """Ticks per LiDAR turn = partial sweeps joined into one frame (2 at 20 FPS, 10 Hz)."""
        return int(round(self.carla_fps / self.rotation_frequency_hz))

    @property
    def front_overhang_m(self) -> float:
        """LiDAR (ego-frame origin) to the front bumper, m."""
        return self.vehicle_length_m / 2.0 - self.lidar_x_m

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, source: str = "config") -> "CarlaShieldConfig":
        """Build from a mapping; unknown keys are an error naming them."""
        if data is None:
            data = {}
        if not isinstance(data, Mapping):
            raise CarlaAgentError(f"{source}: the agent configuration must be a mapping, got {type(data).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise CarlaAgentError(f"{source}: unknown field(s) {unknown}; known: {sorted(known)}")
        try:
            return cls(**dict(data))
        except CarlaAgentError as exc:
            raise CarlaAgentError(f"{source}: {exc}") from None

    @classmethod
    def from_file(cls, path: str | Path) -> "CarlaShieldConfig":
        """Load from a YAML or JSON file (same field names)."""
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except OSError as exc:
            raise CarlaAgentError(f"cannot read agent configuration {str(p)!r}: {exc.strerror}") from None
        try:
            if p.suffix.lower() == ".json":
                data = json.loads(text)
            else:
                import yaml

                data = yaml.safe_load(text)
        except Exception as exc:  # malformed file: name it and the parser's message
            raise CarlaAgentError(f"{p}: malformed {p.suffix.lstrip('.').upper() or 'YAML'}: {exc}") from None
        return cls.from_mapping(data or {}, source=str(p))

    def lidar_spec(self) -> LidarSpec:
        """The detector's :class:`LidarSpec`: the preset, mounted at ``lidar_z_m`` and capped at ``range_m``."""
        try:
            spec = get_sensor(self.sensor, mount_height_m=self.lidar_z_m)
        except SpecError as exc:
            raise CarlaAgentError(f"sensor: {exc}") from None
        if spec.max_range_m > self.range_m:
            spec = spec.with_(max_range_m=float(self.range_m))
        if spec.rotation_hz != self.rotation_frequency_hz:
            spec = spec.with_(rotation_hz=float(self.rotation_frequency_hz))
        return spec

    def lidar_transform(self) -> Any:
        """The LiDAR mounting as a ``carla.Transform`` (for spawning it outside the leaderboard:
        ``world.spawn_actor(bp, cfg.lidar_transform(), attach_to=hero)``). Needs ``carla``."""
        if _carla is None:
            raise CarlaAgentError("lidar_transform needs the carla package (pip install 'synergistic-simplex[carla]')")
        return _carla.Transform(
            _carla.Location(x=float(self.lidar_x_m), y=float(self.lidar_y_m), z=float(self.lidar_z_m)),
            _carla.Rotation(pitch=0.0, yaw=0.0, roll=0.0),
        )

    def lidar_sensor(self) -> dict[str, Any]:
        """The leaderboard sensor dict of the safety LiDAR (``sensor.lidar.ray_cast``)."""
        return {
            "type": "sensor.lidar.ray_cast",
            "x": float(self.lidar_x_m),
            "y": float(self.lidar_y_m),
            "z": float(self.lidar_z_m),
            "roll": 0.0,
            "pitch": 0.0,
            "yaw": 0.0,
            "channels": int(self.channels),
            "upper_fov": float(self.upper_fov_deg),
            "lower_fov": float(self.lower_fov_deg),
            "range": float(self.range_m),
            "rotation_frequency": float(self.rotation_frequency_hz),
            "points_per_second": int(self.points_per_second),
            "id": self.lidar_id,
        }


# --- sweep joining -------------------------------------------------------------------------------
def transform_points_2d(xyz: np.ndarray, dx_m: float, dy_m: float, dyaw_rad: float) -> np.ndarray:
    """Express static points of an old sensor frame in a new one.

    The sensor moved by (dx, dy) and turned by dyaw (rad, + = left) between the frames, both
    given in the *old* frame; a static point p_old maps to R(−dyaw)·(p_old − t). z is unchanged
    (flat ground, no pitch/roll).
    """
    out = np.array(xyz, dtype=np.float64, copy=True)
    c, s = math.cos(dyaw_rad), math.sin(dyaw_rad)
    px = out[:, 0] - dx_m
    py = out[:, 1] - dy_m
    out[:, 0] = c * px + s * py
    out[:, 1] = -s * px + c * py
    return out.astype(np.float32)


def azimuth_coverage(xyz: np.ndarray, sector_deg: float = 10.0) -> np.ndarray:
    """Bool per azimuth sector of width ``sector_deg``: does the cloud have a return there?

    Sector k covers [k, k+1)·sector_deg of az = atan2(y, x) mod 360° (the range image's convention).
    Non-finite points are ignored.
    """
    n_sectors = int(math.ceil(360.0 / sector_deg - 1e-9))
    a = np.asarray(xyz, dtype=np.float64)
    finite = np.isfinite(a).all(axis=1)
    az = np.degrees(np.arctan2(a[finite, 1], a[finite, 0])) % 360.0
    idx = np.minimum((az / sector_deg).astype(np.int64), n_sectors - 1)
    covered = np.zeros(n_sectors, dtype=bool)
    covered[idx] = True
    return covered


@dataclass(frozen=True)
class JoinResult:
    """Outcome of :meth:`SweepJoiner.push`.

    Attributes:
        cloud: the joined full frame in the newest part's sensor frame, or ``None`` when no
            complete frame could be formed (``reason`` says why).
        coverage: fraction of azimuth sectors with returns in the joined parts (0..1).
        n_parts: number of parts joined.
        reason: ``"complete"``, ``"waiting"`` (not enough consecutive parts yet) or ``"gaps"``
            (the parts leave azimuth sectors without returns: wrong FPS/rotation, dropped ticks).
    """

    cloud: PointCloud | None
    coverage: float
    n_parts: int
    reason: str


class SweepJoiner:
    """Joins consecutive partial CARLA LiDAR sweeps into full 360° frames (sliding window).

    CARLA's ray-cast LiDAR emits, each simulator tick, the points of the azimuth range it swept
    during the tick: 360°·rotation_hz / fps (180° at the leaderboard's 20 FPS and 10 Hz). The
    joiner keeps the last ``parts_per_sweep`` parts, re-expresses the older ones in the newest
    part's sensor frame using the ego's motion between ticks (static world, paper Assumption
    "Static Obstacles"), and emits the union when (a) the parts come from consecutive ticks and
    (b) every azimuth sector holds a return. Otherwise it emits nothing (``cloud=None``) — never
    a frame with a blind sector, which the safety layer would read as "no obstacle there".
    """

    def __init__(self, parts_per_sweep: int, *, sector_deg: float = 10.0) -> None:
        if isinstance(parts_per_sweep, bool) or not isinstance(parts_per_sweep, int) or parts_per_sweep < 1:
            raise CarlaAgentError(f"parts_per_sweep must be an integer >= 1, got {parts_per_sweep!r}")
        if not (isinstance(sector_deg, (int, float)) and 0 < sector_deg <= 90):
            raise CarlaAgentError(f"sector_deg must be in (0, 90], got {sector_deg!r}")
        self.parts_per_sweep = parts_per_sweep
        self.sector_deg = float(sector_deg)
        self._parts: deque[tuple[int, PointCloud]] = deque(maxlen=parts_per_sweep)

    def reset(self) -> None:
        """Forget all stored parts."""
        self._parts.clear()

    def push(
        self,
        frame: int,
        part: PointCloud,
        motion: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> JoinResult:
        """Add the partial sweep of tick ``frame``; ``motion`` = (dx m, dy m, dyaw rad) of the
        sensor since the previous tick, in the previous tick's sensor frame (right-handed)."""
        if isinstance(frame, bool) or not isinstance(frame, (int, np.integer)):
            raise CarlaAgentError(f"frame must be an integer tick number, got {frame!r}")
        if len(motion) != 3 or not all(math.isfinite(float(m)) for m in motion):
            raise CarlaAgentError(f"motion must be three finite numbers (dx_m, dy_m, dyaw_rad), got {motion!r}")
        frame = int(frame)
        if self._parts and frame != self._parts[-1][0] + 1:
            # a skipped or repeated tick: the stored parts no longer tile one turn with this one
            self._parts.clear()
        if self._parts and any(float(m) != 0.0 for m in motion):
            dx, dy, dyaw = (float(m) for m in motion)
            moved = deque(maxlen=self.parts_per_sweep)
            for f, cloud in self._parts:
                moved.append((f, replace(cloud, xyz=transform_points_2d(cloud.xyz, dx, dy, dyaw))))
            self._parts = moved
        self._parts.append((frame, part))
        clouds = [c for _, c in self._parts]
        xyz = np.concatenate([c.xyz for c in clouds], axis=0)
        covered = azimuth_coverage(xyz, self.sector_deg)
        coverage = float(covered.mean())
        n = len(clouds)
        if n < self.parts_per_sweep:
            return JoinResult(None, coverage, n, "waiting")
        if not covered.all():
            return JoinResult(None, coverage, n, "gaps")
        intensity = None
        if all(c.intensity is not None for c in clouds):
            intensity = np.concatenate([c.intensity for c in clouds])
        ring = None
        if all(c.ring is not None for c in clouds) and len({c.ring_order for c in clouds}) == 1:
            ring = np.concatenate([c.ring for c in clouds])
        joined = PointCloud(
            xyz=xyz,
            intensity=intensity,
            ring=ring,
            ring_order=clouds[-1].ring_order,
            source=f"carla sweep frames {self._parts[0][0]}..{self._parts[-1][0]}",
        )
        return JoinResult(joined, coverage, n, "complete")


# --- the agent ------------------------------------------------------------------------------------
def _load_agent_class(spec: str, *, base_dir: Path | None = None) -> type:
    """``path/to/agent.py[:Class]`` or ``package.module[:Class]`` → the class (default: the
    module's ``get_entry_point()``, the leaderboard convention)."""
    target, _, cls_name = spec.partition(":")
    if target.endswith(".py"):
        path = Path(target)
        if not path.is_absolute() and base_dir is not None and not path.exists():
            path = base_dir / path
        if not path.exists():
            raise CarlaAgentError(f"inner_agent: file {str(path)!r} not found")
        mod_name = f"synsimplex_inner_{path.stem}"
        mod_spec = importlib.util.spec_from_file_location(mod_name, path)
        if mod_spec is None or mod_spec.loader is None:
            raise CarlaAgentError(f"inner_agent: cannot load {str(path)!r} as a Python module")
        module = importlib.util.module_from_spec(mod_spec)
        sys.modules[mod_name] = module
        mod_spec.loader.exec_module(module)
    else:
        try:
            module = importlib.import_module(target)
        except ImportError as exc:
            raise CarlaAgentError(f"inner_agent: cannot import module {target!r}: {exc}") from None
    if not cls_name:
        entry = getattr(module, "get_entry_point", None)
        if not callable(entry):
            raise CarlaAgentError(f"inner_agent: {target!r} has no get_entry_point(); name the class as {target}:ClassName")
        cls_name = str(entry())
    cls = getattr(module, cls_name, None)
    if not isinstance(cls, type):
        raise CarlaAgentError(f"inner_agent: {target!r} has no class {cls_name!r}")
    return cls


_AgentBase: type = _LeaderboardAgent if _LeaderboardAgent is not None else object


@dataclass(frozen=True)
class ShieldRecord:
    """What :class:`SafetyShieldAgent` did at one ``run_step`` (``agent.last_record``, ``agent.records``).

    Attributes:
        timestamp_s: the leaderboard timestamp, s.
        frame: the LiDAR tick number (−1 when no LiDAR data was in ``input_data``).
        level, branch, interventions, reason, fault: the safety layer's decision (SafetyStep).
        joined: the sweep joiner's verdict (``complete`` / ``waiting`` / ``gaps`` / ``error: …``).
        coverage: azimuth coverage of the joined parts (0..1).
        n_points: points in the frame handed to the safety layer (0 = none this tick).
        inner_control: the inner agent's (throttle, steer, brake) in CARLA's sign convention.
        control: the applied (throttle, steer, brake).
        modified: the applied control differs from the inner agent's.
        speed_mps: the hero's speed used, m/s.
        obstacles: (distance m, zone, critical) of every verified obstacle.
    """

    timestamp_s: float
    frame: int
    level: str
    branch: str
    interventions: tuple[str, ...]
    reason: str
    fault: str | None
    joined: str
    coverage: float
    n_points: int
    inner_control: tuple[float, float, float] | None
    control: tuple[float, float, float]
    modified: bool
    speed_mps: float
    obstacles: tuple[tuple[float, int, bool], ...]


class SafetyShieldAgent(_AgentBase):  # type: ignore[misc, valid-type]
    """Leaderboard agent: the Synergistic Simplex safety layer around an inner agent.

    With the leaderboard installed this is an ``AutonomousAgent`` (the leaderboard's ``__call__``
    gathers the sensor data and calls :meth:`run_step`); without it a minimal stand-in base keeps
    the same methods, so the agent can be driven from tests or another harness.

    Construct it as the leaderboard does (``SafetyShieldAgent(host, port, debug)`` then
    ``setup(path_to_conf_file)``, the file naming the inner agent), or programmatically with
    :meth:`around` (an inner agent object and a :class:`CarlaShieldConfig`).
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self._init_args = args
        self._init_kwargs = kwargs
        self.config: CarlaShieldConfig | None = None
        self.inner: Any = None
        self.safety: Any = None
        self.records: list[ShieldRecord] = []
        self.last_record: ShieldRecord | None = None
        self.last_step: Any = None
        self._setup_done = False
        if _LeaderboardAgent is not None:
            super().__init__(*args, **kwargs)
        else:
            self._global_plan = None
            self._global_plan_world_coord = None

    # -- construction ----------------------------------------------------------------------------
    @classmethod
    def around(cls, inner: Any, config: CarlaShieldConfig | Mapping[str, Any] | None = None) -> "SafetyShieldAgent":
        """Wrap an already set-up inner agent object (anything with ``run_step`` and ``sensors``)."""
        agent = cls.__new__(cls)
        if _LeaderboardAgent is None:
            SafetyShieldAgent.__init__(agent)
        else:
            _init_without_leaderboard_args(agent)
        cfg = config if isinstance(config, CarlaShieldConfig) else CarlaShieldConfig.from_mapping(config or {})
        agent._configure(cfg, inner)
        return agent

    def setup(self, path_to_conf_file: str | None) -> None:
        """Leaderboard hook: read the configuration (YAML/JSON, :class:`CarlaShieldConfig` fields)
        and set up the inner agent it names with its own ``inner_config``."""
        try:
            from leaderboard.autoagents.autonomous_agent import Track  # type: ignore

            self.track = Track.SENSORS
        except ImportError:
            self.track = "SENSORS"
        cfg = CarlaShieldConfig.from_file(path_to_conf_file) if path_to_conf_file else CarlaShieldConfig()
        if not cfg.inner_agent:
            raise CarlaAgentError(
                f"{path_to_conf_file or 'config'}: inner_agent is empty: name the wrapped agent "
                "(path/to/agent.py[:Class] or package.module[:Class]), or use SafetyShieldAgent.around(inner)"
            )
        base_dir = Path(path_to_conf_file).resolve().parent if path_to_conf_file else None
        inner_cls = _load_agent_class(cfg.inner_agent, base_dir=base_dir)
        inner = inner_cls(*self._init_args, **self._init_kwargs)
        if hasattr(inner, "setup"):
            inner_conf = cfg.inner_config
            if inner_conf and base_dir is not None and not Path(inner_conf).is_absolute() and not Path(inner_conf).exists():
                inner_conf = str(base_dir / inner_conf)
            inner.setup(inner_conf)
        self._configure(cfg, inner)

    def _configure(self, cfg: CarlaShieldConfig, inner: Any) -> None:
        from synsimplex.safety.layer import SafetyConfig, SafetyConfigError, SafetyLayer

        if not callable(getattr(inner, "run_step", None)):
            raise CarlaAgentError(f"inner agent {type(inner).__name__} has no run_step(input_data, timestamp)")
        self.config = cfg
        self.inner = inner
        self.spec = cfg.lidar_spec()
        overrides = dict(cfg.safety)
        for reserved in ("a_brake_mps2", "use_lanes", "use_s2m"):
            if reserved in overrides:
                raise CarlaAgentError(f"safety: set {reserved!r} through a_brake_mps2 / architecture, not the overrides")
        # the frame handed over each tick is the last full turn: its oldest part is one period old
        overrides.setdefault("lidar_period_s", 1.0 / cfg.rotation_frequency_hz)
        try:
            self.safety_config = SafetyConfig.for_architecture(cfg.architecture, a_brake_mps2=cfg.a_brake_mps2, **overrides)
        except SafetyConfigError as exc:
            raise CarlaAgentError(f"safety: {exc}") from None
        self.safety = SafetyLayer(self.spec, self.safety_config)
        self.joiner = SweepJoiner(cfg.parts_per_sweep, sector_deg=cfg.sector_deg)
        self.records = []
        self.last_record = None
        self.last_step = None
        self._pose = (0.0, 0.0, 0.0)  # dead-reckoned odometry pose of the ego-frame origin (m, m, rad)
        self._last_t: float | None = None
        self._last_compass: float | None = None
        self._last_frame: int | None = None
        self._setup_done = True

    # -- leaderboard protocol ----------------------------------------------------------------------
    def sensors(self) -> list[dict[str, Any]]:
        """The inner agent's sensors plus the safety LiDAR, a speedometer and an IMU (each reused
        when the inner agent already declares one with the configured id)."""
        self._require_setup()
        cfg = self.config
        inner_sensors = list(self.inner.sensors()) if callable(getattr(self.inner, "sensors", None)) else []
        ids = {s.get("id") for s in inner_sensors}
        out = list(inner_sensors)
        for s in inner_sensors:
            if s.get("id") == cfg.lidar_id and s.get("type") != "sensor.lidar.ray_cast":
                raise CarlaAgentError(f"lidar_id {cfg.lidar_id!r} names an inner sensor of type {s.get('type')!r}")
        if cfg.lidar_id not in ids:
            out.append(cfg.lidar_sensor())
        if cfg.speed_id not in ids:
            out.append({"type": "sensor.speedometer", "reading_frequency": float(cfg.carla_fps), "id": cfg.speed_id})
        if cfg.imu_id not in ids:
            out.append({"type": "sensor.other.imu", "x": 0.0, "y": 0.0, "z": 0.0, "roll": 0.0, "pitch": 0.0,
                        "yaw": 0.0, "sensor_tick": 1.0 / float(cfg.carla_fps), "id": cfg.imu_id})
        return out

    def set_global_plan(self, global_plan_gps: Any, global_plan_world_coord: Any) -> None:
        """Forwarded to the inner agent (and kept, as the leaderboard base does)."""
        if _LeaderboardAgent is not None:
            super().set_global_plan(global_plan_gps, global_plan_world_coord)
        else:
            self._global_plan, self._global_plan_world_coord = global_plan_gps, global_plan_world_coord
        if self.inner is not None and callable(getattr(self.inner, "set_global_plan", None)):
            self.inner.set_global_plan(global_plan_gps, global_plan_world_coord)

    def destroy(self) -> None:
        """Forwarded to the inner agent."""
        if self.inner is not None and callable(getattr(self.inner, "destroy", None)):
            self.inner.destroy()

    if _LeaderboardAgent is None:

        def __call__(self, input_data: Mapping[str, Any] | None = None, timestamp: float = 0.0) -> Any:
            """Stand-in for the leaderboard's ``__call__`` (which reads its sensor interface)."""
            return self.run_step(input_data or {}, timestamp)

    def _require_setup(self) -> None:
        if not self._setup_done:
            raise CarlaAgentError("SafetyShieldAgent is not set up: call setup(path_to_conf_file) or use SafetyShieldAgent.around(inner)")

    # -- one tick --------------------------------------------------------------------------------------
    def run_step(self, input_data: Mapping[str, Any], timestamp: float) -> Any:
        """One leaderboard tick: inner agent → LiDAR frame → safety layer → ``VehicleControl``."""
        self._require_setup()
        cfg = self.config
        t = float(timestamp)
        if not math.isfinite(t):
            raise CarlaAgentError(f"timestamp must be a finite number of seconds, got {timestamp!r}")
        if not isinstance(input_data, Mapping):
            raise CarlaAgentError(f"input_data must be a mapping of sensor id -> (frame, data), got {type(input_data).__name__}")

        # 1. the ML action (an exception or a non-control counts as an ML fault)
        inner_vc, proposal_control, inner_error = None, None, None
        try:
            inner_vc = self.inner.run_step(input_data, timestamp)
            proposal_control = control_from_carla(inner_vc)
        except Exception as exc:  # the ML layer failing is a fault the safety layer must absorb
            inner_error = f"{type(exc).__name__}: {exc}"

        # 2. ego motion since the last tick (speedometer + IMU compass) and odometry
        speed, motion = self._ego_motion(input_data, t)
        dx, dy, dyaw = motion
        x, y, h = self._pose
        c, s = math.cos(h), math.sin(h)
        self._pose = (x + c * dx - s * dy, y + s * dx + c * dy, h + dyaw)
        self._last_t = t

        # 3. LiDAR: CARLA frame → right-handed → joined full turn
        cloud, joined, coverage, frame = self._lidar(input_data, motion)

        # 4. the safety layer
        ego = EgoState(
            x_m=self._pose[0], y_m=self._pose[1], heading_rad=self._pose[2],
            speed_mps=max(0.0, speed if speed is not None else 0.0),
            length_m=cfg.vehicle_length_m, width_m=cfg.vehicle_width_m, front_overhang_m=cfg.front_overhang_m,
        )
        proposal = None
        if proposal_control is not None and speed is not None:
            proposal = self._proposal(proposal_control, ego)
        recompute = self._recompute_hook(ego) if self.safety_config.use_s2m else None
        step = self.safety.step(t, cloud, ego, proposal, recompute)
        self.last_step = step
        reason = step.reason
        if inner_error is not None:
            reason = f"inner agent failed ({inner_error}); {reason}"
        elif speed is None:
            reason = f"no valid speed in input_data[{cfg.speed_id!r}]; {reason}"

        # 5. the response as a VehicleControl
        if step.proposal_used is not None and step.proposal_used is not proposal and step.proposal_used.meta.get("vehicle_control") is not None:
            template = step.proposal_used.meta["vehicle_control"]
        else:
            template = inner_vc
        if step.level == "none" and not step.interventions and step.proposal_used is proposal and inner_vc is not None:
            out = inner_vc  # untouched: the inner agent's own object, every field as it set them
        else:
            out = control_to_carla(step.control, template if _has_control_fields(template) else None)
        inner_tuple = None
        if inner_vc is not None and _has_control_fields(inner_vc):
            inner_tuple = (float(inner_vc.throttle), float(inner_vc.steer), float(inner_vc.brake))
        out_tuple = (float(out.throttle), float(out.steer), float(out.brake))
        record = ShieldRecord(
            timestamp_s=t,
            frame=frame,
            level=step.level,
            branch=step.branch,
            interventions=tuple(step.interventions),
            reason=reason,
            fault=step.fault if inner_error is None else (step.fault or "inner agent"),
            joined=joined,
            coverage=coverage,
            n_points=len(cloud) if cloud is not None else 0,
            inner_control=inner_tuple,
            control=out_tuple,
            modified=inner_tuple is None or any(abs(a - b) > 1e-9 for a, b in zip(inner_tuple, out_tuple)),
            speed_mps=ego.speed_mps,
            obstacles=tuple((float(o.distance_m), int(o.zone), bool(o.critical)) for o in step.verified_obstacles),
        )
        self.last_record = record
        self.records.append(record)
        return out

    # -- pieces of a tick ------------------------------------------------------------------------------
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


def _init_without_leaderboard_args(agent: "SafetyShieldAgent") -> None:
    """Initialise an :meth:`SafetyShieldAgent.around` agent when the leaderboard base needs
    (host, port, debug): those only matter to the leaderboard's own construction path."""
    agent._init_args, agent._init_kwargs = (), {}
    agent.config = None
    agent.inner = None
    agent.safety = None
    agent.records = []
    agent.last_record = None
    agent.last_step = None
    agent._setup_done = False
    try:
        _LeaderboardAgent.__init__(agent, "localhost", 2000, False)  # type: ignore[union-attr]
    except TypeError:  # leaderboard 1.0: __init__(path_to_conf_file) calls setup itself
        agent._global_plan = None
        agent._global_plan_world_coord = None


def _has_control_fields(vc: Any) -> bool:
    return vc is not None and all(hasattr(vc, n) for n in ("throttle", "steer", "brake"))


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


__all__ = [
    "ARCHITECTURES",
    "CarlaAgentError",
    "CarlaShieldConfig",
    "HAVE_CARLA",
    "JoinResult",
    "SafetyShieldAgent",
    "ShieldRecord",
    "SweepJoiner",
    "VehicleControl",
    "azimuth_coverage",
    "carla_vehicle_to_ego_xy",
    "control_from_carla",
    "control_to_carla",
    "get_entry_point",
    "make_vehicle_control",
    "points_from_carla",
    "transform_points_2d",
]
