"""Depth clustering: the β rule, neighbourhood (wrap-around, real beam gaps, no bridging), size filter."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from synsimplex.lidar.clustering import ClusteringError, label_clusters
from synsimplex.lidar.ground import ground_mask
from synsimplex.lidar.range_image import project
from synsimplex.lidar.raycast import cast, ground_box, simulate
from synsimplex.lidar.sensors import LidarSpec, get_sensor

# non-uniform beam gaps: 1°, 4°, 1°
SPEC = LidarSpec(
    name="gaps",
    beam_inclinations_rad=tuple(math.radians(d) for d in (3.0, 2.0, -2.0, -3.0)),
    n_cols=360,
    mount_height_m=1.5,
    max_range_m=100.0,
)


def beta_deg(d_a: float, d_b: float, psi_rad: float) -> float:
    d1, d2 = max(d_a, d_b), min(d_a, d_b)
    return math.degrees(math.atan2(d2 * math.sin(psi_rad), d1 - d2 * math.cos(psi_rad)))


def _image(pixels: dict[tuple[int, int], float]) -> tuple[np.ndarray, np.ndarray]:
    rng = np.zeros(SPEC.shape, np.float32)
    for (r, c), d in pixels.items():
        rng[r, c] = d
    return rng, rng > 0


@settings(max_examples=300, deadline=None)
@given(d_a=st.floats(0.5, 100.0), d_b=st.floats(0.5, 100.0), theta=st.floats(1.0, 80.0), vertical=st.booleans())
def test_pair_joins_iff_beta_exceeds_theta(d_a: float, d_b: float, theta: float, vertical: bool) -> None:
    if vertical:
        pix, psi = {(1, 10): d_a, (2, 10): d_b}, math.radians(4.0)  # rows 1 and 2 are 4° apart
    else:
        pix, psi = {(1, 10): d_a, (1, 11): d_b}, SPEC.azimuth_resolution_rad
    b = beta_deg(np.float32(d_a), np.float32(d_b), psi)
    if abs(b - theta) < 1e-6:
        return  # too close to call in floating point
    rng, valid = _image(pix)
    labels = label_clusters(rng, valid, beta_deg=theta, min_size=1, spec=SPEC)
    vals = [labels[k] for k in pix]
    assert (vals[0] == vals[1]) == (b > theta)
    assert min(vals) > 0


def test_vertical_neighbours_use_the_real_beam_gap() -> None:
    # same ranges, rows 0-1 are 1° apart, rows 1-2 are 4° apart: 10 m vs 12 m
    #   ψ = 1°: β ≈ 5° (split at θ = 10°); ψ = 4°: β ≈ 19° (joined)
    assert beta_deg(10.0, 12.0, math.radians(1.0)) < 10 < beta_deg(10.0, 12.0, math.radians(4.0))
    rng, valid = _image({(0, 5): 12.0, (1, 5): 10.0, (2, 5): 12.0})
    labels = label_clusters(rng, valid, min_size=1, spec=SPEC)
    assert labels[1, 5] == labels[2, 5] != labels[0, 5]


def test_azimuth_wraps_around() -> None:
    rng, valid = _image({(1, 0): 10.0, (1, SPEC.n_cols - 1): 10.0})
    labels = label_clusters(rng, valid, min_size=1, spec=SPEC)
    assert labels[1, 0] == labels[1, SPEC.n_cols - 1] == 1


def test_empty_pixels_do_not_bridge() -> None:
    rng, valid = _image({(0, 5): 10.0, (2, 5): 10.0, (1, 7): 10.0, (1, 9): 10.0})
    labels = label_clusters(rng, valid, min_size=1, spec=SPEC)
    assert len(np.unique(labels[labels > 0])) == 4
    # and a pixel outside valid_mask neither joins nor bridges
    rng2, valid2 = _image({(1, 5): 10.0, (1, 6): 10.0, (1, 7): 10.0})
    valid2[1, 6] = False
    labels2 = label_clusters(rng2, valid2, min_size=1, spec=SPEC)
    assert labels2[1, 6] == 0 and labels2[1, 5] != labels2[1, 7]


def test_size_filter_and_consecutive_int32_labels() -> None:
    pix = {(1, c): 10.0 for c in range(20, 23)}  # 3 pixels
    pix.update({(1, c): 10.0 for c in range(40, 50)})  # 10 pixels
    pix.update({(1, c): 10.0 for c in range(100, 130)})  # 30 pixels
    rng, valid = _image(pix)
    labels = label_clusters(rng, valid, min_size=5, max_size=20, spec=SPEC)
    assert labels.dtype == np.int32
    assert set(np.unique(labels)) == {0, 1}
    assert (labels[1, 40:50] == 1).all() and labels[1, 20:23].sum() == 0 and labels[1, 100:130].sum() == 0
    labels = label_clusters(rng, valid, min_size=1, max_size=100, spec=SPEC)
    assert set(np.unique(labels)) == {0, 1, 2, 3}


@settings(max_examples=60, deadline=None)
@given(
    rng=arrays(np.float32, SPEC.shape, elements=st.one_of(st.just(0.0), st.floats(0.5, 60.0, width=32))),
    theta=st.floats(2.0, 60.0),
    min_size=st.integers(1, 6),
)
def test_labels_are_the_beta_components(rng: np.ndarray, theta: float, min_size: int) -> None:
    valid = rng > 0
    labels = label_clusters(rng, valid, beta_deg=theta, min_size=min_size, max_size=50, spec=SPEC)
    assert labels.dtype == np.int32 and not (labels[~valid] != 0).any()
    k = labels.max()
    assert set(np.unique(labels[labels > 0])) == set(range(1, k + 1))
    sizes = np.bincount(labels.ravel(), minlength=k + 1)[1:]
    assert ((sizes >= min_size) & (sizes <= 50)).all()
    psi_v = -np.diff(SPEC.inclinations)
    R, C = SPEC.shape
    for r in range(R):
        for c in range(C):
            if not valid[r, c]:
                continue
            for rr, cc, psi in ((r, (c + 1) % C, SPEC.azimuth_resolution_rad), (r + 1, c, psi_v[r] if r + 1 < R else 0)):
                if rr >= R or not valid[rr, cc]:
                    continue
                b = beta_deg(float(rng[r, c]), float(rng[rr, cc]), psi)
                if b > theta + 1e-6:  # joined pixels share a label (0 together if filtered)
                    assert labels[r, c] == labels[rr, cc]


def test_boxes_become_clusters_of_their_own() -> None:
    spec = get_sensor("hdl64")
    H = spec.mount_height_m
    boxes = [ground_box(H, 10.0, 3.0, 4.5, 1.9, 1.5), ground_box(H, 15.0, -4.0, 4.5, 1.9, 1.6, yaw_rad=0.5), ground_box(H, -8.0, 0.0, 0.6, 0.6, 1.8)]
    rc = cast(spec, boxes)
    ri = project(simulate(spec, boxes), spec)
    g = ground_mask(ri)
    labels = label_clusters(ri, ri.valid & ~g)
    z = ri.xyz[..., 2]
    for b, box in enumerate(boxes):
        # the faces form one main cluster; surfaces seen at grazing incidence (a roof below the
        # sensor, the far end of a side face) fail the β test between neighbours and may split
        # off as strips of their own — still obstacles, never merged with anything else
        face = (rc.hit_id == b) & ~g & (z < box.z_max - 0.02)
        ids = labels[face]
        assert ids.size > 10 and (ids > 0).all()
        assert np.bincount(ids).max() >= 0.9 * ids.size
        # no cluster mixes this box with the ground or another box
        for lab in np.unique(labels[rc.hit_id == b]):
            if lab:
                assert (rc.hit_id[labels == lab] == b).all()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"beta_deg": 0}, r"beta_deg must be in \(0, 90\)"),
        ({"beta_deg": 95.0}, "beta_deg"),
        ({"min_size": 0}, "min_size must be a positive integer, got 0"),
        ({"max_size": 2.5}, "max_size must be a positive integer"),
        ({"min_size": 30, "max_size": 20}, r"min_size \(30\) must be <= max_size \(20\)"),
    ],
)
def test_bad_parameters(kwargs: dict, match: str) -> None:
    rng, valid = _image({(1, 1): 5.0})
    with pytest.raises(ClusteringError, match=match):
        label_clusters(rng, valid, spec=SPEC, **kwargs)


def test_bad_arrays() -> None:
    rng, valid = _image({(1, 1): 5.0})
    with pytest.raises(ClusteringError, match="needs spec="):
        label_clusters(rng, valid)
    with pytest.raises(ClusteringError, match=r"shape \(4, 360\), got \(4, 10\)"):
        label_clusters(rng[:, :10], valid[:, :10], spec=SPEC)
    with pytest.raises(ClusteringError, match="valid_mask must be a bool array"):
        label_clusters(rng, valid.astype(int), spec=SPEC)
    bad = rng.copy()
    bad[2, 3] = np.nan
    with pytest.raises(ClusteringError, match=r"pixel \(2, 3\) is nan"):
        label_clusters(bad, valid, spec=SPEC)


def test_empty_pixels_never_join_a_cluster_whatever_the_mask():
    """The detector passes ~ground (not valid & ~ground): the kernel itself skips empty pixels."""
    from synsimplex.lidar.ground import ground_mask
    from synsimplex.lidar.raycast import ground_box, simulate_range_image
    from synsimplex.lidar.sensors import get_sensor

    spec = get_sensor("hdl32")
    boxes = [ground_box(spec.mount_height_m, x, y, 4.5, 1.8, 1.5) for x, y in ((8.0, 0.5), (15.0, -3.0), (-9.0, 2.0))]
    ri = simulate_range_image(spec, boxes, dropout=0.3, noise_std_m=0.02, rng=np.random.default_rng(3))
    assert (~ri.valid).sum() > 1000  # plenty of empty pixels
    ground = ground_mask(ri)
    a = label_clusters(ri, ~ground, 10.0, 3, 20000)
    b = label_clusters(ri, ri.valid & ~ground, 10.0, 3, 20000)
    np.testing.assert_array_equal(a, b)
    assert a.max() >= 3 and not (a[~ri.valid] > 0).any()


def test_seeded_labelling_equals_the_plain_one_and_reports_a_component_it_cut() -> None:
    """label_seeded_kernel: all columns as seeds = label_kernel; seeds covering every pixel to
    cluster = the same labels; seeds missing part of a component's columns: flagged incomplete."""
    from synsimplex.lidar.clustering import label_kernel, label_seeded_kernel

    rng = np.zeros((4, 12), dtype=np.float32)
    rng[1:3, 2:5] = 10.0  # one component in columns 2..4
    rng[0:2, 8:10] = 20.0  # another in columns 8..9
    valid = rng > 0
    args = (np.full(3, 0.03), np.cos(np.full(3, 0.03)), 0.05, math.cos(0.05), math.tan(math.radians(10.0)), 1, 100)
    plain, k = label_kernel(rng, valid, *args)
    assert k == 2
    every = label_seeded_kernel(rng, valid, *args, np.arange(12))
    np.testing.assert_array_equal(every[0], plain)
    assert every[1] == 2 and every[3]
    np.testing.assert_array_equal(every[2], np.flatnonzero(plain))
    covering = label_seeded_kernel(rng, valid, *args, np.array([2, 3, 4, 8, 9]))
    np.testing.assert_array_equal(covering[0], plain)
    assert covering[3]
    cut = label_seeded_kernel(rng, valid, *args, np.array([2, 8]))  # seeds in part of each component
    assert not cut[3]  # the components grew into columns outside the seeds: not the plain result's proof


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf, -0.5, -(2.0 ** -100)])
def test_bad_range_names_the_first_bad_pixel(value) -> None:
    """The range check (numpy min / max, then the index) catches NaN (min and max are NaN), +inf
    (max), −inf and negatives (min), and names the first bad pixel in row-major order; −0.0 and
    +0.0 are empty pixels, not errors."""
    rng, valid = _image({(1, 1): 5.0})
    bad = rng.copy()
    bad[3, 7] = value  # a later bad pixel must not be the one named
    bad[2, 300] = value
    with pytest.raises(ClusteringError, match=rf"pixel \(2, 300\) is {value!r}"):
        label_clusters(bad, valid, spec=SPEC)
    zeros = rng.copy()
    zeros[0, 0], zeros[0, 1] = -0.0, 0.0
    label_clusters(zeros, valid, spec=SPEC)
