"""Roads that are not flat (lidar/road.py) and the graded guarantee (issue 18; docs/detectability.md
"Road model"): the graded h_req(x) — the worst case over constant relative slopes within ±γ —
holds on ray-cast graded roads for every preset over its whole line range with bounded worst-case
noise; the flat curve used on those roads (the mutant) misses. Grade changes ahead (crests, sags)
are in the worst case too (a sampled family of one-knot profiles); the curve of constant slopes
only (the mutant) misses on three presets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from synsimplex.lidar import detectability as D
from synsimplex.lidar.ground import ANGLE_NOISE_BOUND_RAD, ROAD_GRADE_CHANGE_BOUND, range_noise_bound_m
from synsimplex.lidar.pipeline import LidarDetector
from synsimplex.lidar.raycast import RaycastError, cast, ground_box
from synsimplex.lidar.road import GradeChange, RoadProfile, cast_on_road, simulate_on_road
from synsimplex.lidar.sensors import get_sensor, preset_names

ROAD = D.RoadModel()
FLAT = D.RoadModel.flat()
#: the steepest relative slope of the default road model, Δz/Δρ
S = math.tan(ROAD.slope_bound_rad)
#: grade changes the noise_aware walk's rise bound admits (ground.ROAD_GRADE_CHANGE_BOUND)
CHANGE = min(2.0 * S, ROAD_GRADE_CHANGE_BOUND)
#: the analysis without grade changes ahead (constant slopes only): the mutant of the grade-change
#: derivation; on these presets and profiles a box on its curve is missed (measured: vlp-32c 29.5 m,
#: waymo-top 25.6–31.3 m, hdl64 38.6 m — the three exceptions stated before the derivation)
CONSTANT_ONLY = D.RoadModel(grade_change_max=0.0)
CONSTANT_ONLY_MISSES = {("vlp-32c", "crest at 10 m"), ("waymo-top", "sag at 20 m"), ("hdl64", "crest at 20 m")}


def _profiles_constant() -> dict[str, RoadProfile]:
    # ±S: the sampled extremes; 0.37·S lies between two sampled slopes (17 samples: steps of S/8)
    return {"+S": RoadProfile.constant(S), "-S": RoadProfile.constant(-S), "0.37S": RoadProfile.constant(0.37 * S)}


def _profiles_changes() -> dict[str, RoadProfile]:
    return {
        "crest at 10 m": RoadProfile((10.0,), (0.0, -S)),
        "sag at 10 m": RoadProfile((10.0,), (0.0, S)),
        "crest at 20 m": RoadProfile((20.0,), (S, S - CHANGE)),
        "sag at 20 m": RoadProfile((20.0,), (-S, -S + CHANGE)),
        "crest at 8 m": RoadProfile((8.0,), (S, S - CHANGE)),
    }


def _profiles_off_grid() -> dict[str, RoadProfile]:
    """Profiles the sampled family does not contain: a knot between the sampled knots with slopes
    between the sampled ones, a crest followed by a sag, and a vertical curve (8 knots)."""
    curve_knots = tuple(12.0 + 3.0 * i for i in range(8))
    curve_slopes = tuple(S - CHANGE * i / 8 for i in range(9))
    return {
        "crest at 13.3 m, off-grid slopes": RoadProfile((13.3,), (0.6 * S, 0.6 * S - 0.9 * CHANGE)),
        "sag at 27.1 m, off-grid slopes": RoadProfile((27.1,), (-0.7 * S, -0.7 * S + 0.8 * CHANGE)),
        "crest at 12 m then sag at 30 m": RoadProfile((12.0, 30.0), (S, S - CHANGE, S - CHANGE / 2)),
        "vertical crest curve 12-33 m": RoadProfile(curve_knots, curve_slopes),
    }


def _boxes_on_curve(spec, road, n: int, width_m: float = 1.8) -> list[tuple]:
    """``n`` facing boxes over the whole graded line range, their tops 1 mm above the curve of
    ``road`` (rows as sweep_detection takes them)."""
    x0, x1 = D.line_range(spec, width_m=width_m, road=road)
    xs = np.linspace(x0 + 0.01, x1, n)
    h = D.required_height(spec, xs, width_m=width_m, road=road)
    return [(float(x), 0.0, 2.0, width_m, float(t) + 0.001, 0.0) for x, t in zip(xs, h) if np.isfinite(t)]


def _missed(spec, rows, profile, seed: int = 1) -> list[float]:
    found = D.sweep_detection(spec, rows, road=profile, range_noise_bound_m=range_noise_bound_m(spec),
                              angle_noise_bound_rad=ANGLE_NOISE_BOUND_RAD, seed=seed)
    return [round(r[0], 2) for r, f in zip(rows, found) if not f]


def test_zero_slope_is_the_flat_caster():
    spec = get_sensor("hdl64")
    boxes = [ground_box(spec.mount_height_m, 12.0, 1.0, 4.0, 1.8, 1.5)]
    a = cast(spec, boxes)
    for road in (GradeChange(10.0, 0.0), RoadProfile.constant(0.0), RoadProfile((5.0, 9.0), (0.0, 0.0, 0.0))):
        b = cast_on_road(spec, boxes, road)
        np.testing.assert_array_equal(a.hit_id, b.hit_id)
        np.testing.assert_allclose(a.range_m, b.range_m, atol=1e-9)


def test_profile_ground_returns_match_a_ray_march():
    """Oracle: march every ray in 1 mm steps and take the first point below the profile."""
    spec = get_sensor("hdl32")
    road = RoadProfile((6.0, 14.0), (0.03, -0.04, 0.05))
    rc = cast_on_road(spec, [], road)
    beta = np.asarray(spec.inclinations)
    t = np.arange(0.0, 60.0, 0.001)
    for i in range(0, beta.shape[0], 3):
        rho, z = t * math.cos(beta[i]), t * math.sin(beta[i])
        below = np.flatnonzero(z <= road.ground_z(rho, spec.mount_height_m))
        expect = t[below[0]] if below.size and spec.min_range_m <= t[below[0]] <= spec.max_range_m else 0.0
        assert rc.range_m[i, 0] == pytest.approx(expect, abs=2e-3), i
    assert GradeChange(8.0, 0.05).profile() == RoadProfile((8.0,), (0.0, 0.05))


@pytest.mark.parametrize("name", preset_names())
def test_graded_curve_holds_on_constant_slopes_and_the_flat_curve_does_not(name):
    """The derived part: constant relative slopes (a grade change at the ego, a pitched sensor)
    within ±γ, bounded worst-case range and angle noise (±bound, random signs), 1.8 m faces over
    the whole line range. Mutant: the flat-plane curve on the same roads misses."""
    spec = get_sensor(name)
    graded, flat = _boxes_on_curve(spec, ROAD, 24), _boxes_on_curve(spec, FLAT, 24)
    mutant_misses = 0
    for label, profile in _profiles_constant().items():
        assert _missed(spec, graded, profile) == [], label
        mutant_misses += len(_missed(spec, flat, profile))
    assert mutant_misses > 0


@pytest.mark.parametrize("name", preset_names())
def test_grade_changes_ahead(name):
    """Crests and sags within the model (slopes within ±γ, changes within the walk's rise bound):
    no miss on the graded curve, which now takes the worst case over grade changes ahead too. The
    mutant — the curve of constant slopes only — misses on the three presets it was known to."""
    spec = get_sensor(name)
    graded = _boxes_on_curve(spec, ROAD, 60)
    for label, profile in _profiles_changes().items():
        assert _missed(spec, graded, profile) == [], label
    mutant = [label for label, profile in _profiles_changes().items() if (name, label) in CONSTANT_ONLY_MISSES]
    if mutant:
        constant_only = _boxes_on_curve(spec, CONSTANT_ONLY, 60)
        for label in mutant:
            assert _missed(spec, constant_only, _profiles_changes()[label]), (label, "the mutant should miss")


@pytest.mark.slow
@pytest.mark.parametrize("name", preset_names())
def test_grade_changes_off_the_sampled_family(name):
    """Profiles between the sampled knots and slopes, two knots and a vertical curve: the sampled
    worst case holds on them too (checked, not derived: docs/detectability.md "Grade changes ahead")."""
    spec = get_sensor(name)
    graded = _boxes_on_curve(spec, ROAD, 60)
    for label, profile in _profiles_off_grid().items():
        assert _missed(spec, graded, profile) == [], label


@pytest.mark.slow
@pytest.mark.parametrize("name", preset_names())
def test_graded_curve_dense_grid_and_narrow_faces(name):
    """Heavier: 80 boxes, 1.8 m and 0.5 m faces, two noise draws, on the constant-slope roads."""
    spec = get_sensor(name)
    for width in (1.8, 0.5):
        try:
            rows = _boxes_on_curve(spec, ROAD, 80, width_m=width)
        except D.DetectabilityError:  # the narrow face has no line range on this sensor
            continue
        for label, profile in _profiles_constant().items():
            for seed in (1, 2):
                assert _missed(spec, rows, profile, seed) == [], (width, label, seed)


def test_empty_graded_road_has_no_obstacle():
    for name in ("hdl64", "hdl32", "carla-64"):
        spec = get_sensor(name)
        for profile in (*_profiles_constant().values(), *_profiles_changes().values()):
            assert LidarDetector(spec).detect(simulate_on_road(spec, [], profile)).obstacles == [], (name, profile)


def test_bad_profile_names_the_field():
    with pytest.raises(RaycastError, match="slope"):
        GradeChange(5.0, 1.5)
    with pytest.raises(RaycastError, match="change_at_m"):
        GradeChange(-1.0, 0.01)
    with pytest.raises(RaycastError, match="knots_m"):
        RoadProfile((5.0, 3.0), (0.0, 0.1, 0.0))
    with pytest.raises(RaycastError, match="slopes"):
        RoadProfile((5.0,), (0.0,))
