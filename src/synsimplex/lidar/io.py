"""Point-cloud container and readers (KITTI .bin, nuScenes .pcd.bin, PCD, .npy, CARLA buffers).

All readers return a :class:`PointCloud` in the sensor frame of the file (x, y, z as stored,
metres), except CARLA buffers, whose left-handed y axis is flipped to the right-handed
convention (x forward, y left, z up). See docs/lidar.md ("Input formats") and docs/design.md
§"LiDAR safety perception".

Formats and their layouts (all little-endian):

========== =================== ============================================================
format     suffix              layout
========== =================== ============================================================
kitti      ``.bin``            float32 × 4 per point: x, y, z, intensity (no ring)
nuscenes   ``.pcd.bin``        float32 × 5 per point: x, y, z, intensity, ring (0 = bottom beam)
pcd        ``.pcd``            PCL PCD v0.7, ``DATA ascii`` or ``DATA binary`` (fields x y z
                               [intensity|i] [ring]); ``binary_compressed`` is rejected
npy        ``.npy``            (N, 3..5) numeric array: x, y, z [, intensity [, ring]]
========== =================== ============================================================

Bad input policy (decided per case, see docs/lidar.md):

* unreadable / empty files, byte sizes that are not a multiple of the record size, wrong column
  counts, non-numeric dtypes, malformed PCD headers, non-integer or negative ring values
  → :class:`PointCloudError` naming the file, the field and the value;
* PCD: x, y, z, intensity, ring with COUNT ≠ 1, and ascii values outside their integer type
  (300 in a ``U 1`` field) → :class:`PointCloudError` naming the field;
* a projection that loses more than :data:`DROP_WARN_SHARE` of the points (wrong format or
  sensor) → :func:`drop_warnings` (the CLI prints them on stderr);
* NaN/inf coordinates are kept *as stored* (organized clouds use NaN for "no return");
  :func:`synsimplex.lidar.range_image.project` drops them and counts them as ``"nonfinite"``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Sequence

import numpy as np
from synsimplex.errors import Error

RingOrder = Literal["bottom_up", "top_down"]
FORMATS = ("kitti", "nuscenes", "pcd", "npy")
_RING_ORDERS = ("bottom_up", "top_down")


class PointCloudError(Error, ValueError):
    """Invalid point data; the message names the field and the offending value."""


def _as_float32(name: str, arr: object, source: str) -> np.ndarray:
    a = np.asarray(arr)
    if a.dtype.kind not in "fiu":  # bool, complex, object, strings: refuse, never guess
        raise PointCloudError(f"{source}: PointCloud.{name} must be a real numeric array, got dtype {a.dtype}")
    return np.ascontiguousarray(a, dtype=np.float32)


@dataclass(frozen=True)
class PointCloud:
    """Points of one LiDAR sweep in the sensor frame.

    Attributes:
        xyz: (N, 3) float32 coordinates, m. Any real numeric dtype is converted to float32;
            other dtypes or shapes raise :class:`PointCloudError`. NaN/inf are kept as stored
            (the projection drops and counts them).
        intensity: (N,) float32 or None.
        ring: (N,) int32 laser index as stored, or None (then projection bins by inclination).
            Float rings (nuScenes stores them as float32) must be integral and >= 0.
        ring_order: ``"bottom_up"`` when ring 0 is the lowest beam (nuScenes), ``"top_down"``
            when ring 0 is the highest beam (= range-image row, as the ray-caster emits).
        source: file name or generator, for messages.
    """

    xyz: np.ndarray
    intensity: np.ndarray | None = None
    ring: np.ndarray | None = None
    ring_order: Literal["bottom_up", "top_down"] = "bottom_up"
    source: str = ""

    def __post_init__(self) -> None:
        src = self.source or "PointCloud"
        xyz = _as_float32("xyz", self.xyz, src)
        if xyz.ndim != 2 or xyz.shape[1] != 3:
            raise PointCloudError(f"{src}: PointCloud.xyz must have shape (N, 3), got {xyz.shape}")
        n = xyz.shape[0]
        object.__setattr__(self, "xyz", xyz)
        if self.intensity is not None:
            inten = _as_float32("intensity", self.intensity, src)
            if inten.shape != (n,):
                raise PointCloudError(f"{src}: PointCloud.intensity must have shape ({n},), got {inten.shape}")
            object.__setattr__(self, "intensity", inten)
        if self.ring is not None:
            object.__setattr__(self, "ring", _ring_to_int32(self.ring, n, src))
        if self.ring_order not in _RING_ORDERS:
            raise PointCloudError(f"{src}: PointCloud.ring_order must be one of {_RING_ORDERS}, got {self.ring_order!r}")

    def __len__(self) -> int:
        return int(self.xyz.shape[0])


def _ring_to_int32(ring: object, n: int, source: str) -> np.ndarray:
    r = np.asarray(ring)
    if r.shape != (n,):
        raise PointCloudError(f"{source}: PointCloud.ring must have shape ({n},), got {r.shape}")
    if r.dtype.kind == "f":
        bad = ~np.isfinite(r) | (r != np.round(r))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise PointCloudError(f"{source}: ring must hold integer laser indices; point {i} has ring {r[i].item()!r}")
    elif r.dtype.kind not in "iu":
        raise PointCloudError(f"{source}: ring must be an integer array, got dtype {r.dtype}")
    if n and (r.min() < 0 or r.max() > np.iinfo(np.int32).max):
        i = int(np.argmin(r)) if r.min() < 0 else int(np.argmax(r))
        raise PointCloudError(f"{source}: ring must be a laser index >= 0; point {i} has ring {r[i].item()!r}")
    return np.ascontiguousarray(r, dtype=np.int32)


# --- helpers ------------------------------------------------------------------------------
def _read_bytes(path: str | os.PathLike[str], fmt: str) -> bytes:
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise PointCloudError(f"{fmt} file not found: {str(p)!r}") from None
    except IsADirectoryError:
        raise PointCloudError(f"{fmt} path is a directory, not a file: {str(p)!r}") from None
    except OSError as exc:
        raise PointCloudError(f"cannot read {fmt} file {str(p)!r}: {exc.strerror}") from None
    if not data:
        raise PointCloudError(f"{fmt} file {str(p)!r} is empty (0 bytes): no points")
    return data


def _records(data: bytes, n_values: int, path: str | os.PathLike[str], fmt: str) -> np.ndarray:
    record = 4 * n_values
    if len(data) % record:
        raise PointCloudError(
            f"{fmt} file {str(path)!r} has {len(data)} bytes, not a multiple of the {record}-byte record "
            f"(float32 x {n_values}); wrong format? (use --format kitti|nuscenes|pcd|npy)"
        )
    return np.frombuffer(data, dtype="<f4").reshape(-1, n_values)


# --- readers ------------------------------------------------------------------------------
# --- KITTI loader (lidargeo: ring recovery, lidar/rings.py) -------------------------------
def read_kitti_bin(path: str | os.PathLike[str], *, recover_rings: bool = True) -> PointCloud:
    """Read a KITTI Velodyne scan: float32 × 4 (x, y, z m, intensity) per point, no ring field.

    With ``recover_rings`` (default) the laser index is recovered from the native point order
    (laser by laser, :func:`synsimplex.lidar.rings.recover_rings_from_order`; ring 0 = top laser,
    ``top_down``). When the order is not native the cloud has no ring (the projection bins by
    inclination) and a :class:`UserWarning` names the file and the reason.
    """
    import warnings

    from synsimplex.lidar.rings import recover_rings_from_order

    arr = _records(_read_bytes(path, "kitti"), 4, path, "kitti")
    ring = None
    if recover_rings:
        found = recover_rings_from_order(arr[:, :3])
        ring = found.ring
        if ring is None:
            warnings.warn(
                f"kitti file {str(path)!r}: laser index not recoverable from the point order ({found.reason}); "
                "binning by inclination against the sensor's nominal beam table",
                UserWarning,
                stacklevel=2,
            )
    return PointCloud(xyz=arr[:, :3], intensity=arr[:, 3], ring=ring, ring_order="top_down", source=str(path))
# --- end of KITTI loader -------------------------------------------------------------------


def read_nuscenes_bin(path: str | os.PathLike[str]) -> PointCloud:
    """Read a nuScenes LiDAR sweep: float32 × 5 (x, y, z m, intensity, ring) per point.

    nuScenes' ring 0 is the *bottom* beam, hence ``ring_order="bottom_up"`` (row = beams − 1 − ring).
    """
    arr = _records(_read_bytes(path, "nuscenes"), 5, path, "nuscenes")
    return PointCloud(xyz=arr[:, :3], intensity=arr[:, 3], ring=arr[:, 4], ring_order="bottom_up", source=str(path))


_PCD_TYPES = {
    ("F", 4): "<f4", ("F", 8): "<f8",
    ("I", 1): "i1", ("I", 2): "<i2", ("I", 4): "<i4", ("I", 8): "<i8",
    ("U", 1): "u1", ("U", 2): "<u2", ("U", 4): "<u4", ("U", 8): "<u8",
}
_PCD_HEADER_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS", "DATA")


def _parse_pcd_header(data: bytes, path: str) -> tuple[dict[str, list[str]], int]:
    """Return the header entries and the byte offset of the data section."""
    header: dict[str, list[str]] = {}
    pos = 0
    while True:
        end = data.find(b"\n", pos)
        if end < 0:
            raise PointCloudError(f"pcd file {path!r}: header has no DATA line")
        line = data[pos:end].decode("ascii", errors="replace").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, *vals = line.split()
        key = key.upper()
        if key not in _PCD_HEADER_KEYS:
            raise PointCloudError(f"pcd file {path!r}: unknown header entry {key!r}")
        header[key] = vals
        if key == "DATA":
            return header, pos


_PCD_SCALAR_FIELDS = ("x", "y", "z", "intensity", "i", "ring")


def _check_ascii_values(values: np.ndarray, dtype: np.dtype, name: str, path: str) -> None:
    """ASCII values must fit their declared TYPE/SIZE: an integer field takes integral values in
    its range (300 in a U 1 field is an error, never 300 mod 256 = 44)."""
    base = dtype.base
    if base.kind not in "iu":
        return
    info = np.iinfo(base)
    bad = ~np.isfinite(values) | (values != np.round(values)) | (values < info.min) | (values > info.max)
    if bad.any():
        flat_i = int(np.flatnonzero(bad.reshape(len(values), -1).any(axis=1))[0])
        v = np.asarray(values[flat_i]).ravel()
        v = v[bad[flat_i].ravel()] if v.size > 1 else v
        raise PointCloudError(
            f"pcd file {path!r}: field {name!r} (TYPE {base.kind.upper()} SIZE {base.itemsize}) takes integers in "
            f"[{info.min}, {info.max}]; point {flat_i} has {float(v[0])!r}"
        )


def _pcd_ascii_table(body: bytes, rec: np.dtype, names: list[str], counts: list[int], n_points: int,
                     spath: str) -> np.ndarray:
    """The records of a ``DATA ascii`` section, each value checked against its field's type."""
    tokens = body.split()
    total = sum(counts)
    if len(tokens) != n_points * total:
        raise PointCloudError(
            f"pcd file {spath!r}: ascii data has {len(tokens)} values, POINTS {n_points} x {total} values "
            f"= {n_points * total} expected"
        )
    try:
        flat = np.array(tokens, dtype=np.float64).reshape(n_points, total)
    except ValueError as exc:
        raise PointCloudError(f"pcd file {spath!r}: ascii data has a non-numeric value ({exc})") from None
    table = np.zeros(n_points, dtype=rec)
    col = 0
    for name, cnt in zip(names, counts):
        values = flat[:, col] if cnt == 1 else flat[:, col : col + cnt]
        _check_ascii_values(values, table.dtype[name], name, spath)
        table[name] = values
        col += cnt
    return table


