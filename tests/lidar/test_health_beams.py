"""The per-beam conformance monitor (issue 18; lidar/health; docs/safety.md "Sensor health").

Each sensor fault of the issue puts the frame out of the domain, naming the beam(s) and the test;
with the per-beam check off (the mutant) the same frame reads as healthy. The shared real sweeps
(nuScenes HDL-32E, KITTI HDL-64E; CC BY-NC-SA, non-commercial) stay healthy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from synsimplex.lidar.boxes import ground_box
from synsimplex.lidar.health import corridor_table, frame_health
from synsimplex.lidar.health.kernels import plane_range
from synsimplex.lidar.io import read_kitti_bin, read_points
from synsimplex.lidar.pipeline import LidarDetector
from synsimplex.lidar.raycast import simulate_range_image
from synsimplex.lidar.road_model import RoadModel, ground_range_interval, plane_hit_range
from synsimplex.lidar.sensors import get_sensor
from synsimplex.lidar.vehicles import KITTI_PASSAT, drop_self_returns
from synsimplex.sim.lidar_faults import SensorFault, apply_fault

HDL32, CARLA64 = get_sensor("hdl32"), get_sensor("carla-64")


def _frame(spec, x_m: float, fault: SensorFault | None = None, y_m: float = 0.0, **kw):
    """A simulated frame with a 4.5 x 1.8 x 1.0 m box whose rear face is x_m ahead of the sensor."""
    box = ground_box(spec.mount_height_m, x_m + 2.25, y_m, 4.5, 1.8, 1.0)
    frame = simulate_range_image(spec, [box], rng=np.random.default_rng(0), **kw)
    return apply_fault(frame, fault)


def _health(frame, **kw):
    det = LidarDetector(frame.spec).detect(frame)
    return det, frame_health(det.range_image, ground=det.ground, **kw)


def test_kernel_plane_range_is_the_road_models():
    """The kernel's plane hit is lidar.road_model.plane_hit_range (one formula, two forms)."""
    rng = np.random.default_rng(0)
    for theta, gamma in zip(rng.uniform(-0.6, 0.1, 200), rng.uniform(-0.1, 0.1, 200)):
        want = float(plane_hit_range(theta, 1.8, gamma))
        got = plane_range(1.8, math.sin(gamma), math.cos(gamma), math.sin(theta), math.cos(theta))
        assert got == pytest.approx(want, rel=1e-12) or (math.isinf(got) and math.isinf(want))


def test_must_hit_beams_follow_the_road_model():
    """A beam must hit the road when its interval's far end (raised half a beam spacing) lies within
    range: the flat model holds more beams to it than the graded one."""
    flat = corridor_table(HDL32, 1.5, 0.0, RoadModel.flat())
    graded = corridor_table(HDL32, 1.5, 0.0, RoadModel())
    assert graded.seg_must.sum() < flat.seg_must.sum()
    _, far = ground_range_interval(np.asarray(HDL32.beam_inclinations_rad), HDL32.mount_height_m, RoadModel())
    for row, must in zip(graded.seg_row, graded.seg_must):
        if must:
            assert far[row] < 0.9 * HDL32.max_range_m


@pytest.mark.parametrize("spec, x_m, fault, verdict, test", [
    (HDL32, 23.0, SensorFault(dead_rows=(10,)), "dead_beam", "dead"),
    (CARLA64, 29.9, SensorFault(dead_rows=(21,)), "dead_beam", "dead"),
    (CARLA64, 36.7, SensorFault(dead_rows=(22,)), "dead_beam", "dead"),
    (CARLA64, 36.7, SensorFault(dead_rows=(20,)), "dead_beam", "dead"),
    (HDL32, 23.0, SensorFault(max_range_sector_deg=20.0), "off_model", "beyond"),
    (HDL32, 23.0, SensorFault(range_bias_m=3.0), "off_model", "beyond"),
    (HDL32, 23.0, SensorFault(range_scale=1.3), "off_model", "beyond"),
    (HDL32, 23.0, SensorFault(range_scale=0.7), "off_model", "ground_high"),
])
def test_each_fault_is_out_of_the_domain_and_the_mutant_passes_it(spec, x_m, fault, verdict, test):
    _, h = _health(_frame(spec, x_m, fault))
    assert not h.ok and h.verdict == verdict, h.reason
    assert any(f.test == test for f in h.beam_faults)
    if fault.dead_rows:
        assert [f.row for f in h.beam_faults] == list(fault.dead_rows)
        assert f"beam row {fault.dead_rows[0]} " in h.reason
    _, mutant = _health(_frame(spec, x_m, fault), beam_check=False)
    assert mutant.ok, mutant.reason  # the issue-11 corridor tests alone call it healthy


