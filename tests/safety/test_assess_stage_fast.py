"""The assess stage's cheaper bookkeeping (issue 19, safety/assessment.py and tracking.py) against
the forms it replaced: ObstacleFields.tracked fills a TrackedObstacle's fields directly, where the
dataclass's frozen ``__init__`` did (the same fields, values and type), and the tick's unseen and
critical obstacles are taken from the unseen indices — they must be exactly the old filters over
every tracked obstacle, ``not o.seen`` and ``o.critical``, on random scenes through the layer.

Mutants tried (each failed here): ``height_m`` and ``n_points`` swapped in ``tracked``
(test_tracked_is_the_dataclass_constructor); the unseen obstacles taken as ``idx_unseen[1:]``
(the first one dropped: test_unseen_and_critical_are_the_old_filters)."""

from __future__ import annotations

import dataclasses

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import box

from synsimplex.lidar.sensors import get_sensor
from synsimplex.safety.layer import SafetyConfig, SafetyLayer
from synsimplex.safety.tracking import ObstacleFields, TrackedObstacle
from synsimplex.safety.braking import is_critical
from tests.safety.helpers import CLOUD, FakeDetector, car, ego_state, lanes, proposal, straight_plan
from tests.safety.test_assessment_fast import _Assess, _config

SPEC = get_sensor("apollo-32")
num = st.floats(allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(num, num, st.booleans(), st.booleans(), num, st.integers(), st.integers(), st.integers(0, 3), st.booleans(),
       st.booleans())
def test_tracked_is_the_dataclass_constructor(dist, cov, seen, ahead, h, n, label, zone, crit, band):
    fp = box(0, 0, 1, 1)
    fields = ObstacleFields(fp, dist, cov, seen, ahead, h, n, label)
    got = fields.tracked(zone, crit, band)
    want = TrackedObstacle(fp, dist, cov, seen, ahead, zone, crit, band, h, n, label)
    assert type(got) is TrackedObstacle
    assert list(vars(got).items()) == list(vars(want).items())  # (the same fields, in the same order)
    with pytest.raises(dataclasses.FrozenInstanceError):
        got.zone = 2  # type: ignore[misc]
    assert vars(fields.tracked()) == vars(TrackedObstacle(fp, dist, cov, seen, ahead, 0, False, False, h, n, label))


def test_tracked_obstacle_has_no_post_init():
    """ObstacleFields.tracked skips ``__init__``: it is right only while the dataclass has nothing
    more to do (no ``__post_init__``, plain fields)."""
    assert not hasattr(TrackedObstacle, "__post_init__")
    assert [f.name for f in dataclasses.fields(TrackedObstacle)] == [
        "footprint", "distance_m", "coverage", "seen", "ahead", "zone", "critical", "in_band", "height_m", "n_points",
        "label"]
    assert all(f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING and f.init
               for f in dataclasses.fields(TrackedObstacle))


obstacle = st.tuples(st.floats(2.0, 90.0), st.floats(-7.0, 7.0), st.booleans())


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(obstacle, min_size=1, max_size=4), st.floats(3.0, 25.0), st.sampled_from(["ps", "ss-m2s", "ss"]),
       st.floats(-2.0, 2.0))
def test_unseen_and_critical_are_the_old_filters(obstacles, v, arch, moved_m):
    """Cars ahead and beside, some covered by an ML box; a frame tick, then a tick between frames
    (the obstacles moved by the ego's motion)."""
    fps = [car(x, y) for x, y, _ in obstacles]
    dets = tuple(fp for fp, (_, _, covered) in zip(fps, obstacles) if covered)
    lay = SafetyLayer(SPEC, SafetyConfig.for_architecture(arch, speed_cap_mps=40.0, h_min_m=None),
                      detector=FakeDetector(fps), clock=None)
    prop = proposal(plan=straight_plan(v), detections=dets, lane_estimate=lanes())
    for t, cloud, ego in ((0.0, CLOUD, ego_state(v)), (0.05, None, ego_state(v, x=moved_m))):
        out = lay.step(t, cloud, ego, prop)
        assert out.fault is None, out.reason
        assert out.unseen == tuple(o for o in out.verified_obstacles if not o.seen)
        assert out.critical == tuple(o for o in out.verified_obstacles if o.critical)
        assert all(not o.seen for o in out.critical)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.sampled_from([5.0, 12.0, 12.0, 19.5, 30.0]), st.integers(0, 2)), min_size=2, max_size=12),
       st.lists(st.floats(0.0, 80.0), min_size=1, max_size=4))
def test_criticality_memo_follows_speed_and_config(ticks, distances):
    """One layer over a run of ticks whose speeds repeat (a capped zone speed) and whose config
    changes: every tick's criticality is is_critical's (the D_b memo keyed by the zone speed, τ, g
    and the config). Mutant tried: the memo keyed by the config alone (failed here)."""
    configs = [_config(brake_ramp_s=0.2), _config(brake_ramp_s=0.2, road_grade_max=0.06), _config(use_s2m=True)]
    layer = _Assess(configs[0], 0.27, 20.0)
    fields = [type("F", (), {"distance_m": d, "ahead": True})() for d in distances]
    for v, c in ticks:
        layer.config = configs[c]
        cfg = layer.config
        ego = ego_state(v)
        oh = ego.front_overhang_m
        got = layer._criticality(ego, fields, layer._zone_speed(v) if c != 2 else None)
        zs, g = layer._zone_speed(v), layer._downhill_mps2()
        la = cfg.s2m_lookahead_s * v if cfg.use_s2m else 0.0
        want = [(bool(is_critical(d, zs, cfg.a_brake_mps2, 0.27, oh, 0.0, scale=cfg.adjust_scale,
                                  offset_m=cfg.adjust_offset_m, ramp_s=cfg.brake_ramp_s, downhill_mps2=g)),
                 bool(is_critical(d, zs, cfg.a_brake_mps2, 0.27, oh, la, scale=cfg.adjust_scale,
                                  offset_m=cfg.adjust_offset_m, ramp_s=cfg.brake_ramp_s, downhill_mps2=g)))
                for d in distances]
        assert got == want
