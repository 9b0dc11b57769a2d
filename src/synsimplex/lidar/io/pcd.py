"""PCL PCD v0.7 files: the reader (``DATA ascii`` / ``binary``; header checked field by field) and
the writer (docs/lidar.md, "Input formats"; the bad-input policy is in :mod:`synsimplex.lidar.io`).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from synsimplex.lidar.io.point_cloud import PointCloud, PointCloudError, RingOrder, _read_bytes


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


def _pcd_record(header: dict[str, list[str]], spath: str) -> tuple[np.dtype, list[str], list[str]]:
    """The point record of a PCD header (FIELDS / SIZE / TYPE / COUNT): its numpy dtype, the field
    names in it (PCL's padding ``_`` renamed ``_pad<i>``) and the COUNT entries; a
    :class:`PointCloudError` naming the field for anything unsupported."""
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
    return np.dtype(dtype_fields), names, counts


def _check_header_sizes(header: dict[str, list[str]], n_bytes: int, spath: str) -> None:
    """Bounds of the header's integers, checked before any is used (issue 21): none has more than
    :data:`~synsimplex.safe_load.MAX_INT_DIGITS` digits, and no COUNT, WIDTH, HEIGHT or POINTS
    exceeds the file's byte count (every point and every value takes at least one byte), so a
    header cannot ask for an array the file could not fill."""
    from synsimplex.safe_load import MAX_INT_DIGITS

    fields = header.get("FIELDS", [])
    for key in ("SIZE", "COUNT", "WIDTH", "HEIGHT", "POINTS"):
        for i, text in enumerate(header.get(key, [])):
            what = f"{key} of field {fields[i]!r}" if key in ("SIZE", "COUNT") and i < len(fields) else key
            if len(text.lstrip("+-")) > MAX_INT_DIGITS:
                raise PointCloudError(f"pcd file {spath!r}: {what} has {len(text)} digits ({text[:12]}…)")
            try:
                value = int(text)
            except ValueError:
                continue  # not an integer: the field's own check names it
            if key != "SIZE" and value > n_bytes:
                raise PointCloudError(f"pcd file {spath!r}: {what} is {value}, more than the file's "
                                      f"{n_bytes} bytes can hold")


def _pcd_point_count(header: dict[str, list[str]], spath: str) -> int:
    """POINTS (or WIDTH × HEIGHT) of a PCD header, checked against each other and > 0."""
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
    return n_points


def _pcd_table(data: bytes, offset: int, header: dict[str, list[str]], rec: np.dtype, names: list[str],
               counts: list[str], n_points: int, spath: str) -> np.ndarray:
    """The structured point table of a PCD data section (``DATA binary`` or ``ascii``)."""
    mode = header["DATA"][0].lower()
    if mode == "binary":
        need = n_points * rec.itemsize
        body = data[offset:]
        if len(body) < need:
            raise PointCloudError(
                f"pcd file {spath!r}: binary data has {len(body)} bytes, POINTS {n_points} x {rec.itemsize} bytes "
                f"= {need} expected (truncated file?)"
            )
        return np.frombuffer(body[:need], dtype=rec)
    elif mode == "ascii":
        return _pcd_ascii_table(data[offset:], rec, names, [int(c) for c in counts], n_points, spath)
    elif mode == "binary_compressed":
        raise PointCloudError(
            f"pcd file {spath!r}: DATA binary_compressed (LZF) is not supported; convert it with "
            "`pcl_convert_pcd_ascii_binary in.pcd out.pcd 1` (binary) or 0 (ascii)"
        )
    else:
        raise PointCloudError(f"pcd file {spath!r}: DATA must be ascii or binary, got {header['DATA'][0]!r}")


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
    _check_header_sizes(header, len(data), spath)
    rec, names, counts = _pcd_record(header, spath)
    n_points = _pcd_point_count(header, spath)
    table = _pcd_table(data, offset, header, rec, names, counts, n_points, spath)
    xyz = np.stack([table["x"], table["y"], table["z"]], axis=1)
    inten_name = "intensity" if "intensity" in names else ("i" if "i" in names else None)
    intensity = table[inten_name] if inten_name else None
    ring = table["ring"] if "ring" in names else None
    return PointCloud(xyz=xyz, intensity=intensity, ring=ring, ring_order=ring_order, source=spath)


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
