"""benchmarks/tick_kinds.py (bench_episode / profile_campaign ``--by-kind``): every tick of an
episode is counted once under the kind its SafetyStep shows, and the layer is left as it was."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

from tick_kinds import TickKinds, tick_kind  # noqa: E402

from synsimplex.safety.layer import SafetyLayer  # noqa: E402
from synsimplex.sim.runner import run_episode  # noqa: E402
from synsimplex.sim.scenarios import load_scenario  # noqa: E402


@pytest.mark.slow
def test_every_tick_is_counted_under_its_own_kind() -> None:
    sc = load_scenario("exp2_near_lane", {"preset": "default", "lidar.rate_hz": "10"})
    kinds = TickKinds()
    step = SafetyLayer.step
    seen: list[tuple[str, bool]] = []
    with kinds.installed():
        timed = SafetyLayer.step

        def spy(layer, t_s, cloud, ego, proposal, recompute=None):  # the kind each tick's output shows
            out = timed(layer, t_s, cloud, ego, proposal, recompute)
            seen.append((tick_kind(out), cloud is not None))
            return out

        SafetyLayer.step = spy
        try:
            result = run_episode(sc, "ss", 0, trace=False)
        finally:
            SafetyLayer.step = timed
    assert SafetyLayer.step is step  # restored
    n_ticks = sum(result.interventions[k] for k in ("none", "throttle_release", "brake"))
    assert sum(len(v) for v in kinds.own_us.values()) == len(seen) == n_ticks
    for key in set(seen):
        assert len(kinds.own_us[key]) == seen.count(key)
    assert kinds.frames == sum(new for _, new in seen) > 0
    assert {k for k, _ in seen} >= {"no obstacle", "S2M"}  # exp2: an empty road, then the obstacle
    assert all(v >= 0.0 for vs in kinds.own_us.values() for v in vs) and kinds.detect_us > 0.0