def read_pcd(path: str | os.PathLike[str], *, ring_order: RingOrder = "bottom_up") -> PointCloud:
    """Read a PCL PCD file (v0.7; ``DATA ascii`` or ``DATA binary``).

    The header's FIELDS / SIZE / TYPE / COUNT define the record; x, y, z are required,
    ``intensity`` (or ``i``) and ``ring`` are optional, each with COUNT 1 (else an error naming
    the field). ASCII values must fit their integer TYPE/SIZE (no wrap-around). Multi-count fields (e.g. PCL's padding
    ``_``) are skipped. ``DATA binary_compressed`` (LZF) is not supported and raises a clear error.
    ``ring_order`` defaults to the Velodyne driver's convention (ring 0 = lowest beam); pass
    ``"top_down"`` for drivers whose ring 0 is the top beam (e.g. Ouster).
    """
    spath = str(path)
    data = _read_bytes(path, "pcd")
    header, offset = _parse_pcd_header(data, spath)
    for key in ("FIELDS", "SIZE", "TYPE", "DATA"):
        if key not in header or not header[key]:
            raise PointCloudError(f"pcd file {spath!r}: header entry {key} is missing")
    fields = header["FIELDS"]
    counts = header.get("COUNT", ["1"] * len(fields))
    for key, vals in (("SIZE", header["SIZE"]), ("TYPE", header["TYPE"]), ("COUNT", counts)):
        if len(vals) != len(fields):
            raise PointCloudError(
                f"pcd file {spath!r}: header {key} has {len(vals)} entries but FIELDS has {len(fields)} ({fields})"
            )
    dtype_fields = []
    for i, (name, size, typ, cnt) in enumerate(zip(fields, header["SIZE"], header["TYPE"], counts)):
        try:
            size_i, cnt_i = int(size), int(cnt)
        except ValueError:
            raise PointCloudError(f"pcd file {spath!r}: SIZE/COUNT of field {name!r} must be integers, got {size!r}/{cnt!r}") from None
        key = (typ.upper(), size_i)
        if key not in _PCD_TYPES:
            raise PointCloudError(f"pcd file {spath!r}: field {name!r} has unsupported TYPE {typ!r} with SIZE {size}")
        if cnt_i < 1:
            raise PointCloudError(f"pcd file {spath!r}: field {name!r} has COUNT {cnt_i}, must be >= 1")
        fname = name if name != "_" else f"_pad{i}"
        if fname in [f[0] for f in dtype_fields]:
            raise PointCloudError(f"pcd file {spath!r}: duplicate field {name!r} in FIELDS")
        dtype_fields.append((fname, _PCD_TYPES[key], (cnt_i,)) if cnt_i > 1 else (fname, _PCD_TYPES[key]))
    names = [f[0] for f in dtype_fields]
    for req in ("x", "y", "z"):
        if req not in names:
            raise PointCloudError(f"pcd file {spath!r}: FIELDS {fields} lack the required field {req!r}")
    for name, cnt in zip(fields, counts):
        if name in _PCD_SCALAR_FIELDS and int(cnt) != 1:
            raise PointCloudError(
                f"pcd file {spath!r}: field {name!r} has COUNT {cnt}; {', '.join(_PCD_SCALAR_FIELDS)} must have COUNT 1"
            )
    rec = np.dtype(dtype_fields)
    try:
        width = int(header.get("WIDTH", ["0"])[0])
        height = int(header.get("HEIGHT", ["1"])[0])
        n_points = int(header["POINTS"][0]) if "POINTS" in header else width * height
    except (ValueError, IndexError):
        raise PointCloudError(f"pcd file {spath!r}: WIDTH/HEIGHT/POINTS must be integers, got "
                              f"{header.get('WIDTH')}/{header.get('HEIGHT')}/{header.get('POINTS')}") from None
    if "WIDTH" in header and width * height != n_points:
        raise PointCloudError(f"pcd file {spath!r}: WIDTH x HEIGHT = {width} x {height} != POINTS {n_points}")
    if n_points <= 0:
        raise PointCloudError(f"pcd file {spath!r}: POINTS is {n_points}: no points")
    mode = header["DATA"][0].lower()
    if mode == "binary":
        need = n_points * rec.itemsize
        body = data[offset:]
        if len(body) < need:
            raise PointCloudError(
                f"pcd file {spath!r}: binary data has {len(body)} bytes, POINTS {n_points} x {rec.itemsize} bytes "
                f"= {need} expected (truncated file?)"
            )
        table = np.frombuffer(body[:need], dtype=rec)
    elif mode == "ascii":
        table = _pcd_ascii_table(data[offset:], rec, names, [int(c) for c in counts], n_points, spath)
    elif mode == "binary_compressed":
        raise PointCloudError(
            f"pcd file {spath!r}: DATA binary_compressed (LZF) is not supported; convert it with "
            "`pcl_convert_pcd_ascii_binary in.pcd out.pcd 1` (binary) or 0 (ascii)"
        )
    else:
        raise PointCloudError(f"pcd file {spath!r}: DATA must be ascii or binary, got {header['DATA'][0]!r}")
    xyz = np.stack([table["x"], table["y"], table["z"]], axis=1)
    inten_name = "intensity" if "intensity" in names else ("i" if "i" in names else None)
    intensity = table[inten_name] if inten_name else None
    ring = table["ring"] if "ring" in names else None
    return PointCloud(xyz=xyz, intensity=intensity, ring=ring, ring_order=ring_order, source=spath)


