"""The node's ``diagnostic_msgs/DiagnosticArray`` (docs/ros2.md "Diagnostics"): one status per
check, OK / WARN / ERROR with key/values, hardware_id ``synsimplex``:

* ``synsimplex: input <name>`` — each input's timeout and stamp check (:mod:`.monitor`).
* ``synsimplex: sensor health`` — the layer's fail-safe on the last frame (``fault``: LiDAR
  health, detector error, no proposal …) and its projection warnings.
* ``synsimplex: detection deadline`` — the last frame's age (now − header.stamp) when its command
  was ready, against ``max_age.points_s``; WARN when that limit exceeds the latency chain's budget
  (τ's frame age + detection deadline): then the braking zone does not cover the frame's age.
* ``synsimplex: validity domain`` — the ego speed against the speed cap v_max_safe (above it the
  detection guarantee does not hold: WARN, the layer caps the speed).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from synsimplex.ros2.convert import header
from synsimplex.ros2.idl import idl_type
from synsimplex.ros2.monitor import InputMonitor

OK, WARN, ERROR = 0, 1, 2
HARDWARE_ID = "synsimplex"


@dataclass(frozen=True)
class FrameStatus:
    """What the last processed frame says for the diagnostics."""

    fault: str | None = None
    reason: str = ""
    warnings: tuple[str, ...] = ()
    age_s: float | None = None
    max_age_s: float = 0.0
    speed_mps: float | None = None
    speed_cap_mps: float | None = None
    speed_capped: bool = False
    age_budget_s: float = float("inf")


def _status(level: int, name: str, message: str, values: dict[str, Any]) -> Any:
    kv = [idl_type("diagnostic_msgs/msg/KeyValue")(key=k, value=str(v)) for k, v in values.items()]
    return idl_type("diagnostic_msgs/msg/DiagnosticStatus")(level=level, name=f"synsimplex: {name}", message=message,
                                                             hardware_id=HARDWARE_ID, values=kv)


def input_statuses(monitor: InputMonitor, now_s: float) -> list[Any]:
    out = []
    for st in monitor.inputs.values():
        silent = st.silent_for(now_s, monitor.started_s)
        values = {"topic": st.topic, "required": st.required, "timeout_s": f"{st.timeout_s:g}",
                  "silent_s": f"{silent:.3f}", "count": st.count,
                  "last_stamp_ns": "" if st.last_stamp_ns is None else st.last_stamp_ns}
        if st.backwards:
            out.append(_status(ERROR if st.required else WARN, f"input {st.name}", st.backwards, values))
        elif silent > st.timeout_s and (st.required or st.last_arrival_s is not None):
            what = "never received" if st.last_arrival_s is None else f"silent for {silent:.2f} s"
            out.append(_status(ERROR if st.required else WARN, f"input {st.name}",
                               f"{st.name} {what} (timeout {st.timeout_s:g} s) on {st.topic}", values))
        else:
            out.append(_status(OK, f"input {st.name}", "not used yet" if st.last_arrival_s is None else "ok", values))
    return out


def frame_statuses(frame: FrameStatus | None) -> list[Any]:
    if frame is None:
        return [_status(WARN, n, "no LiDAR frame processed yet", {}) for n in ("sensor health", "detection deadline",
                                                                           "validity domain")]
    health = (_status(ERROR, "sensor health", f"{frame.fault}: {frame.reason}", {"fault": frame.fault})
              if frame.fault else _status(WARN if frame.warnings else OK, "sensor health",
                                          "; ".join(frame.warnings) or "ok", {"warnings": len(frame.warnings)}))
    late = frame.age_s is not None and frame.age_s > frame.max_age_s
    over_budget = frame.max_age_s > frame.age_budget_s
    text = f"frame age {frame.age_s:.3f} s {'>' if late else '<='} {frame.max_age_s:g} s" if frame.age_s is not None else "no age"
    if over_budget:
        text += f"; max_age.points_s above the latency chain's {frame.age_budget_s:g} s: not covered by the braking zone"
    deadline = _status(ERROR if late else WARN if over_budget else OK, "detection deadline", text,
                       {"age_s": "" if frame.age_s is None else f"{frame.age_s:.4f}", "max_age_s": f"{frame.max_age_s:g}",
                        "budget_s": f"{frame.age_budget_s:g}"})
    cap = frame.speed_cap_mps
    over = frame.speed_capped or (cap is not None and frame.speed_mps is not None and frame.speed_mps > cap)
    domain = _status(WARN if over else OK, "validity domain",
                     f"speed {frame.speed_mps} m/s above the cap {cap} m/s: speed capped" if over else "speed within the cap",
                     {"speed_mps": frame.speed_mps, "speed_cap_mps": "inf" if cap is None else cap})
    return [health, deadline, domain]


def diagnostic_array(ns: int, monitor: InputMonitor, now_s: float, frame: FrameStatus | None) -> Any:
    return idl_type("diagnostic_msgs/msg/DiagnosticArray")(header=header(ns, ""),
                                                            status=[*input_statuses(monitor, now_s), *frame_statuses(frame)])


__all__ = ["ERROR", "FrameStatus", "OK", "WARN", "diagnostic_array"]
