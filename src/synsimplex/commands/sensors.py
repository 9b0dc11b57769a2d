"""`synsimplex sensors`: list the LiDAR presets."""

from __future__ import annotations

import argparse
import json
import math


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sensors",
        help="list the built-in LiDAR presets",
        description="List the built-in LiDAR presets (beams, columns, mount height, range, rate). "
        "Any command taking --sensor also accepts a YAML/JSON spec file.",
    )
    p.add_argument("--json", action="store_true", help="print the presets as JSON")
    p.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from synsimplex.lidar.sensors import get_sensor, preset_names

    specs = [get_sensor(n) for n in preset_names()]
    if args.json:
        print(json.dumps([s.to_dict() for s in specs], indent=1))
        return 0
    from rich.console import Console
    from rich.table import Table

    table = Table(title="LiDAR presets")
    for col in ("name", "beams", "columns", "top°", "bottom°", "mount m", "range m", "Hz", "description"):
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
