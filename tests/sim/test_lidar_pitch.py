"""A pitched simulated LiDAR (sim/lidar_pitch.py; docs/simulator.md "Road grade and sensor pitch"):
the frame the world delivers against the independent graded-road caster (lidar/road.py), its
frame delta, and the run-time monitor inside / outside the road model's bound."""

from __future__ import annotations

import math

import numpy as np
import pytest

from synsimplex.lidar.health import frame_health
from synsimplex.lidar.io import PointCloud
from synsimplex.lidar.range_image import RangeImage
from synsimplex.lidar.raycast import GROUND_HIT, beam_directions
from synsimplex.lidar.road import RoadProfile, cast_on_road
from synsimplex.lidar.road_model import RoadModel
from synsimplex.lidar.sensors import get_sensor
from synsimplex.sim.scenarios import load_scenario
from synsimplex.sim.world import LidarMountConfig, ObstacleSpec, World, WorldConfig, WorldError

#: the default road model's bound on the road ahead relative to the sensor: atan(2 %) + 0.5°
GAMMA_DEG = math.degrees(math.atan(0.02)) + 0.5


def _frame(sensor: str, pitch_deg: float, obstacles=(), organized: bool = True):
    mount = LidarMountConfig(get_sensor(sensor), organized=organized, pitch_rad=math.radians(pitch_deg))
    world = World(WorldConfig(lidar=mount), obstacles, ego_lane=1, initial_speed_mps=10.0)
    return world.lidar_frame()


@pytest.mark.parametrize("sensor", ["carla-64", "hdl64"])
@pytest.mark.parametrize("pitch_deg", [GAMMA_DEG, -GAMMA_DEG, 3.0, -0.7])
def test_a_pitched_flat_world_frame_is_the_graded_road_caster_up_to_the_stated_tilt_term(sensor, pitch_deg):
    """Nose down by δ on flat ground = the road rising at tan δ ahead of a level sensor
    (``cast_on_road``), every ground range 1/cos δ longer (the plane is H, not H·cos δ, from the
    sensor): the tilt approximation the docs state, |Δr| ≤ r·(1/cos δ − 1) (≤ 1.4·10⁻³·r at 3°)."""
    spec = get_sensor(sensor)
    frame = _frame(sensor, pitch_deg)
    d = math.radians(pitch_deg)
    road = cast_on_road(spec, [], RoadProfile.constant(math.tan(d)))
    ground = road.hit_id == GROUND_HIT
    assert ground.sum() > 1000
    np.testing.assert_array_equal(frame.range_m > 0, ground)  # the same cells return
    r_road, r_frame = road.range_m[ground], frame.range_m[ground].astype(np.float64)
    tilt = r_road * (1.0 / math.cos(d) - 1.0)
    assert np.all(np.abs(r_frame - r_road) <= tilt + 1e-4 * r_road)
    assert np.allclose(r_frame * math.cos(d), r_road, rtol=2e-7, atol=1e-5)  # the exact relation
    # the opposite sign (a sign error of the pitch) is far outside that tolerance
    flipped = cast_on_road(spec, [], RoadProfile.constant(-math.tan(d)))
    both = ground & (flipped.hit_id == GROUND_HIT)
    err = np.abs(frame.range_m[both] - flipped.range_m[both]) - flipped.range_m[both] * (1.0 / math.cos(d) - 1.0)
    assert (ground != (flipped.hit_id == GROUND_HIT)).any() or err.max() > 1.0


def test_the_frame_is_reported_at_the_nominal_beams_and_the_layers_spec_is_not_pitched():
    spec = get_sensor("carla-64")
    frame = _frame("carla-64", 1.2)
    assert frame.spec == spec
    valid = frame.range_m > 0
    expect = beam_directions(spec) * frame.range_m.astype(np.float64)[..., None]
    np.testing.assert_allclose(frame.xyz[valid], expect[valid], atol=2e-5)
    incl = np.arctan2(frame.xyz[..., 2], np.hypot(frame.xyz[..., 0], frame.xyz[..., 1]))
    rows = np.nonzero(valid)[0]
    np.testing.assert_allclose(incl[valid], spec.inclinations[rows], atol=1e-5)


