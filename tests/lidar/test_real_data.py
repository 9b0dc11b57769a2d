"""Issue 12 "done when" on the shared real sweeps (experiments/real_data.py, docs/real-data.md):
with the annotations as a perfect ML layer, no road-surface obstacle in the ego lane within the
braking distance at 15 m/s under the default ground method, and recall of annotated objects
(≥ 15 returns, ≤ 40 m) ≥ 0.95 and not below the verified rule's. The old verified rule (the
mutant) fails the first check on every shared sweep; the noise-aware rule without its road-grade
bound fails the recall on nuScenes."""

from __future__ import annotations

import warnings

import pytest

from synsimplex.experiments import real_data as RD
from synsimplex.lidar.detectability import box_required_height
from synsimplex.lidar.ground import ROAD_GRADE_CHANGE_BOUND as RD_GRADE_BOUND
from synsimplex.lidar.annotated_boxes import load_annotations
from synsimplex.lidar.pipeline import DetectorConfig
from synsimplex.lidar.raycast import Box
from synsimplex.lidar.sensors import get_sensor
from synsimplex.safety.layer import SafetyConfig

SWEEPS = RD.shared_sweeps()
pytestmark = pytest.mark.skipif(len(SWEEPS) < 4, reason="shared real sweeps not present (../shared/data)")
DEFAULT = DetectorConfig().ground_method


@pytest.fixture(scope="module")
def results():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return {(s.name, m): RD.analyse(s, m) for s in SWEEPS for m in (DEFAULT, "verified")}


def _road_alarms(r: RD.SweepResult, sweep: RD.Sweep):
    cfg = SafetyConfig()
    return r.road_surface_within(RD.CHECK_SPEED_MPS, cfg, cfg.latency_s(get_sensor(sweep.sensor)))


@pytest.mark.parametrize("sweep", SWEEPS, ids=lambda s: s.name)
def test_no_road_surface_alarm_within_braking_distance_at_15_mps(results, sweep):
    assert DEFAULT == "noise_aware"
    assert _road_alarms(results[(sweep.name, DEFAULT)], sweep) == []
    # mutant: the old default (verified) brakes for the road on every shared sweep
    assert len(_road_alarms(results[(sweep.name, "verified")], sweep)) > 0


@pytest.mark.parametrize("sweep", SWEEPS, ids=lambda s: s.name)
def test_recall_does_not_drop(results, sweep):
    new, old = results[(sweep.name, DEFAULT)], results[(sweep.name, "verified")]
    assert new.n_recall_boxes == old.n_recall_boxes
    assert (new.recall is None) == (old.recall is None) == (new.n_recall_boxes == 0)
    assert new.recall is None or new.recall >= old.recall


def test_recall_at_least_0_95_on_every_shared_sweep(results):
    """Issue 12 "done when": recall of annotated objects (≥ 15 returns, ≤ 40 m) ≥ 0.95 on every
    shared sweep under the default ground method (9 boxes on nuScenes, 3 on KITTI)."""
    for s in SWEEPS:
        r = results[(s.name, DEFAULT)]
        assert r.recall is None or r.recall >= 0.95, f"{s.name}: recall {r.recall:.3f} of {r.n_recall_boxes} boxes"


def test_recall_over_no_box_prints_n_a_and_classes_add_up(results):
    """Issue 18: a recall over zero boxes is n/a (it printed 1.000 (0)); per class the covered and
    counted boxes add up to the overall recall, and the sparse table counts at least as many."""
    assert RD._fmt_recall(None, 0) == "n/a (0)" and RD._fmt_recall(0.9, 10) == "0.900 (10)"
    for (name, _), r in results.items():
        n = sum(c for _, c in r.recall_by_class.values())
        h = sum(c for c, _ in r.recall_by_class.values())
        assert n == r.n_recall_boxes and (r.recall is None if n == 0 else r.recall == pytest.approx(h / n))
        for c, (_, m) in r.recall_by_class.items():
            assert r.sparse_by_class[c][1] >= m
    text = RD.markdown(list(results.values())) + RD.class_markdown(list(results.values()))
    assert "1.000 (0)" not in text and "n/a (0)" in text  # kitti-000001 has no qualifying box
    assert RD.recall_class("Pedestrian") == "pedestrian" and RD.recall_class("cyclist") == "bicycle"
    nus = results[("nuscenes", DEFAULT)]
    assert nus.sparse_by_class["pedestrian"][1] >= 5  # the nuScenes sweep's pedestrians are counted


