"""Readers and writers of lidar/io.py: formats, round trips (hypothesis), bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from synsimplex.lidar.io import (
    PointCloud,
    PointCloudError,
    detect_format,
    from_array,
    from_carla_buffer,
    read_kitti_bin,
    read_npy,
    read_nuscenes_bin,
    read_pcd,
    read_points,
    write_kitti_bin,
    write_npy,
    write_nuscenes_bin,
    write_pcd,
)

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def clouds(with_ring: bool, allow_nan: bool = False):
    finite = st.floats(-200, 200, width=32, allow_nan=False)
    coord = st.one_of(finite, st.just(float("nan"))) if allow_nan else finite

    @st.composite
    def build(draw):
        n = draw(st.integers(1, 60))
        xyz = draw(arrays(np.float32, (n, 3), elements=coord))
        inten = draw(arrays(np.float32, (n,), elements=st.floats(0, 255, width=32)))
        ring = draw(arrays(np.int32, (n,), elements=st.integers(0, 127))) if with_ring else None
        return PointCloud(xyz=xyz, intensity=inten, ring=ring, ring_order="bottom_up", source="hyp")

    return build()


def _same(a: PointCloud, b: PointCloud, ring: bool = True) -> None:
    np.testing.assert_array_equal(a.xyz, b.xyz)  # NaN == NaN for assert_array_equal
    np.testing.assert_array_equal(a.intensity, b.intensity)
    if ring:
        np.testing.assert_array_equal(a.ring, b.ring)


# --- the real sweep -----------------------------------------------------------------------
def test_reads_the_real_nuscenes_sweep(nuscenes_sweep: Path) -> None:
    cloud = read_points(nuscenes_sweep)
    assert len(cloud) == 34688
    assert cloud.xyz.dtype == np.float32 and cloud.xyz.shape == (34688, 3)
    assert cloud.ring.dtype == np.int32 and cloud.ring.min() == 0 and cloud.ring.max() == 31
    assert cloud.ring_order == "bottom_up"
    # ring 0 is the bottom beam: its returns lie lowest (most negative inclination)
    inc = np.degrees(np.arctan2(cloud.xyz[:, 2], np.hypot(cloud.xyz[:, 0], cloud.xyz[:, 1])))
    assert np.median(inc[cloud.ring == 0]) < -29 and np.median(inc[cloud.ring == 31]) > 9


def test_nuscenes_sweep_read_as_kitti_is_a_different_cloud(nuscenes_sweep: Path) -> None:
    # 34688 × 20 bytes is also a multiple of 16: the suffix decides, --format overrides
    kitti = read_points(nuscenes_sweep, format="kitti")
    assert kitti.ring is None and len(kitti) == 34688 * 5 // 4


# --- suffix dispatch and errors -------------------------------------------------------------
@pytest.mark.parametrize(
    "name, fmt",
    [("a.pcd.bin", "nuscenes"), ("A.PCD.BIN", "nuscenes"), ("000001.bin", "kitti"), ("x.pcd", "pcd"), ("x.npy", "npy")],
)
def test_detect_format(name: str, fmt: str) -> None:
    assert detect_format(name) == fmt


def test_unknown_suffix_and_format_are_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(PointCloudError, match=r"scan\.las.*--format"):
        read_points(tmp_path / "scan.las")
    with pytest.raises(PointCloudError, match="format must be one of .* got 'las'"):
        read_points(tmp_path / "scan.bin", format="las")


def test_size_not_a_multiple_names_file_size_and_format(tmp_path: Path) -> None:
    p = tmp_path / "bad.bin"
    p.write_bytes(b"\0" * 18)
    with pytest.raises(PointCloudError, match=r"kitti file .*bad\.bin.* 18 bytes.*16-byte"):
        read_points(p)
    p2 = tmp_path / "bad.pcd.bin"
    p2.write_bytes(b"\0" * 16)
    with pytest.raises(PointCloudError, match=r"nuscenes file .*bad\.pcd\.bin.* 16 bytes.*20-byte"):
        read_points(p2)


def test_empty_and_missing_files(tmp_path: Path) -> None:
    (tmp_path / "e.bin").write_bytes(b"")
    with pytest.raises(PointCloudError, match="empty"):
        read_points(tmp_path / "e.bin")
    with pytest.raises(PointCloudError, match="not found"):
        read_points(tmp_path / "missing.pcd.bin")
    with pytest.raises(PointCloudError, match="not found"):
        read_npy(tmp_path / "missing.npy")


def test_nuscenes_non_integer_ring_is_an_error(tmp_path: Path) -> None:
    arr = np.array([[1, 2, 3, 4, 0.5]], dtype=np.float32)
    p = tmp_path / "x.pcd.bin"
    p.write_bytes(arr.tobytes())
    with pytest.raises(PointCloudError, match="ring.*0.5"):
        read_nuscenes_bin(p)


# --- PointCloud validation ------------------------------------------------------------------
def test_pointcloud_converts_real_dtypes_and_rejects_others() -> None:
    pc = PointCloud(xyz=np.ones((3, 3), dtype=np.float64), ring=np.array([0.0, 1.0, 2.0]))
    assert pc.xyz.dtype == np.float32 and pc.ring.dtype == np.int32
    with pytest.raises(PointCloudError, match=r"xyz must have shape \(N, 3\), got \(3, 4\)"):
        PointCloud(xyz=np.ones((3, 4)))
    with pytest.raises(PointCloudError, match="dtype bool"):
        PointCloud(xyz=np.ones((3, 3), dtype=bool))
    with pytest.raises(PointCloudError, match="dtype complex"):
        PointCloud(xyz=np.ones((3, 3), dtype=complex))
    with pytest.raises(PointCloudError, match=r"intensity must have shape \(3,\)"):
        PointCloud(xyz=np.ones((3, 3)), intensity=np.ones(2))
    with pytest.raises(PointCloudError, match="ring -1"):
        PointCloud(xyz=np.ones((3, 3)), ring=np.array([0, -1, 2]))
    with pytest.raises(PointCloudError, match="ring_order"):
        PointCloud(xyz=np.ones((3, 3)), ring_order="sideways")  # type: ignore[arg-type]


# --- PCD ----------------------------------------------------------------------------------
def _pcd(header: str, body: bytes) -> bytes:
    return header.encode("ascii") + body


def test_pcd_binary_with_padding_double_and_i_fields(tmp_path: Path) -> None:
    rec = np.dtype([("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("_", "<f4", (3,)), ("i", "u1"), ("ring", "<u2")])
    t = np.zeros(2, dtype=rec)
    t["x"], t["y"], t["z"], t["i"], t["ring"] = [1, 4], [2, 5], [3, 6], [7, 8], [0, 31]
    head = (
        "# comment\nVERSION 0.7\nFIELDS x y z _ i ring\nSIZE 8 8 8 4 1 2\nTYPE F F F F U U\nCOUNT 1 1 1 3 1 1\n"
        "WIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA binary\n"
    )
    p = tmp_path / "a.pcd"
    p.write_bytes(_pcd(head, t.tobytes()))
    pc = read_points(p)
    np.testing.assert_array_equal(pc.xyz, [[1, 2, 3], [4, 5, 6]])
    np.testing.assert_array_equal(pc.intensity, [7, 8])
    np.testing.assert_array_equal(pc.ring, [0, 31])
    assert pc.ring_order == "bottom_up"
    assert read_pcd(p, ring_order="top_down").ring_order == "top_down"


def test_pcd_ascii_organized_with_nan(tmp_path: Path) -> None:
    head = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 2\nPOINTS 4\nDATA ascii\n"
    p = tmp_path / "o.pcd"
    p.write_bytes(_pcd(head, b"1 2 3\nnan nan nan\n4 5 6\n7 8 9\n"))
    pc = read_points(p)
    assert len(pc) == 4 and pc.intensity is None and pc.ring is None
    assert np.isnan(pc.xyz[1]).all()


def test_pcd_count_2_on_a_coordinate_is_an_error_naming_the_field(tmp_path: Path) -> None:
    head = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 2 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n"
    p = tmp_path / "c.pcd"
    p.write_bytes(_pcd(head, b"1 2 3 4\n"))
    with pytest.raises(PointCloudError, match="field 'x' has COUNT 2"):
        read_pcd(p)


def test_pcd_count_2_exits_2_in_the_cli(tmp_path: Path, capsys) -> None:
    from synsimplex.cli import main

    head = "VERSION 0.7\nFIELDS x y z ring\nSIZE 4 4 4 2\nTYPE F F F U\nCOUNT 1 1 1 2\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n"
    p = tmp_path / "c.pcd"
    p.write_bytes(_pcd(head, b"1 2 3 4 5\n"))
    assert main(["detect", str(p), "--sensor", "hdl32", "--json", "--no-image"]) == 2
    assert "field 'ring' has COUNT 2" in capsys.readouterr().err


@pytest.mark.parametrize(
    "typ, size, value, ok",
    [("U", 1, "300", False), ("U", 1, "255", True), ("U", 1, "-1", False), ("I", 1, "-128", True),
     ("I", 1, "128", False), ("U", 2, "65536", False), ("U", 2, "2.5", False), ("U", 2, "nan", False),
     ("I", 4, "2147483647", True), ("F", 4, "300", True)],
)
def test_pcd_ascii_values_must_fit_their_type(tmp_path: Path, typ: str, size: int, value: str, ok: bool) -> None:
    head = (f"VERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 {size}\nTYPE F F F {typ}\nCOUNT 1 1 1 1\n"
            "WIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n")
    p = tmp_path / "v.pcd"
    p.write_bytes(_pcd(head, f"1 2 3 7\n4 5 6 {value}\n".encode()))
    if ok:
        assert read_pcd(p).intensity[1] == float(value)  # no wrap-around
    else:
        with pytest.raises(PointCloudError, match=r"field 'intensity' .*point 1 has"):
            read_pcd(p)


@given(st.integers(min_value=-(2**20), max_value=2**20))
@settings(max_examples=60, deadline=None)
def test_pcd_ascii_u1_accepts_exactly_its_range(value: int) -> None:
    import tempfile

    head = "VERSION 0.7\nFIELDS x y z ring\nSIZE 4 4 4 1\nTYPE F F F U\nCOUNT 1 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n"
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "h.pcd"
        p.write_bytes(_pcd(head, f"1 2 3 {value}\n".encode()))
        if 0 <= value <= 255:
            assert int(read_pcd(p).ring[0]) == value
        else:
            with pytest.raises(PointCloudError, match=f"has {float(value)!r}"):
                read_pcd(p)


def test_drop_warnings_threshold_and_ring_count() -> None:
    from synsimplex.lidar.io import DROP_WARN_SHARE, drop_warnings

    n = 1000
    lost = int(DROP_WARN_SHARE * n)
    assert drop_warnings(n, {"off_beam": lost}, "s") == []  # at the threshold: no warning
    (w,) = drop_warnings(n, {"off_beam": lost + 1, "too_close": 0}, "s")
    assert "50 % of the 1000 points" in w and "off_beam 50 %" in w and "too_close" not in w
    (blind,) = drop_warnings(n, {"nonfinite": n}, "s")
    assert "blind, blocked or failed sensor" in blind and "--format" not in blind
    ring = np.arange(32, dtype=np.int32)
    assert drop_warnings(n, {}, "s", n_beams=32, ring=ring) == []
    assert "64 beams" in drop_warnings(n, {}, "s", n_beams=64, ring=ring)[0]


@pytest.mark.parametrize(
    "header, body, match",
    [
        ("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA binary_compressed\n",
         b"\0" * 12, "binary_compressed.*not supported"),
        ("VERSION 0.7\nFIELDS x y\nSIZE 4 4\nTYPE F F\nCOUNT 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA binary\n",
         b"\0" * 8, "lack the required field 'z'"),
        ("VERSION 0.7\nFIELDS x y z\nSIZE 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA binary\n",
         b"\0" * 12, "SIZE has 2 entries but FIELDS has 3"),
        ("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA binary\n",
         b"\0" * 12, "truncated"),
        ("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\nPOINTS 3\nDATA binary\n",
         b"\0" * 36, "WIDTH x HEIGHT"),
        ("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F X\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA binary\n",
         b"\0" * 12, "unsupported TYPE 'X'"),
        ("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n",
         b"1 2\n", "ascii data has 2 values"),
        ("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n", b"", "no DATA line"),
        ("VERSION 0.7\nCOLOUR x\nDATA ascii\n", b"", "unknown header entry 'COLOUR'"),
    ],
)
def test_pcd_header_errors(tmp_path: Path, header: str, body: bytes, match: str) -> None:
    p = tmp_path / "bad.pcd"
    p.write_bytes(_pcd(header, body))
    with pytest.raises(PointCloudError, match=match):
        read_pcd(p)


# --- npy ----------------------------------------------------------------------------------
@pytest.mark.parametrize("cols", [3, 4, 5])
def test_npy_columns(tmp_path: Path, cols: int) -> None:
    arr = np.arange(6 * cols, dtype=np.float64).reshape(6, cols)
    p = tmp_path / "a.npy"
    np.save(p, arr)
    pc = read_points(p)
    np.testing.assert_array_equal(pc.xyz, arr[:, :3].astype(np.float32))
    assert (pc.intensity is not None) == (cols >= 4)
    assert (pc.ring is not None) == (cols == 5)


def test_npy_bad_shapes_and_dtypes(tmp_path: Path) -> None:
    p = tmp_path / "a.npy"
    np.save(p, np.zeros((4, 6)))
    with pytest.raises(PointCloudError, match=r"\(N, 3\.\.5\).*\(4, 6\)"):
        read_npy(p)
    np.save(p, np.array([[1, 2, 3]], dtype=object), allow_pickle=True)
    with pytest.raises(PointCloudError, match="pickle"):
        read_npy(p)
    np.save(p, np.zeros((0, 3)))
    with pytest.raises(PointCloudError, match="empty"):
        read_npy(p)
    with pytest.raises(PointCloudError, match="dtype"):
        from_array(np.array([["a", "b", "c"]]))


# --- CARLA --------------------------------------------------------------------------------
def test_carla_buffer_flips_y_and_assigns_top_down_rings() -> None:
    raw = np.array([[1, 2, 3, 0.5], [4, -5, 6, 0.25], [7, 8, 9, 1.0]], dtype=np.float32)
    pc = from_carla_buffer(raw.tobytes(), channels=[2, 1])
    np.testing.assert_array_equal(pc.xyz, [[1, -2, 3], [4, 5, 6], [7, -8, 9]])
    np.testing.assert_array_equal(pc.intensity, [0.5, 0.25, 1.0])
    np.testing.assert_array_equal(pc.ring, [0, 0, 1])
    assert pc.ring_order == "top_down"
    # the same from an array (np.frombuffer(measurement.raw_data, 'f4'))
    np.testing.assert_array_equal(from_carla_buffer(raw.ravel()).xyz, pc.xyz)
    assert from_carla_buffer(raw).ring is None


def test_carla_buffer_errors() -> None:
    with pytest.raises(PointCloudError, match="18 bytes, not a multiple of 16"):
        from_carla_buffer(b"\0" * 18)
    with pytest.raises(PointCloudError, match="empty"):
        from_carla_buffer(b"")
    with pytest.raises(PointCloudError, match="sum to 3.*holds 2"):
        from_carla_buffer(np.zeros(8, np.float32), channels=[1, 2])
    with pytest.raises(PointCloudError, match=r"shape \(N, 4\)"):
        from_carla_buffer(np.zeros((2, 3), np.float32))


# --- round trips (hypothesis) --------------------------------------------------------------
@SETTINGS
@given(cloud=clouds(with_ring=False))
def test_roundtrip_kitti(tmp_path: Path, cloud: PointCloud) -> None:
    p = tmp_path / "r.bin"
    write_kitti_bin(cloud, p)
    back = read_kitti_bin(p)
    _same(cloud, back, ring=False)
    assert back.ring is None


@SETTINGS
@given(cloud=clouds(with_ring=True))
def test_roundtrip_nuscenes(tmp_path: Path, cloud: PointCloud) -> None:
    p = tmp_path / "r.pcd.bin"
    write_nuscenes_bin(cloud, p)
    back = read_points(p)
    _same(cloud, back)
    assert back.ring_order == "bottom_up"


@SETTINGS
@given(cloud=clouds(with_ring=True, allow_nan=True), binary=st.booleans())
def test_roundtrip_pcd(tmp_path: Path, cloud: PointCloud, binary: bool) -> None:
    p = tmp_path / "r.pcd"
    write_pcd(cloud, p, binary=binary)
    _same(cloud, read_points(p))


@SETTINGS
@given(cloud=st.one_of(clouds(with_ring=True, allow_nan=True), clouds(with_ring=False, allow_nan=True)))
def test_roundtrip_npy(tmp_path: Path, cloud: PointCloud) -> None:
    p = tmp_path / "r.npy"
    write_npy(cloud, p)
    back = read_points(p)
    _same(cloud, back, ring=cloud.ring is not None)
    assert (back.ring is None) == (cloud.ring is None)
