"""One closed-loop episode for an architecture (paper §Evaluation Setup; docs/design.md "Closed loop").

Architectures (:data:`ARCHITECTURES`): ``ml`` — the ML layer's control is applied directly;
``ps``, ``ss-m2s``, ``ss-s2m``, ``ss`` — a :class:`~synsimplex.safety.layer.SafetyLayer` with
``SafetyConfig.for_architecture(arch)`` (+ the scenario's ``safety`` fields) sits between the ML
layer and the actuators.

Episode protocol, per control tick of ``sim.dt_s``:

1. a LiDAR frame is ray-cast when due (every ``1 / rate_hz`` s from t = 0; only when a safety layer
   runs, the reference ML layer does not use the cloud), then the world is observed;
2. the ML layer proposes (``MissionLayer.step``); an exception — or anything that is not a
   :class:`Proposal` — is an ML fault: the safety layer gets ``proposal=None`` (and brakes); under
   ``ml`` the previous command is held (there is nobody to notice);
3. ``SafetyLayer.step(t, cloud_or_None, ego, proposal, recompute)`` with, for the S2M
   architectures, ``recompute = lambda g: mission.recompute(obs, g)`` (an exception there counts as
   "no plan");
4. the command is applied and the world advances ``dt``.

The episode ends on a collision (``"collision"``), route completion (``"completed"``), standstill
(speed < ``sim.standstill_speed_mps``) after a brake-level intervention (``"stopped"``), every
obstacle behind the ego with ``sim.end_when_passed`` (``"passed"``; see ``World.obstacles_passed``),
or ``sim.timeout_s`` (``"timeout"``).

The replay fault needs the nominal run: :func:`record_nominal` drives the reference stack in the same
sampled scene without obstacles until shortly after its route end (cached per scenario and seed).
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence


from synsimplex.errors import Error
from synsimplex.mission.faults import CrashAfter, DecoyDetections, DropDetections, RecordedProposal, ReplayFault
from synsimplex.mission.stack import ReferenceStack, merge_config, stack_config_for_vehicle
from synsimplex.mission.types import Control, MissionLayer, Proposal
from synsimplex.sim.scenarios import ARCHITECTURES, ScenarioConfig, ScenarioInstance
from synsimplex.sim.world import World

INTERVENTION_LEVELS: tuple[str, ...] = ("none", "throttle_release", "brake", "speed_cap")
BRANCHES: tuple[str, ...] = ("accepted", "recomputed", "fallback")
END_REASONS: tuple[str, ...] = ("completed", "collision", "stopped", "passed", "timeout")
TRACE_FIELDS: tuple[str, ...] = (
    "t", "x", "y", "heading", "speed", "accel", "throttle", "brake", "steer", "level", "branch",
    "distance_to_obstacle", "lane", "ml_ok", "unseen", "critical", "speed_cap",
)
LEVEL_COLORS: dict[str, tuple[int, int, int]] = {
    "none": (50, 200, 0), "throttle_release": (255, 165, 0), "brake": (220, 30, 30)}


class RunnerError(Error, ValueError):
    """Bad arguments to :func:`run_episode`; the message names the argument and the value."""


@dataclass
class EpisodeResult:
    """The outcome of one episode (docs/interfaces.md).

    Attributes:
        experiment, architecture, seed: what ran.
        collided, n_collisions: whether / how many obstacles the ego hit (c(τ) of the paper).
        completed: the route end was reached (τ = 1).
        time_s: simulated time at the end, s (the TC of a completed run).
        end_reason: ``completed`` | ``collision`` | ``stopped`` | ``passed`` | ``timeout``.
        interventions: control ticks per safety response level (``none``, ``throttle_release``,
            ``brake``) and ticks where the speed cap limited the command (``speed_cap``).
        branches: control ticks per Algorithm 1 branch (``accepted``, ``recomputed``, ``fallback``);
            all zero for ``ml``.
        params: the sampled values, v_max_safe and its terms, set-up names.
        trace: per-tick lists (:data:`TRACE_FIELDS`) or None.
        frames: rendered RGB frames (H, W, 3) or None.
        occurred: per level, whether it occurred at least once.
        ml_faults: ticks at which the ML layer raised or returned no Proposal.
        wall_s: wall-clock time of the episode, s.
        control_overridden: control ticks where the applied control differs from the ML layer's
            own (or the ML layer gave none): the safety layer's *real* overrides (issue 10.5),
            whatever its level or Algorithm 1 branch says; 0 for ``ml``.
        control_passed_through: control ticks where the ML layer's own control was applied.
        stop_gap_m: footprint distance from the ego to the nearest obstacle at the end, m (the
            stop gap of a ``stopped`` episode; inf without obstacles; ``None`` in the record then).
        timing_s: wall time by part, s: ``setup`` (scene, nominal record, layers), ``lidar``
            (ray casting), ``world`` (observe + step), ``mission``, ``safety``, ``trace``, ``render``.
    """

    experiment: str
    architecture: str
    seed: int
    collided: bool
    n_collisions: int
    completed: bool
    time_s: float
    end_reason: str
    interventions: dict[str, int]
    branches: dict[str, int]
    params: dict
    trace: dict[str, list] | None = None
    frames: list | None = None
    occurred: dict[str, bool] = field(default_factory=dict)
    ml_faults: int = 0
    wall_s: float = 0.0
    timing_s: dict[str, float] = field(default_factory=dict)
    control_overridden: int = 0
    control_passed_through: int = 0
    stop_gap_m: float = math.inf

    def to_record(self) -> dict:
        """Flat row for runs.csv / campaign records: the scalar fields, ``interventions_<level>``,
        ``occurred_<level>``, ``branches_<branch>`` and every scalar parameter as ``param_<name>``."""
        rec: dict[str, Any] = {
            "experiment": self.experiment,
            "architecture": self.architecture,
            "seed": self.seed,
            "collided": self.collided,
            "n_collisions": self.n_collisions,
            "completed": self.completed,
            "time_s": round(float(self.time_s), 6),
            "end_reason": self.end_reason,
            "ml_faults": self.ml_faults,
            "control_overridden": int(self.control_overridden),
            "control_passed_through": int(self.control_passed_through),
            "stop_gap_m": round(float(self.stop_gap_m), 6) if math.isfinite(self.stop_gap_m) else None,
        }
        for level in INTERVENTION_LEVELS:
            rec[f"interventions_{level}"] = int(self.interventions.get(level, 0))
        for level in INTERVENTION_LEVELS:
            rec[f"occurred_{level}"] = bool(self.occurred.get(level, False))
        for branch in BRANCHES:
            rec[f"branches_{branch}"] = int(self.branches.get(branch, 0))
        for k, v in self.params.items():
            if isinstance(v, (bool, int, float, str)) or v is None:
                rec[f"param_{k}"] = v
        return rec


# --------------------------------------------------------------------------------------------
# ML layer construction
# --------------------------------------------------------------------------------------------
def stack_config(instance: ScenarioInstance) -> dict:
    """The reference stack's config for a sampled scene (actuators from the vehicle, cruise speed sampled)."""
    sc = instance.scenario
    base = stack_config_for_vehicle(instance.world_config.vehicle, sc.mission)
    return merge_config(base, {"planner": {"cruise_speed_mps": instance.cruise_speed_mps}})


