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
CONTROL_PERIOD, DEAD_TIME, DETECTION_DEADLINE = 0.05, 0.1, 0.02
#: the whole latency chain, from the world's own timing (not the layer's config): frame age (one
#: LiDAR period: an obstacle sensed just after the beam passed waits a sweep) + detection deadline +
#: control period + actuator dead time = 0.27 s at 10 Hz (issue 18.8: the oracle used to allow a
#: non-brake action only 0.15 s, so a layer without the frame-age term passed it)
TAU = SPEC.period_s + DETECTION_DEADLINE + CONTROL_PERIOD + DEAD_TIME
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
    for s in np.append(np.arange(0.0, length_m, step_m), length_m):  # ends exactly at the stop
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
    """A full brake acts after the dead time; any other action defers braking by the whole
    latency chain TAU — the layer's own claim: an obstacle outside D_b(v, τ) needs no brake yet,
    because the next decision that can brake for it (on a frame up to a frame age + the detection
    deadline old, one control period on) still stops in time after the dead time. So the ego runs
    along the applied plan (the ML plan on a throttle release) at up to max(ego speed, plan target)
    for one control period; then a_safe, the emergency brake with the wheel STRAIGHT, keeps the
    heading the ego has there — between its heading now and the path's (both tried) — for the rest
    of TAU and the ramp (issue 18: an oracle braking along the plan's path missed a swerve that the
    straight brake drives into)."""
    c = step.control
    if c.throttle == 0.0 and c.brake >= 1.0:
        return braking_now_collides(ego_speed, obstacles)
    plan = step.decision.action.plan
    v_run = max(ego_speed, float(plan.target_speed_mps))
    first = poses_along(plan.path, v_run * CONTROL_PERIOD)
    x, y, path_heading = first[-1]
    rest = stop_distance(v_run, TAU - CONTROL_PERIOD)
    for h in (0.0, path_heading):
        straight = ((x, y), (x + math.cos(h), y + math.sin(h)))
        stop = shapely.union_all([body(*p) for p in first] + [body(*p) for p in poses_along(straight, rest)])
        if any(stop.intersects(o) for o in obstacles):
            return True
    return False


def test_the_oracle_brakes_straight_after_one_control_period():
    """The oracle's a_safe has teeth against a swerve: a lane change round a car inside D_b whose
    own path is clear (braking along it would stop beside the car) touches it braking straight."""
    v, obstacles = 15.0, [car(16.0)]
    swerve = lane_change_plan(v, length=10.0, start=0.0)
    assert not oracle_contact(swerve.path, v, obstacles, TAU)  # along the path: clear
    class Step:  # the shape applied_action_collides reads
        control = Control(throttle=0.3)
        decision = type("D", (), {"action": Proposal(control=Control(throttle=0.3), plan=swerve)})()
    assert applied_action_collides(Step, v, obstacles)


def test_mutant_ver_blind_to_the_fallback_path_is_caught_by_the_oracle():
    """Mutant: ver_checks_fallback_path=False. S2M's recomputed lane change round a car inside D_b
    (braking now still stops clear) is accepted; the oracle's straight brake from the next tick
    touches the car. The real layer refuses it and brakes."""
    v = 15.0
    obstacles = [car(22.5)]  # braking now stops 0.2-0.9 m short of it (22 and 23 m tried too)
    assert not braking_now_collides(v, obstacles)
    lay, ml_proposal, recompute = scene("ss-s2m", v, obstacles, "straight", "left", "response", **EXACT)
    real = lay.step(0.0, CLOUD, ego_state(v), ml_proposal, recompute)
    assert real.level == "brake" and not applied_action_collides(real, v, obstacles)
    lay, ml_proposal, recompute = scene("ss-s2m", v, obstacles, "straight", "left", "response",
                                        ver_checks_fallback_path=False, **EXACT)
    mutant = lay.step(0.0, CLOUD, ego_state(v), ml_proposal, recompute)
    assert mutant.branch == "recomputed" and mutant.level == "none"
    assert applied_action_collides(mutant, v, obstacles)


PLANS = {"straight": lambda v: straight_plan(v), "left": lambda v: lane_change_plan(v),
         "right": lambda v: lane_change_plan(v, dy=-3.5, lane=2), "slow": lambda v: straight_plan(0.5 * v)}


#: adjust() = identity: no distance margin, so the layer's τ alone decides (the tightest layer)
#: and the flat road the oracle brakes on (no downhill pull in the layer's D_b: issue 18)
EXACT = {"adjust_scale": 1.0, "adjust_offset_m": 0.0, "road_grade_max": 0.0}


def scene(arch, v, obstacles, ml, rc, fallback, **config):
    lay = SafetyLayer(SPEC, SafetyConfig.for_architecture(arch, speed_cap_mps=40.0, h_min_m=None, s2m_fallback=fallback,
                                                          **config),
                      detector=FakeDetector(list(obstacles)), clock=None)
    recompute = None if rc == "none" else (lambda g: Proposal(control=Control(throttle=0.2), plan=PLANS[rc](v), lanes=lanes()))
    return lay, proposal(control=Control(throttle=0.3), plan=PLANS[ml](v), lane_estimate=lanes()), recompute


