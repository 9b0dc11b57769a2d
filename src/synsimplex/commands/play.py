"""`synsimplex play LOG`: a recorded drive published on the node's default topics (docs/ros2.md
"Playing a log"; src/synsimplex/ros2/play.py)."""

from __future__ import annotations

import argparse
import math
import signal
import sys
import threading

from synsimplex.commands import fail
from synsimplex.commands._detector_args import add_command

_EPILOG = """\
examples:
  synsimplex play examples/replay/nuscenes-demo.jsonl
  synsimplex play drive.mcap --sensor vlp-32c --rate 0.5 --wait 30
  synsimplex play drive.jsonl --only points          # just the LiDAR (another player for the rest)

Publishes per frame the odometry, the ML objects (PredictedObjects), the ML JSON (lanes), the
planned path (Trajectory, when logged), the ML command and the PointCloud2, all stamped with the
frame's time; waits (bounded, --wait) for subscribers first; exit 0 after the last frame.
"""


def register(sub: argparse._SubParsersAction) -> None:
    from synsimplex.commands.node import add_remap_option, add_sensor_options
    from synsimplex.ros2.play import CHANNELS

    p = add_command(sub, "play", help="publish a recorded drive (JSONL, MCAP, bag) on the node's ROS 2 topics",
                    description="Publish a recorded drive on the safety node's default topics at its recorded rate.",
                    epilog=_EPILOG)
    p.add_argument("log", help="JSONL log, .mcap file, rosbag2 folder or ROS 1 .bag (as `synsimplex replay`)")
    p.add_argument("--rate", type=float, default=1.0, help="playback rate (default 1: the recorded rate); stamps keep the recorded spacing")
    p.add_argument("--wait", type=float, default=10.0, metavar="S", help="wait at most S s for subscribers before the first frame (default 10)")
    p.add_argument("--only", metavar="NAMES", help=f"comma-separated channels to publish (default all: {','.join(CHANNELS)})")
    add_sensor_options(p, required=False)
    add_remap_option(p)
    g = p.add_argument_group("MCAP / rosbag2 input")
    g.add_argument("--points-topic", help="PointCloud2 topic in the log (default: the only one)")
    g.add_argument("--odom-topic", help="nav_msgs/Odometry topic in the log (default: the only one, if any)")
    g.add_argument("--ml-topic", default="/synsimplex/ml", help="JSON ML topic in the log (default /synsimplex/ml)")
    p.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from synsimplex.commands.node import remaps
    from synsimplex.commands.replay import _open_log
    from synsimplex.replay.log import ReplayLogError
    from synsimplex.ros2.bus import Bus
    from synsimplex.ros2.params import ParamsError, load_params
    from synsimplex.ros2.play import CHANNELS, Player

    if not (math.isfinite(args.rate) and args.rate > 0):
        return fail(f"--rate must be > 0, got {args.rate!r}")
    if not (math.isfinite(args.wait) and args.wait >= 0):
        return fail(f"--wait must be >= 0 s, got {args.wait!r}")
    channels = CHANNELS if args.only is None else tuple(c.strip() for c in args.only.split(",") if c.strip())
    unknown = sorted(set(channels) - set(CHANNELS))
    if unknown or not channels:
        return fail(f"--only: unknown channel(s) {unknown}; choose from {list(CHANNELS)}")
    try:
        params = load_params(args.params, remaps(args.remap))
        log = _open_log(args)
        bus = Bus()
    except (ParamsError, ReplayLogError) as exc:
        return fail(str(exc))
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_a: stop.set())
    player = Player(bus, params, log.header, channels)
    missing = player.wait_for_subscribers(args.wait)
    if missing:
        print(f"warning: no subscriber after {args.wait:g} s on {missing}; publishing anyway", file=sys.stderr)
    try:
        n = player.play(iter(log), args.rate, stop)
    except ReplayLogError as exc:
        player.finish(0.5)
        return fail(str(exc))
    player.finish()
    print(f"played {n} frames of {args.log} on ROS_DOMAIN_ID {bus.domain_id}", file=sys.stderr)
    return 0