def _fault_object_ids(instance: ScenarioInstance) -> tuple[int, ...]:
    ids = instance.scenario.fault.object_ids
    return tuple(o.object_id for o in instance.obstacles) if ids is None else tuple(ids)


def build_mission(instance: ScenarioInstance) -> MissionLayer:
    """The reference ML layer of a scene, wrapped in the scenario's fault injector (and, with
    ``fault.decoy_gap_m``, in :class:`DecoyDetections` for the faulted obstacles)."""
    ml = _faulted_mission(instance)
    gap = instance.scenario.fault.decoy_gap_m
    return ml if gap is None else DecoyDetections(ml, _fault_object_ids(instance), gap_m=gap)


def _faulted_mission(instance: ScenarioInstance) -> MissionLayer:
    sc = instance.scenario
    cfg = stack_config(instance)
    fault = sc.fault
    if fault.type == "none":
        return ReferenceStack(cfg, seed=instance.mission_seed)
    if fault.type == "drop":
        return DropDetections(ReferenceStack(cfg, seed=instance.mission_seed), _fault_object_ids(instance))
    if fault.type == "crash":
        return CrashAfter(ReferenceStack(cfg, seed=instance.mission_seed), fault.crash_at_s)
    recorder = _recorder_cached(sc.model_dump_json(), instance.seed)
    live = ReferenceStack(cfg, seed=instance.mission_seed)
    return ReplayFault(recorder.until(0.0), lane_detector=live.lane_detector,
                       live=live if fault.replay_recompute == "live" else None,
                       hidden_object_ids=_fault_object_ids(instance), extend=recorder.until)


