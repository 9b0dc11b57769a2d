"""The layer's decide-stage checks against the public Ver (issue 19, seventh pass): the S2M call
(``_s2m``: Algorithm 1 with Ver over the keep-outs, its guardrails), the ML plan's check without
look-ahead (``_plan_clear``) and the verified zone response (``_verified_response``), each run on
the layer's shared per-tick caches, give exactly what the public path gives — ``verify_plan`` on
each keep-out built by GEOS alone (``keep_out_polygon``), the guardrail polylines of those
polygons (``polylines``) — verdict, reason string and polyline, on random obstacles, plans,
speeds and caps. Mutants tried: the guardrails from the hulls without the margin (the guardrail
assert fails), the S2M check with the look-ahead dropped (the verdict/reason assert fails), the
capped plan's sweep shared with the ML plan's whatever its speed (the response assert fails)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from synsimplex.lidar.sensors import get_sensor
from synsimplex.mission.types import Control, Plan, Proposal
from synsimplex.safety.envelope import verify_plan
from synsimplex.safety.keep_out import keep_out_polygon, polylines
from synsimplex.safety.layer import EMERGENCY_BRAKE, SafetyConfig, SafetyLayer
from synsimplex.safety.response import safe_proposal
from synsimplex.safety.step_types import LayerState
from tests.safety.helpers import FakeDetector, ego_state, footprint_lists, lane_change_plan, proposal, straight_plan

SPEC = get_sensor("apollo-32")


@dataclass
class _Obstacle:
    """What the decide stage reads of an obstacle."""

    footprint: object
    in_band: bool = True
    zone: int = 1


def _layer(cap: float) -> SafetyLayer:
    return SafetyLayer(SPEC, SafetyConfig.for_architecture("ss", speed_cap_mps=cap, h_min_m=None),
                       detector=FakeDetector([]), clock=None)


def _oracle(lay: SafetyLayer, plan: Plan, ego, fps, cap: float, lookahead_m: float):
    cfg = lay.config
    polys = [keep_out_polygon(fp, cfg.keep_out_margin_m, cfg.keep_out_shadow_m) for fp in fps]
    return verify_plan(
        plan, lay._zone_ego(ego), polys, cap, cfg.a_brake_mps2, lay.latency_s, lookahead_m=lookahead_m,
        contact_tolerance_m=cfg.contact_tolerance_m, scale=cfg.adjust_scale, offset_m=cfg.adjust_offset_m,
        step_m=cfg.ver_step_m, ramp_s=cfg.brake_ramp_s, downhill_mps2=lay._downhill_mps2(),
        fallback_after_s=lay._fallback_after_s())


def _plan(kind: int, v: float, dy: float) -> Plan:
    return [straight_plan(v), lane_change_plan(v, dy=dy), lane_change_plan(v, dy=-dy, start=4.0)][kind]


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fps=footprint_lists(3), v=st.floats(1.0, 25.0), target=st.floats(0.0, 30.0), cap=st.floats(3.0, 30.0),
       kinds=st.tuples(st.integers(0, 2), st.integers(0, 2)), dy=st.floats(0.5, 4.0),
       assess_first=st.booleans())
def test_decide_checks_are_the_public_ver_on_geos_keep_outs(fps, v, target, cap, kinds, dy, assess_first):
    lay = _layer(cap)
    ego = ego_state(v)
    obstacles = [_Obstacle(fp) for fp in fps]
    ml = proposal(control=Control(throttle=0.3), plan=_plan(kinds[0], target, dy))
    other = Proposal(control=Control(throttle=0.1), plan=_plan(kinds[1], min(target, cap), dy), meta={})
    lay._begin_tick(0.0, ego)
    cap_now = lay.speed_cap_mps
    cfg = lay.config
    if assess_first:  # what assess leaves in the per-tick caches (the covered check, the promotion)
        lay._plan_clear_each(ml, ego, obstacles[:1])
    # the ML plan, no look-ahead, no cap (decide's first check)
    want = _oracle(lay, ml.plan, ego, fps, math.inf, 0.0)
    assert lay._plan_clear(ml, ego, obstacles) == want.ok
    # the verified zone response: the ML path with the target capped
    brake = safe_proposal(EMERGENCY_BRAKE, ego, "a_safe")
    response, level = lay._verified_response("none", ml, ego, obstacles, brake)
    capped = replace(ml.plan, target_speed_mps=min(float(ml.plan.target_speed_mps), cap_now))
    want_response = _oracle(lay, capped, ego, fps, math.inf, 0.0)
    assert (response is not brake) == want_response.ok
    if want_response.ok:
        assert response.plan == capped and level == "throttle_release"
    # Algorithm 1 with Ver (look-ahead, cap) over the keep-outs: verdicts, reasons, guardrails
    state = LayerState(0.0, ego, tuple(obstacles), (), "none", cap_now)
    decision, guardrails = lay._s2m(state, ml, lambda g: other, obstacles, brake)
    assert guardrails.keep_out == polylines(
        [keep_out_polygon(fp, cfg.keep_out_margin_m, cfg.keep_out_shadow_m) for fp in fps])
    lookahead = cfg.s2m_lookahead_s * v
    for verdict, action in zip(decision.verdicts, (ml, other)):
        want = _oracle(lay, action.plan, ego, fps, cap_now, lookahead)
        assert verdict.ok == want.ok
        if not want.ok:
            assert verdict.violated[0].description == want.reason


@settings(max_examples=500, deadline=None)
@given(x=st.floats(allow_nan=True, allow_infinity=True))
def test_a_reason_s_coordinates_read_the_same_as_python_floats(x):
    """Ver's reason formats the hit's pose as Python floats (``.tolist()``) where it formatted numpy's:
    the same text for every float."""
    import numpy as np

    assert f"{np.float64(x):.1f}" == f"{x:.1f}"

