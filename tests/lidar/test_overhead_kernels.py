"""The batched overhead proof (lidar/overhead_kernels.worst_columns behind obstacles_overhead) against
the plain formulation: the whole-image form of tests/lidar/test_overhead.py (`_overhead_whole_image`,
independent of the package's per-part code), verdict for verdict (flag, bound, required, reason) or
error for error, on random range images built to exercise every branch of the column walk.

Mutants tried (each makes a test here fail): the walk comparing in float64 instead of numpy's float32
(drop the ``np.float32`` casts in worst_columns: ``test_the_walk_compares_in_float32_as_numpy``); the
worst column chosen by the highest bound (``u > worst_u``) or the ray taken at the near end whatever
the beam's sign (both: the random test); the walk switched off (``while False``: the random and the
float32 tests); no fallback for a non-finite value (``test_a_non_finite_value_takes_the_plain_form``).
(``u <= worst_u`` for ``u < worst_u`` is an equivalent mutant: tied proven columns give equal
verdicts.)"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from synsimplex.lidar import overhead as oh
from synsimplex.lidar.range_image import RangeImage
from synsimplex.lidar.sensors import get_sensor
from tests.lidar.test_overhead import _overhead_whole_image

SPEC = get_sensor("hdl32")
H = SPEC.mount_height_m


def _image(rng: np.random.Generator, n_cols: int, empty: float) -> tuple[RangeImage, np.ndarray]:
    """A random frame: in each column a part (label 1–5, three columns per label) of a few beams within
    2 m in depth, the beams below it passing far beyond (30–60 m), except that the first beam below
    may return within or just outside SAME_PART_M of the part's depth (the walk), nearer (hit
    something) or nothing; then cells emptied at random (rate ``empty``)."""
    n = SPEC.n_beams
    rho = rng.uniform(30.0, 60.0, size=(n, n_cols))
    z = rng.uniform(-H, 1.0, size=(n, n_cols))
    labels = np.zeros((n, n_cols), dtype=np.int32)
    valid = rng.random((n, n_cols)) >= empty
    for c in range(n_cols):
        r0 = int(rng.integers(0, n - 1))
        r1 = min(n, r0 + int(rng.integers(1, 5)))
        depth = rng.uniform(3.0, 15.0)
        rho[r0:r1, c] = depth + rng.uniform(0.0, 2.0, size=r1 - r0)
        z[r0:r1, c] = rng.uniform(-0.5, 3.0, size=r1 - r0)
        labels[r0:r1, c] = 1 + (c // 3) % 5
        if r1 < n:
            kind = int(rng.choice(4, p=[0.7, 0.1, 0.1, 0.1]))
            if kind == 1:  # the part's own lower return (or just not: 0.5 m is the limit)
                rho[r1, c] = depth + rng.uniform(-0.7, 0.9)
            elif kind == 2:  # something nearer
                rho[r1, c] = depth - 1.0
            elif kind == 3:
                valid[r1, c] = False
    az = rng.uniform(-0.3, 0.3, size=(1, n_cols))
    xyz = np.stack([rho * np.cos(az), rho * np.sin(az), z], axis=-1).astype(np.float32)
    xyz[~valid] = 0.0
    labels[~valid] = 0
    range_m = np.where(valid, np.linalg.norm(xyz, axis=-1), 0.0).astype(np.float32)
    return RangeImage(range_m, xyz, np.zeros((n, n_cols), dtype=np.int32), SPEC), labels


def _oracle(frame: RangeImage, labels: np.ndarray, label: int, ego_h: float, clearance: float):
    try:
        return _overhead_whole_image(frame, labels, label, ego_h, clearance)
    except oh.OverheadError as exc:
        return type(exc)


def _got(verdicts: dict, label: int):
    v = verdicts[label]
    return type(v) if isinstance(v, oh.OverheadError) else v


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_cols=st.integers(1, 16), empty=st.sampled_from([0.0, 0.2, 0.5]),
       ego_h=st.floats(-1.0, 3.0), clearance=st.sampled_from([0.0, 0.3]))
def test_the_batched_proof_is_the_plain_one(seed, n_cols, empty, ego_h, clearance) -> None:
    frame, labels = _image(np.random.default_rng(seed), n_cols, empty)
    ego_h = max(ego_h, 0.0)  # (0 lets the low parts pass: both outcomes are exercised)
    wanted = [1, 2, 3, 4, 5, 9]  # 9: no pixel
    got = oh.obstacles_overhead(frame, labels, wanted, ego_h, clearance)
    for label in wanted:
        if label == 9:
            assert isinstance(got[9], oh.OverheadError)
            continue
        if not (labels == label).any():
            continue
        assert _got(got, label) == _oracle(frame, labels, label, ego_h, clearance)


def test_both_outcomes_and_every_branch_occur() -> None:
    """The random frames above reach overhead parts, each 'not overhead' reason and the walk."""
    reasons: set[str] = set()
    for seed in range(60):
        frame, labels = _image(np.random.default_rng(seed), 8, 0.2)
        for v in oh.obstacles_overhead(frame, labels, [1, 2, 3, 4, 5], 0.0, 0.0).values():
            if isinstance(v, oh.OverheadVerdict):
                reasons.add(v.reason.split(" ")[0] + (" ok" if v.overhead else "") + (" beyond" if "not beyond" in v.reason else ""))
    assert {"underside ok", "underside", "the beyond", "lowest"} <= reasons, reasons


def _walk_tie_frame() -> tuple[RangeImage, np.ndarray, float]:
    """One column: the part's single return on beam 10 at ρ = far (in [7.5, 8) m); beam 11's return
    at the float32 nearest (far + SAME_PART_M), which lies above far + SAME_PART_M in float64 (so a
    float64 comparison would not absorb it; near − 0.5 is exact in float32, so the tie can only be
    at the far end), beam 12 far beyond (the proof's free ray once beam 11 is absorbed)."""
    for far in np.arange(7.5, 8.0, 0.001, dtype=np.float32):
        tie = np.float32(float(far) + oh.SAME_PART_M)
        if float(tie) > float(far) + oh.SAME_PART_M:
            break
    else:  # pragma: no cover
        raise AssertionError("no tie found")
    near = far
    n = SPEC.n_beams
    xyz = np.zeros((n, 1, 3), dtype=np.float32)
    xyz[10, 0] = (near, 0.0, 3.5)
    xyz[11, 0] = (tie, 0.0, 3.4)
    xyz[12, 0] = (60.0, 0.0, -H)
    range_m = np.linalg.norm(xyz, axis=-1).astype(np.float32)
    labels = np.zeros((n, 1), dtype=np.int32)
    labels[10, 0] = 1
    return RangeImage(range_m, xyz, np.zeros((n, 1), dtype=np.int32), SPEC), labels, float(near)


def test_the_walk_compares_in_float32_as_numpy() -> None:
    frame, labels, _near = _walk_tie_frame()
    want = _overhead_whole_image(frame, labels, 1, 1.0, 0.3)
    assert "not beyond" not in want.reason  # the oracle absorbed beam 11 (float32 comparison)
    assert oh.obstacles_overhead(frame, labels, [1], 1.0, 0.3)[1] == want


@pytest.mark.parametrize("where", [(10, 0, 2), (11, 0, 0), (12, 0, 1)])
def test_a_non_finite_value_takes_the_plain_form(where) -> None:
    """A NaN in the part, in the walk or in the beam below: the plain form's verdict or error."""
    frame, labels, _near = _walk_tie_frame()
    frame.xyz[where] = math.nan
    got = oh.obstacles_overhead(frame, labels, [1], 1.0, 0.3)
    assert _got(got, 1) == _oracle(frame, labels, 1, 1.0, 0.3)


def test_an_image_the_kernel_does_not_take_is_judged_plainly() -> None:
    """float64 coordinates (not the documented float32) and an int ego height: the plain form."""
    frame, labels = _image(np.random.default_rng(3), 6, 0.2)
    wide = RangeImage(frame.range_m, frame.xyz.astype(np.float64), frame.point_index, SPEC)
    for f, ego_h in ((wide, 0.5), (frame, 1)):
        got = oh.obstacles_overhead(f, labels, [1, 2], ego_h, 0.3)
        for label in (1, 2):
            assert _got(got, label) == _oracle(f, labels, label, ego_h, 0.3)


def test_part_pixels_are_each_labels_pixels_grouped_by_column() -> None:
    """overhead_kernels.part_pixels against numpy: part p's pixels are np.nonzero(labels == label),
    ordered by (column, row); labels outside the table or mapped to −1 belong to no part. Mutant
    tried: the fill loop row-major (``for r`` outside ``for c``): fails here."""
    from synsimplex.lidar.overhead_kernels import part_pixels

    rng = np.random.default_rng(5)
    for _ in range(200):
        labels = rng.integers(-2, 9, size=(int(rng.integers(1, 7)), int(rng.integers(1, 9)))).astype(np.int32)
        wanted = sorted(set(rng.integers(-3, 11, size=int(rng.integers(1, 5))).tolist()))
        lo = wanted[0]
        table = np.full(wanted[-1] - lo + 1, -1, dtype=np.int64)
        table[np.asarray(wanted) - lo] = np.arange(len(wanted))
        rows, cols, first, last = part_pixels(labels, table, lo)
        assert len(rows) == int(np.isin(labels, wanted).sum())
        for p, label in enumerate(wanted):
            r, c = np.nonzero(labels == label)
            order = np.lexsort((r, c))
            assert rows[first[p]:last[p]].tolist() == r[order].tolist()
            assert cols[first[p]:last[p]].tolist() == c[order].tolist()


def test_the_kernels_horizontal_ranges_are_numpys_float32_hypot() -> None:
    """The kernel's ρ (numba: the C library's hypotf) is numpy's float32 np.hypot value for value,
    on random coordinates at every scale and on zeros, signed zeros, subnormals, huge values, inf
    and NaN (the plain form and every oracle here use numpy's)."""
    from synsimplex.lidar.overhead_kernels import horizontal_ranges

    rng = np.random.default_rng(11)
    n = 200_000
    xy = (rng.normal(size=(n, 2)) * np.exp(rng.uniform(-30, 30, size=(n, 1)))).astype(np.float32)
    special = np.array([0.0, -0.0, 1e-45, -1e-45, 1e-38, 3.4e38, -3.4e38, np.inf, -np.inf, np.nan, 1.0, 80.0],
                       dtype=np.float32)
    sx, sy = np.meshgrid(special, special)
    xy = np.concatenate([xy, np.stack([sx.ravel(), sy.ravel()], axis=1)])
    xyz = np.zeros((1, len(xy), 3), dtype=np.float32)
    xyz[0, :, :2] = xy
    got = horizontal_ranges(xyz, np.zeros(len(xy), dtype=np.int64), np.arange(len(xy), dtype=np.int64))
    with np.errstate(over="ignore"):
        want = np.hypot(xy[:, 0], xy[:, 1])
    assert got.dtype == want.dtype == np.float32
    assert np.array_equal(got.view(np.uint32), want.view(np.uint32)) or np.array_equal(got, want, equal_nan=True)