def read_npy(path: str | os.PathLike[str], *, ring_order: RingOrder = "bottom_up") -> PointCloud:
    """Read a ``.npy`` array of shape (N, 3..5): x, y, z [m], optional intensity, optional ring.

    Pickled (object) arrays are refused. ``ring_order`` says which beam ring 0 is (default:
    the nuScenes/Velodyne convention, ring 0 = bottom beam).
    """
    spath = str(path)
    p = Path(path)
    if not p.is_file():
        raise PointCloudError(f"npy file not found: {spath!r}")
    try:
        arr = np.load(p, allow_pickle=False)
    except ValueError as exc:
        raise PointCloudError(f"npy file {spath!r} cannot be read without pickle (object array?): {exc}") from None
    except (OSError, EOFError) as exc:
        raise PointCloudError(f"npy file {spath!r} is not a valid .npy file: {exc}") from None
    return from_array(arr, source=spath, ring_order=ring_order)


def from_array(arr: np.ndarray, *, source: str = "array", ring_order: RingOrder = "bottom_up") -> PointCloud:
    """Build a cloud from an (N, 3..5) numeric array: x, y, z [m], optional intensity, optional ring."""
    a = np.asarray(arr)
    if a.dtype.names is not None or a.dtype.kind not in "fiu":
        raise PointCloudError(f"{source}: point array must be a plain real numeric array, got dtype {a.dtype}")
    if a.ndim != 2 or not 3 <= a.shape[1] <= 5:
        raise PointCloudError(f"{source}: point array must have shape (N, 3..5) (x, y, z[, intensity[, ring]]), got {a.shape}")
    if a.shape[0] == 0:
        raise PointCloudError(f"{source}: point array is empty (shape {a.shape}): no points")
    return PointCloud(
        xyz=a[:, :3],
        intensity=a[:, 3] if a.shape[1] >= 4 else None,
        ring=a[:, 4] if a.shape[1] == 5 else None,
        ring_order=ring_order,
        source=source,
    )


