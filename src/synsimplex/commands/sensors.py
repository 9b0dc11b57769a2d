"""`synsimplex sensors`: list the LiDAR presets; `synsimplex sensors fit SCAN`: derive a spec
from a ring-labelled scan (lidar/sensor_fit.py; docs/replay.md "Your sensor"); `synsimplex sensors
calibrate FILE`: the spec of one unit from the vendor's calibration (lidar/calibration.py;
docs/lidar.md "The unit's own calibration")."""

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
  synsimplex sensors
  synsimplex sensors --json
  synsimplex sensors fit ../shared/data/nuscenes-demo/LIDAR_TOP.pcd.bin --out my-hdl32.json
  synsimplex sensors calibrate os1-metadata.json --mount-height 1.9 --out my-os1.json --compare os1-128
  synsimplex sensors calibrate VLP32.yaml --mount-height 1.8 --rotation-hz 10
  synsimplex detect scan.pcd.bin --sensor my-hdl32.json
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub, "sensors",
        help="list the built-in LiDAR presets, or fit a spec to a scan (sensors fit)",
        description="List the built-in LiDAR presets (beams, columns, mount height, range, rate) with the "
        "source of each beam table. Any command taking --sensor also accepts a YAML/JSON spec file; "
        "`sensors fit SCAN` writes one from a ring-labelled scan.",
        epilog=_EPILOG,
    )
    p.add_argument("--json", action="store_true", help="print the presets as JSON")
    p.set_defaults(handler=_run)
    fit_sub = p.add_subparsers(dest="sensors_command", metavar="fit | calibrate")
    f = add_command(
        fit_sub, "fit",
        help="derive a sensor spec from a ring-labelled scan",
        description="Derive a sensor spec from a ring-labelled scan: the median inclination of each ring's "
        "returns (beam table), the median azimuth step between a ring's returns (columns), the lowest "
        "ring's median road height (mount height, unless --mount-height is given), the largest range "
        "rounded up to 10 m (max range). Prints the spec as JSON (or writes it with --out).",
    )
    f.add_argument("scan", help="ring-labelled point file (.pcd.bin, .pcd with a ring field, (N, 5) .npy)")
    f.add_argument("--format", choices=["kitti", "nuscenes", "pcd", "npy"], help="override the format guessed from the suffix")
    f.add_argument("--name", default="fitted", help="name of the spec (default: fitted)")
    f.add_argument("--mount-height", type=float, metavar="M", help="sensor height above the road, m (default: estimated)")
    f.add_argument("--rotation-hz", type=float, default=10.0, metavar="HZ", help="spin rate, Hz (not in the scan; default 10)")
    f.add_argument("--compare", metavar="SENSOR", help="also print the largest beam difference to this preset or spec (deg)")
    f.add_argument("--out", metavar="SPEC.json", help="write the spec here (loadable with --sensor SPEC.json)")
    f.set_defaults(handler=_run_fit)
    c = add_command(
        fit_sub, "calibrate",
        help="the spec of one sensor unit from the vendor's calibration file",
        description="Build the spec of one sensor unit from the vendor's per-unit calibration: an Ouster "
        "metadata JSON (beam_altitude_angles, lidar_mode), a Velodyne ROS driver YAML (lasers: "
        "vert_correction) or a Velodyne db.xml (vertCorrection_, enabled_). The guarantee then rests on the "
        "unit's own beam table instead of the datasheet's. Fields the file does not hold come from the "
        "options, or from the preset with as many beams (said on stderr).",
    )
    c.add_argument("calibration", help="Ouster metadata .json, Velodyne calibration .yaml or db.xml")
    c.add_argument("--mount-height", type=float, required=True, metavar="M",
                   help="sensor height above the road, m (not in a calibration file)")
    c.add_argument("--name", help="name of the spec (default: product line and serial, or velodyne-N-unit)")
    c.add_argument("--columns", type=int, metavar="N", help="azimuth columns per turn (default: the Ouster lidar_mode, "
                   "or the Velodyne preset with as many lasers scaled to --rotation-hz)")
    c.add_argument("--rotation-hz", type=float, metavar="HZ", help="spin rate, Hz (default: the Ouster lidar_mode, else 10)")
    c.add_argument("--max-range", type=float, metavar="M", help="largest valid range, m (default: by product line / preset)")
    c.add_argument("--compare", metavar="SENSOR", help="also print the largest beam difference to this preset or spec (deg)")
    c.add_argument("--out", metavar="SPEC.json", help="write the spec here (loadable with --sensor SPEC.json)")
    c.set_defaults(handler=_run_calibrate)


