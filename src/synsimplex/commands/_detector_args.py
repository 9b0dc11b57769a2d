"""The detector's command-line options and the one :class:`~synsimplex.lidar.pipeline.DetectorConfig`
they make, shared by every command that runs or analyses the detector (``detect``,
``detectability``; docs/design.md "LiDAR safety perception", "Commands").

Also the one shape of a sub-command with an examples epilog (:func:`add_command`), so that every
command's ``--help`` is built the same way.
"""

from __future__ import annotations

import argparse
from typing import Any, Sequence


def add_command(sub: Any, name: str, *, help: str, description: str, epilog: str | None = None) -> argparse.ArgumentParser:
    """A sub-command parser; with ``epilog`` (examples, formats) printed as written (raw text)."""
    extra: dict[str, Any] = {} if epilog is None else {"epilog": epilog, "formatter_class": argparse.RawDescriptionHelpFormatter}
    return sub.add_parser(name, help=help, description=description, **extra)


def add_detector_options(
    parser: argparse.ArgumentParser,
    *,
    methods: Sequence[str] | None = None,
    method_help: str | None = None,
    min_size_flag: str = "--min-cluster",
    min_size_help: str = "smallest obstacle, in returns (default 10)",
    runtime: bool = True,
) -> None:
    """The detector's options: ``--ground-angle`` (deg), ``--ground-method`` (``methods``, the
    first one the default; None = every registered method, lidar/ground_methods.py, with its
    summary as help), ``--beta`` (deg), the minimum cluster size (``min_size_flag``) and,
    with ``runtime`` (a detector that runs), ``--smooth-window`` and ``--max-cluster``. Defaults are
    :class:`~synsimplex.lidar.pipeline.DetectorConfig`'s (10°, 10°, 10 points, window 5, 20000)."""
    parser.add_argument("--ground-angle", type=float, default=10.0, metavar="DEG",
                        help="ground-removal angle threshold, degrees (default 10)")
    from synsimplex.lidar.ground_methods import METHODS, methods_help

    methods = METHODS if methods is None else methods
    parser.add_argument("--ground-method", choices=list(methods), default=methods[0],
                        help=methods_help() if method_help is None else method_help)
    if runtime:
        parser.add_argument("--smooth-window", type=int, default=5, metavar="N",
                            help="Savitzky-Golay window of the smoothed method (odd, default 5)")
    parser.add_argument("--beta", type=float, default=10.0, metavar="DEG",
                        help="depth-clustering angle threshold, degrees (default 10)")
    parser.add_argument(min_size_flag, dest="min_cluster_size", type=int, default=10, metavar="N", help=min_size_help)
    if runtime:
        parser.add_argument("--max-cluster", type=int, default=20000, metavar="N",
                            help="largest obstacle, in returns (default 20000)")


def detector_config_from_args(args: argparse.Namespace, *, min_cluster_size: int | None = None):
    """The :class:`~synsimplex.lidar.pipeline.DetectorConfig` of :func:`add_detector_options`'
    options (``ConfigError`` naming the field on a bad value). ``min_cluster_size`` overrides the
    option (``detectability`` analyses its ``--min-points 0``, VOD's any-cluster model, as 1)."""
    from synsimplex.lidar.pipeline import DetectorConfig

    runtime = {k: getattr(args, a) for k, a in (("smooth_window", "smooth_window"), ("max_cluster_size", "max_cluster"))
               if hasattr(args, a)}
    return DetectorConfig(
        ground_angle_deg=args.ground_angle,
        ground_method=args.ground_method,
        beta_deg=args.beta,
        min_cluster_size=args.min_cluster_size if min_cluster_size is None else min_cluster_size,
        **runtime,
    )
