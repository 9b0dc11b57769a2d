"""Many closed-loop episodes: a local process pool (default) or Ray, with crash-safe results
(DESIGN.md "Closed loop and experiments", "Errors and safety of the tool itself").

* An :class:`EpisodeTask` names one episode: the study it belongs to (``experiment``), the
  scenario (name or YAML path), ``--set`` overrides, the architecture and the seed. Its
  :attr:`EpisodeTask.key` ``experiment/architecture/seed/<scenario hash>`` identifies it across
  restarts; the hash covers the resolved scenario and the overrides, so editing a scenario file
  makes its episodes run again instead of silently reusing stale results.
* :func:`run_many` runs the tasks and appends one JSON line per *finished* episode to the
  results file (write + flush + fsync per record). Restarting with ``resume=True`` reads the
  file, drops a torn last line (a write cut by ``kill -9``), and runs only the missing tasks.
  Everything is validated (task keys, executor, Ray connection) before anything is written.
* Workers are started with the ``spawn`` method (safe with numba and threads) and each warms
  the numba kernels once in its initializer.

A worker failure stops the campaign with the task's key and its reproduce command; the records
finished so far stay in the file and a restart resumes from there.
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import math
import multiprocessing as mp
import os
import shlex
import tempfile
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from synsimplex.experiments.boundary import Boundary

EXECUTORS: tuple[str, ...] = ("process", "ray")

EpisodeFn = Callable[["EpisodeTask", "Path | None"], dict]
ProgressFn = Callable[[int, int, dict], None]


class CampaignError(RuntimeError):
    """A campaign cannot start or cannot go on; the message names the field, value or task."""


@dataclass(frozen=True)
class EpisodeTask:
    """One episode to run.

    Attributes:
        experiment: study key the episode is reported under (``exp1``, ``exp2``, ``s2m`` or a
            campaign name); not necessarily the scenario's own name.
        scenario: scenario name (``examples/scenarios/<name>.yaml``) or YAML path, as
            ``load_scenario`` takes it.
        architecture: ``ml``, ``ps``, ``ss-m2s``, ``ss-s2m`` or ``ss``.
        seed: episode seed (ScenarioConfig.sample(seed) and every random draw of the episode).
        overrides: ``--set key=value`` pairs applied on top of the scenario, in order.
        scenario_hash: fingerprint of the resolved scenario; :func:`fingerprint` when empty.
        params: extra fields copied into the record (e.g. the campaign sample index).
    """

    experiment: str
    scenario: str
    architecture: str
    seed: int
    overrides: tuple[tuple[str, str], ...] = ()
    scenario_hash: str = ""
    params: tuple[tuple[str, Any], ...] = field(default=())

    @property
    def key(self) -> str:
        """``experiment/architecture/seed/<12-hex scenario hash>``: the resume identity."""
        digest = self.scenario_hash or fingerprint(self.scenario, self.overrides)
        return f"{self.experiment}/{self.architecture}/{self.seed}/{digest[:12]}"

    @property
    def trace_name(self) -> str:
        """File stem of the episode's trace: ``<experiment>-<architecture>-<seed>`` (unique within
        a paper run or a campaign, where every draw has its own seed)."""
        return f"{self.experiment}-{self.architecture}-{self.seed}"

    def command(self) -> str:
        """The ``synsimplex run …`` command line that reproduces this episode exactly."""
        parts = ["synsimplex", "run", "--scenario", self.scenario, "--arch", self.architecture, "--seed", str(self.seed)]
        for k, v in self.overrides:
            parts += ["--set", f"{k}={v}"]
        return shlex.join(parts)


def fingerprint(scenario: str, overrides: Sequence[tuple[str, str]] = (), resolved: str | None = None) -> str:
    """SHA-1 hex of the scenario identity: its name/path, the overrides and (when given) the
    resolved configuration text; used in :attr:`EpisodeTask.key`."""
    payload = json.dumps({"scenario": scenario, "overrides": [list(p) for p in overrides], "resolved": resolved},
                         sort_keys=True)
    return hashlib.sha1(payload.encode()).hexdigest()


def resolved_fingerprint(scenario: str, overrides: Sequence[tuple[str, str]] = ()) -> str:
    """Validate ``scenario`` + ``overrides`` exactly as ``load_scenario`` does (ScenarioError naming
    the key otherwise) and return :func:`fingerprint` over the name, the overrides and the
    scenario file's text (so editing the file changes every key that uses it)."""
    import copy

    from synsimplex.sim.scenarios import apply_overrides, scenario_from_mapping

    path, text, raw = _scenario_source(scenario)
    data = apply_overrides(copy.deepcopy(raw), dict(overrides) if overrides else None)
    scenario_from_mapping(data, source=path.name)
    return fingerprint(scenario, overrides, text)


