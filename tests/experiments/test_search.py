"""Falsification by search (issue 20; experiments/search): the search space of a spec, the
robustness, the ask/tell loop on a synthetic landscape (fast, no simulator), resume, and the
planted mutant found by search where uniform sampling with the same budget and seed finds nothing."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from synsimplex.experiments.campaign import RecordStore, load_campaign_spec
from synsimplex.experiments.search import SearchError, SearchSettings, UnitRng, run_search, search_space
from synsimplex.experiments.search.robustness import OUT_OF_ENVELOPE_M, point_objective, robustness_fields
from synsimplex.experiments.search.summary import first_counterexample, search_summary

REPO = Path(__file__).resolve().parents[2]
IN_ENVELOPE = REPO / "examples" / "campaigns" / "in_envelope_ss.yaml"
DECOY = REPO / "examples" / "campaigns" / "search_decoy_ss.yaml"


def test_every_range_and_choice_of_a_spec_is_a_dimension_and_the_point_places_it():
    spec = load_campaign_spec(IN_ENVELOPE)
    dims = search_space(spec)
    labels = [d.label for d in dims]
    assert labels == ["obstacles.0.distance_m", "obstacles.0.height_m", "obstacles.0.width_m",
                      "obstacles.0.lateral_offset_m", "ego.cruise_speed_mps", "lidar.sensor", "fault.type",
                      "lidar.rate_hz"]
    assert [d.options for d in dims[5:]] == [2, 2, 2]
    low = dict(spec.draw_with_context(0, UnitRng([0.0] * len(dims)))[0])
    high = dict(spec.draw_with_context(0, UnitRng([1.0] * len(dims)))[0])
    assert (low["obstacles.0.distance_m"], high["obstacles.0.distance_m"]) == ("40.0", "110.0")
    assert (low["ego.cruise_speed_mps"], high["ego.cruise_speed_mps"]) == ("6.0", "20.5")
    assert (low["lidar.sensor"], high["lidar.sensor"]) == ("carla-64", "hdl64")
    with pytest.raises(SearchError, match="more than the 3 values"):
        spec.draw_with_context(0, UnitRng([0.5, 0.5, 0.5]))


def _result(collided: bool, speeds, gaps, stop_gap=math.inf, a=7.0):
    return SimpleNamespace(collided=collided, stop_gap_m=stop_gap, params={"v_max_a_brake_mps2": a},
                           trace={"speed": list(speeds), "distance_to_obstacle": list(gaps)})


def test_robustness_is_the_least_gap_and_minus_the_missing_braking_distance_on_contact():
    ok = robustness_fields(_result(False, [10, 5, 0.1], [30.0, 8.0, 2.5, math.inf], stop_gap=2.4))
    assert ok["robustness_m"] == pytest.approx(2.4) and ok["contact_speed_mps"] is None
    hit = robustness_fields(_result(True, [20.0, 14.0], [5.0, 0.4]))
    assert hit["robustness_m"] == pytest.approx(-14.0 ** 2 / 14.0) and hit["contact_speed_mps"] == 14.0
    slow = robustness_fields(_result(True, [3.0, 0.2], [1.0, 0.01]))
    assert -0.01 < slow["robustness_m"] < 0.0  # continuous through 0: a touch at walking pace ranks next to a stop
    inside = {"architecture": "ss", "robustness_m": -3.0, "param_in_envelope": True, "collided": True}
    outside = {**inside, "param_in_envelope": False}
    assert point_objective([inside], False) == -3.0
    assert point_objective([outside], False) == OUT_OF_ENVELOPE_M  # no counterexample outside the envelope
    assert point_objective([outside], True) == -3.0  # a mutant that leaves the envelope by design


def landscape_episode(task, trace_dir=None) -> dict:
    """A synthetic episode of the in-envelope spec: contact only in a corner of speed x height
    (0.005 % of the uniform draws), the gap shrinking towards it."""
    o = dict(task.overrides)
    speed, height = float(o["ego.cruise_speed_mps"]), float(o["obstacles.0.height_m"])
    rob = 4.0 * (20.5 - speed) / 14.5 + 4.0 * (height - 1.0) / 2.0 - 0.04
    return {"architecture": task.architecture, "seed": task.seed, "collided": rob < 0.0, "n_collisions": int(rob < 0),
            "completed": False, "time_s": 1.0, "end_reason": "collision" if rob < 0 else "stopped",
            "robustness_m": round(rob, 6), "param_in_envelope": True}


def _search(method: str, budget: int, out: Path, **kw):
    spec = load_campaign_spec(IN_ENVELOPE)
    return run_search(spec, SearchSettings(method, budget, kw.pop("batch", 8)), out, jobs=1,
                      episode_fn=landscape_episode, warm=False, **kw)


def test_cma_and_tpe_follow_the_robustness_into_a_corner_that_uniform_sampling_misses(tmp_path):
    found = {}
    for method in ("cma", "tpe", "random"):
        result = _search(method, 240, tmp_path / method)
        found[method] = first_counterexample(result.records, False)
        assert len(result.records) == 240
    assert found["cma"] is not None and found["tpe"] is not None, found
    assert found["random"] is None, found  # the campaign's own draws, same spec, seed and budget


def test_a_search_resumes_from_its_records_and_ends_as_an_uninterrupted_one(tmp_path):
    calls = []

    def counted(task, trace_dir=None):
        calls.append(task.key)
        return landscape_episode(task)

    spec = load_campaign_spec(IN_ENVELOPE)
    fresh = run_search(spec, SearchSettings("cma", 48, 8), tmp_path / "fresh", jobs=1, episode_fn=landscape_episode,
                       warm=False)
    run_search(spec, SearchSettings("cma", 24, 8), tmp_path / "resumed", jobs=1, episode_fn=counted, warm=False)
    assert len(calls) == 24
    resumed = run_search(spec, SearchSettings("cma", 48, 8), tmp_path / "resumed", jobs=1, episode_fn=counted,
                         warm=False)
    assert len(calls) == 48  # the first 24 came from the file
    assert [r["key"] for r in resumed.records] == [r["key"] for r in fresh.records]
    assert len(RecordStore(tmp_path / "resumed" / "records.jsonl").read()) == 48
    with pytest.raises(SearchError, match="already holds"):
        run_search(spec, SearchSettings("cma", 48, 8), tmp_path / "resumed", jobs=1, episode_fn=counted,
                   warm=False, resume=False)
    summary = search_summary(resumed, "cma", 48, False)
    assert summary["episodes"] == 48 and summary["convergence"][-1][0] == 48
    assert summary["least_robust"][0]["value_m"] == min(ev.value for ev in resumed.evaluations)


def test_the_search_finds_the_planted_decoy_collision_that_uniform_sampling_with_the_same_budget_misses(tmp_path):
    """The planted mutant: coverage tolerance 1.0 m (issue 18.7), decoy gap searched over 0-20 m.
    Seed 0, 10 episodes: CMA-ES finds an in-envelope collision under ss, the campaign's own
    uniform draws (the same spec, seed and budget) find none; the reproduce command collides."""
    spec = load_campaign_spec(DECOY)
    searched = run_search(spec, SearchSettings("cma", 10, 10), tmp_path / "cma", jobs=1)
    uniform = run_search(spec, SearchSettings("random", 10, 10), tmp_path / "random", jobs=1)
    labels = " | ".join(d.label for d in searched.dims)  # the decoy gap and the boundary values are dimensions
    for key in ("fault.decoy_gap_m", "lidar.sensor", "fault.type", "ego.cruise_speed_mps", "obstacles.0.height_m",
                "obstacles.0.lateral_offset_m"):
        assert key in labels
    first = first_counterexample(searched.records, False)
    assert first is not None, [r.get("robustness_m") for r in searched.records]
    assert first_counterexample(uniform.records, False) is None, [r.get("robustness_m") for r in uniform.records]
    hit = searched.records[first - 1]
    assert hit["param_in_envelope"] is True and hit["robustness_m"] < 0 and hit["architecture"] == "ss"
    assert float(hit["overrides"]["fault.decoy_gap_m"]) < 3.0
    run = subprocess.run([*hit["command"].replace("synsimplex ", f"{sys.executable} -m synsimplex ", 1).split(),
                          "--json"], capture_output=True, text=True, timeout=120)
    assert json.loads(run.stdout)["collided"] is True, run.stderr[-500:]


def test_the_cli_search_writes_records_summary_and_convergence_plot(tmp_path):
    out = tmp_path / "s"
    cmd = [sys.executable, "-m", "synsimplex", "campaign", str(IN_ENVELOPE), "--out", str(out), "--search", "cma",
           "--episodes", "4", "--search-batch", "2", "--jobs", "1"]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-800:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["search"]["episodes"] == 4 and summary["search"]["method"] == "cma"
    assert (out / "convergence.png").stat().st_size > 0
    records = RecordStore(out / "records.jsonl").read()
    assert all(isinstance(r["robustness_m"], float) and r["command"].startswith("synsimplex run") for r in records)
    bad = subprocess.run(cmd[:-6] + ["--search", "simulated-annealing"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--search" in bad.stderr


@pytest.mark.slow
def test_a_search_on_ray_and_on_the_process_pool_runs_the_same_draws_as_in_process(tmp_path):
    pytest.importorskip("ray")
    import ray

    spec = load_campaign_spec(IN_ENVELOPE)
    ref = run_search(spec, SearchSettings("cma", 16, 4), tmp_path / "one", jobs=1, episode_fn=landscape_episode,
                     warm=False)
    try:
        on_ray = run_search(spec, SearchSettings("cma", 16, 4), tmp_path / "ray", jobs=2, executor="ray",
                            episode_fn=landscape_episode, warm=False)
    finally:
        ray.shutdown()
    pool = run_search(spec, SearchSettings("cma", 16, 4), tmp_path / "pool", jobs=2, episode_fn=landscape_episode,
                      warm=False)
    keys = [r["key"] for r in ref.records]
    assert [r["key"] for r in on_ray.records] == keys == [r["key"] for r in pool.records]
    assert [ev.value for ev in on_ray.evaluations] == [ev.value for ev in ref.evaluations]
