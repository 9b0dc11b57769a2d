"""Helpers of the live tests: `synsimplex node` / `synsimplex play` as processes on loopback DDS,
and an in-process listener of the node's outputs. Every wait is bounded; processes are killed by
the caller's ``finally``."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

NUSCENES_ARGS = ["--sensor", "hdl32", "--sensor-to-ego", "0.9437", "0", "1.8402", "-90",
                 "--vehicle-width", "1.73", "--vehicle-front", "3.4"]


def params_file(path: Path, **values) -> Path:
    """A ROS 2 parameter file for the node (dotted keys nested)."""
    import yaml

    body: dict = {}
    for key, v in values.items():
        d = body
        *parents, leaf = key.split("__")
        for k in parents:
            d = d.setdefault(k, {})
        d[leaf] = v
    path.write_text(yaml.safe_dump({"synsimplex_node": {"ros__parameters": body}}))
    return path


def start(args: list[str], log: Path) -> subprocess.Popen:
    fh = log.open("w")
    return subprocess.Popen([sys.executable, "-m", "synsimplex", *args], stdout=fh, stderr=subprocess.STDOUT,
                            env=dict(os.environ))


def wait_for_text(log: Path, text: str, proc: subprocess.Popen, timeout_s: float) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if text in log.read_text():
            return
        if proc.poll() is not None:
            raise AssertionError(f"process exited ({proc.returncode}) before {text!r}:\n{log.read_text()}")
        time.sleep(0.2)
    raise AssertionError(f"no {text!r} within {timeout_s} s:\n{log.read_text()}")


def kill(*procs: subprocess.Popen) -> None:
    for p in procs:
        if p is not None and p.poll() is None:
            p.kill()
            p.wait(timeout=30)


class Listener:
    """Collects the node's decision records and control commands (a background thread)."""

    def __init__(self) -> None:
        from synsimplex.ros2.bus import Bus

        self.bus = Bus()
        self.decisions = self.bus.reader("/synsimplex/decision", "std_msgs/msg/String", depth=1000)
        self.controls = self.bus.reader("/synsimplex/control_cmd", "autoware_control_msgs/msg/Control", depth=1000)
        self.diags = self.bus.reader("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", depth=1000)
        self.events: list[tuple[str, object]] = []  # ("decision", dict) / ("control", msg) in arrival order
        self.diagnostics: list = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        from cyclonedds.internal import InvalidSample

        while not self._stop.is_set():
            for s in self.decisions.take(N=100):
                if not isinstance(s, InvalidSample):
                    self.events.append(("decision", json.loads(s.data)))
            for s in self.controls.take(N=100):
                if not isinstance(s, InvalidSample):
                    self.events.append(("control", s))
            for s in self.diags.take(N=100):
                if not isinstance(s, InvalidSample):
                    self.diagnostics.append(s)
            time.sleep(0.01)

    def records(self, source: str | None = None) -> list[dict]:
        return [d for k, d in list(self.events) if k == "decision" and (source is None or d["source"] == source)]

    def wait(self, predicate, timeout_s: float, what: str) -> None:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if predicate():
                return
            time.sleep(0.1)
        raise AssertionError(f"timed out after {timeout_s} s waiting for {what}; records: {self.records()[-5:]}")

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=10)
        self.bus.close()
