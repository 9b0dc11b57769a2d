"""The S2M decide stage works out a_safe only where Algorithm 1 falls back to it (issue 19, dec8):
``SafetyLayer._decide`` must still choose what Algorithm 1 chooses with a_safe computed first —
the oracle below builds every answer from the public Ver (``verify_plan`` on GEOS keep-outs,
``keep_out_polygon``): the ML plan with the cap and the look-ahead accepted, else the recomputed
plan, else a_safe = (``s2m_fallback="response"``) the brake when the ML plan itself fails Ver
without look-ahead, the zone response on the capped plan when that passes, the brake otherwise;
the level and the guardrails (polylines and their arrays, bit for bit) with it.

Mutants tried (each fails this test): the fallback's a_safe left as the brake whatever the
response check says, the no-look-ahead check of the ML plan dropped from the fallback, the
fallback's action left as the placeholder brake handed to select_action (the action assert
fails on each), the fallback's level reported as "none" (the level assert fails)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from synsimplex.mission.types import Control, Plan, Proposal
from synsimplex.safety.keep_out import keep_out_polygon, polylines
from synsimplex.safety.layer import EMERGENCY_BRAKE, SafetyConfig, SafetyLayer
from synsimplex.safety.response import response_control, safe_proposal
from synsimplex.safety.step_types import Assessment, LayerState
from tests.safety.helpers import FakeDetector, ego_state, footprint_lists, proposal
from tests.safety.test_decide_oracle import SPEC, _Obstacle, _oracle, _plan


def _layer(cap: float, fallback: str) -> SafetyLayer:
    cfg = SafetyConfig.for_architecture("ss", speed_cap_mps=cap, h_min_m=None)
    return SafetyLayer(SPEC, replace(cfg, s2m_fallback=fallback), detector=FakeDetector([]), clock=None)


def _ver(lay: SafetyLayer, plan: Plan, ego, fps, cap: float, lookahead_m: float) -> bool:
    """The public Ver on GEOS's keep-outs (the oracle, test_decide_oracle's)."""
    return _oracle(lay, plan, ego, fps, cap, lookahead_m).ok


def _expected(lay, ego, fps, ml, other, mode, required, cap_now, lookahead):
    """(branch, action, level) by Algorithm 1 with a_safe worked out first (the public Ver)."""
    brake = safe_proposal(EMERGENCY_BRAKE, ego, "a_safe")
    if _ver(lay, ml.plan, ego, fps, cap_now, lookahead):
        return "accepted", ml, "none"
    if mode == "other" and _ver(lay, other.plan, ego, fps, cap_now, lookahead):
        return "recomputed", other, "none"
    if lay.config.s2m_fallback == "brake" or not _ver(lay, ml.plan, ego, fps, math.inf, 0.0):
        return "fallback", brake, "brake"
    level = "throttle_release" if required == "none" else required
    if level == "brake":
        return "fallback", brake, "brake"
    capped = replace(ml.plan, target_speed_mps=min(float(ml.plan.target_speed_mps), cap_now))
    if not _ver(lay, capped, ego, fps, math.inf, 0.0):
        return "fallback", brake, "brake"
    return "fallback", Proposal(control=response_control(level, ml.control), plan=capped), level


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fps=footprint_lists(3), v=st.floats(1.0, 25.0), target=st.floats(0.0, 30.0), cap=st.floats(3.0, 30.0),
       kinds=st.tuples(st.integers(0, 2), st.integers(0, 2)), dy=st.floats(0.5, 4.0),
       mode=st.sampled_from(["none", "other", "raises", "no recompute"]),
       required=st.sampled_from(["none", "throttle_release", "brake"]),
       fallback=st.sampled_from(["response", "response", "brake"]), assess_first=st.booleans())
def test_s2m_decide_is_algorithm_1_with_a_safe_worked_out_first(fps, v, target, cap, kinds, dy, mode, required,
                                                                  fallback, assess_first):
    lay = _layer(cap, fallback)
    ego = ego_state(v)
    obstacles = tuple(_Obstacle(fp, zone=1 + k % 2) for k, fp in enumerate(fps))
    ml = proposal(control=Control(throttle=0.3), plan=_plan(kinds[0], target, dy))
    other = Proposal(control=Control(throttle=0.1), plan=_plan(kinds[1], min(target, cap), dy), meta={})
    lay._begin_tick(0.0, ego)
    cap_now = lay.speed_cap_mps
    if assess_first:  # what assess leaves in the per-tick caches (the covered check, the promotion)
        lay._plan_clear_each(ml, ego, list(obstacles[:1]))

    def recompute(_g):
        if mode == "raises":
            raise RuntimeError("planner crashed")
        return other if mode == "other" else None

    state = LayerState(0.0, ego, obstacles, obstacles, required, cap_now)
    assessment = Assessment(obstacles, obstacles, obstacles, None, required, state, ())
    verdict = lay._decide(assessment, ml, None if mode == "no recompute" else recompute)

    cfg = lay.config
    lookahead = cfg.s2m_lookahead_s * v
    branch, action, level = _expected(lay, ego, list(fps), ml, other, mode, required, cap_now, lookahead)
    assert verdict.s2m and verdict.decision.branch == branch
    assert verdict.decision.action == action
    assert verdict.level == level
    want = polylines([keep_out_polygon(fp, cfg.keep_out_margin_m, cfg.keep_out_shadow_m) for fp in fps])
    arrays = verdict.guardrails.keep_out_arrays  # (read before the polylines: both from the same rings)
    assert len(arrays) == len(want)
    for a, line in zip(arrays, want):
        np.testing.assert_array_equal(a, np.asarray(line, dtype=np.float64), strict=True)
        assert not a.flags.writeable
    assert verdict.guardrails.keep_out == want
    assert verdict.guardrails.speed_cap_mps == cap_now
