"""LiDAR sensor specifications and presets.

A :class:`LidarSpec` fixes the beam geometry that both the range-image projection and the
detectability analysis (VOD, paper §Related Work / Perception Simplex) are derived from:
the beam inclinations (rad, sorted from the highest beam down, so row 0 of a range image is
the top beam), the number of azimuth columns over 360°, the mount height above flat ground
(m), the maximum range (m) and the rotation rate (Hz).

Presets use the real inclination tables where they are public (nuScenes/HDL-32E, Waymo TOP,
the Perception Simplex 32-beam table, Velodyne VLP-32C, Hesai Pandar64; Ouster OS1 beams are
uniformly spaced by design), not uniform approximations (a known pitfall of the C++
depth_clustering presets). Each table's source is cited in its data file or factory. Custom
specs load from YAML or JSON with the same field names; :func:`fit_spec` derives one from a
ring-labelled scan (``synsimplex sensors fit``).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
from synsimplex.errors import Error
from synsimplex.validation import is_finite_real, is_integer, is_real


class SpecError(Error, ValueError):
    """A sensor specification is invalid; the message names the field and the value."""


@dataclass(frozen=True)
class LidarSpec:
    """Geometry of a spinning multi-beam LiDAR.

    Attributes:
        name: preset or user name.
        beam_inclinations_rad: elevation of every beam (rad, +up), strictly decreasing
            (index 0 = highest beam = range-image row 0).
        n_cols: azimuth columns over 360° (the range image width).
        mount_height_m: sensor height above the (flat) ground plane, m.
        max_range_m: largest valid range, m; farther returns are dropped and counted.
        min_range_m: smallest valid range, m (returns from the ego body are dropped).
        rotation_hz: spin rate, Hz (one full sweep per 1/rotation_hz s).
        description: where the numbers come from.
        beam_table_source: what the beam table is: ``"datasheet"`` (a preset), ``"spec file"``
            (a hand-written spec), ``"unit calibration: FILE"`` (``sensors calibrate``, the unit's
            own table) or ``"fitted from scan: FILE"`` (``sensors fit``); the guarantee printed for
            a datasheet table holds for a unit with exactly that table (lidar/calibration.py).
    """

    name: str
    beam_inclinations_rad: tuple[float, ...]
    n_cols: int
    mount_height_m: float
    max_range_m: float
    min_range_m: float = 0.5
    rotation_hz: float = 10.0
    description: str = ""
    beam_table_source: str = "datasheet"

    def __post_init__(self) -> None:
        beams = tuple(float(b) for b in self.beam_inclinations_rad)
        object.__setattr__(self, "beam_inclinations_rad", beams)
        _validate(self)

    # --- derived geometry -------------------------------------------------------------
    @property
    def n_beams(self) -> int:
        """Number of beams (range-image rows)."""
        return len(self.beam_inclinations_rad)

    @property
    def inclinations(self) -> np.ndarray:
        """Beam inclinations as a float64 array (rad), row order (top beam first)."""
        return np.asarray(self.beam_inclinations_rad, dtype=np.float64)

    @property
    def azimuth_resolution_rad(self) -> float:
        """Angular width of one range-image column, rad."""
        return 2.0 * math.pi / self.n_cols

    @property
    def period_s(self) -> float:
        """Time for one full sweep, s."""
        return 1.0 / self.rotation_hz

    @property
    def shape(self) -> tuple[int, int]:
        """Range-image shape (rows, cols)."""
        return (self.n_beams, self.n_cols)

    def with_mount_height(self, mount_height_m: float) -> "LidarSpec":
        """Copy with another mount height (m)."""
        return replace(self, mount_height_m=float(mount_height_m))

    def with_(self, **changes: Any) -> "LidarSpec":
        """Copy with changed fields (validated again)."""
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form, loadable again with :func:`spec_from_mapping`."""
        return {
            "name": self.name,
            "beam_inclinations_deg": [math.degrees(b) for b in self.beam_inclinations_rad],
            "n_cols": self.n_cols,
            "mount_height_m": self.mount_height_m,
            "max_range_m": self.max_range_m,
            "min_range_m": self.min_range_m,
            "rotation_hz": self.rotation_hz,
            "description": self.description,
            "beam_table_source": self.beam_table_source,
        }


def _finite_positive(name: str, value: Any, *, allow_zero: bool = False) -> None:
    if not is_real(value):
        raise SpecError(f"LidarSpec.{name} must be a number, got {value!r}")
    if not math.isfinite(float(value)) or (value < 0 if allow_zero else value <= 0):
        bound = ">= 0" if allow_zero else "> 0"
        raise SpecError(f"LidarSpec.{name} must be finite and {bound}, got {value!r}")