def _run(args: argparse.Namespace) -> int:
    from synsimplex.lidar.sensors import get_sensor, preset_names

    specs = [get_sensor(n) for n in preset_names()]
    if args.json:
        print(json.dumps([s.to_dict() for s in specs], indent=1))
        return 0
    from rich.console import Console
    from rich.table import Table

    table = Table(title="LiDAR presets")
    for col in ("name", "beams", "columns", "top°", "bottom°", "mount m", "range m", "Hz", "beam table",
                "description (table source)"):
        table.add_column(col)
    for s in specs:
        table.add_row(
            s.name,
            str(s.n_beams),
            str(s.n_cols),
            f"{math.degrees(s.beam_inclinations_rad[0]):.2f}",
            f"{math.degrees(s.beam_inclinations_rad[-1]):.2f}",
            f"{s.mount_height_m:.3f}",
            f"{s.max_range_m:.0f}",
            f"{s.rotation_hz:g}",
            s.beam_table_source,
            s.description,
        )
    Console(width=160).print(table)
    return 0


def _run_fit(args: argparse.Namespace) -> int:
    import numpy as np

    from synsimplex.lidar.io import PointCloudError, read_points
    from synsimplex.lidar.sensor_fit import fit_spec
    from synsimplex.lidar.sensors import SpecError, get_sensor

    if args.mount_height is not None and not (math.isfinite(args.mount_height) and args.mount_height > 0):
        return fail(f"--mount-height must be a finite height > 0 m, got {args.mount_height!r}")
    if not (math.isfinite(args.rotation_hz) and args.rotation_hz > 0):
        return fail(f"--rotation-hz must be finite and > 0, got {args.rotation_hz!r}")
    try:
        cloud = read_points(args.scan, args.format)
        spec = fit_spec(cloud, name=args.name, mount_height_m=args.mount_height, rotation_hz=args.rotation_hz)
        ref = get_sensor(args.compare) if args.compare else None
    except (PointCloudError, SpecError) as exc:
        return fail(str(exc))
    return _emit(spec, args.out, ref, inputs=(args.scan,))


def _emit(spec, out_path: str | None, ref, inputs: tuple = ()) -> int:
    """Print ``spec`` as JSON or write it to ``out_path`` (never one of ``inputs``, never a device
    node: issue 21); compare its beams with ``ref``."""
    import numpy as np

    text = json.dumps(spec.to_dict(), indent=1)
    if out_path:
        out = Path(out_path)
        try:
            from synsimplex.safe_load import check_output_path

            check_output_path(out, inputs, "--out")
            tmp = out.with_name(out.name + ".tmp")
            tmp.write_text(text + "\n", encoding="utf-8")
            tmp.replace(out)
        except OSError as exc:
            return fail(f"cannot write --out {str(out)!r}: {exc.strerror or exc}")
        print(f"{spec.n_beams} beams, {spec.n_cols} columns, mount {spec.mount_height_m:.3f} m -> {out}", file=sys.stderr)
    else:
        print(text)
    if ref is not None:
        if ref.n_beams != spec.n_beams:
            print(f"compare: {ref.name} has {ref.n_beams} beams, the spec {spec.n_beams}", file=sys.stderr)
        else:
            diff = float(np.degrees(np.abs(spec.inclinations - ref.inclinations)).max())
            print(f"compare: largest beam difference to {ref.name}: {diff:.3f} deg; columns {spec.n_cols} vs {ref.n_cols}",
                  file=sys.stderr)
    return 0


def _run_calibrate(args: argparse.Namespace) -> int:
    from synsimplex.lidar.calibration import load_calibration
    from synsimplex.lidar.sensors import SpecError, get_sensor

    for flag, value, lo in (("--mount-height", args.mount_height, 0.0), ("--rotation-hz", args.rotation_hz, 0.0),
                            ("--max-range", args.max_range, 0.0)):
        if value is not None and not (math.isfinite(value) and value > lo):
            return fail(f"{flag} must be finite and > {lo:g}, got {value!r}")
    if args.columns is not None and not (8 <= args.columns <= 65536):
        return fail(f"--columns must be an integer in [8, 65536], got {args.columns!r}")
    try:
        cal = load_calibration(args.calibration, mount_height_m=args.mount_height, name=args.name, n_cols=args.columns,
                               rotation_hz=args.rotation_hz, max_range_m=args.max_range)
        ref = get_sensor(args.compare) if args.compare else None
    except SpecError as exc:
        return fail(str(exc))
    for field, why in cal.assumed.items():
        print(f"assumed {field}: {why}", file=sys.stderr)
    if cal.disabled_lasers:
        print(f"left out {len(cal.disabled_lasers)} disabled laser(s): {list(cal.disabled_lasers)}", file=sys.stderr)
    if cal.max_vertical_offset_m > 0.0:
        print(f"note: per-beam vertical origin offsets up to {cal.max_vertical_offset_m:.3f} m are not modelled "
              "(one origin for every beam)", file=sys.stderr)
    return _emit(cal.spec, args.out, ref, inputs=(args.calibration,))
