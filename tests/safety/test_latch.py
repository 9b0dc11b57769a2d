"""Latched emergency brake (issue 10; safety/latch.py): held until standstill or until the
obstacle has been outside the braking zone for brake_latch_clear_frames frames; no pulsing in
Exp 1 under PS and SS(M2S) (closed loop), next to the mutant without latch (it pulses)."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from synsimplex.lidar.raycast import simulate_range_image
from synsimplex.lidar.sensors import get_sensor
from synsimplex.mission.types import EMERGENCY_BRAKE
from synsimplex.safety.layer import SafetyConfig, SafetyLayer
from tests.safety.helpers import CLOUD, FakeDetector, car, ego_state, lane_change_plan, proposal

SPEC = get_sensor("apollo-32")


@dataclass
class _JudgedDetection:
    obstacles: list
    range_image: object  # a frame the sensor-health monitor judges (healthy empty road)


@dataclass
class JudgedDetector(FakeDetector):
    """The given footprints plus a healthy organized frame, so the health monitor passes each
    frame (the latch counts only in-domain frames as clear: issue 18 item 11)."""

    frame: object = None

    def detect(self, cloud):
        det = super().detect(cloud)
        if self.frame is None:
            self.frame = simulate_range_image(SPEC, [])
        return _JudgedDetection(det.obstacles, self.frame)


def layer(footprints, judged: bool = True, **kw) -> SafetyLayer:
    kw.setdefault("speed_cap_mps", 40.0)  # min(40, v_max_safe): x_min_m of the analysis is known
    # the latch is the subject: its tests need an ML swerve inside D_b that counts as clear, which
    # it does only with Ver blind to the fallback's straight stop (that check brakes for it on its
    # own: tests/safety/test_fallback_path.py)
    kw.setdefault("ver_checks_fallback_path", False)
    det = JudgedDetector(list(footprints)) if judged else FakeDetector(list(footprints))
    return SafetyLayer(SPEC, SafetyConfig(**kw), detector=det, clock=None)


def test_latch_holds_although_the_ml_layer_now_covers_the_obstacle():
    fp = car(10.0)
    lay = layer([fp])
    assert lay.step(0.0, CLOUD, ego_state(12.0), proposal()).level == "brake"
    for k in range(1, 8):  # ML covers it, frames keep seeing it in the zone
        out = lay.step(0.05 * k, CLOUD if k % 2 == 0 else None, ego_state(12.0 - k, x=0.3 * k), proposal(detections=(fp,)))
        assert out.control == EMERGENCY_BRAKE and out.level == "brake" and "latched" in out.reason


def test_latch_releases_at_standstill():
    lay = layer([car(10.0)])
    lay.step(0.0, CLOUD, ego_state(12.0), proposal())
    out = lay.step(0.05, None, ego_state(0.0), proposal(detections=(car(10.0),)))
    assert out.level == "none" and "standstill" in out.reason


def test_latch_releases_after_n_frames_once_the_obstacle_is_gone_where_it_would_be_seen():
    lay = layer([car(10.0)])
    assert lay.step(0.0, CLOUD, ego_state(12.0), proposal()).level == "brake"
    lay.detector.footprints = []  # gone (it moved away), 10 m is within the guaranteed band
    levels = [lay.step(0.1 * k, CLOUD, ego_state(12.0), proposal()).level for k in range(1, 5)]
    assert levels == ["brake", "brake", "none", "none"]  # 3 clear frames: released at the third


def test_latch_holds_when_the_obstacle_vanishes_nearer_than_the_guaranteed_band():
    lay = layer([car(3.0)])
    x_min = lay.v_max_safe(2.4).terms["x_min_m"]
    assert 3.0 < x_min  # the detector does not guarantee detection there
    assert lay.step(0.0, CLOUD, ego_state(3.0), proposal()).level == "brake"
    lay.detector.footprints = []
    assert all(lay.step(0.1 * k, CLOUD, ego_state(3.0), proposal()).level == "brake" for k in range(1, 8))


def test_latch_holds_when_no_frame_is_judged_in_the_domain():
    """Issue 18 item 11: frames the health monitor cannot judge (no organized frame) never show the
    corridor clear; the same run with judged frames releases (the mutant of the old rule)."""
    lay = layer([car(10.0)], judged=False)
    assert lay.step(0.0, CLOUD, ego_state(12.0), proposal()).level == "brake"
    lay.detector.footprints = []
    assert all(lay.step(0.1 * k, CLOUD, ego_state(12.0), proposal()).level == "brake" for k in range(1, 8))
    assert lay.latch.active and lay.latch.frames_clear == 0


def test_latch_holds_when_the_obstacle_vanishes_beyond_d_det():
    """Latched at 25 m/s (zone beyond d_det) on a car 30 m ahead, past d_det (16.9 m for h_min 1 m):
    its vanishing proves nothing, the latch holds (a car at 10 m, within the band, releases:
    test_latch_releases_after_n_frames_once_the_obstacle_is_gone_where_it_would_be_seen)."""
    lay = layer([car(30.0)])
    d_det = lay.v_max_safe(2.4).terms["d_det_m"]
    assert 30.0 > d_det
    assert lay.step(0.0, CLOUD, ego_state(25.0), proposal()).level == "brake"
    lay.detector.footprints = []
    assert all(lay.step(0.1 * k, CLOUD, ego_state(25.0), proposal()).level == "brake" for k in range(1, 8))


def test_latch_holds_when_a_low_obstacle_vanishes():
    """A latched obstacle lower than h_min: the detector need not see it, so it is never clear by
    vanishing; the same obstacle at h_min height releases."""
    from tests.safety.helpers import FakeObstacle

    for z_max, released in ((-SPEC.mount_height_m + 0.5, False), (-SPEC.mount_height_m + 1.2, True)):
        lay = layer([car(10.0)])
        lay.detector.detect = _with_top(lay.detector, z_max, FakeObstacle)
        assert lay.step(0.0, CLOUD, ego_state(12.0), proposal()).level == "brake"
        lay.detector.footprints = []
        levels = [lay.step(0.1 * k, CLOUD, ego_state(12.0), proposal()).level for k in range(1, 5)]
        assert (levels[-1] == "none") is released, levels


def _with_top(det, z_max, fake_obstacle):
    inner = det.detect

    def detect(cloud):
        d = inner(cloud)
        return _JudgedDetection([fake_obstacle(o.footprint, z_max_m=z_max, label=o.label) for o in d.obstacles],
                                d.range_image)
    return detect


def test_mutant_old_vanish_rule_releases_beyond_d_det(monkeypatch):
    """The old rule (vanished = cleared once at or past x_min; no d_det, h_min or frame check):
    the beyond-d_det latch above releases."""
    from synsimplex.safety.latch import BrakeLatch

    def old_rule(self, now, band, h_min_m):
        import shapely

        return band[0] is not None and all(shapely.distance(f, shapely.points(0.0, 0.0)) >= band[0] for f in now)

    monkeypatch.setattr(BrakeLatch, "_vanished_outside", old_rule)
    lay = layer([car(30.0)])
    assert lay.step(0.0, CLOUD, ego_state(25.0), proposal()).level == "brake"
    lay.detector.footprints = []
    assert [lay.step(0.1 * k, CLOUD, ego_state(25.0), proposal()).level for k in range(1, 5)][-1] == "none"


def test_unjudged_frame_never_counts_clear():
    from synsimplex.safety.latch import BrakeLatch

    for in_domain in (False, True):
        latch = BrakeLatch(clear_frames=1, standstill_mps=0.05)
        latch.engage([car(10.0)], ego_state(12.0), [1.5])
        note = latch.update(ego_state(12.0), True, [], lambda o, v: True, 3.1, 16.9, in_domain, 1.0)
        assert (note is not None) is in_domain


def test_one_frame_back_in_the_zone_resets_the_count():
    lay = layer([car(10.0)])
    lay.step(0.0, CLOUD, ego_state(12.0), proposal())
    lay.detector.footprints = []
    lay.step(0.1, CLOUD, ego_state(12.0), proposal())
    lay.step(0.2, CLOUD, ego_state(12.0), proposal())
    lay.detector.footprints = [car(10.0)]
    lay.step(0.3, CLOUD, ego_state(12.0), proposal(detections=(car(10.0),)))
    lay.detector.footprints = []
    assert [lay.step(0.4 + 0.1 * k, CLOUD, ego_state(12.0), proposal()).level for k in range(3)] == ["brake", "brake", "none"]


def test_no_latch_mutant_releases_at_once():
    lay = layer([car(10.0)], brake_latch_clear_frames=0)
    lay.step(0.0, CLOUD, ego_state(12.0), proposal())
    # (the ML layer now sees it and steers around it: sound coverage needs the plan clear of it)
    swerve = lane_change_plan(12.0, length=10.0, start=0.0)
    assert lay.step(0.05, None, ego_state(12.0), proposal(detections=(car(10.0),), plan=swerve)).level == "none"


def _brake_transitions(levels) -> int:
    on = [lv == "brake" for lv in levels]
    return sum(a != b for a, b in zip(on, on[1:]))


@pytest.mark.parametrize("arch", ["ps", "ss-m2s"])
def test_exp1_stops_without_pulsing(arch):
    from synsimplex.sim.runner import run_episode
    from synsimplex.sim.scenarios import load_scenario

    latched = run_episode(load_scenario("exp1_in_lane"), arch, 0)
    mutant = run_episode(load_scenario("exp1_in_lane", {"safety.brake_latch_clear_frames": 0}), arch, 0)
    levels = latched.trace["level"]
    # the obstacle brake: the first brake after a tick without one (the first ticks brake for
    # the speed cap / the first frame)
    first = next(i for i in range(1, len(levels)) if levels[i] == "brake" and levels[i - 1] != "brake")
    assert not latched.collided and set(levels[first:]) == {"brake"}  # held to standstill
    assert _brake_transitions(levels) <= 2
    assert _brake_transitions(mutant.trace["level"]) > 20  # the mutant pulses (issue 10: ~30 pulses)
    assert not mutant.collided
