"""`synsimplex sensors`: list the LiDAR presets; `synsimplex sensors fit SCAN`: derive a spec
from a ring-labelled scan (lidar/sensor_fit.py; docs/replay.md "Your sensor")."""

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
    fit_sub = p.add_subparsers(dest="sensors_command", metavar="fit")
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


def _run(args: argparse.Namespace) -> int:
    from synsimplex.lidar.sensors import get_sensor, preset_names

    specs = [get_sensor(n) for n in preset_names()]
    if args.json:
        print(json.dumps([s.to_dict() for s in specs], indent=1))
        return 0
    from rich.console import Console
    from rich.table import Table

    table = Table(title="LiDAR presets")
    for col in ("name", "beams", "columns", "top°", "bottom°", "mount m", "range m", "Hz", "description (table source)"):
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
    text = json.dumps(spec.to_dict(), indent=1)
    if args.out:
        out = Path(args.out)
        try:
            from synsimplex.safe_load import check_output_path

            check_output_path(out, (args.scan,), "--out")  # never the scan, never a device node (issue 21)
            tmp = out.with_name(out.name + ".tmp")
            tmp.write_text(text + "\n", encoding="utf-8")
            tmp.replace(out)
        except OSError as exc:
            return fail(f"cannot write --out {str(out)!r}: {exc.strerror}")
        print(f"{spec.n_beams} beams, {spec.n_cols} columns, mount {spec.mount_height_m:.3f} m -> {out}", file=sys.stderr)
    else:
        print(text)
    if ref is not None:
        if ref.n_beams != spec.n_beams:
            print(f"compare: {ref.name} has {ref.n_beams} beams, the scan {spec.n_beams}", file=sys.stderr)
        else:
            diff = float(np.degrees(np.abs(spec.inclinations - ref.inclinations)).max())
            print(f"compare: largest beam difference to {ref.name}: {diff:.3f} deg; columns {spec.n_cols} vs {ref.n_cols}",
                  file=sys.stderr)
    return 0
