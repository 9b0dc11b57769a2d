"""The noise-free frame from a box array, and frames copied with their point index still pending.

``simulate_box_array_frame(spec, boxes)`` (issue 19: the world's frames without Box objects) must be
``simulate_range_image(spec, Boxes)`` of the same numbers, array for array, frame after frame in
reused arrays; the oracle is the Box path (its own validation and ``_boxes_array``) and, for the
cells, the projected point cloud (``project(simulate(...))``: another kernel). A world's noise-free
``lidar_frame`` (which takes the array path) must equal the Box path of ``World.lidar_boxes``.

``replaced_frame`` must leave a lazily numbered point index pending (``dataclasses.replace`` numbers
it: the mutant check below) and give the same index when it is read.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from synsimplex.lidar.boxes import Box, RaycastError
from synsimplex.lidar.range_image import project, replaced_frame
from synsimplex.lidar.raycast import simulate, simulate_box_array_frame, simulate_range_image
from synsimplex.lidar.sensors import get_sensor
from synsimplex.sim.lidar_faults import as_delivered
from synsimplex.sim.lidar_pitch import cast_spec
from synsimplex.sim.world import LidarMountConfig, ObstacleSpec, World, WorldConfig

_box = st.tuples(
    st.one_of(st.floats(4.5, 30.0), st.floats(-30.0, -4.5)), st.floats(-15.0, 15.0), st.floats(-2.0, 1.0),  # centre, m
    # (the sensor outside every box: a sensor boxed in returns nothing, a PointCloudError on every path)
    st.floats(0.3, 6.0), st.floats(0.3, 3.0), st.floats(0.3, 3.5),  # length, width, height, m
    st.floats(-3.14, 3.14),  # yaw, rad
)


def _same_frame(a, b) -> None:
    for name in ("range_m", "xyz", "point_index"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), name
    assert a.dropped == b.dropped


@settings(max_examples=25, deadline=None)
@given(sensor=st.sampled_from(["carla-64", "hdl64"]), scenes=st.lists(st.lists(_box, max_size=3), min_size=1,
                                                                      max_size=4))
def test_box_array_frames_equal_the_box_frames_and_the_projected_cloud(sensor, scenes):
    spec = get_sensor(sensor)
    for rows in scenes:
        arr = np.array(rows, dtype=np.float64).reshape(-1, 7)
        fast = simulate_box_array_frame(spec, arr)
        boxes = [Box(center_xyz=r[:3], size_xyz=r[3:6], yaw_rad=r[6]) for r in rows]
        _same_frame(fast, simulate_range_image(spec, boxes))
        _same_frame(fast, project(simulate(spec, boxes), spec))


@pytest.mark.parametrize("arr", [np.zeros((1, 6)), np.zeros((2, 7), dtype=np.float32), [[10.0, 0, 0, 1, 1, 1, 0]],
                                 np.array([[10.0, 0, 0, 1, 1, np.nan, 0]]), np.array([[10.0, 0, 0, 1, 0.0, 1, 0]]),
                                 np.array([[np.inf, 0, 0, 1, 1, 1, 0]])])
def test_a_bad_box_array_is_refused(arr):
    with pytest.raises(RaycastError, match="box_arr"):
        simulate_box_array_frame(get_sensor("carla-64"), arr)


@pytest.mark.parametrize("pattern", [None, "checker/rows"])
def test_a_world_s_frames_equal_the_box_path_of_its_boxes(pattern):
    mount = LidarMountConfig(get_sensor("hdl64"), pitch_rad=0.01, noise_pattern=pattern)
    obstacles = (ObstacleSpec(x_m=30.0, y_m=-3.5, length_m=4.5, width_m=2, height_m=1.6, yaw_rad=0.1, object_id=1),
                 ObstacleSpec(x_m=45.0, y_m=-7.0, length_m=4, width_m=1.9, height_m=2.5, object_id=2,
                              reveal_distance_m=30.0))
    world = World(WorldConfig(lidar=mount), obstacles, ego_lane=1, initial_speed_mps=10.0)
    seen = []
    for _ in range(25):
        frame = world.lidar_frame()  # (pitched: as reported at the nominal beams)
        boxes = world.lidar_boxes()
        seen.append(len(boxes))
        raw = simulate_range_image(cast_spec(mount.spec, mount.pitch_rad), boxes)
        _same_frame(frame, as_delivered(raw, mount))
        world.step()
        world.step()
    assert 1 in seen and 2 in seen  # the hidden obstacle was revealed on the way


def test_replaced_frame_keeps_a_pending_point_index_pending():
    spec = get_sensor("carla-64")
    frame = simulate_box_array_frame(spec, np.array([[12.0, 0.5, -1.0, 4.0, 2.0, 1.5, 0.2]]))
    assert "point_index" not in frame.__dict__  # the ray-caster's frames number it when first read
    copy = replaced_frame(frame, delta=None)
    assert "point_index" not in copy.__dict__ and "point_index" not in frame.__dict__
    numbered = replace(frame, delta=None)  # the mutant: dataclasses.replace numbers the index
    assert "point_index" in numbered.__dict__
    np.testing.assert_array_equal(copy.point_index, numbered.point_index)
    np.testing.assert_array_equal(copy.point_index, project(simulate(spec, [Box((12.0, 0.5, -1.0), (4.0, 2.0, 1.5),
                                                                                0.2)]), spec).point_index)
    again = replaced_frame(copy, delta=None)  # once numbered: the index itself is carried
    assert again.point_index is copy.point_index