#: size bounds of a spec (a real sensor: ≤ 128 beams, ≤ 4,500 columns per turn), so that a typo
#: cannot make the range image exhaust memory
MAX_BEAMS = 1024
MAX_COLS = 65536
MAX_CELLS = 1 << 22


def _validate(spec: LidarSpec) -> None:
    beams = spec.beam_inclinations_rad
    if len(beams) < 2:
        raise SpecError(f"LidarSpec.beam_inclinations_rad needs at least 2 beams, got {len(beams)}")
    for i, b in enumerate(beams):
        if not math.isfinite(b) or abs(b) >= math.pi / 2:
            raise SpecError(f"LidarSpec.beam_inclinations_rad[{i}] must be finite and within ±90°, got {b!r}")
    for i in range(1, len(beams)):
        if beams[i] == beams[i - 1]:
            raise SpecError(
                f"LidarSpec.beam_inclinations_rad has a duplicate beam at index {i}: {beams[i]!r} rad"
            )
        if beams[i] > beams[i - 1]:
            raise SpecError(
                "LidarSpec.beam_inclinations_rad must be sorted from the highest beam down; "
                f"index {i} ({beams[i]!r}) is above index {i - 1} ({beams[i - 1]!r})"
            )
    if not is_integer(spec.n_cols) or spec.n_cols < 8:
        raise SpecError(f"LidarSpec.n_cols must be an integer >= 8, got {spec.n_cols!r}")
    if spec.n_cols > MAX_COLS or len(beams) > MAX_BEAMS or len(beams) * spec.n_cols > MAX_CELLS:
        # checked before any range image is allocated (a typo like n_cols: 1e9 would exhaust memory)
        raise SpecError(
            f"LidarSpec of {len(beams)} beams x n_cols {spec.n_cols!r} is too large: at most {MAX_BEAMS} beams, "
            f"{MAX_COLS} columns and {MAX_CELLS} cells (range-image pixels)")
    _finite_positive("mount_height_m", spec.mount_height_m, allow_zero=True)
    _finite_positive("max_range_m", spec.max_range_m)
    _finite_positive("min_range_m", spec.min_range_m, allow_zero=True)
    _finite_positive("rotation_hz", spec.rotation_hz)
    if spec.min_range_m >= spec.max_range_m:
        raise SpecError(
            f"LidarSpec.min_range_m ({spec.min_range_m!r}) must be below max_range_m ({spec.max_range_m!r})"
        )
    if not isinstance(spec.name, str) or not spec.name:
        raise SpecError(f"LidarSpec.name must be a non-empty string, got {spec.name!r}")
    if not isinstance(spec.beam_table_source, str) or not spec.beam_table_source:
        raise SpecError(f"LidarSpec.beam_table_source must be a non-empty string, got {spec.beam_table_source!r}")


def _sorted_desc(values: Sequence[float], field_name: str) -> tuple[float, ...]:
    """Sort a beam table top-down; duplicates are an error (two beams cannot share a row)."""
    arr = [float(v) for v in values]
    out = sorted(arr, reverse=True)
    for i in range(1, len(out)):
        if out[i] == out[i - 1]:
            raise SpecError(f"{field_name} has a duplicate beam: {out[i]!r}")
    return tuple(out)


def _data_json(name: str) -> dict[str, Any]:
    text = resources.files("synsimplex.data.sensors").joinpath(name).read_text(encoding="utf-8")
    return json.loads(text)


# --- presets ------------------------------------------------------------------------------
def _radians(degs: Sequence[float]) -> tuple[float, ...]:
    return tuple(math.radians(d) for d in degs)


def _evenly_spaced_deg(top_deg: float, span_deg: float, n_beams: int) -> list[float]:
    """``n_beams`` inclinations (deg, top beam first) evenly spaced from ``top_deg`` down over ``span_deg``."""
    return [top_deg - i * (span_deg / (n_beams - 1)) for i in range(n_beams)]


def _hdl64() -> LidarSpec:
    # KITTI's Velodyne HDL-64E: upper block 32 beams from +2.0° at 1/3° spacing,
    # lower block 32 beams from -8.83° at 1/2° spacing (the datasheet layout).
    upper = [2.0 - i / 3.0 for i in range(32)]
    lower = [-8.83 - 0.5 * i for i in range(32)]
    return LidarSpec(name="hdl64", beam_inclinations_rad=_radians(upper + lower), n_cols=2048, mount_height_m=1.73,
                     max_range_m=120.0, description="Velodyne HDL-64E as mounted on the KITTI car (1.73 m); 2048 azimuth columns")


