"""synsimplex.progress and its users: rich bar on a terminal, plain periodic lines otherwise."""

from __future__ import annotations

import io
import re
from types import SimpleNamespace

import pytest

import synsimplex.progress as progress_mod
from synsimplex.progress import Progress, format_duration, progress_line


class FakeClock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def clock(monkeypatch):
    c = FakeClock()
    monkeypatch.setattr(progress_mod.time, "perf_counter", c)
    return c


def test_plain_lines_start_periodically_and_at_the_end(clock):
    out = io.StringIO()
    with Progress(100, "paper", "episodes", stream=out, interval_s=10.0) as p:
        for k in range(1, 41):
            clock.t += 0.5  # 2 episodes/s
            p.update(k)
    lines = out.getvalue().splitlines()
    assert lines[0] == "paper: started, 100 episodes to do"
    # 20 s of work at one line per 10 s; the final line is not repeated (the last update wrote it)
    assert lines[1:] == [
        "paper: 20/100 episodes (20.0 %), 2 episodes/s, elapsed 0:00:10, eta 0:00:40",
        "paper: 40/100 episodes (40.0 %), 2 episodes/s, elapsed 0:00:20, eta 0:00:30",
    ]
    out = io.StringIO()
    with Progress(100, "paper", "episodes", stream=out, interval_s=10.0) as p:
        for k in range(1, 42):
            clock.t += 0.5
            p.update(k)
    assert out.getvalue().splitlines()[-1] == "paper: 41/100 episodes (41.0 %), 2 episodes/s, elapsed 0:00:20, eta 0:00:30"


def test_plain_lines_are_throttled(clock):
    out = io.StringIO()
    with Progress(1000, "x", stream=out, interval_s=60.0) as p:
        for k in range(1000):
            clock.t += 0.01
            p.update(k + 1)
    assert len(out.getvalue().splitlines()) == 2  # start + end only: 10 s < 60 s


def test_a_huge_job_says_something_at_once():
    out = io.StringIO()
    with Progress(100_000_000, "campaign", "episodes", stream=out):
        assert out.getvalue() == "campaign: started, 100000000 episodes to do\n"


def test_an_interrupted_job_says_so(clock):
    out = io.StringIO()
    with pytest.raises(KeyboardInterrupt):
        with Progress(10, "study", stream=out) as p:
            p.update(3)
            raise KeyboardInterrupt
    assert out.getvalue().splitlines()[-1].endswith("(stopped)")


def test_terminal_draws_a_rich_bar():
    out = io.StringIO()
    with Progress(4, "bench", "cases", stream=out, terminal=True) as p:
        p.update(4)
    text = out.getvalue()
    assert "bench" in text and "4/4" in text
    assert "started" not in text  # the plain lines are for non-terminals


def test_progress_line_fields():
    assert progress_line("a", 0, 10, 5.0) == "a: 0/10 (0.0 %), -/s, elapsed 0:00:05, eta ?"
    assert progress_line("a", 10, 10, 3600.0, "rows", "ok") == (
        "a: 10/10 rows (100.0 %), 0.00278 rows/s, elapsed 1:00:00, eta 0:00:00, ok")
    assert format_duration(3725.4) == "1:02:05"


@pytest.mark.parametrize("bad", [-1, 1.5, True, "3"])
def test_bad_total_is_named(bad):
    with pytest.raises(ValueError, match="total"):
        Progress(bad, "x")


def test_campaign_progress_bar_reports_collisions(clock, capsys):
    from synsimplex.experiments.campaign import progress_bar

    bar = progress_bar(3, "demo", interval_s=1.0)
    with bar as update:
        for k, (arch, collided) in enumerate((("ml", False), ("ml", True), ("ss", True)), start=1):
            clock.t += 2.0
            update(k, 3, {"architecture": arch, "collided": collided})
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "demo: started, 3 episodes to do"
    assert err[-1].startswith("demo: 3/3 episodes (100.0 %), 0.5 episodes/s") and err[-1].endswith("1 collided under a safety layer, 1 under ML")


def test_bench_min_never_exceeds_median():
    """bench lidar --repeats 1 used to time the min and the median on different frames."""
    from synsimplex.commands.bench import _stage_stats
    from synsimplex.lidar.pipeline import STAGES

    totals = iter([9.0, 9.0, 9.0, 4.0, 1.0, 7.0])  # three warm-up frames, then the timed ones

    class Detector:
        def detect(self, cloud):
            t = next(totals)
            return SimpleNamespace(timing_ms={k: t for k in STAGES})

    median, fastest = _stage_stats(Detector(), None, repeats=1)
    assert median["total"] == fastest["total"] == 4.0
    median, fastest = _stage_stats(Detector(), None, repeats=2, warmup_runs=0)
    assert (median["total"], fastest["total"]) == (4.0, 1.0)
    assert all(fastest[k] <= median[k] for k in STAGES)


