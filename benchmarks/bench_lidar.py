"""LiDAR pipeline timing (plain script; same figures as `synsimplex bench lidar`).

    .venv/bin/python benchmarks/bench_lidar.py [--repeats N] [--noise M] [--json]

Prints the median per-frame time of projection + ground removal + clustering + obstacle
extraction after JIT warm-up, for the real nuScenes sweep (HDL-32E) and a simulated HDL-64E
street scene, and the ray-caster's rays per second. Targets on the 2-core reference machine:
<= 5 ms (nuScenes) and <= 15 ms (hdl64). See docs/lidar.md for the measured figures.
"""

from __future__ import annotations

import sys

from synsimplex.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", "lidar", *sys.argv[1:]]))
