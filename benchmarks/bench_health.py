"""Frame health vs detection time, in one run (issue 19: the health check ≤ 10 % of detection).

    python benchmarks/bench_health.py [--scenario exp2_near_lane] [--arch ss] [--rate 10] [--runs 3]
                                      [--before /path/to/old/lidar/health.py]
    python benchmarks/bench_health.py --record FILE [--spec examples/campaigns/in_envelope_ss.yaml]
                                      [--warm 4] [--draws 12]
    python benchmarks/bench_health.py --replay FILE [FILE ...] [--repeats 10]
    python benchmarks/bench_health.py --twin /path/to/other/lidar/health/monitor.py [--spec ...] [--warm 4] [--draws 12]

Runs closed-loop episodes (as benchmarks/bench_episode.py) with the safety layer's detector and
health check timed per frame (``time.perf_counter`` around each call), then times the same
health check on the shared real sweeps next to their detection. ``--before`` loads an earlier
``lidar/health.py`` (e.g. the main checkout's) and times it on the same frames, so the before /
after ratio comes from one process on one machine load. Figures, not assertions.

``--record`` runs a campaign spec's draws as a campaign worker does and pickles every frame the
safety layer's FrameMonitor judged (with its ground mask, the monitor's arguments and the
``repr`` of its FrameHealth; a few GB for 12 in-envelope draws); ``--replay`` judges those frames
again with this checkout's FrameMonitor, alone, and prints the process CPU time per frame and how
many FrameHealth reprs differ from the recorded ones (record with one checkout on ``PYTHONPATH``,
replay with another: the steadiest before / after figure on a shared machine, and the equality of
every verdict; issue 19, sixth pass).

``--twin`` runs the spec's draws as ``--record`` does, and has every frame the layer's monitor
judges judged as well by the FrameMonitor of another checkout's ``lidar/health/monitor.py`` (its
imports resolve to this checkout's kernels: for a change in the monitor, not in the kernels'
signatures), the two in alternating order: the one called first meets the caches as the campaign
loop leaves them (the stage's real cost), the second finds them warm. Prints the medians per
order and how many FrameHealth reprs differ (issue 19, fh9: in the loop a frame's check costs
2–3× its replayed figure, so a replay alone misjudges what the loop pays).
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import statistics
import sys
import time
from pathlib import Path


def _load_before(path: str):
    spec = importlib.util.spec_from_file_location("health_before", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["health_before"] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def _episodes(args, before) -> None:
    import synsimplex.safety.sensing as sensing
    from synsimplex.lidar.pipeline import LidarDetector
    from synsimplex.sim.runner import run_episode
    from synsimplex.sim.scenarios import load_scenario

    sc = load_scenario(args.scenario, {"preset": "default", "lidar.rate_hz": str(args.rate)})
    times = {"detect": [], "health": [], "before": []}
    frames = []
    orig_detect, orig_health = LidarDetector.detect, sensing.SensingMixin._frame_health

    def detect(self, cloud):
        t = time.perf_counter()
        out = orig_detect(self, cloud)
        times["detect"].append(time.perf_counter() - t)
        frames.append(out.range_image)
        return out

    def health(self, detection, cloud):  # the layer's health stage (its FrameMonitor call)
        t = time.perf_counter()
        out = orig_health(self, detection, cloud)
        times["health"].append(time.perf_counter() - t)
        return out

    run_episode(sc, args.arch, 0, trace=False)  # warm-up (JIT, caches)
    LidarDetector.detect, sensing.SensingMixin._frame_health = detect, health
    try:
        for seed in range(args.runs):
            run_episode(sc, args.arch, seed, trace=False)
    finally:
        LidarDetector.detect, sensing.SensingMixin._frame_health = orig_detect, orig_health
    if before is not None:
        before.frame_health(frames[0])
        for f in frames:
            t = time.perf_counter()
            before.frame_health(f)
            times["before"].append(time.perf_counter() - t)
    _report(f"{sc.name} {args.arch} ({sc.lidar.sensor}, {len(frames)} frames)", times)


def _report(name: str, times: dict) -> None:
    """Mean and median per frame (the median resists a loaded machine's outliers), as ratios."""
    det, det_med = sum(times["detect"]), statistics.median(times["detect"])
    line = f"{name}: detection {1e3 * det / len(times['detect']):.3f} ms/frame (median {1e3 * det_med:.3f})"
    for key in ("health", "before"):
        if times[key]:
            h, h_med = sum(times[key]), statistics.median(times[key])
            line += (f"; health{' (before)' if key == 'before' else ''} {1e3 * h / len(times[key]):.3f} ms/frame"
                     f" = {h / det:.1%} of detection (medians {h_med / det_med:.1%})")
    print(line)


def _real_sweeps(before, repeats: int) -> None:
    from synsimplex.lidar.health import frame_health
    from synsimplex.lidar.io import read_kitti_bin, read_points
    from synsimplex.lidar.pipeline import LidarDetector
    from synsimplex.lidar.sensors import get_sensor
    from synsimplex.lidar.vehicles import KITTI_PASSAT, drop_self_returns

    data = Path(__file__).resolve().parents[1].parent / "shared" / "data"
    sweeps = [("nuscenes", "hdl32", lambda: read_points(str(data / "nuscenes-demo" / "LIDAR_TOP.pcd.bin")), math.pi / 2, 5.4)]
    sweeps += [(f"kitti-{k}", "hdl64", (lambda k=k: drop_self_returns(read_kitti_bin(data / "kitti-sample" / f"{k}.bin"),
                                                                       KITTI_PASSAT.self_return_m)), 0.0,
                KITTI_PASSAT.self_occlusion_m) for k in ("000000", "000001", "000002")]
    for name, sensor, load, forward, occ in sweeps:
        det = LidarDetector(get_sensor(sensor))
        cloud = load()
        times = {"detect": [], "health": [], "before": []}
        for _ in range(repeats + 1):
            t = time.perf_counter()
            d = det.detect(cloud)
            t1 = time.perf_counter()
            frame_health(d.range_image, forward_rad=forward, min_ground_distance_m=occ, ground=d.ground)
            t2 = time.perf_counter()
            if before is not None:
                before.frame_health(d.range_image, forward_rad=forward, min_ground_distance_m=occ)
            t3 = time.perf_counter()
            times["detect"].append(t1 - t)
            times["health"].append(t2 - t1)
            times["before"].append(t3 - t2) if before is not None else None
        for k in times:  # drop the first (warm-up) run
            times[k] = times[k][1:]
        _report(name, times)


def _run_draws(args, tasks, on_init, on_call) -> None:
    """Run ``tasks`` as a campaign worker does with FrameMonitor's ``__init__`` replaced by
    ``on_init`` throughout and ``__call__`` by ``on_call`` after the first ``args.warm`` (restored
    afterwards)."""
    from synsimplex.experiments.campaign_tasks import run_task, warm_up
    from synsimplex.lidar.health import monitor as health_monitor

    init, call = health_monitor.FrameMonitor.__init__, health_monitor.FrameMonitor.__call__
    health_monitor.FrameMonitor.__init__ = on_init
    health_monitor._monitor_of.cache_clear()
    health_monitor._MONITORS.clear()
    warm_up()
    for task in tasks[:args.warm]:
        run_task(task)
    health_monitor.FrameMonitor.__call__ = on_call
    try:
        for task in tasks[args.warm:]:
            run_task(task)
    finally:
        health_monitor.FrameMonitor.__init__, health_monitor.FrameMonitor.__call__ = init, call


def _record(args) -> None:
    import pickle
    from dataclasses import replace

    import numpy as np

    from synsimplex.experiments.campaign import load_campaign_spec
    from synsimplex.lidar.health import monitor as health_monitor

    tasks = load_campaign_spec(args.spec).tasks(episodes=args.warm + args.draws)
    made, judged = {}, []
    init, call = health_monitor.FrameMonitor.__init__, health_monitor.FrameMonitor.__call__

    def recording_init(self, spec, **kw):
        made[id(self)] = (spec, kw)
        init(self, spec, **kw)

    def recording_call(self, frame, ground=None):
        out = call(self, frame, ground)
        kept = replace(frame, point_index=np.zeros((0, 0), dtype=np.int32))  # (the monitor does not read it)
        judged.append((id(self), kept, None if ground is None else np.array(ground), repr(out)))
        return out

    _run_draws(args, tasks, recording_init, recording_call)
    with open(args.record, "wb") as fh:
        pickle.dump(({k: made[k] for k in {j[0] for j in judged}}, judged), fh, protocol=pickle.HIGHEST_PROTOCOL)
    print(f"recorded {len(judged)} frames of {args.draws} draws of {Path(args.spec).name} to {args.record}")


def _twin(args) -> None:
    import collections

    from synsimplex.experiments.campaign import load_campaign_spec
    from synsimplex.lidar.health import monitor as health_monitor

    other = _load_before(args.twin)
    tasks = load_campaign_spec(args.spec).tasks(episodes=args.warm + args.draws)
    made, twins, times = {}, {}, collections.defaultdict(list)
    init, call = health_monitor.FrameMonitor.__init__, health_monitor.FrameMonitor.__call__
    clock, flip, differ = time.perf_counter_ns, [0], [0]

    def recording_init(self, spec, **kw):
        made[id(self)] = (self, spec, kw)
        init(self, spec, **kw)

    def twin_call(self, frame, ground=None):
        twin = twins.get(id(self))
        if twin is None:
            _, spec, kw = made[id(self)]
            twin = twins[id(self)] = other.FrameMonitor(spec, **kw)
        flip[0] ^= 1
        first, second = ((twin, "other"), (self, "this")) if flip[0] else ((self, "this"), (twin, "other"))
        out = {}
        for (m, name), order in ((first, "first"), (second, "second")):
            t = clock()
            out[name] = call(m, frame, ground) if m is self else m(frame, ground)
            times[(name, order)].append(clock() - t)
        differ[0] += repr(out["this"]) != repr(out["other"])
        return out["this"]

    _run_draws(args, tasks, recording_init, twin_call)
    n = len(times[("this", "first")]) + len(times[("this", "second")])
    line = ", ".join(f"{name} {order} {statistics.median(times[(name, order)]) / 1e3:.1f}"
                     for name in ("this", "other") for order in ("first", "second") if times[(name, order)])
    print(f"{n} frames of {args.draws} draws of {Path(args.spec).name}, load {os.getloadavg()[0]:.1f}: median us per "
          f"monitor call: {line}; FrameHealth reprs differing: {differ[0]}")


def _read_only(frame, seen: set) -> None:
    """Pickling makes arrays writable again: a FrameDelta holds only for read-only arrays."""
    while frame is not None and id(frame) not in seen:
        seen.add(id(frame))
        arrays = [frame.range_m, frame.xyz] + ([frame.delta.range_m, frame.delta.xyz] if frame.delta else [])
        for a in arrays:
            a.flags.writeable = False
        frame = frame.delta.base if frame.delta is not None else None


def _replay(paths: list[str], repeats: int) -> None:
    import pickle

    from synsimplex.lidar.health import FrameMonitor

    judged = []
    for path in paths:
        with open(path, "rb") as fh:
            made, frames = pickle.load(fh)
        monitors = {k: FrameMonitor(spec, **kw) for k, (spec, kw) in made.items()}
        seen: set = set()
        for key, frame, ground, recorded in frames:
            _read_only(frame, seen)
            judged.append((monitors[key], frame, ground, recorded))
    cpu, differ = [], 0
    for run in range(repeats + 1):  # (the first: kernels loaded, bases made: not timed)
        for m in {id(j[0]): j[0] for j in judged}.values():
            m._bases.clear()
            m._last = None
        c0 = time.process_time()
        got = [m(frame, ground) for m, frame, ground, _ in judged]
        cpu.append(time.process_time() - c0)
        # every run: the later ones judge with the monitors' caches warm (verdicts, beam faults)
        differ += sum(repr(h) != j[3] for h, j in zip(got, judged))
    per_frame = sorted(1e6 * c / len(judged) for c in cpu[1:])
    print(f"{len(judged)} frames: CPU per frame {per_frame[0]:.1f} us (min), {statistics.median(per_frame):.1f} us "
          f"(median of {repeats}); FrameHealth reprs differing from the recording, over all {repeats + 1} runs: {differ}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="exp2_near_lane")
    ap.add_argument("--arch", default="ss")
    ap.add_argument("--rate", type=float, default=10.0)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=10, help="timed detections per real sweep")
    ap.add_argument("--before", help="an earlier lidar/health.py to time on the same frames")
    ap.add_argument("--record", metavar="FILE", help="pickle the frames the layer's monitor judges in --spec's draws")
    ap.add_argument("--spec", default=str(Path(__file__).resolve().parents[1] / "examples" / "campaigns"
                                          / "in_envelope_ss.yaml"))
    ap.add_argument("--warm", type=int, default=4, help="--record: draws run first, not recorded")
    ap.add_argument("--draws", type=int, default=12, help="--record: draws recorded")
    ap.add_argument("--replay", nargs="+", metavar="FILE", help="judge recorded frames again, timed")
    ap.add_argument("--twin", metavar="MONITOR_PY", help="judge --spec's frames with another monitor.py too, in turn")
    args = ap.parse_args(argv)
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    if args.record:
        _record(args)
        return 0
    if args.replay:
        _replay(args.replay, max(args.repeats, 1))
        return 0
    if args.twin:
        _twin(args)
        return 0
    before = _load_before(args.before) if args.before else None
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    _episodes(args, before)
    _real_sweeps(before, args.repeats)
    return 0


if __name__ == "__main__":
    sys.exit(main())
