"""Per-input timeouts and stamp checks, as Autoware's topic_state_monitor does them (docs/ros2.md
"Diagnostics"): an input is *silent* when nothing arrived for longer than its timeout (wall
clock: a live vehicle needs one; injected for tests), and *backwards* when a header stamp is older
than the one before. A required input that is silent or backwards makes the node fail safe; an
optional one only warns (and only once it has been seen).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable


@dataclass
class InputState:
    """One input: its topic, whether it is required, its timeout (s) and what has arrived."""

    name: str
    topic: str
    required: bool
    timeout_s: float
    count: int = 0
    last_arrival_s: float | None = None
    last_stamp_ns: int | None = None
    backwards: str | None = None  # the last stamp fault, until a later good stamp clears it

    def silent_for(self, now_s: float, started_s: float) -> float:
        """Seconds without a message (since the start for an input never seen)."""
        return now_s - (self.last_arrival_s if self.last_arrival_s is not None else started_s)


class InputMonitor:
    """Arrivals and stamps of every input; :meth:`problems` lists what fails safe now."""

    def __init__(self, inputs: list[InputState], clock: Callable[[], float]) -> None:
        self.inputs = {i.name: i for i in inputs}
        self.clock = clock
        self.started_s = clock()

    def arrived(self, name: str, stamp_ns: int | None) -> str | None:
        """Record a message; returns the stamp problem (stamp older than the previous) or None."""
        st = self.inputs[name]
        st.count += 1
        st.last_arrival_s = self.clock()
        if stamp_ns is None:
            return None
        if st.last_stamp_ns is not None and stamp_ns < st.last_stamp_ns:
            st.backwards = (f"{name} stamp went backwards on {st.topic} "
                            f"({stamp_ns} ns after {st.last_stamp_ns} ns)")
            return st.backwards
        st.backwards = None
        st.last_stamp_ns = stamp_ns
        return None

    def silent(self, now_s: float | None = None) -> list[tuple[InputState, float]]:
        """Inputs past their timeout: required ones always, optional ones once seen."""
        now = self.clock() if now_s is None else now_s
        out = []
        for st in self.inputs.values():
            if not st.required and st.last_arrival_s is None:
                continue
            s = st.silent_for(now, self.started_s)
            if s > st.timeout_s:
                out.append((st, s))
        return out

    def problems(self, now_s: float | None = None) -> list[tuple[str, str]]:
        """(fault, reason) of every required input that is silent or went backwards, e.g.
        ``("points timeout", "points silent for 0.31 s > 0.25 s on /sensing/...")``."""
        out = []
        for st, s in self.silent(now_s):
            if st.required:
                out.append((f"{st.name} timeout", f"{st.name} silent for {s:.2f} s > {st.timeout_s:g} s on {st.topic}"))
        for st in self.inputs.values():
            if st.required and st.backwards:
                out.append((f"{st.name} stamp", st.backwards))
        return out


__all__ = ["InputMonitor", "InputState"]