def from_carla_buffer(
    raw: bytes | bytearray | memoryview | np.ndarray,
    channels: Sequence[int] | None = None,
    *,
    source: str = "carla",
) -> PointCloud:
    """Convert a CARLA ``sensor.lidar.ray_cast`` measurement to a right-handed cloud.

    ``raw`` is ``measurement.raw_data`` (bytes: float32 × 4 per point: x, y, z m, intensity) or
    the same values as an array of shape (N*4,) or (N, 4). CARLA's frame is left-handed (y to
    the right), so y is negated (x forward, y left, z up). ``channels`` optionally gives the
    point count of each channel (``[measurement.get_point_count(i) for i in range(n)]``); the
    points are stored channel by channel and CARLA's channel 0 is the *top* beam (upper_fov),
    so the ring becomes the channel index with ``ring_order="top_down"``.
    """
    if isinstance(raw, (bytes, bytearray, memoryview)):
        buf = bytes(raw)
        if not buf:
            raise PointCloudError(f"{source}: CARLA buffer is empty: no points")
        if len(buf) % 16:
            raise PointCloudError(
                f"{source}: CARLA buffer has {len(buf)} bytes, not a multiple of 16 (float32 x 4 per point)"
            )
        arr = np.frombuffer(buf, dtype="<f4").reshape(-1, 4)
    else:
        a = np.asarray(raw)
        if a.dtype.kind not in "fiu":
            raise PointCloudError(f"{source}: CARLA array must be numeric, got dtype {a.dtype}")
        if a.ndim == 1:
            if a.size % 4:
                raise PointCloudError(f"{source}: CARLA array has {a.size} values, not a multiple of 4 (x, y, z, intensity)")
            a = a.reshape(-1, 4)
        if a.ndim != 2 or a.shape[1] != 4:
            raise PointCloudError(f"{source}: CARLA array must have shape (N, 4) or (N*4,), got {np.asarray(raw).shape}")
        if a.shape[0] == 0:
            raise PointCloudError(f"{source}: CARLA buffer is empty: no points")
        arr = a.astype(np.float32)
    xyz = np.array(arr[:, :3], dtype=np.float32)
    xyz[:, 1] *= -1.0  # left-handed (y right) -> right-handed (y left)
    ring = None
    if channels is not None:
        counts = np.asarray(channels)
        if counts.ndim != 1 or counts.dtype.kind not in "iu" or (counts < 0).any():
            raise PointCloudError(f"{source}: channels must be a list of point counts >= 0 per channel, got {channels!r}")
        if int(counts.sum()) != xyz.shape[0]:
            raise PointCloudError(
                f"{source}: channels point counts sum to {int(counts.sum())}, but the buffer holds {xyz.shape[0]} points"
            )
        ring = np.repeat(np.arange(counts.size, dtype=np.int32), counts)
    return PointCloud(xyz=xyz, intensity=arr[:, 3], ring=ring, ring_order="top_down", source=source)


