"""Configuration of the CARLA safety-shield agent (the YAML/JSON file given to ``setup``;
docs/integrations.md "CARLA agent"; architectures from :mod:`synsimplex.architectures`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from synsimplex.architectures import SAFETY_ARCHITECTURES
from synsimplex.errors import Error
from synsimplex.integrations.carla_shield.carla_lib import _carla
from synsimplex.lidar.sensors import LidarSpec, SpecError, get_sensor
from synsimplex.safety.envelope import PS_BRAKE_DECEL_MPS2
from synsimplex.validation import check_integer, check_real, dataclass_kwargs, read_mapping_file

#: the architectures the agent accepts (every monitored one of the registry).
ARCHITECTURES = SAFETY_ARCHITECTURES


class CarlaAgentError(Error, ValueError):
    """Invalid agent configuration or input; the message names the field and the value."""


@dataclass(frozen=True)
class CarlaShieldConfig:
    """Configuration of :class:`SafetyShieldAgent` (YAML/JSON file given to ``setup``).

    Attributes:
        inner_agent: the wrapped agent: a Python file or module path, optionally ``:ClassName``
            (default class: the module's ``get_entry_point()``). Empty = none (pass one with
            ``SafetyShieldAgent.around`` instead).
        inner_config: ``path_to_conf_file`` handed to the inner agent's ``setup``.
        architecture: ``ps`` | ``ss-m2s`` | ``ss-s2m`` | ``ss`` (:mod:`synsimplex.architectures`).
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
        synchronous: CARLA runs in synchronous mode (the leaderboard's): the world waits for the
            agent, so the detector's wall time does not age a frame and the stale-frame check is
            off (the latency chain still budgets the declared detection deadline). False
            (asynchronous mode, a real vehicle): frames whose detection takes longer than
            ``detection_deadline_s`` are stale → brake.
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
    a_brake_mps2: float = PS_BRAKE_DECEL_MPS2
    sector_deg: float = 10.0
    synchronous: bool = True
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
        for name in positive:
            check_real(name, getattr(self, name), lo=0.0, lo_open=True, error=CarlaAgentError)
        for name in ("lidar_x_m", "lidar_y_m", "upper_fov_deg", "lower_fov_deg"):
            check_real(name, getattr(self, name), error=CarlaAgentError)
        for name in ("channels", "points_per_second"):
            check_integer(name, getattr(self, name), lo=2, error=CarlaAgentError)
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
        if not isinstance(self.synchronous, bool):
            raise CarlaAgentError(f"synchronous must be a bool, got {self.synchronous!r}")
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
        kwargs = dataclass_kwargs(cls, data, error=CarlaAgentError, prefix=f"{source}: ")
        try:
            return cls(**kwargs)
        except CarlaAgentError as exc:
            raise CarlaAgentError(f"{source}: {exc}") from None

    @classmethod
    def from_file(cls, path: str | Path) -> "CarlaShieldConfig":
        """Load from a YAML or JSON file (same field names)."""
        data = read_mapping_file(path, "agent configuration", error=CarlaAgentError)
        return cls.from_mapping(data or {}, source=str(Path(path)))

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
