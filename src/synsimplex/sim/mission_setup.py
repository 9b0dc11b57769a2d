"""The ML layer of an episode (paper §Fault Injection; docs/simulator.md): the reference stack
configured for the sampled scene, wrapped in the scenario's fault injector, and the nominal
record the replay fault replays (:class:`NominalRecorder`, :func:`record_nominal`).
"""

from __future__ import annotations

import functools
import math
from typing import Sequence

from synsimplex.mission.faults import CrashAfter, DecoyDetections, DropDetections, RecordedProposal, ReplayFault
from synsimplex.mission.stack import ReferenceStack, merge_config, stack_config_for_vehicle
from synsimplex.mission.types import MissionLayer
from synsimplex.sim.scenario_config import ScenarioConfig, ScenarioInstance
from synsimplex.sim.world import World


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
