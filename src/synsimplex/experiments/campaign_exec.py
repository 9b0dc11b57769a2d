"""Campaign executors: the local spawn process pool (workers die with the driver) and Ray
(docs/experiments.md "Ray")."""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

from synsimplex.experiments.campaign_store import CampaignError
from synsimplex.experiments.campaign_tasks import EpisodeTask, finish_record, warm_up
from synsimplex.memo import export_memos, preload_memos
from synsimplex.validation import is_integer


EXECUTORS: tuple[str, ...] = ("process", "ray")


EpisodeFn = Callable[["EpisodeTask", "Path | None"], dict]


def die_with_parent(parent_pid: int) -> None:
    """Make this worker process end when its driver ends, however the driver ends (``kill -9``
    included; issue 11): on Linux the kernel's parent-death signal (``prctl(PR_SET_PDEATHSIG,
    SIGKILL)``), elsewhere a daemon thread that polls the parent pid once a second. A driver that
    died before this call is noticed at once. With every worker gone the multiprocessing resource
    tracker sees its pipe close and exits too."""
    import signal
    import sys
    import threading

    armed = False
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            armed = libc.prctl(1, int(signal.SIGKILL), 0, 0, 0) == 0  # 1 = PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            armed = False
    if os.getppid() != parent_pid:
        os._exit(1)
    if not armed:
        def watch() -> None:
            while os.getppid() == parent_pid:
                time.sleep(1.0)
            os._exit(1)

        threading.Thread(target=watch, name="die-with-parent", daemon=True).start()


def _worker_init(warm: bool, parent_pid: int | None = None, memos: dict | None = None) -> None:
    """A worker's start: die with the driver, adopt the driver's analysis memos (the detectability
    analyses its task list computed, synsimplex.memo), warm the kernels."""
    if parent_pid is not None:
        die_with_parent(parent_pid)
    os.environ.setdefault("MPLBACKEND", "Agg")
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    preload_memos(memos)
    if warm:
        warm_up()


def check_executor(executor: str, jobs: int | None, address: str | None) -> None:
    """Validate executor name and jobs (CampaignError naming the field)."""
    if executor not in EXECUTORS:
        raise CampaignError(f"executor: unknown executor {executor!r} (choose from {', '.join(EXECUTORS)})")
    if jobs is not None and (not is_integer(jobs) or jobs < 1):
        raise CampaignError(f"jobs must be an integer >= 1, got {jobs!r}")
    if address is not None and executor != "ray":
        raise CampaignError(f"address {address!r} is only used with executor 'ray' (got executor {executor!r})")


