"""The obstacle-grouping kernel compiled in a second interpreter on a cold cache (issue 13, docs/
benchmarks.md "Cold start"): ``python -m synsimplex.lidar.precompile``.

On an empty numba cache the first ``synsimplex detect`` compiles four stage kernels one after
another; the largest, obstacle grouping (the hull), takes ~45 % of the compile time and is needed
last. :func:`start` launches this module beside the caller (:func:`synsimplex.jit.
compile_in_background`), which compiles that kernel with the argument types the detector passes
(int32 labels, float32 xyz, int64 pixel indices, C-contiguous, writable) and caches it while the
caller compiles projection, ground removal and clustering; the caller then loads it from the
cache. The result is the same kernel either way (tests/test_jit.py checks both the types and
that the caller does not compile it again).
"""

from __future__ import annotations

import subprocess

import numpy as np

from synsimplex.jit import compile_in_background
from synsimplex.lidar.obstacles import _group_points_kernel, group_at_kernel


def compile_obstacle_kernel() -> None:
    """Call the grouping kernel once on a one-pixel cluster, with the detector's argument types."""
    labels = np.zeros((2, 2), dtype=np.int32)
    labels[0, 0] = 1
    xyz = np.zeros((2, 2, 3), dtype=np.float32)
    group_at_kernel(labels, xyz, np.zeros(1, dtype=np.int64))


def start() -> subprocess.Popen | None:
    """Compile the grouping kernel in a second interpreter when the cache lacks it (None: cached)."""
    return compile_in_background(__name__, [_group_points_kernel])


if __name__ == "__main__":
    compile_obstacle_kernel()