def test_pitch_zero_is_the_unpitched_frame_array_for_array():
    box = [ObstacleSpec.of_kind("car", 30.0, -3.5)]
    a, b = _frame("hdl64", 0.0, box), _frame("hdl64", -0.0, box)
    np.testing.assert_array_equal(a.range_m, b.range_m)
    np.testing.assert_array_equal(a.xyz, b.xyz)
    assert a.delta is not None and a.delta.holds_for(a)


def test_the_frame_delta_is_recomputed_against_the_reported_empty_road():
    box = [ObstacleSpec.of_kind("car", 30.0, -3.5)]
    frame = _frame("hdl64", 1.0, box)
    delta = frame.delta
    assert delta is not None and delta.holds_for(frame) and delta.base.spec == frame.spec
    outside = np.setdiff1d(np.arange(frame.shape[1]), delta.columns)
    np.testing.assert_array_equal(frame.range_m[:, outside], delta.base.range_m[:, outside])
    np.testing.assert_array_equal(frame.xyz[:, outside], delta.base.xyz[:, outside])
    empty = _frame("hdl64", 1.0)
    np.testing.assert_array_equal(delta.base.xyz, empty.xyz)  # the base is the reported empty road
    # the box columns differ from the empty road: the box is there
    assert (frame.range_m[:, delta.columns] != empty.range_m[:, delta.columns]).any()


def test_the_delta_path_reports_the_same_coordinates_as_the_whole_image_recomputed():
    """Only the delta's columns are recomputed (the rest copied from the reported base): the same
    float32 coordinates, cell for cell, as recomputing every cell from the ranges."""
    from synsimplex.sim.lidar_pitch import _nominal_xyz

    for pitch in (1.0, -GAMMA_DEG):
        frame = _frame("hdl64", pitch, [ObstacleSpec.of_kind("car", 25.0, 0.0), ObstacleSpec.of_kind("car", 40.0, 3.5, object_id=2)])
        assert frame.delta is not None and frame.delta.holds_for(frame) and frame.delta.columns.size
        np.testing.assert_array_equal(frame.xyz, _nominal_xyz(frame.spec, frame.range_m))


def test_an_unorganized_pitched_frame_has_the_organized_frames_points():
    box = [ObstacleSpec.of_kind("car", 25.0, -3.5)]
    image = _frame("carla-64", -1.3, box)
    cloud = _frame("carla-64", -1.3, box, organized=False)
    assert isinstance(image, RangeImage) and isinstance(cloud, PointCloud)
    pts = image.xyz[image.range_m > 0]
    assert len(pts) == len(cloud.xyz)
    np.testing.assert_allclose(np.sort(pts, axis=0), np.sort(cloud.xyz, axis=0), atol=1e-4)


def _layer_health(frame, spec):
    """frame_health as the safety layer calls it (safety/sensing.py): the detector's ground labels,
    the layer's road model, self-occlusion and noise limit."""
    from synsimplex.lidar.pipeline import LidarDetector
    from synsimplex.safety.layer import SafetyConfig

    cfg = SafetyConfig()
    det = LidarDetector(spec).detect(frame)
    return frame_health(frame, ground=det.ground, road=cfg.road_model, min_ground_distance_m=cfg.health_self_occlusion_m,
                        max_range_noise_m=cfg.health_range_noise_limit_m(spec))


@pytest.mark.parametrize("sensor", ["carla-64", "hdl64", "hdl32"])
def test_health_accepts_a_pitch_within_the_road_model_and_flags_one_beyond_it(sensor):
    """Within ±γ (both signs) healthy; beyond it flagged: nose up (the road ahead falls away) the
    ground beams return beyond the wedge or not at all, nose down (it rises) the returns the
    detector labels ground lie nearer than any modelled road ('ground above the road model')."""
    spec, road = get_sensor(sensor), RoadModel()
    assert math.degrees(road.slope_bound_rad) == pytest.approx(GAMMA_DEG)
    for pitch in (GAMMA_DEG, -GAMMA_DEG, 0.0):
        h = _layer_health(_frame(sensor, pitch), spec)
        assert h.ok, (pitch, h.reason)
    for pitch in (2.5, 3.0, -2.5, -3.0):
        h = _layer_health(_frame(sensor, pitch), spec)
        assert not h.ok and h.verdict in ("off_model", "dead_beam"), (pitch, h.reason)