def default_jobs() -> int:
    """Worker count when none is given: the CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _call(fn: EpisodeFn, task: EpisodeTask, trace_dir: Path | None) -> dict:
    try:
        return fn(task, trace_dir)
    except Exception as exc:
        raise CampaignError(f"episode {task.key} failed: {type(exc).__name__}: {exc}\n"
                            f"  reproduce: {task.command()}") from exc


def _pool_call(fn: EpisodeFn, task: EpisodeTask, trace_dir: Path | None, memos: dict | None = None) -> dict:
    t0 = time.perf_counter()
    preload_memos(memos)  # (a search's later generations: analyses its driver computed since the start)
    record = fn(task, trace_dir)
    if record.get("key") != task.key:
        record = finish_record(task, dict(record), time.perf_counter() - t0)
    return record


def _run_pool(todo, fn, trace_dir, finished, jobs, warm) -> None:
    ctx = mp.get_context("spawn")
    pool = cf.ProcessPoolExecutor(max_workers=min(jobs, len(todo)), mp_context=ctx,
                                  initializer=_worker_init, initargs=(warm, os.getpid(), export_memos()))
    try:
        futures = {pool.submit(_pool_call, fn, task, trace_dir): task for task in todo}
        for fut in cf.as_completed(futures):
            task = futures[fut]
            try:
                record = fut.result()
            except Exception as exc:
                raise CampaignError(f"episode {task.key} failed: {type(exc).__name__}: {exc}\n"
                                    f"  reproduce: {task.command()}") from exc
            finished(task, record)
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def check_ray_available(address: str | None) -> Any:
    """The ``ray`` module, after checking that it is installed and that ``address`` (if a
    ``host:port``) accepts connections; CampaignError otherwise. Called before a campaign
    folder is created, so an unavailable Ray writes nothing."""
    try:
        import ray
    except ImportError:
        raise CampaignError("executor 'ray' needs Ray: pip install 'synergistic-simplex[ray]' "
                            "(or use --executor process)") from None
    _check_reachable(address)
    return ray


def _connect_ray(address: str | None, jobs: int | None = None):
    """Connect to (or, with no address, start) Ray. A local Ray started here gets ``num_cpus=jobs``
    so that ``--jobs`` bounds its workers as it bounds the process pool; a cluster's size is its own."""
    ray = check_ray_available(address)
    try:
        if not ray.is_initialized():
            local = {"num_cpus": jobs} if address is None and jobs else {}
            ray.init(address=address, ignore_reinit_error=True, log_to_driver=False,
                     runtime_env={"env_vars": {"MPLBACKEND": "Agg", "SDL_VIDEODRIVER": "dummy"}}, **local)
    except Exception as exc:
        raise CampaignError(f"address: cannot connect to Ray at {address!r}: {type(exc).__name__}: {exc}") from None
    return ray


def _check_reachable(address: str | None, timeout_s: float = 5.0) -> None:
    """Fail fast (CampaignError) when a ``host:port`` / ``ray://host:port`` address does not accept
    TCP connections: ``ray.init`` would otherwise retry for minutes. ``None`` / ``auto`` / ``local``
    are left to Ray."""
    import socket

    if address is None or address in ("auto", "local"):
        return
    target = address.split("://", 1)[1] if "://" in address else address
    host, sep, port = target.rpartition(":")
    if not sep or not port.isdigit() or not host:
        raise CampaignError(f"address: expected HOST:PORT, ray://HOST:PORT or auto, got {address!r}")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
            pass
    except OSError as exc:
        raise CampaignError(f"address: cannot connect to Ray at {address!r}: {exc}") from None


def _run_ray(ray, todo, fn, trace_dir, finished, warm) -> None:
    remote = ray.remote(_ray_call)
    # one copy in the object store, adopted once per worker and batch: the reference travels inside
    # a list, so Ray does not fetch and unpickle it for every call, and a worker fetches it only for
    # a batch whose token it has not seen
    memos = (uuid.uuid4().hex, [ray.put(export_memos())])
    refs = {remote.remote(fn, task, trace_dir, warm, memos): task for task in todo}
    pending = list(refs)
    while pending:
        ready, pending = ray.wait(pending, num_returns=1)
        for ref in ready:
            task = refs[ref]
            try:
                record = ray.get(ref)
            except Exception as exc:
                raise CampaignError(f"episode {task.key} failed on Ray: {exc}\n  reproduce: {task.command()}") from exc
            finished(task, record)


_RAY_WARM = {"done": False}
#: the memo batches (tokens) this Ray worker process has adopted
_RAY_ADOPTED: set[str] = set()


def _ray_call(fn: EpisodeFn, task: EpisodeTask, trace_dir: Path | None, warm: bool,
              memos: tuple[str, list] | dict | None = None) -> dict:
    if isinstance(memos, tuple):  # (token, [object ref]) from _run_ray
        token, boxed = memos
        if token not in _RAY_ADOPTED:
            import ray

            preload_memos(ray.get(boxed[0]))
            _RAY_ADOPTED.add(token)
    else:  # a snapshot itself (or none)
        preload_memos(memos)
    if not _RAY_WARM["done"]:  # once per Ray worker process
        _worker_init(warm)
        _RAY_WARM["done"] = True
    return _pool_call(fn, task, trace_dir)

