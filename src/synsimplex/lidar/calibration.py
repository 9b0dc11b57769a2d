"""A :class:`~synsimplex.lidar.sensors.LidarSpec` from the vendor's per-unit calibration
(``synsimplex sensors calibrate FILE``; docs/lidar.md "The unit's own calibration"; issue 18).

h_req(x), d_det and v_max_safe hang on the beam inclinations (docs/detectability.md). A preset's
table is the datasheet's; a unit's beams differ from it (an OS1-128 unit's calibrated table can sit
1.5° off the datasheet's uniform ±22.5° at the ends, a first-generation OS1-64 spans about ±16.6°).
So a guarantee for a vehicle should rest on the table its own sensor reports:

* **Ouster** sensor metadata JSON (what the sensor's HTTP API and the SDK's recordings store):
  ``beam_altitude_angles`` (deg, top first) either at the top level (older firmware) or under
  ``beam_intrinsics``; the ``lidar_mode`` ``"<columns>x<Hz>"`` at the top level or under
  ``config_params``; the product line (``prod_line``, or ``sensor_info.prod_line``) for the name.
* **Velodyne** calibration, either the ROS driver's YAML (``lasers: [{laser_id, vert_correction
  (rad), vert_offset_correction (m), …}]``) or the vendor's ``db.xml`` (``<points_>`` of ``<px>``
  with ``<vertCorrection_>`` in degrees and ``<vertOffsetCorrection_>`` in cm, and the
  ``<enabled_>`` flags): a disabled laser is left out of the table (it will never return).

What a calibration file does not hold is asked for (the mount height above the road) or taken
from the preset of the same beam count and said so in :attr:`CalibratedSpec.assumed`. Per-beam
vertical origin offsets are not modelled by :class:`LidarSpec` (one origin for every beam); the
largest one is reported so the user can judge it (an offset o moves a beam's ground ring by
o / tan(−θ)).
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from synsimplex.lidar.sensors import LidarSpec, SpecError, get_sensor
from synsimplex.validation import is_finite_real

#: the largest calibration file read, bytes (a 128-beam Ouster metadata JSON is ~30 kB, a db.xml
#: ~60 kB)
MAX_CALIBRATION_BYTES = 4 << 20
#: max range by Ouster product line (datasheet, 10 % reflectivity figures rounded down), m
_OUSTER_MAX_RANGE_M = {"os0": 50.0, "os1": 100.0, "os2": 200.0, "osdome": 20.0}
#: the preset whose column count / range stand in for a Velodyne with this many lasers
_VELODYNE_PRESET_BY_LASERS = {16: "vlp16", 32: "hdl32", 64: "hdl64"}

BEAM_TABLE_SOURCE_PREFIX = "unit calibration"


@dataclass(frozen=True)
class CalibratedSpec:
    """A spec built from a calibration file and what was assumed to build it.

    Attributes:
        spec: the sensor spec (its ``beam_table_source`` names the file).
        vendor: ``"ouster"`` or ``"velodyne"``.
        assumed: field -> where its value came from, for each field the file did not give.
        max_vertical_offset_m: largest per-beam vertical origin offset in the file, m (not
            modelled by the spec; 0 when the file has none).
        disabled_lasers: ids of lasers the file marks disabled (left out of the table).
    """

    spec: LidarSpec
    vendor: str
    assumed: dict[str, str]
    max_vertical_offset_m: float
    disabled_lasers: tuple[int, ...]


class CalibrationError(SpecError):
    """A calibration file that cannot be turned into a spec; the message names the file and field."""


def _beams_deg(values: Any, source: str, field: str) -> list[float]:
    if not isinstance(values, (list, tuple)) or len(values) < 2:
        raise CalibrationError(f"{source}: {field} must be a list of at least 2 angles, got {values!r:.80}")
    out = []
    for i, v in enumerate(values):
        if not is_finite_real(v) or abs(float(v)) >= 90.0:
            raise CalibrationError(f"{source}: {field}[{i}] must be a finite angle within ±90°, got {v!r}")
        out.append(float(v))
    if len(set(out)) != len(out):
        raise CalibrationError(f"{source}: {field} has two beams at the same angle")
    return out


def _ouster_mode(data: Mapping[str, Any], source: str) -> tuple[int, float]:
    mode = data.get("lidar_mode", (data.get("config_params") or {}).get("lidar_mode"))
    m = re.fullmatch(r"\s*(\d{3,5})x(\d{1,3})\s*", str(mode)) if mode is not None else None
    if m is None:
        raise CalibrationError(f"{source}: lidar_mode must be '<columns>x<Hz>' (e.g. '1024x10'), got {mode!r}")
    return int(m.group(1)), float(m.group(2))


def spec_from_ouster_metadata(data: Mapping[str, Any], *, mount_height_m: float, source: str = "metadata",
                              name: str | None = None, max_range_m: float | None = None) -> CalibratedSpec:
    """The spec of one Ouster unit from its metadata JSON mapping (module docstring)."""
    if not isinstance(data, Mapping):
        raise CalibrationError(f"{source}: Ouster metadata must be a JSON object, got {type(data).__name__}")
    intr = data.get("beam_intrinsics") if isinstance(data.get("beam_intrinsics"), Mapping) else data
    if "beam_altitude_angles" not in intr:
        raise CalibrationError(f"{source}: missing field 'beam_altitude_angles' (top level or beam_intrinsics)")
    beams = _beams_deg(intr["beam_altitude_angles"], source, "beam_altitude_angles")
    n_cols, hz = _ouster_mode(data, source)
    info = data.get("sensor_info") if isinstance(data.get("sensor_info"), Mapping) else data
    prod = str(info.get("prod_line", "ouster")).strip()
    family = prod.lower().replace("-", "").split("_")[0][:3] if prod.lower().startswith("os") else ""
    assumed: dict[str, str] = {}
    if max_range_m is None:
        if family not in _OUSTER_MAX_RANGE_M:
            raise CalibrationError(f"{source}: unknown product line {prod!r}: give the max range (--max-range)")
        max_range_m = _OUSTER_MAX_RANGE_M[family]
        assumed["max_range_m"] = f"{prod} datasheet range for dark targets ({max_range_m:g} m)"
    serial = str(info.get("prod_sn", info.get("serial_no", ""))).strip()
    spec = LidarSpec(
        name=name or (f"{prod.lower()}-{serial}" if serial else prod.lower()),
        beam_inclinations_rad=tuple(sorted((math.radians(b) for b in beams), reverse=True)),
        n_cols=n_cols, mount_height_m=mount_height_m, max_range_m=float(max_range_m), rotation_hz=hz,
        description=f"{prod} unit {serial or '?'} from its metadata ({len(beams)} beams, mode {n_cols}x{hz:g})",
        beam_table_source=f"{BEAM_TABLE_SOURCE_PREFIX}: {source}",
    )
    return CalibratedSpec(spec=spec, vendor="ouster", assumed=assumed, max_vertical_offset_m=0.0, disabled_lasers=())


def _velodyne_lasers_yaml(data: Mapping[str, Any], source: str) -> list[tuple[int, float, float, bool]]:
    lasers = data.get("lasers")
    if not isinstance(lasers, list) or len(lasers) < 2:
        raise CalibrationError(f"{source}: 'lasers' must be a list of at least 2 laser entries")
    out = []
    for i, las in enumerate(lasers):
        if not isinstance(las, Mapping) or "vert_correction" not in las:
            raise CalibrationError(f"{source}: lasers[{i}] must be a mapping with 'vert_correction' (rad)")
        vc, vo = las["vert_correction"], las.get("vert_offset_correction", 0.0)
        lid = las.get("laser_id", i)
        for fname, v in (("vert_correction", vc), ("vert_offset_correction", vo)):
            if not is_finite_real(v):
                raise CalibrationError(f"{source}: lasers[{i}].{fname} must be a finite number, got {v!r}")
        if not (isinstance(lid, int) and not isinstance(lid, bool) and 0 <= lid < 1024):
            raise CalibrationError(f"{source}: lasers[{i}].laser_id must be an integer in [0, 1024), got {lid!r}")
        out.append((lid, math.degrees(float(vc)), float(vo), True))
    return out


def _xml_float(el: ET.Element, tag: str, source: str, i: int) -> float:
    node = el.find(tag)
    try:
        v = float(node.text) if node is not None and node.text is not None else math.nan
    except ValueError:
        v = math.nan
    if not math.isfinite(v):
        raise CalibrationError(f"{source}: points_ item {i}: {tag} must be a finite number")
    return v


def _velodyne_lasers_dbxml(text: str, source: str) -> list[tuple[int, float, float, bool]]:
    if "<!ENTITY" in text.upper():
        raise CalibrationError(f"{source}: XML entity declarations are not accepted in a calibration file")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise CalibrationError(f"{source}: malformed XML: {exc}") from None
    db = root.find("DB") if root.tag != "DB" else root
    items = db.findall("./points_/item") if db is not None else []
    if len(items) < 2:
        raise CalibrationError(f"{source}: no <DB><points_> laser items (is this a Velodyne db.xml?)")
    enabled = [e.text.strip() != "0" for e in db.findall("./enabled_/item") if e.text is not None]
    out = []
    for i, item in enumerate(items):
        px = item.find("px")
        if px is None:
            raise CalibrationError(f"{source}: points_ item {i} has no <px>")
        lid_el = px.find("id_")
        lid = int(lid_el.text) if lid_el is not None and (lid_el.text or "").strip().isdigit() else i
        vc = _xml_float(px, "vertCorrection_", source, i)
        vo = _xml_float(px, "vertOffsetCorrection_", source, i) / 100.0 if px.find("vertOffsetCorrection_") is not None else 0.0
        out.append((lid, vc, vo, enabled[lid] if lid < len(enabled) else True))
    return out


def spec_from_velodyne_calibration(lasers: list[tuple[int, float, float, bool]], *, mount_height_m: float,
                                   source: str, name: str | None = None, n_cols: int | None = None,
                                   rotation_hz: float = 10.0, max_range_m: float | None = None) -> CalibratedSpec:
    """The spec of one Velodyne unit from its lasers ``(laser_id, vertical angle deg, vertical
    offset m, enabled)``; the column count and range default to the preset with as many lasers."""
    active = [las for las in lasers if las[3]]
    disabled = tuple(sorted(las[0] for las in lasers if not las[3]))
    beams = _beams_deg([las[1] for las in active], source, "vertical corrections of the enabled lasers")
    assumed: dict[str, str] = {}
    preset_name = _VELODYNE_PRESET_BY_LASERS.get(len(lasers))
    preset = get_sensor(preset_name) if preset_name else None
    if n_cols is None:
        if preset is None:
            raise CalibrationError(f"{source}: {len(lasers)} lasers: give the column count (--columns)")
        n_cols = int(round(preset.n_cols * preset.rotation_hz / rotation_hz))
        assumed["n_cols"] = f"preset {preset.name}'s {preset.n_cols} columns at {preset.rotation_hz:g} Hz, scaled to {rotation_hz:g} Hz"
    if max_range_m is None:
        if preset is None:
            raise CalibrationError(f"{source}: {len(lasers)} lasers: give the max range (--max-range)")
        max_range_m = preset.max_range_m
        assumed["max_range_m"] = f"preset {preset.name} ({max_range_m:g} m)"
    spec = LidarSpec(
        name=name or f"velodyne-{len(lasers)}-unit",
        beam_inclinations_rad=tuple(sorted((math.radians(b) for b in beams), reverse=True)),
        n_cols=n_cols, mount_height_m=mount_height_m, max_range_m=float(max_range_m), rotation_hz=rotation_hz,
        description=f"Velodyne unit with {len(lasers)} lasers from {Path(source).name}"
                    + (f" ({len(disabled)} disabled)" if disabled else ""),
        beam_table_source=f"{BEAM_TABLE_SOURCE_PREFIX}: {source}",
    )
    offset = max((abs(las[2]) for las in active), default=0.0)
    return CalibratedSpec(spec=spec, vendor="velodyne", assumed=assumed, max_vertical_offset_m=offset,
                          disabled_lasers=disabled)


def load_calibration(path: str | Path, *, mount_height_m: float, name: str | None = None,
                     n_cols: int | None = None, rotation_hz: float | None = None,
                     max_range_m: float | None = None) -> CalibratedSpec:
    """Read an Ouster metadata JSON, a Velodyne ROS YAML or a Velodyne db.xml (by content) and
    build the unit's spec; :class:`CalibrationError` naming the file and field otherwise."""
    from synsimplex.validation import read_mapping_file

    p = Path(path)
    try:
        size = p.stat().st_size
    except OSError as exc:
        raise CalibrationError(f"cannot read calibration {str(p)!r}: {exc.strerror}") from None
    if size > MAX_CALIBRATION_BYTES:
        raise CalibrationError(f"{p}: {size} bytes is larger than a calibration file ({MAX_CALIBRATION_BYTES} at most)")
    src = str(p)
    if p.suffix.lower() == ".xml":
        try:
            text = p.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise CalibrationError(f"cannot read calibration {src!r}: {exc}") from None
        lasers = _velodyne_lasers_dbxml(text, src)
        return spec_from_velodyne_calibration(lasers, mount_height_m=mount_height_m, source=src, name=name,
                                              n_cols=n_cols, rotation_hz=rotation_hz or 10.0, max_range_m=max_range_m)
    data = read_mapping_file(p, "calibration", error=CalibrationError)
    if isinstance(data, Mapping) and "lasers" in data:
        lasers = _velodyne_lasers_yaml(data, src)
        return spec_from_velodyne_calibration(lasers, mount_height_m=mount_height_m, source=src, name=name,
                                              n_cols=n_cols, rotation_hz=rotation_hz or 10.0, max_range_m=max_range_m)
    if isinstance(data, Mapping) and ("beam_altitude_angles" in data or "beam_intrinsics" in data):
        cal = spec_from_ouster_metadata(data, mount_height_m=mount_height_m, source=src, name=name,
                                        max_range_m=max_range_m)
        if n_cols is not None or rotation_hz is not None:
            cal = CalibratedSpec(spec=cal.spec.with_(n_cols=n_cols or cal.spec.n_cols,
                                                     rotation_hz=rotation_hz or cal.spec.rotation_hz),
                                 vendor=cal.vendor, assumed=cal.assumed, max_vertical_offset_m=0.0, disabled_lasers=())
        return cal
    raise CalibrationError(f"{src}: not a calibration file this tool reads: expected an Ouster metadata JSON "
                           "(beam_altitude_angles), a Velodyne ROS YAML (lasers) or a Velodyne db.xml")


def rests_on_datasheet(spec: LidarSpec) -> bool:
    """True when ``spec``'s beam table is not a unit's own (a preset's datasheet table, or a
    hand-written spec file): the printed guarantee then holds for a unit with exactly that table."""
    return not str(spec.beam_table_source).startswith((BEAM_TABLE_SOURCE_PREFIX, "fitted"))


def basis_note(spec: LidarSpec) -> str:
    """One line saying what the beam table — and so the guarantee — rests on."""
    if rests_on_datasheet(spec):
        return (f"beam table: {spec.beam_table_source} ({spec.name}); a unit's calibrated beams differ: "
                "build its spec with `synsimplex sensors calibrate FILE --mount-height M`")
    return f"beam table: {spec.beam_table_source}"


__all__ = ["BEAM_TABLE_SOURCE_PREFIX", "CalibratedSpec", "CalibrationError", "MAX_CALIBRATION_BYTES", "basis_note",
           "load_calibration", "rests_on_datasheet", "spec_from_ouster_metadata", "spec_from_velodyne_calibration"]
