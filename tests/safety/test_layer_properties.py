"""Properties of safety/layer.py (hypothesis): an unseen critical obstacle in the ego lane is always
braked for, S2M never drives into a critical obstacle, the validated Ver path decides as the public one."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon, box

from synsimplex.mission.types import Control, Proposal
from tests.safety.helpers import (
    CLOUD,
    FAST_CAP,
    car,
    ego_state,
    fake_layer as layer,
    lane_change_plan,
    proposal,
    straight_plan,
)


# --- properties ---------------------------------------------------------------------------------------

def obstacle_boxes(x_max: float = 80.0):
    return st.builds(
        lambda x, y, length, width: box(x, y - width / 2, x + length, y + width / 2),
        st.floats(2.5, x_max), st.floats(-1.6, 1.6), st.floats(0.3, 6.0), st.floats(0.3, 2.5),
    )


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    arch=st.sampled_from(["ps", "ss-m2s"]),
    v=st.floats(0.5, 30.0),
    fp=obstacle_boxes(),
    throttle=st.floats(0.0, 1.0),
    steer=st.floats(-1.0, 1.0),
)
def test_unseen_in_lane_critical_obstacle_always_brakes(arch, v, fp, throttle, steer):
    """PS and M2S: an unseen obstacle in the ego lane within the braking zone => full brake."""
    from synsimplex.safety.envelope import is_critical

    lay = layer(arch, [fp])
    ml = proposal(control=Control(throttle=throttle, steer=steer), plan=straight_plan(v))
    out = lay.step(0.0, CLOUD, ego_state(v), ml)
    o = out.verified_obstacles[0]
    event(f"critical={o.critical}")
    if o.ahead and is_critical(o.distance_m, v, 7.0, 0.11, 2.4):
        assert o.critical and o.zone == 1  # in-lane obstacles are zone 1 under both policies
        assert out.control.brake == 1.0 and out.control.throttle == 0.0


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    arch=st.sampled_from(["ss-s2m", "ss"]),
    v=st.floats(0.5, 30.0),
    fps=st.lists(obstacle_boxes(40.0), min_size=1, max_size=2),
    ml_change=st.booleans(),
    rc=st.sampled_from(["none", "straight", "left", "right"]),
    fallback=st.sampled_from(["brake", "response"]),
)
def test_s2m_never_drives_into_a_critical_obstacle(arch, v, fps, ml_change, rc, fallback):
    """S2M (Theorem 1 instance): unless the layer brakes fully, the applied plan passes Ver and
    its swept footprint over the stopping horizon keeps the contact tolerance from every unseen
    zone-1/2 obstacle — over the horizon plus the look-ahead band with the "brake" fallback, over
    the stopping horizon itself (PS's criterion) with the "response" fallback."""
    from synsimplex.safety.envelope import ego_poses_along_path, stopping_horizon_m, swept_footprint_parts, verify_plan

    plans = {"straight": straight_plan(v), "left": lane_change_plan(v), "right": lane_change_plan(v, dy=-3.5, lane=2)}
    lay = layer(arch, fps, s2m_fallback=fallback)
    ml = proposal(plan=plans["left"] if ml_change else plans["straight"])
    recompute = (lambda g: None) if rc == "none" else (lambda g: Proposal(control=Control(throttle=0.1), plan=plans[rc]))
    out = lay.step(0.0, CLOUD, ego_state(v), ml, recompute)
    event(f"branch={out.branch} level={out.level} guardrails={out.guardrails is not None}")
    if out.control.brake == 1.0:
        return
    if out.guardrails is None:  # S2M not triggered: nothing unseen in the band
        assert not any(o.in_band and o.zone == 1 for o in out.verified_obstacles)
        return
    plan = (out.proposal_used or ml).plan  # a "response" fallback applies the ML's own plan
    ego = ego_state(v)
    keep_outs = [Polygon(k) for k in out.guardrails.keep_out]
    lookahead = 2.0 * v if fallback == "brake" or out.branch != "fallback" else 0.0
    assert verify_plan(plan, ego, keep_outs, FAST_CAP, 7.0, 0.11, lookahead_m=lookahead).ok
    horizon = stopping_horizon_m(max(v, plan.target_speed_mps), 7.0, 0.11, 2.4, lookahead)
    swept = swept_footprint_parts(ego_poses_along_path(np.asarray(plan.path), horizon, 0.5), 4.8, 2.0, 2.4)
    for o in out.verified_obstacles:
        if o.zone in (1, 2):
            assert not any(p.distance(o.footprint) <= 0.1 for p in swept)


def _step_record(out):
    """What a tick decided, as comparable values (the obstacles by their fields)."""
    d = out.decision
    verdicts = () if d is None else tuple((v.subject, v.ok, v.violated, v.error) for v in d.verdicts)
    obstacles = tuple((o.footprint.wkb, o.distance_m, o.zone, o.critical, o.in_band) for o in out.verified_obstacles)
    return (out.control, out.level, out.branch, out.reason, out.guardrails, verdicts,
            None if d is None else d.faults, obstacles, out.zones)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    arch=st.sampled_from(["ss-s2m", "ss"]),
    v=st.floats(0.5, 30.0),
    fps=st.lists(obstacle_boxes(40.0), min_size=1, max_size=3),
    side=st.lists(st.tuples(st.floats(5.0, 40.0), st.sampled_from([-3.5, 3.5])), max_size=2),
    ml=st.sampled_from(["straight", "left", "right", "far start"]),
    rc=st.sampled_from(["none", "straight", "left", "right", "fast"]),
    fallback=st.sampled_from(["brake", "response"]),
    cap=st.sampled_from([FAST_CAP, 14.0]),
)
def test_validated_ver_path_decides_as_public_verify_plan(arch, v, fps, side, ml, rc, fallback, cap):
    """The layer's Ver calls on validated numbers (the plan's sweep and each keep-out's verdict
    shared within a tick) give the same ticks as calling the public verify_plan every time."""
    from synsimplex.mission.types import Plan

    plans = {
        "straight": straight_plan(v), "left": lane_change_plan(v), "right": lane_change_plan(v, dy=-3.5, lane=2),
        "fast": straight_plan(25.0), "far start": Plan(v, 1, ((1.0, 0.0), (50.0, 0.0))),
    }
    footprints = list(fps) + [car(x, y=y) for x, y in side]
    recompute = (lambda g: None) if rc == "none" else (lambda g: Proposal(control=Control(throttle=0.1), plan=plans[rc]))
    records = []
    for fast in (True, False):
        lay = layer(arch, footprints, s2m_fallback=fallback, speed_cap_mps=cap)
        if not fast:
            lay._ver_fast = lambda *a, **k: None  # every Ver call through verify_plan
        ticks = [lay.step(0.0, CLOUD, ego_state(v), proposal(plan=plans[ml]), recompute)]
        ticks.append(lay.step(0.05, None, ego_state(v, x=v * 0.05), proposal(plan=plans[ml]), recompute))
        records.append([_step_record(t) for t in ticks])
        event(f"branch={ticks[0].branch} level={ticks[0].level}")
    assert records[0] == records[1]
