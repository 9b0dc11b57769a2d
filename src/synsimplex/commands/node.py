"""`synsimplex node`: the safety layer as a live ROS 2 node over DDS (docs/ros2.md;
src/synsimplex/ros2/)."""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from synsimplex.commands import fail
from synsimplex.commands._detector_args import add_command

_EPILOG = """\
examples:
  synsimplex node --sensor vlp-32c --sensor-to-ego 1.2 0 1.9 0 --vehicle-width 1.9 --vehicle-front 3.7 --arch ss
  ROS_DOMAIN_ID=3 synsimplex node --sensor hdl32 --params node.param.yaml -r control_out:=/control/command/control_cmd

The node subscribes to the LiDAR, the odometry, the ML objects / JSON / planned path / command and
publishes the arbitrated Control, /diagnostics, the decision JSON and markers (docs/ros2.md).
Ctrl-C / SIGTERM: a last brake command, then it leaves the bus; exit 0. Exit 2 on a bad option or
parameter file (the message names the key).

parameters (--params FILE: '{node}: ros__parameters: ...', nested keys as dotted names; default, help):
{params}
"""


def add_sensor_options(p: argparse.ArgumentParser, *, required: bool) -> None:
    """replay's sensor and vehicle options (docs/replay.md "MCAP / rosbag2")."""
    g = p.add_argument_group("sensor and vehicle (as `synsimplex replay`)")
    g.add_argument("--sensor", required=required, help="sensor preset or spec file")
    g.add_argument("--sensor-to-ego", type=float, nargs=4, metavar=("X", "Y", "Z", "YAW_DEG"),
                   help="LiDAR pose in the ego frame: position m, yaw deg (default 0 0 0 0)")
    g.add_argument("--vehicle-width", type=float, metavar="M", help="ego width, m (default 2.0)")
    g.add_argument("--vehicle-front", type=float, metavar="M", help="ego origin to front bumper, m (default: 2.4 m ahead of the sensor)")
    g.add_argument("--ring-order", choices=["bottom_up", "top_down"], default="bottom_up",
                   help="which beam ring 0 is: bottom_up (Velodyne driver, default) or top_down (Ouster driver)")


def header_from_args(args: argparse.Namespace, source: str = "bus"):
    """The ReplayHeader of the sensor / vehicle options: ``replay``'s (commands/replay.py), with
    its vehicle bounds (issue 21)."""
    from synsimplex.commands.replay import header_from_args as _header

    return _header(args, source)


def remaps(values: list[str] | None) -> dict[str, str]:
    """``NAME:=TOPIC`` (an input / output name, or a default topic) → ``{"topics.NAME": TOPIC}``."""
    from synsimplex.ros2.params import INPUTS, OUTPUTS, ParamsError

    by_topic = {t: n for n, t, _ty in (*INPUTS, *OUTPUTS)}
    names = {n for n, _t, _ty in (*INPUTS, *OUTPUTS)}
    out = {}
    for item in values or ():
        src, sep, dst = item.partition(":=")
        name = src if src in names else by_topic.get(src)
        if not sep or name is None:
            raise ParamsError(f"--remap {item!r}: expected NAME:=TOPIC with NAME one of {sorted(names)} or a default topic")
        out[f"topics.{name}"] = dst
    return out


def add_remap_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("-r", "--remap", action="append", metavar="NAME:=TOPIC",
                   help="remap a topic (NAME = input/output name or its default topic); repeatable")
    p.add_argument("--params", metavar="FILE", help="ROS 2 parameter file (see below)")


def register(sub: argparse._SubParsersAction) -> None:
    from synsimplex.ros2.params import NODE_NAME, params_help

    p = add_command(
        sub, "node", help="run the safety layer live as a ROS 2 node over DDS (Autoware's interfaces)",
        description="The safety layer as a live ROS 2 node (Cyclone DDS; no ROS installation): LiDAR, odometry and the "
        "ML stack's outputs in, the arbitrated Autoware Control, diagnostics and decisions out.",
        epilog=_EPILOG.replace("{node}", NODE_NAME).replace("{params}", params_help()),
    )
    p.add_argument("--arch", choices=["ps", "ss-m2s", "ss"], default="ps", help="safety architecture (default ps)")
    add_sensor_options(p, required=True)
    add_remap_option(p)
    p.add_argument("--record", metavar="OUT.mcap", help="record inputs and outputs to MCAP (ROS 2 profile)")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds of wall time (default: run until stopped)")
    p.set_defaults(handler=_run)


def _warm_up(header, arch: str) -> None:
    """One throw-away step on a simulated frame: the kernels compile before the first real frame."""
    import numpy as np

    from synsimplex.lidar.raycast import Box, simulate
    from synsimplex.replay.log import ReplayFrame
    from synsimplex.replay.runner import ReplayConfig, ReplayRunner

    spec = header.spec
    cloud = simulate(spec, [Box((8.0, 0.0, -spec.mount_height_m + 0.8), (1.0, 1.0, 1.6), 0.0)])
    box = np.array([[8.5, 0.5], [7.5, 0.5], [7.5, -0.5], [8.5, -0.5]]) + np.asarray(header.sensor_to_ego.xyz[:2])
    runner = ReplayRunner(header, ReplayConfig(architecture=arch))
    runner.step(ReplayFrame(t_s=0.0, cloud=cloud, speed_mps=5.0, ml_footprints=(box,), lanes=None, where="warm-up"))


def _run(args: argparse.Namespace) -> int:
    from synsimplex.replay.log import ReplayLogError
    from synsimplex.ros2.bus import Bus
    from synsimplex.ros2.node import SafetyNode
    from synsimplex.ros2.params import ParamsError, load_params

    try:
        overrides = remaps(args.remap)
        if args.record:
            overrides["record"] = args.record
        params = load_params(args.params, overrides)
        header = header_from_args(args)
        if args.duration is not None and not args.duration > 0:
            raise ParamsError(f"--duration must be > 0 s, got {args.duration!r}")
        bus = Bus()
    except (ParamsError, ReplayLogError) as exc:
        return fail(str(exc))
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_a: stop.set())
    _warm_up(header, args.arch)
    node = SafetyNode(header, args.arch, params, bus, ring_order=args.ring_order)
    print(f"synsimplex node ready on ROS_DOMAIN_ID {bus.domain_id} ({args.arch}; LiDAR {params.topic('points')})",
          file=sys.stderr, flush=True)
    if args.duration is not None:
        threading.Timer(args.duration, stop.set).start()
    try:
        node.run(stop)
    finally:
        node.shutdown()
    print(f"synsimplex node stopped after {node.frames_done} frames", file=sys.stderr)
    return 0
