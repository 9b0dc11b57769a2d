"""`synsimplex detectability`: the required-height curve, the safe line y ≥ kx + b, d_det and
v_max_safe for a LiDAR (paper §Related Work / Perception Simplex; docs/design.md "Detectability",
"v_max_safe", "Contracts"). See docs/detectability.md.

Defaults (documented there): ground angle 10°, ``verified`` ground removal, width 1.8 m, 10-point
clusters, obstacle of interest h_min = 1.0 m (a low car body; most cars are 1.4–1.5 m tall),
a_brake = 7.0 m/s², latency = LiDAR period + 0.01 s processing/actuation (Perception Simplex), front
overhang 2.4 m. The line's default range is where the envelope stays below 1 m
(:func:`~synsimplex.lidar.detectability.line_range`), e.g. 3.1–29.1 m for the HDL-32E.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from synsimplex.commands import fail
from synsimplex.commands._detector_args import add_detector_options, detector_config_from_args

DEFAULT_H_MIN_M = 1.0
DEFAULT_A_BRAKE = 7.0
DEFAULT_LATENCY_S = 0.01
VOD_REFERENCE_X = (10.0, 74.9)  # comparison range of the Waymo cross-check, m


def _width(text: str) -> float | None:
    if text.lower() in ("none", "column", "one-column"):
        return None
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--width must be metres or 'none', got {text!r}") from None


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "detectability",
        help="required-height curve, safe line y >= kx + b, detection distance and v_max_safe",
        description=(
            "Detectability envelope of the verifiable LiDAR detector for a sensor: h_req(x) (the obstacle "
            "top height above ground that guarantees detection at distance x), the safe line y = kx + b on "
            "or above it over a stated range, the detection distance d_det(h_min) and v_max_safe."
        ),
    )
    p.add_argument("--sensor", required=True, help="preset name (see `synsimplex sensors`) or a YAML/JSON spec file")
    add_detector_options(
        p, min_size_flag="--min-points", min_size_help="minimum cluster size, pixels (10)", runtime=False,
    )
    from synsimplex.safety.config import DEFAULT_OBSTACLE_WIDTH_M

    p.add_argument("--width", type=_width, default=DEFAULT_OBSTACLE_WIDTH_M, metavar="M",
                   help=f"obstacle face width, m (default {DEFAULT_OBSTACLE_WIDTH_M:g}: SafetyConfig.obstacle_width_m), "
                        "or 'none' for VOD's one-column model")
    p.add_argument("--gap", type=float, default=0.0, metavar="M", help="ground clearance of the obstacle bottom, m (default 0.0)")
    p.add_argument("--x-min", type=float, default=None, metavar="M", help="line range start (first ground return)")
    p.add_argument("--x-max", type=float, default=None, metavar="M", help="line range end (where h_req exceeds 1 m)")
    p.add_argument("--pieces", type=int, default=None, metavar="N", help="also fit N piecewise lines over the range")
    p.add_argument("--h-min", type=float, default=DEFAULT_H_MIN_M, metavar="M",
                   help=f"smallest obstacle height of interest for d_det / v_max_safe, m ({DEFAULT_H_MIN_M})")
    p.add_argument("--a-brake", type=float, default=DEFAULT_A_BRAKE, metavar="MPS2",
                   help=f"guaranteed braking deceleration, m/s² ({DEFAULT_A_BRAKE})")
    p.add_argument("--latency", type=float, default=DEFAULT_LATENCY_S, metavar="S",
                   help=f"Perception Simplex's processing + actuation latency, s (default {DEFAULT_LATENCY_S}; the LiDAR "
                        "period is added): only for terms.perception_simplex_latency_model — the printed "
                        "v_max_safe uses the safety layer's latency chain")
    p.add_argument("--overhang", type=float, default=2.4, metavar="M", help="sensor to front bumper, m (2.4)")
    p.add_argument("--mount-height", type=float, default=None, metavar="M", help="override the sensor mount height")
    from synsimplex.safety.config import SafetyConfig

    road = SafetyConfig()
    p.add_argument("--grade-max", type=float, default=road.road_grade_max, metavar="G",
                   help=f"road model: largest absolute grade, Δz/Δρ (default {road.road_grade_max:g}; it lowers a_brake downhill)")
    p.add_argument("--relative-grade-max", type=float, default=road.road_relative_grade_max, metavar="G",
                   help=f"road model: largest road slope relative to the sensor (default {road.road_relative_grade_max:g})")
    p.add_argument("--pitch-tolerance", type=float, default=road.road_pitch_tolerance_deg, metavar="DEG",
                   help=f"road model: sensor mount / vehicle pitch tolerance, degrees (default {road.road_pitch_tolerance_deg:g})")
    p.add_argument("--grade-change-max", type=float, default=road.road_grade_change_max, metavar="G",
                   help="road model: largest slope change at a crest / sag ahead (default min(2 tan gamma, 0.05); 0 = none)")
    p.add_argument("--flat", action="store_true",
                   help="state the guarantee for the flat plane z = -H only (road model off; not what the layer uses)")
    p.add_argument("--curve-step", type=float, default=0.1, metavar="M", help="spacing of the printed curve, m (default 0.1)")
    p.add_argument("--sweep", action="store_true",
                   help="ray-cast a distance x height grid of boxes, run the detector and report misses/tightness")
    p.add_argument("--vod-reference", action="store_true",
                   help="compare with the VOD reference lines stored in the sensor file (waymo-top)")
    p.add_argument("--json", action="store_true", help="print one JSON object (docs/design.md Contracts)")
    p.add_argument("--plot", type=Path, default=None, metavar="PNG",
                   help="plot h_req, the safe line and a ray-cast sweep (detected / missed)")
    p.set_defaults(handler=_run)


def _analysis_kw(args: argparse.Namespace) -> dict[str, Any]:
    """The analysis' keyword arguments: the detector's ``config`` (``--min-points 0``, VOD's
    any-cluster model, is the analysis of 1) and the obstacle's ``gap_m`` and ``width_m``."""
    config = detector_config_from_args(args, min_cluster_size=max(1, args.min_cluster_size))
    return dict(config=config, gap_m=args.gap, width_m=args.width, road=_road(args))


