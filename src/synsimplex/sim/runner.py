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

The stages (in the manner of highway-env's ``AbstractEnv.step`` hooks) are the methods of
:class:`Episode`: build (``Episode(...)``: scene, world, ML layer, safety layer) → per tick
:meth:`~Episode.sense` (frame, delivery, observation) → :meth:`~Episode.propose` (ML layer, faults
caught) → :meth:`~Episode.decide` (safety layer or pass-through, the counters) →
:meth:`~Episode.record` (frame, trace row) → :meth:`~Episode.advance` (actuate, world step, end
reason) → :meth:`~Episode.finish` (the :class:`EpisodeResult`). :func:`run_episode` runs them.

The ML layer and its faults are built in :mod:`synsimplex.sim.mission_setup`, the result type and
the counted names live in :mod:`synsimplex.sim.episode_result`; both are re-exported here.

The replay fault needs the nominal run: :func:`record_nominal` drives the reference stack in the same
sampled scene without obstacles until shortly after its route end (cached per scenario and seed).
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass
from typing import Any, Callable

from synsimplex.errors import Error
from synsimplex.mission.types import Control, MissionLayer, Observation, Proposal
from synsimplex.sim.episode_result import (
    BRANCHES,
    END_REASONS,
    INTERVENTION_LEVELS,
    TRACE_FIELDS,
    EpisodeResult,
    episode_params,
)
from synsimplex.sim.mission_setup import (  # noqa: F401  (re-exported: their home before the split)
    RECORD_PAST_ROUTE_END_S,
    NominalRecorder,
    _fault_object_ids,
    _faulted_mission,
    _recorder_cached,
    build_mission,
    record_nominal,
    stack_config,
)
from synsimplex.sim.scenarios import ARCHITECTURES, ScenarioConfig, ScenarioInstance
from synsimplex.sim.world import World

LEVEL_COLORS: dict[str, tuple[int, int, int]] = {
    "none": (50, 200, 0), "throttle_release": (255, 165, 0), "brake": (220, 30, 30)}
#: the parts of an episode's wall time, s (EpisodeResult.timing_s)
TIMING_PARTS: tuple[str, ...] = ("setup", "lidar", "world", "mission", "safety", "trace", "render")


class RunnerError(Error, ValueError):
    """Bad arguments to :func:`run_episode`; the message names the argument and the value."""


# --------------------------------------------------------------------------------------------
# the safety layer and the frame delivery
# --------------------------------------------------------------------------------------------
def _safety_layer(instance: ScenarioInstance, architecture: str):
    from synsimplex.safety.layer import SafetyConfig

    config = SafetyConfig.for_architecture(architecture, **instance.scenario.safety_overrides())
    mutated = tuple(sorted(instance.scenario.mutation.detector_changes().items()))
    layer = _cached_layer(instance.world_config.lidar.spec, config, mutated)
    layer.reset()
    return layer


class _MutatedDetector:
    """A mutation switch (scenario ``mutation.detector_*``): runs a detector with other settings
    while reporting the stated (default) DetectorConfig, from which the layer derives its
    guarantee — a degraded detector behind an unchanged claim (experiments/boundary.py MUTANTS)."""

    def __init__(self, spec, changes: tuple) -> None:
        from dataclasses import replace

        from synsimplex.lidar.pipeline import DetectorConfig, LidarDetector

        self.config = DetectorConfig()
        self._running = LidarDetector(spec, replace(self.config, **dict(changes)))

    def detect(self, cloud):
        return self._running.detect(cloud)


@functools.lru_cache(maxsize=16)
def _cached_layer(spec, config, mutated_detector: tuple = ()):
    """One SafetyLayer per (spec, config, detector mutation) and process, reset per episode: its
    v_max_safe (an exact detectability analysis, ~0.1-0.3 s) is then computed once, not once per
    episode."""
    from synsimplex.safety.layer import SafetyLayer

    kw = {"detector": _MutatedDetector(spec, mutated_detector)} if mutated_detector else {}
    # simulated time: the detector's processing time is not measured (it is not the vehicle's)
    return SafetyLayer(spec, config, clock=None, **kw)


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



# --------------------------------------------------------------------------------------------
# the episode, stage by stage
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TickDecision:
    """What :meth:`Episode.decide` settled for one tick: the command applied, the safety layer's
    response ``level`` and Algorithm 1 ``branch`` (``"none"`` / ``"accepted"`` under ``ml``), the
    unseen and critical obstacle counts and the speed cap, m/s (inf without a safety layer)."""

    control: Control
    level: str = "none"
    branch: str = "accepted"
    unseen: int = 0
    critical: int = 0
    speed_cap_mps: float = math.inf


class Episode:
    """One episode: built by the constructor, run tick by tick by :meth:`run` (the stages in the
    module docstring; each can be called alone, e.g. in a test).

    Args: as :func:`run_episode` (validated there).
    """

    def __init__(self, scenario: ScenarioConfig, architecture: str, seed: int, *, trace: bool = True,
                 render: bool = False, mission: MissionLayer | None = None,
                 on_tick: Callable[[dict], None] | None = None, on_step: Callable[..., None] | None = None) -> None:
        self.wall0 = time.perf_counter()
        self.timing = {k: 0.0 for k in TIMING_PARTS}
        self.architecture, self.seed, self.on_tick = architecture, int(seed), on_tick
        # issue 20: on_step(layer, t_s, ego, proposal, SafetyStep) after each safety-layer step (a monitor)
        self.on_step = on_step
        self.instance = inst = scenario.sample(seed)
        self.sim = inst.scenario.sim
        self.world = World(inst.world_config, inst.obstacles, ego_lane=inst.scenario.ego.lane,
                           initial_speed_mps=inst.initial_speed_mps, seed=inst.world_seed)
        self.ml = build_mission(inst) if mission is None else mission
        self.safety = None if architecture == "ml" else _safety_layer(inst, architecture)
        self.use_s2m = bool(self.safety is not None and self.safety.config.use_s2m)
        self.delivery = _FrameDelivery(self.sim.frame_delivery_delay_s)
        self.interventions = {k: 0 for k in INTERVENTION_LEVELS}
        self.branches = {k: 0 for k in BRANCHES}
        self.rows: dict[str, list] | None = {k: [] for k in TRACE_FIELDS} if trace else None
        self.frames: list | None = [] if render else None
        self.ml_faults = self.overridden = self.passed_through = 0
        self.braked = False  # a brake-level intervention happened (the "stopped" end needs one)
        self.max_speed_mps = float(inst.initial_speed_mps)  # the fastest tick end driven (in_envelope, issue 18)
        self.last_control = Control()
        self.level = "none"  # the last tick's response level (colours the final frame)
        self.timing["setup"] = time.perf_counter() - self.wall0

    @property
    def n_ticks_max(self) -> int:
        """Control ticks until ``sim.timeout_s``."""
        return int(math.ceil(self.sim.timeout_s / self.sim.dt_s))

    def run(self) -> EpisodeResult:
        """Every tick until an end reason (or the timeout), then :meth:`finish`."""
        end_reason = "timeout"
        for _ in range(self.n_ticks_max):
            reason = self.tick()
            if reason is not None:
                end_reason = reason
                break
        return self.finish(end_reason)

    def tick(self) -> str | None:
        """One control tick: sense → propose → decide → record → advance; the end reason or None.
        The tick's frame and observation are dropped on return, so the ray-caster can reuse
        their arrays for the next frame."""
        t = self.world.t_s
        cloud, obs = self.sense(t)
        proposal = self.propose(obs)
        decision = self.decide(t, cloud, obs, proposal)
        self.record(t, obs, proposal, decision)
        return self.advance(decision.control)

    def sense(self, t_s: float) -> tuple[Any, Observation]:
        """The LiDAR frame handed to the safety layer at ``t_s`` (ray-cast when due, only when a
        safety layer runs; after the delivery delay) and the world observed with it."""
        clock = time.perf_counter
        t0 = clock()
        cloud = self.world.lidar_frame() if self.safety is not None and self.world.lidar_due else None
        cloud = self.delivery.pass_on(t_s, cloud)
        t1 = clock()
        obs = self.world.observe(cloud)
        self.timing["lidar"] += t1 - t0
        self.timing["world"] += clock() - t1
        return cloud, obs

    def propose(self, obs: Observation) -> Proposal | None:
        """The ML layer's proposal, or None (counted in ``ml_faults``) when it raised or returned
        anything that is not a :class:`Proposal`."""
        t0 = time.perf_counter()
        try:
            proposal = self.ml.step(obs)
            if not isinstance(proposal, Proposal):
                raise TypeError(f"ML layer returned {type(proposal).__name__}, not a Proposal")
        except Exception:  # any ML-layer failure is a fault handled like a missing proposal
            proposal = None
            self.ml_faults += 1
        self.timing["mission"] += time.perf_counter() - t0
        return proposal

    def decide(self, t_s: float, cloud: Any, obs: Observation, proposal: Proposal | None) -> TickDecision:
        """The command of this tick: the ML layer's own under ``ml`` (the previous one held after
        an ML fault), else ``SafetyLayer.step``; counts levels, branches and real overrides."""
        t0 = time.perf_counter()
        if self.safety is None:
            decision = TickDecision(control=proposal.control if proposal is not None else self.last_control)
            self.interventions["none"] += 1
        else:
            decision = self._safety_step(t_s, cloud, obs, proposal)
        if proposal is not None and decision.control == proposal.control:
            self.passed_through += 1
        elif self.safety is not None:
            self.overridden += 1
        self.last_control = decision.control
        self.level = decision.level
        self.timing["safety"] += time.perf_counter() - t0
        return decision

    def _safety_step(self, t_s: float, cloud: Any, obs: Observation, proposal: Proposal | None) -> TickDecision:
        """``SafetyLayer.step`` with, for the S2M architectures, the ML layer's recompute (a
        raising planner has no plan), and its counters."""
        recompute = None
        if self.use_s2m:
            ml = self.ml

            def recompute(g, _obs=obs):
                try:
                    return ml.recompute(_obs, g)
                except Exception:  # a crashing planner has no plan
                    return None
        step = self.safety.step(t_s, cloud, obs.ego, proposal, recompute)
        if self.on_step is not None:
            self.on_step(self.safety, t_s, obs.ego, proposal, step)
        self.interventions[step.level] += 1
        if "speed_cap" in step.interventions:
            self.interventions["speed_cap"] += 1
        self.branches[step.branch] += 1
        if step.level == "brake":
            self.braked = True
        return TickDecision(control=step.control, level=step.level, branch=step.branch, unseen=len(step.unseen),
                            critical=len(step.critical), speed_cap_mps=step.speed_cap_mps)

    def record(self, t_s: float, obs: Observation, proposal: Proposal | None, decision: TickDecision) -> None:
        """A rendered frame every ``sim.render_every`` ticks (with ``render``) and the trace row
        (kept with ``trace``, handed to ``on_tick``)."""
        clock = time.perf_counter
        t0 = clock()
        if self.frames is not None and self.world.tick % self.sim.render_every == 0:
            self.frames.append(self.world.render(color=LEVEL_COLORS.get(decision.level)))
        t1 = clock()
        self.timing["render"] += t1 - t0
        if self.rows is not None or self.on_tick is not None:
            row = self.trace_row(t_s, obs, proposal, decision)
            if self.rows is not None:
                for k in TRACE_FIELDS:
                    self.rows[k].append(row[k])
            if self.on_tick is not None:
                self.on_tick(row)
        self.timing["trace"] += clock() - t1

    def trace_row(self, t_s: float, obs: Observation, proposal: Proposal | None, decision: TickDecision) -> dict:
        """One tick's :data:`TRACE_FIELDS` (the ego as observed at the tick start)."""
        ego, control = obs.ego, decision.control
        return {
            "t": round(t_s, 6), "x": ego.x_m, "y": ego.y_m, "heading": ego.heading_rad, "speed": ego.speed_mps,
            "accel": ego.accel_mps2, "throttle": control.throttle, "brake": control.brake, "steer": control.steer,
            "level": decision.level, "branch": decision.branch,
            "distance_to_obstacle": self.world.distance_to_obstacles(), "lane": ego.lane_index,
            "ml_ok": proposal is not None, "unseen": decision.unseen, "critical": decision.critical,
            "speed_cap": decision.speed_cap_mps,
        }

    def advance(self, control: Control) -> str | None:
        """Apply ``control``, step the world and return the end reason this tick gives, or None:
        ``collision``, ``completed``, ``stopped`` (standstill after a brake-level intervention),
        ``passed`` (``sim.end_when_passed``), checked in this order."""
        t0 = time.perf_counter()
        world = self.world
        world.apply(control)
        info = world.step()
        self.max_speed_mps = max(self.max_speed_mps, float(world.ego.speed))
        self.timing["world"] += time.perf_counter() - t0
        if info.collided_ids:
            return "collision"
        if info.route_completed:
            return "completed"
        if self.braked and world.ego.speed < self.sim.standstill_speed_mps:
            return "stopped"
        if self.sim.end_when_passed and world.obstacles_passed(self.sim.passed_margin_m):
            return "passed"
        return None

    def finish(self, end_reason: str) -> EpisodeResult:
        """The :class:`EpisodeResult` (a last frame with ``render``; the first frames that showed
        the hidden obstacles in ``params``)."""
        world, inst = self.world, self.instance
        if self.frames is not None:
            self.frames.append(world.render(color=LEVEL_COLORS.get(self.level)))
        params = episode_params(inst, max_speed_driven_mps=self.max_speed_mps)
        for i, o in enumerate(inst.obstacles):  # worst-case first detection: the frame that first showed it
            if o.reveal_distance_m is not None:
                seen = world.first_frame_seen.get(o.object_id)
                params[f"obstacle{i}_first_frame_t_s"] = None if seen is None else round(seen[0], 6)
                params[f"obstacle{i}_first_frame_distance_m"] = None if seen is None else round(seen[1], 6)
        return EpisodeResult(
            experiment=inst.scenario.experiment, architecture=self.architecture, seed=self.seed,
            collided=world.n_collisions > 0, n_collisions=int(world.n_collisions),
            completed=end_reason == "completed", time_s=float(world.t_s), end_reason=end_reason,
            interventions=self.interventions,
            branches=self.branches if self.safety is not None else {k: 0 for k in BRANCHES},
            params=params, trace=self.rows, frames=self.frames,
            occurred={k: self.interventions[k] > 0 for k in INTERVENTION_LEVELS}, ml_faults=self.ml_faults,
            wall_s=time.perf_counter() - self.wall0, timing_s=self.timing,
            control_overridden=self.overridden, control_passed_through=self.passed_through,
            stop_gap_m=world.distance_to_obstacles(), max_speed_mps=self.max_speed_mps,
        )


def run_episode(scenario: ScenarioConfig, architecture: str, seed: int, *, trace: bool = True,
                render: bool = False, mission: MissionLayer | None = None,
                on_tick: Callable[[dict], None] | None = None,
                on_step: Callable[..., None] | None = None) -> EpisodeResult:
    """Run one episode (see the module docstring for the protocol and :class:`Episode` for the stages).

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
        on_step: called as ``on_step(layer, t_s, ego, proposal, step)`` after each safety-layer
            step (not under ``ml``): a requirement monitor reading the layer's verdict (issue 20,
            experiments/search/soundness.py); it must not change them.
    """
    if architecture not in ARCHITECTURES:
        raise RunnerError(f"architecture must be one of {', '.join(ARCHITECTURES)}, got {architecture!r}")
    if not isinstance(scenario, ScenarioConfig):
        raise RunnerError(f"scenario must be a ScenarioConfig (use load_scenario), got {type(scenario).__name__}")
    return Episode(scenario, architecture, seed, trace=trace, render=render, mission=mission, on_tick=on_tick,
                   on_step=on_step).run()


__all__ = [
    "ARCHITECTURES", "BRANCHES", "END_REASONS", "Episode", "EpisodeResult", "INTERVENTION_LEVELS", "RunnerError",
    "TRACE_FIELDS", "TickDecision", "build_mission", "episode_params", "record_nominal", "run_episode",
    "stack_config",
]