def _waymo_top() -> LidarSpec:
    data = _data_json("waymo-top.json")
    beams = _sorted_desc(data["beam_inclinations_rad"], "waymo-top.json beam_inclinations_rad")
    return LidarSpec(name="waymo-top", beam_inclinations_rad=beams, n_cols=2650, mount_height_m=float(data["mount_height_m"]),
                     max_range_m=float(data["max_range_m"]),
                     description="Waymo Open Dataset TOP LiDAR (66 beams as listed by the VOD evaluation; 2650 columns, 2.184 m)")


def _apollo32() -> LidarSpec:
    data = _data_json("apollo-lgsvl-32.json")
    beams = _sorted_desc(_radians(data["beam_inclinations_deg"]), "apollo-lgsvl-32.json beam_inclinations_deg")
    return LidarSpec(name="apollo-32", beam_inclinations_rad=beams, n_cols=int(data["horizontal_steps"]), mount_height_m=1.84,
                     max_range_m=100.0,
                     description="Perception Simplex 32-beam configuration (Apollo 5.0 + LGSVL; HDL-32E table, 360 columns)")


def _table_preset(file_name: str) -> LidarSpec:
    """A preset whose published beam table (and its citation, field ``source``) is a data file."""
    data = _data_json(file_name)
    # the files list beams in the manufacturer's laser-ID order, as published; rows are top-down
    rows = sorted(data["beam_inclinations_deg"], reverse=True)
    spec = spec_from_mapping({**data, "beam_inclinations_deg": rows}, source=file_name)
    return spec.with_(description=f"{data['description']} Table: {data['source']}")


def _vlp32c() -> LidarSpec:
    return _table_preset("velodyne-vlp32c.json")


def _pandar64() -> LidarSpec:
    return _table_preset("hesai-pandar64.json")


#: presets whose beams are evenly spaced by design: their LidarSpec fields, the beams as
#: ``even_beams_deg`` = (top beam deg, span deg, number of beams) (:func:`_evenly_spaced_deg`)
_EVENLY_SPACED_PRESETS: dict[str, dict[str, Any]] = {
    # nuScenes LIDAR_TOP, Velodyne HDL-32E: +10.67° ... -30.67° at 4/3° spacing, 20 Hz, ~1084 returns per ring per sweep
    "hdl32": {"even_beams_deg": (10.67, 41.34, 32), "n_cols": 1084, "mount_height_m": 1.84, "max_range_m": 100.0,
              "min_range_m": 1.0, "rotation_hz": 20.0,
              "description": "Velodyne HDL-32E as on the nuScenes car (LIDAR_TOP, 1.84 m, 20 Hz); 1084 columns"},
    "vlp16": {"even_beams_deg": (15.0, 30.0, 16), "n_cols": 1800, "mount_height_m": 1.73, "max_range_m": 100.0,
              "description": "Velodyne VLP-16 (±15°, 2°), 0.2° azimuth at 10 Hz; mount height 1.73 m (KITTI-like)"},
    # CARLA leaderboard LiDAR: 64 channels, upper_fov 10°, lower_fov -30° (uniform, as CARLA spaces channels
    # evenly), range 85 m, 10 Hz; 600k points/s -> ~938 per channel per turn
    "carla-64": {"even_beams_deg": (10.0, 40.0, 64), "n_cols": 938, "mount_height_m": 2.5, "max_range_m": 85.0,
                 "description": "CARLA leaderboard LiDAR (64 ch, +10°..-30°, 85 m, 10 Hz) at the TransFuser++ mount (2.5 m)"},
    # Ouster OS1 (Rev 7) datasheet: vertical field of view 45° (+22.5° .. -22.5°) with uniform beam spacing;
    # 512 / 1024 / 2048 columns at 10 Hz (1024 x 10 is the factory default mode); range up to 200 m for bright
    # targets, 100 m used here (a conservative figure for dark ones)
    **{f"os1-{n}": {"even_beams_deg": (22.5, 45.0, n), "n_cols": 1024, "mount_height_m": 1.73, "max_range_m": 100.0,
                    "min_range_m": 0.5,
                    "description": f"Ouster OS1-{n} (Rev 7 datasheet: uniform beams over +22.5°..-22.5°), 1024 columns "
                                   "at 10 Hz; mount height 1.73 m (KITTI-like default; set --mount-height)"}
       for n in (64, 128)},
}


