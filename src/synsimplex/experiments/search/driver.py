"""The search loop: ask a batch of points, run their episodes in parallel, tell their robustness
(docs/experiments.md "Falsification by search"; issue 20).

A searched draw is a campaign draw whose values come from a point of the unit cube
(:class:`~synsimplex.experiments.search.space.UnitRng`) instead of ``default_rng([seed, i])``:
evaluation ``i`` is draw ``i`` with episode seed ``seed + i``, a campaign task with its key and
``synsimplex run`` reproduce command, appended to the same fsync'ed ``records.jsonl`` as a
campaign's. A restart replays the method (a function of its seed and of the values told): each
batch's tasks whose keys are in the file are not run again, so a search resumes where it stopped.
The process pool lives for the whole search (one spawn and warm-up per worker, not per batch).
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import multiprocessing as mp
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from synsimplex.experiments.search.methods import METHODS, default_batch, make_method
from synsimplex.experiments.search.robustness import (
    counts_as_counterexample,
    point_objective,
    run_search_task,
)
from synsimplex.experiments.search.space import Dimension, SearchError, UnitRng, search_space


@dataclass(frozen=True)
class SearchSettings:
    """How to search: ``method`` (:data:`METHODS`), ``budget`` (episodes, all architectures
    counted), ``batch`` (points per generation; None = :func:`default_batch`), and
    ``stop_at_counterexample`` (end after the batch that found the first counterexample)."""

    method: str
    budget: int
    batch: int | None = None
    stop_at_counterexample: bool = False

    def check(self) -> None:
        if self.method not in METHODS:
            raise SearchError(f"--search: unknown method {self.method!r} (choose from {', '.join(METHODS)})")
        if isinstance(self.budget, bool) or not isinstance(self.budget, int) or self.budget < 1:
            raise SearchError(f"search budget (--episodes) must be an integer >= 1, got {self.budget!r}")
        if self.batch is not None and (isinstance(self.batch, bool) or not isinstance(self.batch, int) or self.batch < 2):
            raise SearchError(f"--search-batch must be an integer >= 2, got {self.batch!r}")


@dataclass
class Evaluation:
    """One searched draw: its index, generation, point (None: the campaign's draw), value (m)."""

    index: int
    generation: int
    point: list[float] | None
    keys: list[str]
    value: float = float("nan")


@dataclass
class SearchResult:
    """What a search ran: the dimensions, every evaluation in order and every record."""

    dims: list[Dimension]
    batch: int
    evaluations: list[Evaluation] = field(default_factory=list)
    records: list[dict] = field(default_factory=list)
    #: records taken from the results file (a previous run's), not run by this one
    resumed: int = 0


def search_digest(spec: Any, settings: SearchSettings) -> str:
    """The folder's digest (campaign_store CampaignFolder): the spec's, the method and the batch;
    the budget is left out, so a larger ``--episodes`` resumes the same folder."""
    batch = settings.batch if settings.batch is not None else "default"
    return hashlib.sha256(f"{spec.digest()}/search/{settings.method}/{batch}".encode()).hexdigest()


def envelope_exempt(spec: Any) -> bool:
    """A mutant that leaves the envelope by design (a scaled speed ratio or a fixed height margin):
    its draws count whatever their envelope label."""
    from synsimplex.experiments.boundary import MUTANTS

    m = MUTANTS.get(spec.mutation) if spec.mutation else None
    return m is not None and (m.speed_ratio_scale != 1.0 or m.height_margin_m is not None)


def run_search(spec: Any, settings: SearchSettings, out: Path | str, *, jobs: int = 1, executor: str = "process",
               address: str | None = None, resume: bool = True, progress: Callable | None = None,
               episode_fn: Callable | None = None, warm: bool = True) -> SearchResult:
    """Search ``spec`` for the draws of least robustness; records in ``out``/records.jsonl.

    Raises SearchError / CampaignError on bad settings, an existing file without ``resume``, or a
    failed episode (the finished records stay; a restart resumes)."""
    from synsimplex.experiments.campaign import RecordStore, _Finisher
    from synsimplex.experiments.campaign_exec import check_executor

    settings.check()
    check_executor(executor, jobs, address)
    dims = search_space(spec)
    batch = settings.batch or default_batch(len(dims))
    method = make_method(settings.method, dims, batch, spec.seed)
    store = RecordStore(Path(out) / "records.jsonl")
    existing = {r["key"]: r for r in store.read()}
    if existing and not resume:
        raise SearchError(f"results file {store.path} already holds {len(existing)} episodes; resume or choose another --out")
    result = SearchResult(dims, batch)
    finished = _Finisher({}, store, progress, settings.budget)
    exempt = envelope_exempt(spec)
    store.open_for_append()
    try:
        with _Executor(executor, jobs, address, warm) as ex:
            _loop(spec, settings, method, result, existing, finished, ex, episode_fn or run_search_task, exempt)
    finally:
        store.close()
    return result


def _loop(spec, settings, method, result, existing, finished, ex, fn, exempt) -> None:
    n_arch = len(spec.architectures)
    generation = 0
    while len(result.records) + n_arch <= settings.budget:
        points = method.ask()
        room = (settings.budget - len(result.records)) // n_arch
        batch = _batch_tasks(spec, settings.method, points[:room], len(result.evaluations), generation)
        tasks = [t for _, ts in batch for t in ts]
        for task in (t for t in tasks if t.key in existing):  # a previous run's: reported as done, not run
            finished.done[task.key] = existing[task.key]
            finished.n_done += 1
            result.resumed += 1
            if finished.progress is not None:
                finished.progress(finished.n_done, finished.total, existing[task.key])
        ex.run([t for t in tasks if t.key not in existing], fn, finished)
        values = []
        for ev, ts in batch:
            recs = [finished.done[t.key] for t in ts]
            ev.value = point_objective(recs, exempt)
            values.append(ev.value)
            result.evaluations.append(ev)
            result.records.extend(recs)
        if len(batch) < len(points):
            break  # the budget ends inside this generation: its points are not told
        method.tell(points, values)
        generation += 1
        if settings.stop_at_counterexample and any(counts_as_counterexample(r, exempt) for r in result.records):
            break


def _batch_tasks(spec, method_name: str, points: Sequence, first: int, generation: int) -> list:
    """(Evaluation, tasks) of each point: draw ``first + j`` placed by point j."""
    out = []
    for j, point in enumerate(points):
        i = first + j
        params = (("search_method", method_name), ("search_generation", generation),
                  ("search_point", None if point is None else [round(x, 12) for x in point]))
        tasks = spec.draw_tasks(i, rng=None if point is None else UnitRng(point), params=params)
        out.append((Evaluation(i, generation, None if point is None else list(point), [t.key for t in tasks]), tasks))
    return out


class _Executor:
    """The campaign's executors kept open for a whole search: a spawn process pool (workers warmed
    once, dying with the driver), Ray, or this process (``jobs`` 1)."""

    def __init__(self, executor: str, jobs: int, address: str | None, warm: bool) -> None:
        self.executor, self.jobs, self.address, self.warm = executor, jobs, address, warm
        self._pool: cf.ProcessPoolExecutor | None = None
        self._ray: Any = None
        self._memos_sent: set[tuple[str, Any]] = set()  # (memo, key) the pool's workers were given

    def __enter__(self) -> "_Executor":
        from synsimplex.experiments.campaign_exec import _connect_ray, _worker_init
        from synsimplex.experiments.campaign_tasks import warm_up

        if self.executor == "ray":
            self._ray = _connect_ray(self.address, self.jobs)
        elif self.jobs > 1:
            self._pool = cf.ProcessPoolExecutor(max_workers=self.jobs, mp_context=mp.get_context("spawn"),
                                                initializer=_worker_init,
                                                initargs=(self.warm, os.getpid(), self._new_memos()))
        elif self.warm:
            warm_up()
        return self

    def run(self, todo: Sequence, fn: Callable, finished: Callable) -> None:
        """Run ``todo`` and hand each record to ``finished`` (CampaignError on a failed episode)."""
        from synsimplex.experiments.campaign_exec import _call, _pool_call, _run_ray
        from synsimplex.experiments.campaign_store import CampaignError

        if not todo:
            return
        if self._ray is not None:
            _run_ray(self._ray, list(todo), fn, None, finished, self.warm)
        elif self._pool is not None:
            memos = self._new_memos() or None  # this generation's new analyses, to every worker
            futures = {self._pool.submit(_pool_call, fn, task, None, memos): task for task in todo}
            for fut in cf.as_completed(futures):
                try:
                    record = fut.result()
                except Exception as exc:
                    task = futures[fut]
                    raise CampaignError(f"episode {task.key} failed: {type(exc).__name__}: {exc}\n"
                                        f"  reproduce: {task.command()}") from exc
                finished(futures[fut], record)
        else:
            for task in todo:
                finished(task, _call(fn, task, None))

    def _new_memos(self) -> dict:
        """The driver's memo entries (synsimplex.memo) not yet given to the pool's workers."""
        from synsimplex.memo import export_memos

        new: dict = {}
        for name, entries in export_memos().items():
            fresh = [(k, v) for k, v in entries if (name, k) not in self._memos_sent]
            if fresh:
                new[name] = fresh
                self._memos_sent.update((name, k) for k, _ in fresh)
        return new

    def __exit__(self, *exc: Any) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=exc[0] is None, cancel_futures=True)