def _car_at_35_7_m():
    boxes, _ = load_annotations(str(SWEEPS[0].annotations))
    return next(b for b in boxes if b.label == "car" and abs(b.distance_m - 35.7) < 0.2)


def test_the_far_nuscenes_car_lies_outside_the_envelope():
    """The car at 35.7 m (15 returns on two beams) is found although nothing obliges the
    detector to: its h_req is far above its height (2.38 m vs 1.96 m measured). Found by the
    road-grade bound of the noise-aware flat test (next test), not by the guarantee."""
    car = _car_at_35_7_m()
    bottom = car.center_xyz[2] - car.size_xyz[2] / 2
    spec = get_sensor("hdl32").with_mount_height(-bottom)  # the box base as local ground
    h_req = box_required_height(spec, Box(car.center_xyz, car.size_xyz, car.yaw_rad), config=DetectorConfig())
    assert h_req > car.size_xyz[2] + 0.3


def _python_kernels(monkeypatch, grade_change_bound):
    """Run the noise-aware column scan as plain Python (the kernels' own bodies, ``py_func``) with
    the road model's grade-change bound set to ``grade_change_bound`` (inf: the bound removed)."""
    from synsimplex.lidar import ground as G

    for name in ("_flat", "_noise_slack", "_flat_within_noise", "verified_ground_columns",
                 "verified_ground_kernel"):
        kernel = getattr(G, name)
        monkeypatch.setattr(G, name, getattr(kernel, "py_func", kernel))
    monkeypatch.setattr(G, "ROAD_GRADE_CHANGE_BOUND", grade_change_bound)


def test_far_car_needs_the_road_grade_bound(monkeypatch):
    """Mutant: without the grade-change bound (the rise test of ``_flat_within_noise``) the
    segment from the road at 25.4 m to the car's lowest returns at 35.8 m (1.2 m up: 6.7° < 10°)
    passes as flat, the car keeps 7 non-ground returns (< min_cluster_size 10) and recall on
    nuScenes falls to 8/9; the Python run with the stated bound reproduces the kernel's result."""
    nus = SWEEPS[0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        kernel = RD.analyse(nus, DEFAULT)
        _python_kernels(monkeypatch, RD_GRADE_BOUND)
        same = RD.analyse(nus, DEFAULT)
        _python_kernels(monkeypatch, float("inf"))
        mutant = RD.analyse(nus, DEFAULT)
    assert kernel.recall == 1.0
    assert (same.recall, same.n_obstacles) == (kernel.recall, kernel.n_obstacles)  # the Python run is the kernel
    assert mutant.n_recall_boxes == 9 and mutant.recall == pytest.approx(8 / 9)


def test_lowest_brake_speed_is_the_critical_threshold():
    cfg = SafetyConfig()
    tau = cfg.latency_s(get_sensor("hdl32"))
    from synsimplex.safety.envelope import is_critical

    for d in (3.0, 8.0, 20.0, 60.0):
        v = RD.lowest_brake_speed(d, cfg, tau)
        assert is_critical(d, v + 1e-6, cfg.a_brake_mps2, tau, RD.FRONT_OVERHANG_M)
        assert not is_critical(d, max(v - 1e-3, 0.0), cfg.a_brake_mps2, tau, RD.FRONT_OVERHANG_M) or v == 0.0


def test_cli_bad_data_dir_exits_2(tmp_path, capsys):
    assert RD.main(["--data", str(tmp_path / "missing")]) == 2
    assert "--data" in capsys.readouterr().err
    assert RD.main(["--data", str(tmp_path)]) == 2
