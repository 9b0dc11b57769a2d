"""Campaign episodes: the task identity (key, reproduce command), its scenario fingerprint, and
running one task in a worker (docs/experiments.md "Crash safety and resume")."""

from __future__ import annotations

import hashlib
import json
import shlex
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from synsimplex.experiments.campaign_store import _json_default, atomic_write_text, finite_or_none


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
        """The ``synsimplex run …`` command line that reproduces this episode exactly: one
        ``--set`` per key, with the value in force. The episode applies ``dict(overrides)`` (a later
        value of a key replaces an earlier one, at the key's first position), and so does
        ``run``: listing that dict's items gives the same scenario without a key set twice
        (issue 21: a boundary draw's distance and a mutant's tolerance were listed twice)."""
        parts = ["synsimplex", "run", "--scenario", self.scenario, "--arch", self.architecture, "--seed", str(self.seed)]
        for k, v in dict(self.overrides).items():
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
    import pickle

    from synsimplex.sim.scenarios import apply_overrides, scenario_from_mapping

    path, text, raw = _scenario_source(scenario)
    # a deep copy of the parsed file (plain YAML types) by a pickle round trip: ~10x faster than
    # copy.deepcopy, which was the largest single cost of a campaign's task list (issue 19)
    data = apply_overrides(pickle.loads(pickle.dumps(raw, protocol=pickle.HIGHEST_PROTOCOL)),
                           dict(overrides) if overrides else None)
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


def run_task(task: EpisodeTask, trace_dir: Path | None = None, *,
             annotate: Callable[[Any], dict] | None = None) -> dict:
    """Run one episode with the real simulator and return its record (flat dict).

    The record is ``EpisodeResult.to_record()`` plus ``key``, ``experiment`` (the study key),
    ``scenario``, ``overrides``, ``command`` (reproduce line), ``wall_s`` and, when ``trace_dir``
    is given, ``trace_file`` (the trace written there atomically as JSON). ``annotate(result)``
    (the episode run with its trace) adds fields, e.g. the search's robustness.
    """
    from synsimplex.sim.runner import run_episode
    from synsimplex.sim.scenarios import load_scenario

    t0 = time.perf_counter()
    config = load_scenario(task.scenario, dict(task.overrides) if task.overrides else None)
    result = run_episode(config, task.architecture, task.seed, trace=trace_dir is not None or annotate is not None)
    record = dict(result.to_record())
    if annotate is not None:
        record.update(annotate(result))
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