obstacle = st.tuples(st.floats(4.0, 70.0), st.sampled_from([-3.5, 0.0, 3.5]), st.floats(-0.8, 0.8), st.floats(0.5, 4.5))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
@given(arch=st.sampled_from(["ps", "ss-m2s", "ss-s2m", "ss"]), v=st.floats(2.0, 20.0),
       obs=st.lists(obstacle, min_size=1, max_size=3), ml=st.sampled_from(sorted(PLANS)),
       rc=st.sampled_from(["none"] + sorted(PLANS)), fallback=st.sampled_from(["response", "brake"]),
       exact=st.booleans())
def test_applied_action_keeps_a_safe_stop_against_the_true_obstacles(arch, v, obs, ml, rc, fallback, exact):
    obstacles = [car(x, y=lane + dy, length=length) for x, lane, dy, length in obs]
    # Theorem 1 starts from a safe state: braking now would still stop clear
    assume(not braking_now_collides(v, obstacles))
    lay, ml_proposal, recompute = scene(arch, v, obstacles, ml, rc, fallback, **(EXACT if exact else {}))
    step = lay.step(0.0, CLOUD, ego_state(v), ml_proposal, recompute)
    assert not applied_action_collides(step, v, obstacles), (step.branch, step.level, step.reason)


def test_oracle_itself_sees_a_collision():
    """The oracle can fail: one more control period at 15 m/s before braking touches a car that
    braking now would just miss (21.9 m: 19.1 m stop + 2.4 m overhang < 21.9 < + 0.75 m)."""
    assert not braking_now_collides(15.0, [car(21.9)])
    assert oracle_contact(STRAIGHT, 15.0, [car(21.9)], CONTROL_PERIOD + DEAD_TIME)


def test_oracle_tau_is_the_layers_full_latency_chain():
    """The oracle's deferral is the layer's own full τ (SafetyConfig.latency_terms with every term),
    computed here from the world's timing, not read from the layer under test."""
    terms = SafetyConfig().latency_terms(SPEC)
    assert terms["frame_age_s"] == SPEC.period_s > 0.0
    assert TAU == pytest.approx(sum(terms.values())) == pytest.approx(0.27)


def test_mutant_without_the_frame_age_term_is_caught_by_the_oracle():
    """Mutant (issue 18.8): the layer's τ without the frame age (latency_includes_frame_age=False,
    0.17 s instead of 0.27 s). With no adjust() margin a car between the two braking zones at
    15 m/s is not critical to the mutant: it accepts the ML's throttle, which the oracle — braking
    deferred by the full τ — finds in contact; the real layer brakes and stops clear."""
    from synsimplex.safety.envelope import braking_distance

    v = 15.0
    d = braking_distance(v, A, TAU - 0.05, RAMP) + OVERHANG  # 0.75 m inside the real zone, outside the mutant's
    obstacles = [car(d)]
    assert not braking_now_collides(v, obstacles)
    lay, ml_proposal, _ = scene("ps", v, obstacles, "straight", "none", "response", **EXACT)
    real = lay.step(0.0, CLOUD, ego_state(v), ml_proposal, None)
    assert real.level == "brake" and not applied_action_collides(real, v, obstacles)
    lay, ml_proposal, _ = scene("ps", v, obstacles, "straight", "none", "response", latency_includes_frame_age=False,
                                **EXACT)
    mutant = lay.step(0.0, CLOUD, ego_state(v), ml_proposal, None)
    assert mutant.level == "none" and mutant.branch == "accepted"
    assert applied_action_collides(mutant, v, obstacles)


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




def edge_collides(v: float, inside_s: float, arch: str, ml: str, **config) -> bool:
    """Theorem 1 at the edge of the braking zone: an in-lane car whose near face is ``inside_s``
    seconds of latency inside D_b(v, TAU) (0 = on the edge), the ML straight at it with throttle;
    does the applied action collide by the oracle?"""
    from synsimplex.safety.envelope import braking_distance

    obstacles = [car(braking_distance(v, A, TAU - inside_s, RAMP) + OVERHANG)]
    assert not braking_now_collides(v, obstacles)  # still a safe state (inside_s < TAU − dead time)
    lay, ml_proposal, recompute = scene(arch, v, obstacles, ml, "none", "response", **config)
    return applied_action_collides(lay.step(0.0, CLOUD, ego_state(v), ml_proposal, recompute), v, obstacles)


# (inside_s ≥ 5 ms: ≥ 1 cm inside at 2 m/s, above the float rounding of "on the edge")
EDGE = dict(v=st.floats(2.0, 20.0), inside_s=st.floats(0.005, 0.15), arch=st.sampled_from(["ps", "ss-m2s", "ss-s2m", "ss"]),
            ml=st.sampled_from(["straight", "slow"]))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**EDGE)
def test_at_the_edge_of_the_braking_zone_the_applied_action_stops_clear(v, inside_s, arch, ml):
    assert not edge_collides(v, inside_s, arch, ml, **EXACT)


def test_mutant_without_the_frame_age_term_fails_the_edge_property():
    """The same property under the frame-age mutant: hypothesis finds a collision."""

    @settings(max_examples=60, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
    @given(**EDGE)
    def mutant_property(v, inside_s, arch, ml):
        assert not edge_collides(v, inside_s, arch, ml, latency_includes_frame_age=False, **EXACT)

    with pytest.raises(AssertionError):
        mutant_property()