@pytest.mark.parametrize("spec, x_m", [(HDL32, 23.0), (CARLA64, 29.9), (CARLA64, 36.7)])
def test_intact_frames_are_healthy(spec, x_m):
    det, h = _health(_frame(spec, x_m))
    assert h.ok and h.beams_checked > 5 and not h.beam_faults, h.reason
    assert any(abs(o.distance_m - x_m) < 0.5 for o in det.obstacles)


def test_dead_beam_edge_of_the_share():
    """Half the beam's cells dark still passes at min_beam_share 0.5; 60 % dark fails."""
    frame = _frame(HDL32, 23.0)
    rng = frame.range_m.copy()
    table = corridor_table(HDL32, 1.5, 0.0, RoadModel())
    cols = table.cols[table.rows == 20]
    from dataclasses import replace

    for dark_share, ok in ((0.4, True), (0.6, False)):
        r = rng.copy()
        r[20, cols[: int(round(dark_share * len(cols)))]] = 0.0
        h = frame_health(replace(frame, range_m=r, delta=None))
        assert h.ok is ok, (dark_share, h.reason)


def _real(name):
    from pathlib import Path

    data = Path(__file__).resolve().parents[2].parent / "shared" / "data"
    if name == "nuscenes":
        return get_sensor("hdl32"), read_points(str(data / "nuscenes-demo" / "LIDAR_TOP.pcd.bin")), math.pi / 2, 5.4
    cloud = drop_self_returns(read_kitti_bin(data / "kitti-sample" / f"{name}.bin"), KITTI_PASSAT.self_return_m)
    return get_sensor("hdl64"), cloud, 0.0, KITTI_PASSAT.self_occlusion_m


@pytest.mark.parametrize("name", ["nuscenes", "000000", "000001", "000002"])
def test_shared_real_sweeps_are_healthy(name):
    spec, cloud, forward, occlusion = _real(name)
    det = LidarDetector(spec).detect(cloud)
    h = frame_health(det.range_image, forward_rad=forward, min_ground_distance_m=occlusion, ground=det.ground)
    assert h.ok and not h.beam_faults and h.beams_checked >= 10, h.reason


def test_kitti_without_its_bonnet_occlusion_cries_wolf():
    """Issue 18 item 9: the 77 % 'dropout' of an intact KITTI sweep was the bonnet hiding the
    lowest lasers ahead; without the car's stated self-occlusion (mutant) it returns."""
    spec, cloud, forward, _ = _real("000000")
    det = LidarDetector(spec).detect(cloud)
    h = frame_health(det.range_image, forward_rad=forward, min_ground_distance_m=0.0)
    assert h.verdict == "dropout"


def test_real_sweep_with_the_front_pushed_to_max_range_is_off_the_model():
    """The nuScenes sweep with every return within ±20° of ahead moved to 95 m: the car at 35.8 m is
    gone and the frame is out of the domain (beyond the road model)."""
    spec, cloud, forward, occlusion = _real("nuscenes")
    xyz = cloud.xyz.astype(np.float64)
    bearing = np.degrees(np.arctan2(xyz[:, 1], xyz[:, 0])) - 90.0
    ahead = np.abs(bearing) <= 20.0
    r = np.linalg.norm(xyz, axis=1)
    xyz[ahead] *= (95.0 / r[ahead])[:, None]
    from synsimplex.lidar.point_cloud import PointCloud

    faulty = PointCloud(xyz=xyz.astype(np.float32), ring=cloud.ring, ring_order=cloud.ring_order)

    def car_ahead(d):  # the annotated car 35.8 m ahead, as the detector sees it
        return [o for o in d.obstacles if abs(o.distance_m - 35.8) < 0.5
                and abs(math.degrees(math.atan2(o.closest_point[1], o.closest_point[0])) - 90.0) <= 20.0]

    assert car_ahead(LidarDetector(spec).detect(cloud))
    det = LidarDetector(spec).detect(faulty)
    assert not car_ahead(det)  # gone: only the monitor can tell
    h = frame_health(det.range_image, forward_rad=forward, min_ground_distance_m=occlusion, ground=det.ground)
    assert h.verdict == "off_model" and any(f.test == "beyond" for f in h.beam_faults), h.reason
    mutant = frame_health(det.range_image, forward_rad=forward, min_ground_distance_m=occlusion, beam_check=False)
    assert mutant.ok


