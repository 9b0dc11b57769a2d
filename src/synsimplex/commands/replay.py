"""`synsimplex replay`: the safety layer open-loop over a recorded drive (docs/design.md "Replay of a
recorded drive"; src/synsimplex/replay/; docs/replay.md)."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from synsimplex.commands import fail
from synsimplex.commands._detector_args import add_command

_EPILOG = """\
examples:
  synsimplex replay drive.jsonl --json > decisions.json
  synsimplex replay drive.jsonl --arch ss-m2s --speed 15 --foxglove drive-ss.mcap
  synsimplex replay bag/ --sensor vlp-32c --sensor-to-ego 1.2 0 1.9 0 --speed 10 --foxglove out.mcap

LOG: a JSON Lines log (header line + one line per frame, see docs/replay.md), an .mcap file, a
rosbag2 folder (MCAP or sqlite3 .db3 storage) or a ROS 1 .bag file (sensor_msgs/PointCloud2
frames; nav_msgs/Odometry speed and a JSON ML topic /synsimplex/ml optional). --json prints {"frames": [{"t", "decision", "obstacles",
"critical": [{"distance", "z_min", "z_max", "zone", "covered"}]}], "summary": {"frames", "none",
"throttle_release", "brake"}}. Exit 0, 2 on invalid input (the message names the field and line).
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub, "replay",
        help="run the safety layer open-loop over a recorded drive (JSONL, MCAP, rosbag2)",
        description="Replay a recorded drive through the safety layer, frame by frame, and say what it "
        "would have done (none / throttle release / brake) and why; optionally write a Foxglove MCAP.",
        epilog=_EPILOG,
    )
    p.add_argument("log", help="JSONL log, .mcap file, rosbag2 folder (MCAP or .db3 storage) or ROS 1 .bag")
    p.add_argument("--arch", choices=["ps", "ss-m2s", "ss"], default="ps",
                   help="safety architecture: ps = Perception Simplex, ss-m2s = lanes zone the obstacles, ss = both links (default ps)")
    p.add_argument("--speed", type=float, metavar="V", help="what-if ego speed for every frame, m/s (default: the logged one)")
    p.add_argument("--json", action="store_true", help="print the per-frame decisions and the summary as JSON")
    p.add_argument("--foxglove", metavar="OUT.mcap", help="write a Foxglove MCAP (points, obstacles by zone/coverage, decisions)")
    p.add_argument("--no-progress", action="store_true", help="no progress output on stderr")
    g = p.add_argument_group("MCAP / rosbag2 input (a JSONL log carries these in its header)")
    g.add_argument("--sensor", help="sensor preset or spec file (required for MCAP input)")
    g.add_argument("--sensor-to-ego", type=float, nargs=4, metavar=("X", "Y", "Z", "YAW_DEG"),
                   help="LiDAR pose in the ego frame: position m, yaw deg (default 0 0 0 0)")
    g.add_argument("--vehicle-width", type=float, metavar="M", help="ego width, m (default 2.0)")
    g.add_argument("--vehicle-front", type=float, metavar="M", help="ego origin to front bumper, m (default: 2.4 m ahead of the sensor)")
    g.add_argument("--points-topic", help="PointCloud2 topic (default: the only one)")
    g.add_argument("--odom-topic", help="nav_msgs/Odometry topic for the speed (default: the only one, if any)")
    g.add_argument("--ml-topic", default="/synsimplex/ml", help="JSON topic with ML obstacles/lanes (default /synsimplex/ml)")
    g.add_argument("--ring-order", choices=["bottom_up", "top_down"], default="bottom_up",
                   help="which beam ring 0 is: bottom_up (Velodyne driver, default) or top_down (Ouster driver)")
    p.set_defaults(handler=_run)


def _is_mcap(path: Path) -> bool:
    """An MCAP / rosbag input (a folder, .mcap, .bag or .db3 storage) rather than a JSONL log."""
    return path.is_dir() or path.suffix.lower() in (".mcap", ".bag", ".db3")


def header_from_args(args: argparse.Namespace, source: str = "bus"):
    """The ReplayHeader of the sensor / vehicle options (ReplayLogError naming the option and the
    bound it breaks); shared by ``replay`` (MCAP / bag input), ``node`` and ``play``."""
    from synsimplex.lidar.sensors import SpecError, get_sensor
    from synsimplex.replay.log import ReplayHeader, ReplayLogError, check_vehicle_bounds, parse_sensor_to_ego, parse_vehicle

    try:
        spec = get_sensor(args.sensor)
    except SpecError as exc:
        raise ReplayLogError(f"--sensor: {exc}") from None
    pose_doc = None if args.sensor_to_ego is None else {"xyz": args.sensor_to_ego[:3], "yaw_deg": args.sensor_to_ego[3]}
    pose = parse_sensor_to_ego(pose_doc, "--sensor-to-ego")
    veh_doc = {k: v for k, v in (("width_m", args.vehicle_width), ("front_m", args.vehicle_front)) if v is not None}
    vehicle = parse_vehicle(veh_doc or None, "--vehicle-width/--vehicle-front", pose)
    check_vehicle_bounds(vehicle, pose, spec, "--vehicle-width/--vehicle-front")
    return ReplayHeader(spec=spec, sensor_to_ego=pose, vehicle=vehicle, source=source)


