"""Running the fault-regions study: the ML layer of each region (:func:`build_region_mission`), the
zones-only ablation, the study's tasks (:class:`RegionsStudy`) and the episode function
(:func:`run_region_task`, for :func:`synsimplex.experiments.campaign.run_many`)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping

from synsimplex.experiments.campaign import EpisodeTask, finish_record, fingerprint, resolved_fingerprint
from synsimplex.experiments.fault_regions.cells import REGION_SCENARIOS, REGIONS, STUDY_ARCHITECTURES, ZONES_ONLY, cell_name
from synsimplex.experiments.fault_regions.lane_faults import (LANE_CHANNELS, LANE_FAULT_KINDS, FaultyLaneDetector,
                                                              LaneFault, LaneFaultModel, LaneFaultStack)
from synsimplex.experiments.fault_regions.stats import StudyError
from synsimplex.mission.types import MissionLayer


def build_region_mission(instance: Any, region: str, fault: LaneFault | None) -> MissionLayer | None:
    """The ML layer of one region episode (``None`` = the runner's own: the scenario's replay fault).

    Built from :func:`synsimplex.sim.runner.build_mission`, so each region shares everything else
    with the runner's own set-up (e.g. how a replayed ML layer answers S2M requests):

    * r1: ``None`` (replay of the obstacle-free actions, correct lanes — the paper's Exp 1/2 set-up);
    * r3: the scene's nominal ML layer (fault type ``none``: it detects the obstacle) wrapped in
      :class:`LaneFaultStack`;
    * r2: the scene's :class:`~synsimplex.mission.faults.ReplayFault` with its re-estimated lanes
      made faulty (m2s channel) and its live replanning stack, if any, wrapped in
      :class:`LaneFaultStack`.
    """
    from synsimplex.mission.faults import ReplayFault
    from synsimplex.sim.runner import build_mission

    if region not in REGIONS:
        raise StudyError(f"region must be one of {', '.join(REGIONS)}, got {region!r}")
    if region == "r1":
        if fault is not None:
            raise StudyError("region r1 has no lane fault (lanes correct); got one")
        return None
    if fault is None:
        raise StudyError(f"region {region} needs a lane fault")
    sc = instance.scenario
    if region == "r3":
        nominal = sc.model_copy(update={"fault": sc.fault.model_copy(update={"type": "none"})})
        return LaneFaultStack(build_mission(replace(instance, scenario=nominal)), fault)
    mission = build_mission(instance)
    if not isinstance(mission, ReplayFault):
        raise StudyError(f"region r2 needs a scenario with fault.type 'replay', got {sc.fault.type!r} ({sc.name})")
    if "m2s" in fault.channels:
        mission.lane_detector = FaultyLaneDetector(mission.lane_detector, fault)
    if mission.live is not None:
        mission.live = LaneFaultStack(mission.live, fault)
    return mission


# ----------------------------------------------------------------------------------------------
# the zones-only ablation
# ----------------------------------------------------------------------------------------------
def zones_only_layer_class() -> type:
    """:class:`~synsimplex.safety.layer.SafetyLayer` with the plan-path promotion switched off
    (the paper's M2S zoning alone); StudyError if the safety layer no longer has that rule."""
    from synsimplex.safety.layer import SafetyLayer

    if not callable(getattr(SafetyLayer, "_promote_entered", None)):
        raise StudyError("the zones-only ablation needs SafetyLayer._promote_entered (the plan-path promotion rule); "
                         "the safety layer no longer has it")

    class ZonesOnlySafetyLayer(SafetyLayer):
        """SS(M2S) zones from the ML lanes only: a critical zone-2/3 obstacle stays zone 2/3 even
        when the ML plan drives into it (ablation of the fault-regions study)."""

        def _promote_entered(self, tracked, zones, idx_unseen, proposal, ego):  # noqa: D401 - rule off
            return tracked, zones

    return ZonesOnlySafetyLayer


_ZONES_ONLY_LAYERS: dict[Any, Any] = {}


def _zones_only_safety_layer(instance: Any, architecture: str) -> Any:
    """Stand-in for the runner's safety-layer factory during an ablation episode (one layer per
    spec and config and process, reset per episode, as the runner does)."""
    from synsimplex.safety.layer import SafetyConfig

    if architecture != "ss-m2s":
        raise StudyError(f"the zones-only ablation runs as ss-m2s, got {architecture!r}")
    config = SafetyConfig.for_architecture("ss-m2s", **instance.scenario.safety_overrides())
    key = (instance.world_config.lidar.spec, config)
    if key not in _ZONES_ONLY_LAYERS:
        # simulated time, as the runner's own layer: a wall clock here made the ablation's figures
        # depend on machine load (a slow tick measured as a stale frame; issue 21)
        _ZONES_ONLY_LAYERS[key] = zones_only_layer_class()(instance.world_config.lidar.spec, config, clock=None)
    layer = _ZONES_ONLY_LAYERS[key]
    layer.reset()
    return layer


def _run_episode_zones_only(config: Any, seed: int, mission: Any) -> Any:
    """run_episode as ss-m2s with the zones-only layer in place of the runner's own."""
    from unittest import mock

    from synsimplex.sim import runner

    if not callable(getattr(runner, "_safety_layer", None)):
        raise StudyError("the zones-only ablation needs synsimplex.sim.runner._safety_layer (the runner's "
                         "safety-layer factory); the runner no longer has it")
    zones_only_layer_class()  # fail early and clearly if the rule is gone
    with mock.patch.object(runner, "_safety_layer", _zones_only_safety_layer):
        return runner.run_episode(config, "ss-m2s", seed, trace=True, mission=mission)


@dataclass(frozen=True)
class RegionsStudy:
    """What ``synsimplex study regions`` runs.

    Attributes:
        runs: seeds per cell (``seed … seed + runs − 1``).
        seed: first seed.
        experiments: experiment keys of :data:`REGION_SCENARIOS`.
        regions: regions to run.
        kinds: lane-fault kinds for r2 / r3 (one cell each).
        architectures: architectures per cell.
        model: the lane-fault distributions.
        scenarios: experiment → scenario name or YAML path.
        ablation_regions: regions whose cells also run the zones-only ablation (:data:`ZONES_ONLY`).
    """

    runs: int = 30
    seed: int = 0
    experiments: tuple[str, ...] = ("exp1", "exp2")
    regions: tuple[str, ...] = REGIONS
    kinds: tuple[str, ...] = LANE_FAULT_KINDS
    architectures: tuple[str, ...] = STUDY_ARCHITECTURES
    model: LaneFaultModel = field(default_factory=LaneFaultModel)
    scenarios: Mapping[str, str] = field(default_factory=lambda: dict(REGION_SCENARIOS))
    ablation_regions: tuple[str, ...] = ("r2",)

    def __post_init__(self) -> None:
        from synsimplex.sim.runner import ARCHITECTURES

        if isinstance(self.runs, bool) or not isinstance(self.runs, int) or self.runs < 1:
            raise StudyError(f"runs must be an integer >= 1, got {self.runs!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise StudyError(f"seed must be an integer >= 0, got {self.seed!r}")
        for name, values, allowed in (("experiments", self.experiments, tuple(self.scenarios)),
                                      ("regions", self.regions, REGIONS),
                                      ("kinds", self.kinds, LANE_FAULT_KINDS),
                                      ("architectures", self.architectures, ARCHITECTURES)):
            vals = tuple(values)
            bad = [v for v in vals if v not in allowed]
            if bad or len(set(vals)) != len(vals) or (not vals and name != "kinds"):
                raise StudyError(f"{name} must be distinct values of {', '.join(allowed)}, got {list(values)!r}")
        bad = [r for r in self.ablation_regions if r not in REGIONS]
        if bad:
            raise StudyError(f"ablation_regions must be values of {', '.join(REGIONS)}, got {list(self.ablation_regions)!r}")
        if not self.kinds and any(r in ("r2", "r3") for r in self.regions):
            raise StudyError("kinds must not be empty when regions r2 or r3 are run")

    def cells(self) -> list[tuple[str, str, str | None]]:
        """(experiment, region, kind) of every cell, in report order."""
        out = []
        for exp in self.experiments:
            for region in self.regions:
                for kind in ((None,) if region == "r1" else self.kinds):
                    out.append((exp, region, kind))
        return out

    def tasks(self) -> list[EpisodeTask]:
        """All episode tasks, seed-major within a cell (the architectures of one seed run together)."""
        model_json = json.dumps(self.model.to_dict(), sort_keys=True)
        out = []
        resolved_of: dict[str, str] = {}
        for exp, region, kind in self.cells():
            scenario = self.scenarios[exp]
            if scenario not in resolved_of:
                try:
                    resolved_of[scenario] = resolved_fingerprint(scenario)  # covers the scenario file's text
                except (ValueError, OSError) as exc:
                    raise StudyError(f"scenario {scenario!r} of {exp}: {exc}") from None
            resolved = resolved_of[scenario]
            name = cell_name(exp, region, kind)
            for s in range(self.seed, self.seed + self.runs):
                fault = self.model.sample(kind, s) if kind else None
                fault_json = json.dumps(fault.to_dict(), sort_keys=True) if fault else ""
                digest = fingerprint(scenario, (), f"{resolved} regions {region} {fault_json} {model_json}")
                params = (("region", region), ("lane_fault_kind", kind or "none"), ("lane_fault", fault_json),
                          ("cell", name))
                for arch in self.architectures:
                    out.append(EpisodeTask(name, scenario, arch, s, (), digest, params=params))
                if region in self.ablation_regions:
                    out.append(EpisodeTask(name, scenario, "ss-m2s", s, (), fingerprint(digest, (), ZONES_ONLY),
                                           params=params + (("variant", ZONES_ONLY),)))
        return out


def task_architecture(task: EpisodeTask) -> str:
    """The architecture label of a task's record: its architecture, or :data:`ZONES_ONLY`."""
    return ZONES_ONLY if dict(task.params).get("variant") == ZONES_ONLY else task.architecture


def reproduce_command(task: EpisodeTask) -> str:
    """The command that re-runs one region episode and prints its record (the channels when they
    are not both)."""
    p = dict(task.params)
    chans = json.loads(p["lane_fault"]).get("channels") if p.get("lane_fault") else None
    extra = f" --channels {','.join(chans)}" if chans and tuple(chans) != LANE_CHANNELS else ""
    return f"synsimplex study regions --reproduce {task.experiment}/{task_architecture(task)}/{task.seed}{extra}"


def _first_critical(trace: Mapping[str, list] | None) -> dict:
    """Diagnostics from the trace: the response at the first tick with a critical unseen obstacle
    (brake = zone 1, throttle_release = zone 2, none = zone 3 or S2M accepted) and its time."""
    if not trace or not trace.get("critical"):
        return {"first_critical_t_s": None, "first_critical_level": None}
    for t, crit, level in zip(trace["t"], trace["critical"], trace["level"]):
        if crit:
            return {"first_critical_t_s": float(t), "first_critical_level": str(level)}
    return {"first_critical_t_s": None, "first_critical_level": None}


def run_region_episode(task: EpisodeTask, *, trace: bool = True) -> tuple[dict, Any]:
    """Run one region task in this process; returns ``(record, EpisodeResult)``."""
    from synsimplex.sim.runner import run_episode
    from synsimplex.sim.scenarios import load_scenario

    p = dict(task.params)
    region = p.get("region")
    fault = LaneFault.from_dict(json.loads(p["lane_fault"])) if p.get("lane_fault") else None
    config = load_scenario(task.scenario, dict(task.overrides) if task.overrides else None)
    instance = config.sample(task.seed)
    mission = build_region_mission(instance, region, fault)
    if p.get("variant") == ZONES_ONLY:
        result = _run_episode_zones_only(config, task.seed, mission)
    else:
        result = run_episode(config, task.architecture, task.seed, trace=True, mission=mission)
    record = dict(result.to_record())
    record["architecture"] = task_architecture(task)
    scene_in = bool(record.get("param_in_envelope"))
    record.update({
        "region": region,
        "cell": p.get("cell"),
        "lane_fault_kind": p.get("lane_fault_kind"),
        "lane_fault": fault.describe() if fault else "none",
        "lane_fault_channels": ",".join(fault.channels) if fault else "",
        "obstacle_fault": "missed (replay)" if region in ("r1", "r2") else "none (detected)",
        "param_fault": "replay" if region in ("r1", "r2") else "none",
        "param_scene_in_envelope": scene_in,
        # the guarantee covers region 1 only (paper Fig. "ML fault regions")
        "param_in_envelope": scene_in and region == "r1",
    })
    record.update(_first_critical(result.trace))
    if not trace:
        result.trace = None
    return record, result


def run_region_task(task: EpisodeTask, trace_dir: Path | None = None) -> dict:
    """:func:`~synsimplex.experiments.campaign.run_many` episode function of the regions study."""
    import time

    from synsimplex.experiments.campaign import atomic_write_text, finite_or_none, trace_payload

    t0 = time.perf_counter()
    record, result = run_region_episode(task, trace=trace_dir is not None)
    if trace_dir is not None and result.trace is not None:
        name = f"{task.experiment}-{task_architecture(task)}-{task.seed}.json"
        atomic_write_text(Path(trace_dir) / name, json.dumps(finite_or_none(trace_payload(task, result)), default=str))
        record["trace_file"] = name
    record = finish_record(task, record, time.perf_counter() - t0)
    record["architecture"] = task_architecture(task)
    record["command"] = reproduce_command(task)
    return record