def test_incremental_health_of_delta_frames_equals_the_full_pass():
    """Frames the ray caster derives from a base (FrameDelta) are judged from the base's cells with
    only the changed columns redone: the very same health as the full pass, box by box."""
    from dataclasses import replace

    det = LidarDetector(CARLA64)
    # boxes in the corridor, and beside it (y 5 m: no corridor cell changes, the base's health is reused)
    for x_m, y_m in ((6.0, 0.0), (12.0, 0.0), (29.9, 0.0), (45.0, 0.0), (3.0, 0.0), (10.0, 5.0), (25.0, -6.0)):
        frame = _frame(CARLA64, x_m, y_m=y_m)
        assert frame.delta is not None and frame.delta.holds_for(frame)
        d = det.detect(frame)
        for kw in ({}, {"ground": d.ground}, {"forward_rad": 0.3}, {"beam_check": False}, {"min_valid_share": 0.99}):
            full = frame_health(replace(frame, delta=None), **kw).to_dict()
            for _ in range(2):  # the second call may take the cached base health
                assert frame_health(frame, **kw).to_dict() == full, (x_m, y_m, kw)


def _beam_faults_per_segment(table, counts, incl, min_beam_share, max_off_share):
    """The formulation the vectorised _beam_faults replaced: one segment at a time in Python."""
    from synsimplex.lidar.health.frame import MIN_SUPPORTED_CELLS, BeamFault, _widespread_ground_high

    n = np.diff(table.seg_start)
    out = []
    for s in range(len(n)):
        row, cells = int(table.seg_row[s]), int(n[s])
        deg = math.degrees(incl[row])
        valid, beyond, high, supported, supported_valid = (int(v) for v in counts[s])
        if supported >= MIN_SUPPORTED_CELLS and supported_valid < min_beam_share * supported:
            out.append(BeamFault(row, deg, "dead", supported, supported - supported_valid))
            continue
        if not table.seg_must[s]:
            continue
        if valid < min_beam_share * cells:
            out.append(BeamFault(row, deg, "dead", cells, cells - valid))
        if beyond > max_off_share * cells:
            out.append(BeamFault(row, deg, "beyond", cells, beyond))
        if high > max_off_share * cells:
            out.append(BeamFault(row, deg, "ground_high", cells, high))
    return _widespread_ground_high(out, int(np.count_nonzero(table.seg_must & (n > 0))))


@pytest.mark.parametrize("seed", range(40))
def test_vectorised_beam_faults_equal_the_per_segment_loop(seed):
    """Random per-beam counts (about the tests' edges: shares 0.5 ± a cell) on the carla-64 and
    hdl32 tables: the same faults in the same order as the loop it replaced."""
    from synsimplex.lidar.health.frame import _beam_faults

    rng = np.random.default_rng(seed)
    spec = get_sensor(("carla-64", "hdl32")[seed % 2])
    table = corridor_table(spec, 1.5, 0.0, RoadModel())
    n = np.diff(table.seg_start)
    counts = np.empty((len(n), 5), dtype=np.int64)
    for s, cells in enumerate(n.tolist()):
        mid = cells // 2 + rng.integers(-1, 2, size=5)
        pick = rng.random(5) < 0.5
        counts[s] = np.clip(np.where(pick, mid, rng.integers(0, cells + 1, size=5)), 0, cells)
    share, off = float(rng.choice([0.5, 0.3, 0.75])), float(rng.choice([0.5, 0.2, 0.1]))
    incl = spec.beam_inclinations_rad
    got = _beam_faults(table, counts, incl, share, off)
    assert got == _beam_faults_per_segment(table, counts, incl, share, off)
    assert seed % 5 or got  # (some draws fail beams: the comparison is not vacuous)


