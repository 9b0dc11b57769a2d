"""Issue 11 fail-safes of the safety layer: every control validated before it is returned, bad
proposals / time / ego state brake with the reason, blind or degraded LiDAR frames (lidar/health.py)
brake and never refresh the frame deadline, a user speed cap never raises v_max_safe."""

from __future__ import annotations

import math

import numpy as np
import pytest

from synsimplex.lidar.health import frame_health
from synsimplex.lidar.io import PointCloud
from synsimplex.lidar.range_image import project
from synsimplex.lidar.raycast import ground_box, simulate, simulate_range_image
from synsimplex.lidar.sensors import get_sensor
from synsimplex.mission.types import EMERGENCY_BRAKE, Control, Proposal
from synsimplex.safety.layer import SafetyConfig, SafetyLayer
from tests.safety.helpers import CLOUD, FakeDetector, car, critical_distance, ego_state, lane_change_plan, lanes, proposal, straight_plan

SPEC = get_sensor("apollo-32")
HDL32 = get_sensor("hdl32")


def forged(throttle=0.4, brake=0.0, steer=0.0) -> Control:
    """A Control with values its constructor would refuse (as a buggy or hostile ML layer could
    hand over through object.__setattr__ or a C extension)."""
    c = Control()
    for k, v in (("throttle", throttle), ("brake", brake), ("steer", steer)):
        object.__setattr__(c, k, v)
    return c


def fake_layer(arch="ps", footprints=(), **kw) -> SafetyLayer:
    kw.setdefault("speed_cap_mps", 40.0)
    kw.setdefault("h_min_m", None)
    return SafetyLayer(SPEC, SafetyConfig.for_architecture(arch, **kw), detector=FakeDetector(list(footprints)), clock=None)


# --- controls --------------------------------------------------------------------------------------


@pytest.mark.parametrize("bad", [dict(throttle=math.nan), dict(throttle=1.5), dict(brake=-0.1), dict(steer=math.inf),
                                 dict(steer=-1.01), dict(throttle=True)])
def test_invalid_ml_control_passed_through_becomes_the_brake(bad):
    out = fake_layer().step(0.0, CLOUD, ego_state(10.0), proposal(control=forged(**bad)))
    assert out.control == EMERGENCY_BRAKE and out.level == "brake" and out.fault == "invalid control"
    assert next(iter(bad)) in out.reason and out.interventions[0] == "brake"


def test_valid_ml_control_is_passed_through_unchanged():
    out = fake_layer().step(0.0, CLOUD, ego_state(10.0), proposal(control=Control(throttle=1.0, steer=-1.0)))
    assert out.control == Control(throttle=1.0, steer=-1.0) and out.fault is None


def test_control_none_in_proposal_brakes_without_attribute_error():
    p = Proposal(control=None, plan=straight_plan(10.0), lanes=lanes())  # type: ignore[arg-type]
    out = fake_layer().step(0.0, CLOUD, ego_state(10.0), p)
    assert out.control == EMERGENCY_BRAKE and out.fault == "bad proposal" and "NoneType" in out.reason


def test_s2m_recompute_with_nan_throttle_is_not_applied():
    fp = car(critical_distance(12.0) - 2.0)
    nan_rc = lambda g: Proposal(control=forged(throttle=math.nan), plan=lane_change_plan(12.0), lanes=lanes())  # noqa: E731
    ok_rc = lambda g: Proposal(control=Control(throttle=0.2), plan=lane_change_plan(12.0), lanes=lanes())  # noqa: E731
    # (Ver blind to the fallback's path, so that a lane change inside D_b is verifiable: the subject
    # is the recomputed control's check, not Ver; tests/safety/test_fallback_path.py)
    kw = dict(ver_checks_fallback_path=False)
    good = fake_layer("ss-s2m", [fp], **kw).step(0.0, CLOUD, ego_state(12.0), proposal(plan=straight_plan(12.0)), ok_rc)
    assert good.branch == "recomputed"  # the same scene with a valid recomputation: applied
    out = fake_layer("ss-s2m", [fp], **kw).step(0.0, CLOUD, ego_state(12.0), proposal(plan=straight_plan(12.0)), nan_rc)
    assert out.control == EMERGENCY_BRAKE and out.fault == "invalid control" and "throttle = nan" in out.reason


def test_internal_error_of_a_stage_fails_safe():
    lay = fake_layer()

    def broken(*_a, **_k):
        raise RuntimeError("stage bug")

    lay._decide = broken  # any stage error -> brake with the reason, no raise
    out = lay.step(0.0, CLOUD, ego_state(10.0), proposal())
    assert out.control == EMERGENCY_BRAKE and out.fault == "internal error" and "stage bug" in out.reason


# --- speed cap --------------------------------------------------------------------------------------


