"""The safety layer's own commands: zone responses, a_safe proposals and the speed governor
(paper §Application to AVs, "Safety Layer"; docs/safety.md "Per-tick decision logic", "Speed cap")."""

from __future__ import annotations

import math

from synsimplex.mission.types import EMERGENCY_BRAKE, Control, EgoState, Plan, Proposal
from synsimplex.validation import is_finite_real


def safe_proposal(control: Control, ego: EgoState, why: str) -> Proposal:
    """A proposal of the safety layer itself (a_safe): ``control`` with a stand-still plan in the
    ego's lane (target speed 0 m/s, the path = the ego's own position)."""
    return Proposal(
        control=control,
        plan=Plan(target_speed_mps=0.0, target_lane=int(ego.lane_index), path=((0.0, 0.0),), horizon_s=0.0),
        meta={"source": "safety", "why": why},
    )


def meets(control: Control, level: str) -> bool:
    """Does ``control`` already respect the response ``level`` (brake: throttle 0 and full brake;
    throttle release: throttle 0; none: anything)?"""
    if level == "brake":
        return control.throttle == 0.0 and control.brake >= 1.0
    if level == "throttle_release":
        return control.throttle == 0.0
    return True


def response_control(level: str, ml_control: Control | None) -> Control:
    """The safety layer's command for a response level: brake = EMERGENCY_BRAKE; throttle release
    = throttle 0 with the ML's own brake and steering (the layer adds no brake)."""
    if level == "brake" or ml_control is None:
        return EMERGENCY_BRAKE
    if level == "throttle_release":
        return Control(throttle=0.0, brake=ml_control.brake, steer=ml_control.steer)
    return ml_control


def limit_speed(
    control: Control, v_mps: float, plan: Plan | None, cap_mps: float, margin_mps: float, brake_gain_per_mps: float
) -> tuple[bool, Control, str]:
    """Speed governor (docs/safety.md "Speed cap"): throttle 0 when v > cap (or the plan asks for
    more than the cap and v ≥ cap − margin); above cap + margin a proportional brake
    ``brake_gain_per_mps``·(v − cap − margin). Returns (engaged, the command, a note)."""
    cap = cap_mps
    if not math.isfinite(cap) or (control.throttle == 0.0 and control.brake >= 1.0):
        return False, control, ""
    target = plan.target_speed_mps if plan is not None else 0.0
    plan_over = target > cap
    over = v_mps > cap or (plan_over and v_mps >= cap - margin_mps)
    note = f"plan target {target:.2f} m/s > speed cap {cap:.2f} m/s" if plan_over else ""
    if not over:
        return False, control, note
    brake = control.brake
    if v_mps > cap + margin_mps:
        brake = max(brake, min(1.0, brake_gain_per_mps * (v_mps - cap - margin_mps)))
    new = Control(throttle=0.0, brake=brake, steer=control.steer)
    if new == control:
        return False, control, note
    msg = f"speed_cap: {v_mps:.2f} m/s vs cap {cap:.2f} m/s -> throttle 0" + (f", brake {brake:.2f}" if brake > control.brake else "")
    return True, new, msg if not note else f"{msg} ({note})"



def control_problem(control: object) -> str | None:
    """Why ``control`` may not reach the vehicle (None = valid): it must be a :class:`Control`
    with finite throttle and brake in [0, 1] and steer in [-1, 1] (docs/safety.md "Fail-safes").
    Checked on every command the layer returns, whatever branch produced it."""
    if not isinstance(control, Control):
        return f"control is a {type(control).__name__}, not a Control"
    for name, lo, hi in (("throttle", 0.0, 1.0), ("brake", 0.0, 1.0), ("steer", -1.0, 1.0)):
        v = getattr(control, name, None)
        if not is_finite_real(v) or not lo <= v <= hi:
            return f"invalid control: {name} = {v!r} (must be finite in [{lo:g}, {hi:g}])"
    return None


__all__ = ["control_problem", "limit_speed", "meets", "response_control", "safe_proposal"]