def test_reused_base_health_carries_each_frames_own_drop_counts():
    """Frames beside the corridor reuse their base's health; one with the same drop counts as the
    last returns that (immutable) health again, one with other counts gets its own — as the full
    pass says for each."""
    from dataclasses import replace

    frame = _frame(CARLA64, 10.0, y_m=5.0)  # a box beside the corridor: no corridor cell changes
    first = frame_health(frame)
    again = frame_health(frame)
    assert again is first and again.to_dict() == frame_health(replace(frame, delta=None)).to_dict()
    other = replace(frame, dropped={**frame.dropped, "nonfinite": int(frame.dropped.get("nonfinite", 0)) + 7})
    assert other.delta is not None and other.delta.holds_for(other)
    h = frame_health(other)
    assert h.dropped["nonfinite"] == first.dropped.get("nonfinite", 0) + 7
    assert h.to_dict() == frame_health(replace(other, delta=None)).to_dict()
    assert frame_health(frame).to_dict() == first.to_dict()  # and back


def _surviving(table, counts, share, off):
    from synsimplex.lidar.health.frame import MIN_SUPPORTED_CELLS
    from synsimplex.lidar.health.kernels import surviving_beam_faults

    return surviving_beam_faults(np.ascontiguousarray(counts, dtype=np.int64).ravel(), table.seg_start.astype(np.int64),
                                 table.seg_must.astype(np.int64), share, off, MIN_SUPPORTED_CELLS)


@pytest.mark.parametrize("seed", range(40))
def test_surviving_beam_faults_is_zero_exactly_when_none_is_listed(seed):
    """The monitor judges a frame with failing beams as one without any when the kernel says no
    fault survives (issue 19, eighth pass): on random counts about the tests' edges — few of them
    failing, so that both answers occur — and on healthy counts with ground-high beams in fewer
    than, exactly and more than half the must-hit beams, 0 exactly when _beam_faults lists none.
    Mutants: the widespread filter dropped, its ≥ as >, the beyond test left out: each fails here."""
    from synsimplex.lidar.health.frame import _beam_faults

    rng = np.random.default_rng(seed)
    spec = get_sensor(("carla-64", "hdl32")[seed % 2])
    table = corridor_table(spec, 1.5, 0.0, RoadModel())
    n = np.diff(table.seg_start)
    share, off = float(rng.choice([0.5, 0.3])), float(rng.choice([0.2, 0.1]))
    incl = spec.beam_inclinations_rad
    healthy = np.zeros((len(n), 5), dtype=np.int64)
    healthy[:, 0] = n  # every cell valid, none beyond or ground-high, no support counted
    must = np.flatnonzero(table.seg_must & (n > 0))
    cases = []
    for n_high in (1, len(must) // 2 - 1, (len(must) + 1) // 2, len(must)):  # < half, (exactly) half, all
        c = healthy.copy()
        c[rng.permutation(must)[:max(n_high, 0)], 2] = n[must].max()
        cases.append(c)
    for _ in range(20):
        c = healthy.copy()
        for s in rng.choice(len(n), size=int(rng.integers(1, 4)), replace=False):  # a few beams near their edges
            cells = int(n[s])
            c[s] = np.clip(cells // 2 + rng.integers(-2, 3, size=5), 0, cells)
            c[s, 1:3] = np.where(rng.random(2) < 0.5, 0, c[s, 1:3])
        cases.append(c)
    answers = set()
    for c in cases:
        listed = _beam_faults(table, c, incl, share, off)
        got = _surviving(table, c, share, off)
        assert (got == 0) == (not listed), (seed, listed, got)
        answers.add(got == 0)
    assert answers == {True, False}  # (both answers occur: the comparison is not vacuous)