#: the nominal run is recorded until this long after it reaches the route end, s; a replay that
#: lasts longer (the safety layer slowed the ego down) then holds the last proposal, which on the
#: obstacle-free straight road is the steady cruise command the ML layer keeps issuing
RECORD_PAST_ROUTE_END_S = 2.0


class NominalRecorder:
    """The reference stack driving ``instance`` 's scene without obstacles, recorded on demand.

    ``until(t_s)`` runs the nominal loop (observe, ML step, apply, advance) until the record covers
    ``t_s`` and returns it; the run stops :data:`RECORD_PAST_ROUTE_END_S` after the nominal route
    end or at the timeout. The run is deterministic, so recording it in pieces gives the same
    record as recording it at once (tested).
    """

    def __init__(self, scenario: ScenarioConfig, seed: int) -> None:
        inst = scenario.sample(seed)
        self._world = World(inst.world_config, (), ego_lane=scenario.ego.lane,
                            initial_speed_mps=inst.initial_speed_mps, seed=inst.world_seed)
        self._stack = ReferenceStack(stack_config(inst), seed=inst.mission_seed)
        self._n_ticks = int(math.ceil(scenario.sim.timeout_s / scenario.sim.dt_s)) + 1
        self._hold_after = int(math.ceil(RECORD_PAST_ROUTE_END_S / scenario.sim.dt_s))
        self._done_at: int | None = None
        self._k = 0
        self.finished = False
        self.record: list[RecordedProposal] = []

    def _tick(self) -> None:
        world = self._world
        obs = world.observe()
        p = self._stack.step(obs)
        self.record.append(RecordedProposal(t_s=obs.t_s, proposal=p))
        world.apply(p.control)
        world.step()
        if self._done_at is None and world.route_completed:
            self._done_at = self._k
        self._k += 1
        if self._k >= self._n_ticks or (self._done_at is not None and self._k - 1 - self._done_at >= self._hold_after):
            self.finished = True

    #: each extension records this far beyond the asked time, s (one call per second of replay)
    CHUNK_S = 1.0

    def until(self, t_s: float) -> Sequence[RecordedProposal]:
        """The record (the recorder's own list: do not modify), run on until its last tick is at
        or after ``t_s`` + :attr:`CHUNK_S` (s) or the run has ended."""
        if not self.finished and (not self.record or self.record[-1].t_s < t_s - 1e-9):
            target = t_s + self.CHUNK_S
            while not self.finished and (not self.record or self.record[-1].t_s < target - 1e-9):
                self._tick()
        return self.record


def record_nominal(instance: ScenarioInstance) -> tuple[RecordedProposal, ...]:
    """Nominal proposals of the reference stack in ``instance`` 's scene without obstacles.

    Recorded until :data:`RECORD_PAST_ROUTE_END_S` after the nominal route end (or the timeout);
    :class:`ReplayFault` holds the last one beyond. The episode runner records lazily
    (:class:`NominalRecorder`, shared per (scenario, seed) within the process).
    """
    return tuple(_recorder_cached(instance.scenario.model_dump_json(), instance.seed).until(math.inf))


@functools.lru_cache(maxsize=32)
def _recorder_cached(scenario_json: str, seed: int) -> NominalRecorder:
    return NominalRecorder(ScenarioConfig.model_validate_json(scenario_json), seed)


# --------------------------------------------------------------------------------------------
# the episode
# --------------------------------------------------------------------------------------------
def _safety_layer(instance: ScenarioInstance, architecture: str):
    from synsimplex.safety.layer import SafetyConfig

    config = SafetyConfig.for_architecture(architecture, **instance.scenario.safety_overrides())
    layer = _cached_layer(instance.world_config.lidar.spec, config)
    layer.reset()
    return layer


@functools.lru_cache(maxsize=16)
def _cached_layer(spec, config):
    """One SafetyLayer per (spec, config) and process, reset per episode: its v_max_safe (an exact
    detectability analysis, ~0.1-0.3 s) is then computed once, not once per episode."""
    import inspect

    from synsimplex.safety.layer import SafetyLayer

    if "clock" in inspect.signature(SafetyLayer).parameters:
        # simulated time: the detector's processing time is not measured (it is not the vehicle's)
        return SafetyLayer(spec, config, clock=None)
    return SafetyLayer(spec, config)


