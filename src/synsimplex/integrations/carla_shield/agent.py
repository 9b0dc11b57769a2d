"""The leaderboard-style agent that puts the Synergistic Simplex safety layer around any agent
(paper §Application to Autonomous Vehicles; docs/integrations.md "CARLA agent"). Each
``run_step`` is a short sequence of named stages: the inner agent's action → ego motion and
odometry → LiDAR sweep joining → the safety layer (Algorithm 1) → the ``VehicleControl`` → the
record.
"""

from __future__ import annotations

import importlib
import importlib.util
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from synsimplex.integrations.carla_shield.config import CarlaAgentError, CarlaShieldConfig
from synsimplex.integrations.carla_shield.controls import control_from_carla, control_to_carla
from synsimplex.integrations.carla_shield.inputs import InputsMixin
from synsimplex.integrations.carla_shield.sweeps import SweepJoiner
from synsimplex.lidar.io import PointCloud
from synsimplex.mission.types import Control, EgoState, Proposal

try:  # the leaderboard is optional too: when present, the agent is a real AutonomousAgent
    from leaderboard.autoagents.autonomous_agent import AutonomousAgent as _LeaderboardAgent  # type: ignore
except ImportError:  # pragma: no cover - the leaderboard is not a pip package
    _LeaderboardAgent = None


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
class _InnerAction:
    """The inner agent's output of one tick: its ``VehicleControl`` (or ``None``), that control in
    the safety layer's units (``None`` when it is missing or malformed), and the error if it failed."""

    vehicle_control: Any
    control: Control | None
    error: str | None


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


class SafetyShieldAgent(InputsMixin, _AgentBase):  # type: ignore[misc, valid-type]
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
        import time

        self.safety = SafetyLayer(self.spec, self.safety_config, clock=None if cfg.synchronous else time.perf_counter)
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
        t = float(timestamp)
        if not math.isfinite(t):
            raise CarlaAgentError(f"timestamp must be a finite number of seconds, got {timestamp!r}")
        if not isinstance(input_data, Mapping):
            raise CarlaAgentError(f"input_data must be a mapping of sensor id -> (frame, data), got {type(input_data).__name__}")
        inner = self._inner_action(input_data, timestamp)
        speed, motion = self._ego_motion(input_data, t)
        self._advance_odometry(motion, t)
        cloud, joined, coverage, frame = self._lidar(input_data, motion)
        ego, proposal, step = self._safety_step(t, speed, cloud, inner)
        out = self._vehicle_control(step, proposal, inner.vehicle_control)
        record = self._record(t, frame, step, inner, speed, joined, coverage, cloud, out, ego)
        self.last_record = record
        self.records.append(record)
        return out

    # -- the stages of a tick --------------------------------------------------------------------------
    def _inner_action(self, input_data: Mapping[str, Any], timestamp: float) -> "_InnerAction":
        """Stage 1: the ML action a_M (an exception or a non-control counts as an ML fault)."""
        vc, control, error = None, None, None
        try:
            vc = self.inner.run_step(input_data, timestamp)
            control = control_from_carla(vc)
        except Exception as exc:  # the ML layer failing is a fault the safety layer must absorb
            error = f"{type(exc).__name__}: {exc}"
        return _InnerAction(vc, control, error)

    def _advance_odometry(self, motion: tuple[float, float, float], t: float) -> None:
        """Stage 2: dead-reckon the ego-frame origin by this tick's motion (m, m, rad)."""
        dx, dy, dyaw = motion
        x, y, h = self._pose
        c, s = math.cos(h), math.sin(h)
        self._pose = (x + c * dx - s * dy, y + s * dx + c * dy, h + dyaw)
        self._last_t = t

    def _safety_step(self, t: float, speed: float | None, cloud: PointCloud | None, inner: "_InnerAction") -> tuple[EgoState, Proposal | None, Any]:
        """Stage 4: the safety layer (Algorithm 1) on the frame, the ego state and the proposal."""
        cfg = self.config
        ego = EgoState(
            x_m=self._pose[0], y_m=self._pose[1], heading_rad=self._pose[2],
            speed_mps=max(0.0, speed if speed is not None else 0.0),
            length_m=cfg.vehicle_length_m, width_m=cfg.vehicle_width_m, front_overhang_m=cfg.front_overhang_m,
        )
        proposal = None
        if inner.control is not None and speed is not None:
            proposal = self._proposal(inner.control, ego)
        recompute = self._recompute_hook(ego) if self.safety_config.use_s2m else None
        step = self.safety.step(t, cloud, ego, proposal, recompute)
        self.last_step = step
        return ego, proposal, step

    @staticmethod
    def _vehicle_control(step: Any, proposal: Proposal | None, inner_vc: Any) -> Any:
        """Stage 5: the response as a ``VehicleControl``; the inner agent's own object when untouched."""
        used = step.proposal_used
        if used is not None and used is not proposal and used.meta.get("vehicle_control") is not None:
            template = used.meta["vehicle_control"]
        else:
            template = inner_vc
        if step.level == "none" and not step.interventions and used is proposal and inner_vc is not None:
            return inner_vc  # untouched: the inner agent's own object, every field as it set them
        return control_to_carla(step.control, template if _has_control_fields(template) else None)

    def _record(self, t: float, frame: int, step: Any, inner: "_InnerAction", speed: float | None, joined: str,
                coverage: float, cloud: PointCloud | None, out: Any, ego: EgoState) -> "ShieldRecord":
        """Stage 6: what happened, as a :class:`ShieldRecord`."""
        reason = step.reason
        if inner.error is not None:
            reason = f"inner agent failed ({inner.error}); {reason}"
        elif speed is None:
            reason = f"no valid speed in input_data[{self.config.speed_id!r}]; {reason}"
        inner_tuple = None
        if inner.vehicle_control is not None and _has_control_fields(inner.vehicle_control):
            vc = inner.vehicle_control
            inner_tuple = (float(vc.throttle), float(vc.steer), float(vc.brake))
        out_tuple = (float(out.throttle), float(out.steer), float(out.brake))
        return ShieldRecord(
            timestamp_s=t,
            frame=frame,
            level=step.level,
            branch=step.branch,
            interventions=tuple(step.interventions),
            reason=reason,
            fault=step.fault if inner.error is None else (step.fault or "inner agent"),
            joined=joined,
            coverage=coverage,
            n_points=len(cloud) if cloud is not None else 0,
            inner_control=inner_tuple,
            control=out_tuple,
            modified=inner_tuple is None or any(abs(a - b) > 1e-9 for a, b in zip(inner_tuple, out_tuple)),
            speed_mps=ego.speed_mps,
            obstacles=tuple((float(o.distance_m), int(o.zone), bool(o.critical)) for o in step.verified_obstacles),
        )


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
