"""The noise-free organized frame's point index, numbered on first read (issue 19, sixth pass).

``simulate_range_image`` no longer numbers every return of a noise-free frame when it casts it:
its counts (returns, too close, too far) are the box-free frame's with the cells its cast
wrote swapped in (``raycast._counts_after``), and ``RangeImage.point_index`` is numbered when a
consumer first reads it. Oracles: the full-frame numbering ``_number_returns`` (random outcome
images) and ``project(simulate(...))`` (random scenes).
"""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from synsimplex.lidar import raycast
from synsimplex.lidar.io import PointCloudError
from synsimplex.lidar.range_image import RangeImage, project
from synsimplex.lidar.raycast import ground_box, simulate, simulate_range_image
from synsimplex.lidar.sensors import get_sensor


@settings(max_examples=200, deadline=None)
@given(
    base=hnp.arrays(np.int8, st.tuples(st.integers(1, 6), st.integers(1, 12)), elements=st.integers(0, 3)),
    data=st.data(),
)
def test_counts_of_a_frame_changed_in_some_cells_equal_a_full_count(base, data):
    """A frame that differs from the base only in the rows ``written[j]`` of ``columns[j]``: its
    counts from the base's and the changed cells' equal a full count. Mutants tried: one written
    row fewer in ``_changed_counts``, and counting only kept returns (``o == 1``) in
    ``_outcome_counts``: both fail here."""
    n_rows, n_cols = base.shape
    columns = np.array(sorted(data.draw(st.sets(st.integers(0, n_cols - 1)))), dtype=np.int64)
    written = np.empty((len(columns), 2), dtype=np.int64)
    frame = base.copy()
    for j, c in enumerate(columns):
        lo = data.draw(st.integers(0, n_rows))
        hi = data.draw(st.integers(lo - 1, n_rows - 1))  # lo > hi: nothing written in this column
        written[j] = lo, hi
        if hi >= lo:
            frame[lo:hi + 1, c] = data.draw(hnp.arrays(np.int8, hi - lo + 1, elements=st.integers(0, 3)))
    base_counts = tuple(int(v) for v in raycast._number_returns(base, np.empty(base.shape, np.int32)))
    want = raycast._number_returns(frame, np.empty(base.shape, np.int32))
    got = raycast._counts_after(base_counts, base, frame, columns, written)
    assert tuple(int(v) for v in got) == tuple(int(v) for v in want)


_box = st.tuples(
    st.floats(-40.0, 40.0), st.floats(-20.0, 20.0),  # centre x, y, m
    st.floats(0.3, 6.0), st.floats(0.3, 3.0), st.floats(0.3, 3.5),  # length, width, height, m
    st.floats(-3.14, 3.14),  # yaw, rad
)


@settings(max_examples=40, deadline=None)
@given(sensor=st.sampled_from(["carla-64", "hdl64", "vlp16"]), params=st.lists(_box, max_size=4),
       min_range=st.sampled_from([None, 3.0, 6.0]))
def test_noise_free_frame_index_and_counts_equal_the_projected_cloud(sensor, params, min_range):
    spec = get_sensor(sensor)
    if min_range is not None:
        spec = spec.with_(min_range_m=min_range)
    boxes = [ground_box(spec.mount_height_m, x, y, ln, w, h, yaw_rad=yaw) for x, y, ln, w, h, yaw in params]
    cloud = simulate(spec, boxes)
    if len(cloud) == 0:
        with pytest.raises(PointCloudError, match="empty"):
            simulate_range_image(spec, boxes)
        return
    frame = simulate_range_image(spec, boxes)
    oracle = project(cloud, spec)
    assert frame.dropped == oracle.dropped
    np.testing.assert_array_equal(frame.point_index, oracle.point_index)
    assert not frame.point_index.flags.writeable


def test_a_sensor_inside_a_box_still_gives_an_empty_sweep():
    """Every ray ends inside the box (its walls lie inside min range): the cast writes every
    cell and the swapped-in counts must reach 0 (a count that keeps the base's returns in the
    written cells, e.g. ``b + n`` for ``b - o + n``, says the sweep has returns)."""
    spec = get_sensor("carla-64").with_(min_range_m=3.0)
    with pytest.raises(PointCloudError, match="empty"):
        simulate_range_image(spec, [ground_box(spec.mount_height_m, 0.0, 0.0, 2.0, 2.0, 4.0)])


def test_point_index_is_numbered_once_on_first_read_and_survives_replace_and_pickle():
    calls = []
    index = np.arange(6, dtype=np.int32).reshape(2, 3)

    def numbering():
        calls.append(1)
        return index

    spec = get_sensor("vlp16")
    ri = RangeImage(range_m=np.ones((2, 3), np.float32), xyz=np.zeros((2, 3, 3), np.float32),
                    point_index=numbering, spec=spec)
    assert calls == []
    assert ri.point_index is index and ri.point_index is index
    assert calls == [1]
    with pytest.raises(AttributeError, match="no_such_field"):
        ri.no_such_field
    spec_frame = simulate_range_image(get_sensor("carla-64"), [ground_box(1.7, 12.0, 0.0, 4.5, 2.0, 1.5)])
    copy = pickle.loads(pickle.dumps(spec_frame))  # pickled before the first read: numbered after
    np.testing.assert_array_equal(copy.point_index, spec_frame.point_index)
    again = dataclasses.replace(spec_frame, dropped={})
    assert again.point_index is spec_frame.point_index
