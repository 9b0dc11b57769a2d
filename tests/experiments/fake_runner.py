"""A stand-in for the simulator in campaign-engine tests: deterministic records from the task,
optionally slow (env FAKE_EPISODE_SLEEP_S), importable by spawned workers."""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
import time
from pathlib import Path

from synsimplex.experiments.campaign import EpisodeTask, atomic_write_text, finite_or_none, run_many


def fake_record(task: EpisodeTask) -> dict:
    h = int(hashlib.sha1(task.key.encode()).hexdigest(), 16)
    collided = task.architecture == "ml" and task.experiment == "exp1"
    completed = not collided and (h % 3 != 0 or task.architecture == "ml")
    level = {"ml": "speed_cap", "ps": "brake"}.get(task.architecture, "throttle_release")
    return {
        "experiment": "scenario-own-name",
        "architecture": task.architecture,
        "seed": task.seed,
        "collided": collided,
        "n_collisions": int(collided),
        "completed": completed,
        "time_s": 10.0 + (h % 50) / 10.0,
        "end_reason": "collision" if collided else ("completed" if completed else "stopped"),
        "interventions": {"none": 90, level: 10 + h % 5},
        "branches": {"accepted": 100 if task.architecture != "ml" else 0},
        "params": {"ego_speed_mps": 10.0 + h % 7, "v_max_safe_mps": 14.0, "obstacle_height_m": 1.5,
                   "h_req_m": 0.6, **dict(task.params)},
    }


def fake_episode(task: EpisodeTask, trace_dir: Path | None) -> dict:
    delay = float(os.environ.get("FAKE_EPISODE_SLEEP_S", "0"))
    if delay:
        time.sleep(delay)
    if task.architecture == "ss" and task.seed == 666:
        raise RuntimeError("boom")
    record = fake_record(task)
    if trace_dir is not None:
        n = 20
        trace = {"t": [0.1 * i for i in range(n)], "speed": [10.0 - 0.3 * i for i in range(n)],
                 "distance_to_obstacle": [40.0 - i for i in range(n - 1)] + [math.inf],
                 "level": ["none"] * (n - 6) + ["throttle_release"] * 3 + ["brake"] * 3}
        name = f"{task.trace_name}.json"
        atomic_write_text(Path(trace_dir) / name, json.dumps({"key": task.key, "trace": finite_or_none(trace)}))
        record["trace_file"] = name
    return record


def make_tasks(n: int, experiment: str = "exp2") -> list[EpisodeTask]:
    archs = ("ml", "ps", "ss-m2s", "ss-s2m", "ss")
    return [EpisodeTask(experiment, "exp2_near_lane", archs[i % 5], i // 5) for i in range(n)]


def main(out: str, n: int, jobs: int) -> None:
    run_many(make_tasks(n), out=Path(out), jobs=jobs, episode_fn=fake_episode, warm=False)


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), int(sys.argv[3]))
