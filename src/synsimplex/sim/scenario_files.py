"""Scenario files by name or path (docs/simulator.md "Scenario files"): the lookup in
``examples/scenarios`` (aliases ``exp1``, ``exp2``, ``s2m``), reading and validating a file into a
:class:`~synsimplex.sim.scenario_config.ScenarioConfig` with the cross-layer checks (the sensor,
the safety fields, v_max_safe, the vehicle and the ML layer), and :func:`load_scenario`.
"""

from __future__ import annotations

import functools
import pickle
from pathlib import Path
from typing import Any, Mapping

from pydantic import ValidationError

from synsimplex.lidar.sensors import SpecError
from synsimplex.sim.distributions import support
from synsimplex.sim.scenario_config import ScenarioConfig, ScenarioError
from synsimplex.sim.scenario_overrides import apply_overrides
from synsimplex.sim.scenario_sections import VehicleConfig
from synsimplex.safe_load import read_text
from synsimplex.sim.strict_yaml import strict_yaml_load

#: where scenario names are looked up (the repository's examples/scenarios, then the working dir)
SCENARIO_DIRS: tuple[Path, ...] = (
    Path(__file__).resolve().parents[3] / "examples" / "scenarios",
    Path.cwd() / "examples" / "scenarios",
)
ALIASES: dict[str, str] = {"exp1": "exp1_in_lane", "exp2": "exp2_near_lane", "s2m": "s2m_planner"}


def scenario_names() -> list[str]:
    """Names of the scenarios shipped in examples/scenarios."""
    names: set[str] = set()
    for d in SCENARIO_DIRS:
        if d.is_dir():
            names.update(p.stem for p in d.glob("*.yaml"))
    return sorted(names)


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """A file path as given, or ``<examples/scenarios>/<name>.yaml`` (aliases exp1, exp2, s2m)."""
    p = Path(name_or_path)
    if p.suffix.lower() in (".yaml", ".yml"):
        if not p.exists():
            raise ScenarioError(f"scenario file {str(p)!r} does not exist")
        return p
    name = ALIASES.get(str(name_or_path), str(name_or_path))
    for d in SCENARIO_DIRS:
        cand = d / f"{name}.yaml"
        if cand.exists():
            return cand
    raise ScenarioError(f"unknown scenario {str(name_or_path)!r}: use a YAML file or one of {', '.join(scenario_names()) or '(none found)'}")


@functools.lru_cache(maxsize=32)
def _parsed_text(text: str) -> Any:
    """:func:`strict_yaml_load` of a scenario file's text, cached on the text (a campaign loads the
    same file once per draw; callers get a deep copy; errors are not cached)."""
    return strict_yaml_load(text)


def _format_validation(exc: ValidationError, source: str) -> str:
    parts = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"] if not (isinstance(p, str) and p in ("uniform", "normal", "choice", "float")))
        msg = err["msg"].removeprefix("Value error, ")
        value = err.get("input")
        shown = "" if isinstance(value, dict) else f" (got {value!r})"
        parts.append(f"{loc or 'scenario'}: {msg}{shown}")
    # unions report one error per member: keep them distinct but short
    uniq = list(dict.fromkeys(parts))
    return f"{source}: " + "; ".join(uniq[:6]) + (" …" if len(uniq) > 6 else "")