def test_plain_line_format_is_parseable():
    line = progress_line("study regions", 5, 20, 10.0, "episodes")
    assert re.fullmatch(r"study regions: 5/20 episodes \(25\.0 %\), 0\.5 episodes/s, elapsed 0:00:10, eta 0:00:30", line)


def _feed(progress: Progress, clock: FakeClock, dt_s: float, counts) -> None:
    """Each count in turn, ``dt_s`` apart on the fake clock."""
    for k in counts:
        clock.t += dt_s
        progress.update(k)


def test_eta_leaves_out_a_compile_dominated_first_item(clock):
    """Issue 21: a cold `paper` run's first episode carries the JIT compile (here 300 s, then
    0.5 s each): its first line said eta 8:15:00 for a job that ends 50 s later."""
    out = io.StringIO()
    with Progress(100, "paper", "episodes", stream=out, interval_s=10.0) as p:
        _feed(p, clock, 300.0, [1])
        _feed(p, clock, 0.5, range(2, 101))
    lines = out.getvalue().splitlines()
    assert lines[1] == "paper: 1/100 episodes (1.0 %), 0.00333 episodes/s, elapsed 0:05:00, eta ?"
    # 10 s later: 20 more at 2 episodes/s, the 79 left take 40 s (not 79 × 300 s / 21)
    assert lines[2] == "paper: 21/100 episodes (21.0 %), 2 episodes/s, elapsed 0:05:10, eta 0:00:40"
    assert all("eta ?" not in line for line in lines[2:])


def test_eta_waits_for_a_few_items_over_a_window(clock):
    out = io.StringIO()
    with Progress(10, "x", "episodes", stream=out, interval_s=0.001) as p:
        _feed(p, clock, 2.0, range(1, 5))
    lines = out.getvalue().splitlines()[1:]
    # items 2 and 3 (< 3 after the first) and item 4 at 6 s after the first: 3 items / 6 s
    assert [line.rsplit("eta ", 1)[1] for line in lines] == ["?", "?", "?", "0:00:12"]


def test_a_finished_resumed_job_says_so_and_reports_no_rate(clock):
    """Issue 21: resuming a finished campaign printed 'started, 200 episodes to do' and
    '5.08e+03 episodes/s' (the reused records counted as this run's work)."""
    out = io.StringIO()
    with Progress(200, "c", "episodes", stream=out).defer_start() as p:
        clock.t += 0.04
        p.resume(200)
    assert out.getvalue().splitlines() == ["c: resumed, all 200 episodes already done, nothing to run"]
    out = io.StringIO()
    with Progress(10, "c", "episodes", stream=out, interval_s=100.0).defer_start() as p:
        p.resume(6)
        _feed(p, clock, 5.0, range(7, 11))
    lines = out.getvalue().splitlines()
    assert lines[0] == "c: resumed, 6 of 10 episodes already done, 4 to do"
    assert lines[1].startswith("c: 10/10 episodes (100.0 %), 0.2 episodes/s")  # 3 new after the first / 15 s


def test_campaign_progress_bar_hears_of_resumed_records_at_once(tmp_path, clock, capsys):
    from synsimplex.experiments.campaign import EpisodeTask, progress_bar, run_many

    tasks = [EpisodeTask("e", "exp1_in_lane", "ml", s, (), "d") for s in range(3)]
    with progress_bar(3, "demo") as bar:
        run_many(tasks, out=tmp_path / "r.jsonl", jobs=1, warm=False, progress=bar, episode_fn=_fake)
    with progress_bar(3, "demo") as bar:
        run_many(tasks, out=tmp_path / "r.jsonl", jobs=1, warm=False, progress=bar, episode_fn=_fake)
    assert bar.resumed == 3
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "demo: started, 3 episodes to do"
    assert err[-1] == "demo: resumed, all 3 episodes already done, nothing to run"


def _fake(task, trace_dir):
    return {"collided": False, "architecture": task.architecture}


def test_terminal_bar_resumes_without_counting_the_reused_items(clock):
    out = io.StringIO()
    with Progress(4, "bench", "cases", stream=out, terminal=True).defer_start() as p:
        p.resume(3)
        _feed(p, clock, 2.0, [4])
    text = out.getvalue()
    assert "4/4" in text and "started" not in text and "resumed" not in text
