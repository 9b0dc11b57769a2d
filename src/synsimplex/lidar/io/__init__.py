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

Where it lives (the package ``synsimplex.lidar.io``): the container and its error in
``io/point_cloud.py``, PCD in ``io/pcd.py``, ``.npy`` / arrays / CARLA buffers in ``io/arrays.py``,
the KITTI and nuScenes readers, the format dispatch (:func:`read_points`), the drop warnings and
the binary writers in ``io/formats.py``. This package re-exports every name; the old module paths
``synsimplex.lidar.io_pcd``, ``io_arrays`` and ``point_cloud`` still import (aliases).
"""

from __future__ import annotations

from synsimplex.lidar.io.arrays import from_array, from_carla_buffer, read_npy
from synsimplex.lidar.io.formats import (
    DROP_WARN_SHARE, detect_format, drop_warnings, read_kitti_bin, read_nuscenes_bin, read_points, ring_to_row,
    write_kitti_bin, write_npy, write_nuscenes_bin,
)
from synsimplex.lidar.io.pcd import (  # noqa: F401 - re-exported: one import path
    _PCD_HEADER_KEYS, _PCD_SCALAR_FIELDS, _PCD_TYPES, _check_ascii_values, _parse_pcd_header, _pcd_ascii_table,
    _pcd_point_count, _pcd_record, _pcd_table, read_pcd, write_pcd,
)
from synsimplex.lidar.io.point_cloud import (  # noqa: F401 - re-exported: one import path
    FORMATS, _RING_ORDERS, PointCloud, PointCloudError, RingOrder, _as_float32, _read_bytes, _records,
    _ring_to_int32,
)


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

