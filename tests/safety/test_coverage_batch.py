"""safety/coverage.py speed paths (issue 19, third pass) give the very floats of the plain
formulation: a ring wholly in front skips the clip (projected_interval), and ``coverages`` judges
all verified obstacles of a tick with the detections prepared once."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import Polygon

from synsimplex.safety.coverage import clip_front, coverage, coverages, projected_interval


def _clipped_interval(ring: np.ndarray, u: np.ndarray, d: float) -> tuple[float, float] | None:
    """The oracle: every ring clipped to p·u ≥ δ first, then projected (the module docstring's
    formulation, without the wholly-in-front shortcut)."""
    n = np.array([-u[1], u[0]])
    delta = max(1e-6 * d, 1e-12)
    pts = clip_front(ring, u, delta) if len(ring) > 1 else ring[(ring @ u) >= delta]
    if len(pts) == 0:
        return None
    t = d * (pts @ n) / (pts @ u)
    return float(t.min()), float(t.max())


def _random_ring(rng: np.random.Generator) -> np.ndarray:
    k = int(rng.integers(1, 12))
    centre = rng.normal(0.0, 8.0, size=2)
    return centre + rng.normal(0.0, rng.uniform(0.1, 6.0), size=(k, 2))


def test_projected_interval_equals_clip_everything() -> None:
    rng = np.random.default_rng(19)
    in_front = straddling = 0
    for _ in range(3000):
        ring = _random_ring(rng)
        c = rng.normal(0.0, 10.0, size=2)
        d = float(np.hypot(c[0], c[1]))
        u = c / d
        got = projected_interval(ring, u, d)
        assert got == _clipped_interval(ring, u, d)  # exact: the same floats
        pu = ring @ u
        in_front += bool((pu >= 1e-6 * d).all())
        straddling += bool((pu >= 1e-6 * d).any() and not (pu >= 1e-6 * d).all())
    assert in_front > 300 and straddling > 300  # both paths exercised


def test_coverages_equal_coverage_one_by_one() -> None:
    rng = np.random.default_rng(7)
    for _ in range(400):
        verified = []
        while len(verified) < int(rng.integers(1, 4)):
            ring = _random_ring(rng)
            if len(ring) >= 3 and Polygon(ring).is_valid:
                verified.append(Polygon(ring))
        dets = [_random_ring(rng) for _ in range(int(rng.integers(0, 4)))]
        for tol in (None, 0.0, 0.5):
            want = [coverage(s, dets, depth_tolerance_m=tol) for s in verified]
            assert coverages(verified, dets, depth_tolerance_m=tol) == want


def test_coverages_of_the_sensor_inside_is_zero_and_empty_raises() -> None:
    around = Polygon([(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)])
    det = np.array([[5.0, -1.0], [6.0, -1.0], [6.0, 1.0], [5.0, 1.0]])
    assert coverages([around], [det]) == [0.0]
    with pytest.raises(ValueError, match="empty"):
        coverages([Polygon()], [det])
    assert math.isclose(coverages([Polygon(det)], [det])[0], 1.0)