DROP_WARN_SHARE = 0.5
"""A scan whose projection drops more than this share of its points gets a warning: a normal
sweep drops ~20-25 % (ego-body returns, several returns per cell: nuScenes 25 %, KITTI 21 %);
a wrong ``--format`` or ``--sensor`` drops 60-85 % (nuScenes read as KITTI: 80 %)."""


def drop_warnings(n_points: int, dropped: dict[str, int], source: str, *, n_beams: int | None = None,
                  ring: np.ndarray | None = None) -> list[str]:
    """Warnings for a projection that lost a large share of the scan (wrong --format / --sensor).

    ``dropped`` are the projection's drop counts (:attr:`RangeImage.dropped`); ``ring`` and
    ``n_beams`` add the check that a ring-labelled scan uses the spec's beam count (a 32-ring scan
    on a 64-beam spec maps every ring to a wrong row without dropping a point). The caller prints
    them (stderr) and reports the counts (``detect --json``: ``"dropped"``).
    """
    out: list[str] = []
    n = max(int(n_points), 1)
    lost = sum(int(v) for v in dropped.values())
    if lost > DROP_WARN_SHARE * n:
        parts = ", ".join(f"{k} {100.0 * v / n:.0f} %" for k, v in dropped.items() if v)
        worst = max(dropped, key=lambda k: dropped[k])
        hint = ("most returns are NaN/inf: a blind, blocked or failed sensor?" if worst == "nonfinite"
                else "wrong --format or --sensor?")
        out.append(
            f"{source}: {100.0 * lost / n:.0f} % of the {n_points} points did not enter the range image ({parts}); "
            f"a normal sweep loses ~20-25 %: {hint}"
        )
    if ring is not None and n_beams is not None and len(ring):
        used = int(ring.max()) + 1
        if used <= 0.75 * n_beams:  # top rings may see only sky, but not a quarter of the beams
            out.append(f"{source}: the scan's rings go up to {used - 1} but the sensor spec has {n_beams} beams: wrong --sensor?")
    return out


