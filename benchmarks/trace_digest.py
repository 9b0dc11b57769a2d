"""Digest of full per-tick traces (every field of every trace row, floats by repr) of campaign draws.

    PYTHONPATH=<tree>/src python benchmarks/trace_digest.py [--spec S] [--draws N] [--start A]

Prints one digest per spec and the per-draw digests; run it on main's src and on yours: equal
digests = the same episodes bit for bit (what the golden episodes check, on more draws)."""
from __future__ import annotations

import argparse
import hashlib
import json

def canon(v):
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, dict):
        return {str(k): canon(x) for k, x in sorted(v.items(), key=lambda kv: str(kv[0])) if str(k) not in ("timing_ms", "timing_s", "wall_s", "elapsed_s")}
    if isinstance(v, (list, tuple)):
        return [canon(x) for x in v]
    if hasattr(v, "tolist"):
        return canon(v.tolist())
    return v if isinstance(v, (int, str, bool, type(None))) else repr(v)

def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--spec", action="append")
    ap.add_argument("--draws", type=int, default=12)
    ap.add_argument("--start", type=int, default=0)
    a = ap.parse_args()
    specs = a.spec or ["examples/campaigns/in_envelope_ss.yaml", "examples/campaigns/boundary_graded_ss.yaml"]
    from synsimplex.experiments.campaign import load_campaign_spec
    from synsimplex.sim.runner import run_episode
    from synsimplex.sim.scenarios import load_scenario
    for path in specs:
        spec = load_campaign_spec(path)
        tasks = spec.tasks(episodes=a.start + a.draws)[a.start:]
        total = hashlib.sha256()
        for t in tasks:
            cfg = load_scenario(t.scenario, dict(t.overrides) if t.overrides else None)
            steps = []

            def on_step(layer, t_s, ego, proposal, step):
                g = step.guardrails
                keep = None if g is None else [canon(getattr(k, "tolist", lambda: k)()) for k in (getattr(g, "keep_out_arrays", None) or g.keep_out)]
                steps.append([repr(t_s), repr(step.control), step.level, step.branch, step.reason, list(step.interventions),
                              repr(step.speed_cap_mps), step.fault, step.override, keep,
                              None if g is None else [repr(g.speed_cap_mps), g.reason],
                              [repr(o.footprint.wkt) + repr(o.zone) for o in step.verified_obstacles]])

            r = run_episode(cfg, t.architecture, t.seed, trace=True, on_step=on_step)
            rec = {k: v for k, v in r.to_record().items() if k not in ("wall_s", "timing_s") and not k.startswith("timing")}
            h = hashlib.sha256(json.dumps(canon([r.trace, rec, steps]), sort_keys=True, default=repr).encode()).hexdigest()[:16]
            total.update(h.encode())
            print(f"  {path.split('/')[-1]} seed {t.seed}: {h} ({len(r.trace)} ticks)")
        print(f"{path}: {a.draws} draws from {a.start}: {total.hexdigest()[:16]}")

if __name__ == "__main__":
    main()