class _FrameDelivery:
    """Hands each LiDAR frame on ``delay_s`` after its capture (``sim.frame_delivery_delay_s``):
    at the first tick at or after capture + delay; a newer due frame replaces an older one. The
    frame at t = 0 is handed on at once: the episode starts with the stack running (as the world's
    frame clock starts with a frame), not with a layer that has never seen one and brakes."""

    def __init__(self, delay_s: float) -> None:
        self.delay_s = float(delay_s)
        self.pending: list[tuple[float, Any]] = []

    def pass_on(self, t_s: float, cloud: Any) -> Any:
        if self.delay_s == 0.0 or (t_s == 0.0 and cloud is not None):
            return cloud
        if cloud is not None:
            self.pending.append((t_s + self.delay_s, cloud))
        due = [c for ready, c in self.pending if ready <= t_s + 1e-9]
        self.pending = [(ready, c) for ready, c in self.pending if ready > t_s + 1e-9]
        return due[-1] if due else None


def episode_params(instance: ScenarioInstance) -> dict:
    """Sampled values, v_max_safe (and its terms, flattened as ``v_max_<term>``) and set-up names."""
    sc = instance.scenario
    params: dict[str, Any] = dict(instance.values)
    params.update({
        "scenario": sc.name,
        "preset": sc.preset,
        "sensor": sc.lidar.sensor,
        "lidar_rate_hz": sc.rate_hz,
        "fault": sc.fault.type,
        "v_max_safe_mps": instance.v_max_safe_mps,  # computed (issue 11), never the user cap below
        "speed_cap_mps": instance.user_speed_cap_mps,
        "sensor_healthy": instance.sensor_healthy,
        "in_envelope": instance.in_envelope,
        "cruise_exceeds_v_max_safe": instance.cruise_speed_mps > instance.v_max_safe_mps,
    })
    for k, v in instance.v_max_terms.items():
        if isinstance(v, dict):
            for kk, vv in v.items():
                params[f"v_max_{k}_{kk}"] = vv
        else:
            params[f"v_max_{k}"] = v
    return params


