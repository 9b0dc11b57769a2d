"""The safety layer's per-tick types: :class:`SafetyStep` (its output, docs/interfaces.md),
:class:`LayerState` (Algorithm 1's x), the stages' shared :class:`Tick`, :class:`Assessment` and
:class:`Verdict`, and the validity checks of the tick's inputs (docs/safety.md "Fail-safes")."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

from synsimplex.core.actions import Decision
from synsimplex.safety.interface import Control, EgoState, Guardrails, Proposal
from synsimplex.safety.tracking import TrackedObstacle
from synsimplex.safety.zones import Level, ZoneAssignment
from synsimplex.validation import is_finite_real

Branch = Literal["accepted", "recomputed", "fallback"]


@dataclass(frozen=True, eq=False)
class SafetyStep:
    """The safety layer's output for one tick (docs/interfaces.md).

    Attributes:
        control: the command to apply.
        level: obstacle response applied: ``"none"``, ``"throttle_release"`` or ``"brake"``.
        branch: Algorithm 1's branch: ``"accepted"`` (ML control passes), ``"recomputed"``
            (S2M replanned), ``"fallback"`` (the safety layer overrode).
        proposal_used: the proposal whose control is applied (None on fallback).
        verified_obstacles: every verified obstacle, tracked into the current ego frame.
        unseen: those not covered by the ML detections.
        critical: unseen obstacles ahead within the braking zone.
        guardrails: the S2M guardrails sent this tick (None if none).
        decision: the core Decision (None when a fail-safe acted before Algorithm 1).
        reason: one line: why.
        interventions: kinds applied this tick: a subset of ``("throttle_release", "brake",
            "speed_cap")`` (empty = none); ``"speed_cap"`` is counted apart from the level.
        speed_capped: the speed cap limited the command.
        speed_cap_mps: the cap in force (inf = none), m/s.
        fault: the fail-safe that fired (``"lidar deadline"``, ``"no proposal"``, ...) or None.
        zones: the zone assignment of the unseen obstacles, in their order (None if none).
        timing_ms: wall time of ``detect`` and ``decide``, ms.
        override: the applied control differs from the ML layer's own control (a real override:
            a response, a speed cap, a recomputation or a fail-safe); False = the ML control
            passed through (issue 10: tables count the two apart).
    """

    control: Control
    level: Level
    branch: Branch
    proposal_used: Proposal | None
    verified_obstacles: tuple[TrackedObstacle, ...]
    unseen: tuple[TrackedObstacle, ...]
    critical: tuple[TrackedObstacle, ...]
    guardrails: Guardrails | None
    decision: Decision | None
    reason: str
    interventions: tuple[str, ...] = ()
    speed_capped: bool = False
    speed_cap_mps: float = math.inf
    fault: str | None = None
    zones: ZoneAssignment | None = None
    timing_ms: dict[str, float] = field(default_factory=dict)
    override: bool = True


@dataclass(frozen=True)
class LayerState:
    """The state x handed to Algorithm 1's callables (for logs and custom verifiers)."""

    t_s: float
    ego: EgoState
    unseen: tuple[TrackedObstacle, ...]
    critical: tuple[TrackedObstacle, ...]
    required_level: Level
    speed_cap_mps: float




@dataclass
class Tick:
    """What the stages of one tick share: its time, ego state and timings (ms)."""

    t_s: float
    ego: EgoState
    timing: dict[str, float]
    t_decide0: float = 0.0
    new_frame: bool = False
    latch_note: str = ""


@dataclass(frozen=True)
class Assessment:
    """The state of the world at a tick as the safety layer judges it (stage "assess").

    Attributes:
        tracked: every verified obstacle, with zone and criticality.
        unseen, critical: the obstacles not covered by the ML detections / of those the critical.
        zones: the zone assignment of the unseen obstacles (None if none).
        required: the strongest response of the critical obstacles.
        state: Algorithm 1's x.
        notes: remarks for the reason (ignored ML detections).
    """

    tracked: tuple[TrackedObstacle, ...]
    unseen: tuple[TrackedObstacle, ...]
    critical: tuple[TrackedObstacle, ...]
    zones: ZoneAssignment | None
    required: Level
    state: LayerState
    notes: tuple[str, ...]


