"""The noise-free lane detector hands back its last clipped estimate for the same input object
(issue 19, loop10: it rebuilt the clipped estimate every tick while the ego's heading was not 0).

Oracle: the range clip written out by hand (points with x > range_m dropped, at least two kept,
y + 0.0 as the detector's zero offset adds it), compared by ``repr`` (signed zeros count).
Mutants caught (each tried by hand): the memo without its input-identity test (B gets A's
clip), the memo for noisy detectors too (the same draw twice), and the memo for unhashable
boundaries (an in-place edit not seen)."""

from __future__ import annotations

from synsimplex.mission.perception import LaneDetector, LaneDetectorConfig
from synsimplex.mission.types import EgoState, LaneEstimate, Observation


def _obs(lanes) -> Observation:
    return Observation(t_s=0.0, ego=EgoState(0.0, 0.0, 0.0, 10.0), objects=(), lanes=lanes, lane_width_m=3.5,
                       n_lanes=len(lanes.boundaries) - 1)


def _clip(lanes: LaneEstimate, range_m: float) -> LaneEstimate:
    out = []
    for b in lanes.boundaries:
        kept = [p for p in b if p[0] <= range_m]
        if len(kept) < 2:
            kept = list(b[:2])
        out.append(tuple((float(x), float(y) + 0.0) for x, y in kept))
    return LaneEstimate(boundaries=tuple(out), ego_lane=lanes.ego_lane)


def _estimate(shift: float, n: int = 12) -> LaneEstimate:
    xs = [-10.0 + 10.0 * i + shift for i in range(n)]
    return LaneEstimate(boundaries=tuple(tuple((x, y - 0.01 * x) for x in xs) for y in (3.5, -0.0, -3.5)), ego_lane=0)


def test_noise_free_clip_is_the_hand_clip_and_reused_only_for_the_same_object():
    det = LaneDetector(LaneDetectorConfig(range_m=95.0))
    a, b, c = _estimate(0.0), _estimate(0.25), _estimate(0.0)  # c equals a, another object
    prev_lanes = prev_got = None
    for lanes in (a, a, b, a, c, c, b):
        got = det.detect(_obs(lanes))
        assert repr(got) == repr(_clip(lanes, 95.0))
        if lanes is prev_lanes:
            assert got is prev_got  # the same input object again: the same estimate object
        prev_lanes, prev_got = lanes, got
    # within range: the input itself, as before
    near = LaneEstimate(boundaries=(((0.0, 1.0), (40.0, 1.0)), ((0.0, -1.0), (40.0, -1.0))), ego_lane=0)
    assert det.detect(_obs(near)) is near
    assert repr(det.detect(_obs(a))) == repr(_clip(a, 95.0))


def test_noisy_detector_draws_anew_for_the_same_object():
    det = LaneDetector(LaneDetectorConfig(range_m=95.0, offset_std_m=0.3), seed=3)
    a = _estimate(0.0)
    first, second = det.detect(_obs(a)), det.detect(_obs(a))
    assert first != second and first is not second


def test_unhashable_boundaries_are_clipped_afresh_after_an_edit():
    det = LaneDetector(LaneDetectorConfig(range_m=50.0))
    mutable = LaneEstimate(boundaries=([[0.0, 1.0], [40.0, 1.0], [60.0, 1.0]], [[0.0, -1.0], [40.0, -1.0], [60.0, -1.0]]),
                           ego_lane=0)
    obs = _obs(mutable)
    assert det.detect(obs).boundaries[0] == ((0.0, 1.0), (40.0, 1.0))
    mutable.boundaries[0][1][0] = 45.0
    assert det.detect(obs).boundaries[0] == ((0.0, 1.0), (45.0, 1.0))
