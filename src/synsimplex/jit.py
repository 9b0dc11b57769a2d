"""numba kernels compiled lazily, cached on disk, and announced (docs/benchmarks.md "Cold start").

Every numba kernel of the package is declared with :func:`kernel` (``@kernel`` or
``@kernel(inline="always")``), which is ``numba.njit(cache=True, ...)``:

* **lazy**: no signature is given, so a kernel is compiled on its first call with the argument
  types of that call; a command compiles only the kernels it runs;
* **cached**: the machine code is written to numba's cache and loaded by every later process
  (campaign workers included: they import the same modules and find the same cache files).
  The cache root is the package's own ``__pycache__/numba`` when the package directory is
  writable; otherwise (a read-only install) the user cache directory,
  ``<platform cache dir>/synsimplex/numba``, unless ``NUMBA_CACHE_DIR`` names another. Under the
  root the cache lives in a folder named by a stamp of the package's files
  (:func:`source_stamp`), so that a change to any of them starts a cold cache: numba keys a
  kernel's cache by its own source file only (numba/numba#9483), and a kernel whose callee in
  another file, or a module constant it captured, had changed would otherwise load stale machine
  code. Folders of other stamps are removed. The choice is made once, when this module is
  imported, before any kernel is declared, and exported as ``NUMBA_CACHE_DIR`` so that spawned
  workers use the same folder (numba's setting is process-wide: other packages' kernels declared
  afterwards cache there too);
* **compiled in parallel on a cold cache** (:func:`compile_in_background`): a command may start a
  second interpreter that compiles and caches the costliest kernel of its path while this one
  compiles the others; the later call then loads it from the cache (docs/benchmarks.md
  "Cold start"). Nothing changes when the cache is warm or the helper fails: the caller compiles
  whatever is still missing itself;
* **cacheable**: a kernel's default argument values must be hashable (checked when it is declared):
  numba keys an omitted unhashable default by its ``id()``, which differs per process, so the
  cache would never hit;
* **announced**: the first time a process really compiles (a cache miss) one of the package's
  kernels, one line goes to stderr, e.g. ``compiling LiDAR kernels (first run only)…``. Loading
  from the cache says nothing. A campaign's pool workers share one notice with their driver
  (:func:`share_compile_notice_with_workers`).
"""

from __future__ import annotations

import atexit
import hashlib
import multiprocessing
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numba
from numba.core import event

PACKAGE_DIR = Path(__file__).resolve().parent

# what a kernel module's compile notice calls its kernels (the first matching prefix wins)
_KERNEL_GROUPS = (
    ("synsimplex.lidar.raycast", "LiDAR simulation"),  # (the package: raycast.kernels, .noise)
    ("synsimplex.lidar", "LiDAR"),
    ("synsimplex.safety", "safety-layer"),
    ("synsimplex.mission", "planner"),
    ("synsimplex", "synsimplex"),
)


def user_cache_dir(env: Mapping[str, str] | None = None, platform: str | None = None) -> Path:
    """The platform's per-user cache directory for synsimplex's numba cache: ``$XDG_CACHE_HOME``
    or ``~/.cache`` on Linux, ``~/Library/Caches`` on macOS, ``%LOCALAPPDATA%`` on Windows;
    then ``synsimplex/numba``."""
    env = os.environ if env is None else env
    platform = sys.platform if platform is None else platform
    home = Path(env.get("HOME") or Path.home())
    if platform.startswith("win"):
        base = Path(env.get("LOCALAPPDATA") or home / "AppData" / "Local")
    elif platform == "darwin":
        base = home / "Library" / "Caches"
    else:
        base = Path(env.get("XDG_CACHE_HOME") or home / ".cache")
    return base / "synsimplex" / "numba"


def choose_cache_dir(package_dir: Path, env: Mapping[str, str] | None = None) -> Path:
    """The root of the package's numba cache: ``NUMBA_CACHE_DIR`` when set (numba's own setting; a
    stamped folder a synsimplex parent process exported counts as its root), else
    ``package_dir/__pycache__/numba`` when the package directory is writable (next to the sources),
    else the user cache directory (:func:`user_cache_dir`)."""
    env = os.environ if env is None else env
    if env.get("NUMBA_CACHE_DIR"):
        chosen = Path(env["NUMBA_CACHE_DIR"])
        return chosen.parent if chosen.name.startswith(STAMP_PREFIX) else chosen
    if os.access(package_dir, os.W_OK):
        return package_dir / "__pycache__" / "numba"
    return user_cache_dir(env)