@dataclass(frozen=True)
class Verdict:
    """Algorithm 1's outcome at a tick (stage "decide").

    Attributes:
        decision: the core Decision.
        level: the obstacle response applied.
        guardrails: the S2M guardrails sent (None if none).
        s2m: the S2M link acted this tick.
        latched: the latched-brake reason when the latch decided ("" otherwise).
    """

    decision: Decision
    level: Level
    guardrails: Guardrails | None
    s2m: bool
    latched: str = ""


#: the EgoState fields that must be finite numbers
_EGO_NUMBERS = ("x_m", "y_m", "heading_rad", "speed_mps", "length_m", "width_m", "front_overhang_m")


def ego_problem(ego: Any) -> str | None:
    """Why ``ego`` cannot be trusted (None = valid): an :class:`EgoState` with finite pose, speed
    and body numbers, speed ≥ 0, length and width > 0, front overhang ≥ 0."""
    if type(ego) is EgoState and _plain_valid(ego):
        return None  # (the per-tick case; anything else is judged field by field below)
    if not isinstance(ego, EgoState):
        return f"ego must be an EgoState, got {type(ego).__name__}"
    for name in _EGO_NUMBERS:
        v = getattr(ego, name)
        # (a plain float is the per-tick case: the same answer as is_finite_real without its type tests)
        if not (math.isfinite(v) if type(v) is float else is_finite_real(v)):
            return f"EgoState.{name} must be a finite number, got {v!r}"
    if ego.speed_mps < 0:
        return f"EgoState.speed_mps must be >= 0, got {ego.speed_mps!r}"
    if ego.length_m <= 0 or ego.width_m <= 0:
        return f"EgoState length_m/width_m must be > 0, got {ego.length_m!r}/{ego.width_m!r}"
    if ego.front_overhang_m < 0:
        return f"EgoState.front_overhang_m must be >= 0, got {ego.front_overhang_m!r}"
    return None


def _plain_valid(ego: EgoState) -> bool:
    """An EgoState of plain floats that :func:`ego_problem` accepts, in one expression: every
    number a ``float`` whose sum is finite (a non-finite term makes the sum inf or NaN; a sum that
    overflows only sends the ego to the field-by-field checks), then the same sign tests. False
    says nothing: the caller runs those checks (issue 19; tests/safety/test_begin_tick_fast.py)."""
    x, y, h, v, length, width, oh = (ego.x_m, ego.y_m, ego.heading_rad, ego.speed_mps, ego.length_m, ego.width_m,
                                     ego.front_overhang_m)
    return (type(x) is float and type(y) is float and type(h) is float and type(v) is float
            and type(length) is float and type(width) is float and type(oh) is float
            and math.isfinite(x + y + h + v + length + width + oh)
            and v >= 0 and length > 0 and width > 0 and oh >= 0)


def time_problem(t_s: Any, last_t_s: float | None) -> str | None:
    """Why the tick time ``t_s`` (s) cannot be used (None = valid): finite, not decreasing."""
    if type(t_s) is float and math.isfinite(t_s) and (last_t_s is None or not t_s < last_t_s):
        return None  # (the per-tick case: a plain float, is_finite_real's answer without its type tests)
    if not is_finite_real(t_s):
        return f"t_s must be a finite number, got {t_s!r}"
    if last_t_s is not None and float(t_s) < last_t_s:
        return f"t_s must not decrease (got {t_s!r} after {last_t_s!r})"
    return None


__all__ = ["Assessment", "Branch", "LayerState", "SafetyStep", "Tick", "Verdict", "ego_problem", "time_problem"]
