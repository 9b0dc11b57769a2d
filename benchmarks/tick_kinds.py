"""The safety layer's own logic per tick, by kind of tick (issue 19): what an empty tick costs and
what a tick with obstacles or with Algorithm 1's keep-outs costs, against the detection per tick.

Used by ``bench_episode.py --by-kind`` and ``profile_campaign.py --by-kind``. :class:`TickKinds`
wraps ``SafetyLayer.step`` (and the layer's detector and the ML ``recompute`` it is handed) for
the duration of a ``with`` block and records, per tick, the process CPU time of the step minus
detection minus recompute (the "own logic" of bench_episode's headline) under a kind read off the
tick's own output (``SafetyStep``), not off the layer's internals:

* ``fault``: a fail-safe acted (``SafetyStep.fault``);
* ``no obstacle``: no verified obstacle this tick;
* ``obstacles``: verified obstacles, no keep-outs sent (Perception Simplex's zone response);
* ``S2M``: Algorithm 1 with keep-outs (``SafetyStep.guardrails``);

each split by whether the tick brought a new LiDAR frame (frame health and ingest run then).
"""

from __future__ import annotations

import contextlib
import statistics
import time
from collections import defaultdict
from typing import Any, Iterator

_KINDS = ("no obstacle", "obstacles", "S2M", "fault")


def tick_kind(out: Any) -> str:
    """The kind of a tick (see the module docstring) from its SafetyStep."""
    if out.fault is not None:
        return "fault"
    if not out.verified_obstacles:
        return "no obstacle"
    return "S2M" if out.guardrails is not None else "obstacles"


class TickKinds:
    """Own logic (µs) per tick by (kind, new frame), and the detection's CPU time (µs) in total."""

    def __init__(self) -> None:
        self.own_us: dict[tuple[str, bool], list[float]] = defaultdict(list)
        self.detect_us = 0.0
        self.frames = 0

    @contextlib.contextmanager
    def installed(self) -> Iterator[None]:
        from synsimplex.safety.layer import SafetyLayer

        clock = time.process_time_ns
        orig = SafetyLayer.step
        wrapped: list = []
        inner = {"detect": 0, "recompute": 0}

        def timed(key: str, fn: Any) -> Any:
            def run(*args: Any, **kwargs: Any) -> Any:
                t0 = clock()
                try:
                    return fn(*args, **kwargs)
                finally:
                    inner[key] += clock() - t0
            return run

        def step(layer: Any, t_s: Any, cloud: Any, ego: Any, proposal: Any, recompute: Any = None) -> Any:
            det = layer.detector
            if "detect" not in vars(det):
                det.detect = timed("detect", type(det).detect.__get__(det))
                wrapped.append(det)
            if recompute is not None:
                recompute = timed("recompute", recompute)
            inner["detect"] = inner["recompute"] = 0
            t0 = clock()
            out = orig(layer, t_s, cloud, ego, proposal, recompute)
            total = clock() - t0
            self.detect_us += inner["detect"] / 1e3
            self.frames += cloud is not None
            self.own_us[(tick_kind(out), cloud is not None)].append((total - inner["detect"] - inner["recompute"]) / 1e3)
            return out

        SafetyLayer.step = step
        try:
            yield
        finally:
            SafetyLayer.step = orig
            for det in wrapped:
                vars(det).pop("detect", None)

    def report(self) -> None:
        """Print the table: ticks, median and mean own logic (µs), share of the own logic."""
        ticks = sum(len(v) for v in self.own_us.values())
        own = sum(sum(v) for v in self.own_us.values())
        if not ticks:
            print("  own logic by kind of tick: no ticks")
            return
        print(f"  own logic per tick by kind ({ticks} ticks, {self.frames} frames; detection "
              f"{self.detect_us / max(self.frames, 1):.1f} µs a frame = {self.detect_us / ticks:.1f} µs a tick, "
              f"own logic {own / ticks:.1f} µs a tick = {own / self.detect_us if self.detect_us else float('nan'):.2f}x)")
        print(f"    {'kind':12s} {'frame':>5s} {'ticks':>6s} {'median µs':>10s} {'mean µs':>8s} {'of own':>7s}")
        for kind in _KINDS:
            for new in (False, True):
                v = self.own_us.get((kind, new))
                if v:
                    print(f"    {kind:12s} {'new' if new else '-':>5s} {len(v):6d} {statistics.median(v):10.1f} "
                          f"{statistics.fmean(v):8.1f} {sum(v) / own:7.1%}")
