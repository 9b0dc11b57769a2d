"""synsimplex.jit: lazy, cached, announced kernels (issue 13 "cold start")."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from synsimplex.jit import choose_cache_dir, kernel, kernel_group, user_cache_dir

SRC = Path(__file__).resolve().parents[1] / "src"

# compiles (or loads) one small LiDAR kernel and reports what this process compiled
ONE_KERNEL = """
import json, sys
import numpy as np
from synsimplex.jit import compiled_kernels
from synsimplex.lidar.obstacles import _cross
assert _cross(0.0, 0.0, 1.0, 0.0, 0.0, 1.0) == 1.0
print(json.dumps(compiled_kernels()))
"""

# the default detector (verified ground) on a tiny synthetic sweep: which heavy modules it loads
VERIFIED_PATH = """
import json, sys
import numpy as np
from synsimplex.lidar.io import PointCloud
from synsimplex.lidar.pipeline import DetectorConfig, LidarDetector
from synsimplex.lidar.sensors import LidarSpec
spec = LidarSpec(name="t", beam_inclinations_rad=(0.0, -0.1, -0.2), n_cols=16, mount_height_m=1.0, max_range_m=50.0)
ang = np.linspace(0.0, 2 * np.pi, 16, endpoint=False)
xyz = np.vstack([np.c_[5 * np.cos(ang), 5 * np.sin(ang), np.full(16, z)] for z in (0.0, -0.5, -1.0)])
cloud = PointCloud(xyz=xyz.astype(np.float32), ring=None, ring_order="top_down", source="test")
LidarDetector(spec, DetectorConfig(ground_method=sys.argv[1], min_cluster_size=1)).detect(cloud)
print(json.dumps({"scipy.signal": "scipy.signal" in sys.modules}))
"""

# the default detector on a tiny synthetic sweep, on an empty cache: every kernel compiled (the
# package's via synsimplex.jit, numba's own library functions by a listener of its own)
DEFAULT_PATH_COMPILES = """
import json, sys
import numpy as np
from numba.core import event
from synsimplex.jit import compiled_kernels
from synsimplex.lidar.io import PointCloud
from synsimplex.lidar.pipeline import LidarDetector
from synsimplex.lidar.sensors import LidarSpec
library = []
class Library(event.Listener):
    def on_start(self, ev):
        f = getattr(ev.data.get("dispatcher"), "py_func", None)
        library.append(f"{getattr(f, '__module__', '?')}.{getattr(f, '__name__', '?')}")
    def on_end(self, ev):
        pass
event.register("numba:compile", Library())
spec = LidarSpec(name="t", beam_inclinations_rad=(0.0, -0.1, -0.2), n_cols=16, mount_height_m=1.0, max_range_m=50.0)
ang = np.linspace(0.0, 2 * np.pi, 16, endpoint=False)
xyz = np.vstack([np.c_[5 * np.cos(ang), 5 * np.sin(ang), np.full(16, z)] for z in (0.0, -0.5, -1.0)])
cloud = PointCloud(xyz=xyz.astype(np.float32), ring=None, ring_order="top_down", source="test")
LidarDetector(spec).detect(cloud)
print(json.dumps({"package": compiled_kernels(), "all": library}))
"""

#: one kernel per detector stage on the default path (docs/benchmarks.md "Cold start")
STAGE_KERNELS = {
    "synsimplex.lidar.range_image._project_kernel",
    "synsimplex.lidar.ground.verified_ground_columns",
    "synsimplex.lidar.clustering.label_seeded_kernel",
    "synsimplex.lidar.obstacles._group_points_kernel",
}
#: plain functions over the stage kernels (each was a kernel compiled beside the one it calls)
NOT_KERNELS = {
    "synsimplex.lidar.ground.verified_ground_kernel",
    "synsimplex.lidar.clustering.label_kernel",
    "synsimplex.lidar.clustering._first_bad_range",
    "synsimplex.lidar.obstacles.group_kernel",
    "synsimplex.lidar.obstacles.group_at_kernel",
}


@pytest.mark.slow
def test_default_detector_compiles_one_kernel_per_stage_once(tmp_path):
    """A cold default detection compiles each package kernel once (one type specialisation),
    the four stage kernels and their helpers only, and none of numba's generic sorts."""
    res = json.loads(_run(DEFAULT_PATH_COMPILES, tmp_path / "cache").stdout)
    package = res["package"]
    assert len(package) == len(set(package)), f"a kernel compiled twice: {package}"
    assert STAGE_KERNELS <= set(package)
    assert not NOT_KERNELS & set(package)
    assert not [f for f in res["all"] if "sort" in f.lower() and not f.startswith("synsimplex.")], res["all"]


