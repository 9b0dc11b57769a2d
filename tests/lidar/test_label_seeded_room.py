"""label_seeded_kernel's seed-sized queue (issue 19, det10: the queue and the sizes sized by the seed
columns' pixels; more labelled pixels than those columns hold stop it with complete False) and its
``valid_when`` (the detector hands its ground mask with False instead of a negated copy), against
the plain labelling (``label_kernel``: every column a seed): a component that reaches beyond its
seed columns within their room is the plain labelling's component, numbered in the seeds' scan
order, and complete is False whenever a label lies outside the seed columns."""

from __future__ import annotations

import numpy as np
import pytest

from synsimplex.lidar.clustering import label_kernel, label_kernel_args, label_seeded_kernel
from synsimplex.lidar.sensors import LidarSpec

SPEC = LidarSpec(name="t", beam_inclinations_rad=tuple(np.linspace(0.1, -0.3, 12)), n_cols=64, mount_height_m=1.0,
                 max_range_m=80.0)


def _image(seed: int):
    """Smooth range bands (components spanning many columns) cut by steps, some empty pixels."""
    rng = np.random.default_rng(seed)
    n_rows, n_cols = SPEC.shape
    base = 10.0 + 5.0 * np.sin(np.linspace(0, rng.uniform(1, 6), n_cols))[None, :] + np.arange(n_rows)[:, None] * 0.05
    steps = rng.random(n_cols) < 0.08
    base = base + np.cumsum(steps)[None, :] * 4.0
    rng_m = np.where(rng.random(base.shape) < 0.05, 0.0, base).astype(np.float32)
    ground = rng.random(base.shape) < 0.15
    return rng_m, ground


def _expected(plain: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    """The plain labels of the components that meet a seed column, renumbered 1.. in the seeds'
    row-major scan order (the order the seeded labelling meets them)."""
    order = []
    for r in range(plain.shape[0]):
        for c in seeds:
            lab = int(plain[r, c])
            if lab and lab not in order:
                order.append(lab)
    out = np.zeros_like(plain)
    for new, lab in enumerate(order, start=1):
        out[plain == lab] = new
    return out


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("seeds", [[0], [31], [5, 6], [0, 63], [10, 20, 30, 40], list(range(0, 64, 2)),
                                   list(range(8, 56))])
def test_components_beyond_the_seed_columns_are_the_plain_ones(seed, seeds):
    rng_m, ground = _image(seed)
    args = label_kernel_args(SPEC, 10.0, 1, 10000)
    plain, _ = label_kernel(rng_m, ~ground, *args)
    cols = np.array(seeds, dtype=np.int64)
    labels, n, kept, complete = label_seeded_kernel(rng_m, ground, *args, cols, False)
    want = _expected(plain, cols)
    in_seeds = np.zeros(labels.shape, dtype=bool)
    in_seeds[:, cols] = True
    if (want != 0).sum() > in_seeds.sum():  # more than the seed columns hold: stopped
        assert (n, kept.size, complete) == (0, 0, False)
        return
    assert (labels == want).all() and n == want.max()
    flat = labels.ravel()
    assert kept.tolist() == np.flatnonzero(in_seeds.ravel() & (flat != 0)).tolist()
    assert complete == (not (labels[~in_seeds] != 0).any())
    # the same with the negated mask and valid_when True (the former call)
    again = label_seeded_kernel(rng_m, ~ground, *args, cols, True)
    assert (again[0] == labels).all() and again[1] == n and (again[2] == kept).all() and again[3] == complete


def test_a_component_much_larger_than_the_seed_columns_is_labelled_whole():
    """One smooth surface over the whole image seeded from one column: more labelled pixels than
    the column holds stop the labelling, complete False (the detector then labels the whole image);
    seeded from every column it is one cluster."""
    n_rows, n_cols = SPEC.shape
    rng_m = np.full((n_rows, n_cols), 12.0, dtype=np.float32)
    ground = np.zeros((n_rows, n_cols), dtype=bool)
    labels, n, kept, complete = label_seeded_kernel(rng_m, ground, *label_kernel_args(SPEC, 10.0, 1, 10000),
                                                    np.array([7], dtype=np.int64), False)
    assert (n, kept.size, complete) == (0, 0, False)
    labels, n, kept, complete = label_seeded_kernel(rng_m, ground, *label_kernel_args(SPEC, 10.0, 1, 10000),
                                                    np.arange(n_cols, dtype=np.int64), False)
    assert n == 1 and (labels == 1).all() and complete and kept.size == labels.size
