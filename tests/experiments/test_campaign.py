"""The campaign engine: resume after SIGKILL (real subprocess), torn lines, keys, errors."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from synsimplex.experiments.campaign import CampaignError, EpisodeTask, RecordStore, run_many
from tests.experiments.fake_runner import fake_episode, make_tasks

REPO = Path(__file__).resolve().parents[2]


def lines(path: Path) -> list[dict]:
    return [json.loads(x) for x in path.read_text().splitlines()]


def test_inline_run_returns_records_in_task_order_and_writes_one_line_each(tmp_path):
    tasks = make_tasks(7)
    out = tmp_path / "records.jsonl"
    seen = []
    recs = run_many(tasks, out=out, jobs=1, episode_fn=fake_episode, warm=False,
                    progress=lambda d, n, r: seen.append((d, n)))
    assert [r["key"] for r in recs] == [t.key for t in tasks]
    assert seen[-1] == (7, 7) and len(seen) == 7
    assert sorted(r["key"] for r in lines(out)) == sorted(t.key for t in tasks)
    r0 = recs[0]
    assert r0["experiment"] == "exp2" and r0["scenario_experiment"] == "scenario-own-name"
    assert r0["command"] == "synsimplex run --scenario exp2_near_lane --arch ml --seed 0"


def test_process_pool_and_resume_skips_finished(tmp_path):
    tasks = make_tasks(10)
    out = tmp_path / "r.jsonl"
    first = run_many(tasks[:6], out=out, jobs=2, episode_fn=fake_episode, warm=False)
    assert len(lines(out)) == 6
    calls = []
    recs = run_many(tasks, out=out, jobs=2, episode_fn=fake_episode, warm=False,
                    progress=lambda d, n, r: calls.append(d))
    assert len(lines(out)) == 10 and len({r["key"] for r in lines(out)}) == 10
    assert recs[:6] == first  # reused verbatim
    assert calls == list(range(1, 11))


def test_resume_false_refuses_existing_results(tmp_path):
    out = tmp_path / "r.jsonl"
    run_many(make_tasks(2), out=out, jobs=1, episode_fn=fake_episode, warm=False)
    before = out.read_bytes()
    with pytest.raises(CampaignError, match="already holds 2"):
        run_many(make_tasks(3), out=out, jobs=1, episode_fn=fake_episode, warm=False, resume=False)
    assert out.read_bytes() == before


def test_torn_last_line_is_dropped_and_rerun(tmp_path):
    tasks = make_tasks(4)
    out = tmp_path / "r.jsonl"
    run_many(tasks[:3], out=out, jobs=1, episode_fn=fake_episode, warm=False)
    good = out.read_bytes()
    last = good.splitlines(keepends=True)[-1]
    out.write_bytes(good[: -len(last)] + last[: len(last) // 2])  # cut the 3rd record mid-line
    store = RecordStore(out)
    assert len(store.read()) == 2 and store.dropped_torn_bytes == len(last) // 2
    recs = run_many(tasks, out=out, jobs=1, episode_fn=fake_episode, warm=False)
    assert len(recs) == 4
    assert sorted(r["key"] for r in lines(out)) == sorted(t.key for t in tasks)


def test_corrupt_middle_line_is_an_error(tmp_path):
    out = tmp_path / "r.jsonl"
    run_many(make_tasks(3), out=out, jobs=1, episode_fn=fake_episode, warm=False)
    rows = out.read_text().splitlines(keepends=True)
    out.write_text(rows[0] + "{not json\n" + rows[1] + rows[2])
    with pytest.raises(CampaignError, match="corrupt at line 2"):
        run_many(make_tasks(3), out=out, jobs=1, episode_fn=fake_episode, warm=False)


def test_sigkill_mid_campaign_then_resume(tmp_path):
    """A real subprocess campaign (2 spawn workers) killed by SIGKILL: nothing finished is lost,
    the resumed run completes the rest, no duplicates."""
    n = 60
    out = tmp_path / "records.jsonl"
    env = dict(os.environ, FAKE_EPISODE_SLEEP_S="0.05", PYTHONPATH=str(REPO))
    proc = subprocess.Popen([sys.executable, "-m", "tests.experiments.fake_runner", str(out), str(n), "2"],
                            cwd=REPO, env=env, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if out.exists() and out.read_bytes().count(b"\n") >= 8:
            break
        if proc.poll() is not None:
            pytest.fail(f"campaign ended before the kill: {proc.stderr.read().decode()}")
        time.sleep(0.01)
    os.killpg(proc.pid, signal.SIGKILL)  # the whole group: driver and workers
    proc.wait(timeout=10)
    assert proc.returncode == -signal.SIGKILL
    survived = RecordStore(out).read()
    assert 8 <= len(survived) < n, "kill came too late to test a resume"
    with open(out, "ab") as fh:  # as if the kill had cut a write in half
        fh.write(b'{"key": "exp2/ps/99/abc", "coll')
    recs = run_many(make_tasks(n), out=out, jobs=2, episode_fn=fake_episode, warm=False)
    final = lines(out)
    keys = [r["key"] for r in final]
    assert len(keys) == n and len(set(keys)) == n
    assert sorted(keys) == sorted(t.key for t in make_tasks(n))
    assert final[: len(survived)] == survived  # finished records kept as they were
    assert [r["key"] for r in recs] == [t.key for t in make_tasks(n)]


def test_failing_episode_names_task_and_reproduce_command(tmp_path):
    out = tmp_path / "r.jsonl"
    tasks = [EpisodeTask("exp1", "exp1_in_lane", "ps", 0), EpisodeTask("exp1", "exp1_in_lane", "ss", 666)]
    with pytest.raises(CampaignError, match=r"exp1/ss/666.*\n.*synsimplex run --scenario exp1_in_lane --arch ss --seed 666"):
        run_many(tasks, out=out, jobs=1, episode_fn=fake_episode, warm=False)
    assert [r["key"] for r in lines(out)] == [tasks[0].key]  # the finished one is kept


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(executor="dask"), "executor: unknown executor 'dask'"),
        (dict(jobs=0), "jobs must be an integer >= 1, got 0"),
        (dict(address="10.0.0.1:6379"), "only used with executor 'ray'"),
    ],
)
def test_bad_executor_arguments_write_nothing(tmp_path, kwargs, match):
    out = tmp_path / "sub" / "r.jsonl"
    with pytest.raises(CampaignError, match=match):
        run_many(make_tasks(2), out=out, episode_fn=fake_episode, warm=False, **kwargs)
    assert not (tmp_path / "sub").exists()


def test_bad_tasks_are_rejected_before_writing(tmp_path):
    out = tmp_path / "r.jsonl"
    with pytest.raises(CampaignError, match=r"tasks\[0\].architecture: unknown architecture 'foo'"):
        run_many([EpisodeTask("e", "s", "foo", 0)], out=out, episode_fn=fake_episode)
    dup = [EpisodeTask("e", "s", "ps", 1), EpisodeTask("e", "s", "ps", 1)]
    with pytest.raises(CampaignError, match="same episode"):
        run_many(dup, out=out, episode_fn=fake_episode)
    with pytest.raises(CampaignError, match="seed must be an integer >= 0"):
        run_many([EpisodeTask("e", "s", "ps", -3)], out=out, episode_fn=fake_episode)
    assert not out.exists()


def test_ray_missing_or_unreachable_is_a_clear_error_before_writing(tmp_path):
    out = tmp_path / "r.jsonl"
    try:
        import ray  # noqa: F401
        match = "cannot connect to Ray at '127.0.0.1:1'"
    except ImportError:
        match = r"needs Ray: pip install 'synergistic-simplex\[ray\]'"
    with pytest.raises(CampaignError, match=match):
        run_many(make_tasks(2), out=out, executor="ray", address="127.0.0.1:1", episode_fn=fake_episode)
    assert not out.exists()


def test_key_changes_with_scenario_and_overrides():
    a = EpisodeTask("exp1", "exp1_in_lane", "ps", 3)
    b = EpisodeTask("exp1", "exp1_in_lane", "ps", 3, overrides=(("ego_speed_mps", "12"),))
    c = EpisodeTask("exp1", "other.yaml", "ps", 3)
    assert len({a.key, b.key, c.key}) == 3
    assert a.key.startswith("exp1/ps/3/")
    assert b.command().endswith("--set ego_speed_mps=12")


@pytest.mark.slow
def test_ray_local_executor_runs_and_resumes(tmp_path):
    pytest.importorskip("ray")
    import ray

    out = tmp_path / "r.jsonl"
    try:
        recs = run_many(make_tasks(4), out=out, executor="ray", episode_fn=fake_episode, warm=False)
        assert [r["key"] for r in recs] == [t.key for t in make_tasks(4)]
        recs = run_many(make_tasks(6), out=out, executor="ray", episode_fn=fake_episode, warm=False)
        assert len(lines(out)) == 6 and len({r["key"] for r in lines(out)}) == 6
    finally:
        ray.shutdown()


@settings(max_examples=50, deadline=None)
@given(st.data())
def test_any_cut_keeps_exactly_the_complete_lines(data):
    """Wherever a kill cuts the file, the records read back are the complete lines before the
    cut, and appending after open_for_append() yields a valid file."""
    import tempfile

    tasks = make_tasks(6)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "r.jsonl"
        run_many(tasks, out=out, jobs=1, episode_fn=fake_episode, warm=False)
        full = out.read_bytes()
        cut = data.draw(st.integers(0, len(full)))
        out.write_bytes(full[:cut])
        expected = full[:cut].count(b"\n")
        store = RecordStore(out)
        assert [r["key"] for r in store.read()] == [t.key for t in tasks[:expected]]
        recs = run_many(tasks, out=out, jobs=1, episode_fn=fake_episode, warm=False)
        assert sorted(r["key"] for r in lines(out)) == sorted(t.key for t in tasks)
        assert len(recs) == 6


# ----------------------------------------------------------------------------------------------
# One writer per folder, one spec per folder, workers die with the driver (issue 11).


def test_a_second_writer_of_a_campaign_folder_is_refused_until_the_first_ends(tmp_path):
    from synsimplex.experiments.campaign import CampaignFolder

    with CampaignFolder(tmp_path / "c", "a" * 64):
        with pytest.raises(CampaignError, match=r"being written by another campaign \(pid %d" % os.getpid()):
            with CampaignFolder(tmp_path / "c", "a" * 64):
                pass
    with CampaignFolder(tmp_path / "c", "a" * 64):  # released on exit
        pass


def test_the_campaign_command_refuses_a_concurrent_writer_and_a_different_spec(tmp_path, monkeypatch, capsys):
    from synsimplex.cli import main
    from synsimplex.experiments.campaign import CampaignFolder, load_campaign_spec

    monkeypatch.chdir(REPO)
    spec_path = "examples/campaigns/in_envelope_ss.yaml"
    digest = load_campaign_spec(spec_path).digest()
    out = tmp_path / "c"
    with CampaignFolder(out, digest):  # another writer holds the folder
        assert main(["campaign", spec_path, "--out", str(out), "--episodes", "1"]) == 2
    assert "being written by another campaign" in capsys.readouterr().err
    assert (out / "spec.digest").read_text().strip() == digest
    other = load_campaign_spec("examples/campaigns/falsify_out_of_envelope.yaml").digest()
    with pytest.raises(CampaignError, match="holds another campaign"):
        with CampaignFolder(out, other):
            pass
    # the episode count, jobs and executor do not change episodes: the same folder resumes
    assert load_campaign_spec(spec_path, episodes=7, jobs=1).digest() == digest
    assert not (out / "records.jsonl").exists()


def _children(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            fields = stat.rsplit(")", 1)[1].split()
            if int(fields[1]) == pid:
                out.append(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")  # a zombie has ended (nobody may reap it in a container)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_workers_and_the_resource_tracker_die_with_the_driver(tmp_path, sig):
    env = {**os.environ, "FAKE_EPISODE_SLEEP_S": "60", "PYTHONPATH": f"{REPO / 'src'}{os.pathsep}{REPO}"}
    driver = subprocess.Popen([sys.executable, "-m", "tests.experiments.fake_runner", str(tmp_path / "r.jsonl"), "4", "2"],
                              cwd=REPO, env=env)
    try:
        deadline = time.monotonic() + 90
        while len(kids := [k for k in _children(driver.pid) if _alive(k)]) < 3:  # 2 workers + resource tracker
            assert time.monotonic() < deadline, f"driver started only {kids}"
            assert driver.poll() is None
            time.sleep(0.2)
        time.sleep(1.0)  # the workers are in their 60 s episodes
        driver.send_signal(sig)
        driver.wait(timeout=10)
        deadline = time.monotonic() + 20  # well below the 60 s episode: only the parent-death signal ends them
        while alive := [k for k in kids if _alive(k)]:
            assert time.monotonic() < deadline, f"orphans still running after the driver died: {alive}"
            time.sleep(0.2)
    finally:
        if driver.poll() is None:
            driver.kill()
