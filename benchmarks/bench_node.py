"""Stamp-to-command latency of `synsimplex node` on real DDS (loopback), at 10 Hz (plain script;
docs/ros2.md "Latency").

    .venv/bin/python benchmarks/bench_node.py [--frames N] [--boxes] [--cases nuscenes,hdl64]

For each sensor — the nuScenes sweep (HDL-32E, 34 688 returns; CC BY-NC-SA, non-commercial) and
a simulated 64 × 2048 sensor (hdl64 preset, a street scene) — quiet and beside a CPU hog pinned
to the other core: the node runs as its own process; this script publishes the odometry, an ML
object list (empty, or the 69 nuScenes annotations with --boxes), the ML command and the cloud
every 0.1 s, each stamped with the wall time of publication, and reads the node's decision
records. Prints per case p50 / p99 / max of

* ``command``: the node's own age of the frame when its command was out (now − header.stamp, the
  quantity its ``max_age.points_s`` check uses; queueing behind earlier frames included), over
  every frame, judged or braked on as stale / late,
* ``compute``: from taking the frame off the bus to its command (the layer + the node's work), for
  the frames that went through the layer (judged, or braked on as late),

and how many frames the node failed safe on as stale / late (``max_age.points_s`` = τ's frame age +
detection deadline, as deployed: a frame that misses it is braked on, not judged;
``--detection-deadline S`` declares a longer detector deadline, which the node's default follows). ``--max-age S``
raises it so that every frame is judged (then a node slower than 10 Hz queues: ``command`` grows).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data"
LOOPBACK = ('<CycloneDDS><Domain id="any"><General><Interfaces><NetworkInterface name="lo" /></Interfaces>'
            '<AllowMulticast>spdp</AllowMulticast></General><Discovery><Peers><Peer address="127.0.0.1"/></Peers>'
            '</Discovery></Domain></CycloneDDS>')
CASES = {
    "nuscenes": ["--sensor", "hdl32", "--sensor-to-ego", "0.9437", "0", "1.8402", "-90", "--vehicle-width", "1.73",
                 "--vehicle-front", "3.4"],
    "hdl64": ["--sensor", "hdl64"],
}


def _cloud(case: str, boxes: bool):
    from synsimplex.lidar.io import read_points
    from synsimplex.lidar.raycast import Box, simulate
    from synsimplex.lidar.sensors import get_sensor

    if case == "nuscenes":
        cloud = read_points(SHARED / "nuscenes-demo" / "LIDAR_TOP.pcd.bin")
        ml = []
        if boxes:
            line = json.loads((REPO / "examples" / "replay" / "nuscenes-demo.jsonl").read_text().splitlines()[1])
            from synsimplex.replay.log import box_footprint

            ml = [box_footprint(b, "box", "bench") for b in line["ml"]["obstacles"]]
        return cloud, ml
    spec = get_sensor("hdl64")
    h = spec.mount_height_m
    scene = [Box((12.0, -3.5, -h + 0.8), (4.5, 1.9, 1.6), 0.0), Box((25.0, 3.5, -h + 0.8), (4.5, 1.9, 1.6), 0.1),
             Box((8.0, 6.0, -h + 0.9), (0.6, 0.6, 1.8), 0.0), Box((40.0, 0.0, -h + 1.5), (10.0, 2.5, 3.0), 0.0)]
    return simulate(spec, scene), []


def _percentiles(xs: list[float]) -> str:
    if not xs:
        return "no frames"
    a = np.asarray(xs) * 1e3
    return f"p50 {np.percentile(a, 50):7.1f} ms  p99 {np.percentile(a, 99):7.1f} ms  max {a.max():7.1f} ms"


def run_case(case: str, hog: bool, frames: int, boxes: bool, domain: int, tmp: Path, max_age: float | None,
             detection_deadline: float | None = None) -> dict:
    from synsimplex.ros2 import convert
    from synsimplex.ros2.bus import Bus
    from synsimplex.ros2.cloud import cloud_message
    from synsimplex.ros2.params import load_params

    params = tmp / "bench.param.yaml"
    age = "" if max_age is None else f"    max_age: {{points_s: {max_age}}}\n"
    if detection_deadline is not None:
        age += f"    layer: {{detection_deadline_s: {detection_deadline}}}\n"
    params.write_text("synsimplex_node:\n  ros__parameters:\n    qos: {points_reliable: true}\n" + age
                      + "    sync: {wait_s: 1.0}\n")
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    hog_p = None
    if hog:
        hog_p = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        os.sched_setaffinity(hog_p.pid, {max(os.sched_getaffinity(0))})
    log = tmp / f"node-{case}-{hog}.log"
    node = subprocess.Popen([sys.executable, "-m", "synsimplex", "node", *CASES[case], "--params", str(params)],
                            stderr=log.open("w"), env=env)
    try:
        end = time.monotonic() + 300
        while "node ready" not in log.read_text() and time.monotonic() < end and node.poll() is None:
            time.sleep(0.2)
        os.environ["ROS_DOMAIN_ID"] = str(domain)
        bus = Bus()
        p = load_params(None)
        w = {n: bus.writer(p.topic(n), t) for n, t in (("odom", "nav_msgs/msg/Odometry"),
             ("objects", "autoware_perception_msgs/msg/PredictedObjects"),
             ("control_in", "autoware_control_msgs/msg/Control"), ("points", "sensor_msgs/msg/PointCloud2"))}
        r = bus.reader(p.topic("decision"), "std_msgs/msg/String", depth=1000)
        end = time.monotonic() + 60
        while any(not x.get_matched_subscriptions() for x in w.values()) and time.monotonic() < end:
            time.sleep(0.05)
        cloud, ml = _cloud(case, boxes)
        got: list[tuple[float, dict]] = []
        t_next = time.monotonic()
        for _ in range(frames):
            ns = time.time_ns()
            w["odom"].write(convert.odometry_msg(ns, 10.0))
            w["objects"].write(convert.predicted_objects_msg(ns, ml))
            w["control_in"].write(convert.keep_driving_msg(ns, 10.0))
            w["points"].write(cloud_message(cloud, ns // 10**9, ns % 10**9))
            t_next += 0.1
            while time.monotonic() < t_next:
                got += [(time.time_ns(), json.loads(s.data)) for s in r.take(N=100) if hasattr(s, "data")]
                time.sleep(0.002)
        end = time.monotonic() + 120
        while sum(1 for _t, d in got if d["source"] == "frame") < frames and time.monotonic() < end:
            got += [(time.time_ns(), json.loads(s.data)) for s in r.take(N=100) if hasattr(s, "data")]
            time.sleep(0.01)
        bus.close()
    finally:
        node.terminate()
        node.wait(timeout=60)
        if os.environ.get("BENCH_NODE_LOG"):
            print(log.read_text()[-3000:], file=sys.stderr)
        if hog_p is not None:
            hog_p.kill()
            hog_p.wait()
    recs = [(t, d) for t, d in got if d["source"] == "frame"]
    from synsimplex.lidar.sensors import get_sensor
    from synsimplex.safety import SafetyConfig

    spec = get_sensor(CASES[case][1])
    cfg = SafetyConfig() if detection_deadline is None else SafetyConfig(detection_deadline_s=detection_deadline)
    terms = cfg.latency_terms(spec)
    deadline = max_age if max_age is not None else terms["frame_age_s"] + terms["detection_deadline_s"]
    command = [d["age_s"] for _t, d in recs if "age_s" in d]
    compute = [d["compute_s"] for _t, d in recs if "compute_s" in d]
    failed = sum(1 for _t, d in recs if d["fault"] in ("points stale", "points late"))
    return {"case": case, "hog": hog, "frames": len(recs), "command": command, "compute": compute,
            "deadline_s": deadline, "failed_safe": failed}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--boxes", action="store_true", help="the 69 nuScenes annotations as ML objects")
    ap.add_argument("--cases", default="nuscenes,hdl64")
    ap.add_argument("--no-hog", action="store_true", help="only the quiet runs")
    ap.add_argument("--max-age", type=float, help="the node's max_age.points_s, s (default: τ's frame age + detection deadline)")
    ap.add_argument("--detection-deadline", type=float, help="the node's layer.detection_deadline_s, s (default SafetyConfig's)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        (tmp / "cdds.xml").write_text(LOOPBACK)
        os.environ["CYCLONEDDS_URI"] = (tmp / "cdds.xml").as_uri()
        domain = 200 + os.getpid() % 30
        for case in args.cases.split(","):
            for hog in (False,) if args.no_hog else (False, True):
                res = run_case(case, hog, args.frames, args.boxes, domain, tmp, args.max_age, args.detection_deadline)
                domain += 1
                print(f"{case:9s} {'hog  ' if hog else 'quiet'} {res['frames']:4d} frames | command "
                      f"{_percentiles(res['command'])} | compute {_percentiles(res['compute'])} | failed safe as "
                      f"stale/late (> {res['deadline_s']:.2f} s): {res['failed_safe']}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
