"""The paper's qualitative results (Table I, §S2M in NuPlan) on a small seeded set, and the safety
guarantee on randomized in-envelope episodes (slow).

Measured, not tuned: the scenarios are the shipped YAML files (paper preset) and the assertions are
the paper's *shape* — ML collides in Exp 1 and completes Exp 2; PS and every SS variant never
collide; SS(M2S) completes more Exp 2 routes than PS; S2M with a live planner completes some Exp 1
routes without collision.
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from synsimplex.sim.runner import run_episode
from synsimplex.sim.scenarios import load_scenario

SEEDS = (0, 1, 2)
SAFE_ARCHS = ("ps", "ss-m2s", "ss-s2m", "ss")


@pytest.fixture(scope="module")
def results():
    out = {}
    for name, archs in (("exp1_in_lane", ("ml", *SAFE_ARCHS)), ("exp2_near_lane", ("ml", *SAFE_ARCHS)),
                        ("s2m_planner", ("ss-s2m",))):
        sc = load_scenario(name)
        for arch in archs:
            out[(sc.experiment, arch)] = [run_episode(sc, arch, s, trace=False) for s in SEEDS]
    return out


def rcr(runs):
    return sum(r.completed for r in runs) / len(runs)


def test_ml_collides_in_exp1(results):
    assert all(r.collided and r.end_reason == "collision" for r in results[("exp1", "ml")])


def test_ml_completes_exp2(results):
    assert all(r.completed and not r.collided for r in results[("exp2", "ml")])


@pytest.mark.parametrize("exp", ["exp1", "exp2"])
@pytest.mark.parametrize("arch", SAFE_ARCHS)
def test_safety_backed_architectures_never_collide(results, exp, arch):
    runs = results[(exp, arch)]
    assert not any(r.collided for r in runs), [r.to_record() for r in runs if r.collided]


def test_ps_stops_in_exp1_without_s2m(results):
    for arch in ("ps", "ss-m2s"):
        assert all(r.end_reason == "stopped" for r in results[("exp1", arch)])


def test_m2s_completes_more_exp2_routes_than_ps(results):
    assert rcr(results[("exp2", "ss-m2s")]) > rcr(results[("exp2", "ps")])
    m2s = results[("exp2", "ss-m2s")]
    assert sum(r.interventions["throttle_release"] for r in m2s) > 0  # zone 2 → throttle release
    ps_brakes = sum(r.interventions["brake"] for r in results[("exp2", "ps")])
    assert sum(r.interventions["brake"] for r in m2s) < ps_brakes


def test_ml_is_fastest_on_exp2(results):
    tc_ml = np.mean([r.time_s for r in results[("exp2", "ml")] if r.completed])
    tc_m2s = np.mean([r.time_s for r in results[("exp2", "ss-m2s")] if r.completed])
    assert tc_ml < tc_m2s  # it exceeds v_max_safe, without guarantees


def test_s2m_completes_some_exp1_runs(results):
    runs = results[("s2m", "ss-s2m")]
    assert not any(r.collided for r in runs)
    assert any(r.completed for r in runs)
    assert sum(r.branches["recomputed"] for r in runs) > 0


# --------------------------------------------------------------------------------------------
# slow: the guarantee on randomized in-envelope episodes
# --------------------------------------------------------------------------------------------
IN_ENVELOPE_KINDS = ("car", "suv", "van", "truck", "bus")  # >= h_min 1.0 m tall, >= 1.8 m wide
N_RANDOM = int(os.environ.get("SYNSIMPLEX_IN_ENVELOPE_RUNS", "200"))  # per architecture


def random_in_envelope(i: int):
    """Scenario overrides for episode ``i``: speeds <= v_max_safe, every obstacle tall and wide enough,
    entering the detection range from afar, noise-free lanes; the ML layer misses every obstacle
    (replayed nominal actions, with or without a live S2M planner, or dropped detections)."""
    rng = np.random.default_rng(1000 + i)
    rate = float(rng.choice([2.0, 2.0, 10.0]))
    base = load_scenario("exp1_in_lane", {"preset": "default", "lidar.rate_hz": str(rate), "ego.cruise_speed_mps": "5"})
    v_max = base.v_max_safe_mps()
    cruise = float(rng.uniform(0.5, 1.0) * v_max)
    obstacles = []
    for _ in range(int(rng.integers(1, 3))):
        obstacles.append({
            "kind": str(rng.choice(IN_ENVELOPE_KINDS)),
            "lane": int(rng.integers(0, 3)),
            "distance_m": float(rng.uniform(40.0, 110.0)),  # beyond d_det (~38 m) at t = 0
            "lateral_offset_m": float(rng.uniform(-0.3, 0.3)),
        })
    yaml_list = "[" + ", ".join("{" + ", ".join(f"{k}: {v}" for k, v in o.items()) + "}" for o in obstacles) + "]"
    fault, recompute = [("replay", "none"), ("replay", "live"), ("drop", "none")][int(rng.integers(0, 3))]
    return {"preset": "default", "lidar.rate_hz": str(rate), "ego.cruise_speed_mps": str(cruise), "obstacles": yaml_list,
            "fault.type": fault, "fault.replay_recompute": recompute, "road.route_length_m": "150",
            "sim.timeout_s": "30"}


def _run_random(args):
    i, arch = args
    sc = load_scenario("exp1_in_lane", random_in_envelope(i))
    inst = sc.sample(i)
    r = run_episode(sc, arch, i, trace=False)
    return i, arch, inst.in_envelope, r.collided, r.end_reason


@pytest.mark.slow
def test_no_collision_in_randomized_in_envelope_episodes():
    tasks = [(i, arch) for i in range(N_RANDOM) for arch in ("ps", "ss")]
    workers = min(2, os.cpu_count() or 1)
    # spawn, not fork: the parent may already hold OpenMP worker threads (numba parallel kernels)
    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        out = list(pool.map(_run_random, tasks, chunksize=4))
    assert len(out) == 2 * N_RANDOM
    assert all(env for _, _, env, _, _ in out), [t for t in out if not t[2]][:5]
    collided = [t for t in out if t[3]]
    assert not collided, collided[:10]
    reasons = {r for *_, r in out}
    assert "stopped" in reasons and "completed" in reasons  # both outcomes occur: the set is not trivial
