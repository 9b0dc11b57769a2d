"""synsimplex.memo: the analysis memos a campaign's driver hands to its workers (issue 19)."""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import pickle

import numpy as np
import pytest

from synsimplex.memo import SharedMemo, export_memos, preload_memos, shared_memo


def _counting(calls: list):
    def square(x):
        calls.append(x)
        return x * x

    return square


def test_a_memo_computes_once_per_key_and_evicts_the_least_recently_used():
    calls: list = []
    memo = SharedMemo(_counting(calls), "test.square", maxsize=2)
    assert [memo(2), memo(3), memo(2)] == [4, 9, 4]
    assert calls == [2, 3]
    memo(4)  # evicts 3 (2 was used more recently)
    memo(2)
    memo(3)
    assert calls == [2, 3, 4, 3]
    info = memo.cache_info()
    assert (info.hits, info.misses, info.currsize) == (2, 4, 2)
    memo.cache_clear()
    assert memo.cache_info().currsize == 0


def test_preloaded_entries_are_used_instead_of_computing_and_held_keys_keep_their_value():
    calls: list = []
    memo = SharedMemo(_counting(calls), "test.preload", maxsize=8)
    memo(1)
    assert memo.preload([((1,), "other"), ((5,), 25)]) == 1  # (1,) already held: kept
    assert memo(1) == 1 and memo(5) == 25
    assert calls == [1]
    assert memo.cache_info().preloaded == 1


def test_adopt_is_applied_to_preloaded_values():
    memo = SharedMemo(lambda x: np.arange(x), "test.adopt", maxsize=4,
                      adopt=lambda u: (u.setflags(write=False), u)[1])
    value = pickle.loads(pickle.dumps(np.arange(3)))
    assert value.flags.writeable
    memo.preload([((3,), value)])
    assert not memo(3).flags.writeable


def test_maxsize_must_be_positive():
    with pytest.raises(ValueError, match="maxsize"):
        SharedMemo(abs, "test.bad", maxsize=0)


@shared_memo(maxsize=4)
def _registered(x: int) -> int:
    return x + 1


def test_export_and_preload_round_trip_through_pickle_by_name():
    _registered.cache_clear()
    _registered(1)
    snapshot = pickle.loads(pickle.dumps(export_memos()))
    name = f"{__name__}._registered"
    assert snapshot[name] == [((1,), 2)]
    _registered.cache_clear()
    assert preload_memos(snapshot) == 1
    assert _registered.cache_info().currsize == 1
    assert preload_memos({"no.such.module.fn": [((1,), 2)]}) == 0  # unknown names are ignored
    assert preload_memos(None) == 0


def _worker_scan_info(spec_name: str) -> tuple:
    """In a spawned worker: d_det of the campaign's analysis and the scan-block memo's counters."""
    from synsimplex.lidar.detectability import line
    from synsimplex.lidar.road_model import RoadModel
    from synsimplex.lidar.sensors import get_sensor

    d = line.detection_range(get_sensor(spec_name), 1.0, road=RoadModel.flat())
    return d, line._scan_block.cache_info()


def test_campaign_workers_adopt_the_drivers_analyses_instead_of_recomputing_them():
    """The process pool's initializer preloads the driver's memos: the worker's d_det is the
    driver's, bit for bit, and it computes no scan block of its own. Without the preload (the
    mutant: initargs without memos) the same worker computes every block itself."""
    from synsimplex.experiments.campaign_exec import _worker_init
    from synsimplex.lidar.detectability import line

    expected = _worker_scan_info("hdl32")[0]  # the driver's analysis (flat road: fast)
    for memos, own_blocks in ((export_memos(), False), (None, True)):
        ctx = mp.get_context("spawn")
        with cf.ProcessPoolExecutor(1, mp_context=ctx, initializer=_worker_init,
                                    initargs=(False, None, memos)) as pool:
            d, info = pool.submit(_worker_scan_info, "hdl32").result()
        assert d == expected
        assert (info.misses > 0) == own_blocks, info
        assert (info.preloaded > 0) != own_blocks, info
    assert line._scan_block.cache_info().currsize > 0


def test_a_search_sends_each_generation_only_the_analyses_its_workers_were_not_given():
    """experiments/search/driver._Executor: the pool's initializer gets the driver's memos, each later
    batch the entries computed since (a searched dimension may move the analysis, e.g. the sensor)."""
    from synsimplex.experiments.search.driver import _Executor

    _registered.cache_clear()
    _registered(10)
    ex = _Executor("process", 2, None, False)
    name = f"{__name__}._registered"
    assert ex._new_memos()[name] == [((10,), 11)]
    assert name not in ex._new_memos()  # nothing new since
    _registered(20)
    assert ex._new_memos()[name] == [((20,), 21)]


def test_a_ray_worker_fetches_and_adopts_a_batch_of_analyses_once(monkeypatch):
    """experiments/campaign_exec._ray_call: the driver's snapshot travels as (token, [object ref]);
    a worker fetches it from the object store on the first call of a batch only (before: every call
    unpickled and preloaded it). A new batch (token) is fetched again."""
    import sys
    import types

    from synsimplex.experiments import campaign_exec

    fetched = []
    fake_ray = types.SimpleNamespace(get=lambda ref: fetched.append(ref) or export_memos())
    monkeypatch.setitem(sys.modules, "ray", fake_ray)
    monkeypatch.setattr(campaign_exec, "_RAY_ADOPTED", set())
    monkeypatch.setattr(campaign_exec, "_RAY_WARM", {"done": True})
    monkeypatch.setattr(campaign_exec, "_pool_call", lambda fn, task, trace_dir: {"ok": task})
    for task in range(3):
        assert campaign_exec._ray_call(None, task, None, False, ("batch-1", ["ref-1"])) == {"ok": task}
    assert fetched == ["ref-1"]
    campaign_exec._ray_call(None, 3, None, False, ("batch-2", ["ref-2"]))
    assert fetched == ["ref-1", "ref-2"]
