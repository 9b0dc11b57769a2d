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

from synsimplex.jit import (
    STAMP_PREFIX, choose_cache_dir, kernel, kernel_group, remove_other_stamps, source_stamp, stamped_cache_dir,
    user_cache_dir,
)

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
if sys.argv[2:] == ["control"]:  # the probe's own check: a path that does import it
    import scipy.signal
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
    # nor the smoothed method: its Savitzky-Golay taps are the closed form's fractions (89009f9;
    # scipy's savgol_coeffs solved through LAPACK, CPU-dependent)
    assert json.loads(_run(VERIFIED_PATH, None, "smoothed").stdout) == {"scipy.signal": False}
    # the check can fail: a path that imports it is seen
    assert json.loads(_run(VERIFIED_PATH, None, "verified", "control").stdout) == {"scipy.signal": True}


def test_cache_dir_next_to_sources_when_writable(tmp_path):
    assert choose_cache_dir(tmp_path, env={}) == tmp_path / "__pycache__" / "numba"


def test_read_only_install_caches_in_the_user_cache_dir(tmp_path, monkeypatch):
    # (root may write anywhere, so the read-only install is what os.access reports for it)
    monkeypatch.setattr("synsimplex.jit.os.access", lambda path, mode: path != tmp_path)
    env = {"HOME": str(tmp_path / "home"), "XDG_CACHE_HOME": str(tmp_path / "xdg")}
    assert choose_cache_dir(tmp_path, env=env) == tmp_path / "xdg" / "synsimplex" / "numba"
    assert choose_cache_dir(tmp_path / "writable", env=env) == tmp_path / "writable" / "__pycache__" / "numba"


def test_numba_cache_dir_wins(tmp_path):
    assert choose_cache_dir(tmp_path, env={"NUMBA_CACHE_DIR": "/x/y"}) == Path("/x/y")
    # a stamped folder exported by a synsimplex parent process: its root, whatever the stamp
    assert choose_cache_dir(tmp_path, env={"NUMBA_CACHE_DIR": f"/x/y/{STAMP_PREFIX}0123"}) == Path("/x/y")


def test_source_stamp_moves_with_any_file_of_the_package(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "a.py").write_text("A = 1\n")
    (pkg / "sub" / "table.json").write_text("[1]\n")
    first = source_stamp(pkg)
    (pkg / "__pycache__").mkdir()
    (pkg / "__pycache__" / "a.nbi").write_text("x")  # the cache itself does not count
    assert source_stamp(pkg) == first
    (pkg / "sub" / "table.json").write_text("[2, 3]\n")  # a data file a module may load at import
    second = source_stamp(pkg)
    assert second != first
    os.utime(pkg / "a.py", ns=(1, 1))  # same size, another modification time (a checkout)
    assert source_stamp(pkg) not in (first, second)
    assert stamped_cache_dir(tmp_path, pkg).name == STAMP_PREFIX + source_stamp(pkg)


def test_other_stamps_are_removed(tmp_path):
    keep, old, other = tmp_path / f"{STAMP_PREFIX}new", tmp_path / f"{STAMP_PREFIX}old", tmp_path / "someone-else"
    for d in (keep, old, other):
        d.mkdir()
    remove_other_stamps(keep)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([keep.name, other.name])


# a kernel calling a kernel of another file: a.py is never edited, b.py is
STALE_A = """
from synsimplex.jit import kernel
from b import step


@kernel
def twice(x):
    return 2 * step(x)
"""
STALE_B = """
from synsimplex.jit import kernel


@kernel
def step(x):
    return x + {add}
"""
# argv: the package folder, the cache root, "stamped" (synsimplex.jit's rule) or "plain" (the mutant: one folder)
STALE_RUN = """
import sys
from pathlib import Path
import numba
from synsimplex.jit import stamped_cache_dir
pkg, root = Path(sys.argv[1]), Path(sys.argv[2])
numba.config.CACHE_DIR = str(stamped_cache_dir(root, pkg) if sys.argv[3] == "stamped" else root)
sys.path.insert(0, str(pkg))
from a import twice
print(twice(1))
"""


@pytest.mark.parametrize("rule, second", [("stamped", 2 * (1 + 20)), ("plain", 2 * (1 + 1))])
def test_a_callee_changed_in_another_file_is_recompiled(tmp_path, rule, second):
    """numba keys a kernel's cache by its own file only (numba/numba#9483): after b.py changes, a.py's
    cached ``twice`` still holds the old ``step``. Under synsimplex.jit's stamped cache folder the
    second run compiles again and gives the new answer; under one plain folder (the mutant, numba's
    default) it loads the stale machine code: the oracle can fail."""
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "a.py").write_text(STALE_A)
    (pkg / "b.py").write_text(STALE_B.format(add=1))
    (tmp_path / "run.py").write_text(STALE_RUN)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, (str(SRC), os.environ.get("PYTHONPATH")))))

    def run() -> int:
        proc = subprocess.run([sys.executable, str(tmp_path / "run.py"), str(pkg), str(tmp_path / "cache"), rule],
                              env=env, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
        return int(proc.stdout.strip())

    assert run() == 2 * (1 + 1)
    (pkg / "b.py").write_text(STALE_B.format(add=20))
    assert run() == second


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
