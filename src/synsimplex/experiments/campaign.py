"""Many closed-loop episodes: a local process pool (default) or Ray, with crash-safe results
(docs/design.md "Closed loop and experiments", "Errors and safety of the tool itself").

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

The engine is split by concern; every name stays importable from here:
``campaign_store`` (record file, atomic writes, folder lock), ``campaign_tasks`` (task identity,
one episode in a worker), ``campaign_exec`` (process pool, Ray), ``campaign_spec`` (the YAML spec).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

from synsimplex.experiments.campaign_exec import (  # noqa: F401 (re-exported)
    EXECUTORS,
    EpisodeFn,
    _call,
    _check_reachable,
    _connect_ray,
    _pool_call,
    _ray_call,
    _run_pool,
    _run_ray,
    _worker_init,
    check_executor,
    default_jobs,
    die_with_parent,
)
from synsimplex.experiments.campaign_spec import (  # noqa: F401 (re-exported)
    CHOICE_FIELDS,
    MAX_EPISODES,
    RANGE_FIELDS,
    CampaignSpec,
    Choices,
    Ranges,
    load_campaign_spec,
    spec_from_dict,
)
from synsimplex.experiments.campaign_store import (  # noqa: F401 (re-exported)
    CampaignError,
    CampaignFolder,
    RecordStore,
    _json_default,
    atomic_write_text,
    finite_or_none,
    publish,
)
from synsimplex.experiments.campaign_tasks import (  # noqa: F401 (re-exported)
    EpisodeTask,
    fingerprint,
    finish_record,
    resolved_fingerprint,
    run_task,
    trace_payload,
    warm_up,
)


ProgressFn = Callable[[int, int, dict], None]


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
    done = _resumed_records(store, tasks, resume)
    todo = [t for t in tasks if t.key not in done]
    ray_mod = _connect_ray(address, jobs) if executor == "ray" and todo else None  # before any write

    finished = _Finisher(done, store, progress, len(tasks))
    finished.report_reused(tasks)

    if store is not None:
        store.open_for_append()
    if trace_path is not None:
        trace_path.mkdir(parents=True, exist_ok=True)

    try:
        _dispatch(todo, fn, trace_path, finished, executor=executor, ray_mod=ray_mod, jobs=jobs, warm=warm)
    finally:
        if store is not None:
            store.close()
    return [done[t.key] for t in tasks]


def _resumed_records(store: RecordStore | None, tasks: Sequence[EpisodeTask], resume: bool) -> dict[str, dict]:
    """The finished records of ``tasks`` already in the results file, by task key (none without a
    file); CampaignError when the file holds episodes and ``resume`` is off."""
    if store is None:
        return {}
    existing = store.read()
    if existing and not resume:
        raise CampaignError(f"results file {store.path} already holds {len(existing)} episodes; "
                            "resume or choose another --out")
    wanted = {t.key for t in tasks}
    return {r["key"]: r for r in existing if r["key"] in wanted}


class _Finisher:
    """Takes each finished episode's record: completes it, stores it (appended to the results
    file) and reports progress; ``done`` (task key → record) is updated in place."""

    def __init__(self, done: dict[str, dict], store: RecordStore | None, progress: ProgressFn | None,
                 total: int) -> None:
        self.done, self.store, self.progress, self.total = done, store, progress, total
        self.n_done = 0

    def report_reused(self, tasks: Sequence[EpisodeTask]) -> None:
        """Progress once per record reused from the results file, in task order; a progress that
        has ``resume`` (:class:`progress_bar`) hears of them all at once instead (so that they
        do not count as this run's work: issue 21)."""
        if self.progress is None:
            return
        resume = getattr(self.progress, "resume", None)
        if callable(resume):
            reused = [self.done[t.key] for t in tasks if t.key in self.done]
            self.n_done = len(reused)
            resume(reused)
            return
        for task in tasks:
            if task.key in self.done:
                self.n_done += 1
                self.progress(self.n_done, self.total, self.done[task.key])

    def __call__(self, task: EpisodeTask, record: dict) -> None:
        if record.get("key") != task.key:
            record = finish_record(task, dict(record), float(record.get("wall_s", 0.0)))
        record = finite_or_none(record)  # as a resumed run would read it back
        if self.store is not None:
            self.store.append(record)
        self.done[task.key] = record
        self.n_done += 1
        if self.progress is not None:
            self.progress(self.n_done, self.total, record)


def _dispatch(todo: Sequence[EpisodeTask], fn: EpisodeFn, trace_path: Path | None, finished: _Finisher, *,
              executor: str, ray_mod: object, jobs: int, warm: bool) -> None:
    """Run the ``todo`` episodes on the chosen executor, handing each record to ``finished``."""
    if not todo:
        return
    from synsimplex.jit import share_compile_notice_with_workers

    share_compile_notice_with_workers()  # a cold cache: one compile notice, not one per worker
    if executor == "ray":
        _run_ray(ray_mod, todo, fn, trace_path, finished, warm)
    elif jobs == 1:
        if warm:
            warm_up()
        for task in todo:
            finished(task, _call(fn, task, trace_path))
    else:
        _run_pool(todo, fn, trace_path, finished, jobs, warm)


# ----------------------------------------------------------------------------------------------
# Progress display.


class progress_bar:
    """Context manager giving a :data:`ProgressFn` that reports episodes done, rate, elapsed and
    remaining time and the collisions so far through :class:`synsimplex.progress.Progress`: a rich
    bar on a terminal, else a plain line on stderr at start, every ``interval_s`` and at the end
    (``always=True`` forces the rich bar)."""

    def __init__(self, total: int, label: str = "episodes", *, always: bool = False, interval_s: float = 10.0):
        from synsimplex.progress import Progress

        self.collisions = 0
        self.ml_collisions = 0
        self.resumed = 0  # episodes a previous run had finished (resume())
        self._progress = Progress(total, label, "episodes", interval_s=interval_s, terminal=True if always else None)

    def __enter__(self) -> progress_bar:
        self._progress.defer_start().__enter__()  # the start line waits for resume(): how many are left
        return self

    def __call__(self, done: int, total: int, record: dict) -> None:
        self.update(done, total, record)

    def resume(self, records: Sequence[dict]) -> None:
        """The episodes a previous run finished (run_many calls this once, before new work)."""
        self.resumed = len(records)
        for record in records:
            self._count(record)
        self._progress.note = self._note()
        self._progress.resume(len(records))

    def update(self, done: int, total: int, record: dict) -> None:
        self._count(record)
        self._progress.update(done, total, note=self._note())

    def _count(self, record: dict) -> None:
        if record.get("collided"):
            self.collisions += 1
            if record.get("architecture") == "ml":
                self.ml_collisions += 1

    def _note(self) -> str:
        if not self.collisions:
            return ""
        # ML alone is expected to collide (the injected fault); say which is which
        return f"{self.collisions - self.ml_collisions} collided under a safety layer, {self.ml_collisions} under ML"

    def __exit__(self, *exc) -> None:
        self._progress.__exit__(*exc)
