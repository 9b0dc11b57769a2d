"""Memos of pure analysis functions that a campaign's driver hands to its workers (issue 19,
docs/benchmarks.md "Campaign set-up").

A campaign builds its task list in the driver, and building it computes every draw's v_max_safe:
the detectability analysis of each distinct sensor, detector, obstacle and road (seconds each on
a graded road). A spawned worker starts with empty caches, so without help every worker would
compute the same analyses again before its first episode. :func:`shared_memo` is
:func:`functools.lru_cache` for such functions plus two operations: :func:`export_memos` (the
entries this process holds, picklable) and :func:`preload_memos` (adopt another process's
entries). The executors export when they start their workers and preload in each worker.

Only pure functions of frozen, hashable inputs may be memoised this way: an entry is a value the
worker would have computed itself with the same code (the workers run the driver's code). There is
no disk persistence, so nothing outlives the process tree that computed it.
"""

from __future__ import annotations

import functools
import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable, Mapping
from typing import Any, NamedTuple

#: every shared memo of the package, by name (``module.function``)
_MEMOS: dict[str, "SharedMemo"] = {}


class MemoInfo(NamedTuple):
    """Counters of one memo, as :func:`functools.lru_cache`'s ``cache_info``."""

    hits: int
    misses: int
    maxsize: int
    currsize: int
    preloaded: int


class SharedMemo:
    """A least-recently-used memo of ``fn`` (positional, hashable arguments) whose entries can be
    exported to and preloaded from another process."""

    def __init__(self, fn: Callable[..., Any], name: str, maxsize: int,
                 adopt: Callable[[Any], Any] | None = None) -> None:
        if maxsize < 1:
            raise ValueError(f"maxsize must be >= 1, got {maxsize!r}")
        self.fn, self.name, self.maxsize = fn, name, int(maxsize)
        self._adopt = adopt
        self._entries: OrderedDict[Hashable, Any] = OrderedDict()
        self._lock = threading.Lock()
        self.hits = self.misses = self.preloaded = 0
        functools.update_wrapper(self, fn)

    def __call__(self, *args: Hashable) -> Any:
        with self._lock:
            if args in self._entries:
                self._entries.move_to_end(args)
                self.hits += 1
                return self._entries[args]
        value = self.fn(*args)  # outside the lock: a value is a pure function of its key
        with self._lock:
            self.misses += 1
            self._store(args, value)
        return value

    def _store(self, key: Hashable, value: Any) -> None:
        self._entries[key] = value
        self._entries.move_to_end(key)
        while len(self._entries) > self.maxsize:
            self._entries.popitem(last=False)

    def cache_clear(self) -> None:
        with self._lock:
            self._entries.clear()
            self.hits = self.misses = self.preloaded = 0

    def cache_info(self) -> MemoInfo:
        return MemoInfo(self.hits, self.misses, self.maxsize, len(self._entries), self.preloaded)

    def entries(self) -> list[tuple[Hashable, Any]]:
        """(key, value) pairs, least recently used first."""
        with self._lock:
            return list(self._entries.items())

    def preload(self, entries: list[tuple[Hashable, Any]]) -> int:
        """Adopt ``entries`` (an :meth:`entries` list of another process); keys already held keep
        their value. Returns the number adopted."""
        n = 0
        with self._lock:
            for key, value in entries:
                if key not in self._entries:
                    self._store(key, value if self._adopt is None else self._adopt(value))
                    n += 1
            self.preloaded += n
        return n


def shared_memo(maxsize: int = 128, adopt: Callable[[Any], Any] | None = None
                ) -> Callable[[Callable[..., Any]], SharedMemo]:
    """Decorator: memoise a pure function as a :class:`SharedMemo` registered under
    ``module.qualname`` (see the module docstring). ``adopt`` is applied to each preloaded value
    (e.g. to mark an unpickled array read-only again)."""

    def wrap(fn: Callable[..., Any]) -> SharedMemo:
        name = f"{fn.__module__}.{fn.__qualname__}"
        memo = SharedMemo(fn, name, maxsize, adopt)
        _MEMOS[name] = memo
        return memo

    return wrap


def export_memos() -> dict[str, list[tuple[Hashable, Any]]]:
    """Every shared memo's entries, by memo name (picklable when the keys and values are)."""
    return {name: memo.entries() for name, memo in _MEMOS.items() if memo.cache_info().currsize}


def preload_memos(snapshot: Mapping[str, list[tuple[Hashable, Any]]] | None) -> int:
    """Adopt an :func:`export_memos` snapshot; names this process has not registered (a module
    not imported yet) are imported first, unknown ones ignored. Returns the entries adopted."""
    import importlib

    n = 0
    for name, entries in (snapshot or {}).items():
        if name not in _MEMOS:
            try:
                importlib.import_module(name.rpartition(".")[0])
            except ImportError:
                continue
        memo = _MEMOS.get(name)
        if memo is not None:
            n += memo.preload(entries)
    return n