@pytest.mark.parametrize("sensor", ["carla-64", "hdl64"])
@pytest.mark.parametrize("pattern", ["rows-inv/rows", "far/down", "far/up", "near/up"])
def test_a_pitch_at_the_bound_with_bounded_worst_case_noise_is_healthy(sensor, pattern):
    """Issue 18 (found by the graded boundary campaign: 6 of 818 in-envelope stops 50-86 m short at
    pitch −1.636°): a pitched sensor's road lies at the perpendicular distance H, farther along every
    ray than the road sheared about the contact point by 1/cos γ, so the far plane of the wedge is
    taken there (road_model.ground_range_interval)."""
    spec = get_sensor(sensor)
    for pitch in (-1.645, 1.645):
        h = _layer_health(_frame_with_noise(sensor, pitch, pattern), spec)
        assert h.ok, (pitch, h.reason)


def test_mutant_the_sheared_far_plane_puts_a_pitched_return_beyond_the_model():
    """The far plane through the contact point (the wedge before): hdl64's lowest beam at pitch
    −1.636° with every range +σ lies beyond it (by ≈ 2.4 mm); the rotated far plane holds it."""
    from synsimplex.lidar.ground import range_noise_bound_m
    from synsimplex.lidar.health.frame import monitored_road
    from synsimplex.lidar.road_model import ground_range_interval, plane_hit_range

    spec = get_sensor("hdl64")
    frame = _frame_with_noise("hdl64", -1.636, "far/down")
    row, sigma, road = spec.n_beams - 2, range_noise_bound_m(spec), monitored_road(RoadModel())
    col = 0  # straight ahead; the monitor tests each return along its own (noisy) ray
    worst = float(frame.range_m[row, col])
    x, y, z = (float(v) for v in frame.xyz[row, col])
    incl = math.atan2(z, math.hypot(x, y))
    sheared_far = float(plane_hit_range(incl, spec.mount_height_m, -road.slope_bound_rad)) + sigma
    _near, far = ground_range_interval(np.array([incl]), spec.mount_height_m, road, sigma)
    assert sheared_far < worst < float(far[0]), (sheared_far, worst, float(far[0]))


def _frame_with_noise(sensor: str, pitch_deg: float, pattern: str):
    mount = LidarMountConfig(get_sensor(sensor), organized=True, pitch_rad=math.radians(pitch_deg), noise_pattern=pattern)
    return World(WorldConfig(lidar=mount), (), ego_lane=1, initial_speed_mps=10.0).lidar_frame()


def test_without_ground_labels_a_nose_down_pitch_beyond_the_model_reads_as_something_in_the_way():
    """frame_health alone (no detector ground labels) takes a return nearer than the wedge for an
    obstacle in the way, so it does not flag a road rising too steeply; the layer passes the
    labels (previous test)."""
    h = frame_health(_frame("hdl64", 3.0), road=RoadModel())
    assert h.ok


def test_the_pitch_is_a_scenario_option_and_bad_values_name_the_field():
    wc = load_scenario("exp1_in_lane", {"lidar.pitch_deg": "1.5"}).world_config()
    assert wc.lidar.pitch_rad == pytest.approx(math.radians(1.5))
    assert load_scenario("exp1_in_lane", {}).world_config().lidar.pitch_rad == 0.0
    with pytest.raises(WorldError, match="pitch_rad"):
        LidarMountConfig(get_sensor("hdl64"), pitch_rad=0.5)
    with pytest.raises(Exception, match="pitch_deg"):
        load_scenario("exp1_in_lane", {"lidar.pitch_deg": "12"})


def test_the_detector_on_the_delta_path_finds_what_the_full_path_finds():
    from dataclasses import replace

    from synsimplex.lidar.pipeline import LidarDetector

    spec = get_sensor("hdl64")
    frame = _frame("hdl64", GAMMA_DEG, [ObstacleSpec.of_kind("car", 28.0, -3.5)])
    fast = LidarDetector(spec).detect(frame)
    full = LidarDetector(spec).detect(replace(frame, delta=None))
    assert len(fast.obstacles) == len(full.obstacles) >= 1
    for a, b in zip(fast.obstacles, full.obstacles):
        assert (a.n_points, a.distance_m, a.z_min_m, a.z_max_m) == (b.n_points, b.distance_m, b.z_min_m, b.z_max_m)
        np.testing.assert_array_equal(a.points, b.points)
