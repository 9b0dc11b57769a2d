"""The whole safety step on a real sweep (issue 19: "the whole step for the nuScenes sweep stays below
the C++ reference's detection alone on the same points").

    python benchmarks/bench_real_step.py [--log examples/replay/nuscenes-demo.jsonl] [--arch ss-m2s]
                                         [--repeats 30] [--stages]

Replays the log's frames through ``ReplayRunner`` (the layer ``synsimplex replay`` runs: detection on
the full sweep, frame health, tracking and coverage against the logged ML boxes, zones, the decision)
``--repeats`` times, a fresh runner each time (so every step is a first full detection, as on a
vehicle), after one untimed warm-up repeat. Prints the median process-CPU time per step of the whole
``SafetyLayer.step``, of the detector's ``detect`` inside it and of the rest (the layer's own logic),
with bench_episode.py's stage timers. The C++ reference (PRBonn depth_clustering) is not built here;
issue 19 states its figure on this sweep (11.4 ms on the 2-core machine where it was measured).
``--stages`` adds bench_episode.py's stage breakdown summed over the timed repeats.
The nuScenes data are CC BY-NC-SA (non-commercial).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--log", default=str(REPO / "examples" / "replay" / "nuscenes-demo.jsonl"))
    ap.add_argument("--arch", default="ss-m2s")
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--stages", action="store_true", help="print the stage breakdown over the timed repeats")
    args = ap.parse_args()

    from bench_episode import StageTimer

    from synsimplex.replay.jsonl import JsonlLog
    from synsimplex.replay.runner import ReplayConfig, ReplayRunner

    log = JsonlLog(args.log)
    frames = list(log)
    config = ReplayConfig(architecture=args.arch)
    whole: list[float] = []
    detect: list[float] = []
    total = StageTimer()  # (the timed repeats' stages, summed)
    for rep in range(args.repeats + 1):
        timer = StageTimer()
        runner = ReplayRunner(log.header, config)
        with timer.installed():
            for frame in frames:
                runner.step(frame)
        if rep == 0:
            continue  # warm-up: numba's cache, the layer's analyses
        for key, cpu in timer.cpu_s.items():
            total.cpu_s[key] += cpu
            total.calls[key] += timer.calls[key]
        n = len(frames)
        whole.append(timer.cpu_s.get("step", 0.0) / n)
        detect.append(timer.cpu_s.get("<detect>", 0.0) / n)
    w, d = statistics.median(whole), statistics.median(detect)
    print(f"bench_real_step: {Path(args.log).name}, {len(frames)} frame(s) x {args.repeats} repeats, arch {args.arch}, "
          f"load average {os.getloadavg()[0]:.1f}")
    print(f"  whole SafetyLayer.step   {1000 * w:7.2f} ms CPU per frame (median; min {1000 * min(whole):.2f})")
    print(f"  detection inside it      {1000 * d:7.2f} ms (min {1000 * min(detect):.2f})")
    print(f"  own logic (the rest)     {1000 * (w - d):7.2f} ms = {(w - d) / d:.2f}x detection")
    print("  issue 19's C++ reference detection on this sweep: 11.4 ms (not built here)")
    if args.stages:
        total.report(len(frames) * args.repeats, total.calls["step"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
