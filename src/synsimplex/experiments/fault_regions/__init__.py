"""The fault-regions study: the paper's Venn figure of ML fault regions measured in closed loop
(paper §Application to AVs, "ML Layer to Safety Layer Communication", Fig. "ML fault regions";
Theorems 2 and 4; docs/beyond-the-paper.md).

Regions (the paper's numbering):

* **r1** — obstacle-detection fault only: the ML layer misses the obstacle (the paper's replay
  injection: obstacle-free nominal actions replayed with the obstacle present); lanes correct.
  Inside the guarantee: PS and SS must never collide.
* **r3** — lane-detection fault only: the ML layer detects the obstacle (a live reference stack,
  obstacle detector correct) but its lane estimate is wrong (:class:`LaneFault`).
* **r2** — both: the obstacle is missed (replay) *and* the lanes are wrong.

A lane fault is a rigid error of the lane estimate in the ego frame (:class:`LaneFault`):
``shift`` (all boundaries offset laterally by a fraction of the lane width), ``drift`` (the offset
grows linearly from an onset time up to a maximum) or ``heading`` (the boundaries rotated about the
ego, so the error grows with distance). It reaches the consumers named in ``channels``:

* ``"m2s"`` — the lanes the ML layer exposes (``Proposal.lanes``), i.e. the SS safety layer's zone
  classification (the fault graph's B → D_S edge, f3);
* ``"planner"`` — the ML planner's lane semantics: in which lane it believes each object is, so
  which object it follows or brakes for and whether a lane change is clear (the edge B → A, f1).

The ML layer's low-level lane keeping is *not* affected: its path stays on the true lane centre (as
a stack whose waypoints come from another head than its lane output, e.g. TransFuser++). A lane
fault that also drove the lane keeping would steer the ego off its lane or off the road, which the
simulator does not score (there is no road-edge collision) — that study would measure nothing.
The planner channel is realised exactly: planning with the faulty lanes T(L) and the true objects
O is the same as planning with the true lanes L and the objects T⁻¹(O) (T rigid), so the stack is
given T⁻¹ of its objects (and of the S2M keep-outs) and its path stays in the true geometry; the
detections it exposes are mapped back by T (they are correct: the obstacle is detected).

Scenes: ``examples/scenarios/region_exp1.yaml`` (in-lane parked vehicle) and ``region_exp2.yaml``
(near-lane parked vehicle), both with every premise of the guarantee true for the scene (LiDAR at
10 Hz, speeds ≤ v_max_safe, obstacles ≥ h_min and ≥ 1.8 m wide). Each (experiment, region,
lane-fault kind) cell runs the same seeds for every architecture (``ml``, ``ps``, ``ss-m2s``,
``ss``), so the architectures face identical scenes and identical faults. The tasks go through
:func:`synsimplex.experiments.campaign.run_many` (process pool, resumable).

Reported per cell and architecture: collisions k of n runs with the Wilson 95 % interval, RCR,
and whether the ordering PS ≤ SS ≤ ML of Theorem 4 holds for the measured collision counts.

Ablation ``ss-m2s-zones`` (region 2 only by default): SS(M2S) with the paper's lane zoning alone.
The project's safety layer also promotes a critical zone-2/3 obstacle to zone 1 when the ML plan
being verified sweeps it (``SafetyLayer._promote_entered``, docs/safety.md "Zones"); the ablation
switches that rule off (:class:`ZonesOnlySafetyLayer`) to measure what the lane fault does to the
zoning by itself. It is a measurement device, not an architecture to deploy.
"""

from synsimplex.experiments.fault_regions.cells import (
    ARCH_LABELS,
    REGION_LABELS,
    REGION_SCENARIOS,
    REGIONS,
    STUDY_ARCHITECTURES,
    ZONES_ONLY,
    _arch_key,
    _cell_sort_key,
    cell_name,
    parse_cell,
)
from synsimplex.experiments.fault_regions.lane_faults import (
    LANE_CHANNELS,
    LANE_FAULT_KINDS,
    FaultyLaneDetector,
    LaneFault,
    LaneFaultModel,
    LaneFaultStack,
)
from synsimplex.experiments.fault_regions.stats import StudyError, _truthy, ordering_check, rate_cell, wilson_interval
from synsimplex.experiments.fault_regions.study import (
    RegionsStudy,
    build_region_mission,
    reproduce_command,
    run_region_episode,
    run_region_task,
    task_architecture,
    zones_only_layer_class,
)
from synsimplex.experiments.fault_regions.summary import regions_table_md, summarize_regions, write_regions_report

__all__ = [
    "FaultyLaneDetector", "LANE_CHANNELS", "LANE_FAULT_KINDS", "LaneFault", "LaneFaultModel", "LaneFaultStack",
    "REGIONS", "REGION_LABELS", "REGION_SCENARIOS", "RegionsStudy", "STUDY_ARCHITECTURES", "StudyError",
    "build_region_mission", "cell_name", "ordering_check", "parse_cell", "rate_cell", "regions_table_md",
    "reproduce_command", "run_region_episode", "run_region_task", "summarize_regions", "wilson_interval",
    "write_regions_report",
]
