"""Golden episodes: a fixed set of closed-loop episodes and one digest each.

The set covers the paper's scenarios under all five architectures, the beyond-the-paper
scenarios (crossing, moving away, fault regions) and draws of the in-envelope, the
out-of-envelope and the graded boundary campaigns. An episode's digest hashes its outcome record (wall times aside) and
its whole per-tick trace, floats written with 12 significant digits, so any change of outcome or
trajectory changes it. ``tests/sim/test_golden_episodes.py`` compares every episode with
``golden_episodes.json`` and names the ones that differ.

A change that *means* to change behaviour (a new actuator model, a new default) regenerates the
file and says so in its commit:

    python -m tests.sim.golden --update          # rewrites tests/sim/golden_episodes.json
    python -m tests.sim.golden --diff            # lists the episodes whose digest changed
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
from pathlib import Path
from typing import Any

GOLDEN_FILE = Path(__file__).with_name("golden_episodes.json")
REPO_ROOT = Path(__file__).resolve().parents[2]
ALL_ARCHS = ("ml", "ps", "ss-m2s", "ss-s2m", "ss")

#: (scenario, architectures, seeds)
_SCENARIO_EPISODES: tuple[tuple[str, tuple[str, ...], tuple[int, ...]], ...] = (
    ("exp1_in_lane", ALL_ARCHS, (0, 1)),
    ("exp2_near_lane", ALL_ARCHS, (0, 1)),
    ("s2m_planner", ALL_ARCHS, (0,)),
    ("crossing", ("ps", "ss"), (0,)),
    ("moving_away", ("ps", "ss"), (0,)),
    ("region_exp1", ("ps", "ss"), (0,)),
    ("region_exp2", ("ss-m2s", "ss"), (0,)),
)
#: (campaign spec under examples/campaigns, draws)
_CAMPAIGN_EPISODES: tuple[tuple[str, tuple[int, ...]], ...] = (
    ("in_envelope_ss.yaml", (0, 1, 2, 3, 4, 5)),
    ("falsify_out_of_envelope.yaml", (0, 1)),
    # the validity-domain boundary world (grades, pitched sensors, patterned noise, decoys): the
    # frames of sim/lidar_pitch.py and lidar/noise_patterns.py, which no entry above casts
    ("boundary_graded_ss.yaml", (0, 1, 2, 3)),
)


def episodes() -> list[dict[str, Any]]:
    """The golden set: ``{"name", "scenario", "architecture", "seed", "overrides"}`` per episode."""
    from synsimplex.experiments.campaign import load_campaign_spec

    out: list[dict[str, Any]] = []
    for scenario, archs, seeds in _SCENARIO_EPISODES:
        for seed in seeds:
            for arch in archs:
                out.append({"name": f"{scenario}/{arch}/{seed}", "scenario": scenario, "architecture": arch,
                            "seed": seed, "overrides": []})
    for spec_name, draws in _CAMPAIGN_EPISODES:
        spec = load_campaign_spec(REPO_ROOT / "examples" / "campaigns" / spec_name)
        for i in draws:
            overrides = [list(p) for p in spec.draw(i)]
            for arch in spec.architectures:
                out.append({"name": f"{spec.name}/{arch}/draw{i}", "scenario": spec.scenario, "architecture": arch,
                            "seed": spec.seed + i, "overrides": overrides})
    return out


def _canonical(obj: Any) -> Any:
    if isinstance(obj, bool) or obj is None or isinstance(obj, (int, str)):
        return obj
    if isinstance(obj, float):
        return obj if not math.isfinite(obj) else float(f"{obj:.12g}")
    if isinstance(obj, dict):
        return {str(k): _canonical(v) for k, v in sorted(obj.items())}
    if isinstance(obj, (list, tuple)):
        return [_canonical(v) for v in obj]
    if hasattr(obj, "item"):  # numpy scalar
        return _canonical(obj.item())
    return repr(obj)


def run(entry: dict[str, Any]) -> dict[str, Any]:
    """Run one golden episode; its outcome summary and the digest of record + trace."""
    from synsimplex.sim.runner import run_episode
    from synsimplex.sim.scenarios import load_scenario

    config = load_scenario(entry["scenario"], dict(map(tuple, entry["overrides"])) or None)
    result = run_episode(config, entry["architecture"], entry["seed"], trace=True)
    record = {k: v for k, v in result.to_record().items() if k != "wall_s"}
    payload = json.dumps(_canonical({"record": record, "trace": result.trace}), sort_keys=True, allow_nan=True)
    return {
        "end_reason": result.end_reason,
        "collided": bool(result.collided),
        "time_s": round(float(result.time_s), 6),
        "ticks": len(result.trace["t"]),
        "interventions": dict(result.interventions),
        "digest": hashlib.sha256(payload.encode()).hexdigest(),
    }


def load() -> dict[str, dict[str, Any]]:
    return json.loads(GOLDEN_FILE.read_text())["episodes"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--update", action="store_true", help="rewrite golden_episodes.json")
    parser.add_argument("--diff", action="store_true", help="list the episodes whose digest changed")
    args = parser.parse_args(argv)
    results = {e["name"]: run(e) for e in episodes()}
    if args.update:
        GOLDEN_FILE.write_text(json.dumps({
            "about": "digests of tests/sim/golden.py's episodes; regenerate with `python -m tests.sim.golden --update`",
            "episodes": results}, indent=1, sort_keys=True) + "\n")
        print(f"wrote {len(results)} episodes to {GOLDEN_FILE}")
        return 0
    old = load() if GOLDEN_FILE.exists() else {}
    changed = [n for n, r in results.items() if old.get(n) != r]
    for n in changed:
        was = old.get(n, {})
        print(f"{n}: {was.get('end_reason')} {was.get('time_s')} s -> {results[n]['end_reason']} {results[n]['time_s']} s")
    print(f"{len(changed)} of {len(results)} episodes changed")
    return 1 if changed else 0


if __name__ == "__main__":
    sys.exit(main())
