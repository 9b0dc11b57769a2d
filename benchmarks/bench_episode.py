"""Closed-loop episode speed: simulated time / wall time (target >= 20x real time on one core).

    python benchmarks/bench_episode.py [--scenario exp2_near_lane] [--arch ss] [--rate 10] [--runs 3]
                                       [--threads 1] [--set key=value ...] [--stages] [--by-kind]

Runs ``run_episode`` (trace off, no rendering) after one warm-up episode (numba compilation, the
v_max_safe analysis and the nominal replay record are cached per process) and prints, per
architecture, the real-time factor and where the wall time goes (ray casting, world, ML layer,
safety layer). ``--threads`` sets numba's thread count (1 = the "one core" figure).
``x cpu`` is simulated time / the process's CPU time: on a machine shared with other jobs it is
the steadier estimate of the one-core figure (wall time then includes waiting for a core).

``--stages`` adds, per safety architecture, where ``SafetyLayer.step`` spends its CPU time (process
CPU time, so a loaded machine's waiting does not count): the stage methods of the layer are wrapped
with timers (a few µs per call) for a second pass over the same episodes. "own logic" = the whole
step minus the detector's ``detect`` and the ML layer's ``recompute`` (issue 19's target: own logic
≤ detection), from the first pass, where only the step and the detector are timed (the ~20 stage
timers of a tick would otherwise count as the layer's own cost); the line also gives the figure
with every stage timed.
``--by-kind`` adds a further pass that times each tick's own logic whole and sorts it by kind of
tick (no obstacle / obstacles / S2M, with or without a new frame: ``tick_kinds.py``), against the
detection per tick: what the empty tick costs, and where the own logic goes.
Rows are inclusive; the indented rows are parts of the row above them (the plan check runs in both
assess and decide, its rows count both; "batched" = every plan check where the layer has
``_plan_clear_each``, of which ``_plan_clear`` is the part called one set at a time).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import sys
import time
from collections import defaultdict
from typing import Any, Callable, Iterator

#: (row label, attribute of SafetyLayer or "module:function", indent) of the stage breakdown
STAGES: tuple[tuple[str, str, int], ...] = (
    ("step (whole)", "step", 0),
    ("detection", "<detect>", 1),
    ("frame health", "_frame_health", 1),
    ("ingest", "_ingest", 1),
    ("begin tick", "_begin_tick", 1),
    ("assess", "_assess", 1),
    ("track + coverage", "synsimplex.safety.assessment:track_fields", 2),
    ("covered check", "_check_covered", 2),
    ("zones", "_classify", 2),
    ("zone kernels", "synsimplex.safety.zones:_certain_zones", 3),
    ("criticality", "_criticality", 2),
    ("promotion", "_promote_entered", 2),
    ("latch", "_update_latch", 1),
    ("decide", "_decide", 1),
    ("S2M (Alg. 1)", "_s2m", 2),
    ("ML recompute", "<recompute>", 3),
    ("decide (latched)", "_latched", 1),
    ("finish", "_finish", 1),
    ("plan check (_plan_clear)", "_plan_clear", 1),
    ("plan check (batched)", "_plan_clear_each", 1),
    ("keep-outs (all)", "_keep_outs", 1),
)


#: the rows the headline needs: the whole step and the detector (the recompute is timed with the step)
HEADLINE: tuple[tuple[str, str, int], ...] = STAGES[:2]


class StageTimer:
    """Process CPU time (s) and calls per stage of ``SafetyLayer.step`` (see the module docstring).
    ``stages``: the rows to time (:data:`STAGES`; :data:`HEADLINE` for the own-logic figure alone,
    without the other timers' own cost inside the step)."""

    def __init__(self, stages: tuple[tuple[str, str, int], ...] = STAGES) -> None:
        self.stages = stages
        self.cpu_s: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self._detectors: list = []  # detectors whose detect this timer wrapped (unwrapped on exit)

    def timed(self, key: str, fn: Callable) -> Callable:
        clock = time.process_time

        def wrapper(*args: Any, **kwargs: Any) -> Any:
            t0 = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                self.cpu_s[key] += clock() - t0
                self.calls[key] += 1

        return wrapper

    @contextlib.contextmanager
    def installed(self) -> Iterator[None]:
        """Wrap the stage methods for the duration of the block (restored afterwards)."""
        import importlib

        from synsimplex.safety.layer import SafetyLayer

        undo = []
        for _label, name, _indent in self.stages:
            if name.startswith("<"):
                continue
            owner: Any = SafetyLayer
            if ":" in name:
                mod, attr = name.split(":")
                owner = importlib.import_module(mod)
            else:
                attr = name
            if not hasattr(owner, attr):  # (an older tree without this stage: a row of zeros)
                continue
            own = attr in vars(owner)  # False: a mixin's method (removed again, not restored)
            orig = getattr(owner, attr)
            undo.append((owner, attr, orig if own else None))
            setattr(owner, attr, self.timed(name, self._step(orig) if name == "step" else orig))
        try:
            yield
        finally:
            for det in self._detectors:
                vars(det).pop("detect", None)
            self._detectors.clear()
            for owner, attr, orig in reversed(undo):
                if orig is None:
                    delattr(owner, attr)
                else:
                    setattr(owner, attr, orig)

    def _step(self, step: Callable) -> Callable:
        """``step`` with the layer's detector and the recompute callable timed as well."""
        def wrapped(layer: Any, t_s: Any, cloud: Any, ego: Any, proposal: Any, recompute: Any = None) -> Any:
            det = layer.detector
            if "detect" not in vars(det):  # instance attribute, once per (cached) layer and timer
                det.detect = self.timed("<detect>", type(det).detect.__get__(det))
                self._detectors.append(det)
            if recompute is not None:
                recompute = self.timed("<recompute>", recompute)
            return step(layer, t_s, cloud, ego, proposal, recompute)

        return wrapped

    def own_and_detection_s(self) -> tuple[float, float]:
        """(own logic = step − detection − recompute, detection), CPU s."""
        det = self.cpu_s["<detect>"]
        return self.cpu_s["step"] - det - self.cpu_s["<recompute>"], det

    def report(self, frames: int, ticks: int, headline: "StageTimer | None" = None) -> None:
        """The breakdown; the own-logic line from ``headline`` (the same episodes run again with only
        the step and the detector timed) when given, else from this run."""
        own, det = self.own_and_detection_s()
        print(f"  stage breakdown (CPU ms per episode-run total / per tick; {ticks} ticks, {frames} frames)")
        for label, name, indent in self.stages:
            key = name
            cpu = self.cpu_s.get(key, 0.0)
            print(f"  {'  ' * indent}{label:{24 - 2 * indent}s} {cpu * 1e3:9.1f} ms {cpu * 1e3 / max(ticks, 1):7.3f} ms/tick"
                  f" {self.calls.get(key, 0):6d} calls")
        all_timed = f"{own * 1e3:.1f} ms = {own / det if det else float('nan'):.2f}x detection"
        if headline is not None:
            own, det = headline.own_and_detection_s()
        print(f"  own logic (step - detection - recompute) {own * 1e3:.1f} ms = {own / det if det else float('nan'):.2f}x "
              f"detection ({det * 1e3 / max(frames, 1):.3f} ms/frame)"
              + (f"  [timers on step and detect only; with every stage timed: {all_timed}]" if headline is not None else ""))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="exp2_near_lane")
    ap.add_argument("--arch", default="ml,ps,ss-m2s,ss-s2m,ss", help="comma-separated architectures")
    ap.add_argument("--rate", type=float, default=10.0, help="LiDAR frame rate, Hz (default 10)")
    ap.add_argument("--runs", type=int, default=3, help="timed episodes per architecture (seeds 0..runs-1)")
    ap.add_argument("--threads", type=int, default=1, help="numba threads (default 1: one core)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--stages", action="store_true", help="CPU time per stage of SafetyLayer.step (timers on)")
    ap.add_argument("--by-kind", action="store_true",
                    help="own logic per tick by kind of tick (no obstacle / obstacles / S2M), a further pass")
    args = ap.parse_args(argv)

    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    import numba

    numba.set_num_threads(max(1, min(args.threads, numba.config.NUMBA_NUM_THREADS)))
    from synsimplex.sim.runner import run_episode
    from synsimplex.sim.scenarios import load_scenario

    overrides = {"preset": "default", "lidar.rate_hz": str(args.rate)}
    for item in args.overrides:
        key, _, value = item.partition("=")
        overrides[key] = value
    sc = load_scenario(args.scenario, overrides)
    print(f"scenario {sc.name}: sensor {sc.lidar.sensor} at {sc.rate_hz:g} Hz, dt {sc.sim.dt_s} s, "
          f"numba threads {numba.get_num_threads()}, v_max_safe {sc.v_max_safe_mps():.2f} m/s")
    print(f"{'arch':8s} {'sim s':>7s} {'wall s':>7s} {'x real':>7s} {'frames':>6s} {'ms/frame':>8s} "
          f"{'lidar':>6s} {'world':>6s} {'ML':>6s} {'safety':>6s} {'x cpu':>6s}  (shares of wall time)")
    for arch in args.arch.split(","):
        run_episode(sc, arch, 0, trace=False)  # warm-up: JIT, caches
        sims, walls, cpus, parts = [], [], [], []
        timer = StageTimer() if args.stages and arch != "ml" else None
        headline = StageTimer(HEADLINE) if timer is not None else None
        with headline.installed() if headline is not None else contextlib.nullcontext():
            for seed in range(args.runs):
                t0, c0 = time.perf_counter(), time.process_time()
                r = run_episode(sc, arch, seed, trace=False)
                walls.append(time.perf_counter() - t0)
                cpus.append(time.process_time() - c0)
                sims.append(r.time_s)
                parts.append(r.timing_s)
        if timer is not None:  # the same episodes again, every stage timed (the breakdown)
            with timer.installed():
                for seed in range(args.runs):
                    run_episode(sc, arch, seed, trace=False)
        kinds = None
        if args.by_kind and arch != "ml":  # and again, each tick timed whole (tick_kinds.py)
            from tick_kinds import TickKinds

            kinds = TickKinds()
            with kinds.installed():
                for seed in range(args.runs):
                    run_episode(sc, arch, seed, trace=False)
        sim, wall = sum(sims), sum(walls)
        share = {k: sum(p[k] for p in parts) / wall for k in ("lidar", "world", "mission", "safety")}
        frames = sum(int(s * sc.rate_hz) + 1 for s in sims) if arch != "ml" else 0
        per_frame = (sum(p["lidar"] for p in parts) * 1e3 / frames) if frames else 0.0
        print(f"{arch:8s} {sim:7.2f} {wall:7.2f} {sim / wall:7.1f} {frames:6d} {per_frame:8.2f} "
              f"{share['lidar']:6.0%} {share['world']:6.0%} {share['mission']:6.0%} {share['safety']:6.0%}"
              f" {sim / sum(cpus):6.1f}"
              f"  (median {statistics.median(s / w for s, w in zip(sims, walls)):.1f}x)")
        if timer is not None:
            timer.report(frames, timer.calls["step"], headline)
        if kinds is not None:
            kinds.report()
    return 0


if __name__ == "__main__":
    sys.exit(main())
