"""Ground labelling on a flat road for every sensor preset of the registry (issue 12 item 3;
docs/lidar.md "Presets"): every downward beam's ground return out to the preset's max range
(pandar64 / vlp-32c: 195 m / 149 m) is ground, noise-free for every method and under the
stated bounded noise for ``noise_aware``; a box does not turn the road seen past it into obstacles
under ``noise_aware`` — the ``verified`` rule does (its scan stops at the box by design: the
pandar64 phantoms at 146 m / 195 m of an earlier note), the mutant that shows the check can fail."""

from __future__ import annotations

import numpy as np
import pytest

from synsimplex.lidar.ground import ANGLE_NOISE_BOUND_RAD, range_noise_bound_m
from synsimplex.lidar.ground_methods import METHODS
from synsimplex.lidar.pipeline import DetectorConfig, LidarDetector
from synsimplex.lidar.raycast import GROUND_HIT, cast, facing_box, simulate, with_bounded_range_noise
from synsimplex.lidar.sensors import get_sensor, preset_names

PRESETS = preset_names()


def test_the_registry_holds_the_issue_presets():
    assert {"hdl64", "hdl32", "vlp16", "vlp-32c", "os1-64", "os1-128", "pandar64"} <= set(PRESETS)


@pytest.mark.parametrize("name", PRESETS)
def test_flat_road_is_ground_out_to_max_range(name):
    spec = get_sensor(name)
    rc = cast(spec, [])
    rho = np.hypot(rc.xyz[..., 0], rc.xyz[..., 1])
    ground_rows = (rc.hit_id == GROUND_HIT).any(axis=1)
    # every beam that points below the horizon and meets the road within max range returns from it
    inc = np.asarray(spec.inclinations)
    reach = (inc < 0) & (spec.mount_height_m / np.sin(-np.minimum(inc, -1e-9)) <= spec.max_range_m)
    assert np.array_equal(ground_rows, reach)
    cloud = simulate(spec, [])
    for method in METHODS:  # every registered ground remover
        det = LidarDetector(spec, DetectorConfig(ground_method=method)).detect(cloud)
        ri = det.range_image
        assert ri.n_valid == int((rc.hit_id == GROUND_HIT).sum())
        assert np.array_equal(det.ground, ri.valid), f"{name}/{method}: {int((ri.valid & ~det.ground).sum())} non-ground"
        assert det.obstacles == []
    assert rho[rc.hit_id == GROUND_HIT].max() > 0.5 * min(spec.max_range_m, 120.0)


@pytest.mark.parametrize("name", PRESETS)
def test_flat_road_is_ground_under_bounded_noise(name):
    spec = get_sensor(name)
    det = LidarDetector(spec)
    for seed in (0, 1):
        for extreme in (True, False):
            cloud = with_bounded_range_noise(simulate(spec, []), range_noise_bound_m(spec), np.random.default_rng(seed),
                                             extreme=extreme, angle_bound_rad=ANGLE_NOISE_BOUND_RAD)
            d = det.detect(cloud)
            assert np.array_equal(d.ground, d.range_image.valid) and d.obstacles == [], (seed, extreme)


def _phantoms(spec, method, x_m=10.0, h_m=1.0):
    box = facing_box(spec.mount_height_m, 0.0, x_m, 0.0, 2.0, 1.8, h_m)
    near_box = box.footprint().buffer(0.5)
    det = LidarDetector(spec, DetectorConfig(ground_method=method)).detect(simulate(spec, [box]))
    assert any(o.footprint.intersects(near_box) for o in det.obstacles)  # the box itself is found
    return sorted(round(o.distance_m, 1) for o in det.obstacles if not o.footprint.intersects(near_box))


@pytest.mark.parametrize("name", PRESETS)
def test_road_past_a_box_stays_ground(name):
    spec = get_sensor(name)
    assert _phantoms(spec, "noise_aware") == []


def test_verified_rule_turns_the_road_past_a_box_into_obstacles():
    """The mutant / the earlier note: under ``verified`` the column scan ends at the box, so the
    far road the beams above it reach (pandar64: ρ 98–195 m) is left non-ground."""
    far = _phantoms(get_sensor("pandar64"), "verified")
    assert 146.8 in far and 195.1 in far


@pytest.mark.parametrize(("name", "x_m", "h_m", "seed", "box_found"), [
    ("os1-64", 4.0, 1.0, 0, True), ("os1-64", 4.0, 0.5, 1, True), ("os1-64", 4.0, 0.5, 2, True),
    ("os1-128", 5.0, 0.3, 0, True), ("os1-128", 5.0, 0.3, 2, False),
])
def test_road_past_a_climbed_face_restarts_under_bounded_noise(name, x_m, h_m, seed, box_found):
    """Dense beams: near the sensor a face's returns are closer together than the noise slack, so
    the noisy flat test lets the walk climb the face and its restart reference climbs with it; the
    road past the box then never restarted and turned into obstacles (before the second, noise-free
    reference ``z_low`` in ground.py: os1-64 1–9 phantoms per scene, at up to 92.5 m; os1-128 1–2
    next to the box). The os1-128 box (0.3 m at 5 m) lies in that sensor's blind zone (its 1.5 m
    line starts at 8.4 m): seed 2 finds it neither way (the old near "detection" was the phantom)."""
    spec = get_sensor(name)
    box = facing_box(spec.mount_height_m, 0.0, x_m, 0.0, 2.0, 1.8, h_m)
    near_box = box.footprint().buffer(0.5)
    cloud = with_bounded_range_noise(simulate(spec, [box]), range_noise_bound_m(spec), np.random.default_rng(seed),
                                     angle_bound_rad=ANGLE_NOISE_BOUND_RAD)
    obstacles = LidarDetector(spec).detect(cloud).obstacles
    assert any(o.footprint.intersects(near_box) for o in obstacles) == box_found
    assert [round(o.distance_m, 1) for o in obstacles if not o.footprint.intersects(near_box)] == []