def _evenly_spaced_preset(name: str) -> LidarSpec:
    """The preset ``name`` of :data:`_EVENLY_SPACED_PRESETS`."""
    fields = dict(_EVENLY_SPACED_PRESETS[name])
    beams = _radians(_evenly_spaced_deg(*fields.pop("even_beams_deg")))
    return LidarSpec(name=name, beam_inclinations_rad=beams, **fields)


_PRESET_FACTORIES = {
    "hdl64": _hdl64,
    "hdl32": lambda: _evenly_spaced_preset("hdl32"),
    "vlp16": lambda: _evenly_spaced_preset("vlp16"),
    "vlp-32c": _vlp32c,
    "os1-64": lambda: _evenly_spaced_preset("os1-64"),
    "os1-128": lambda: _evenly_spaced_preset("os1-128"),
    "pandar64": _pandar64,
    "waymo-top": _waymo_top,
    "carla-64": lambda: _evenly_spaced_preset("carla-64"),
    "apollo-32": _apollo32,
}
_CACHE: dict[str, LidarSpec] = {}


@lru_cache(maxsize=64)
def horizontal_range_limits(spec: LidarSpec) -> tuple[np.ndarray, np.ndarray]:
    """Per beam (row order), the least and the largest float64 horizontal range ρ ≥ 0 (m) whose
    slant range ``ρ / cos β`` (numpy's correctly rounded division) is ≥ ``min_range_m`` / ≤
    ``max_range_m`` (the detectability analysis's face test, lidar/column_model.py). The division is monotone
    in ρ, so ``lo ≤ ρ ≤ hi`` is exactly ``min_range_m ≤ ρ / cos β ≤ max_range_m``; found from
    ``limit · cos β`` by stepping one ulp at a time (a few steps: the product is within ulps)."""
    cosb = np.cos(spec.inclinations)
    lo, hi = _ulp_edge(float(spec.min_range_m), cosb, True), _ulp_edge(float(spec.max_range_m), cosb, False)
    lo.setflags(write=False)
    hi.setflags(write=False)
    return lo, hi


def _ulp_edge(limit: float, cosb: np.ndarray, least: bool) -> np.ndarray:
    """least: the smallest ρ with ρ / cos β ≥ limit; else the largest ρ with ρ / cos β ≤ limit."""
    inside = (lambda v: v / cosb >= limit) if least else (lambda v: v / cosb <= limit)
    x, out = limit * cosb, (-np.inf if least else np.inf)
    for _ in range(64):  # step to the edge from whichever side x starts on, one ulp at a time
        ok, out_step = inside(x), np.nextafter(x, out)
        grow, shrink = ok & inside(out_step), ~ok  # inside one ulp further out / outside
        if not (grow.any() or shrink.any()):
            return x
        x = np.where(grow, out_step, np.where(shrink, np.nextafter(x, -out), x))
    raise AssertionError("slant-range edge not found within 64 ulps")  # pragma: no cover


def preset_names() -> list[str]:
    """Names of the built-in presets."""
    return list(_PRESET_FACTORIES)


def get_sensor(name_or_path: str | Path, *, mount_height_m: float | None = None) -> LidarSpec:
    """Return a preset by name, or load a YAML/JSON spec file by path.

    Raises :class:`SpecError` naming the unknown sensor and listing the presets.
    """
    key = str(name_or_path)
    if key in _PRESET_FACTORIES:
        if key not in _CACHE:
            _CACHE[key] = _PRESET_FACTORIES[key]()
        spec = _CACHE[key]
    elif Path(key).suffix.lower() in (".yaml", ".yml", ".json") and Path(key).exists():
        spec = load_spec(key)
    else:
        raise SpecError(f"unknown sensor {key!r}: use one of {', '.join(preset_names())} or a YAML/JSON spec file")
    if mount_height_m is not None:
        spec = spec.with_mount_height(mount_height_m)
    return spec


_KNOWN_FIELDS = {
    "name",
    "beam_inclinations_deg",
    "beam_inclinations_rad",
    "n_cols",
    "horizontal_steps",
    "azimuth_resolution_deg",
    "mount_height_m",
    "max_range_m",
    "min_range_m",
    "rotation_hz",
    "description",
    "beam_table_source",
}


