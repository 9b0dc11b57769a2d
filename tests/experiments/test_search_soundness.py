"""The searched requirement's coverage-soundness part (issue 20; experiments/search/soundness.py):
its sign and its minimum against hand-computed geometry and against rtamt's STL semantics, and in
closed loop against the layer's own trust decisions (the planted 1.0 m tolerance mutant)."""

from __future__ import annotations

import dataclasses
import math
import random
from types import SimpleNamespace

import pytest
from shapely.geometry import Point, box

from synsimplex.experiments.campaign import load_campaign_spec
from synsimplex.experiments.search.robustness import robustness_fields, run_search_task
from synsimplex.experiments.search.soundness import CoverageTrustMonitor, coverage_depth_m, trust_margin_m

from .test_search import DECOY, _result


def test_the_margin_is_the_signed_distance_from_the_unsound_interval():
    # planted rule: tol_in 1.0 m, sound 0 (adjust = identity): unsound trust for 0 < δ* <= 1
    assert trust_margin_m(3.0, 1.0, 0.0) == pytest.approx(2.0)  # 2 m nearer and it would be trusted
    assert trust_margin_m(0.7, 1.0, 0.0) == pytest.approx(-0.3)  # trusted 0.7 m too far: depth 0.3 to the edge
    assert trust_margin_m(0.4, 1.0, 0.0) == pytest.approx(-0.4)
    assert trust_margin_m(1.0, 1.0, 0.0) == 0.0  # at the rule's edge (trusted, nothing absorbs it)
    assert trust_margin_m(-0.5, 1.0, 0.0) == pytest.approx(0.5)  # a nearer detection: sound trust
    assert trust_margin_m(0.05, math.inf, 0.0) == pytest.approx(-0.05)  # bearing only: every farther one is unsound
    assert trust_margin_m(14.5, math.inf, 0.2) == pytest.approx(-14.3)
    assert trust_margin_m(0.3, 0.5, 0.5) == math.inf  # the sound rule itself: cannot be violated
    assert trust_margin_m(math.inf, 1.0, 0.0) == math.inf  # not coverable at any depth


def _scene(gap_m: float, lateral_m: float = 0.0):
    """A 4 m x 2 m obstacle whose near face is 20 m ahead of the sensor and a larger decoy whose
    near face is ``gap_m`` farther on the same bearing: δ* = ``gap_m`` by construction."""
    obstacle = box(20.0, -1.0 + lateral_m, 24.0, 1.0 + lateral_m)
    decoy = box(20.0 + gap_m, -2.0 + lateral_m, 25.0 + gap_m, 2.0 + lateral_m)
    return obstacle, [list(decoy.exterior.coords)[:-1]]


def test_the_coverage_depth_is_the_decoys_depth_excess():
    for gap in (0.0, 0.3, 1.0, 2.5, 7.0):
        obstacle, dets = _scene(gap)
        assert coverage_depth_m(obstacle, dets, 0.75) == pytest.approx(gap, abs=1e-9)
    obstacle, _ = _scene(1.0)
    off_bearing = [list(box(30.0, 10.0, 35.0, 14.0).exterior.coords)[:-1]]
    assert coverage_depth_m(obstacle, off_bearing, 0.75) == math.inf


def _layer(tol):
    cfg = SimpleNamespace(a_brake_mps2=7.0, adjust_scale=1.0, adjust_offset_m=0.0, brake_ramp_s=0.2,
                          coverage_depth_tolerance_m=tol, coverage_limit=0.75)
    return SimpleNamespace(config=cfg, latency_s=0.3)


def _feed(monitor, layer, gaps, lateral_m=0.0, speed_mps=15.0):
    """Ticks with the obstacle 20 m ahead: in the braking zone at 15 m/s (D_b ≈ 21 m > 20 − 2.4)."""
    for k, gap in enumerate(gaps):
        obstacle, dets = _scene(gap, lateral_m)
        tracked = SimpleNamespace(footprint=obstacle, distance_m=obstacle.distance(Point(0.0, 0.0)), ahead=True,
                                  seen=gap <= 1.0)
        ego = SimpleNamespace(speed_mps=speed_mps, front_overhang_m=2.4, width_m=1.8)
        monitor(layer, 0.05 * k, ego, SimpleNamespace(detections=dets), SimpleNamespace(verified_obstacles=[tracked]))


