"""The obstacle model (issue 18; docs/detectability.md "Obstacle model"): the smallest obstacle of
interest is configuration (SafetyConfig.h_min_m / obstacle_width_m / obstacle_gap_m), the layer's
v_max_safe follows it, the per-class table is measured by experiments/obstacle_classes.py, and a
thin, sparse object — a ray-cast bicycle, wheels and frame as thin boxes — is a stated case
outside the guarantee."""

from __future__ import annotations

import math

import pytest
from shapely.ops import unary_union

from synsimplex.experiments import obstacle_classes as OC
from synsimplex.lidar import detectability as D
from synsimplex.lidar.pipeline import LidarDetector
from synsimplex.lidar.raycast import Box, simulate
from synsimplex.lidar.sensors import get_sensor
from synsimplex.safety.config import SafetyConfig, SafetyConfigError
from synsimplex.safety.layer import SafetyLayer


def bicycle(mount_height_m: float, x_m: float, yaw_rad: float) -> list[Box]:
    """A bicycle standing on the road at distance ``x_m`` (m; its centre), heading ``yaw_rad``:
    two wheels (0.68 m discs as 4 cm slabs — more surface than spokes give), top, down and seat
    tubes, fork, a 0.6 m handlebar at 1.02–1.05 m and a saddle. (u along the bike, v across.)"""
    parts = [  # (u, v, z bottom, length u, width v, height), m
        (-0.55, 0.0, 0.0, 0.68, 0.04, 0.68), (0.55, 0.0, 0.0, 0.68, 0.04, 0.68),
        (0.0, 0.0, 0.78, 0.60, 0.03, 0.03), (-0.02, 0.0, 0.34, 0.62, 0.035, 0.035),
        (-0.22, 0.0, 0.34, 0.03, 0.03, 0.62), (0.45, 0.0, 0.34, 0.03, 0.03, 0.70),
        (0.47, 0.0, 1.02, 0.04, 0.60, 0.03), (-0.25, 0.0, 0.96, 0.25, 0.14, 0.05),
    ]
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return [Box((x_m + c * u - s * v, s * u + c * v, -mount_height_m + zb + 0.5 * h), (lu, lv, h), yaw_rad)
            for u, v, zb, lu, lv, h in parts]


def _detected(spec, boxes) -> bool:
    fp = unary_union([b.footprint() for b in boxes]).buffer(0.05)
    return any(o.footprint.intersects(fp) for o in LidarDetector(spec).detect(simulate(spec, boxes)).obstacles)


def test_bicycle_end_on_is_outside_the_guarantee():
    """Stated case: a bicycle ridden ahead of the ego (end-on: a 4 cm wheel, a 0.6 m handlebar)
    is missed on the HDL-32E from 10 m, well inside the car's and the pedestrian target's d_det;
    seen side-on at the same distance it is found. The guarantee covers solid faces only."""
    spec = get_sensor("hdl32")
    assert D.detection_distance(spec, 1.0) > 10.0 + 5.0  # inside the car's guarantee
    assert D.detection_distance(spec, 1.5, width_m=0.5) > 10.0 + 5.0  # and the pedestrian target's
    assert _detected(spec, bicycle(spec.mount_height_m, 6.0, 0.0))
    assert not _detected(spec, bicycle(spec.mount_height_m, 10.0, 0.0))
    assert _detected(spec, bicycle(spec.mount_height_m, 10.0, math.pi / 2))
    # a solid pedestrian-sized box at that distance is found (the model's obstacle)
    ped = Box((10.0 + 0.15, 0.0, -spec.mount_height_m + 0.75), (0.3, 0.5, 1.5))
    assert _detected(spec, [ped])


def test_obstacle_width_is_configuration_and_sets_the_layers_cap():
    spec = get_sensor("hdl32")
    car = SafetyLayer(spec, SafetyConfig()).v_max_safe(2.4)
    ped = SafetyLayer(spec, SafetyConfig(h_min_m=1.5, obstacle_width_m=0.5)).v_max_safe(2.4)
    assert car.terms["width_m"] == 1.8 and ped.terms["width_m"] == 0.5
    assert ped.v_max_mps < car.v_max_mps  # the narrower target is guaranteed over a shorter range
    assert car.terms["road"] == D.RoadModel().to_dict()  # the layer states its graded road
    for bad in ({"obstacle_width_m": 0.0}, {"obstacle_width_m": float("nan")}, {"obstacle_gap_m": -1.0}):
        with pytest.raises(SafetyConfigError, match=next(iter(bad))):
            SafetyConfig(**bad)


def test_class_table_is_the_layers_guarantee(capsys):
    rows = {(r["sensor"], r["class"]): r for r in OC.table(["hdl32"])}
    cfg = SafetyConfig(h_min_m=1.5, obstacle_width_m=0.5)
    layer = SafetyLayer(get_sensor("hdl32"), cfg).v_max_safe(OC.FRONT_OVERHANG_M)
    assert rows[("hdl32", "pedestrian")]["graded"]["v_max_safe_mps"] == pytest.approx(layer.v_max_mps)
    car = rows[("hdl32", "car")]
    assert car["graded"]["d_det_m"] < car["flat"]["d_det_m"]
    assert OC.main(["--sensor", "hdl32"]) == 0 and "| hdl32 |" in capsys.readouterr().out
    assert OC.main(["--sensor", "nope"]) == 2 and "--sensor" in capsys.readouterr().err
