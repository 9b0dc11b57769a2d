"""Cold start of `synsimplex detect` (issue 13): the first run after install (empty numba cache)
against a warm one (cache filled); target: first within 4x warm.

    python benchmarks/bench_cold_start.py [--warm-runs 3] [--path cli|api] [--cloud FILE] [--sensor hdl32]
                                          [-- DETECT ARGS]

``--path cli`` (default) times the whole command
``synsimplex detect <cloud> --sensor hdl32 --out <tmp> <DETECT ARGS>`` in a fresh interpreter
(DETECT ARGS default: ``--forward 90 --self-occlusion 5.4``, the README's nuScenes example); ``--path api``
times the least a caller needs (import, read the sweep, ``LidarDetector(spec).detect(cloud)``
with the default ``noise_aware`` ground method), i.e. what lazy compilation alone costs. Each
interpreter gets its own ``NUMBA_CACHE_DIR``: a new empty one for the first run, the one the first
run filled for the warm runs. Prints the first run's wall time, the warm runs' (median and min),
the ratio first / median warm, in wall time and in CPU time (user + system: what a quiet
machine's wall time would be; other jobs' load inflates the wall time of the long first run more
than that of the short warm ones), and whether each run printed the compile notice.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CLOUD = ROOT.parent / "shared" / "data" / "nuscenes-demo" / "LIDAR_TOP.pcd.bin"

API_SCRIPT = """
import sys
from synsimplex.jit import compiled_kernels
from synsimplex.lidar.io import read_points
from synsimplex.lidar.pipeline import LidarDetector
from synsimplex.lidar.sensors import get_sensor
det = LidarDetector(get_sensor(sys.argv[2])).detect(read_points(sys.argv[1]))
print(len(det.obstacles), "obstacles", file=sys.stderr)
print("compiled", len(compiled_kernels()), "scipy.signal" in sys.modules, file=sys.stderr)
"""


#: the README's nuScenes example (the sweep's forward axis, the ego body's returns masked)
DEFAULT_DETECT_ARGS = ("--forward", "90", "--self-occlusion", "5.4")


def run_once(path: str, cloud: Path, sensor: str, cache_dir: Path, out_dir: Path,
             detect_args: tuple[str, ...] = DEFAULT_DETECT_ARGS) -> tuple[float, float, str]:
    """Wall time and CPU time (user + system, s) of one fresh interpreter, and its stderr. The
    command is single-threaded, so on a quiet machine its CPU time is its wall time; on a shared
    one the CPU time is the figure that other jobs' load does not inflate."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir), MPLBACKEND="Agg")
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT / "src"), env.get("PYTHONPATH")) if p)
    if path == "cli":
        cmd = [sys.executable, "-m", "synsimplex", "detect", str(cloud), "--sensor", sensor, "--out", str(out_dir),
               *detect_args]
    else:
        cmd = [sys.executable, "-c", API_SCRIPT, str(cloud), sensor]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr}")
    return wall, cpu, proc.stderr


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--warm-runs", type=int, default=3, help="warm runs after the first (default: 3)")
    ap.add_argument("--path", choices=("cli", "api"), default="cli", help="what to time (default: cli)")
    ap.add_argument("--cloud", type=Path, default=DEFAULT_CLOUD, help="sweep file (default: the nuScenes demo)")
    ap.add_argument("--sensor", default="hdl32", help="sensor preset (default: hdl32)")
    ap.add_argument("detect_args", nargs="*", metavar="DETECT_ARGS",
                    help="more detect arguments, after -- (default: --forward 90 --self-occlusion 5.4)")
    args = ap.parse_args()
    detect_args = tuple(args.detect_args) or DEFAULT_DETECT_ARGS
    if args.warm_runs < 1:
        ap.error(f"--warm-runs must be >= 1, got {args.warm_runs}")
    with tempfile.TemporaryDirectory(prefix="bench-cold-") as tmp:
        cache, out = Path(tmp) / "numba-cache", Path(tmp) / "out"
        out.mkdir()
        load_before = os.getloadavg()[0]
        first, first_cpu, first_err = run_once(args.path, args.cloud, args.sensor, cache, out, detect_args)
        warm = [run_once(args.path, args.cloud, args.sensor, cache, out, detect_args) for _ in range(args.warm_runs)]
    warm_s = [w for w, _, _ in warm]
    warm_cpu = [c for _, c, _ in warm]
    median = statistics.median(warm_s)
    median_cpu = statistics.median(warm_cpu)
    announced = "compiling" in first_err
    extra = " ".join(detect_args) if args.path == "cli" else "(api)"
    print(f"path: {args.path}  cloud: {args.cloud.name}  sensor: {args.sensor}  {extra}  "
          f"load average (1 min) before / after: {load_before:.2f} / {os.getloadavg()[0]:.2f}")
    print(f"first run (empty cache): {first:.2f} s wall, {first_cpu:.2f} s CPU"
          f"  (compile notice on stderr: {'yes' if announced else 'no'})")
    print(f"warm runs ({len(warm_s)}): median {median:.2f} s wall (min {min(warm_s):.2f} s), "
          f"median {median_cpu:.2f} s CPU  (compile notice: {'yes' if any('compiling' in e for _, _, e in warm) else 'no'})")
    print(f"ratio first / median warm: {first / median:.2f}x wall, {first_cpu / median_cpu:.2f}x CPU  (target <= 4x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
