"""Reference perception (range, noise, misses; lanes) and the controller (pure pursuit, pedals)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from synsimplex.mission.control import ControllerConfig, PathSpeedController
from synsimplex.mission.perception import (
    LaneDetector,
    LaneDetectorConfig,
    ObstacleDetector,
    ObstacleDetectorConfig,
)
from synsimplex.mission.stack import ReferenceStack, merge_config
from synsimplex.mission.types import Control, EgoState, Plan
from synsimplex.sim.world import ObstacleSpec, VehicleParams, World, WorldConfig


def scene():
    obs = (ObstacleSpec.of_kind("car", 30.0, -3.5, object_id=1), ObstacleSpec.of_kind("car", 150.0, 0.0, object_id=2))
    return World(WorldConfig(route_length_m=300), obs, ego_lane=1, initial_speed_mps=10.0).observe()


def test_obstacle_detector_range_and_noise_free_copy():
    o = scene()
    det = ObstacleDetector(ObstacleDetectorConfig(range_m=80.0, position_noise_std_m=0.0))
    found = det.detect(o)
    assert [d.object_id for d in found] == [1]
    assert np.allclose(found[0].footprint, o.objects[0].footprint)


def test_obstacle_detector_noise_and_misses_are_seeded_and_calibrated():
    o = scene()
    cfg = ObstacleDetectorConfig(range_m=80.0, position_noise_std_m=0.2, miss_probability=0.3)
    a, b = ObstacleDetector(cfg, seed=5), ObstacleDetector(cfg, seed=5)
    runs_a = [a.detect(o) for _ in range(2000)]
    runs_b = [b.detect(o) for _ in range(2000)]
    assert [len(r) for r in runs_a] == [len(r) for r in runs_b]
    hit = [r for r in runs_a if r]
    assert len(hit) / 2000 == pytest.approx(0.7, abs=0.04)
    shifts = np.array([np.asarray(r[0].footprint)[0] - np.asarray(o.objects[0].footprint)[0] for r in hit])
    assert shifts.std(axis=0) == pytest.approx([0.2, 0.2], abs=0.02)
    # a rigid shift: the footprint keeps its shape
    d = np.asarray(hit[0][0].footprint) - np.asarray(o.objects[0].footprint)
    assert np.allclose(d, d[0])


def test_lane_detector_default_is_exact_and_noise_is_applied():
    o = scene()
    assert LaneDetector().detect(o) is o.lanes
    noisy = LaneDetector(LaneDetectorConfig(offset_std_m=0.5), seed=1).detect(o)
    dy = np.asarray(noisy.boundaries[0])[:, 1] - np.asarray(o.lanes.boundaries[0])[:, 1]
    assert np.allclose(dy, dy[0]) and abs(dy[0]) > 0
    clipped = LaneDetector(LaneDetectorConfig(range_m=50.0)).detect(o)
    assert max(p[0] for p in clipped.boundaries[0]) <= 50.0


def test_bad_perception_config_names_the_field():
    with pytest.raises(ValueError, match="miss_probability"):
        ObstacleDetectorConfig(miss_probability=1.5)
    with pytest.raises(ValueError, match="offset_std_m"):
        LaneDetectorConfig(offset_std_m=-1)


def ego(v=15.0):
    return EgoState(x_m=0.0, y_m=0.0, heading_rad=0.0, speed_mps=v)


def test_pure_pursuit_steers_towards_the_path_and_straight_on_a_straight_path():
    ctl = PathSpeedController()
    straight = np.stack([np.arange(0, 50, 2.0), np.zeros(25)], 1)
    assert ctl.steer(ego(), straight) == 0.0
    left = straight + np.array([0.0, 2.0])
    left[0] = 0.0
    assert ctl.steer(ego(), left) > 0.0
    right = -left
    right[:, 0] *= -1
    assert ctl.steer(ego(), right) < 0.0
    assert ctl.steer(ego(), np.zeros((1, 2))) == 0.0


def test_pure_pursuit_curvature_matches_the_bicycle_model():
    # an arc of radius R through the origin: the steer that pure pursuit returns drives that arc
    r = 60.0
    th = np.linspace(0, 0.8, 200)
    arc = np.stack([r * np.sin(th), r * (1 - np.cos(th))], 1)
    ctl = PathSpeedController(ControllerConfig(wheelbase_m=4.8, max_steer_rad=0.6))
    steer = ctl.steer(ego(10.0), arc)
    delta = steer * 0.6
    beta = math.atan(0.5 * math.tan(delta))
    assert 2 * math.sin(beta) / 4.8 == pytest.approx(1 / r, rel=1e-3)


@pytest.mark.parametrize("v, target", [(10.0, 15.0), (10.0, 10.0), (10.0, 8.0), (10.0, 0.0), (0.0, 5.0)])
def test_pedals_invert_the_actuator_model(v, target):
    vp = VehicleParams()
    ctl = PathSpeedController(ControllerConfig(max_accel_mps2=vp.max_accel_mps2, brake_decel_mps2=vp.brake_decel_mps2,
                                               coast_decel_mps2=vp.coast_decel_mps2))
    thr, brk = ctl.pedals(ego(v), target)
    coast = vp.coast_decel_mps2 if v > 0 else 0.0
    a_cmd = min(max(target - v, -vp.brake_decel_mps2), vp.max_accel_mps2 - coast)
    assert vp.acceleration(Control(thr, brk), v) == pytest.approx(a_cmd, abs=1e-9)
    assert thr == 0.0 or brk == 0.0


def test_holds_at_standstill():
    thr, brk = PathSpeedController().pedals(ego(0.0), 0.0)
    assert (thr, brk) == (0.0, 1.0)


def test_stack_config_merging_and_errors():
    st = ReferenceStack({"planner": {"cruise_speed_mps": 12.0}, "perception": {"miss_probability": 0.1}}, seed=1)
    assert st.planner_config.cruise_speed_mps == 12.0 and st.perception_config.miss_probability == 0.1
    with pytest.raises(ValueError, match="unknown key 'planer'"):
        ReferenceStack({"planer": {}})
    with pytest.raises(ValueError, match="mission.planner: unknown key 'speed'"):
        ReferenceStack({"planner": {"speed": 3}})
    with pytest.raises(ValueError, match="cruise_speed_mps"):
        ReferenceStack({"planner": {"cruise_speed_mps": -1.0}})
    assert merge_config({"a": {"b": 1}}, {"a": {"b": 2}}) == {"a": {"b": 2}}


def test_stack_proposal_exposes_its_outputs_and_recompute_reuses_the_tick_perception():
    o = scene()
    st = ReferenceStack({"perception": {"position_noise_std_m": 0.3}}, seed=3)
    p = st.step(o)
    assert p.lanes is o.lanes and len(p.detections) == 1 and p.ego_speed_mps == 10.0
    assert isinstance(p.plan, Plan) and isinstance(p.control, Control)
    from synsimplex.mission.types import Guardrails

    r = st.recompute(o, Guardrails())
    assert r is not None and r.detections == p.detections  # same draw, not a second one


def test_control_reuses_the_steer_only_for_the_same_immutable_path_and_look_ahead():
    left = tuple((float(x), 0.05 * x) for x in np.arange(0.0, 40.0, 2.0))
    right = tuple((x, -y) for x, y in left)
    ctl = PathSpeedController()
    fresh = lambda e, path: PathSpeedController().steer(e, np.asarray(path, dtype=np.float64))  # noqa: E731
    for e, path in [(ego(15.0), left), (ego(15.0), left), (ego(3.0), left), (ego(3.0), right), (ego(15.0), right)]:
        assert ctl.control(e, Plan(10.0, 1, path)).steer == fresh(e, path)
    # a mutable polyline edited in place is followed as it is now, not as it was
    mutable = [list(p) for p in left]
    assert ctl.control(ego(15.0), Plan(10.0, 1, mutable)).steer > 0.0
    for p in mutable:
        p[1] = -p[1]
    assert ctl.control(ego(15.0), Plan(10.0, 1, mutable)).steer == fresh(ego(15.0), right) < 0.0


def test_lane_detector_range_clip_follows_the_estimate_it_is_given():
    from synsimplex.mission.types import LaneEstimate

    det = LaneDetector(LaneDetectorConfig(range_m=50.0))
    near = LaneEstimate(boundaries=(((0.0, 1.0), (40.0, 1.0)), ((0.0, -1.0), (40.0, -1.0))), ego_lane=0)
    far = LaneEstimate(boundaries=(((0.0, 1.0), (40.0, 1.0), (60.0, 1.0)), ((0.0, -1.0), (40.0, -1.0), (60.0, -1.0))), ego_lane=0)
    o = scene()
    for lanes in (near, near, far, far, near):
        got = det.detect(type(o)(**{**o.__dict__, "lanes": lanes}))
        assert (got is lanes) == (lanes is near)
        assert all(p[0] <= 50.0 for b in got.boundaries for p in b)
    # boundaries as lists (unhashable) edited in place: the clip sees the new points
    mutable = LaneEstimate(boundaries=([[0.0, 1.0], [40.0, 1.0]], [[0.0, -1.0], [40.0, -1.0]]), ego_lane=0)
    obs = type(o)(**{**o.__dict__, "lanes": mutable})
    assert det.detect(obs) is mutable
    mutable.boundaries[0].append([70.0, 1.0])
    assert det.detect(obs).boundaries[0] == ((0.0, 1.0), (40.0, 1.0))