def _road(args: argparse.Namespace) -> Any:
    """The road model of ``--grade-max`` / ``--relative-grade-max`` / ``--pitch-tolerance``
    (SafetyConfig's defaults), or the flat plane with ``--flat``; RoadModelError names the field."""
    from synsimplex.lidar.road_model import RoadModel

    if args.flat:
        return RoadModel.flat()
    return RoadModel(grade_max=args.grade_max, relative_grade_max=args.relative_grade_max,
                     pitch_tolerance_rad=math.radians(args.pitch_tolerance), grade_change_max=args.grade_change_max)


def _finite_or_none(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def sweep_grid(spec, kw: dict[str, Any], x_min: float, x_max: float, n_dist: int = 24, n_height: int = 14):
    """A (distance, height) grid of centred boxes (width ``kw['width_m']`` or 1.8 m), ray-cast and
    detected. Returns (rows, required top heights, detected)."""
    import numpy as np

    from synsimplex.lidar import detectability as D

    width = kw["width_m"] if kw["width_m"] is not None else 1.8
    gap = kw["gap_m"]
    xs = np.linspace(x_min, x_max, n_dist)
    req = D.required_height(spec, xs, **{**kw, "width_m": width})
    finite = req[np.isfinite(req)]
    top_max = max(1.2 * float(finite.max()) if finite.size else 1.5, gap + 0.3)
    tops = np.linspace(gap + 0.05, top_max, n_height)
    rows, reqs = [], []
    for x, r in zip(xs, req):
        for t in tops:
            rows.append((x, 0.0, 2.0, width, t - gap, gap))
            reqs.append(r)
    rows_a, reqs_a = np.array(rows), np.array(reqs)
    found = D.sweep_detection(spec, rows_a, config=kw["config"])
    return rows_a, reqs_a, found


def _sweep_summary(rows, reqs, found) -> dict[str, Any]:
    top = rows[:, 4] + rows[:, 5]
    above = top >= reqs
    below = ~above
    return {
        "obstacles": int(rows.shape[0]),
        "guaranteed": int(above.sum()),
        "guaranteed_missed": int((above & ~found).sum()),
        "below_curve": int(below.sum()),
        "below_curve_detected": int((below & found).sum()),
        "tightness": float((below & found).sum() / below.sum()) if below.any() else None,
    }


def vod_reference_table(spec, sensor_arg: str) -> tuple[list[dict[str, Any]], str]:
    """Compare our lines with the VOD reference lines stored in the sensor's JSON file.

    Returns the rows and a markdown table. Our lines are the LP bounds over
    [first ground return, 74.9 m], compared on 10–74.9 m (body height = top − gap, as VOD)."""
    import numpy as np

    from synsimplex.lidar import detectability as D
    from synsimplex.lidar.pipeline import DetectorConfig

    ref = _reference_data(spec, sensor_arg)
    if ref is None:
        raise ValueError(f"sensor {spec.name!r} has no reference_detectability in its JSON file")
    x = np.arange(VOD_REFERENCE_X[0], VOD_REFERENCE_X[1], 0.005)
    rows: list[dict[str, Any]] = []
    lines = [
        "| case | α | VOD line (k, b) | ours 1-column (k, b) | max abs diff m | ours w=1.8 m, 10 pts (k, b) | max abs diff m "
        "| max h_req − VOD line m |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for case, entries in ref.items():
        if case == "note":
            continue
        if case.startswith("incline"):
            lines.append(f"| {case} | all | — | out of scope (inclined faces not modelled) | | | | |")
            continue
        gap = 0.0 if case == "simple" else float(case.split("_")[1].rstrip("m").replace("p", "."))
        for key, (k_ref, b_ref) in entries.items():
            thr = float(key.split("_")[1].rstrip("deg"))
            ref_y = k_ref * x + b_ref
            out: dict[str, Any] = {"case": case, "alpha_deg": thr, "gap_m": gap, "vod": [k_ref, b_ref]}
            cells = []
            # VOD models the noise-free column scan: compare it with the verified rule
            verified = DetectorConfig(ground_angle_deg=thr, ground_method="verified", min_cluster_size=1)
            for label, w, mp in (("one_column", None, 1), ("w1.8_10pts", 1.8, 10)):
                cfg = DetectorConfig(ground_angle_deg=thr, ground_method="verified", min_cluster_size=mp)
                line = D.safe_line(spec, D.coverage_start(spec, config=cfg), VOD_REFERENCE_X[1], config=cfg,
                                   gap_m=gap, width_m=w)
                diff = float(np.max(np.abs(line.height(x) - gap - ref_y)))
                out[label] = {"k": line.k, "b": line.b - gap, "max_abs_diff_m": diff}
                cells.append(f"{line.k:.5f}, {line.b - gap:.4f} | {diff:.3f}")
            h = D.required_height(spec, x, config=verified, gap_m=gap, width_m=None) - gap
            out["max_h_req_above_vod_m"] = float(np.max(h - ref_y))
            rows.append(out)
            lines.append(
                f"| {case} | {thr:g}° | {k_ref}, {b_ref} | {cells[0]} | {cells[1]} | {out['max_h_req_above_vod_m']:.4f} |"
            )
    return rows, "\n".join(lines)


def _reference_data(spec, sensor_arg: str) -> dict | None:
    from importlib import resources

    path = Path(sensor_arg)
    if path.suffix.lower() == ".json" and path.exists():
        data = json.loads(path.read_text(encoding="utf-8"))
    else:
        res = resources.files("synsimplex.data.sensors").joinpath(f"{spec.name}.json")
        if not res.is_file():
            return None
        data = json.loads(res.read_text(encoding="utf-8"))
    return data.get("reference_detectability")


def _run(args: argparse.Namespace) -> int:
    from synsimplex.lidar import detectability as D
    from synsimplex.lidar.pipeline import ConfigError
    from synsimplex.lidar.sensors import SpecError, get_sensor

    try:
        spec = get_sensor(args.sensor, mount_height_m=args.mount_height)
    except SpecError as exc:
        return fail(str(exc))
    bad = _bad_argument(args)
    if bad:
        return fail(bad)
    from synsimplex.lidar.road_model import RoadModelError

    try:
        kw = _analysis_kw(args)
    except (ConfigError, RoadModelError) as exc:
        return fail(str(exc))
    try:
        line, pieces, speed = _line_and_speed(spec, args, kw)
    except D.DetectabilityError as exc:
        return fail(str(exc))
    xs, hs = _required_height_curve(spec, kw, line, args.curve_step)
    try:
        layer = _safety_layer_speed(spec, args, kw)
        road_terms = _road_terms(spec, args, kw, line)
    except (ValueError, D.DetectabilityError) as exc:
        return fail(str(exc))
    # one v_max_safe per sensor and configuration: the safety layer's (its τ chain and brake ramp)
    terms = dict(layer.terms)
    terms["safety_layer"] = _layer_summary(layer)
    terms["perception_simplex_latency_model"] = _ps_summary(speed)
    terms["road_model"] = road_terms
    speed = layer
    terms["line"] = _line_terms(line, pieces)
    if args.width is not None:
        terms["min_width_1_row_m"] = {f"{x:g}": float(D.min_width(spec, x, 1, args.min_cluster_size))
                                      for x in (10.0, 30.0, 60.0)}
    sweep = None
    if args.sweep or args.plot is not None:
        sweep = sweep_grid(spec, kw, line.x_min_m, line.x_max_m)
        terms["sweep"] = _sweep_summary(*sweep)
    vod_md = None
    if args.vod_reference:
        try:
            vod_rows, vod_md = vod_reference_table(spec, args.sensor)
        except ValueError as exc:
            return fail(str(exc))
        terms["vod_reference"] = vod_rows
    if args.plot is not None:
        from synsimplex.safe_load import check_output_path

        check_output_path(args.plot, (), "--plot")  # never a device node or a folder (issue 21)
        _plot(args.plot, spec, kw, line, pieces, sweep)
    if args.json:
        print(json.dumps(_json_doc(spec, kw, line, speed, terms, xs, hs), allow_nan=False))
        return 0
    _print_summary(spec, kw, line, pieces, speed, terms, xs, hs)
    if vod_md is not None:
        print()
        print(vod_md)
    if args.plot is not None:
        print(f"plot written to {args.plot}")
    return 0


#: finest spacing of the printed required-height curve, m
MIN_CURVE_STEP_M = 0.001


def _bad_argument(args: argparse.Namespace) -> str | None:
    """The message for the first invalid analysis argument, else None."""
    if args.min_cluster_size < 0:
        return f"--min-points must be >= 0, got {args.min_cluster_size}"
    if not (math.isfinite(args.curve_step) and args.curve_step >= MIN_CURVE_STEP_M):
        # checked before the curve is allocated: 1e-9 m asked for 191 GiB
        return f"--curve-step must be >= {MIN_CURVE_STEP_M} m (at most ~10^5 curve points per 100 m), got {args.curve_step}"
    if args.pieces is not None and args.pieces < 1:
        return f"--pieces must be >= 1, got {args.pieces}"
    return None


def _line_and_speed(spec: Any, args: argparse.Namespace, kw: dict[str, Any]) -> tuple:
    """The safe line y >= kx + b, its piecewise refinement (``--pieces``) and v_max_safe
    (docs/detectability.md); DetectabilityError when the sensor cannot support them."""
    from synsimplex.lidar import detectability as D

    line = D.safe_line(spec, args.x_min, args.x_max, **kw)
    pieces = D.safe_lines(spec, line.x_min_m, line.x_max_m, pieces=args.pieces, **kw) if args.pieces else []
    speed = D.v_max_safe(
        spec, args.h_min, args.a_brake, args.latency, front_overhang_m=args.overhang, **kw
    )
    return line, pieces, speed


def _required_height_curve(spec: Any, kw: dict[str, Any], line: Any, step_m: float) -> tuple:
    """Distances xs (m, every ``step_m`` over the line's range) and the required heights hs (m) there."""
    import numpy as np

    from synsimplex.lidar import detectability as D

    n = max(1, int(math.ceil((line.x_max_m - line.x_min_m) / step_m)))
    xs = np.linspace(line.x_min_m, line.x_max_m, n + 1)
    return xs, D.required_height(spec, xs, **kw)


def _line_terms(line: Any, pieces: list) -> dict[str, Any]:
    """The line's gaps to the required-height curve and its pieces, for ``terms["line"]``."""
    return {
        "max_gap_m": line.max_gap_m,
        "mean_gap_m": line.mean_gap_m,
        "pieces": [{"k": p.k, "b": p.b, "x_min": p.x_min_m, "x_max": p.x_max_m} for p in pieces],
    }


def _json_doc(spec: Any, kw: dict[str, Any], line: Any, speed: Any, terms: dict, xs, hs) -> dict[str, Any]:
    """The ``--json`` document: the line, the required-height curve, v_max_safe, the model, the terms."""
    from synsimplex.lidar import detectability as D
    from synsimplex.lidar.calibration import basis_note, rests_on_datasheet

    return {
        "k": line.k,
        "b": line.b,
        "x_min": line.x_min_m,
        "x_max": line.x_max_m,
        "curve": [[round(float(x), 4), _finite_or_none(round(float(h), 5))] for x, h in zip(xs, hs)],
        "v_max_safe": speed.v_max_mps,
        "model": D.noise_road_model(spec, kw["config"].ground_method, kw["road"]),
        "terms": terms,
        # what the beam table (and so every figure above) rests on (issue 18 item 4)
        "beam_table": {"source": spec.beam_table_source, "datasheet": rests_on_datasheet(spec),
                       "note": basis_note(spec)},
    }


def _safety_layer_speed(spec: Any, args: argparse.Namespace, kw: dict) -> Any:
    """v_max_safe as the safety layer computes it (docs/safety.md "Latency chain and brake
    profile"): τ = frame age + detection deadline + control period + actuator dead time (each a
    named term, SafetyConfig defaults), D_b for the brake ramp, with this command's h_min, a_brake,
    overhang and road model — the one v_max_safe this command prints (``--latency`` only feeds the
    Perception Simplex figure, ``terms.perception_simplex_latency_model``)."""
    from synsimplex.safety.config import SafetyConfig
    from synsimplex.safety.envelope import speed_cap

    cfg = SafetyConfig(a_brake_mps2=args.a_brake)
    return speed_cap(spec, args.h_min, cfg.a_brake_mps2, cfg.latency_s(spec), front_overhang_m=args.overhang,
                     include_period=False, ramp_s=cfg.brake_ramp_s, latency_terms=cfg.latency_terms(spec), **kw)


def _layer_summary(layer: Any) -> dict:
    """``terms.safety_layer``: the layer's v_max_safe (= the top-level one) and its chain."""
    keep = ("tau_s", "latency_terms", "brake_ramp_s", "a_brake_mps2", "available_m", "latency_distance_m",
            "ramp_distance_m", "full_decel_distance_m", "braking_distance_m", "stops_during_ramp")
    return {"v_max_safe_mps": layer.v_max_mps, **{k: layer.terms[k] for k in keep}}


def _ps_summary(speed: Any) -> dict:
    """Perception Simplex's own latency model (τ = LiDAR period + ``--latency``, no brake ramp):
    a comparison figure only, not a cap anything enforces."""
    t = speed.terms
    return {"note": "Perception Simplex's tau = LiDAR period + --latency, no brake ramp: for comparison, "
                    "not the cap the safety layer enforces (that is the top-level v_max_safe)",
            "speed_mps": speed.v_max_mps, "tau_s": t["tau_s"], "a_brake_mps2": t["a_brake_mps2"],
            "braking_distance_m": t["braking_distance_m"]}


def _road_terms(spec: Any, args: argparse.Namespace, kw: dict, line: Any) -> dict:
    """The flat and the graded guarantee side by side (docs/detectability.md "Road model"): d_det,
    x_min, the layer's v_max_safe and the safe line for the flat plane and for the road model."""
    from synsimplex.lidar import detectability as D

    out: dict[str, Any] = {"model": kw["road"].to_dict()}
    for label, road in (("flat", D.RoadModel.flat()), ("graded", kw["road"])):
        k = {**kw, "road": road}
        sp = _safety_layer_speed(spec, args, k)
        try:
            ln = line if road == kw["road"] else D.safe_line(spec, args.x_min, args.x_max, **k)
            line_terms: dict[str, Any] = {"k": ln.k, "b": ln.b, "x_min": ln.x_min_m, "x_max": ln.x_max_m}
        except D.DetectabilityError as exc:
            line_terms = {"error": str(exc)}
        out[label] = {"d_det_m": sp.terms["d_det_m"], "x_min_m": sp.terms["x_min_m"],
                      "v_max_safe_mps": sp.v_max_mps, "a_brake_mps2": sp.terms["a_brake_mps2"],
                      "line": line_terms}
    return out


def _print_summary(spec, kw, line, pieces, speed, terms, xs, hs) -> None:
    from rich.console import Console
    from rich.table import Table

    con = Console(width=120)
    w = "one column (VOD)" if kw["width_m"] is None else f"{kw['width_m']:g} m"
    cfg = kw["config"]
    con.print(
        f"[bold]{spec.name}[/bold]: H = {spec.mount_height_m:g} m, {spec.n_beams} beams, {spec.n_cols} columns; "
        f"ground {cfg.ground_method} {cfg.ground_angle_deg:g}°, width {w}, ≥ {cfg.min_cluster_size} points, "
        f"gap {kw['gap_m']:g} m"
    )
    from synsimplex.lidar.calibration import basis_note, rests_on_datasheet
    from synsimplex.lidar.detectability import noise_road_model

    con.print(noise_road_model(spec, cfg.ground_method, kw["road"]))
    con.print(("[yellow]" if rests_on_datasheet(spec) else "") + basis_note(spec), markup=True, highlight=False)
    con.print(
        f"safe line  y = {line.k:.5f}·x + {line.b:.4f}  on [{line.x_min_m:.2f}, {line.x_max_m:.2f}] m "
        f"(guaranteed bound; max gap {line.max_gap_m:.3f} m, mean {line.mean_gap_m:.3f} m)"
    )
    for p in pieces:
        con.print(f"  piece      y = {p.k:.5f}·x + {p.b:.4f}  on [{p.x_min_m:.2f}, {p.x_max_m:.2f}] m")
    t = speed.terms
    con.print(
        f"h_min {t['h_min_m']:g} m → guaranteed within [{t['x_min_m']:.2f}, {t['d_det_m']:.2f}] m; "
        f"v_max_safe = [bold]{speed.v_max_mps:.2f} m/s[/bold] ({speed.v_max_mps * 3.6:.1f} km/h; the safety layer's cap)"
    )
    con.print(
        f"  adjust(d_det) = {t['adjust_d_det_m']:.2f} m − overhang {t['front_overhang_m']:g} m = {t['available_m']:.2f} m; "
        f"τ = {t['tau_s']:.3f} s (frame age {t['lidar_period_s']:.3f} + chain {t['latency_s']:.3f}); "
        f"a = {t['a_brake_mps2']:.3f} m/s² (nominal {t['a_brake_nominal_mps2']:g} less downhill "
        f"{t['downhill_decel_loss_mps2']:.3f}), brake ramp {t['brake_ramp_s']:g} s"
    )
    r = terms["road_model"]
    con.print(
        f"  road: grade ≤ {r['model']['grade_max']:g}, relative slope ≤ ±{r['model']['slope_bound_deg']:.2f}° "
        f"(relative grade {r['model']['relative_grade_max']:g} + pitch {r['model']['pitch_tolerance_deg']:g}°); "
        f"flat plane: d_det {r['flat']['d_det_m']:.2f} m, v {r['flat']['v_max_safe_mps']:.2f} m/s → "
        f"graded: d_det {r['graded']['d_det_m']:.2f} m, v {r['graded']['v_max_safe_mps']:.2f} m/s"
    )
    table = Table(title="h_req(x): top above ground, m")
    table.add_column("x m")
    table.add_column("h_req m")
    table.add_column("line m")
    step = max(1, len(xs) // 10)
    for x, h in list(zip(xs, hs))[::step]:
        table.add_row(f"{x:.1f}", "inf" if not math.isfinite(h) else f"{h:.3f}", f"{line.k * x + line.b:.3f}")
    con.print(table)
    if "sweep" in terms:
        s = terms["sweep"]
        tight = "n/a" if s["tightness"] is None else f"{100 * s['tightness']:.0f}%"
        con.print(
            f"ray-cast sweep: {s['obstacles']} boxes; {s['guaranteed']} on/above h_req, {s['guaranteed_missed']} missed; "
            f"{s['below_curve_detected']}/{s['below_curve']} below the curve still detected ({tight})"
        )


def _plot(path: Path, spec, kw, line, pieces, sweep) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from synsimplex.lidar import detectability as D

    x = np.linspace(line.x_min_m, line.x_max_m, 4000)
    h = D.required_height(spec, x, **kw)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.plot(x, h, color="tab:blue", lw=1.0, label="h_req(x)")
    ax.plot(x, line.height(x), "k--", lw=1.2, label=f"safe line y = {line.k:.4f}x + {line.b:.3f}")
    for i, p in enumerate(pieces):
        xp = np.linspace(p.x_min_m, p.x_max_m, 50)
        ax.plot(xp, p.height(xp), color="tab:orange", lw=1.0, label="piecewise bound" if i == 0 else None)
    if sweep is not None:
        rows, reqs, found = sweep
        top = rows[:, 4] + rows[:, 5]
        ax.scatter(rows[found, 0], top[found], s=12, marker="o", facecolors="none", edgecolors="tab:green",
                   label="ray-cast: detected")
        ax.scatter(rows[~found, 0], top[~found], s=14, marker="x", color="tab:red", label="ray-cast: missed")
    ax.set_xlabel("obstacle distance x (m)")
    ax.set_ylabel("obstacle top above ground (m)")
    w = "one column" if kw["width_m"] is None else f"w = {kw['width_m']:g} m"
    cfg = kw["config"]
    ax.set_title(f"{spec.name}: {cfg.ground_method} {cfg.ground_angle_deg:g}°, {w}, ≥ {cfg.min_cluster_size} points")
    ax.set_xlim(line.x_min_m, line.x_max_m)
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