def test_user_speed_cap_never_raises_the_computed_cap():
    computed = SafetyLayer(SPEC, SafetyConfig(), detector=FakeDetector(), clock=None).safe_speed(2.4).v_max_mps
    high = SafetyLayer(SPEC, SafetyConfig(speed_cap_mps=40.0), detector=FakeDetector(), clock=None)
    assert high.safe_speed(2.4).v_max_mps == pytest.approx(computed)  # min(40, computed)
    low = SafetyLayer(SPEC, SafetyConfig(speed_cap_mps=computed - 3.0), detector=FakeDetector(), clock=None)
    assert low.safe_speed(2.4) == pytest.approx(computed - 3.0)
    assert high.v_max_safe(2.4).v_max_mps == low.v_max_safe(2.4).v_max_mps == pytest.approx(computed)
    out = high.step(0.0, CLOUD, ego_state(computed + 3.0), proposal(plan=straight_plan(computed + 3.0)))
    assert out.speed_capped and out.speed_cap_mps == pytest.approx(computed)


# --- sensor health ------------------------------------------------------------------------------------


def _cloud(xyz) -> PointCloud:
    return PointCloud(np.asarray(xyz, dtype=np.float32), source="test")


def _blind_clouds(n=5000):
    return {
        "all-nan": _cloud(np.full((n, 3), np.nan)),
        "all-inf": _cloud(np.full((n, 3), np.inf)),
        "all-origin": _cloud(np.zeros((n, 3))),
    }


@pytest.fixture(scope="module")
def healthy():
    return simulate(HDL32, [])


def _blackout(cloud: PointCloud, half_deg: float) -> PointCloud:
    xyz = cloud.xyz.copy()
    az = np.degrees(np.arctan2(xyz[:, 1], xyz[:, 0]))
    xyz[np.abs(az) <= half_deg] = np.nan
    return PointCloud(xyz, ring=cloud.ring, ring_order=cloud.ring_order, source="blackout")


@pytest.mark.parametrize("name", ["all-nan", "all-inf", "all-origin"])
def test_blind_frame_brakes_and_never_refreshes_the_deadline(name, healthy):
    lay = SafetyLayer(HDL32, SafetyConfig(), clock=None)
    ego = ego_state(10.0)
    assert lay.step(0.0, healthy, ego, proposal(plan=straight_plan(10.0))).level == "none"
    out = lay.step(0.1, _blind_clouds()[name], ego_state(10.0, x=1.0), proposal(plan=straight_plan(10.0)))
    assert out.control == EMERGENCY_BRAKE and out.fault == "lidar health" and "blind frame" in out.reason
    assert lay.last_health.verdict == "blind" and lay.last_health.valid_cells == 0
    # between frames the layer keeps braking: the blind frame did not count as "road clear"
    out = lay.step(0.15, None, ego_state(10.0, x=1.5), proposal(plan=straight_plan(10.0)))
    assert out.control == EMERGENCY_BRAKE and out.fault == "lidar health"
    # the stored frame is still the healthy one at t = 0: once the health fault is cleared by a
    # healthy frame, operation resumes
    assert lay._frame.t_s == 0.0
    assert lay.step(0.2, healthy, ego_state(10.0, x=2.0), proposal(plan=straight_plan(10.0))).level == "none"


@pytest.mark.parametrize("half_deg, verdicts", [(10.0, ("blind", "blackout", "dropout")), (3.0, ("blackout", "dropout"))])
def test_front_sector_blackout_brakes(half_deg, verdicts, healthy):
    lay = SafetyLayer(HDL32, SafetyConfig(), clock=None)
    out = lay.step(0.0, _blackout(healthy, half_deg), ego_state(10.0), proposal(plan=straight_plan(10.0)))
    assert out.control == EMERGENCY_BRAKE and out.fault == "lidar health"
    assert lay.last_health.verdict in verdicts


def test_blackout_behind_the_ego_is_not_a_fault(healthy):
    xyz = healthy.xyz.copy()
    az = np.degrees(np.arctan2(xyz[:, 1], xyz[:, 0]))
    xyz[np.abs(az) >= 60.0] = np.nan  # everything but the front 120 degrees
    lay = SafetyLayer(HDL32, SafetyConfig(), clock=None)
    out = lay.step(0.0, PointCloud(xyz, ring=healthy.ring, ring_order=healthy.ring_order), ego_state(10.0),
                   proposal(plan=straight_plan(10.0)))
    assert out.level == "none" and out.fault is None and lay.last_health.ok


@pytest.mark.parametrize("kw, verdict", [({"dropout": 0.9}, "dropout"), ({"noise_std_m": 5.0}, "noisy"),
                                         ({"noise_std_m": 0.3}, "noisy"), ({"dropout": 0.3}, "dropout")])