def _run(script: str, cache_dir: Path | None, *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, (str(SRC), os.environ.get("PYTHONPATH")))))
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = str(cache_dir)
    proc = subprocess.run([sys.executable, "-c", script, *args], env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return proc


def test_second_process_loads_the_cache_and_compiles_nothing(tmp_path):
    first = _run(ONE_KERNEL, tmp_path / "cache")
    assert json.loads(first.stdout) == ["synsimplex.lidar.obstacles._cross"]
    assert "compiling LiDAR kernels (first run only)…" in first.stderr
    assert any((tmp_path / "cache").rglob("*.nbi")), "no cache index written"
    second = _run(ONE_KERNEL, tmp_path / "cache")
    assert json.loads(second.stdout) == []
    assert "compiling" not in second.stderr  # the notice says only what really happens


# both ray-cast paths (a point list; a noise-free organized frame with a box): the cast kernel
RAYCAST = """
import json
from synsimplex.jit import compiled_kernels
from synsimplex.lidar.boxes import Box
from synsimplex.lidar.raycast import simulate, simulate_range_image
from synsimplex.lidar.sensors import LidarSpec
spec = LidarSpec(name="t", beam_inclinations_rad=(0.0, -0.1, -0.2), n_cols=16, mount_height_m=1.0, max_range_m=50.0)
simulate(spec, ())
simulate_range_image(spec, (Box((5.0, 0.0, 0.5), (1.0, 1.0, 1.0)),))
print(json.dumps(compiled_kernels()))
"""


def test_second_process_loads_the_ray_cast_kernel(tmp_path):
    """Issue 21: the cast kernel had array default arguments, which numba types by their id() (a
    new one per process), so every run compiled it again and wrote one more .nbc file. Now the
    second process compiles nothing, prints no notice and writes no cache file; both cast paths
    share one specialisation (one .nbc for the kernel)."""
    cache = tmp_path / "cache"
    first = _run(RAYCAST, cache)
    assert "synsimplex.lidar.raycast.kernels._cast_rays" in json.loads(first.stdout)
    assert "compiling LiDAR simulation kernels (first run only)…" in first.stderr
    files = sorted(p.name for p in cache.rglob("*.nbc"))
    assert len([f for f in files if "_cast_rays" in f]) == 1, files
    second = _run(RAYCAST, cache)
    assert json.loads(second.stdout) == []
    assert "compiling" not in second.stderr
    assert sorted(p.name for p in cache.rglob("*.nbc")) == files


def test_a_fresh_cache_dir_compiles_again(tmp_path):
    """The oracle of the test above can fail: another empty cache means another compile."""
    _run(ONE_KERNEL, tmp_path / "a")
    assert json.loads(_run(ONE_KERNEL, tmp_path / "b").stdout) == ["synsimplex.lidar.obstacles._cross"]


@pytest.mark.slow
def test_verified_path_does_not_import_scipy_signal():
    # the project's own cache (filled by the rest of the suite or a first run)
    assert json.loads(_run(VERIFIED_PATH, None, "verified").stdout) == {"scipy.signal": False}
    # and the smoothed method, which needs Savitzky-Golay taps, does import it (the check can fail)
    assert json.loads(_run(VERIFIED_PATH, None, "smoothed").stdout) == {"scipy.signal": True}


def test_cache_dir_next_to_sources_when_writable(tmp_path):
    assert choose_cache_dir(tmp_path, env={}) is None


def test_read_only_install_caches_in_the_user_cache_dir(tmp_path, monkeypatch):
    # (root may write anywhere, so the read-only install is what os.access reports for it)
    monkeypatch.setattr("synsimplex.jit.os.access", lambda path, mode: path != tmp_path)
    env = {"HOME": str(tmp_path / "home"), "XDG_CACHE_HOME": str(tmp_path / "xdg")}
    assert choose_cache_dir(tmp_path, env=env) == tmp_path / "xdg" / "synsimplex" / "numba"
    assert choose_cache_dir(tmp_path / "writable", env=env) is None


def test_numba_cache_dir_wins(tmp_path):
    assert choose_cache_dir(tmp_path, env={"NUMBA_CACHE_DIR": "/x/y"}) == Path("/x/y")


def test_user_cache_dir_per_platform(tmp_path):
    home = str(tmp_path)
    assert user_cache_dir({"HOME": home}, "linux") == tmp_path / ".cache" / "synsimplex" / "numba"
    assert user_cache_dir({"HOME": home}, "darwin") == tmp_path / "Library" / "Caches" / "synsimplex" / "numba"
    assert user_cache_dir({"HOME": home, "LOCALAPPDATA": home}, "win32") == tmp_path / "synsimplex" / "numba"


def test_kernel_groups_name_the_layer():
    assert kernel_group("synsimplex.lidar.ground") == "LiDAR"
    assert kernel_group("synsimplex.lidar.raycast") == "LiDAR simulation"
    assert kernel_group("synsimplex.safety.envelope") == "safety-layer"
    assert kernel_group("synsimplex.mission.planner") == "planner"


def _fake_dispatcher(index: Path):
    from types import SimpleNamespace as NS

    return NS(_cache=NS(_cache_file=NS(_index_path=str(index))))


def test_background_compile_starts_only_on_a_cold_cache(tmp_path):
    from synsimplex.jit import cache_is_cold, compile_in_background, wait_for_background

    index = tmp_path / "k.nbi"
    cold = _fake_dispatcher(index)
    assert cache_is_cold(cold)
    proc = compile_in_background("this", [cold])  # any module will do: it runs and exits
    assert proc is not None
    wait_for_background(cold)  # the first call of the kernel waits for its helper ...
    assert proc.returncode == 0
    wait_for_background(cold)  # ... once: later calls do not look again
    index.write_bytes(b"")
    assert not cache_is_cold(cold) and compile_in_background("this", [cold]) is None
    # a numba without the known cache layout: never started (the caller compiles as before)
    assert not cache_is_cold(object()) and compile_in_background("this", [object()]) is None


@pytest.mark.slow
def test_background_helper_caches_the_kernel_the_detector_then_loads(tmp_path):
    """`python -m synsimplex.lidar.precompile` compiles the hull kernel with the detector's own
    argument types: a detection on that cache compiles the other stage kernels but not it (with
    other argument types numba would compile it again, and this test would fail)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"),
               PYTHONPATH=os.pathsep.join(filter(None, (str(SRC), os.environ.get("PYTHONPATH")))))
    subprocess.run([sys.executable, "-m", "synsimplex.lidar.precompile"], env=env, check=True, timeout=300)
    package = set(json.loads(_run(DEFAULT_PATH_COMPILES, tmp_path / "cache").stdout)["package"])
    assert "synsimplex.lidar.obstacles._group_points_kernel" not in package
    assert STAGE_KERNELS - {"synsimplex.lidar.obstacles._group_points_kernel"} <= package


def test_a_kernel_with_an_array_default_is_refused():
    """The safeguard behind test_second_process_loads_the_ray_cast_kernel, at declaration."""
    def with_array_default(x, scratch=np.zeros(0)):
        return x

    def with_scalar_default(x, flag=False, limits=(0.0, 1.0)):
        return x

    with pytest.raises(TypeError, match="unhashable"):
        kernel(with_array_default)
    with pytest.raises(TypeError, match="unhashable"):
        kernel(inline="always")(with_array_default)
    assert kernel(with_scalar_default, cache=False)(2) == 2


# two spawn workers, each with its own empty cache (so both really compile), under a driver that
# shares the compile notice with them (argv[1] == "share") or not
POOL_NOTICE = """
import multiprocessing as mp, os, sys


def work(cache_dir):
    os.environ["NUMBA_CACHE_DIR"] = cache_dir  # before the kernel is declared
    from synsimplex.jit import compiled_kernels
    from synsimplex.lidar.obstacles import _cross
    _cross(0.0, 0.0, 1.0, 0.0, 0.0, 1.0)
    sys.exit(0 if compiled_kernels() == ["synsimplex.lidar.obstacles._cross"] else 3)


if __name__ == "__main__":
    if sys.argv[3] == "driver-compiles-first":  # as paper's driver does while it builds the tasks
        os.environ["NUMBA_CACHE_DIR"] = os.path.join(sys.argv[2], "driver")
        from synsimplex.lidar.obstacles import _cross
        _cross(0.0, 0.0, 1.0, 0.0, 0.0, 1.0)
        del os.environ["NUMBA_CACHE_DIR"]
    if sys.argv[1] == "share":
        from synsimplex.jit import share_compile_notice_with_workers
        share_compile_notice_with_workers()
    ctx = mp.get_context("spawn")
    workers = [ctx.Process(target=work, args=(os.path.join(sys.argv[2], str(i)),)) for i in range(2)]
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    print(os.getpid())
    sys.exit(max(w.exitcode for w in workers))
"""


@pytest.mark.parametrize("share, driver, notices", [
    ("share", "-", 1), ("own", "-", 2), ("share", "driver-compiles-first", 1), ("own", "driver-compiles-first", 3)])
def test_pool_workers_print_the_compile_notice_once(tmp_path, share, driver, notices):
    """Issue 21: a cold campaign printed the notice once per worker (and paper's driver, which
    compiles while it builds the tasks, once more). With the driver sharing it, once; without (the
    mutant), once per process that compiled (all of them do: the oracle can fail)."""
    script = tmp_path / "pool.py"
    script.write_text(POOL_NOTICE)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, (str(SRC), os.environ.get("PYTHONPATH")))))
    proc = subprocess.run([sys.executable, str(script), share, str(tmp_path / "caches"), driver], env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr  # both workers compiled the kernel
    assert proc.stderr.count("compiling LiDAR kernels (first run only)…") == notices, proc.stderr
    assert not list(Path(tempfile.gettempdir(), "synsimplex-compile-notices").glob(f"{int(proc.stdout)}-*"))