def _open_log(args: argparse.Namespace):
    from synsimplex.replay.jsonl import JsonlLog
    from synsimplex.replay.log import ReplayLogError

    path = Path(args.log)
    if not _is_mcap(path):
        for opt in ("sensor", "sensor_to_ego", "vehicle_width", "vehicle_front", "points_topic", "odom_topic"):
            if getattr(args, opt) is not None:
                raise ReplayLogError(f"--{opt.replace('_', '-')} is for MCAP input; a JSONL log sets it in its header line")
        return JsonlLog(path)
    from synsimplex.replay.mcap_log import McapLog
    from synsimplex.replay.rosbag_log import RosbagLog, is_rosbag

    if path.suffix.lower() == ".db3":  # one storage file of a rosbag2 folder: the folder is the bag
        path = path.parent
    if not args.sensor:
        raise ReplayLogError("--sensor is required for MCAP / rosbag2 input (a preset name or a spec file)")
    header = header_from_args(args, str(path))
    reader = RosbagLog if is_rosbag(path) else McapLog
    return reader(path, header, points_topic=args.points_topic, odom_topic=args.odom_topic, ml_topic=args.ml_topic,
                  ring_order=args.ring_order)


def _check_safe_speed(runner, log: str) -> None:
    """The header's vehicle must leave the layer a positive v_max_safe (the bound on the
    sensor-to-bumper distance that the detectability analysis itself sets: d_det beyond the
    bumper; issue 21) — refused here, naming the field, rather than braking every frame with an
    internal error. The value is cached in the layer: the run reuses it."""
    from synsimplex.errors import Error
    from synsimplex.replay.log import ReplayLogError
    from synsimplex.safe_load import one_line

    try:
        runner.layer.safe_speed(runner.overhang_m)
    except Error as exc:
        raise ReplayLogError(one_line(
            f"{log}: vehicle.front_m (--vehicle-front) puts the front bumper {runner.overhang_m:g} m ahead of the "
            f"sensor: the safety layer has no safe speed there ({exc})", 400)) from None


def _run(args: argparse.Namespace) -> int:
    from synsimplex.replay.log import ReplayLogError
    from synsimplex.replay.progress import FrameProgress
    from synsimplex.replay.runner import ReplayConfig, ReplayRunner, summarize

    if args.speed is not None and not (math.isfinite(args.speed) and args.speed >= 0):
        return fail(f"--speed must be a finite speed >= 0 m/s, got {args.speed!r}")
    from synsimplex.lidar import precompile

    precompile.start()  # a cold cache: the hull kernel compiles beside this process (docs/benchmarks.md)
    writer = None
    try:
        log = _open_log(args)
        runner = ReplayRunner(log.header, ReplayConfig(architecture=args.arch, speed_override_mps=args.speed))
        _check_safe_speed(runner, args.log)
        if args.foxglove:
            from synsimplex.replay.foxglove import FoxgloveWriter
            from synsimplex.safe_load import check_output_path

            # never the recorded drive itself, nor a device node (issue 21): refused before writing
            bag = Path(args.log).parent if Path(args.log).suffix.lower() == ".db3" else None  # a rosbag2 folder
            check_output_path(args.foxglove, (args.log, bag), "--foxglove")

            writer = FoxgloveWriter(args.foxglove, log.header, runner)
        results, warned = [], set()
        with FrameProgress(log.count_frames(), enabled=not args.no_progress) as progress:
            for frame in log:
                result = runner.step(frame)
                results.append(result)
                for w in result.warnings:
                    key = "drops" if "did not enter" in w else "rings"
                    if key not in warned:  # once per kind of warning, not once per frame (--json has them all)
                        warned.add(key)
                        print(f"warning: {w} (first frame with it; --json lists every frame's warnings)", file=sys.stderr)
                if writer is not None:
                    writer.add(result)
                progress.advance()
        if not results:
            raise ReplayLogError(f"{args.log}: the log has no frames")
        if writer is not None:
            writer.close()
            writer = None
    except ReplayLogError as exc:
        return fail(str(exc))
    except OSError as exc:  # the log cannot be read or the --foxglove file cannot be written: name which
        where = str(exc.filename) if exc.filename is not None else args.foxglove or args.log
        what = "write --foxglove" if args.foxglove and where.startswith(str(args.foxglove)) else "read"  # or its .tmp
        return fail(f"cannot {what} {where!r}: {exc.strerror or exc}")
    finally:
        if writer is not None:
            writer.abort()
    summary = summarize(results)
    if args.json:
        print(json.dumps({"frames": [r.to_dict() for r in results], "summary": summary}))
    else:
        _print_table(results, summary, args)
    if args.foxglove:
        print(f"Foxglove MCAP written to {args.foxglove}", file=sys.stderr)
    return 0


def _print_table(results, summary, args) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"replay of {args.log} ({args.arch}{f', what-if {args.speed:g} m/s' if args.speed is not None else ''})")
    for col in ("t s", "speed m/s", "decision", "obstacles", "in braking zone"):
        table.add_column(col)
    # the reason in full, wrapped at word boundaries inside its column (never cut: issue 21)
    table.add_column("why", ratio=1, min_width=30, overflow="fold")
    for r in results:
        crit = r.critical
        unseen = [o for o in crit if not o.covered]
        near = min(unseen or crit, key=lambda o: o.distance_m) if crit else None
        crit = "-" if near is None else (f"{len(unseen)} unseen, {len(crit) - len(unseen)} covered; nearest "
                                         f"{near.distance_m:.1f} m {'covered' if near.covered else f'zone {near.zone}'}")
        table.add_row(f"{r.t_s:.2f}", f"{r.speed_mps:.1f}", r.decision, str(len(r.obstacles)), crit, r.reason)
    console = Console(width=150)
    console.print(table)
    console.print(f"{summary['frames']} frames: none {summary['none']}, throttle release {summary['throttle_release']}, "
                  f"brake {summary['brake']}")
