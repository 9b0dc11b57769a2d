"""Layer-level Theorem 1 (paper §Method): from a state where braking is still safe, the action
the layer applies keeps the ego able to stop without contact — checked by an INDEPENDENT oracle
(forward simulation of the applied action with the brake profile over its stopping distance,
against the true obstacles; its own path sampling and body geometry, not verify_plan), next to
a mutant verifier (Ver accepts everything) that the oracle catches."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon

from synsimplex.lidar.sensors import get_sensor
from synsimplex.mission.types import Control, Proposal
from synsimplex.safety.envelope import PlanCheck
from synsimplex.safety.layer import SafetyConfig, SafetyLayer
from tests.safety.helpers import CLOUD, FakeDetector, car, ego_state, lane_change_plan, lanes, proposal, straight_plan

SPEC = get_sensor("apollo-32")
A, RAMP = 7.0, 0.2
TAU = 0.1 + 0.02 + 0.05 + 0.1  # frame age + detection deadline + control period + dead time at 10 Hz
CONTROL_PERIOD, DEAD_TIME = 0.05, 0.1
LENGTH, WIDTH, OVERHANG = 4.8, 2.0, 2.4


def stop_distance(v0: float, coast_s: float, dt: float = 1e-3) -> float:
    """Oracle: distance to standstill by time-stepping: speed v0 for ``coast_s`` (s), then
    deceleration rising linearly to A over RAMP (midpoint rule), then A."""
    x, v, t = v0 * coast_s, v0, 0.0
    while v > 0.0:
        acc = min(A, A * (t + dt / 2) / RAMP)
        step = min(dt, v / acc)
        x += v * step - 0.5 * acc * step * step
        v -= acc * step
        t += step
    return x


def poses_along(path, length_m: float, step_m: float = 0.25):
    """(x, y, heading) at arc lengths 0..length along the polyline ``path`` (extended straight)."""
    pts = np.asarray(path, dtype=float)
    if len(pts) == 1:
        pts = np.vstack([pts, pts + [1.0, 0.0]])
    seg = np.diff(pts, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    keep = seg_len > 1e-9
    seg, seg_len, starts = seg[keep], seg_len[keep], pts[:-1][keep]
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    out = []
    for s in np.arange(0.0, length_m + step_m, step_m):
        k = min(int(np.searchsorted(cum, s, side="right")) - 1, len(seg) - 1)
        u = seg[k] / seg_len[k]
        p = starts[k] + u * (s - cum[k])
        out.append((p[0], p[1], math.atan2(u[1], u[0])))
    return out


def body(x, y, h) -> Polygon:
    c, s = math.cos(h), math.sin(h)
    local = [(OVERHANG, WIDTH / 2), (OVERHANG - LENGTH, WIDTH / 2), (OVERHANG - LENGTH, -WIDTH / 2), (OVERHANG, -WIDTH / 2)]
    return Polygon([(x + c * lx - s * ly, y + s * lx + c * ly) for lx, ly in local])


def oracle_contact(path, v_run: float, obstacles, coast_s: float) -> bool:
    """Does the ego, following ``path`` at v_run for ``coast_s`` and then braking with the
    profile, touch a true obstacle before standstill?"""
    swept = shapely.union_all([body(*p) for p in poses_along(path, stop_distance(v_run, coast_s))])
    return any(swept.intersects(o) for o in obstacles)


STRAIGHT = ((0.0, 0.0), (1.0, 0.0))


def braking_now_collides(v: float, obstacles) -> bool:
    """A full brake commanded now: the actuator dead time, then the ramp (straight ahead)."""
    return oracle_contact(STRAIGHT, v, obstacles, DEAD_TIME)


def applied_action_collides(step, ego_speed: float, obstacles) -> bool:
    """A full brake acts after the dead time; any other action runs for one control period (the
    next chance to brake) along the applied plan (the ML plan on a throttle release) at up to
    max(ego speed, plan target), then the dead time and the ramp."""
    c = step.control
    if c.throttle == 0.0 and c.brake >= 1.0:
        return braking_now_collides(ego_speed, obstacles)
    plan = step.decision.action.plan
    return oracle_contact(plan.path, max(ego_speed, float(plan.target_speed_mps)), obstacles, CONTROL_PERIOD + DEAD_TIME)


PLANS = {"straight": lambda v: straight_plan(v), "left": lambda v: lane_change_plan(v),
         "right": lambda v: lane_change_plan(v, dy=-3.5, lane=2), "slow": lambda v: straight_plan(0.5 * v)}


def scene(arch, v, obstacles, ml, rc, fallback):
    lay = SafetyLayer(SPEC, SafetyConfig.for_architecture(arch, speed_cap_mps=40.0, h_min_m=None, s2m_fallback=fallback),
                      detector=FakeDetector(list(obstacles)), clock=None)
    recompute = None if rc == "none" else (lambda g: Proposal(control=Control(throttle=0.2), plan=PLANS[rc](v), lanes=lanes()))
    return lay, proposal(control=Control(throttle=0.3), plan=PLANS[ml](v), lane_estimate=lanes()), recompute


obstacle = st.tuples(st.floats(4.0, 70.0), st.sampled_from([-3.5, 0.0, 3.5]), st.floats(-0.8, 0.8), st.floats(0.5, 4.5))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
@given(arch=st.sampled_from(["ps", "ss-m2s", "ss-s2m", "ss"]), v=st.floats(2.0, 20.0),
       obs=st.lists(obstacle, min_size=1, max_size=3), ml=st.sampled_from(sorted(PLANS)),
       rc=st.sampled_from(["none"] + sorted(PLANS)), fallback=st.sampled_from(["response", "brake"]))
def test_applied_action_keeps_a_safe_stop_against_the_true_obstacles(arch, v, obs, ml, rc, fallback):
    obstacles = [car(x, y=lane + dy, length=length) for x, lane, dy, length in obs]
    # Theorem 1 starts from a safe state: braking now would still stop clear
    assume(not braking_now_collides(v, obstacles))
    lay, ml_proposal, recompute = scene(arch, v, obstacles, ml, rc, fallback)
    step = lay.step(0.0, CLOUD, ego_state(v), ml_proposal, recompute)
    assert not applied_action_collides(step, v, obstacles), (step.branch, step.level, step.reason)


def test_oracle_itself_sees_a_collision():
    """The oracle can fail: one more control period at 15 m/s before braking touches a car that
    braking now would just miss (21.9 m: 19.1 m stop + 2.4 m overhang < 21.9 < + 0.75 m)."""
    assert not braking_now_collides(15.0, [car(21.9)])
    assert oracle_contact(STRAIGHT, 15.0, [car(21.9)], CONTROL_PERIOD + DEAD_TIME)


def test_mutant_verifier_is_caught_by_the_oracle(monkeypatch):
    """Mutant: Ver accepts every plan. Under S2M an ML plan straight into a critical car is then
    accepted; the oracle finds the contact (the real layer brakes)."""
    import synsimplex.safety.verification as verification

    obstacles = [car(21.9)]
    v = 15.0
    assert not braking_now_collides(v, obstacles)  # braking now is still safe
    lay, ml_proposal, _ = scene("ss-s2m", v, obstacles, "straight", "none", "response")
    real = lay.step(0.0, CLOUD, ego_state(v), ml_proposal, None)
    assert not applied_action_collides(real, v, obstacles)
    monkeypatch.setattr(verification, "verify_plan_validated", lambda *a, **k: PlanCheck(True, "mutant: always ok"))
    monkeypatch.setattr(verification.VerificationMixin, "_plan_clear", lambda *a, **k: True)
    lay, ml_proposal, _ = scene("ss-s2m", v, obstacles, "straight", "none", "response")
    mutant = lay.step(0.0, CLOUD, ego_state(v), ml_proposal, None)
    assert mutant.branch == "accepted"
    assert applied_action_collides(mutant, v, obstacles)


def test_stop_distance_oracle_matches_the_closed_form():
    from synsimplex.safety.envelope import braking_distance

    for v in (0.3, 5.0, 15.0, 25.0):
        assert stop_distance(v, TAU, dt=1e-4) == pytest.approx(braking_distance(v, A, TAU, RAMP), rel=1e-4, abs=1e-4)