_SOURCES: dict[str, tuple[float, Any]] = {}


def _scenario_source(scenario: str):
    """(path, text, parsed YAML) of a scenario, cached per file modification time."""
    import yaml

    from synsimplex.sim.scenarios import ScenarioError, resolve_scenario_path

    path = resolve_scenario_path(scenario)
    mtime = path.stat().st_mtime
    cached = _SOURCES.get(str(path))
    if cached is None or cached[0] != mtime:
        # the same file checks as load_scenario; the content is validated with the overrides applied
        try:
            text = path.read_text(encoding="utf-8")
            raw = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ScenarioError(f"{path}: malformed YAML: {exc}") from None
        except OSError as exc:
            raise ScenarioError(f"cannot read scenario {str(path)!r}: {exc.strerror}") from None
        if not isinstance(raw, dict):
            raise ScenarioError(f"{path}: a scenario must be a mapping, got {type(raw).__name__}")
        cached = (mtime, (path, text, raw))
        _SOURCES[str(path)] = cached
    return cached[1]


# ----------------------------------------------------------------------------------------------
# Results file: JSON Lines, one finished episode per line.


class RecordStore:
    """Append-only JSON Lines file of finished episodes, safe against ``kill -9``.

    Each record is written as one line, flushed and fsync'ed before the next; a line without
    its terminating newline at the end of the file is a torn write and is cut off on open (so is
    a last line that is not a JSON record, which only a torn write followed by an external append
    can produce). A bad line anywhere else is corruption and an error naming the line.
    """

    def __init__(self, path: Path):
        self.path = Path(path)
        self._fh = None
        self.dropped_torn_bytes = 0

    def read(self) -> list[dict]:
        """Records in the file (without a torn last line); [] when the file does not exist."""
        if not self.path.exists():
            return []
        data = self.path.read_bytes()
        records, good_end = self._parse(data)
        self.dropped_torn_bytes = len(data) - good_end
        return records

    def _parse(self, data: bytes) -> tuple[list[dict], int]:
        records: list[dict] = []
        pos = 0
        lines = data.split(b"\n")
        for i, line in enumerate(lines):
            last = i == len(lines) - 1
            if last:  # no newline after it: torn (or empty tail)
                break
            try:
                rec = json.loads(line)
                if not isinstance(rec, dict) or "key" not in rec:
                    raise ValueError("not a record")
            except ValueError:
                if i == len(lines) - 2 and lines[-1] == b"":
                    break  # garbage in the very last line: treat as torn too
                raise CampaignError(f"results file {self.path} is corrupt at line {i + 1}: {line[:80]!r}") from None
            records.append(rec)
            pos += len(line) + 1
        return records, pos

    def open_for_append(self) -> None:
        """Open for appending, first cutting off a torn last line."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.path.exists():
            data = self.path.read_bytes()
            _, good_end = self._parse(data)
            if good_end < len(data):
                with open(self.path, "r+b") as fh:
                    fh.truncate(good_end)
                    fh.flush()
                    os.fsync(fh.fileno())
                self.dropped_torn_bytes = len(data) - good_end
        self._fh = open(self.path, "ab")

    def append(self, record: dict) -> None:
        line = json.dumps(finite_or_none(record), sort_keys=True, default=_json_default).encode() + b"\n"
        assert self._fh is not None, "open_for_append() first"
        self._fh.write(line)
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


class CampaignFolder:
    """One writer per campaign folder, and one spec per folder (issue 11), as a context manager.

    Entering creates the folder, takes an exclusive non-blocking ``flock`` on ``DIR/.writer.lock``
    (held until exit; the kernel drops it when the process dies, ``kill -9`` included, so a stale
    lock never blocks a restart) and compares the spec's digest with ``DIR/spec.digest`` (written
    on first use): a second writer, a different spec, or a folder that cannot be written is a
    :class:`CampaignError` naming the folder, before anything is written.
    """

    LOCK_NAME = ".writer.lock"
    DIGEST_NAME = "spec.digest"

    def __init__(self, folder: Path | str, spec_digest: str | None = None) -> None:
        self.folder = Path(folder)
        self.spec_digest = spec_digest
        self._fh = None

    def __enter__(self) -> "CampaignFolder":
        import fcntl

        lock = self.folder / self.LOCK_NAME
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            self._fh = open(lock, "a+")
        except OSError as exc:
            raise CampaignError(f"--out {str(self.folder)!r}: cannot write there: {exc.strerror or exc}") from None
        try:
            fcntl.flock(self._fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self._fh.seek(0)
            holder = self._fh.read().strip() or "?"
            self._fh.close()
            self._fh = None
            raise CampaignError(f"--out {str(self.folder)!r} is being written by another campaign (pid {holder}; "
                                f"lock {lock}); wait for it or choose another --out") from None
        try:
            self._fh.seek(0)
            self._fh.truncate()
            self._fh.write(f"{os.getpid()}\n")
            self._fh.flush()
            self._check_digest()
        except BaseException:
            self.__exit__()
            raise
        return self

    def _check_digest(self) -> None:
        if self.spec_digest is None:
            return
        path = self.folder / self.DIGEST_NAME
        try:
            stored = path.read_text(encoding="utf-8").strip() if path.exists() else None
            if stored is None:
                atomic_write_text(path, self.spec_digest + "\n")
        except OSError as exc:
            raise CampaignError(f"--out {str(self.folder)!r}: cannot write there: {exc.strerror or exc}") from None
        if stored is not None and stored != self.spec_digest:
            raise CampaignError(f"--out {str(self.folder)!r} holds another campaign (spec digest {stored[:12]}, this "
                                f"spec {self.spec_digest[:12]}): its records would mix; choose another --out")

    def __exit__(self, *exc: Any) -> None:
        if self._fh is not None:
            self._fh.close()  # closing the file releases the flock
            self._fh = None


def _json_default(obj: Any) -> Any:
    try:
        import numpy as np

        if isinstance(obj, np.generic):
            return obj.item()
        if isinstance(obj, np.ndarray):
            return obj.tolist()
    except ImportError:  # pragma: no cover - numpy is a dependency
        pass
    if isinstance(obj, (set, tuple)):
        return list(obj)
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _umask_mode() -> int:
    """The mode a normally created file gets (mkstemp's temp files are 0600)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def publish(tmp: str | Path, path: Path) -> None:
    """Give a finished temp file normal permissions and move it over ``path`` atomically."""
    os.chmod(tmp, _umask_mode())
    os.replace(tmp, path)


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` via a temp file in the same folder + fsync + os.replace."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        publish(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


# ----------------------------------------------------------------------------------------------
# Running one task (in a worker).


def run_task(task: EpisodeTask, trace_dir: Path | None = None) -> dict:
    """Run one episode with the real simulator and return its record (flat dict).

    The record is ``EpisodeResult.to_record()`` plus ``key``, ``experiment`` (the study key),
    ``scenario``, ``overrides``, ``command`` (reproduce line), ``wall_s`` and, when ``trace_dir``
    is given, ``trace_file`` (the trace written there atomically as JSON).
    """
    from synsimplex.sim.runner import run_episode
    from synsimplex.sim.scenarios import load_scenario

    t0 = time.perf_counter()
    config = load_scenario(task.scenario, dict(task.overrides) if task.overrides else None)
    result = run_episode(config, task.architecture, task.seed, trace=trace_dir is not None)
    record = dict(result.to_record())
    if trace_dir is not None and getattr(result, "trace", None) is not None:
        name = f"{task.trace_name}.json"
        atomic_write_text(Path(trace_dir) / name, json.dumps(trace_payload(task, result), default=_json_default))
        record["trace_file"] = name  # relative to the trace folder
    return finish_record(task, record, time.perf_counter() - t0)


def trace_payload(task: EpisodeTask, result: Any) -> dict:
    """The JSON object of a trace file: the episode's identity, reproduce command, parameters
    and per-tick trace (sim/runner.py TRACE_FIELDS), non-finite floats as ``null``."""
    return {
        "key": task.key,
        "experiment": task.experiment,
        "scenario": task.scenario,
        "architecture": task.architecture,
        "seed": task.seed,
        "command": task.command(),
        "params": finite_or_none(getattr(result, "params", {})),
        "trace": finite_or_none(result.trace),
    }


def finite_or_none(obj: Any) -> Any:
    """``obj`` with every non-finite float (inf distance when no obstacle is ahead, NaN) replaced
    by ``None``, so that the JSON written is standard JSON."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        return {k: finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_or_none(v) for v in obj]
    try:
        import numpy as np

        if isinstance(obj, np.floating):
            return finite_or_none(float(obj))
        if isinstance(obj, np.ndarray):
            return finite_or_none(obj.tolist())
    except ImportError:  # pragma: no cover
        pass
    return obj


def finish_record(task: EpisodeTask, record: dict, wall_s: float) -> dict:
    """Stamp a worker's record with the task identity (key, study, reproduce command, wall time)."""
    own_experiment = record.get("experiment")
    if own_experiment not in (None, task.experiment):
        record["scenario_experiment"] = own_experiment
    record.update(
        key=task.key,
        experiment=task.experiment,
        architecture=task.architecture,
        seed=task.seed,
        scenario=task.scenario,
        overrides={k: v for k, v in task.overrides},
        command=task.command(),
        wall_s=round(float(wall_s), 4),
    )
    for k, v in task.params:
        record.setdefault(k, v)
    return record


def warm_up() -> None:
    """Compile (or load from the numba cache) the kernels an episode uses, once per worker: runs
    a two-tick episode of Exp 1 under ``ss`` (ray-cast LiDAR, detector, safety layer with both
    links, replay fault), so that no measured episode pays for imports or JIT compilation."""
    from synsimplex.sim.runner import run_episode
    from synsimplex.sim.scenarios import load_scenario

    config = load_scenario("exp1_in_lane", {"sim.timeout_s": "0.1", "preset": "default"})
    run_episode(config, "ss", 0, trace=False)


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


def _worker_init(warm: bool, parent_pid: int | None = None) -> None:
    if parent_pid is not None:
        die_with_parent(parent_pid)
    os.environ.setdefault("MPLBACKEND", "Agg")
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    if warm:
        warm_up()


# ----------------------------------------------------------------------------------------------
# The engine.


def check_tasks(tasks: Sequence[EpisodeTask]) -> None:
    """Validate a task list: architectures known, seeds ints, keys unique (else CampaignError)."""
    from synsimplex.sim.metrics import ARCHITECTURE_ORDER

    seen: dict[str, int] = {}
    for i, task in enumerate(tasks):
        if not isinstance(task, EpisodeTask):
            raise CampaignError(f"tasks[{i}] must be an EpisodeTask, got {type(task).__name__}")
        if task.architecture not in ARCHITECTURE_ORDER:
            raise CampaignError(
                f"tasks[{i}].architecture: unknown architecture {task.architecture!r} "
                f"(choose from {', '.join(ARCHITECTURE_ORDER)})"
            )
        if isinstance(task.seed, bool) or not isinstance(task.seed, int) or task.seed < 0:
            raise CampaignError(f"tasks[{i}].seed must be an integer >= 0, got {task.seed!r}")
        key = task.key
        if key in seen:
            raise CampaignError(f"tasks[{i}] and tasks[{seen[key]}] are the same episode (key {key})")
        seen[key] = i


def check_executor(executor: str, jobs: int | None, address: str | None) -> None:
    """Validate executor name and jobs (CampaignError naming the field)."""
    if executor not in EXECUTORS:
        raise CampaignError(f"executor: unknown executor {executor!r} (choose from {', '.join(EXECUTORS)})")
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise CampaignError(f"jobs must be an integer >= 1, got {jobs!r}")
    if address is not None and executor != "ray":
        raise CampaignError(f"address {address!r} is only used with executor 'ray' (got executor {executor!r})")


def default_jobs() -> int:
    """Worker count when none is given: the CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def run_many(
    tasks: Iterable[EpisodeTask],
    *,
    out: Path | str | None = None,
    jobs: int | None = None,
    executor: str = "process",
    address: str | None = None,
    resume: bool = True,
    trace_dir: Path | str | None = None,
    progress: ProgressFn | None = None,
    episode_fn: EpisodeFn | None = None,
    warm: bool = True,
) -> list[dict]:
    """Run ``tasks`` and return one record per task, in task order.

    Args:
        tasks: the episodes (keys must be unique).
        out: JSON Lines results file; each finished episode is appended (fsync'ed) as it ends.
            ``None`` keeps results in memory only.
        jobs: worker processes (default: the usable CPUs); 1 runs in this process.
        executor: ``"process"`` (local spawn pool) or ``"ray"`` (needs the ``ray`` extra).
        address: Ray cluster address (``ray.init(address=…)``; ``None`` starts a local Ray).
        resume: reuse the finished records already in ``out`` (matched by task key); with
            ``False`` an existing non-empty ``out`` is an error (nothing is overwritten).
        trace_dir: folder for per-episode traces (``<experiment>-<arch>-<seed>.json``).
        progress: called as ``progress(done, total, record)`` after every finished episode
            (also once per reused record, before new work starts).
        episode_fn: ``fn(task, trace_dir) -> record`` run in the workers (default
            :func:`run_task`; must be importable, i.e. a module-level function).
        warm: warm the numba kernels once per worker (:func:`warm_up`).

    Raises:
        CampaignError: invalid tasks/executor, Ray missing or unreachable (raised before
            anything is written), an existing results file without ``resume``, or a failed episode.
    """
    tasks = list(tasks)
    check_tasks(tasks)
    check_executor(executor, jobs, address)
    jobs = jobs or default_jobs()
    fn = episode_fn or run_task
    trace_path = Path(trace_dir) if trace_dir is not None else None

    store = RecordStore(Path(out)) if out is not None else None
    done: dict[str, dict] = {}
    if store is not None:
        existing = store.read()
        if existing and not resume:
            raise CampaignError(f"results file {store.path} already holds {len(existing)} episodes; "
                                "resume or choose another --out")
        wanted = {t.key for t in tasks}
        done = {r["key"]: r for r in existing if r["key"] in wanted}
    todo = [t for t in tasks if t.key not in done]

    ray_mod = _connect_ray(address, jobs) if executor == "ray" and todo else None  # before any write

    total = len(tasks)
    n_done = 0
    if progress is not None:
        for task in tasks:
            if task.key in done:
                n_done += 1
                progress(n_done, total, done[task.key])

    if store is not None:
        store.open_for_append()
    if trace_path is not None:
        trace_path.mkdir(parents=True, exist_ok=True)

    def finished(task: EpisodeTask, record: dict) -> None:
        nonlocal n_done
        if record.get("key") != task.key:
            record = finish_record(task, dict(record), float(record.get("wall_s", 0.0)))
        record = finite_or_none(record)  # as a resumed run would read it back
        if store is not None:
            store.append(record)
        done[task.key] = record
        n_done += 1
        if progress is not None:
            progress(n_done, total, record)

    try:
        if not todo:
            pass
        elif executor == "ray":
            _run_ray(ray_mod, todo, fn, trace_path, finished, warm)
        elif jobs == 1:
            if warm:
                warm_up()
            for task in todo:
                finished(task, _call(fn, task, trace_path))
        else:
            _run_pool(todo, fn, trace_path, finished, jobs, warm)
    finally:
        if store is not None:
            store.close()
    return [done[t.key] for t in tasks]


def _call(fn: EpisodeFn, task: EpisodeTask, trace_dir: Path | None) -> dict:
    try:
        return fn(task, trace_dir)
    except Exception as exc:
        raise CampaignError(f"episode {task.key} failed: {type(exc).__name__}: {exc}\n"
                            f"  reproduce: {task.command()}") from exc


def _pool_call(fn: EpisodeFn, task: EpisodeTask, trace_dir: Path | None) -> dict:
    t0 = time.perf_counter()
    record = fn(task, trace_dir)
    if record.get("key") != task.key:
        record = finish_record(task, dict(record), time.perf_counter() - t0)
    return record


def _run_pool(todo, fn, trace_dir, finished, jobs, warm) -> None:
    ctx = mp.get_context("spawn")
    pool = cf.ProcessPoolExecutor(max_workers=min(jobs, len(todo)), mp_context=ctx,
                                  initializer=_worker_init, initargs=(warm, os.getpid()))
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


def _connect_ray(address: str | None, jobs: int | None = None):
    """Connect to (or, with no address, start) Ray. A local Ray started here gets ``num_cpus=jobs``
    so that ``--jobs`` bounds its workers as it bounds the process pool; a cluster's size is its own."""
    try:
        import ray
    except ImportError:
        raise CampaignError("executor 'ray' needs Ray: pip install 'synergistic-simplex[ray]' "
                            "(or use --executor process)") from None
    _check_reachable(address)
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
    refs = {remote.remote(fn, task, trace_dir, warm): task for task in todo}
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


def _ray_call(fn: EpisodeFn, task: EpisodeTask, trace_dir: Path | None, warm: bool) -> dict:
    if not _RAY_WARM["done"]:  # once per Ray worker process
        _worker_init(warm)
        _RAY_WARM["done"] = True
    return _pool_call(fn, task, trace_dir)


# ----------------------------------------------------------------------------------------------
# Campaign spec (YAML): N randomized scenarios × architectures.


#: Spec range name → (scenario ``--set`` key, lower bound, strict?): every value drawn must be
#: >= (or > when strict) the bound. The obstacle keys address the scenario's first obstacle.
RANGE_FIELDS: dict[str, tuple[str, float | None, bool]] = {
    "obstacle_distance_m": ("obstacles.0.distance_m", 0.0, True),
    "obstacle_height_m": ("obstacles.0.height_m", 0.0, True),
    "obstacle_width_m": ("obstacles.0.width_m", 0.0, True),
    "lateral_offset_m": ("obstacles.0.lateral_offset_m", None, False),
    "inner_edge_offset_m": ("obstacles.0.inner_edge_offset_m", None, False),
    "ego_speed_mps": ("ego.cruise_speed_mps", 0.0, True),
    "lidar_rate_hz": ("lidar.rate_hz", 0.0, True),
}
#: Spec choice name → scenario ``--set`` key.
CHOICE_FIELDS: dict[str, str] = {
    "sensor": "lidar.sensor",
    "fault": "fault.type",
    "obstacle_kind": "obstacles.0.kind",
    "preset": "preset",
    "lidar_rate_hz": "lidar.rate_hz",
}


def _known_faults() -> tuple[str, ...]:
    from synsimplex.sim import scenarios

    return tuple(scenarios.FAULT_TYPES)


class Ranges(BaseModel):
    """Uniform ranges ``[min, max]`` of the randomized scenario parameters (omit = scenario default)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    obstacle_distance_m: tuple[float, float] | None = None
    obstacle_height_m: tuple[float, float] | None = None
    obstacle_width_m: tuple[float, float] | None = None
    lateral_offset_m: tuple[float, float] | None = None
    inner_edge_offset_m: tuple[float, float] | None = None
    ego_speed_mps: tuple[float, float] | None = None
    lidar_rate_hz: tuple[float, float] | None = None

    @model_validator(mode="after")
    def _check(self) -> "Ranges":
        for name, (_, bound, strict) in RANGE_FIELDS.items():
            value = getattr(self, name)
            if value is None:
                continue
            lo, hi = value
            if not (math.isfinite(lo) and math.isfinite(hi)):
                raise ValueError(f"{name} must be finite, got [{lo}, {hi}]")
            if lo > hi:
                raise ValueError(f"{name}: min {lo} > max {hi}")
            if bound is not None and (lo <= bound if strict else lo < bound):
                raise ValueError(f"{name} must be {'>' if strict else '>='} {bound:g}, got min {lo}")
        return self


class Choices(BaseModel):
    """Discrete parameters drawn uniformly per scenario (omit = scenario default)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    sensor: list[str] | None = Field(default=None, min_length=1)
    fault: list[str] | None = Field(default=None, min_length=1)
    obstacle_kind: list[str] | None = Field(default=None, min_length=1)
    preset: list[str] | None = Field(default=None, min_length=1)
    #: discrete LiDAR frame rates, Hz: each distinct rate costs one v_max_safe computation
    #: (~0.1-0.2 s) per process, so a few values are much cheaper than a continuous range.
    lidar_rate_hz: list[float] | None = Field(default=None, min_length=1)

    @field_validator("lidar_rate_hz")
    @classmethod
    def _rates(cls, value):
        if value is None:
            return value
        for r in value:
            if not (math.isfinite(r) and 0 < r <= 100):
                raise ValueError(f"LiDAR rate must be in (0, 100] Hz, got {r!r}")
        return value

    @field_validator("obstacle_kind")
    @classmethod
    def _kinds(cls, value):
        from synsimplex.sim.world import OBSTACLE_KINDS

        return _one_of(value, sorted(OBSTACLE_KINDS), "obstacle kind")

    @field_validator("preset")
    @classmethod
    def _presets(cls, value):
        from synsimplex.sim.scenarios import PRESET_RATES_HZ

        return _one_of(value, list(PRESET_RATES_HZ), "scenario preset")

    @field_validator("sensor")
    @classmethod
    def _sensors(cls, value):
        from synsimplex.lidar.sensors import preset_names

        return _one_of(value, preset_names(), "sensor preset")

    @field_validator("fault")
    @classmethod
    def _faults(cls, value):
        return _one_of(value, list(_known_faults()), "fault type")


def _one_of(value: list[str] | None, known: Sequence[str], what: str) -> list[str] | None:
    """Every listed choice must be a known name (pydantic validator body; None = not drawn)."""
    if value is None:
        return value
    for item in value:
        if item not in known:
            raise ValueError(f"unknown {what} {item!r} (choose from {', '.join(known)})")
    return value


#: most draws a campaign may have: tasks are built (and every draw validated) before the first
#: episode runs, so the bound is checked before anything is allocated (10x the 10,000-draw run)
MAX_EPISODES = 100_000

#: spec fields that do not change any episode: a folder may be resumed with other values
_DIGEST_EXCLUDED = frozenset({"episodes", "jobs", "executor", "address"})


class CampaignSpec(BaseModel):
    """A randomized falsification campaign (examples/campaigns/*.yaml; docs/experiments.md).

    Draw ``i`` (0 ≤ i < episodes) samples every range and choice with its own generator
    ``numpy.random.default_rng([seed, i])`` and runs on *every* listed architecture with the
    episode seed ``seed + i``; the drawn values become ``--set`` overrides of ``scenario``, so each
    episode is reproducible with one ``synsimplex run`` command.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field(default="campaign", min_length=1, pattern=r"^[A-Za-z0-9_.-]+$")
    scenario: str = Field(min_length=1)
    episodes: int = Field(gt=0, le=MAX_EPISODES)
    seed: int = Field(default=0, ge=0)
    architectures: list[str] = Field(min_length=1)
    ranges: Ranges = Ranges()
    choices: Choices = Choices()
    set: dict[str, str | float | int | bool] = Field(default_factory=dict)
    executor: str = "process"
    jobs: int | None = Field(default=None, gt=0)
    address: str | None = None
    trace: bool = False
    decimals: int = Field(default=3, ge=0, le=9)
    #: draws relative to each draw's own envelope (experiments/boundary.py)
    boundary: Boundary = Boundary()
    #: a mutant of experiments/boundary.py MUTANTS (``--mutate``): same draws, one safeguard removed
    mutation: str | None = None

    @field_validator("mutation")
    @classmethod
    def _mutation(cls, value):
        from synsimplex.experiments.boundary import MUTANTS

        if value is not None and value not in MUTANTS:
            raise ValueError(f"unknown mutant {value!r} (choose from {', '.join(MUTANTS)})")
        return value

    @field_validator("architectures")
    @classmethod
    def _archs(cls, value):
        from synsimplex.sim.metrics import ARCHITECTURE_ORDER

        for a in value:
            if a not in ARCHITECTURE_ORDER:
                raise ValueError(f"unknown architecture {a!r} (choose from {', '.join(ARCHITECTURE_ORDER)})")
        if len(set(value)) != len(value):
            raise ValueError(f"architectures listed twice: {value}")
        return value

    @field_validator("executor")
    @classmethod
    def _executor(cls, value):
        if value not in EXECUTORS:
            raise ValueError(f"unknown executor {value!r} (choose from {', '.join(EXECUTORS)})")
        return value

    @model_validator(mode="after")
    def _address(self) -> "CampaignSpec":
        both = [n for n in CHOICE_FIELDS if n in RANGE_FIELDS and getattr(self.choices, n) is not None
                and getattr(self.ranges, n) is not None]
        if both:
            raise ValueError(f"{both[0]} is given both as a range and as choices; keep one")
        if self.address is not None and self.executor != "ray":
            raise ValueError(f"address {self.address!r} needs executor 'ray' (got {self.executor!r})")
        return self

    def digest(self) -> str:
        """SHA-256 of the spec without the fields that do not change episodes (episode count,
        jobs, executor, address): a folder's records belong to one digest (:class:`CampaignFolder`)."""
        payload = json.dumps(self.model_dump(mode="json", exclude=set(_DIGEST_EXCLUDED)), sort_keys=True)
        return hashlib.sha256(payload.encode()).hexdigest()

    def draw(self, i: int) -> list[tuple[str, str]]:
        """The ``--set`` overrides of draw ``i``: fixed ``set`` entries first, then the ranges and
        choices in a fixed order, values rounded to ``decimals``, then the ``boundary`` values
        (relative to the draw's envelope) and the mutant's overrides."""
        return self.draw_with_context(i)[0]

    def draw_with_context(self, i: int) -> tuple[list[tuple[str, str]], Any]:
        """:meth:`draw` and the draw's envelope (:class:`~synsimplex.experiments.boundary.DrawContext`,
        None without a ``boundary`` section), computed from the unmutated draw."""
        from synsimplex.experiments.boundary import MUTANTS, boundary_pairs, draw_context
        from synsimplex.sim.scenarios import _safety_config_fields

        pairs, rng = self._plain_draw(i)
        if not self.boundary.active and self.mutation is None:
            return pairs, None
        ctx = draw_context(self.scenario, pairs)
        mutant = MUTANTS[self.mutation] if self.mutation is not None else None
        pairs = pairs + boundary_pairs(self.boundary, ctx, rng, mutant, self.decimals)
        if mutant is not None:
            pairs += list(mutant.safety(ctx, _safety_config_fields()).items())
        return pairs, ctx

    def _plain_draw(self, i: int) -> tuple[list[tuple[str, str]], Any]:
        import numpy as np

        rng = np.random.default_rng([self.seed, i])
        pairs = [(k, _as_text(v)) for k, v in self.set.items()]
        for name, (key, _, _) in RANGE_FIELDS.items():
            value = getattr(self.ranges, name)
            if value is not None:
                x = round(float(rng.uniform(value[0], value[1])), self.decimals)
                pairs.append((key, _as_text(min(max(x, value[0]), value[1]))))
        for name, key in CHOICE_FIELDS.items():
            options = getattr(self.choices, name)
            if options is not None:
                pairs.append((key, _as_text(options[int(rng.integers(len(options)))])))
        return pairs, rng

    def tasks(self, episodes: int | None = None, *, resolve: bool = True) -> list[EpisodeTask]:
        """All tasks of the campaign (``episodes`` overrides the spec's count). With ``resolve``
        every draw is loaded through ``load_scenario`` (a bad key or value fails here, before
        anything runs) and its resolved configuration enters the task key."""
        n = self.episodes if episodes is None else episodes
        out = []
        for i in range(n):
            try:
                pairs, ctx = self.draw_with_context(i)
                overrides = tuple(pairs)
                digest = resolved_fingerprint(self.scenario, overrides) if resolve else ""
            except (ValueError, KeyError, OSError) as exc:
                shown = ", ".join(f"{k}={v}" for k, v in self._plain_draw(i)[0])
                raise CampaignError(f"scenario {self.scenario!r} with draw {i} ({shown}): {exc}") from None
            params: tuple[tuple[str, Any], ...] = (("draw", i),)
            if ctx is not None:  # the draw's true envelope, whatever the mutant makes the layer assume
                params += (("param_v_max_safe_envelope_mps", ctx.v_max_safe_mps), ("mutation", self.mutation))
            for arch in self.architectures:
                out.append(EpisodeTask(self.name, self.scenario, arch, self.seed + i, overrides, digest,
                                       params=params))
        return out


def _as_text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def load_campaign_spec(path: Path | str, **overrides: Any) -> CampaignSpec:
    """Read and validate a campaign spec YAML; ``overrides`` (non-None) replace top-level fields
    (the CLI's --jobs, --executor, --address). Raises CampaignError naming the field."""
    import yaml

    from synsimplex.sim.scenarios import strict_yaml_load

    path = Path(path)
    try:
        data = strict_yaml_load(path.read_text())
    except FileNotFoundError:
        raise CampaignError(f"campaign spec {str(path)!r} not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CampaignError(f"campaign spec {str(path)!r} cannot be read: {exc}") from None
    except yaml.YAMLError as exc:
        raise CampaignError(f"campaign spec {str(path)!r} is not valid YAML: {exc}") from None
    except ValueError as exc:
        raise CampaignError(f"campaign spec {str(path)!r}: {exc}") from None
    if not isinstance(data, dict):
        raise CampaignError(f"campaign spec {str(path)!r} must be a mapping, got {type(data).__name__}")
    data.update({k: v for k, v in overrides.items() if v is not None})
    return spec_from_dict(data, source=str(path))


def spec_from_dict(data: dict, source: str = "campaign spec") -> CampaignSpec:
    """Validate a spec mapping (CampaignError naming the first bad field and value)."""
    try:
        return CampaignSpec.model_validate(data)
    except ValidationError as exc:
        problems = []
        for err in exc.errors():
            loc = ".".join(str(p) for p in err["loc"]) or "(top level)"
            msg = err["msg"].removeprefix("Value error, ")
            if err["type"] == "extra_forbidden":
                msg = "unknown field"
            got = err.get("input")
            problems.append(f"{loc}: {msg}" + (f" (got {got!r})" if err["type"] != "value_error" and not isinstance(got, dict) else ""))
        raise CampaignError(f"{source}: " + "; ".join(problems)) from None


# ----------------------------------------------------------------------------------------------
# Progress display.


class progress_bar:
    """Context manager giving a :data:`ProgressFn` that drives a rich progress bar (episodes done,
    rate, elapsed and remaining time, collisions so far). Quiet when stderr is not a terminal
    unless ``always=True``, so logs of CI and batch jobs stay small."""

    def __init__(self, total: int, label: str = "episodes", *, always: bool = False):
        self.total = total
        self.label = label
        self.always = always
        self.collisions = 0
        self._progress = None
        self._task = None

    def __enter__(self) -> ProgressFn:
        import sys

        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

        console = Console(stderr=True)
        if self.always or sys.stderr.isatty():
            self._progress = Progress(
                TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                TextColumn("{task.fields[rate]}"), TimeElapsedColumn(), TextColumn("eta"), TimeRemainingColumn(),
                TextColumn("[red]{task.fields[coll]}"), console=console, transient=False,
            )
            self._progress.start()
            self._task = self._progress.add_task(self.label, total=self.total, rate="", coll="")
        self._t0 = time.perf_counter()
        return self.update

    def update(self, done: int, total: int, record: dict) -> None:
        if record.get("collided"):
            self.collisions += 1
        if self._progress is None:
            return
        now = time.perf_counter()
        rate = ""
        if done > 0:
            rate = f"{done / max(now - self._t0, 1e-9):.1f} ep/s"
        self._progress.update(self._task, completed=done, total=total, rate=rate,
                              coll=f"{self.collisions} collided" if self.collisions else "")

    def __exit__(self, *exc) -> None:
        if self._progress is not None:
            self._progress.stop()
