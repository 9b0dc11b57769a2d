"""The safety layer's own commands: zone responses, a_safe proposals and the speed governor
(paper §Application to AVs, "Safety Layer"; docs/safety.md "Per-tick decision logic", "Speed cap")."""

from __future__ import annotations

import math
from dataclasses import dataclass

from synsimplex.safety.interface import EMERGENCY_BRAKE, Control, EgoState, Plan, Proposal
from synsimplex.validation import is_finite_real


def safe_proposal(control: Control, ego: EgoState, why: str) -> Proposal:
    """A proposal of the safety layer itself (a_safe): ``control`` with a stand-still plan in the
    ego's lane (target speed 0 m/s, the path = the ego's own position)."""
    # (positional, in the fields' order — Plan: target speed, lane, path, horizon; Proposal: control,
    # plan, detections, lanes, ego speed, meta —: a frozen dataclass's keyword call costs more, issue 19)
    return Proposal(control, Plan(0.0, int(ego.lane_index), ((0.0, 0.0),), 0.0), (), None, 0.0,
                    {"source": "safety", "why": why})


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


@dataclass(frozen=True)
class SpeedGovernor:
    """The speed cap as an invariant (docs/safety.md "Speed cap"; issue 18): from v ≤ cap the
    driven speed stays ≤ cap, whatever the ML layer commands.

    The vehicle the layer assumes: over one control period ``period_s`` a throttle θ ∈ [0, 1]
    accelerates by at most θ·``accel_max_mps2`` plus ``downhill_mps2`` (gravity on the steepest
    downhill of the road model), with no coasting deceleration counted; a brake command acts
    after ``dead_time_s`` and ramps at ``brake_decel_mps2 / ramp_s`` (the brake profile of D_b).
    A brake commanded at a tick start lets the speed rise by at most :attr:`brake_reserve_mps`
    before its deceleration outweighs the downhill (0 on a flat road).

    Rule, at speed v: the threshold v_thr = cap − downhill·period − reserve (= cap on a flat
    road). The throttle is limited to θ ≤ (v_thr − v) / (accel_max·period), so the next tick
    starts at ≤ v_thr + downhill·period; when that bound is negative (v > v_thr, in particular
    whenever v > cap) the throttle is 0 and the brake at least
    min(1, downhill/brake_decel + gain·(v − v_thr)): enough to hold the speed on the steepest
    downhill, more the farther above. By induction over the ticks v ≤ cap: a tick that does not
    brake ends ≤ v_thr + downhill·period = cap − reserve, and a brake started from there adds at
    most the reserve.
    """

    cap_mps: float
    period_s: float
    accel_max_mps2: float
    downhill_mps2: float
    brake_decel_mps2: float
    dead_time_s: float
    ramp_s: float
    brake_gain_per_mps: float

    @property
    def brake_reserve_mps(self) -> float:
        """Largest speed rise after a brake command on the steepest downhill, m/s: the dead time
        at g_down, then the ramp until its deceleration reaches g_down (g_down²·ramp / (2·a))."""
        g = self.downhill_mps2
        return g * self.dead_time_s + g * g * self.ramp_s / (2.0 * self.brake_decel_mps2)

    @property
    def threshold_mps(self) -> float:
        """v_thr, m/s: above it the governor brakes; at or below it the throttle is limited so
        that the next tick starts at ≤ v_thr + downhill·period."""
        return self.cap_mps - self.downhill_mps2 * self.period_s - self.brake_reserve_mps

    def throttle_limit(self, v_mps: float) -> float:
        """Largest throttle that keeps v + (θ·accel_max + downhill)·period ≤ cap − reserve
        (may be negative: then the governor brakes)."""
        room = self.threshold_mps - v_mps
        per_throttle = self.accel_max_mps2 * self.period_s
        if per_throttle <= 0.0:  # a zero control period: no rise within a tick
            return math.inf if room >= 0.0 else -math.inf
        return room / per_throttle


def limit_speed(control: Control, v_mps: float, plan: Plan | None, governor: SpeedGovernor) -> tuple[bool, Control, str]:
    """Speed governor (docs/safety.md "Speed cap"): :class:`SpeedGovernor`'s rule on ``control``
    at speed ``v_mps``. A full brake passes unchanged; a plan target above the cap is reported
    in the note (the command is limited either way). Returns (engaged, the command, a note)."""
    cap = governor.cap_mps
    if not math.isfinite(cap) or control_problem(control) is not None or (control.throttle == 0.0 and control.brake >= 1.0):
        return False, control, ""  # (an invalid command is left for the layer's check to turn into the brake)
    target = plan.target_speed_mps if plan is not None else 0.0
    note = f"plan target {target:.2f} m/s > speed cap {cap:.2f} m/s" if target > cap else ""
    limit = governor.throttle_limit(v_mps)
    if limit >= control.throttle:
        return False, control, note
    brake = control.brake
    if limit < 0.0:
        hold = governor.downhill_mps2 / governor.brake_decel_mps2
        excess = v_mps - governor.threshold_mps
        brake = max(brake, min(1.0, hold + governor.brake_gain_per_mps * excess))
    throttle = max(0.0, limit)
    new = Control(throttle=throttle, brake=brake, steer=control.steer)
    if new == control:
        return False, control, note
    msg = (f"speed_cap: {v_mps:.2f} m/s vs cap {cap:.2f} m/s (threshold {governor.threshold_mps:.2f}) "
           f"-> throttle {throttle:.2f}" + (f", brake {brake:.2f}" if brake > control.brake else ""))
    return True, new, msg if not note else f"{msg} ({note})"


def control_problem(control: object) -> str | None:
    """Why ``control`` may not reach the vehicle (None = valid): it must be a :class:`Control`
    with finite throttle and brake in [0, 1] and steer in [-1, 1] (docs/safety.md "Fail-safes").
    Checked on every command the layer returns, whatever branch produced it."""
    if type(control) is Control:  # (the per-tick case, twice a tick: plain floats in range, in one test)
        t, b, s = control.throttle, control.brake, control.steer
        # (a NaN fails every comparison and an infinity the range: the loop's answer, None)
        if type(t) is float and type(b) is float and type(s) is float \
                and 0.0 <= t <= 1.0 and 0.0 <= b <= 1.0 and -1.0 <= s <= 1.0:
            return None
    if not isinstance(control, Control):
        return f"control is a {type(control).__name__}, not a Control"
    for name, lo, hi in (("throttle", 0.0, 1.0), ("brake", 0.0, 1.0), ("steer", -1.0, 1.0)):
        v = getattr(control, name, None)
        # (a plain float is the per-tick case: the same answer as is_finite_real without its type tests)
        if not (math.isfinite(v) if type(v) is float else is_finite_real(v)) or not lo <= v <= hi:
            return f"invalid control: {name} = {v!r} (must be finite in [{lo:g}, {hi:g}])"
    return None


__all__ = ["SpeedGovernor", "control_problem", "limit_speed", "meets", "response_control", "safe_proposal"]
