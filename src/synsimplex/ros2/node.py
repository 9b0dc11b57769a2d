"""``synsimplex node``: the safety layer live on a ROS 2 bus (docs/ros2.md).

Per LiDAR frame the node does what ``synsimplex replay`` does per logged frame — one
:class:`~synsimplex.replay.runner.ReplayRunner` step, so its decisions equal replay's on the same
drive — with the side channels (odometry, ML objects, the ML JSON, the planned path, the ML's
command) matched to the cloud by **header stamp** (nearest within
:data:`~synsimplex.replay.pointcloud2.MATCH_TOLERANCE_S`, as replay matches log times). The layer
runs on stamp time (``t`` = stamp − the first frame's stamp; no processing clock), so a frame's
decision is a function of the messages. The wall clock (``clock``) is used only where a live
vehicle needs one, chosen here explicitly: the inputs' timeouts (:mod:`.monitor`) and a frame's
age now − header.stamp on arrival and when its command is ready (``max_age.points_s``).

Fail-safe (the guaranteed-deceleration brake, with a decision record whose ``fault`` and
``reason`` name the input): a required input silent past its timeout or with a stamp going
backwards; a frame with no required side-channel message near its stamp; a stale or late frame.
While a frame takes longer than the frame deadline (the loop is busy in the layer), a guard
thread publishes the brake every control period until the loop commands again. On stop (SIGINT /
SIGTERM) a last brake command, then the node leaves the bus.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from synsimplex.lidar.io import RingOrder
from synsimplex.mission.types import EMERGENCY_BRAKE, Control
from synsimplex.replay.log import ReplayFrame, ReplayHeader, ReplayLogError
from synsimplex.replay.pointcloud2 import MATCH_TOLERANCE_S, pointcloud2_to_cloud
from synsimplex.replay.runner import FrameResult, ReplayConfig, ReplayRunner
from synsimplex.ros2 import convert
from synsimplex.ros2.diagnostics import FrameStatus, diagnostic_array
from synsimplex.ros2.markers import obstacle_markers
from synsimplex.ros2.monitor import InputMonitor, InputState
from synsimplex.ros2.params import INPUTS, OUTPUTS, NodeParams

SIDE_CHANNELS = ("odom", "objects", "detected_objects", "control_in", "trajectory", "ml")
HISTORY_S = 5.0  # side-channel messages kept for matching, s of stamp time
ACTIVE_S = 2.0  # an optional channel seen within this (wall s) is waited for


@dataclass
class Pending:
    stamp_ns: int
    arrival_s: float
    msg: Any
    index: int


class SafetyNode:
    """The node: readers, writers, the runner, the monitor (see the module docstring)."""

    def __init__(self, header: ReplayHeader, architecture: str, params: NodeParams, bus: Any, *,
                 ring_order: RingOrder = "bottom_up", clock: Callable[[], float] = time.time,
                 log: Callable[[str], None] | None = None) -> None:
        self.params, self.bus, self.clock, self.ring_order = params, bus, clock, ring_order
        self.log = log or (lambda m: print(m, file=sys.stderr))
        self.runner = ReplayRunner(header, ReplayConfig(architecture=architecture,
                                                        detection_deadline_s=params["layer.detection_deadline_s"]))
        layer = self.runner.layer
        self.a_brake = float(layer.config.a_brake_mps2)  # the deceleration the braking zone assumes
        self.frame_deadline_s = float(layer.deadline_s)
        terms = layer.config.latency_terms(header.spec)
        # the stamp-to-command time τ budgets (one source: the layer's latency terms)
        self.age_budget_s = float(terms["frame_age_s"] + terms["detection_deadline_s"])
        self.max_age_s = params["max_age.points_s"] or self.age_budget_s
        self.period_s = params["control_period_s"]
        types = {n: ty for n, _t, ty in (*INPUTS, *OUTPUTS)}
        self.types = types
        states = []
        for name, _t, _ty in INPUTS:
            timeout = params[f"timeout.{name}_s"] or (self.frame_deadline_s if name == "points" else 0.5)
            states.append(InputState(name, params.topic(name), params.required(name), float(timeout)))
        self.monitor = InputMonitor(states, clock)
        reliable_points = params["qos.points_reliable"]
        self.readers = {n: bus.reader(params.topic(n), types[n], reliable=(n != "points" or reliable_points))
                        for n, _t, _ty in INPUTS}
        self.writers = {n: bus.writer(params.topic(n), types[n]) for n, _t, _ty in OUTPUTS}
        self.history: dict[str, list[tuple[int, Any]]] = {n: [] for n in SIDE_CHANNELS}
        self.pending: list[Pending] = []
        self.first_stamp_ns: int | None = None
        self.last_frame: FrameStatus | None = None
        self.last_speed = 0.0
        self.n_clouds = 0
        self.frames_done = 0
        self._watch_at = 0.0
        self._last_problems: tuple = ()
        self._diag_at = 0.0
        self._lock = threading.Lock()  # the guard thread publishes too
        self._last_command_s = clock()
        self.busy_brakes = 0
        self.recorder = None
        if params["record"]:
            from synsimplex.ros2.record import McapRecorder

            self.recorder = McapRecorder(params["record"])

    # -- inputs ------------------------------------------------------------------------------

    def drain(self) -> None:
        """Take everything that arrived on every input."""
        from cyclonedds.internal import InvalidSample

        for name, reader in self.readers.items():
            for sample in reader.take(N=256):
                if isinstance(sample, InvalidSample):  # an instance state change (a writer left)
                    continue
                try:
                    self._arrived(name, sample)
                except Exception as exc:  # a malformed message never stops the node: it is dropped, said
                    self.log(f"warning: {name} message on {self.params.topic(name)} dropped ({type(exc).__name__}: {exc})")

    def _arrived(self, name: str, msg: Any) -> None:
        now = self.clock()
        if self.recorder is not None:
            self.recorder.write(self.params.topic(name), self.types[name], msg, int(now * 1e9))
        if name == "ml":
            try:
                fps, lanes, path, stamp = convert.ml_json(msg.data, f"message on {self.params.topic('ml')}")
            except ReplayLogError as exc:
                self.monitor.arrived(name, None)
                self.log(f"warning: {exc} (message ignored)")
                return
            stamp = int(now * 1e9) if stamp is None else stamp
            self.monitor.arrived(name, stamp)
            self._keep(name, stamp, (fps, lanes, path))
            return
        stamp = convert.stamp_ns(msg.header.stamp if hasattr(msg, "header") else msg.stamp)
        problem = self.monitor.arrived(name, stamp)
        if name == "points":
            self.n_clouds += 1
            if problem is None:
                self.pending.append(Pending(stamp, now, msg, self.n_clouds - 1))
            else:
                self.fail_safe(f"{name} stamp", problem, "frame", stamp)
        elif problem is None:
            self._keep(name, stamp, msg)

    def _keep(self, name: str, stamp: int, value: Any) -> None:
        h = self.history[name]
        h.append((stamp, value))
        h.sort(key=lambda p: p[0])
        cutoff = h[-1][0] - int(HISTORY_S * 1e9)
        while h and h[0][0] < cutoff:
            h.pop(0)

    def _match(self, name: str, stamp: int) -> Any:
        best = None
        for s, v in self.history[name]:
            d = abs(s - stamp)
            if d <= MATCH_TOLERANCE_S * 1e9 and (best is None or d < best[0]):
                best = (d, v)
        return None if best is None else best[1]

    def _ready(self, p: Pending, now: float) -> bool:
        """Every active side channel has a message at or after the frame's stamp, or the frame
        has waited ``sync.wait_s``."""
        if now - p.arrival_s > self.params["sync.wait_s"]:
            return True
        for name in SIDE_CHANNELS:
            st = self.monitor.inputs[name]
            active = st.required or (st.last_arrival_s is not None and now - st.last_arrival_s < ACTIVE_S)
            if active and not any(s >= p.stamp_ns for s, _v in self.history[name]):
                return False
        return True

    # -- frames ------------------------------------------------------------------------------

    def spin_once(self) -> bool:
        """Take what arrived, process the oldest ready frame (one per call, so that a stop
        request is seen between frames), run the watchdog; True if a frame was processed."""
        self.drain()
        now = self.clock()
        self.pending.sort(key=lambda p: p.stamp_ns)
        done = False
        if self.pending and self._ready(self.pending[0], now):
            p = self.pending.pop(0)
            try:
                self.process(p)
            except Exception as exc:  # the node never raises at run time: it fails safe and says why
                self.fail_safe("internal error", f"node error on a frame ({type(exc).__name__}: {exc}): emergency brake",
                               "frame", p.stamp_ns)
            done = True
            now = self.clock()
        self.watchdog(now)
        return done

    def process(self, p: Pending) -> None:
        """One frame: checks, the layer step, the outputs."""
        where = f"message {p.index} on {self.params.topic('points')}"
        age = p.arrival_s - p.stamp_ns / 1e9
        if age > self.max_age_s:
            return self.fail_safe("points stale", f"LiDAR frame {age:.3f} s old on arrival (> {self.max_age_s:g} s) "
                                  f"on {self.params.topic('points')}: emergency brake", "frame", p.stamp_ns,
                                  self.clock() - p.stamp_ns / 1e9)
        try:
            frame, control, v_ml = self._frame(p, where)
        except ReplayLogError as exc:
            fault, _sep, why = str(exc).partition("|")
            return self.fail_safe(fault if why else "bad input", why or str(exc), "frame", p.stamp_ns)
        result = self.runner.step(frame, control=control)
        self.frames_done += 1
        age_done = self.clock() - p.stamp_ns / 1e9
        if age_done > self.max_age_s:
            return self.fail_safe("points late", f"command ready {age_done:.3f} s after the frame's stamp "
                                  f"(> {self.max_age_s:g} s): emergency brake", "frame", p.stamp_ns, age_done,
                                  self.clock() - p.arrival_s)
        self._publish_result(p, frame, result, v_ml, age_done, self.clock() - p.arrival_s)

    def _frame(self, p: Pending, where: str) -> tuple[ReplayFrame, Control | None, float]:
        missing = [n for n in SIDE_CHANNELS if self.params.required(n) and self._match(n, p.stamp_ns) is None]
        if missing:
            n = missing[0]
            raise ReplayLogError(f"{n} missing|no {n} message within {MATCH_TOLERANCE_S:g} s of the frame's stamp "
                                 f"on {self.params.topic(n)}: emergency brake")
        odom = self._match("odom", p.stamp_ns)
        speed, pose, odom_frame = None, (0.0, 0.0, 0.0), None
        if odom is not None:
            speed, pose = convert.odom_state(odom)
            odom_frame = odom.header.frame_id
        if speed is None:
            raise ReplayLogError(f"odom missing|no odometry for the frame on {self.params.topic('odom')}: emergency brake")
        self.last_speed = speed

        def transform(msg: Any) -> Any:
            fid = msg.header.frame_id
            if fid == self.params["frames.ego"] or fid == "":
                return convert.identity
            if fid == odom_frame:
                return convert.to_ego(pose)
            raise ReplayLogError(f"bad input|{where}: frame_id {fid!r} is neither the ego frame nor the odometry's")

        footprints: list[np.ndarray] = []
        for n in ("objects", "detected_objects"):
            msg = self._match(n, p.stamp_ns)
            if msg is not None:
                footprints += convert.objects_footprints(msg, transform(msg), f"{n} on {self.params.topic(n)}")
        ml = self._match("ml", p.stamp_ns)
        lanes, path = None, None
        if ml is not None:
            footprints += list(ml[0] or ())
            lanes, path = ml[1], ml[2]
        traj = self._match("trajectory", p.stamp_ns)
        if traj is not None:
            where_t = f"trajectory on {self.params.topic('trajectory')}"
            path = convert.trajectory_path(traj, None if odom_frame is None else (odom_frame, pose), where_t) or path
        ctl = self._match("control_in", p.stamp_ns)
        control, v_ml = None, speed
        if ctl is not None:
            control = convert.control_to_layer(ctl, self.params["vehicle.max_accel_mps2"], self.a_brake,
                                               self.params["vehicle.max_steer_rad"])
            v_ml = float(ctl.longitudinal.velocity)
        self.first_stamp_ns = p.stamp_ns if self.first_stamp_ns is None else self.first_stamp_ns
        cloud = pointcloud2_to_cloud(p.msg, where, self.ring_order)
        frame = ReplayFrame(t_s=(p.stamp_ns - self.first_stamp_ns) / 1e9, cloud=cloud, speed_mps=speed,
                            ml_footprints=tuple(footprints), lanes=lanes, where=where, path=path)
        return frame, control, v_ml

    # -- outputs -----------------------------------------------------------------------------

    def _publish(self, name: str, sample: Any) -> None:
        with self._lock:
            self.writers[name].write(sample)
            if name == "control_out":
                self._last_command_s = self.clock()
            if self.recorder is not None:
                self.recorder.write(self.params.topic(name), self.types[name], sample, time.time_ns())

    def guard(self, stop: Any) -> None:
        """The busy-loop guard (a thread): no command for longer than the frame deadline → the
        brake, every control period, until the loop commands again (counted in ``busy_brakes``)."""
        while not stop.wait(self.period_s):
            if self.clock() - self._last_command_s > self.frame_deadline_s:
                self._publish("control_out", self._command(EMERGENCY_BRAKE, 0.0))
                self.busy_brakes += 1

    def _command(self, control: Control, v_ml: float) -> Any:
        return convert.layer_to_control(control, v_ml, self.last_speed, time.time_ns(), self.params["vehicle.max_accel_mps2"],
                                        self.a_brake, self.params["vehicle.max_steer_rad"])

    def _record(self, doc: dict[str, Any], source: str, stamp_ns: int | None) -> None:
        doc = {**doc, "source": source, "stamp_ns": stamp_ns, "frame_index": self.frames_done}
        self._publish("decision", convert.string_msg(json.dumps(doc)))

    def _publish_result(self, p: Pending, frame: ReplayFrame, result: FrameResult, v_ml: float, age_s: float,
                        compute_s: float) -> None:
        ctl = self._match("control_in", p.stamp_ns)
        if ctl is not None and result.control == result.proposed:
            cmd = ctl  # the layer let the ML's command through: forward it as sent
        else:
            cmd = self._command(result.control or EMERGENCY_BRAKE, v_ml)
        self._publish("control_out", cmd)
        self._record({**result.to_dict(), "age_s": round(age_s, 4), "compute_s": round(compute_s, 4)}, "frame", p.stamp_ns)
        self._publish("markers", obstacle_markers(p.stamp_ns, result, self.runner.sensor_xy, self.params["frames.ego"]))
        self.last_frame = FrameStatus(result.fault, result.reason, result.warnings, age_s, self.max_age_s, result.speed_mps,
                                      None if result.speed_cap_mps == float("inf") else result.speed_cap_mps,
                                      result.speed_capped, self.age_budget_s)
        self._diagnostics(self.clock())

    def _diagnostics(self, now: float) -> None:
        self._diag_at = now
        self._publish("diagnostics", diagnostic_array(time.time_ns(), self.monitor, now, self.last_frame))

    def fail_safe(self, fault: str, reason: str, source: str, stamp_ns: int | None, age_s: float | None = None,
                  compute_s: float | None = None) -> None:
        """The brake command (−a_brake, velocity 0) and a decision record naming the fault
        (``age_s``: the frame's age at this command; ``compute_s``: its processing, when judged late)."""
        self._publish("control_out", self._command(EMERGENCY_BRAKE, 0.0))
        t = None if stamp_ns is None or self.first_stamp_ns is None else (stamp_ns - self.first_stamp_ns) / 1e9
        doc = {"t": t, "decision": "brake", "obstacles": 0, "critical": [], "fault": fault, "reason": reason}
        if age_s is not None:
            doc["age_s"] = round(age_s, 4)
        if compute_s is not None:
            doc["compute_s"] = round(compute_s, 4)
        self._record(doc, source, stamp_ns)
        self._diagnostics(self.clock())

    def watchdog(self, now: float) -> None:
        """Every control period: a required input silent or backwards → the fail-safe command
        (its decision record when the set of problems changes); diagnostics at 2 Hz."""
        if now - self._watch_at < self.period_s:
            return
        self._watch_at = now
        problems = tuple(self.monitor.problems(now))
        faults = tuple(f for f, _r in problems)
        if problems:
            fault = problems[0][0]
            if faults != self._last_problems:
                self.fail_safe(fault, "; ".join(r for _f, r in problems) + ": emergency brake", "watchdog", None)
            else:
                self._publish("control_out", self._command(EMERGENCY_BRAKE, 0.0))
        self._last_problems = faults
        if now - self._diag_at >= 0.5:
            self._diagnostics(now)

    def run(self, stop: Any) -> None:
        """Spin until ``stop`` (a threading.Event) is set."""
        from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState, WaitSet

        ws = WaitSet(self.bus.dp)
        conds = [ReadCondition(r, SampleState.Any | ViewState.Any | InstanceState.Any) for r in self.readers.values()]
        for c in conds:
            ws.attach(c)
        guard = threading.Thread(target=self.guard, args=(stop,), name="synsimplex-guard", daemon=True)
        guard.start()
        while not stop.is_set():
            if not self.spin_once():  # nothing to process: sleep until a message or the next watchdog tick
                ws.wait(int(min(self.period_s, 0.05) * 1e9) if not self.pending else 5_000_000)
        guard.join(timeout=5 * self.period_s + 1.0)

    def shutdown(self) -> None:
        """A last brake command, then leave the bus."""
        try:
            self._publish("control_out", self._command(EMERGENCY_BRAKE, 0.0))
            self._record({"t": None, "decision": "brake", "obstacles": 0, "critical": [], "fault": "shutdown",
                          "reason": "node stopping: last command is the emergency brake"}, "shutdown", None)
            for w in self.writers.values():
                try:
                    w.wait_for_acks(500_000_000)
                except Exception:  # a writer without reliable readers: nothing to wait for
                    pass
        finally:
            if self.recorder is not None:
                self.recorder.close()
            self.bus.close()


__all__ = ["SafetyNode", "SIDE_CHANNELS"]