#: the name prefix of a cache folder stamped with the package's files (:func:`stamped_cache_dir`)
STAMP_PREFIX = "synsimplex-src-"


def source_stamp(package_dir: Path) -> str:
    """A digest of every file of the package outside ``__pycache__`` (relative path, size and
    modification time in ns: what numba compares for a kernel's own file, for all of them). Any
    edit, checkout or reinstall changes it."""
    digest = hashlib.sha1()
    for path in sorted(package_dir.rglob("*")):
        rel = path.relative_to(package_dir)
        if "__pycache__" in rel.parts or not path.is_file():
            continue
        st = path.stat()
        digest.update(f"{rel.as_posix()}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
    return digest.hexdigest()[:16]


def stamped_cache_dir(root: Path, package_dir: Path) -> Path:
    """The cache folder of the package's current files under ``root`` (:func:`source_stamp`)."""
    return Path(root) / f"{STAMP_PREFIX}{source_stamp(package_dir)}"


def remove_other_stamps(folder: Path) -> None:
    """Remove the stamped cache folders beside ``folder`` but itself (caches of older sources:
    never loaded again). A process still running on older sources then compiles what it misses."""
    try:
        siblings = list(folder.parent.iterdir())
    except OSError:
        return
    for path in siblings:
        if path.name.startswith(STAMP_PREFIX) and path.name != folder.name and path.is_dir():
            shutil.rmtree(path, ignore_errors=True)


def _configure_cache() -> Path:
    chosen = stamped_cache_dir(choose_cache_dir(PACKAGE_DIR), PACKAGE_DIR)
    os.environ["NUMBA_CACHE_DIR"] = str(chosen)  # inherited by spawned campaign workers
    numba.config.CACHE_DIR = str(chosen)  # read by numba's cache locator when a kernel is declared
    remove_other_stamps(chosen)
    return chosen


CACHE_DIR = _configure_cache()


def kernel_group(module: str) -> str:
    """The name the compile notice gives the kernels of ``module`` ("LiDAR", "planner", ...)."""
    for prefix, name in _KERNEL_GROUPS:
        if module == prefix or module.startswith(prefix + "."):
            return name
    return "numba"


#: environment variable naming the announcement shared by a process and its pool workers
_NOTICE_KEY_ENV = "SYNSIMPLEX_COMPILE_NOTICE_KEY"
_NOTICE_DIR = Path(tempfile.gettempdir()) / "synsimplex-compile-notices"


def share_compile_notice_with_workers() -> None:
    """Make the compile notice appear once for this process and the multiprocessing workers it
    starts from now on, instead of once per worker (issue 21: a cold ``paper`` run printed it once
    per worker): the first of them to compile a kernel group claims the notice with a file in the
    temp directory (keyed by this process), the others stay silent; the files are removed when this
    process exits. Call before starting the workers; idempotent."""
    if _shared_notice_key() is not None:
        return
    key = f"{os.getpid()}-{time.time_ns()}"
    os.environ[_NOTICE_KEY_ENV] = key
    atexit.register(_remove_notice_claims, key)
    with COMPILE_NOTICE._lock:
        announced = sorted(COMPILE_NOTICE.announced)
    for group in announced:  # already said here (e.g. while the tasks were built): not again by a worker
        _claim_notice(group)


def _shared_notice_key() -> str | None:
    """The shared-notice key this process takes part in: its own (it called
    :func:`share_compile_notice_with_workers`), its multiprocessing parent's, or None. A process
    started otherwise (``subprocess``) ignores an inherited key: it announces for itself."""
    key = os.environ.get(_NOTICE_KEY_ENV)
    if not key:
        return None
    owner = key.split("-", 1)[0]
    parent = multiprocessing.parent_process()
    if owner == str(os.getpid()) or (parent is not None and owner == str(parent.pid)):
        return key
    return None


def _claim_notice(group: str) -> bool:
    """True when this process should print the notice of ``group`` (it is the first of the
    processes sharing its key, or shares none); an unwritable temp directory prints it."""
    key = _shared_notice_key()
    if key is None:
        return True
    try:
        _NOTICE_DIR.mkdir(exist_ok=True)
        fd = os.open(_NOTICE_DIR / f"{key}-{group.replace(' ', '_')}", os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return False
    except OSError:
        return True
    os.close(fd)
    return True


def _remove_notice_claims(key: str) -> None:
    for path in _NOTICE_DIR.glob(f"{key}-*"):
        try:
            path.unlink()
        except OSError:
            pass


class _CompileNotice(event.Listener):
    """Says once per process and kernel group, on stderr, that kernels are being compiled (once
    for a process and its workers: :func:`share_compile_notice_with_workers`). numba fires
    ``numba:compile`` only on a cache miss (a real compile), never on a cache load."""

    def __init__(self) -> None:
        self.announced: set[str] = set()
        self.compiled: list[str] = []  # "module.function" of every package kernel compiled here
        self._lock = threading.Lock()

    def on_start(self, ev: event.Event) -> None:
        func = getattr(ev.data.get("dispatcher"), "py_func", None)
        module = getattr(func, "__module__", "") or ""
        if not module.startswith("synsimplex"):
            return
        with self._lock:
            self.compiled.append(f"{module}.{func.__name__}")
            group = kernel_group(module)
            if group in self.announced:
                return
            self.announced.add(group)
        if not _claim_notice(group):
            return
        print(f"compiling {group} kernels (first run only)…", file=sys.stderr, flush=True)

    def on_end(self, ev: event.Event) -> None:
        pass


COMPILE_NOTICE = _CompileNotice()
event.register("numba:compile", COMPILE_NOTICE)


def compiled_kernels() -> list[str]:
    """The package kernels this process compiled (cache misses), in order: empty when every
    kernel came from the cache."""
    return list(COMPILE_NOTICE.compiled)


def kernel(fn: Callable | None = None, **options: Any) -> Any:
    """``numba.njit(cache=True, **options)``: the decorator of every package kernel (see the
    module docstring). Use as ``@kernel`` or ``@kernel(inline="always")``."""
    options.setdefault("cache", True)
    if fn is None:
        return lambda f: kernel(f, **options)
    _check_cacheable_defaults(fn)
    return numba.njit(**options)(fn)


def _check_cacheable_defaults(fn: Callable) -> None:
    """Refuse a kernel whose default argument values are unhashable (an array, a tuple of arrays):
    numba types an omitted default by its ``id()`` when it cannot hash it, a new key in every
    process, so the disk cache would never hit and each run would compile the kernel again
    (issue 21: the ray-cast kernel did this)."""
    for value in fn.__defaults__ or ():
        try:
            hash(value)
        except TypeError:
            raise TypeError(f"kernel {fn.__module__}.{fn.__qualname__}: default argument {value!r:.60} is "
                            "unhashable, so numba's cache would miss in every process; pass it explicitly"
                            ) from None


def cache_is_cold(dispatcher: Any) -> bool:
    """True when numba's cache holds nothing for the kernel ``dispatcher`` yet (no index file).
    False when it does, and when the cache layout is not the one this numba version is known to
    use (then nothing is started: the caller just compiles as before)."""
    try:
        index = dispatcher._cache._cache_file._index_path  # numba.core.caching (0.57-0.61)
    except AttributeError:
        return False
    return not os.path.exists(index)


def compile_in_background(module: str, dispatchers: Sequence[Any]) -> subprocess.Popen | None:
    """Start ``python -m module`` (which calls the kernels ``dispatchers`` once with the argument
    types the caller will use, so that numba writes them to the cache) when any of them is cold,
    and return the process; None when all are cached. The helper writes nothing but the cache,
    and is stopped when this interpreter exits (numba replaces cache files atomically, so a
    stopped helper leaves no partial entry)."""
    if not any(cache_is_cold(d) for d in dispatchers):
        return None
    try:
        proc = subprocess.Popen([sys.executable, "-m", module], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, env=dict(os.environ))
    except OSError:
        return None
    atexit.register(_stop, proc)
    for d in dispatchers:
        _PENDING[id(d)] = proc
    return proc


#: helper processes still compiling a kernel, by ``id`` of its dispatcher
_PENDING: dict[int, subprocess.Popen] = {}


def wait_for_background(dispatcher: Any, timeout_s: float = 60.0) -> None:
    """Before the first call of a kernel a helper is compiling (:func:`compile_in_background`):
    wait for the helper (at most ``timeout_s``), so that the call loads the cached kernel instead
    of compiling it a second time. Returns at once when no helper compiles it (the usual case: one
    dict lookup)."""
    proc = _PENDING.pop(id(dispatcher), None)
    if proc is not None:
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            pass  # compile it here as usual


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()


__all__ = ["CACHE_DIR", "STAMP_PREFIX", "cache_is_cold", "choose_cache_dir", "compile_in_background", "compiled_kernels",
           "kernel", "kernel_group", "remove_other_stamps", "share_compile_notice_with_workers", "source_stamp",
           "stamped_cache_dir", "user_cache_dir", "wait_for_background"]