def scenario_from_mapping(data: Mapping[str, Any], *, source: str = "scenario") -> ScenarioConfig:
    """Validate a mapping into a :class:`ScenarioConfig`, with the v_max_safe and preset checks."""
    if not isinstance(data, Mapping):
        raise ScenarioError(f"{source}: a scenario must be a mapping, got {type(data).__name__}")
    try:
        sc = ScenarioConfig.model_validate(dict(data))
    except ValidationError as exc:
        raise ScenarioError(_format_validation(exc, source)) from None
    try:
        spec = sc.lidar_spec()
    except SpecError as exc:
        raise ScenarioError(f"{source}: lidar.sensor: {exc}") from None
    try:
        from synsimplex.safety.layer import SafetyConfig

        SafetyConfig.for_architecture("ps", **sc.safety_overrides())
    except (ValueError, TypeError) as exc:
        raise ScenarioError(f"{source}: safety: {exc}") from None
    _check_vehicle_and_mission(sc, source)
    a_brake = float(sc.safety.get("a_brake_mps2", 7.0))
    if sc.ego.vehicle.brake_decel_mps2 < a_brake:
        raise ScenarioError(
            f"{source}: ego.vehicle.brake_decel_mps2 ({sc.ego.vehicle.brake_decel_mps2}) is below the guaranteed "
            f"deceleration safety.a_brake_mps2 ({a_brake}) the safety layer relies on"
        )
    try:
        v_max = sc.v_max_safe_mps()
    except ValueError as exc:
        raise ScenarioError(
            f"{source}: lidar.sensor {sc.lidar.sensor!r} at {sc.rate_hz:g} Hz (mount {spec.mount_height_m} m) gives no positive "
            f"v_max_safe for safety.h_min_m = {sc.safety.get('h_min_m', 1.0)!r}: {exc}"
        ) from None
    if not v_max > 0:
        raise ScenarioError(f"{source}: lidar.sensor {sc.lidar.sensor!r}: v_max_safe = {v_max!r} m/s is not positive")
    if sc.preset == "paper":
        lo, _ = support(sc.ego.cruise_speed_mps)
        if not lo > v_max:
            raise ScenarioError(
                f"{source}: preset 'paper' needs the ML cruise speed above v_max_safe = {v_max:.2f} m/s (as in the paper), "
                f"but ego.cruise_speed_mps can be {lo!r}; use preset: default for other speeds"
            )
    return sc


def _check_vehicle_and_mission(sc: ScenarioConfig, source: str) -> None:
    """What the world and the ML layer would refuse mid-episode, refused at load time
    (ScenarioError naming the field): speeds above ``ego.vehicle.max_speed_mps``, a world set-up
    ``WorldConfig`` rejects, unknown or ill-typed ``mission`` keys."""
    from synsimplex.sim.world_config import WorldError

    v_cap = sc.ego.vehicle.max_speed_mps
    for name, dist in (("ego.cruise_speed_mps", sc.ego.cruise_speed_mps), ("ego.initial_speed_mps", sc.ego.initial_speed_mps)):
        if dist is not None and support(dist)[1] > v_cap:
            raise ScenarioError(f"{source}: {name} can be {support(dist)[1]!r} m/s, above "
                                f"ego.vehicle.max_speed_mps = {v_cap!r} m/s")
    try:
        sc.world_config()
    except WorldError as exc:
        raise ScenarioError(f"{source}: {exc}") from None
    try:
        # keyed on what the stack reads (mission + vehicle), not the ego's speeds: one build per campaign, not per draw
        _check_mission(sc.model_dump_json(include={"mission": True, "ego": {"vehicle"}}))
    except (ValueError, TypeError) as exc:
        raise ScenarioError(f"{source}: {exc}") from None


@functools.lru_cache(maxsize=64)
def _check_mission(mission_and_ego_json: str) -> None:
    """Build the reference ML stack from a scenario's ``mission`` section (ValueError naming the key)."""
    import json

    from synsimplex.mission.stack import ReferenceStack, stack_config_for_vehicle

    data = json.loads(mission_and_ego_json)
    vehicle = VehicleConfig(**data["ego"]["vehicle"]).params()
    ReferenceStack(stack_config_for_vehicle(vehicle, data["mission"]), seed=0)


def load_scenario(name_or_path: str | Path, overrides: Mapping[str, Any] | None = None) -> ScenarioConfig:
    """Load a scenario by name (examples/scenarios/<name>.yaml) or path and apply ``--set`` overrides.

    Raises :class:`ScenarioError` naming the field for unknown keys, bad values, obstacles off the
    road, negative speeds or distances, and a sensor whose v_max_safe is not positive.
    """
    path = resolve_scenario_path(name_or_path)
    text = read_text(path, "scenario", error=ScenarioError)  # size and UTF-8 checked (synsimplex.safe_load)
    try:
        # a copy of the parsed file (plain YAML types) by a pickle round trip: the same values,
        # several times faster than copy.deepcopy (a campaign loads the scenario 3x per draw)
        raw = pickle.loads(pickle.dumps(_parsed_text(text), protocol=pickle.HIGHEST_PROTOCOL))
    except ValueError as exc:  # LoadError: one line naming the problem and line
        raise ScenarioError(f"{path}: {exc}") from None
    if raw is None:
        raise ScenarioError(f"{path}: empty scenario file")
    if not isinstance(raw, dict):
        raise ScenarioError(f"{path}: a scenario must be a mapping, got {type(raw).__name__}")
    data = apply_overrides(raw, overrides)
    return scenario_from_mapping(data, source=str(path.name))