def _spec_beams(data: Mapping[str, Any], source: str) -> tuple[float, ...]:
    """The beam inclinations (rad, top beam first) of a spec mapping: ``beam_inclinations_deg``
    or ``beam_inclinations_rad``, finite and strictly monotonic (either order)."""
    if "beam_inclinations_deg" in data:
        raw, unit = data["beam_inclinations_deg"], "deg"
    elif "beam_inclinations_rad" in data:
        raw, unit = data["beam_inclinations_rad"], "rad"
    else:
        raise SpecError(f"{source}: missing field 'beam_inclinations_deg' (or 'beam_inclinations_rad')")
    fname = f"beam_inclinations_{unit}"
    if not isinstance(raw, (list, tuple)) or not raw:
        raise SpecError(f"{source}: {fname} must be a non-empty list, got {raw!r}")
    vals: list[float] = []
    for i, v in enumerate(raw):
        if not is_finite_real(v):
            raise SpecError(f"{source}: {fname}[{i}] must be a finite number, got {v!r}")
        vals.append(math.radians(v) if unit == "deg" else float(v))
    diffs = np.diff(vals)
    if np.any(diffs == 0):
        i = int(np.flatnonzero(diffs == 0)[0]) + 1
        raise SpecError(f"{source}: {fname} has a duplicate beam at index {i}: {raw[i]!r}")
    if not (np.all(diffs < 0) or np.all(diffs > 0)):
        i = int(np.flatnonzero(np.sign(diffs) != np.sign(diffs[0]))[0]) + 1
        raise SpecError(
            f"{source}: {fname} must be sorted (strictly ascending or descending); index {i} ({raw[i]!r}) breaks the order"
        )
    return tuple(sorted(vals, reverse=True))


def _spec_n_cols(data: Mapping[str, Any], source: str) -> Any:
    """The column count of a spec mapping as given (``n_cols``, ``horizontal_steps``) or from
    ``azimuth_resolution_deg`` (deg, in (0, 45]); :class:`LidarSpec` checks the value."""
    if "n_cols" in data:
        n_cols = data["n_cols"]
    elif "horizontal_steps" in data:
        n_cols = data["horizontal_steps"]
    elif "azimuth_resolution_deg" in data:
        res = data["azimuth_resolution_deg"]
        if not is_real(res) or not (0 < res <= 45):
            raise SpecError(f"{source}: azimuth_resolution_deg must be in (0, 45], got {res!r}")
        n_cols = int(round(360.0 / res))
    else:
        raise SpecError(f"{source}: missing field 'n_cols' (or 'horizontal_steps' / 'azimuth_resolution_deg')")
    return n_cols


def spec_from_mapping(data: Mapping[str, Any], *, source: str = "spec") -> LidarSpec:
    """Build a spec from a mapping (the YAML/JSON schema).

    Fields: ``name``; ``beam_inclinations_deg`` or ``beam_inclinations_rad`` (any order is
    accepted only if strictly monotonic; duplicates are an error); ``n_cols`` (or
    ``horizontal_steps``, or ``azimuth_resolution_deg``); ``mount_height_m``; ``max_range_m``;
    optional ``min_range_m``, ``rotation_hz``, ``description``. Unknown fields are an error.
    """
    if not isinstance(data, Mapping):
        raise SpecError(f"{source}: a sensor spec must be a mapping, got {type(data).__name__}")
    unknown = set(data) - _KNOWN_FIELDS - {"reference_detectability", "depth_clustering", "override_decision", "source"}
    if unknown:
        raise SpecError(f"{source}: unknown field(s) {sorted(unknown)}; known: {sorted(_KNOWN_FIELDS)}")
    beams = _spec_beams(data, source)
    n_cols = _spec_n_cols(data, source)
    for req in ("mount_height_m", "max_range_m"):
        if req not in data:
            raise SpecError(f"{source}: missing field {req!r}")
    kwargs: dict[str, Any] = dict(
        name=str(data.get("name", Path(source).stem or "custom")),
        beam_inclinations_rad=beams,
        n_cols=n_cols,
        mount_height_m=data["mount_height_m"],
        max_range_m=data["max_range_m"],
        description=str(data.get("description", "")),
        beam_table_source=str(data.get("beam_table_source", "spec file")),
    )
    for opt in ("min_range_m", "rotation_hz"):
        if opt in data:
            kwargs[opt] = data[opt]
    try:
        return LidarSpec(**kwargs)
    except SpecError as exc:
        raise SpecError(f"{source}: {exc}") from None


def load_spec(path: str | Path) -> LidarSpec:
    """Load a sensor spec from a YAML or JSON file (schema: :func:`spec_from_mapping`)."""
    from synsimplex.validation import read_mapping_file

    return spec_from_mapping(read_mapping_file(path, "sensor spec", error=SpecError), source=str(Path(path)))