def test_the_episode_value_is_the_least_part_over_the_ticks_and_matches_rtamt():
    rtamt = pytest.importorskip("rtamt")
    rng = random.Random(3)
    for _ in range(20):
        gaps_cov = [rng.uniform(-0.5, 4.0) for _ in range(6)]
        gaps_road = [rng.uniform(0.2, 6.0) for _ in range(6)]
        monitor = CoverageTrustMonitor()
        _feed(monitor, _layer(1.0), gaps_cov)
        fields = robustness_fields(_result(False, [10.0] * 6, gaps_road), monitor.fields())
        spec = rtamt.StlDiscreteTimeSpecification()
        for name in ("gap", "d", "tin", "ts"):
            spec.declare_var(name, "float")
        spec.spec = "always((gap > 0) and ((tin - d >= 0) -> (ts - d >= 0)))"
        spec.parse()
        trace = {"time": list(range(6)), "gap": gaps_road, "d": gaps_cov, "tin": [1.0] * 6, "ts": [0.0] * 6}
        oracle = spec.evaluate(trace)[0][1]
        assert fields["robustness_m"] == pytest.approx(oracle, abs=1e-6), (gaps_cov, gaps_road)
        assert fields["coverage_margin_m"] == pytest.approx(min(trust_margin_m(g, 1.0, 0.0) for g in gaps_cov),
                                                            abs=1e-6)
    # the sound rule in force: the part never applies and the value is the gap alone
    monitor = CoverageTrustMonitor()
    _feed(monitor, _layer("budget"), [0.5, 0.7])
    assert monitor.fields()["coverage_margin_m"] is None
    assert robustness_fields(_result(False, [1.0], [2.0]), monitor.fields())["robustness_m"] == 2.0
    # no braking decision on it: beside the corridor, or outside the braking zone (at 3 m/s D_b ≈ 2 m)
    for kw in ({"lateral_m": 3.0}, {"speed_mps": 3.0}):
        monitor = CoverageTrustMonitor()
        _feed(monitor, _layer(1.0), [0.5], **kw)
        assert monitor.fields()["coverage_margin_m"] is None, kw
    monitor = CoverageTrustMonitor()
    _feed(monitor, _layer(1.0), [0.5], lateral_m=1.5)  # its edge reaches 0.5 m into the corridor
    assert monitor.fields()["coverage_margin_m"] == pytest.approx(-0.5, abs=0.01)  # (an oblique near point)


def _decoy_task(gap_m: float, tolerance: str | None = None):
    spec = load_campaign_spec(DECOY)
    task = spec.draw_tasks(0)[0]
    values = {"fault.decoy_gap_m": str(gap_m), "fault.type": "replay"}
    if tolerance is not None:
        values["safety.coverage_depth_tolerance_m"] = tolerance
    return dataclasses.replace(task, overrides=tuple((k, values.get(k, v)) for k, v in task.overrides))


def test_closed_loop_the_margin_tracks_the_decoy_and_agrees_with_the_layers_trust(monkeypatch):
    """Draw 0 of the decoy spec (planted 1.0 m rule, replay fault): at a 3 m decoy the layer never
    trusts the obstacle and stops; the value is the coverage margin, positive and below the stop
    gap (the search's gradient towards the hole); at 2 m it trusts it unsoundly and collides; with
    the layer's own rule the part never applies. On every monitored tick the layer's seen flag is
    δ* <= 1.0 m (the fixed rule has no plan check)."""
    seen_ticks = []
    original = CoverageTrustMonitor.__call__

    def spy(self, layer, t_s, ego, proposal, step):
        original(self, layer, t_s, ego, proposal, step)
        seen_ticks.extend(self.per_tick)
        self.per_tick.clear()

    monkeypatch.setattr(CoverageTrustMonitor, "__call__", spy)
    far = run_search_task(_decoy_task(3.0))
    assert far["end_reason"] == "stopped" and far["param_in_envelope"] is True
    assert 0.0 < far["coverage_margin_m"] < far["gap_robustness_m"] and far["coverage_trusted"] is False
    assert far["robustness_m"] == far["coverage_margin_m"]
    near = run_search_task(_decoy_task(2.0))
    assert near["collided"] is True and near["coverage_margin_m"] < 0.0 and near["coverage_trusted"] is True
    assert near["robustness_m"] == near["gap_robustness_m"] < near["coverage_margin_m"]
    assert seen_ticks and {seen for *_, seen in seen_ticks} == {True, False}
    for t, delta, tol_in, _, seen in seen_ticks:
        assert seen == (delta <= tol_in + 1e-9), (t, delta, seen)
    own = run_search_task(_decoy_task(2.0, tolerance="budget"))
    assert own["coverage_margin_m"] is None and own["robustness_m"] == own["gap_robustness_m"] > 0.0