def run_episode(scenario: ScenarioConfig, architecture: str, seed: int, *, trace: bool = True,
                render: bool = False, mission: MissionLayer | None = None,
                on_tick: Callable[[dict], None] | None = None) -> EpisodeResult:
    """Run one episode (see the module docstring for the protocol).

    Args:
        scenario: a loaded :class:`ScenarioConfig`.
        architecture: one of :data:`ARCHITECTURES`.
        seed: selects the sampled scene and the ML layer's noise (same seed = same scene and same
            ML fault for every architecture).
        trace: keep the per-tick trace.
        render: keep highway-env frames (every ``sim.render_every`` ticks; the ego is coloured by
            the safety response: green none, orange throttle release, red brake).
        mission: a custom ML layer instead of the reference stack with the scenario's fault.
        on_tick: called with each tick's trace row (for live displays and tests).
    """
    if architecture not in ARCHITECTURES:
        raise RunnerError(f"architecture must be one of {', '.join(ARCHITECTURES)}, got {architecture!r}")
    if not isinstance(scenario, ScenarioConfig):
        raise RunnerError(f"scenario must be a ScenarioConfig (use load_scenario), got {type(scenario).__name__}")
    wall0 = time.perf_counter()
    clock = time.perf_counter
    timing = {k: 0.0 for k in ("setup", "lidar", "world", "mission", "safety", "trace", "render")}
    inst = scenario.sample(seed)
    sc = inst.scenario
    world = World(inst.world_config, inst.obstacles, ego_lane=sc.ego.lane, initial_speed_mps=inst.initial_speed_mps,
                  seed=inst.world_seed)
    ml = build_mission(inst) if mission is None else mission
    safety = None if architecture == "ml" else _safety_layer(inst, architecture)
    use_s2m = bool(safety is not None and safety.config.use_s2m)

    interventions = {k: 0 for k in INTERVENTION_LEVELS}
    branches = {k: 0 for k in BRANCHES}
    rows: dict[str, list] | None = {k: [] for k in TRACE_FIELDS} if trace else None
    frames: list | None = [] if render else None
    ml_faults = 0
    overridden = passed_through = 0
    braked = False
    last_control = Control()
    end_reason = "timeout"
    n_max = int(math.ceil(sc.sim.timeout_s / sc.sim.dt_s))
    level, branch = "none", "accepted"
    end_when_passed, passed_margin = sc.sim.end_when_passed, sc.sim.passed_margin_m
    delivery = _FrameDelivery(sc.sim.frame_delivery_delay_s)
    timing["setup"] = clock() - wall0

    for _ in range(n_max):
        t = world.t_s
        # last tick's frame is done with: dropping it first lets the simulator reuse its arrays
        cloud = obs = recompute = None
        t0 = clock()
        cloud = world.lidar_frame() if safety is not None and world.lidar_due else None
        cloud = delivery.pass_on(t, cloud)
        t1 = clock()
        obs = world.observe(cloud)
        ego = obs.ego
        t2 = clock()
        try:
            proposal = ml.step(obs)
            if not isinstance(proposal, Proposal):
                raise TypeError(f"ML layer returned {type(proposal).__name__}, not a Proposal")
        except Exception:  # any ML-layer failure is a fault handled like a missing proposal
            proposal = None
            ml_faults += 1
        t3 = clock()
        timing["lidar"] += t1 - t0
        timing["world"] += t2 - t1
        timing["mission"] += t3 - t2

        unseen = critical = 0
        cap = math.inf
        if safety is None:
            control = proposal.control if proposal is not None else last_control
            level, branch = "none", "accepted"
            interventions["none"] += 1
        else:
            recompute = None
            if use_s2m:
                def recompute(g, _obs=obs):
                    try:
                        return ml.recompute(_obs, g)
                    except Exception:  # a crashing planner has no plan
                        return None
            step = safety.step(t, cloud, ego, proposal, recompute)
            control, level, branch = step.control, step.level, step.branch
            interventions[level] += 1
            if "speed_cap" in step.interventions:
                interventions["speed_cap"] += 1
            branches[branch] += 1
            unseen, critical, cap = len(step.unseen), len(step.critical), step.speed_cap_mps
            if level == "brake":
                braked = True
        if proposal is not None and control == proposal.control:
            passed_through += 1
        elif safety is not None:
            overridden += 1
        last_control = control
        t4 = clock()
        timing["safety"] += t4 - t3

        if frames is not None and world.tick % sc.sim.render_every == 0:
            frames.append(world.render(color=LEVEL_COLORS.get(level)))
        t5 = clock()
        timing["render"] += t5 - t4
        if rows is not None or on_tick is not None:
            row = {
                "t": round(t, 6), "x": ego.x_m, "y": ego.y_m, "heading": ego.heading_rad, "speed": ego.speed_mps,
                "accel": ego.accel_mps2, "throttle": control.throttle, "brake": control.brake, "steer": control.steer,
                "level": level, "branch": branch, "distance_to_obstacle": world.distance_to_obstacles(),
                "lane": ego.lane_index, "ml_ok": proposal is not None, "unseen": unseen, "critical": critical,
                "speed_cap": cap,
            }
            if rows is not None:
                for k in TRACE_FIELDS:
                    rows[k].append(row[k])
            if on_tick is not None:
                on_tick(row)
        t6 = clock()
        timing["trace"] += t6 - t5

        world.apply(control)
        info = world.step()
        timing["world"] += clock() - t6
        if info.collided_ids:
            end_reason = "collision"
            break
        if info.route_completed:
            end_reason = "completed"
            break
        if braked and world.ego.speed < sc.sim.standstill_speed_mps:
            end_reason = "stopped"
            break
        if end_when_passed and world.obstacles_passed(passed_margin):
            end_reason = "passed"
            break

    if frames is not None:
        frames.append(world.render(color=LEVEL_COLORS.get(level)))
    occurred = {k: interventions[k] > 0 for k in INTERVENTION_LEVELS}
    params = episode_params(inst)
    for i, o in enumerate(inst.obstacles):  # worst-case first detection: the frame that first showed it
        if o.reveal_distance_m is not None:
            seen = world.first_frame_seen.get(o.object_id)
            params[f"obstacle{i}_first_frame_t_s"] = None if seen is None else round(seen[0], 6)
            params[f"obstacle{i}_first_frame_distance_m"] = None if seen is None else round(seen[1], 6)
    return EpisodeResult(
        experiment=sc.experiment, architecture=architecture, seed=int(seed),
        collided=world.n_collisions > 0, n_collisions=int(world.n_collisions),
        completed=end_reason == "completed", time_s=float(world.t_s), end_reason=end_reason,
        interventions=interventions, branches=branches if safety is not None else {k: 0 for k in BRANCHES},
        params=params, trace=rows, frames=frames, occurred=occurred, ml_faults=ml_faults,
        wall_s=time.perf_counter() - wall0, timing_s=timing,
        control_overridden=overridden, control_passed_through=passed_through,
        stop_gap_m=world.distance_to_obstacles(),
    )


__all__ = [
    "ARCHITECTURES", "BRANCHES", "END_REASONS", "EpisodeResult", "INTERVENTION_LEVELS", "RunnerError",
    "TRACE_FIELDS", "build_mission", "episode_params", "record_nominal", "run_episode", "stack_config",
]