def test_degraded_frames_brake(kw, verdict):
    box = ground_box(HDL32.mount_height_m, 40.0, 0.0, 4.5, 1.8, 1.5)
    frame = simulate_range_image(HDL32, [box], rng=np.random.default_rng(1), **kw)
    lay = SafetyLayer(HDL32, SafetyConfig(), clock=None)
    out = lay.step(0.0, frame, ego_state(10.0), proposal(plan=straight_plan(10.0)))
    assert out.control == EMERGENCY_BRAKE and out.fault == "lidar health" and lay.last_health.verdict == verdict


@pytest.mark.parametrize("kw", [{}, {"dropout": 0.05}, {"noise_std_m": 0.015}])
def test_frames_within_the_noise_model_are_healthy(kw):
    box = ground_box(HDL32.mount_height_m, 40.0, 0.0, 4.5, 1.8, 1.5)
    frame = simulate_range_image(HDL32, [box], rng=np.random.default_rng(2), **kw)
    h = frame_health(frame)
    assert h.ok and h.verdict == "ok" and h.expected_cells > 100 and h.valid_share >= 0.9
    assert h.range_noise_m is not None and h.range_noise_m < 0.02


@pytest.mark.parametrize("sigma", [0.05, 0.08])
def test_noise_above_the_proofs_bound_brakes(sigma):
    """Issue 18 item 5: the noise the health check accepts follows from the bound the noise_aware
    derivation uses (lidar.ground.range_noise_bound_m, |e| ≤ 0.02 m for hdl32): the largest robust
    estimate errors within that bound can give, 2·0.02·1.4826/√2 = 0.042 m (alternating-sign noise
    at the bound reaches it and must pass: test_boundary's noise patterns), not 0.1 m; σ 0.05 m (the
    issue's reproduction) brakes, the old 0.1 m limit (mutant) lets it through."""
    from synsimplex.lidar.ground import range_noise_bound_m
    from synsimplex.lidar.health import noise_estimate_limit_m

    frame = simulate_range_image(HDL32, [], rng=np.random.default_rng(5), noise_std_m=sigma)
    cfg = SafetyConfig()
    assert range_noise_bound_m(HDL32) == 0.02
    assert cfg.health_range_noise_limit_m(HDL32) == noise_estimate_limit_m(0.02) == pytest.approx(0.0419, abs=1e-4)
    lay = SafetyLayer(HDL32, cfg, clock=None)
    out = lay.step(0.0, frame, ego_state(10.0), proposal(plan=straight_plan(10.0)))
    assert out.control == EMERGENCY_BRAKE and lay.last_health.verdict == "noisy" and "0.0419 m" in out.reason
    mutant = SafetyLayer(HDL32, SafetyConfig(health_max_range_noise_m=0.1), clock=None)
    assert mutant.step(0.0, frame, ego_state(10.0), proposal(plan=straight_plan(10.0))).level == "none"


def test_health_thresholds_at_the_edge():
    """The dropout test bites at its threshold (not far inside it): a share just above passes,
    just below fails; the noise test likewise around max_range_noise_m."""
    frame = simulate_range_image(HDL32, [], rng=np.random.default_rng(3), dropout=0.2)
    h = frame_health(frame)
    assert frame_health(frame, min_valid_share=h.valid_share).ok
    assert frame_health(frame, min_valid_share=min(1.0, h.valid_share + 1e-3)).verdict == "dropout"
    noisy = simulate_range_image(HDL32, [], rng=np.random.default_rng(4), noise_std_m=0.1)
    sigma = frame_health(noisy, max_range_noise_m=None).range_noise_m
    assert sigma == pytest.approx(0.1, rel=0.1)
    assert frame_health(noisy, max_range_noise_m=sigma * 1.01).ok
    assert frame_health(noisy, max_range_noise_m=sigma * 0.99).verdict == "noisy"


def test_health_counts_and_dict():
    frame = project(_blind_clouds()["all-nan"], HDL32)
    h = frame_health(frame)
    d = h.to_dict()
    assert d["verdict"] == "blind" and d["dropped"]["nonfinite"] == 5000
    assert d["dropped"]["corridor_missing"] == h.expected_cells > 0


def test_health_check_mutant_lets_a_blind_frame_through(healthy):
    """Mutant: with the health check off, the blind frame is trusted as an empty road (issue 11's
    failure) — the health test above is what catches it."""
    lay = SafetyLayer(HDL32, SafetyConfig(health_check=False), clock=None)
    lay.step(0.0, healthy, ego_state(10.0), proposal(plan=straight_plan(10.0)))
    out = lay.step(0.1, _blind_clouds()["all-nan"], ego_state(10.0, x=1.0),
                   proposal(plan=straight_plan(10.0)))
    assert out.level == "none"
