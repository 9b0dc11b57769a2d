"""Configuration of the gymnasium shield (docs/integrations.md "Gymnasium shield"; the
architectures of :mod:`synsimplex.architectures`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

from synsimplex.architectures import SAFETY_ARCHITECTURES
from synsimplex.errors import Error
from synsimplex.lidar.sensors import LidarSpec, SpecError, get_sensor
from synsimplex.safety.envelope import PS_BRAKE_DECEL_MPS2
from synsimplex.validation import check_bool, check_integer, check_real, dataclass_kwargs

#: the architectures the shield accepts (every monitored one of the registry).
ARCHITECTURES = SAFETY_ARCHITECTURES


class ShieldError(Error, ValueError):
    """Invalid shield configuration, environment or action; the message names the field and the value."""


@dataclass(frozen=True)
class ShieldConfig:
    """Configuration of :class:`SynergisticSimplexShield` (frozen; ``from_mapping`` for dicts).

    Attributes:
        architecture: ``ps`` | ``ss-m2s`` | ``ss-s2m`` | ``ss`` (:mod:`synsimplex.architectures`).
        sensor: LiDAR preset name or spec file (default ``carla-64``, the paper's CARLA LiDAR).
        mount_height_m: LiDAR height above the road, m (None = the preset's).
        lidar_x_m: LiDAR position ahead of the ego's centre, m (front overhang = length/2 − this).
        lidar_hz: LiDAR rate, Hz (None = the preset's rotation rate).
        a_brake_mps2: guaranteed braking deceleration, m/s² (the ego is braked at exactly this).
        control_latency_s: processing + actuation latency, s (the shield adds dt/2, see module doc).
        vehicle_height_m, obstacle_height_m: heights given to the env's vehicles and road objects
            that have no ``height_m`` attribute, m.
        h_min_m: smallest obstacle height of interest for v_max_safe, m (None = the smaller of the
            two heights above).
        noise_std_m, dropout: simulated LiDAR range noise (m) and return dropout probability.
        lane_ahead_m, lane_behind_m, lane_step_m: extent and sampling of the lane boundaries
            handed to the safety layer (ego frame), m.
        plan_horizon_s: time covered by the plans built from the actions, s.
        prevent_reverse: keep the ego's speed ≥ 0 (the guarantee covers forward driving).
        safety: further :class:`~synsimplex.safety.layer.SafetyConfig` fields (overrides).
        seed: seed of the LiDAR noise generator (None = from the env's reset seed).
    """

    architecture: str = "ss-m2s"
    sensor: str = "carla-64"
    mount_height_m: float | None = None
    lidar_x_m: float = 0.0
    lidar_hz: float | None = None
    a_brake_mps2: float = PS_BRAKE_DECEL_MPS2
    control_latency_s: float = 0.01
    vehicle_height_m: float = 1.5
    obstacle_height_m: float = 1.5
    h_min_m: float | None = None
    noise_std_m: float = 0.0
    dropout: float = 0.0
    lane_ahead_m: float = 120.0
    lane_behind_m: float = 10.0
    lane_step_m: float = 5.0
    plan_horizon_s: float = 3.0
    prevent_reverse: bool = True
    safety: Mapping[str, Any] = field(default_factory=dict)
    seed: int | None = None

    def __post_init__(self) -> None:
        if self.architecture not in ARCHITECTURES:
            raise ShieldError(f"ShieldConfig.architecture must be one of {', '.join(ARCHITECTURES)}, got {self.architecture!r}")
        if not isinstance(self.sensor, str) or not self.sensor:
            raise ShieldError(f"ShieldConfig.sensor must be a preset name or spec path, got {self.sensor!r}")
        positive = ("a_brake_mps2", "vehicle_height_m", "obstacle_height_m", "lane_ahead_m", "lane_step_m", "plan_horizon_s")
        non_negative = ("control_latency_s", "noise_std_m", "lane_behind_m")
        for name in positive:
            check_real(f"ShieldConfig.{name}", getattr(self, name), lo=0.0, lo_open=True, error=ShieldError)
        for name in non_negative:
            check_real(f"ShieldConfig.{name}", getattr(self, name), lo=0.0, error=ShieldError)
        check_real("ShieldConfig.dropout", self.dropout, lo=0.0, hi=1.0, hi_open=True, error=ShieldError)
        check_real("ShieldConfig.lidar_x_m", self.lidar_x_m, error=ShieldError)
        for name in ("lidar_hz", "h_min_m"):
            if getattr(self, name) is not None:
                check_real(f"ShieldConfig.{name}", getattr(self, name), lo=0.0, lo_open=True, error=ShieldError)
        if self.mount_height_m is not None:
            check_real("ShieldConfig.mount_height_m", self.mount_height_m, lo=0.0, error=ShieldError)
        check_bool("ShieldConfig.prevent_reverse", self.prevent_reverse, error=ShieldError)
        if not isinstance(self.safety, Mapping):
            raise ShieldError(f"ShieldConfig.safety must be a mapping of SafetyConfig fields, got {self.safety!r}")
        reserved = {"a_brake_mps2", "use_lanes", "use_s2m"} & set(self.safety)
        if reserved:
            raise ShieldError(
                f"ShieldConfig.safety must not set {sorted(reserved)}: use ShieldConfig.a_brake_mps2 / architecture"
            )
        if self.seed is not None:
            check_integer("ShieldConfig.seed", self.seed, error=ShieldError)
        object.__setattr__(self, "safety", dict(self.safety))

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any] | None) -> "ShieldConfig":
        """Build from a dict; unknown keys are an error naming them."""
        data = {} if data is None else data
        if not isinstance(data, Mapping):
            raise ShieldError(f"shield config must be a mapping or a ShieldConfig, got {type(data).__name__}")
        return cls(**dataclass_kwargs(cls, data, error=ShieldError, label="shield config "))

    def lidar_spec(self) -> LidarSpec:
        """The sensor spec with the configured mount height and rate."""
        try:
            spec = get_sensor(self.sensor, mount_height_m=self.mount_height_m)
        except SpecError as exc:
            raise ShieldError(f"ShieldConfig.sensor: {exc}") from None
        if self.lidar_hz is not None:
            spec = spec.with_(rotation_hz=float(self.lidar_hz))
        return spec


