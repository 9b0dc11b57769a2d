"""Simulated runs are functions of their inputs, never of machine load (issue 21; HELPER_RULES:
"Simulated runs are functions of their inputs (simulated time; clock=None)").

The oracle is a *slow wall clock*: every wall-clock read in the process (``time.perf_counter``,
``time.monotonic``, and every function default bound to the real ``perf_counter`` — the
SafetyLayer's ``clock`` default among them) advances 1 s per call. A simulated path that lets a
wall clock into a decision (a detection "took" 1 s > the 20 ms deadline → stale frame → brake)
then changes its outcome; one that runs on simulated time gives the same digests as on an idle
machine. The mutant: build the fault-regions ablation's layer without ``clock=None`` (as before
issue 21) and ``test_fault_regions_cell_ignores_a_slow_wall_clock`` fails.
"""

from __future__ import annotations

import ast
import sys
import time
from pathlib import Path

import pytest

from tests.sim import golden

SRC = Path(__file__).resolve().parents[1] / "src" / "synsimplex"
#: the simulated paths (a live vehicle's path, integrations/carla_shield, picks its clock explicitly)
SIMULATED_DIRS = ("sim", "experiments", "replay", "integrations/gym_shield", "mission", "commands")


class SlowClock:
    """A monotonic clock that advances ``step_s`` per call (a machine under heavy load)."""

    def __init__(self, step_s: float = 1.0) -> None:
        self.now, self.step_s, self.calls = 0.0, step_s, 0

    def __call__(self) -> float:
        self.calls += 1
        self.now += self.step_s
        return self.now


def _install_slow_clock(monkeypatch: pytest.MonkeyPatch) -> SlowClock:
    slow = SlowClock()
    real = time.perf_counter
    monkeypatch.setattr(time, "perf_counter", slow)
    monkeypatch.setattr(time, "monotonic", slow)
    for name, mod in list(sys.modules.items()):  # defaults bound at definition time (clock=time.perf_counter)
        if not name.startswith("synsimplex"):
            continue
        for obj in list(vars(mod).values()):
            fn = getattr(obj, "__init__", None) if isinstance(obj, type) else obj
            kw = getattr(fn, "__kwdefaults__", None)
            if kw and any(v is real for v in kw.values()):
                monkeypatch.setattr(fn, "__kwdefaults__", {k: (slow if v is real else v) for k, v in kw.items()})
    return slow


def _clear_layer_caches() -> None:
    """Layers built before the clock was swapped would keep their old clock: build them anew."""
    from synsimplex.experiments.fault_regions import study
    from synsimplex.sim import runner

    runner._cached_layer.cache_clear()
    study._ZONES_ONLY_LAYERS.clear()


@pytest.fixture
def slow_clock(monkeypatch):
    import synsimplex.experiments.fault_regions.study  # noqa: F401 - load before patching defaults
    import synsimplex.safety.layer  # noqa: F401
    import synsimplex.sim.runner  # noqa: F401

    _clear_layer_caches()
    slow = _install_slow_clock(monkeypatch)
    yield slow
    _clear_layer_caches()


_EPISODES = {e["name"]: e for e in golden.episodes()}
_STORED = golden.load()
#: one episode per architecture, the lane-fault regions and a campaign draw
_PICKED = ("exp1_in_lane/ml/0", "exp1_in_lane/ps/0", "exp2_near_lane/ss-m2s/0", "s2m_planner/ss-s2m/0",
           "exp1_in_lane/ss/1", "region_exp2/ss-m2s/0", "region_exp1/ss/0", "in-envelope-ss/ss/draw0",
           "falsify-out-of-envelope/ss-m2s/draw1")


@pytest.mark.parametrize("name", _PICKED)
def test_golden_episode_ignores_a_slow_wall_clock(slow_clock, name):
    got = golden.run(_EPISODES[name])
    assert slow_clock.calls > 0, "the slow clock was never read: the oracle is not wired in"
    assert got == _STORED[name], f"golden episode {name} changed under a slow wall clock"


def _region_cells():
    from synsimplex.experiments.fault_regions import RegionsStudy

    study = RegionsStudy(runs=1, seed=0, experiments=("exp1",), regions=("r2",), kinds=("shift",),
                         architectures=("ss-m2s",))
    return study.tasks()  # the project's ss-m2s and its zones-only ablation


def _cell_records():
    from synsimplex.experiments.fault_regions import run_region_episode

    return [run_region_episode(task, trace=False)[0] for task in _region_cells()]


def test_fault_regions_cell_ignores_a_slow_wall_clock(monkeypatch):
    _clear_layer_caches()
    idle = _cell_records()
    slow = _install_slow_clock(monkeypatch)
    _clear_layer_caches()
    try:
        loaded = _cell_records()
    finally:
        _clear_layer_caches()
    assert slow.calls > 0
    assert loaded == idle  # first_critical_t_s / level, outcome: the study's figures do not move


def _calls_without_clock(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    out = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        func = ast.unparse(node.func)
        if func.endswith("SafetyLayer") or func.endswith("layer_class()"):
            if not any(k.arg == "clock" for k in node.keywords):
                out.append(f"{path.relative_to(SRC)}:{node.lineno}: {func}(...)")
    return out


def test_every_safety_layer_in_a_simulated_path_chooses_its_clock():
    """SafetyLayer's default clock is the wall clock (a live vehicle that forgets it keeps the
    stale-frame check: the fail-safe default); every simulated path must say ``clock=None``."""
    found = [c for d in SIMULATED_DIRS for p in sorted((SRC / d).rglob("*.py")) for c in _calls_without_clock(p)]
    assert not found, "SafetyLayer built without an explicit clock= in a simulated path:\n" + "\n".join(found)
