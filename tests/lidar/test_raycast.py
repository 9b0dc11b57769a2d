"""Simulated LiDAR (raycast.py): exact hits against analytic geometry, occlusion, yaw, noise, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from synsimplex.lidar.raycast import (
    GROUND_HIT,
    NO_HIT,
    Box,
    RaycastError,
    beam_directions,
    boxes_in_sensor_frame,
    cast,
    ground_box,
    simulate,
    simulate_range_image,
)
from synsimplex.lidar.io import PointCloudError
from synsimplex.lidar.range_image import project
from synsimplex.lidar.sensors import LidarSpec, get_sensor


@pytest.fixture(scope="module")
def hdl32() -> LidarSpec:
    return get_sensor("hdl32")


@pytest.fixture(scope="module")
def small() -> LidarSpec:
    return LidarSpec(
        name="small",
        beam_inclinations_rad=tuple(math.radians(d) for d in (5.0, 0.0, -5.0, -10.0, -20.0)),
        n_cols=360,
        mount_height_m=1.5,
        max_range_m=60.0,
        min_range_m=0.5,
    )


def test_beam_directions_follow_the_spec_convention(small):
    d = beam_directions(small)
    assert d.shape == (5, 360, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=2), 1.0, atol=1e-12)
    incl = np.arcsin(d[..., 2])
    np.testing.assert_allclose(incl, np.repeat(small.inclinations[:, None], 360, axis=1), atol=1e-12)
    az = np.mod(np.arctan2(d[..., 1], d[..., 0]), 2 * np.pi)
    np.testing.assert_allclose(az[0], (np.arange(360) + 0.5) * 2 * np.pi / 360, atol=1e-12)


def test_ground_returns_at_h_over_tan(small):
    rc = cast(small)
    H = small.mount_height_m
    for r, beta in enumerate(small.inclinations):
        if beta >= 0:
            assert np.all(rc.hit_id[r] == NO_HIT), "upward beams never hit flat ground"
            continue
        assert np.all(rc.hit_id[r] == GROUND_HIT)
        rho = np.hypot(rc.xyz[r, :, 0], rc.xyz[r, :, 1])
        np.testing.assert_allclose(rho, H / math.tan(-beta), rtol=1e-12)
        np.testing.assert_allclose(rc.xyz[r, :, 2], -H, atol=1e-12)
        np.testing.assert_allclose(rc.range_m[r], H / math.sin(-beta), rtol=1e-12)


def test_wall_hits_at_analytic_range(small):
    d = 12.0
    wall = Box((d + 0.5, 0.0, 0.0), (1.0, 40.0, 20.0))  # front face x = d, spans y ±20, z ±10
    rc = cast(small, [wall])
    dirs = beam_directions(small)
    on_wall = rc.hit_id == 0
    assert on_wall.sum() > 0
    # ranges d / (cos β cos φ) for every ray hitting the face x = d
    expect = d / dirs[..., 0]
    np.testing.assert_allclose(rc.range_m[on_wall], expect[on_wall], rtol=1e-12)
    np.testing.assert_allclose(rc.xyz[on_wall][:, 0], d, atol=1e-9)
    # every forward ray within the wall's angular extent and above the ground foot hits the wall
    az = (np.arange(small.n_cols) + 0.5) * small.azimuth_resolution_rad
    fwd = np.abs(np.tan(az)) * d < 19.0
    fwd &= np.cos(az) > 0
    rho_wall = d / np.cos(az[fwd])
    for r, beta in enumerate(small.inclinations):
        if beta < 0:
            ground_first = small.mount_height_m / math.tan(-beta) < rho_wall
        else:
            ground_first = np.zeros(rho_wall.shape, dtype=bool)
        np.testing.assert_array_equal(on_wall[r, fwd], ~ground_first)


def test_nearest_box_occludes(small):
    near = Box((8.0, 0.0, -1.0), (1.0, 2.0, 1.0))
    far = Box((15.0, 0.0, -1.0), (1.0, 6.0, 3.0))
    rc = cast(small, [far, near])
    # the beam at 0° inclination (row 1) towards +x: near box top is at z=-0.5 < 0, so row 1 sees
    # the far box; row 3 (-10°) sees the near box (z at x=7.5: -1.32 within [-1.5, -0.5])
    c0 = 0
    assert rc.hit_id[1, c0] == 0  # far (index 0)
    assert rc.hit_id[3, c0] == 1  # near (index 1)
    np.testing.assert_allclose(rc.xyz[3, c0, 0], 7.5, atol=1e-9)
    only_far = cast(small, [far])
    assert only_far.hit_id[3, c0] in (0, GROUND_HIT)
    assert only_far.range_m[3, c0] > rc.range_m[3, c0]


def test_yaw_rotation(hdl32):
    H = hdl32.mount_height_m
    a = ground_box(H, 10.0, 2.0, 4.0, 1.8, 1.5, yaw_rad=0.0)
    b = ground_box(H, 10.0, 2.0, 1.8, 4.0, 1.5, yaw_rad=math.pi / 2)
    np.testing.assert_allclose(cast(hdl32, [a]).range_m, cast(hdl32, [b]).range_m, rtol=0, atol=1e-9)
    # a yawed box: every hit lies on its surface (in the box frame one coordinate is at ±half size)
    yaw = 0.6
    box = ground_box(H, 9.0, -1.0, 4.0, 2.0, 1.6, yaw_rad=yaw)
    rc = cast(hdl32, [box])
    pts = rc.xyz[rc.hit_id == 0]
    assert len(pts) > 100
    c, s = math.cos(yaw), math.sin(yaw)
    rel = pts - np.array(box.center_xyz)
    local = np.c_[c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1], rel[:, 2]]
    half = np.array(box.size_xyz) / 2
    frac = np.abs(local) / half
    assert np.all(frac <= 1 + 1e-9)
    np.testing.assert_allclose(frac.max(axis=1), 1.0, atol=1e-9)
    # and rotating the whole scene rotates the hits: a box straight ahead vs the same box at +90°
    ahead = ground_box(H, 10.0, 0.0, 4.0, 2.0, 1.5)
    left = ground_box(H, 0.0, 10.0, 4.0, 2.0, 1.5, yaw_rad=math.pi / 2)
    ra, rl = cast(hdl32, [ahead]).range_m, cast(hdl32, [left]).range_m
    shift = hdl32.n_cols // 4  # 1084 / 4 = 271 columns = 90°
    np.testing.assert_allclose(np.roll(ra, shift, axis=1), rl, atol=1e-9)


def test_gap_box_rays_pass_under(small):
    H = small.mount_height_m
    # bottom 0.5 m above ground, at 6-8 m: beam -10° is at z = H - x tan10° ≈ 0.44 m at x=6 (under)
    box = ground_box(H, 7.0, 0.0, 2.0, 2.0, 1.0, gap_m=0.5)
    rc = cast(small, [box])
    assert rc.hit_id[3, 0] == GROUND_HIT
    np.testing.assert_allclose(np.hypot(*rc.xyz[3, 0, :2]), H / math.tan(math.radians(10.0)), rtol=1e-12)
    assert rc.hit_id[2, 0] == 0  # -5°: z ≈ 0.975 m above ground at 6 m, on the face


def test_range_limits(small):
    # the -20° beam hits ground at 4.12 m; a min range beyond it drops the return
    spec = small.with_(min_range_m=5.0)
    assert np.all(cast(spec).hit_id[4] == NO_HIT)
    far = Box((70.0, 0.0, 0.0), (1.0, 50.0, 50.0))
    assert np.all(cast(small, [far], ground=False).hit_id == NO_HIT)


def test_simulate_cloud_and_range_image_round_trip(hdl32):
    H = hdl32.mount_height_m
    boxes = [ground_box(H, 12.0, 0.0, 4.0, 1.8, 1.5), ground_box(H, -6.0, 5.0, 4.0, 2.0, 1.7, yaw_rad=0.4)]
    rc = cast(hdl32, boxes)
    cloud = simulate(hdl32, boxes)
    assert cloud.ring_order == "top_down"
    assert len(cloud) == int((rc.hit_id != NO_HIT).sum())
    assert cloud.xyz.dtype == np.float32 and cloud.ring.dtype == np.int32
    ri = simulate_range_image(hdl32, boxes)
    assert ri.range_m.shape == hdl32.shape
    assert sum(ri.dropped.values()) == 0
    # every return lands in its own cell
    np.testing.assert_array_equal(ri.range_m > 0, rc.hit_id != NO_HIT)
    np.testing.assert_allclose(ri.range_m, rc.range_m, rtol=1e-6)


def test_noise_and_dropout_statistics(hdl32):
    clean = cast(hdl32)
    sigma = 0.05
    noisy = cast(hdl32, noise_std_m=sigma, rng=np.random.default_rng(1))
    both = (clean.hit_id != NO_HIT) & (noisy.hit_id != NO_HIT)
    res = noisy.range_m[both] - clean.range_m[both]
    assert abs(res.mean()) < 3 * sigma / math.sqrt(res.size)
    assert abs(res.std() - sigma) < 0.01 * sigma + 5 * sigma / math.sqrt(2 * res.size)
    # the point moves along its ray: direction unchanged
    d0 = clean.xyz[both] / clean.range_m[both][:, None]
    d1 = noisy.xyz[both] / noisy.range_m[both][:, None]
    np.testing.assert_allclose(d0, d1, atol=1e-9)
    p = 0.3
    dropped = cast(hdl32, dropout=p, rng=np.random.default_rng(2))
    n0 = int((clean.hit_id != NO_HIT).sum())
    kept = int((dropped.hit_id != NO_HIT).sum())
    frac = 1 - kept / n0
    assert abs(frac - p) < 4 * math.sqrt(p * (1 - p) / n0)
    # seeded: same generator seed, same sweep
    again = cast(hdl32, dropout=p, rng=np.random.default_rng(2))
    np.testing.assert_array_equal(again.range_m, dropped.range_m)


def test_world_to_sensor_frame_matches_direct_placement(hdl32):
    H = hdl32.mount_height_m
    pose = (100.0, 3.5, 0.3)
    # a box 12 m ahead of the sensor and 1 m to its left, along the ego heading, in world terms
    c, s = math.cos(pose[2]), math.sin(pose[2])
    wx, wy = pose[0] + 12 * c - 1 * s, pose[1] + 12 * s + 1 * c
    world = Box((wx, wy, 0.75), (4.0, 1.8, 1.5), pose[2] + 0.1)
    sensor = boxes_in_sensor_frame([world], pose, H)[0]
    np.testing.assert_allclose(sensor.center_xyz, (12.0, 1.0, 0.75 - H), atol=1e-9)
    assert sensor.yaw_rad == pytest.approx(0.1)
    direct = ground_box(H, 12.0, 1.0, 4.0, 1.8, 1.5, yaw_rad=0.1)
    np.testing.assert_allclose(cast(hdl32, [sensor]).range_m, cast(hdl32, [direct]).range_m, atol=1e-9)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(center_xyz=(1, 2), size_xyz=(1, 1, 1)), "center_xyz"),
        (dict(center_xyz=(1, 2, float("nan")), size_xyz=(1, 1, 1)), "center_xyz"),
        (dict(center_xyz=(1, 2, 3), size_xyz=(1, -1, 1)), "width"),
        (dict(center_xyz=(1, 2, 3), size_xyz=(1, 1, 0)), "height"),
        (dict(center_xyz=(1, 2, 3), size_xyz=(1, 1, 1), yaw_rad=float("inf")), "yaw_rad"),
        (dict(center_xyz=(1, 2, 3), size_xyz=(1, 1, 1), yaw_rad="0"), "yaw_rad"),
    ],
)
def test_bad_box(kwargs, field):
    with pytest.raises(RaycastError, match=field):
        Box(**kwargs)


def test_bad_cast_arguments(small):
    with pytest.raises(RaycastError, match="noise_std_m"):
        cast(small, noise_std_m=-0.1, rng=np.random.default_rng(0))
    with pytest.raises(RaycastError, match="dropout"):
        cast(small, dropout=1.0, rng=np.random.default_rng(0))
    with pytest.raises(RaycastError, match="rng"):
        cast(small, noise_std_m=0.1)
    with pytest.raises(RaycastError, match="spec"):
        cast("hdl32")
    with pytest.raises(RaycastError, match="boxes"):
        cast(small, [(1, 2, 3)])
    with pytest.raises(RaycastError, match="sensor_pose"):
        boxes_in_sensor_frame([], (1.0, float("nan"), 0.0), 1.5)
    with pytest.raises(RaycastError, match="gap_m"):
        ground_box(1.5, 5, 0, 1, 1, 1, gap_m=-0.1)


def test_inside_a_box_sees_its_wall(small):
    room = Box((0.0, 0.0, 0.0), (10.0, 10.0, 10.0))
    rc = cast(small, [room], ground=False)
    np.testing.assert_allclose(rc.xyz[1, 0, 0], 5.0, atol=1e-9)  # horizontal beam hits x = +5 wall


_box_params = st.tuples(
    st.floats(-60.0, 60.0), st.floats(-30.0, 30.0),  # centre x, y, m
    st.floats(0.3, 6.0), st.floats(0.3, 3.0), st.floats(0.3, 3.5),  # length, width, height, m
    st.floats(-math.pi, math.pi),  # yaw, rad
)


@settings(max_examples=40, deadline=None)
@given(
    sensor=st.sampled_from(["hdl32", "vlp16", "carla-64"]),
    params=st.lists(_box_params, max_size=4),
    noise=st.sampled_from([0.0, 0.02, 0.5]),
    dropout=st.sampled_from([0.0, 0.1]),
    min_range=st.sampled_from([None, 3.0]),
    seed=st.integers(0, 2**16),
)
def test_organized_frame_equals_the_projected_cloud(sensor, params, noise, dropout, min_range, seed):
    """simulate_range_image builds the image directly; it must equal project(simulate()) array for
    array (same rng state), drop counts included — the simulator hands it to the detector."""
    spec = get_sensor(sensor)
    if min_range is not None:
        spec = spec.with_(min_range_m=min_range)
    H = spec.mount_height_m
    boxes = [ground_box(H, x, y, length, width, height, yaw_rad=yaw) for x, y, length, width, height, yaw in params]
    kw = dict(noise_std_m=noise, dropout=dropout)
    cloud = simulate(spec, boxes, rng=np.random.default_rng(seed), **kw)
    if len(cloud) == 0:  # the sensor sits inside a box: both paths reject the empty sweep
        with pytest.raises(PointCloudError, match="empty"):
            simulate_range_image(spec, boxes, rng=np.random.default_rng(seed), **kw)
        return
    direct = simulate_range_image(spec, boxes, rng=np.random.default_rng(seed), **kw)
    via_cloud = project(cloud, spec)
    np.testing.assert_array_equal(direct.range_m, via_cloud.range_m)
    np.testing.assert_array_equal(direct.xyz, via_cloud.xyz)
    np.testing.assert_array_equal(direct.point_index, via_cloud.point_index)
    assert direct.dropped == via_cloud.dropped
    assert direct.spec == spec


@settings(max_examples=40, deadline=None)
@given(
    sensor=st.sampled_from(["hdl32", "carla-64", "hdl64"]),
    params=st.lists(_box_params, max_size=4),
    min_range=st.sampled_from([None, 3.0]),
)
def test_noise_free_frame_differs_from_its_delta_base_only_in_the_delta_columns(sensor, params, min_range):
    """The FrameDelta claim the detector relies on: outside ``delta.columns`` every array of the
    frame equals the box-free base frame; the arrays are read-only, so the claim keeps holding."""
    spec = get_sensor(sensor)
    if min_range is not None:
        spec = spec.with_(min_range_m=min_range)
    boxes = [ground_box(spec.mount_height_m, x, y, l, w, h, yaw_rad=yaw) for x, y, l, w, h, yaw in params]
    try:
        ri = simulate_range_image(spec, boxes)
    except PointCloudError:  # the sensor sits inside a box
        return
    delta = ri.delta
    assert delta is not None and delta.holds_for(ri)
    cols = delta.columns
    assert cols.dtype == np.int64 and (np.diff(cols) > 0).all()
    assert cols.size == 0 or (cols[0] >= 0 and cols[-1] < spec.n_cols)
    base = delta.base
    assert base.delta is None
    np.testing.assert_array_equal(base.range_m, simulate_range_image(spec).range_m)
    other = np.setdiff1d(np.arange(spec.n_cols), cols)
    np.testing.assert_array_equal(ri.range_m[:, other], base.range_m[:, other])
    np.testing.assert_array_equal(ri.xyz[:, other], base.xyz[:, other])
    # every column a box changes is listed (the list may hold more: the candidate columns)
    changed = np.flatnonzero((ri.range_m != base.range_m).any(axis=0))
    assert np.isin(changed, cols).all()
    for a in (ri.range_m, ri.xyz, ri.point_index, base.range_m, base.xyz):
        assert not a.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        ri.range_m[0, 0] = 1.0


def test_frame_delta_does_not_survive_a_rebuilt_or_noisy_frame(hdl32):
    import dataclasses

    ri = simulate_range_image(hdl32, [ground_box(hdl32.mount_height_m, 12.0, 0.0, 4.0, 2.0, 1.5)])
    assert ri.delta.holds_for(ri)
    rebuilt = dataclasses.replace(ri, range_m=ri.range_m.copy())  # the delta is carried, but not for these arrays
    assert not rebuilt.delta.holds_for(rebuilt)
    same = dataclasses.replace(ri)  # the very same arrays: the claim still holds
    assert same.delta.holds_for(same)
    ri.range_m.setflags(write=True)  # writable again: it could have been changed in place
    assert not ri.delta.holds_for(ri)
    noisy = simulate_range_image(hdl32, noise_std_m=0.02, rng=np.random.default_rng(0))
    assert noisy.delta is None


@settings(max_examples=200, deadline=None)
@given(params=_box_params)
def test_box_bearing_interval_covers_every_footprint_point(params):
    """The cast only tests a box in the columns whose azimuth lies in the box's bearing interval;
    every point of the footprint (so every ray that can cross it) must lie inside that interval."""
    from synsimplex.lidar.raycast import _box_table, _boxes_array

    x, y, length, width, height, yaw = params
    table = _box_table(_boxes_array([Box((x, y, 0.0), (length, width, height), yaw)]))[0]
    az_c, lo, hi = table[8], table[9], table[10]
    u, v = np.meshgrid(np.linspace(-0.5, 0.5, 41) * length, np.linspace(-0.5, 0.5, 41) * width)
    px = x + math.cos(yaw) * u - math.sin(yaw) * v
    py = y + math.sin(yaw) * u + math.cos(yaw) * v
    dev = (np.arctan2(py, px) - az_c + np.pi) % (2 * np.pi) - np.pi
    assert (lo <= dev).all() and (dev <= hi).all()
    inside = abs(x * math.cos(yaw) + y * math.sin(yaw)) <= length / 2 and abs(-x * math.sin(yaw) + y * math.cos(yaw)) <= width / 2
    if not inside:  # from outside, the interval is the footprint's, narrower than a half turn
        assert hi - lo < math.pi + 1e-6


def _fresh_frame(spec, boxes):
    from synsimplex.lidar import raycast

    getattr(raycast._FRAME_POOL, "frames", {}).clear()  # nothing to reuse: fresh copies
    return simulate_range_image(spec, boxes)


@settings(max_examples=25, deadline=None)
@given(
    sensor=st.sampled_from(["carla-64", "hdl64"]),
    scenes=st.lists(st.lists(_box_params, max_size=3), min_size=2, max_size=5),
)
def test_frames_built_in_reused_arrays_equal_fresh_ones(sensor, scenes):
    """A noise-free frame is built in the arrays of the previous one once nothing refers to those
    any more (the cells its cast wrote put back first); every frame must equal a freshly built one.
    Mutant tried (issue 19, sixth pass): restoring one row fewer of the written rows fails here."""
    spec = get_sensor(sensor)
    H = spec.mount_height_m
    scenes = [[ground_box(H, x, y, ln, w, h, yaw_rad=yaw) for x, y, ln, w, h, yaw in sc] for sc in scenes]
    got = []
    for boxes in scenes:
        try:
            ri = simulate_range_image(spec, boxes)
        except PointCloudError:
            continue
        got.append((boxes, ri.range_m.copy(), ri.xyz.copy(), ri.point_index.copy(), ri.delta.columns.copy()))
        del ri  # the next frame may reuse its arrays
    for boxes, rng, xyz, idx, cols in got:
        fresh = _fresh_frame(spec, boxes)
        np.testing.assert_array_equal(rng, fresh.range_m)
        np.testing.assert_array_equal(xyz, fresh.xyz)
        np.testing.assert_array_equal(idx, fresh.point_index)
        np.testing.assert_array_equal(cols, fresh.delta.columns)


def test_a_frame_or_a_view_still_held_is_never_overwritten():
    spec = get_sensor("hdl64")
    H = spec.mount_height_m
    a = simulate_range_image(spec, [ground_box(H, 10.0, 0.0, 4.5, 2.0, 1.5)])
    a_rng = a.range_m.copy()
    b = simulate_range_image(spec, [ground_box(H, 8.0, 3.0, 4.5, 2.0, 1.5)])  # a is held: fresh arrays
    assert b.range_m is not a.range_m
    np.testing.assert_array_equal(a.range_m, a_rng)
    view = b.xyz[:, :10]  # a view keeps b's xyz in use even after b is gone
    view_before = view.copy()
    del b
    c = simulate_range_image(spec, [ground_box(H, 9.0, 0.0, 4.5, 2.0, 1.5)])
    assert view.base is not c.xyz
    np.testing.assert_array_equal(view, view_before)
    c_id = id(c.range_m)
    del c
    d = simulate_range_image(spec, [ground_box(H, 12.0, -2.0, 4.5, 2.0, 1.5)])
    from synsimplex.lidar import raycast as R

    if R._CAN_REUSE:
        assert id(d.range_m) == c_id  # nothing held c: its arrays were reused
    # else (no exact reference counts: not CPython, or free-threaded) the fallback is fresh arrays
    # every frame; the frame must still equal a fresh one
    np.testing.assert_array_equal(d.range_m, _fresh_frame(spec, [ground_box(H, 12.0, -2.0, 4.5, 2.0, 1.5)]).range_m)


@pytest.mark.parametrize("can_reuse", [True, False])
def test_frame_reuse_and_its_fallback(monkeypatch, can_reuse):
    """With exact reference counts a released frame's arrays are reused; where they are not
    available (``_CAN_REUSE`` False: not CPython, or free-threaded) every frame is fresh — and
    either way equal to a fresh frame."""
    import weakref

    from synsimplex.lidar import raycast as R

    if can_reuse and not R._CAN_REUSE:
        pytest.skip("reference-count reuse is disabled on this interpreter")
    monkeypatch.setattr(R, "_CAN_REUSE", can_reuse)
    spec = get_sensor("hdl64")
    H = spec.mount_height_m
    simulate_range_image(spec, [ground_box(H, 9.0, 0.0, 4.5, 2.0, 1.5)])  # fill the pool
    c = simulate_range_image(spec, [ground_box(H, 9.0, 1.0, 4.5, 2.0, 1.5)])
    old = weakref.ref(c.range_m)
    del c
    boxes = [ground_box(H, 12.0, -2.0, 4.5, 2.0, 1.5)]
    d = simulate_range_image(spec, boxes)
    assert (d.range_m is old()) == can_reuse
    np.testing.assert_array_equal(d.range_m, _fresh_frame(spec, boxes).range_m)
