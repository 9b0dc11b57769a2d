"""The AV safety layer (paper §Application to AVs; docs/design.md "Safety layer"; docs/safety.md).

* :mod:`.envelope` — braking distance D_b, adjust(d), criticality, speed cap, Ver(x, plan).
* :mod:`.coverage` — projection coverage of verified obstacles by ML detections.
* :mod:`.zones` — zone policies: Perception Simplex (all zone 1), lanes (M2S).
* :mod:`.config` — :class:`SafetyConfig` (frozen, validated) and the architecture flags.
* :mod:`.tracking` — the stored LiDAR frame, its transform to the current ego frame, TrackedObstacle.
* :mod:`.keep_out` — keep-out polygons and their polylines (S2M guardrails).
* :mod:`.response` — zone responses, a_safe proposals, the speed governor.
* :mod:`.verification` — Ver as the layer runs it every tick (keep-outs, shared sweeps, S2M call).
* :mod:`.layer` — :class:`SafetyLayer`: the tick as named stages (sense, deadline, proposal
  check, assess, decide, finish).
"""

from synsimplex.safety.coverage import coverage, is_seen
from synsimplex.safety.envelope import (
    PlanCheck,
    adjust_distance,
    braking_distance,
    is_critical,
    speed_cap,
    stopping_horizon_m,
    verify_plan,
)
from synsimplex.safety.layer import (
    SAFETY_ARCHITECTURES,
    LayerState,
    SafetyConfig,
    SafetyConfigError,
    SafetyLayer,
    SafetyStep,
    TrackedObstacle,
)
from synsimplex.safety.zones import (
    ZONE_RESPONSE,
    LaneZones,
    PerceptionSimplexZones,
    ZoneAssignment,
    ZonePolicy,
)

__all__ = [
    "LaneZones",
    "LayerState",
    "PerceptionSimplexZones",
    "PlanCheck",
    "SAFETY_ARCHITECTURES",
    "SafetyConfig",
    "SafetyConfigError",
    "SafetyLayer",
    "SafetyStep",
    "TrackedObstacle",
    "ZONE_RESPONSE",
    "ZoneAssignment",
    "ZonePolicy",
    "adjust_distance",
    "braking_distance",
    "coverage",
    "is_critical",
    "is_seen",
    "speed_cap",
    "stopping_horizon_m",
    "verify_plan",
]