def detect_format(path: str | os.PathLike[str]) -> str:
    """Format from the file name: ``.pcd.bin`` → nuscenes, ``.bin`` → kitti, ``.pcd`` → pcd, ``.npy`` → npy."""
    name = Path(path).name.lower()
    if name.endswith(".pcd.bin"):
        return "nuscenes"
    if name.endswith(".bin"):
        return "kitti"
    if name.endswith(".pcd"):
        return "pcd"
    if name.endswith(".npy"):
        return "npy"
    raise PointCloudError(
        f"cannot tell the point format of {str(path)!r} from its suffix; pass format= one of {', '.join(FORMATS)} "
        "(CLI: --format)"
    )


def read_points(path: str | os.PathLike[str], format: str | None = None) -> PointCloud:  # noqa: A002 - CLI name
    """Read a point file; the format comes from the suffix (see :func:`detect_format`) unless given.

    ``format`` is one of ``kitti``, ``nuscenes``, ``pcd``, ``npy`` (needed when the suffix is
    ambiguous, e.g. a nuScenes sweep renamed to ``.bin``).
    """
    fmt = detect_format(path) if format is None else str(format).lower()
    readers = {"kitti": read_kitti_bin, "nuscenes": read_nuscenes_bin, "pcd": read_pcd, "npy": read_npy}
    if fmt not in readers:
        raise PointCloudError(f"format must be one of {', '.join(FORMATS)}, got {format!r}")
    return readers[fmt](path)


# --- writers (round trips, simulated scans) ----------------------------------------------
def _columns(cloud: PointCloud, with_ring: bool) -> np.ndarray:
    n = len(cloud)
    inten = cloud.intensity if cloud.intensity is not None else np.zeros(n, np.float32)
    cols = [cloud.xyz, inten[:, None]]
    if with_ring:
        if cloud.ring is None:
            raise PointCloudError(f"{cloud.source or 'PointCloud'}: this format stores a ring index; the cloud has none")
        cols.append(cloud.ring[:, None].astype(np.float32))
    return np.ascontiguousarray(np.hstack(cols), dtype="<f4")


