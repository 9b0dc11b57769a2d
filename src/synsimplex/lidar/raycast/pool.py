"""Arrays of derived organized frames, reused once a frame is gone (issue 19, third pass).

A frame derived from a read-only base frame outside a few columns (a
:class:`~synsimplex.lidar.range_image.FrameDelta`: the pitched sensor's reported frame,
sim/lidar_pitch.py; the patterned noise, lidar/noise_patterns.py) needs full arrays equal to the
base's with those columns rewritten. Copying the base every frame (2 MB for an hdl64 range + xyz)
cost more than rewriting the columns. :func:`take` hands out the arrays of an earlier frame of the
same base once nothing refers to them any more (CPython reference counts: the pool's own reference
is the only one left; the frame, its views and its detection gone) with the columns that frame
changed put back from the base — the same arrays, cell for cell, as a fresh copy; else fresh
copies. :func:`keep` hands a new frame's arrays to the pool. The ray-caster's own noise-free frames
use the same reference-count rule (lidar/raycast/__init__.py ``_frame_buffers``).
"""

from __future__ import annotations

import sys
import threading
from typing import Sequence

import numpy as np

from synsimplex.jit import kernel

#: reference counts are exact only on CPython with the GIL; elsewhere arrays are never reused
CAN_REUSE = sys.implementation.name == "cpython" and getattr(sys, "_is_gil_enabled", lambda: True)()
#: frames kept per key (a frame delivered one tick late is still held when the next one is made)
PER_KEY = 3
#: keys kept per thread (a few sensors and stages)
MAX_KEYS = 8

_POOL = threading.local()


def _entries() -> dict:
    pool = getattr(_POOL, "entries", None)
    if pool is None:
        pool = _POOL.entries = {}
    return pool


def _unshared(arrays: tuple[np.ndarray, ...]) -> bool:
    # getrefcount(arrays[i]): the entry tuple's reference + the call's argument = 2 when unshared
    return all(sys.getrefcount(arrays[i]) == 2 for i in range(len(arrays)))


def _cells(a: np.ndarray) -> np.ndarray:
    """(R, C, k) view of a C-contiguous (R, C) or (R, C, k) frame array (one kernel for both)."""
    return a.reshape(a.shape[0], a.shape[1], -1)


@kernel
def _restore_kernel(base, out, columns):
    """out[:, columns] = base[:, columns] for (R, C, k) arrays."""
    for r in range(out.shape[0]):
        for j in range(columns.shape[0]):
            c = columns[j]
            for k in range(out.shape[2]):
                out[r, c, k] = base[r, c, k]


def take(key: object, base: Sequence[np.ndarray]) -> list[np.ndarray]:
    """Writable arrays equal to the ``base`` arrays (read-only; axis 1 = the frame's columns): an
    earlier frame's from the same base objects under ``key``, its changed columns restored, or
    fresh copies."""
    entries = _entries().get(key)
    if entries and CAN_REUSE:
        for i, (bases, arrays, columns) in enumerate(entries):
            if len(bases) == len(base) and all(b is c for b, c in zip(bases, base)) and _unshared(arrays):
                del entries[i]
                for a, b in zip(arrays, base):
                    a.setflags(write=True)
                    if len(columns) and a.flags.c_contiguous:
                        _restore_kernel(_cells(b), _cells(a), columns)
                    elif len(columns):
                        a[:, columns] = b[:, columns]
                return list(arrays)
    return [np.array(b, copy=True) for b in base]


def keep(key: object, base: Sequence[np.ndarray], arrays: Sequence[np.ndarray], columns: np.ndarray) -> None:
    """Hand a new frame's arrays (made from ``base`` by :func:`take`, changed only in ``columns``)
    to the pool; they are reused once nothing else refers to them."""
    pool = _entries()
    entries = pool.get(key)
    if entries is None:
        if len(pool) >= MAX_KEYS:
            pool.clear()
        entries = pool[key] = []
    entries.append((tuple(base), tuple(arrays), np.array(columns, dtype=np.int64)))
    if len(entries) > PER_KEY:
        del entries[0]


def clear() -> None:
    """Forget every kept frame (tests: the next frames are fresh copies)."""
    _entries().clear()


__all__ = ["CAN_REUSE", "clear", "keep", "take"]