def write_kitti_bin(cloud: PointCloud, path: str | os.PathLike[str]) -> None:
    """Write x, y, z, intensity as float32 × 4 (KITTI layout); a missing intensity is written as 0."""
    Path(path).write_bytes(_columns(cloud, with_ring=False).tobytes())


def write_nuscenes_bin(cloud: PointCloud, path: str | os.PathLike[str]) -> None:
    """Write float32 × 5 (nuScenes layout); the ring is converted to bottom-up numbering."""
    if cloud.ring is not None and cloud.ring_order != "bottom_up":
        raise PointCloudError(
            f"{cloud.source or 'PointCloud'}: nuScenes rings are bottom-up; this cloud's ring_order is "
            f"{cloud.ring_order!r} (convert the ring with the number of beams first)"
        )
    Path(path).write_bytes(_columns(cloud, with_ring=True).tobytes())


def write_pcd(cloud: PointCloud, path: str | os.PathLike[str], *, binary: bool = True) -> None:
    """Write a PCD v0.7 file (fields x y z intensity [ring]; ``DATA binary`` or ``ascii``).

    The ring is written as stored; PCD readers (and :func:`read_pcd`) take the Velodyne convention
    (ring 0 = bottom beam), so a ``top_down`` ring is refused rather than silently flipped.
    """
    if cloud.ring is not None and cloud.ring_order != "bottom_up":
        raise PointCloudError(
            f"{cloud.source or 'PointCloud'}: PCD rings are read bottom-up; this cloud's ring_order is "
            f"{cloud.ring_order!r} (convert the ring, or drop it: PointCloud(xyz=..., intensity=...))"
        )
    n = len(cloud)
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4")]
    if cloud.ring is not None:
        fields.append(("ring", "<u2" if int(cloud.ring.max(initial=0)) < 65536 else "<u4"))
    table = np.zeros(n, dtype=fields)
    table["x"], table["y"], table["z"] = cloud.xyz[:, 0], cloud.xyz[:, 1], cloud.xyz[:, 2]
    table["intensity"] = cloud.intensity if cloud.intensity is not None else 0.0
    if cloud.ring is not None:
        table["ring"] = cloud.ring
    names = [f[0] for f in fields]
    sizes = [str(np.dtype(f[1]).itemsize) for f in fields]
    types = ["F" if np.dtype(f[1]).kind == "f" else "U" for f in fields]
    head = (
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
        f"FIELDS {' '.join(names)}\nSIZE {' '.join(sizes)}\nTYPE {' '.join(types)}\n"
        f"COUNT {' '.join('1' for _ in names)}\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\n"
        f"DATA {'binary' if binary else 'ascii'}\n"
    )
    if binary:
        body = table.tobytes()
    else:
        lines = []
        for row in table:
            vals = [repr(float(row[k])) if np.dtype(t).kind == "f" else str(int(row[k])) for k, t in fields]
            lines.append(" ".join(vals))
        body = ("\n".join(lines) + "\n").encode("ascii")
    Path(path).write_bytes(head.encode("ascii") + body)


def write_npy(cloud: PointCloud, path: str | os.PathLike[str]) -> None:
    """Write an (N, 4) or (N, 5) float32 array (x, y, z, intensity[, ring as stored])."""
    np.save(Path(path), _columns(cloud, with_ring=cloud.ring is not None), allow_pickle=False)


def ring_to_row(ring: np.ndarray, ring_order: RingOrder, n_beams: int) -> np.ndarray:
    """Range-image row of each ring index (row 0 = top beam): bottom-up rings map to n_beams − 1 − ring."""
    if ring_order == "bottom_up":
        return (n_beams - 1 - ring).astype(np.int32)
    return ring.astype(np.int32)


__all__ = [
    "DROP_WARN_SHARE",
    "FORMATS",
    "PointCloud",
    "PointCloudError",
    "detect_format",
    "drop_warnings",
    "from_array",
    "from_carla_buffer",
    "read_kitti_bin",
    "read_npy",
    "read_nuscenes_bin",
    "read_pcd",
    "read_points",
    "ring_to_row",
    "write_kitti_bin",
    "write_npy",
    "write_nuscenes_bin",
    "write_pcd",
]

